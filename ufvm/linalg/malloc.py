"""Large arrays back to the operating system when they are freed (issue 18, memory).

glibc's malloc serves a request from its heap unless it is above a threshold, which starts at
128 KiB and rises to the size of each mmap'd block freed, up to 32 MiB.  After the mesh build
has freed its first temporaries, the 8-32 MiB arrays of a 1e6-cell mesh (one value per cell or
face) come from the heap, and the heap keeps what they free: measured on the 1e6-cell box,
0.5-0.9 kB per cell held above the arrays alive.  ``configure()`` fixes the threshold at
``UFVM_MMAP_THRESHOLD`` bytes when that variable is set (e.g. 1048576): every array of that
size or more gets its own mapping, returned on free, so the process holds what is alive.  Off by default (glibc's dynamic rule): measured on the 1e6-cell
hex box (benchmarks/bench_issue18.py peak_memory) the 1 MiB threshold lowers the peak from 2.26
to 2.13 kB per cell, but a fresh zeroed mapping per large temporary costs page faults: +40-60 %
CPU time per step on a 97k-cell box (0.27-0.33 s against 0.44-0.45 s, load 5).  Results do not
change (where an array lives is not what it holds).  A no-op off glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
DEFAULT_THRESHOLD = 0  # off unless UFVM_MMAP_THRESHOLD is set

_done = None


def configure() -> int | None:
    """Fix glibc's mmap threshold (once per process); returns the threshold set, or None."""
    global _done
    if _done is not None:
        return _done or None
    _done = 0
    try:
        thr = int(os.environ.get("UFVM_MMAP_THRESHOLD", DEFAULT_THRESHOLD))
    except ValueError:
        return None
    if thr <= 0:
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return None
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    if mallopt(M_MMAP_THRESHOLD, thr) != 1:
        return None
    mallopt(M_TRIM_THRESHOLD, 2 * thr)
    _done = thr
    return thr
