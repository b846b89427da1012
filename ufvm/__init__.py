"""ufvm: unstructured finite-volume solver for bubbly vortical flows.

Implements the Euler-Lagrange / discrete element model of Finn, Shams & Apte (2010),
"Modeling and simulation of multiple bubble entrainment and interactions with two
dimensional vortical flows".  See docs/equations.md for where each equation lives.
"""

import os as _os
import sys as _sys

__version__ = "0.1.0"

# BLAS threads: ufvm's vectors are short (a dot product of 1e4-1e6 doubles) and its parallel
# work is done by numba; a multi-threaded OpenBLAS dot on a loaded 2-core machine was measured
# at 2 ms instead of 10 us (docs/decisions.md "BLAS threads").  Pin BLAS to one thread unless
# the user chose otherwise; this must happen before numpy loads OpenBLAS.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")
if "numpy" in _sys.modules:  # numpy was imported first: limit its pool at run time if we can
    try:
        from threadpoolctl import threadpool_limits as _limits

        _limits(1, user_api="blas")
    except Exception:  # threadpoolctl is optional
        pass
