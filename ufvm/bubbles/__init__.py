"""Lagrangian bubble phase: cloud (struct of arrays), forces eqs 4-10, RK sub-cycling,
cell search and interpolation to bubbles."""
