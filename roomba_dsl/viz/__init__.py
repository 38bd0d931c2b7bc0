"""Plots (matplotlib): the only package that imports matplotlib."""
