"""Pressure Poisson solver (A.5): pyamg hierarchy built once per operator, reused every step.

The A.5 operator is the constant-coefficient Laplacian  sum_f (A_f/dn_f)(p_nb - p_c)  (it is
written for rho_face u_N, so the density never enters it): ``setup`` is called once per mesh
(and again only if the operator changes); ``solve`` runs CG preconditioned by one AMG cycle
(V by default), warm-started from the previous pressure.  Singular systems (all faces Neumann
or periodic) are solved on the complement of the constants: the right side is made mean-free
and the solution's mean removed.  Every solve logs its iterations and residuals (logger
``ufvm.flow``).

Cost (docs/decisions.md "Poisson solver cost"; issue 18): the smoothed-aggregation hierarchy is
pyamg's default one, set up once per operator (the A.5 matrix does not change between steps),
its levels stored as scalar CSR.  The cycle is run here over the levels with the kernels of
``ufvm.linalg.kernels``: Chebyshev smoothing in the Jacobi-scaled operator D^-1 A (degree 2,
on [lambda_max / 10, lambda_max]; lambda_max estimated once per level by Lanczos from a
seeded start), residual, restriction and prolongation as numba ``prange`` loops over rows,
and the CG vector updates fused.  Every reduction is summed over fixed blocks of rows in a
fixed order, so the solve is bitwise the same on any number of threads.  The serial
symmetric Gauss-Seidel cycle of before (``smoother="gauss_seidel"``, pyamg's SA default
arithmetic) remains for reference; the same polynomial before and after the coarse correction
keeps the Chebyshev cycle symmetric, as CG needs.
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

from ufvm.linalg import kernels as K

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


class _Level:
    """One level of the cycle: its CSR arrays, 1/diag, Chebyshev coefficients, work vectors."""

    def __init__(self, A, P=None, R=None, dtype=np.float64, fine=False, restrict=None):
        self.n = A.shape[0]
        self.A = (A.indptr, A.indices, A.data.astype(dtype, copy=False))
        self.P = None if P is None else (P.indptr, P.indices, P.data.astype(dtype, copy=False))
        # restriction: by R's rows, or (``restrict`` = the blocks' fine rows) by P^T from P's
        # arrays (R not stored)
        self.restrict = restrict
        self.R = None if (R is None or restrict is not None) else (R.indptr, R.indices, R.data.astype(dtype, copy=False))
        dg = A.diagonal()
        self.dinv = np.where(dg != 0.0, 1.0 / np.where(dg != 0.0, dg, 1.0), 0.0).astype(dtype)
        self.ops = K.ops(self.n)
        # right side and correction of levels > 0 (and of level 0 in float32)
        fine64 = fine and dtype == np.float64
        self.b = None if fine64 else np.zeros(self.n, dtype)
        self.x = None if fine64 else np.zeros(self.n, dtype)
        self.r = np.zeros(self.n, dtype)
        self.d = np.zeros(self.n, dtype)
        self.dn = np.zeros(self.n, dtype)
        # the residual after the pre-smoothing is restricted before the post-smoothing rewrites
        # r: one array for both (issue 18, memory)
        self.res = self.r
        self.cheb = None  # (1/theta, c1 (deg-1,), c2 (deg-1,)), lambda_max

    def set_chebyshev(self, lam_max, ratio, degree):
        """Chebyshev coefficients of the degree-``degree`` smoother on [lam_max/ratio, lam_max]
        (Saad, Iterative Methods, Alg. 12.1, in D^-1 A)."""
        b = float(lam_max)
        a = b / ratio
        theta, delta = 0.5 * (b + a), 0.5 * (b - a)
        sigma = theta / delta
        rho = 1.0 / sigma
        c1, c2 = [], []
        for _ in range(degree - 1):
            rho_n = 1.0 / (2.0 * sigma - rho)
            c1.append(rho_n * rho)
            c2.append(2.0 * rho_n / delta)
            rho = rho_n
        self.cheb = (1.0 / theta, c1, c2)
        self.lam_max = b

    def smooth(self, x, b, zero):
        """x <- x + p(D^-1 A) D^-1 (b - A x); ``zero``: x is zero on entry (no product)."""
        o = self.ops
        ip, ix, a = self.A
        inv_theta, c1, c2 = self.cheb
        if zero:
            o.cheb_zero(self.dinv, b, self.r, self.d, inv_theta)
        else:
            o.cheb_init(ip, ix, a, self.dinv, b, x, self.r, self.d, inv_theta)
        d, dn = self.d, self.dn
        for j in range(len(c1)):
            o.cheb_step(ip, ix, a, self.dinv, d, self.r, x, dn, c1[j], c2[j])
            d, dn = dn, d
        o.axpy(x, d, 1.0)


def _lanczos_lambda_max(A, dinv_sqrt):
    """Largest eigenvalue of D^-1 A (= of D^-1/2 A D^-1/2, symmetric) by pyamg's Lanczos from a
    start vector of a fixed seed (the caller seeds numpy's RNG)."""
    import scipy.sparse as sp
    from pyamg.util.linalg import approximate_spectral_radius

    S = sp.diags(dinv_sqrt) @ A @ sp.diags(dinv_sqrt)
    return float(approximate_spectral_radius(S.tocsr(), tol=1e-3, maxiter=30, restart=5, symmetric=True))


class PoissonSolver:
    """``PoissonSolver(A, singular, tol=1e-10, amg="smoothed_aggregation", maxiter=200, cycle="V",
    smoother="chebyshev", degree=2, ratio=10.0, boost=1.05, precision="float64")``.

    A: SPD (or positive semi-definite when ``singular``) scipy CSR matrix (the negated A.5
    Laplacian).  ``tol``: relative residual ||b - A x|| <= tol ||b||.  ``amg``:
    "smoothed_aggregation" or "ruge_stuben"; ``cycle``: "V" or "W" (one cycle per CG step).
    ``smoother``: "chebyshev" (parallel; ``degree`` products per sweep on
    [boost lambda_max / ratio, boost lambda_max] of D^-1 A) or "gauss_seidel" (serial symmetric
    Gauss-Seidel, pyamg's SA default).  ``precision``: "float32" stores the cycle's levels and
    vectors in single precision (CG itself, its products with A and its stopping test stay in
    double; the preconditioner is a fixed operator either way)."""

    def __init__(self, A, singular: bool, tol: float = 1e-10, amg: str = "smoothed_aggregation", maxiter: int = 200, cycle: str = "V",
                 smoother: str = "chebyshev", degree: int = 2, ratio: float = 10.0, boost: float = 1.05, precision: str = "float64"):
        self.tol = float(tol)
        self.maxiter = int(maxiter)
        self.singular = bool(singular)
        self.amg = amg
        if cycle not in ("V", "W"):
            raise ValueError(f"cycle must be 'V' or 'W', not {cycle!r}")
        if smoother not in ("chebyshev", "gauss_seidel"):
            raise ValueError(f"smoother must be 'chebyshev' or 'gauss_seidel', not {smoother!r}")
        if precision not in ("float64", "float32"):
            raise ValueError(f"precision must be 'float64' or 'float32', not {precision!r}")
        if int(degree) < 1:
            raise ValueError("degree must be >= 1")
        self.cycle = cycle
        self.smoother = smoother
        self.degree = int(degree)
        self.ratio = float(ratio)
        self.boost = float(boost)
        self.precision = precision
        self.setup(A)

    def setup(self, A):
        t0 = time.perf_counter()
        # the caller's CSR matrix itself where it is one already (no copy: 88 B per cell on a
        # hex mesh); its indices are sorted in place (the same matrix)
        A = A.tocsr().astype(np.float64, copy=False)
        A.sort_indices()
        self.A = A
        # pyamg estimates spectral radii from random vectors drawn from numpy's global RNG:
        # seed it for the setup (and restore it) so that the hierarchy, hence every result,
        # is reproducible bit for bit (restarts, thread counts)
        rng_state = np.random.get_state()
        np.random.seed(12345)
        try:
            self._build()
            # every level as scalar CSR (SA leaves the coarse A, P, R as BSR with 1x1 blocks)
            for lvl in self.ml.levels:
                lvl.A = lvl.A.tocsr()
                lvl.A.sort_indices()
                for k in ("P", "R"):
                    if hasattr(lvl, k):
                        setattr(lvl, k, getattr(lvl, k).tocsr())
                for k in ("B", "AggOp", "T", "C", "splitting"):  # setup-only data
                    if hasattr(lvl, k):
                        delattr(lvl, k)
            # pyamg's own smoothers are set to the symmetric Gauss-Seidel sweep so that
            # ml.aspreconditioner() stays the reference of the gauss_seidel cycle (test_flow_poisson)
            change_smoothers(self.ml, _SMOOTHER, _SMOOTHER)
            dt = np.float32 if self.precision == "float32" else np.float64
            levels = self.ml.levels
            self._lv = []
            for k, lvl in enumerate(levels):
                last = k == len(levels) - 1
                rr = None if last else self._transpose_restriction(lvl)
                L = _Level(lvl.A, None if last else lvl.P, None if last else lvl.R, dt, fine=k == 0, restrict=rr)
                if not last and self.smoother == "chebyshev":
                    dg = lvl.A.diagonal()
                    lam = _lanczos_lambda_max(lvl.A, 1.0 / np.sqrt(np.where(dg > 0, dg, 1.0)))
                    L.set_chebyshev(self.boost * lam, self.ratio, self.degree)
                self._lv.append(L)
        finally:
            np.random.set_state(rng_state)
        self._dpos = [_diag_pos(lvl.A.indptr, lvl.A.indices) for lvl in self.ml.levels] if self.smoother == "gauss_seidel" else None
        n = A.shape[0]
        self._ops = K.ops(n)
        self._z = np.zeros(n)
        # CG's A d: written by the product, read by the update, free while the cycle runs, so
        # it shares the fine level's Chebyshev work vector (float64 levels; issue 18, memory)
        L0 = self._lv[0]
        self._q = L0.dn if (len(self._lv) > 1 and L0.dn.dtype == np.float64 and L0.dn.size == n) else np.zeros(n)
        self._dcg = np.zeros(n)
        self._r = np.zeros(n)
        self.M = LinearOperator((n, n), matvec=self.precondition, dtype=float)
        self.setup_seconds = time.perf_counter() - t0
        log.info("poisson setup: %s (%s-cycle, %s smoother, %s, CSR levels), %d levels, %d unknowns, operator complexity %.2f, %.3f s",
                 self.amg, self.cycle, self.smoother, self.precision, len(self.ml.levels), n, self.ml.operator_complexity(), self.setup_seconds)

    def _transpose_restriction(self, lvl):
        """Where a level's R is P^T entry for entry with every row in ascending column order
        (smoothed aggregation's R, float64 cycle), R is replaced by the transposed view of P (no
        arrays of its own: issue 18, memory, ~70 B per fine cell on a hex box) and the cycle
        restricts with ``kernels.restrict`` from P's arrays: the products and their order of
        R's rows, bit for bit; pyamg's own cycle and the Gauss-Seidel one multiply by the CSC
        view, scipy's column loop, which adds the same terms in the same order.  Returns the
        blocks' fine rows (``kernels.restrict_rows``), or None (R kept)."""
        if self.precision != "float64":
            return None
        P, R = lvl.P, lvl.R
        Rt = P.T.tocsr()
        ok = R.shape == Rt.shape and all(np.array_equal(getattr(R, a), getattr(Rt, a)) for a in ("indptr", "indices", "data"))
        del Rt
        if ok and R.nnz:
            ip, ix = R.indptr, R.indices
            inc = np.diff(ix) > 0
            starts = ip[1:-1]
            starts = starts[(starts > 0) & (starts < ix.size)]
            inc[starts - 1] = True  # a row's first entry follows another row's last
            ok = bool(inc.all())
        if not ok:
            return None
        rows = K.restrict_rows(P.indptr, P.indices, P.shape[1])
        lvl.R = P.T
        return rows

    def _build(self):
        if self.amg == "smoothed_aggregation":
            self.ml = pyamg.smoothed_aggregation_solver(self.A, symmetry="symmetric", max_coarse=500)
        elif self.amg == "ruge_stuben":
            self.ml = pyamg.ruge_stuben_solver(self.A, max_coarse=500)
        else:
            raise ValueError(f"unknown amg {self.amg!r} (smoothed_aggregation, ruge_stuben)")

    def memory_bytes(self) -> int:
        """Bytes of the arrays this solver holds: the levels' matrices (the fine one included,
        which is the caller's), float32 copies where ``precision`` asks, work vectors."""
        seen = {}

        def add(*arrs):
            for a in arrs:
                if a is not None:
                    seen[id(a) if a.base is None else id(a.base)] = a.nbytes if a.base is None else a.base.nbytes

        for lvl in self.ml.levels:
            for k in ("A", "P", "R"):
                M = getattr(lvl, k, None)
                if M is not None:
                    add(M.data, M.indices, M.indptr)
        for L in self._lv:
            for t in (L.A, L.P, L.R):
                if t is not None:
                    add(*t)
            add(L.dinv, L.b, L.x, L.r, L.d, L.dn, L.res)
            if L.restrict is not None:
                add(*L.restrict)
        add(self._z, self._q, self._dcg, self._r)
        return int(sum(seen.values()))

    # ---- preconditioner: one cycle from a zero initial guess
    def precondition(self, r):
        """z = M^-1 r: one cycle from a zero initial guess (a new array)."""
        return self._precondition(r).copy()

    def _precondition(self, r):
        """precondition(r) into an internal work array (overwritten by the next call)."""
        r = np.ravel(np.asarray(r, float))
        levels = self.ml.levels
        if len(levels) == 1:
            z = self._z
            z[:] = np.asarray(self.ml.coarse_solver(levels[0].A, r), float).ravel()
            return z
        if self.smoother == "gauss_seidel":
            z = self._z
            z[:] = 0.0
            self._cycle_gs(0, z, r)
            return z
        L0 = self._lv[0]
        if L0.b is None:
            b0, x0 = r, self._z
        else:
            L0.b[:] = r
            b0, x0 = L0.b, L0.x
        x0[:] = 0.0
        self._cycle(0, x0, b0, True)
        if x0 is not self._z:
            self._z[:] = x0
        return self._z

    def _cycle(self, k, x, b, zero):
        L = self._lv[k]
        o = L.ops
        L.smooth(x, b, zero)
        o.residual(*L.A, x, b, L.res)
        C = self._lv[k + 1]
        o_c = C.ops
        if L.restrict is None:
            o_c.spmv(*L.R, L.res, C.b)
        else:
            o_c.restrict(*L.P, L.res, C.b, *L.restrict)
        if k + 1 == len(self._lv) - 1:
            C.x[:] = np.asarray(self.ml.coarse_solver(self.ml.levels[-1].A, C.b), float).ravel()
        else:
            C.x[:] = 0.0
            self._cycle(k + 1, C.x, C.b, True)
            if self.cycle == "W":
                self._cycle(k + 1, C.x, C.b, False)
        o.spmv_add(*L.P, C.x, x)
        L.smooth(x, b, False)

    def _cycle_gs(self, k, x, b):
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
            self._cycle_gs(k + 1, cx, cb)
            if self.cycle == "W":
                self._cycle_gs(k + 1, cx, cb)
        x += lvl.P @ cx
        _sym_gauss_seidel(A.indptr, A.indices, A.data, dp, x, b)  # = lvl.postsmoother

    def _center_dot(self, z, r):
        o = self._ops
        m = o.total(z) / z.size if self.singular else 0.0
        return o.shift_dot(z, r, m) if self.singular else o.dot(r, z)

    def _pcg(self, b, x, r, res, atol):
        """CG preconditioned by one AMG cycle; stops on the true residual ||b - A x||_2.
        r = b - A x on entry (res its norm); the recurrence residual is checked against a
        recomputed one at exit."""
        o = self._ops
        ip, ix, da = self.A.indptr, self.A.indices, self.A.data
        z = self._precondition(r)
        rz = self._center_dot(z, r)
        d = self._dcg
        d[:] = z
        q = self._q
        it = 0
        while res > atol and it < self.maxiter:
            alpha = rz / o.spmv_dot(ip, ix, da, d, q, d)
            res = np.sqrt(o.update_xr(x, r, d, q, alpha))
            it += 1
            if res <= atol:
                break
            z = self._precondition(r)
            rz_new = self._center_dot(z, r)
            o.update_d(d, z, rz_new / rz)
            rz = rz_new
        return x, it

    def solve(self, b, x0=None):
        t0 = time.perf_counter()
        o = self._ops
        b = np.array(b, float).ravel()
        if self.singular:
            b -= b.mean()
        x = np.zeros_like(b) if x0 is None else np.array(x0, float).ravel()
        A = self.A
        ip, ix, da = A.indptr, A.indices, A.data
        bn = float(np.sqrt(o.dot(b, b)))
        r = self._r
        r0 = float(np.sqrt(o.residual(ip, ix, da, x, b, r)))
        res = r0
        it = 0
        if not (bn == 0.0 or r0 <= self.tol * bn):
            x, it = self._pcg(b, x, r, r0, self.tol * bn)
            # the true residual (the criterion), not the CG recurrence
            res = float(np.sqrt(o.residual(ip, ix, da, x, b, r)))
            while res > self.tol * bn and it < self.maxiter:
                # recurrence drifted below the true residual: restart from the true one
                x, it2 = self._pcg(b, x, r, res, self.tol * bn)
                it += max(it2, 1)
                res = float(np.sqrt(o.residual(ip, ix, da, x, b, r)))
        if self.singular:
            x -= x.mean()
        ok = bn == 0.0 or res <= 10 * self.tol * bn
        info = PoissonInfo(it, r0, res, bn, ok, time.perf_counter() - t0)
        log.debug("poisson solve: %d its, residual %.3e -> %.3e (|b| %.3e)%s", it, r0, res, bn, "" if ok else " NOT CONVERGED")
        if not ok:
            log.warning("poisson solve not converged: %d its, residual %.3e > %.1e |b|", it, res, self.tol)
        return x, info
