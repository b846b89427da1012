"""Compilation options shared by ufvm's numba kernels.

``ERROR_MODEL = "numpy"``: a float division by zero in a kernel gives inf/nan (as numpy does)
instead of raising ZeroDivisionError.  numba's default ("python") checks every division, and
the branch keeps LLVM from vectorising and scheduling the arithmetic around it.  Measured, the
results bit for bit the same (docs/decisions.md "Kernels: numpy error model, rows indexed not
sliced"): the bubbles' RK stage kernel 270 -> 160 ns per bubble-stage at 1e4 bubbles.  Used
by the bubble kernels; the flow kernels keep numba's default (the same change there moved the
flow step on 97k hex, 65k prism and 83k tet boxes by less than the run-to-run scatter, best of
3 interleaved runs 301/309, 238/253, 389/386 ms).  The divisors of the bubble kernels are
positive by construction (mu_l, d_b, the effective mass, tau_eff, face-normal dot products
tested > 0) or tested before they divide; a nan that gets through all the same is caught by the NaN
monitor on every field (ufvm.monitors.NaNMonitor), which stops the run and names the cell or
bubble, not hidden.
"""

ERROR_MODEL = "numpy"
