"""Bubble -> liquid coupling (issue #5): the Gaussian kernel of eqs A.9-A.11 (kernel.py) and
the coupling modes one-way / two-way / volumetric (modes.py).  See
docs/equations_coupling.md for the equations and the calling sequence of the time loop."""

from ufvm.coupling.kernel import (DEFAULT_CUTOFF, DEFAULT_TAPER, DEFAULT_UNIT, DEFAULT_WIDTH, MIN_RATIO,
                                  GaussianKernel, KernelWeights, KernelWidthError, make_kernel)
from ufvm.coupling.modes import (COUPLING, THETA_MIN, CouplingFields, CouplingMode, body_force,
                                 make_coupling)

__all__ = ["COUPLING", "THETA_MIN", "CouplingFields", "CouplingMode", "body_force", "make_coupling",
           "GaussianKernel", "KernelWeights", "KernelWidthError", "make_kernel", "DEFAULT_CUTOFF",
           "DEFAULT_TAPER", "DEFAULT_UNIT", "DEFAULT_WIDTH", "MIN_RATIO"]
