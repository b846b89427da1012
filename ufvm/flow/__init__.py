"""Fluid solver: FlowSolver (appendix Steps 2-7), boundary conditions, Poisson, initial conditions."""

from ufvm.flow.bc import BOUNDARY_CONDITIONS, make_bc
from ufvm.flow.initial import INITIAL_CONDITIONS
from ufvm.flow.solver import FlowSolver, StepInfo

__all__ = ["FlowSolver", "StepInfo", "BOUNDARY_CONDITIONS", "INITIAL_CONDITIONS", "make_bc"]
