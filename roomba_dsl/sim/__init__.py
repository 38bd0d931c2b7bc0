"""Simulators: the kinematic floor and the virtual Roomba (and the topological robot)."""
