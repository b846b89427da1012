"""Jacobi-preconditioned BiCGSTAB for the momentum system (A.1), in numba.

The three velocity components share one matrix; ``bicgstab3`` solves them one after the other
inside one compiled call, so a step pays no per-iteration Python overhead (scipy's
``bicgstab`` with a ``LinearOperator`` preconditioner spends most of its time there on meshes
below ~1e5 cells: docs/decisions.md "Flow solver: momentum linear solver").

Algorithm: BiCGSTAB of van der Vorst (1992) with right preconditioning K = diag(M)^-1, stopping
on the recursively updated residual ||r|| <= tol ||b||; the caller checks the true residual.
The products and vector updates are the fused, thread-parallel kernels of ``ufvm.linalg.kernels``
(issue 18): every dot product is summed over fixed blocks of rows in a fixed order, so the
result does not depend on the number of numba threads (and the serial variant, used below
``PAR_MIN`` rows, gives the same bits).  Per iteration: two matrix products, each fused with its
dot products, and two fused vector passes.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ufvm.linalg import kernels as K


@nb.njit(cache=True)
def _matvec(indptr, indices, data, x, out):
    for i in range(indptr.size - 1):
        acc = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            acc += data[k] * x[indices[k]]
        out[i] = acc


@nb.njit(cache=True)
def _dot(a, b):
    acc = 0.0
    for i in range(a.size):
        acc += a[i] * b[i]
    return acc


@nb.njit(cache=True)
def _bicgstab1(indptr, indices, data, dinv, b, x, tol, maxiter, r, rh, p, v, ph, s, sh, t, par):
    """Solve in place into x (holding the initial guess); returns the iteration count.
    ``par``: the parallel kernels of ufvm.linalg.kernels (else their serial twins: the same
    bits either way)."""
    n = b.size
    if par:
        bb = K.p_dot(b, b)
        rr = K.p_residual(indptr, indices, data, x, b, r)
    else:
        bb = K.s_dot(b, b)
        rr = K.s_residual(indptr, indices, data, x, b, r)
    bnorm = np.sqrt(bb)
    for i in range(n):
        rh[i] = r[i]
        p[i] = 0.0
        v[i] = 0.0
    thr = tol * bnorm
    if np.sqrt(rr) <= thr:
        return 0
    rho = rr  # rh = r
    rho_old = 1.0
    alpha = 1.0
    omega = 1.0
    it = 0
    while it < maxiter:
        it += 1
        if rho == 0.0:
            break  # breakdown: the caller sees the true residual
        beta = (rho / rho_old) * (alpha / omega)
        if par:
            K.p_bicg_p(r, p, v, dinv, ph, beta, omega)
            rhv = K.p_spmv_dot(indptr, indices, data, ph, v, rh)
        else:
            K.s_bicg_p(r, p, v, dinv, ph, beta, omega)
            rhv = K.s_spmv_dot(indptr, indices, data, ph, v, rh)
        alpha = rho / rhv
        if par:
            ss = K.p_bicg_s(r, v, alpha, s, sh, dinv)
        else:
            ss = K.s_bicg_s(r, v, alpha, s, sh, dinv)
        if np.sqrt(ss) <= thr:
            if par:
                K.p_axpy(x, ph, alpha)
            else:
                K.s_axpy(x, ph, alpha)
            break
        if par:
            tt, ts = K.p_spmv_dot2(indptr, indices, data, sh, t, s)
        else:
            tt, ts = K.s_spmv_dot2(indptr, indices, data, sh, t, s)
        omega = ts / tt if tt > 0.0 else 0.0
        if par:
            rr, rho_new = K.p_bicg_xr(x, ph, sh, r, s, t, rh, alpha, omega)
        else:
            rr, rho_new = K.s_bicg_xr(x, ph, sh, r, s, t, rh, alpha, omega)
        if np.sqrt(rr) <= thr or omega == 0.0:
            break
        rho_old = rho
        rho = rho_new
    return it


def bicgstab3(indptr, indices, data, dinv, B, X0, tol, maxiter):
    """Solve M X[:, j] = B[:, j] for j = 0, 1, 2 (M in CSR, dinv = 1/diag(M)) from X0.
    Returns (X, iterations (3,), true relative residuals (3,)); a zero column gives zero.
    Parallel kernels from ufvm.linalg.kernels.PAR_MIN rows (the same bits as the serial ones)."""
    return _bicgstab3(indptr, indices, data, dinv, B, X0, tol, maxiter, B.shape[0] >= K.PAR_MIN)


@nb.njit(cache=True)
def _bicgstab3(indptr, indices, data, dinv, B, X0, tol, maxiter, par):
    n = B.shape[0]
    X = np.empty((n, 3))
    its = np.zeros(3, np.int64)
    res = np.zeros(3)
    r = np.empty(n)
    rh = np.empty(n)
    p = np.empty(n)
    v = np.empty(n)
    ph = np.empty(n)
    s = np.empty(n)
    sh = np.empty(n)
    t = np.empty(n)
    b = np.empty(n)
    x = np.empty(n)
    for j in range(3):
        for i in range(n):
            b[i] = B[i, j]
            x[i] = X0[i, j]
        bn = np.sqrt(K.p_dot(b, b) if par else K.s_dot(b, b))
        if bn == 0.0:
            for i in range(n):
                X[i, j] = 0.0
            continue
        its[j] = _bicgstab1(indptr, indices, data, dinv, b, x, tol, maxiter, r, rh, p, v, ph, s, sh, t, par)
        if par:
            acc = K.p_residual(indptr, indices, data, x, b, r)
        else:
            acc = K.s_residual(indptr, indices, data, x, b, r)
        for i in range(n):
            X[i, j] = x[i]
        res[j] = np.sqrt(acc) / bn
    return X, its, res
