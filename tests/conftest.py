"""Test-session settings.

Numba threads: the suite runs with one numba thread unless UFVM_TEST_THREADS says otherwise,
so that timings do not depend on how busy the machine is (measured: a 16k-cell flow step took
0.55 s with 2 threads on a loaded 2-core machine and 0.18 s with one).  The tests that compare
serial and 2-thread results set the thread count themselves.
"""

import os

os.environ.setdefault("NUMBA_NUM_THREADS", os.environ.get("UFVM_TEST_THREADS", "1"))
