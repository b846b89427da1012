"""The A.5 Poisson solve over a partition: CG with global reductions, preconditioned by one AMG
cycle on each rank's diagonal block (block Jacobi), and its emulation in one process.

Rank r holds the rows of its owned cells, the columns renumbered to its local numbering (owned
cells, then the first halo layer: a face-neighbour Laplacian reaches no further).  Each
matrix-vector product posts the halo exchange, multiplies the owned-owned block meanwhile,
then adds the owned-halo block (overlap).  Dot products are local sums followed by one
``Allreduce``.  The preconditioner is the serial solver's own cycle
(``ufvm.flow.poisson.PoissonSolver.precondition``, smoothed aggregation, symmetric Gauss-Seidel)
on the owned-owned block: no communication.  On one part it is exactly the serial method.

The block-Jacobi preconditioner weakens as the parts shrink; ``emulate_iterations`` runs the
same preconditioner on any number of parts of one matrix in a single process, so the growth
of the iteration count with the number of ranks is measured before any cluster is used.
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np
import scipy.sparse as sp

from ufvm.flow.poisson import PoissonInfo, PoissonSolver
from ufvm.parallel.reduce import allsum


PRECONDITIONERS = ("amg", "block_jacobi")


class DistributedPoisson:
    """``DistributedPoisson(comm, part, A, singular, tol=1e-10, maxiter=300,
    preconditioner="amg")``: the contract of ``PoissonSolver.solve`` on the rows this rank
    owns (``part`` = the global cell partition, ``A`` = the global matrix, replicated):
    ``solve(b_owned, x0_owned)`` -> (x_owned, PoissonInfo), the relative residual
    ||b - A x||_2 <= tol ||b||_2 over the whole partition.

    preconditioner: "amg" (``ufvm.parallel.damg.DistributedAMG``: the serial hierarchy split
    over the ranks; ``smoother`` "auto" = the serial solver's Chebyshev smoother, whose cycle
    is then bitwise the serial preconditioner, or "hybrid_gs": hybrid Gauss-Seidel, iterations
    nearly independent of the ranks) or
    "block_jacobi" (one serial AMG cycle on each rank's diagonal block, no communication in
    the preconditioner; iterations grow fast with the ranks: kept as the measured baseline)."""

    def __init__(self, comm, part, A, singular: bool, tol: float = 1e-10, maxiter: int = 300,
                 preconditioner: str = "amg", amg: str = "smoothed_aggregation", smoother: str = "auto", serial=None):
        from ufvm.parallel.damg import DistCSR, DistributedAMG

        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"preconditioner must be one of {', '.join(PRECONDITIONERS)}, not {preconditioner!r}")
        self.comm = comm
        self.tol, self.maxiter = float(tol), int(maxiter)
        self.singular = bool(singular)
        self.preconditioner = preconditioner
        part = np.asarray(part, np.int64)
        A = sp.csr_matrix(A)
        self.A0 = DistCSR(A, part, part, comm.rank, comm.size)
        self.n_global = int(A.shape[0])
        self.reductions = 0
        if preconditioner == "amg":
            if serial is None:  # replicated set-up (``serial``: a PoissonSolver of A already built)
                serial = PoissonSolver(A, singular=self.singular, tol=tol, amg=amg, maxiter=maxiter)
            self.M = DistributedAMG(comm, serial, part, smoother=smoother)
            self.serial = serial
        else:
            no = self.A0.n_own_cols
            block = self.A0.M[:, :no].tocsr()
            self.M = PoissonSolver(block, singular=self.singular and comm.size == 1, tol=tol, amg=amg, maxiter=maxiter)

    # ---- global operations
    def dot(self, a, b) -> float:
        self.reductions += 1
        return allsum(self.comm, float(a @ b))

    def _sum(self, a) -> float:
        self.reductions += 1
        return allsum(self.comm, float(a.sum()))

    def matvec(self, v):
        return self.A0.matvec(self.comm, v)

    def precondition(self, r):
        z = self.M.precondition(r)
        if self.singular:
            z = z - self._sum(z) / self.n_global
        return z

    def solve(self, b, x0=None):
        t0 = time.perf_counter()
        b = np.array(b, float).ravel()
        if self.singular:
            b -= self._sum(b) / self.n_global
        x = np.zeros_like(b) if x0 is None else np.array(x0, float).ravel()
        bn = np.sqrt(self.dot(b, b))
        r = b - self.matvec(x)
        r0 = res = np.sqrt(self.dot(r, r))
        atol = self.tol * bn
        it = 0
        if not (bn == 0.0 or r0 <= atol):
            z = self.precondition(r)
            rz = self.dot(r, z)
            d = z.copy()
            while it < self.maxiter:
                q = self.matvec(d)
                alpha = rz / self.dot(d, q)
                x += alpha * d
                r -= alpha * q
                it += 1
                res = np.sqrt(self.dot(r, r))
                if res <= atol:
                    break
                z = self.precondition(r)
                rz_new = self.dot(r, z)
                d = z + (rz_new / rz) * d
                rz = rz_new
            r = b - self.matvec(x)
            res = np.sqrt(self.dot(r, r))
        if self.singular:
            x -= self._sum(x) / self.n_global
        ok = bn == 0.0 or res <= 10 * self.tol * bn
        return x, PoissonInfo(it, float(r0), float(res), float(bn), bool(ok), time.perf_counter() - t0)


@nb.njit(cache=True)
def _hybrid_sym_gs(indptr, indices, data, x, b, part):
    """Hybrid symmetric Gauss-Seidel over the whole vector: each part sweeps its rows in order,
    reading the other parts' values as they were before the sweep (the arithmetic of
    ``damg._sweep`` on every rank at once)."""
    n = b.size
    for sweep in range(2):
        xo = x.copy()
        for ii in range(n):
            i = ii if sweep == 0 else n - 1 - ii
            pi = part[i]
            rs = 0.0
            dia = 0.0
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                if j == i:
                    dia = data[k]
                elif part[j] == pi:
                    rs += data[k] * x[j]
                else:
                    rs += data[k] * xo[j]
            if dia != 0.0:
                x[i] = (b[i] - rs) / dia


def emulate_iterations(A, part, b, singular: bool, tol: float = 1e-10, maxiter: int = 500,
                       preconditioner: str = "amg", amg: str = "smoothed_aggregation", smoother: str = "hybrid_gs"):
    """CG iterations of ``DistributedPoisson`` with the parts ``part``, run in one process (the
    same preconditioner arithmetic; the reductions in another order).  Returns (iterations,
    final relative residual).  ``smoother`` of "amg": "hybrid_gs" (depends on the parts) or
    "chebyshev" (the serial cycle itself: the same on any partition)."""
    from ufvm.parallel.damg import coarse_parts

    A = sp.csr_matrix(A)
    A.sort_indices()
    part = np.asarray(part, np.int64)
    P = int(part.max()) + 1
    if preconditioner == "amg" and smoother == "chebyshev":
        ser = PoissonSolver(A, singular=singular, tol=tol, amg=amg, maxiter=maxiter)

        def M0(res):
            return ser.precondition(res)
    elif preconditioner == "amg":
        ml = PoissonSolver(A, singular=singular, tol=tol, amg=amg, maxiter=maxiter, smoother="gauss_seidel").ml
        levels = ml.levels
        parts = coarse_parts(levels, part)
        mats = [sp.csr_matrix(lvl.A) for lvl in levels]
        for Mk in mats:
            Mk.sort_indices()

        def cycle(k, x, bb):
            if k == len(levels) - 1:
                return np.asarray(ml.coarse_solver(levels[-1].A, bb), float).ravel()
            Ak = mats[k]
            _hybrid_sym_gs(Ak.indptr, Ak.indices, Ak.data, x, bb, parts[k])
            cb = levels[k].R @ (bb - Ak @ x)
            x += levels[k].P @ cycle(k + 1, np.zeros(cb.size), cb)
            _hybrid_sym_gs(Ak.indptr, Ak.indices, Ak.data, x, bb, parts[k])
            return x

        def M0(res):
            return cycle(0, np.zeros_like(res), res)
    elif preconditioner == "block_jacobi":
        blocks = []
        for r in range(P):
            ids = np.flatnonzero(part == r)
            blocks.append((ids, PoissonSolver(A[ids][:, ids], singular=singular and P == 1, tol=tol, amg=amg, maxiter=maxiter)))

        def M0(res):
            z = np.empty_like(res)
            for ids, s_ in blocks:
                z[ids] = s_.precondition(res[ids])
            return z
    else:
        raise ValueError(f"preconditioner must be one of {', '.join(PRECONDITIONERS)}, not {preconditioner!r}")

    def M(res):
        z = M0(res)
        return z - z.mean() if singular else z

    b = np.array(b, float)
    if singular:
        b -= b.mean()
    bn = np.linalg.norm(b)
    x = np.zeros_like(b)
    r = b.copy()
    z = M(r)
    rz = r @ z
    d = z.copy()
    it = 0
    while it < maxiter:
        q = A @ d
        alpha = rz / (d @ q)
        x += alpha * d
        r -= alpha * q
        it += 1
        if np.linalg.norm(r) <= tol * bn:
            break
        z = M(r)
        rz_new = r @ z
        d = z + (rz_new / rz) * d
        rz = rz_new
    return it, float(np.linalg.norm(b - A @ x) / bn)
