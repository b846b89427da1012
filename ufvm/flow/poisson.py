"""Pressure Poisson solver (A.5): pyamg hierarchy built once per operator, reused every step.

The A.5 operator is the constant-coefficient Laplacian  sum_f (A_f/dn_f)(p_nb - p_c)  (it is
written for rho_face u_N, so the density never enters it): ``setup`` is called once per mesh
(and again only if the operator changes); ``solve`` runs CG preconditioned by one AMG cycle
(V by default), warm-started from the previous pressure.  Singular systems (all faces Neumann
or periodic) are solved on the complement of the constants: the right side is made mean-free
and the solution's mean removed.  Every solve logs its iterations and residuals (logger
``ufvm.flow``).

Cost (docs/decisions.md "Poisson solver cost"): the smoothed-aggregation hierarchy is pyamg's
default one, but its levels are stored as CSR (pyamg keeps the coarse operators as BSR with 1x1
blocks, whose block Gauss-Seidel is 3x slower than the scalar one - same arithmetic), the cycle
is run here over the levels (pyamg's ``aspreconditioner`` evaluates two fine-level residual
norms per application that CG never uses), and the CG vector updates are fused numba loops
(serial: bitwise reproducible on any thread count).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numba as nb
import numpy as np
import pyamg
from pyamg.relaxation.smoothing import change_smoothers
from scipy.sparse.linalg import LinearOperator

log = logging.getLogger("ufvm.flow")

# symmetric Gauss-Seidel before and after the coarse correction: a symmetric cycle (CG needs
# an SPD preconditioner); identical to pyamg's SA default (block GS with 1x1 blocks)
_SMOOTHER = ("gauss_seidel", {"sweep": "symmetric"})


@dataclass
class PoissonInfo:
    iterations: int  # CG iterations
    residual0: float  # ||b - A x0||_2 (warm start)
    residual: float  # ||b - A x||_2 at exit
    rhs_norm: float  # ||b||_2
    converged: bool
    seconds: float


# ---- fused CG kernels (serial loops: the reductions run in a fixed order)
@nb.njit(cache=True)
def _residual(indptr, indices, data, x, b, r):
    """r = b - A x; returns ||r||_2."""
    s = 0.0
    for i in range(b.size):
        acc = b[i]
        for k in range(indptr[i], indptr[i + 1]):
            acc -= data[k] * x[indices[k]]
        r[i] = acc
        s += acc * acc
    return np.sqrt(s)


@nb.njit(cache=True)
def _spmv_dot(indptr, indices, data, d, q):
    """q = A d; returns d.q."""
    s = 0.0
    for i in range(d.size):
        acc = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            acc += data[k] * d[indices[k]]
        q[i] = acc
        s += acc * d[i]
    return s


@nb.njit(cache=True)
def _update_xr(x, r, d, q, alpha):
    """x += alpha d, r -= alpha q; returns ||r||_2."""
    s = 0.0
    for i in range(x.size):
        x[i] += alpha * d[i]
        ri = r[i] - alpha * q[i]
        r[i] = ri
        s += ri * ri
    return np.sqrt(s)


@nb.njit(cache=True)
def _center_dot(z, r, center):
    """z -= mean(z) if center; returns r.z."""
    if center:
        m = 0.0
        for i in range(z.size):
            m += z[i]
        m /= z.size
        for i in range(z.size):
            z[i] -= m
    s = 0.0
    for i in range(z.size):
        s += r[i] * z[i]
    return s


@nb.njit(cache=True)
def _diag_pos(indptr, indices):
    """Slot of the diagonal entry of every CSR row (-1 where there is none)."""
    n = indptr.size - 1
    out = np.full(n, -1, np.int64)
    for i in range(n):
        for jj in range(indptr[i], indptr[i + 1]):
            if indices[jj] == i:
                out[i] = jj
    return out


@nb.njit(cache=True)
def _sym_gauss_seidel(indptr, indices, data, dpos, x, b):
    """One symmetric Gauss-Seidel sweep (forward, then backward) in place: the arithmetic of
    pyamg's amg_core.gauss_seidel (off-diagonal products summed in row order), without its
    Python wrapper's per-call checks; dpos = _diag_pos of the matrix."""
    n = b.size
    for sweep in range(2):
        for ii in range(n):
            i = ii if sweep == 0 else n - 1 - ii
            d = dpos[i]
            if d < 0:
                continue
            rsum = 0.0
            for jj in range(indptr[i], d):
                rsum += data[jj] * x[indices[jj]]
            for jj in range(d + 1, indptr[i + 1]):
                rsum += data[jj] * x[indices[jj]]
            if data[d] != 0.0:
                x[i] = (b[i] - rsum) / data[d]


@nb.njit(cache=True)
def _update_d(d, z, beta):
    """d = z + beta d."""
    for i in range(d.size):
        d[i] = z[i] + beta * d[i]


class PoissonSolver:
    """``PoissonSolver(A, singular, tol=1e-10, amg="smoothed_aggregation", maxiter=200, cycle="V")``.

    A: SPD (or positive semi-definite when ``singular``) scipy CSR matrix (the negated A.5
    Laplacian).  ``tol``: relative residual ||b - A x|| <= tol ||b||.  ``amg``:
    "smoothed_aggregation" or "ruge_stuben"; ``cycle``: "V" or "W" (one cycle per CG step)."""

    def __init__(self, A, singular: bool, tol: float = 1e-10, amg: str = "smoothed_aggregation", maxiter: int = 200, cycle: str = "V"):
        self.tol = float(tol)
        self.maxiter = int(maxiter)
        self.singular = bool(singular)
        self.amg = amg
        if cycle not in ("V", "W"):
            raise ValueError(f"cycle must be 'V' or 'W', not {cycle!r}")
        self.cycle = cycle
        self.setup(A)

    def setup(self, A):
        t0 = time.perf_counter()
        A = A.tocsr().astype(float)
        A.sort_indices()
        self.A = A
        # pyamg estimates spectral radii from random vectors drawn from numpy's global RNG:
        # seed it for the setup (and restore it) so that the hierarchy, hence every result,
        # is reproducible bit for bit (restarts, thread counts)
        rng_state = np.random.get_state()
        np.random.seed(12345)
        try:
            self._build()
        finally:
            np.random.set_state(rng_state)
        # every level as scalar CSR (SA leaves the coarse A, P, R as BSR with 1x1 blocks)
        for lvl in self.ml.levels:
            lvl.A = lvl.A.tocsr()
            for k in ("P", "R"):
                if hasattr(lvl, k):
                    setattr(lvl, k, getattr(lvl, k).tocsr())
        # our cycle sweeps with _sym_gauss_seidel; pyamg's own smoothers are set to the same
        # sweep so that ml.aspreconditioner() stays the reference cycle (test_flow_poisson)
        change_smoothers(self.ml, _SMOOTHER, _SMOOTHER)
        self._dpos = [_diag_pos(lvl.A.indptr, lvl.A.indices) for lvl in self.ml.levels]
        n = A.shape[0]
        self.M = LinearOperator((n, n), matvec=self.precondition, dtype=float)
        self.setup_seconds = time.perf_counter() - t0
        log.info("poisson setup: %s (%s-cycle, CSR levels), %d levels, %d unknowns, operator complexity %.2f, %.3f s",
                 self.amg, self.cycle, len(self.ml.levels), n, self.ml.operator_complexity(), self.setup_seconds)

    def _build(self):
        if self.amg == "smoothed_aggregation":
            self.ml = pyamg.smoothed_aggregation_solver(self.A, symmetry="symmetric", max_coarse=500)
        elif self.amg == "ruge_stuben":
            self.ml = pyamg.ruge_stuben_solver(self.A, max_coarse=500)
        else:
            raise ValueError(f"unknown amg {self.amg!r} (smoothed_aggregation, ruge_stuben)")

    # ---- preconditioner: one cycle from a zero initial guess
    def precondition(self, r):
        r = np.ravel(np.asarray(r, float))
        levels = self.ml.levels
        if len(levels) == 1:
            return np.asarray(self.ml.coarse_solver(levels[0].A, r), float).ravel()
        z = np.zeros_like(r)
        self._cycle(0, z, r)
        return z

    def _cycle(self, k, x, b):
        levels = self.ml.levels
        lvl = levels[k]
        A = lvl.A
        dp = self._dpos[k]
        _sym_gauss_seidel(A.indptr, A.indices, A.data, dp, x, b)  # = lvl.presmoother (_SMOOTHER)
        res = np.empty_like(b)
        _residual(A.indptr, A.indices, A.data, x, b, res)
        cb = lvl.R @ res
        if k == len(levels) - 2:
            cx = np.asarray(self.ml.coarse_solver(levels[-1].A, cb), float).ravel()
        else:
            cx = np.zeros_like(cb)
            self._cycle(k + 1, cx, cb)
            if self.cycle == "W":
                self._cycle(k + 1, cx, cb)
        x += lvl.P @ cx
        _sym_gauss_seidel(A.indptr, A.indices, A.data, dp, x, b)  # = lvl.postsmoother

    def _pcg(self, b, x, r, res, atol):
        """CG preconditioned by one AMG cycle; stops on the true residual ||b - A x||_2.
        r = b - A x on entry (res its norm); the recurrence residual is checked against a
        recomputed one at exit."""
        A = self.A
        ip, ix, da = A.indptr, A.indices, A.data
        z = self.precondition(r)
        rz = _center_dot(z, r, self.singular)
        d = z.copy()
        q = np.empty_like(b)
        it = 0
        while res > atol and it < self.maxiter:
            alpha = rz / _spmv_dot(ip, ix, da, d, q)
            res = _update_xr(x, r, d, q, alpha)
            it += 1
            if res <= atol:
                break
            z = self.precondition(r)
            rz_new = _center_dot(z, r, self.singular)
            _update_d(d, z, rz_new / rz)
            rz = rz_new
        return x, it

    def solve(self, b, x0=None):
        t0 = time.perf_counter()
        b = np.array(b, float).ravel()
        if self.singular:
            b -= b.mean()
        x = np.zeros_like(b) if x0 is None else np.array(x0, float).ravel()
        A = self.A
        bn = float(np.linalg.norm(b))
        r = np.empty_like(b)
        r0 = float(_residual(A.indptr, A.indices, A.data, x, b, r))
        res = r0
        it = 0
        if not (bn == 0.0 or r0 <= self.tol * bn):
            x, it = self._pcg(b, x, r, r0, self.tol * bn)
            # the true residual (the criterion), not the CG recurrence
            res = float(_residual(A.indptr, A.indices, A.data, x, b, r))
            while res > self.tol * bn and it < self.maxiter:
                # recurrence drifted below the true residual: restart from the true one
                x, it2 = self._pcg(b, x, r, res, self.tol * bn)
                it += max(it2, 1)
                res = float(_residual(A.indptr, A.indices, A.data, x, b, r))
        if self.singular:
            x -= x.mean()
        ok = bn == 0.0 or res <= 10 * self.tol * bn
        info = PoissonInfo(it, r0, res, bn, ok, time.perf_counter() - t0)
        log.debug("poisson solve: %d its, residual %.3e -> %.3e (|b| %.3e)%s", it, r0, res, bn, "" if ok else " NOT CONVERGED")
        if not ok:
            log.warning("poisson solve not converged: %d its, residual %.3e > %.1e |b|", it, res, self.tol)
        return x, info
