"""Global reductions over the ranks on numpy buffers (``MPI_Allreduce``), for every sum, maximum
and flag the partitioned solver and the case loop take.

Why not mpi4py's lowercase ``comm.allreduce(obj)``: that one pickles its operands and reduces
them with point-to-point messages on a hidden duplicate of the communicator; under a loaded,
oversubscribed machine (the test suite on 2 cores) one such two-rank run hung inside it
(rank 0 in the p2p reduce's receive, rank 1 already in the next collective) with the two ranks'
sequences of collective calls identical (counted).  The buffer reductions are MPI's own
collectives: no pickling, no tags, and faster.
"""

from __future__ import annotations

import numpy as np


def _op(name: str):
    from mpi4py import MPI

    return {"sum": MPI.SUM, "max": MPI.MAX, "min": MPI.MIN, "lor": MPI.LOR}[name]


def allreduce(comm, value, op: str = "sum", dtype=np.float64):
    """``value`` (a number or an array) reduced over the ranks of ``comm``: a float for a
    number, an array of the same shape otherwise."""
    v = np.asarray(value, dtype=dtype)
    a = np.ascontiguousarray(v.reshape(-1))  # (ascontiguousarray makes a 0-d array 1-d)
    out = np.empty_like(a)
    comm.Allreduce(a, out, op=_op(op))
    return out.reshape(v.shape) if v.ndim else out[0].item()


def allsum(comm, value):
    return allreduce(comm, value, "sum")


def allmax(comm, value) -> float:
    return float(allreduce(comm, value, "max"))


def allmin(comm, value) -> float:
    return float(allreduce(comm, value, "min"))


def anyrank(comm, flag) -> bool:
    """True when ``flag`` is true on any rank."""
    return bool(allreduce(comm, 1 if flag else 0, "max", dtype=np.int32))


def allsum_int(comm, value) -> int:
    return int(allreduce(comm, int(value), "sum", dtype=np.int64))
