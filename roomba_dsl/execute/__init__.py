"""Closed-loop execution: the executor and the Robot interface it drives."""
