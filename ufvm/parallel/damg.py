"""Distributed AMG: the serial smoothed-aggregation hierarchy, its levels split over the ranks,
cycled with the serial Chebyshev smoother (default: the preconditioned vector is bitwise the
serial one, so CG takes the serial number of iterations on any number of ranks) or with a
hybrid symmetric Gauss-Seidel smoother.

Each level's unknowns are split over the ranks: the fine level by the cell partition, a coarse
unknown goes to the rank of the fine unknown that carries its largest prolongation weight
(aggregates rarely straddle a cut, so few coarse unknowns need a halo).  Every level matrix
A_k, prolongation P_k and restriction R_k is a ``DistCSR``: the owned rows, their columns
renumbered owned-first then halo, with the halo plan its column pattern needs.  The smoother is
hybrid Gauss-Seidel (the name is hypre's): each rank sweeps its own rows in ascending global
order, reading its neighbours' values as they were before the sweep; one halo exchange before
the forward and before the backward sweep.  On one rank it is the serial symmetric sweep.  The
coarsest level (<= 500 unknowns) is gathered and solved on every rank.

Measured with the single-process emulation (``tests/unit/test_mpi.py``, docs/parallel.md): CG
iterations 10 -> 11 from 1 to 256 parts on a 96^2 periodic hex Laplacian, 14 -> 17 on a
196,608-cell tet box, where block Jacobi (one AMG cycle per part) went 10 -> 66 at 2 parts.

The hierarchy is built on the whole matrix on every rank (replicated set-up: memory and set-up
time do not fall with the ranks; a parallel aggregation is the next step, docs/parallel.md).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp

_TAG = 78


class DistCSR:
    """The rows of a global CSR matrix ``M`` that ``rank`` owns (``row_part``), its columns
    renumbered: the owned columns (``col_part``) in ascending global id, then the halo columns
    ordered by (owner, global id)."""

    def __init__(self, M, row_part, col_part, rank: int, size: int):
        M = sp.csr_matrix(M)
        self.rank, self.size = rank, size
        self.rows = np.flatnonzero(row_part == rank)
        self.own_cols = np.flatnonzero(col_part == rank)
        sub = M[self.rows]
        cols = np.unique(sub.indices)
        ghost = cols[col_part[cols] != rank]
        ghost = ghost[np.lexsort((ghost, col_part[ghost]))]
        self.ghost = ghost
        lut = np.full(M.shape[1], -1, np.int64)
        lut[self.own_cols] = np.arange(self.own_cols.size)
        lut[ghost] = self.own_cols.size + np.arange(ghost.size)
        self.n_own_cols = int(self.own_cols.size)
        self.n_ext = int(self.own_cols.size + ghost.size)
        # the entries of each row keep the global matrix's order (the row sums of a product
        # are then bitwise the serial ones); scipy is told not to sort them
        self.M = sp.csr_matrix((sub.data, lut[sub.indices], sub.indptr), shape=(self.rows.size, self.n_ext))
        self.M.has_sorted_indices = True  # (a flag only: the order is the global one, kept)
        owners = col_part[ghost]
        self.recv_from = {}
        for q in np.unique(owners):
            w = np.flatnonzero(owners == q)
            self.recv_from[int(q)] = (self.n_own_cols + int(w[0]), self.n_own_cols + int(w[-1]) + 1)
        # what each other rank needs of our columns (the set-up is replicated: we can see it)
        own_lut = np.full(M.shape[1], -1, np.int64)
        own_lut[self.own_cols] = np.arange(self.own_cols.size)
        self.send_to = {}
        for q in range(size):
            if q == rank:
                continue
            qc = np.unique(M[np.flatnonzero(row_part == q)].indices)
            mine = qc[col_part[qc] == rank]  # ascending global id = q's order from us
            if mine.size:
                self.send_to[q] = own_lut[mine]

    def exchange(self, comm, ext):
        """Fill the halo part of ``ext`` (n_ext,) from the owners of its columns."""
        reqs, bufs = [], []
        for q, (a, b) in self.recv_from.items():
            reqs.append(comm.Irecv(ext[a:b], source=q, tag=_TAG))
        for q, idx in self.send_to.items():
            buf = np.ascontiguousarray(ext[idx])
            bufs.append(buf)
            reqs.append(comm.Isend(buf, dest=q, tag=_TAG))
        if reqs:
            from mpi4py import MPI

            MPI.Request.Waitall(reqs)
        return ext

    def extend(self, comm, v_own):
        ext = np.empty(self.n_ext)
        ext[:self.n_own_cols] = v_own
        return self.exchange(comm, ext)

    def matvec(self, comm, v_own):
        return self.M @ self.extend(comm, v_own)


@nb.njit(cache=True)
def _sweep(indptr, indices, data, ext, b, backward):
    """One Gauss-Seidel sweep over the owned rows (row i <-> column i), the halo columns of
    ``ext`` held fixed."""
    n = b.size
    for ii in range(n):
        i = n - 1 - ii if backward else ii
        rs = 0.0
        dia = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            if j == i:
                dia = data[k]
            else:
                rs += data[k] * ext[j]
        if dia != 0.0:
            ext[i] = (b[i] - rs) / dia


def coarse_parts(levels, part0):
    """The rank of every unknown of every level: level 0 = ``part0``; a coarse unknown goes to
    the rank of the fine row with its largest |P| weight."""
    parts = [np.asarray(part0, np.int64)]
    for k in range(len(levels) - 1):
        Pm = abs(sp.csc_matrix(levels[k].P))
        pc = np.empty(Pm.shape[1], np.int64)
        for c in range(Pm.shape[1]):
            a, b = Pm.indptr[c], Pm.indptr[c + 1]
            pc[c] = parts[k][Pm.indices[a + int(np.argmax(Pm.data[a:b]))]] if b > a else 0
        parts.append(pc)
    return parts


class DistributedAMG:
    """One V-cycle of the distributed hierarchy as a preconditioner: ``precondition(r)`` with r
    the owned rows of level 0.

    ``serial``: the serial ``PoissonSolver`` of the whole matrix (replicated set-up).  With its
    Chebyshev smoother (the serial default) the cycle runs the serial kernels
    (``ufvm.linalg.kernels``) on each rank's rows with the serial coefficients, one halo
    exchange before each matrix product: the preconditioned vector is bitwise the serial one.
    With ``smoother="hybrid_gs"`` (or a Gauss-Seidel serial solver) it is the hybrid
    Gauss-Seidel cycle above."""

    def __init__(self, comm, serial, part0, smoother: str = "auto"):
        ml = serial.ml
        if smoother == "auto":
            smoother = "chebyshev" if getattr(serial, "smoother", "gauss_seidel") == "chebyshev" else "hybrid_gs"
        if smoother not in ("chebyshev", "hybrid_gs"):
            raise ValueError(f"smoother must be 'chebyshev' or 'hybrid_gs', not {smoother!r}")
        if getattr(serial, "cycle", "V") != "V":
            raise ValueError("the distributed cycle is a V-cycle")
        self.smoother = smoother
        self.comm = comm
        rank, size = comm.rank, comm.size
        levels = ml.levels
        self.parts = coarse_parts(levels, part0)
        self.A, self.P, self.R = [], [], []
        for k, lvl in enumerate(levels):
            pk = self.parts[k]
            self.A.append(DistCSR(lvl.A, pk, pk, rank, size))
            if k < len(levels) - 1:
                pc = self.parts[k + 1]
                self.P.append(DistCSR(lvl.P, pk, pc, rank, size))
                self.R.append(DistCSR(lvl.R, pc, pk, rank, size))
        if smoother == "chebyshev":
            from ufvm.linalg import kernels as K

            self.K = K
            self.cheb = [L.cheb for L in serial._lv[:-1]]  # (1/theta, c1, c2) of each level
            self.dinv = [np.ascontiguousarray(L.dinv[self.A[k].rows]) for k, L in enumerate(serial._lv)]
        self.coarse_A = levels[-1].A
        self.coarse_solver = ml.coarse_solver
        self.coarse_rows = [np.flatnonzero(self.parts[-1] == q) for q in range(size)]
        self.n_levels = len(levels)
        self.exchanges = 0

    def _smooth(self, k, ext, b, backward):
        A = self.A[k]
        A.exchange(self.comm, ext)
        self.exchanges += 1
        _sweep(A.M.indptr, A.M.indices, A.M.data, ext, b, backward)

    def _coarse(self, b_own):
        comm = self.comm
        pieces = comm.allgather(b_own)
        full = np.zeros(self.coarse_A.shape[0])
        for q, piece in enumerate(pieces):
            full[self.coarse_rows[q]] = piece
        x = np.asarray(self.coarse_solver(self.coarse_A, full), float).ravel()
        return x[self.coarse_rows[comm.rank]]

    def _cycle(self, k, x_own, b):
        if k == self.n_levels - 1:
            return self._coarse(b)
        A = self.A[k]
        ext = np.zeros(A.n_ext)
        ext[:A.n_own_cols] = x_own
        self._smooth(k, ext, b, False)
        self._smooth(k, ext, b, True)
        A.exchange(self.comm, ext)
        res = b - A.M @ ext
        cb = self.R[k].matvec(self.comm, res)
        cx = self._cycle(k + 1, np.zeros(cb.size), cb)
        ext[:A.n_own_cols] += self.P[k].matvec(self.comm, cx)
        self._smooth(k, ext, b, False)
        self._smooth(k, ext, b, True)
        return ext[:A.n_own_cols].copy()

    # ---- the Chebyshev cycle: the serial PoissonSolver._cycle over the owned rows
    def _cheb_smooth(self, k, x_ext, b, zero):
        A = self.A[k]
        ip, ix, a = A.M.indptr, A.M.indices, A.M.data
        o = self.K.ops(b.size)
        no = A.n_own_cols
        inv_theta, c1, c2 = self.cheb[k]
        dinv = self.dinv[k]
        r = np.empty(no)
        d = np.zeros(A.n_ext)
        dn = np.zeros(A.n_ext)
        if zero:
            o.cheb_zero(dinv, b, r, d, inv_theta)
        else:
            A.exchange(self.comm, x_ext)
            o.cheb_init(ip, ix, a, dinv, b, x_ext, r, d, inv_theta)
        for j in range(len(c1)):
            A.exchange(self.comm, d)
            o.cheb_step(ip, ix, a, dinv, d, r, x_ext[:no], dn, c1[j], c2[j])
            d, dn = dn, d
        o.axpy(x_ext[:no], d[:no], 1.0)
        self.exchanges += len(c1) + (0 if zero else 1)

    def _cheb_cycle(self, k, x_ext, b, zero):
        A = self.A[k]
        o = self.K.ops(b.size)
        self._cheb_smooth(k, x_ext, b, zero)
        A.exchange(self.comm, x_ext)
        res = np.empty(b.size)
        o.residual(A.M.indptr, A.M.indices, A.M.data, x_ext, b, res)
        R = self.R[k]
        res_ext = R.extend(self.comm, res)
        cb = np.empty(R.rows.size)
        self.K.ops(cb.size).spmv(R.M.indptr, R.M.indices, R.M.data, res_ext, cb)
        if k + 1 == self.n_levels - 1:
            cx = self._coarse(cb)
        else:
            C = self.A[k + 1]
            cx_ext = np.zeros(C.n_ext)
            self._cheb_cycle(k + 1, cx_ext, cb, True)
            cx = cx_ext[:C.n_own_cols]
        P = self.P[k]
        cx_p = P.extend(self.comm, cx)
        self.K.ops(b.size).spmv_add(P.M.indptr, P.M.indices, P.M.data, cx_p, x_ext[:A.n_own_cols])
        self._cheb_smooth(k, x_ext, b, False)

    def precondition(self, r):
        r = np.ascontiguousarray(r, dtype=float)
        if self.n_levels == 1:
            return self._coarse(r)
        if self.smoother == "chebyshev":
            x = np.zeros(self.A[0].n_ext)
            self._cheb_cycle(0, x, r, True)
            return x[:self.A[0].n_own_cols].copy()
        return self._cycle(0, np.zeros(r.size), r)
