"""Test-session settings.

Numba threads: the suite runs with one numba thread unless UFVM_TEST_THREADS says otherwise,
so that timings do not depend on how busy the machine is (measured: a 16k-cell flow step took
0.55 s with 2 threads on a loaded 2-core machine and 0.18 s with one).  The pool keeps all
cores, so the tests that compare serial and 2-thread results can still ask for 2.
"""

import os

# BLAS on one thread in the test session, as the ufvm program runs (importing ufvm sets
# nothing process-wide; docs/decisions.md "BLAS threads")
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numba  # noqa: E402


def pytest_configure(config):
    n = int(os.environ.get("UFVM_TEST_THREADS", "1"))
    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
