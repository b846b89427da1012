"""Compilation options shared by the bubble kernels (integrate.py, search.py).

``ERROR_MODEL = "numpy"``: a float division by zero in a kernel gives inf/nan (as numpy does)
instead of raising ZeroDivisionError.  numba's default ("python") checks every division and
keeps LLVM from scheduling around it: measured on the RK stage kernel at 1e4 bubbles, 1 thread,
270 -> 160 ns per bubble-stage, the results bit for bit the same (docs/decisions.md "Bubble
kernels: numpy error model").  The divisors of these kernels are positive by construction
(mu_l, d_b, the effective mass, tau_eff; |w| and |u| are tested before they divide); a nan
that got through anyway is caught by the run's finite-value checks, not hidden.
"""

ERROR_MODEL = "numpy"
