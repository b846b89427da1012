"""Jacobi-preconditioned BiCGSTAB for the momentum system (A.1), in numba.

The three velocity components share one matrix; ``bicgstab3`` solves them one after the other
inside one compiled call, so a step pays no per-iteration Python overhead (scipy's
``bicgstab`` with a ``LinearOperator`` preconditioner spends most of its time there on meshes
below ~1e5 cells: docs/decisions.md "Flow solver: momentum linear solver").

Algorithm: BiCGSTAB of van der Vorst (1992) with right preconditioning K = diag(M)^-1, stopping
on the recursively updated residual ||r|| <= tol ||b||; the caller checks the true residual.
Every loop is serial (dot products in a fixed order), so results do not depend on the number
of numba threads.
"""

from __future__ import annotations

import numba as nb
import numpy as np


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
def _bicgstab1(indptr, indices, data, dinv, b, x, tol, maxiter, r, rh, p, v, ph, s, sh, t):
    """Solve in place into x (holding the initial guess); returns the iteration count."""
    n = b.size
    bnorm = np.sqrt(_dot(b, b))
    _matvec(indptr, indices, data, x, r)
    for i in range(n):
        r[i] = b[i] - r[i]
        rh[i] = r[i]
        p[i] = 0.0
        v[i] = 0.0
    thr = tol * bnorm
    if np.sqrt(_dot(r, r)) <= thr:
        return 0
    rho_old = 1.0
    alpha = 1.0
    omega = 1.0
    it = 0
    while it < maxiter:
        it += 1
        rho = _dot(rh, r)
        if rho == 0.0:
            break  # breakdown: the caller sees the true residual
        beta = (rho / rho_old) * (alpha / omega)
        for i in range(n):
            p[i] = r[i] + beta * (p[i] - omega * v[i])
            ph[i] = dinv[i] * p[i]
        _matvec(indptr, indices, data, ph, v)
        alpha = rho / _dot(rh, v)
        for i in range(n):
            s[i] = r[i] - alpha * v[i]
        if np.sqrt(_dot(s, s)) <= thr:
            for i in range(n):
                x[i] += alpha * ph[i]
            break
        for i in range(n):
            sh[i] = dinv[i] * s[i]
        _matvec(indptr, indices, data, sh, t)
        tt = _dot(t, t)
        omega = _dot(t, s) / tt if tt > 0.0 else 0.0
        for i in range(n):
            x[i] += alpha * ph[i] + omega * sh[i]
            r[i] = s[i] - omega * t[i]
        if np.sqrt(_dot(r, r)) <= thr or omega == 0.0:
            break
        rho_old = rho
    return it


@nb.njit(cache=True)
def bicgstab3(indptr, indices, data, dinv, B, X0, tol, maxiter):
    """Solve M X[:, j] = B[:, j] for j = 0, 1, 2 (M in CSR, dinv = 1/diag(M)) from X0.
    Returns (X, iterations (3,), true relative residuals (3,)); a zero column gives zero."""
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
        bn = np.sqrt(_dot(b, b))
        if bn == 0.0:
            for i in range(n):
                X[i, j] = 0.0
            continue
        its[j] = _bicgstab1(indptr, indices, data, dinv, b, x, tol, maxiter, r, rh, p, v, ph, s, sh, t)
        _matvec(indptr, indices, data, x, r)
        acc = 0.0
        for i in range(n):
            d = b[i] - r[i]
            acc += d * d
            X[i, j] = x[i]
        res[j] = np.sqrt(acc) / bn
    return X, its, res
