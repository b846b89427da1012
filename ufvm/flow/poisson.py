"""Pressure Poisson solver (A.5): pyamg hierarchy built once per operator, reused every step.

The A.5 operator is the constant-coefficient Laplacian  sum_f (A_f/dn_f)(p_nb - p_c)  (it is
written for rho_face u_N, so the density never enters it): ``setup`` is called once per mesh
(and again only if the operator changes); ``solve`` runs CG preconditioned by one AMG V-cycle,
warm-started from the previous pressure.  Singular systems (all faces Neumann or periodic) are
solved on the complement of the constants: the right side is made mean-free and the solution's
mean removed.  Every solve logs its iterations and residuals (logger ``ufvm.flow``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import pyamg

log = logging.getLogger("ufvm.flow")


@dataclass
class PoissonInfo:
    iterations: int  # CG iterations
    residual0: float  # ||b - A x0||_2 (warm start)
    residual: float  # ||b - A x||_2 at exit
    rhs_norm: float  # ||b||_2
    converged: bool
    seconds: float


class PoissonSolver:
    """``PoissonSolver(A, singular, tol=1e-10, amg="smoothed_aggregation", maxiter=200)``.

    A: SPD (or positive semi-definite when ``singular``) scipy CSR matrix (the negated A.5
    Laplacian).  ``tol``: relative residual ||b - A x|| <= tol ||b||."""

    def __init__(self, A, singular: bool, tol: float = 1e-10, amg: str = "smoothed_aggregation", maxiter: int = 200):
        self.tol = float(tol)
        self.maxiter = int(maxiter)
        self.singular = bool(singular)
        self.amg = amg
        self.setup(A)

    def setup(self, A):
        t0 = time.perf_counter()
        self.A = A.tocsr()
        # pyamg estimates spectral radii from random vectors drawn from numpy's global RNG:
        # seed it for the setup (and restore it) so that the hierarchy, hence every result,
        # is reproducible bit for bit (restarts, thread counts)
        rng_state = np.random.get_state()
        np.random.seed(12345)
        try:
            self._build()
        finally:
            np.random.set_state(rng_state)
        self.M = self.ml.aspreconditioner(cycle="V")
        self.setup_seconds = time.perf_counter() - t0
        log.info("poisson setup: %s, %d levels, %d unknowns, %.3f s", self.amg, len(self.ml.levels), A.shape[0], self.setup_seconds)

    def _build(self):
        if self.amg == "smoothed_aggregation":
            self.ml = pyamg.smoothed_aggregation_solver(self.A, symmetry="symmetric", max_coarse=500)
        elif self.amg == "ruge_stuben":
            self.ml = pyamg.ruge_stuben_solver(self.A, max_coarse=500)
        else:
            raise ValueError(f"unknown amg {self.amg!r} (smoothed_aggregation, ruge_stuben)")

    def _pcg(self, b, x, atol):
        """CG preconditioned by one AMG V-cycle; stops on the true residual ||b - A x||_2."""
        A = self.A
        M = self.M
        r = b - A @ x
        z = M @ r
        if self.singular:
            z -= z.mean()
        d = z.copy()
        rz = float(r @ z)
        res = float(np.linalg.norm(r))
        it = 0
        while res > atol and it < self.maxiter:
            q = A @ d
            alpha = rz / float(d @ q)
            x += alpha * d
            r -= alpha * q
            res = float(np.linalg.norm(r))
            it += 1
            if res <= atol:
                break
            z = M @ r
            if self.singular:
                z -= z.mean()
            rz_new = float(r @ z)
            d *= rz_new / rz
            d += z
            rz = rz_new
        return x, it, res

    def solve(self, b, x0=None):
        t0 = time.perf_counter()
        b = np.asarray(b, float)
        if self.singular:
            b = b - b.mean()
        x0 = np.zeros_like(b) if x0 is None else np.asarray(x0, float).copy()
        bn = float(np.linalg.norm(b))
        r0 = float(np.linalg.norm(b - self.A @ x0))
        if bn == 0.0 or r0 <= self.tol * bn:
            x = x0
            it = 0
            res = r0
        else:
            x, it, res = self._pcg(b, x0, self.tol * bn)
        if self.singular:
            x = x - x.mean()
        ok = bn == 0.0 or res <= 10 * self.tol * bn
        info = PoissonInfo(it, r0, res, bn, ok, time.perf_counter() - t0)
        log.debug("poisson solve: %d its, residual %.3e -> %.3e (|b| %.3e)%s", it, r0, res, bn, "" if ok else " NOT CONVERGED")
        if not ok:
            log.warning("poisson solve not converged: %d its, residual %.3e > %.1e |b|", it, res, self.tol)
        return x, info
