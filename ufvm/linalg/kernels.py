"""Deterministic thread-parallel CSR and Krylov kernels (generated layout: one row-range body,
a parallel driver ``p_<name>`` (numba ``prange`` over blocks of BLOCK rows) and a serial driver
``s_<name>`` (the same blocks in order)).

Reductions return per-block partial sums, added in block order by the driver: a kernel gives
the same bits on 1 or N threads and in its serial and parallel variants.  ``ops(n)`` picks the
variant for a vector length (parallel from PAR_MIN rows: below it the thread launch costs more
than the loop; the choice depends on n only, never on the thread count).
"""

from __future__ import annotations

import types

import numba as nb
import numpy as np

#: rows per block of every reduction (fixes the summation order)
BLOCK = 2048
#: vectors shorter than this use the serial drivers
PAR_MIN = 8192


@nb.njit(cache=True, inline="always")
def _nblk(n):
    return (n + BLOCK - 1) // BLOCK



@nb.njit(cache=True, inline="always")
def _b_spmv(lo, hi, ip, ix, a, x, y):
    for i in range(lo, hi):
        s = 0.0
        for k in range(ip[i], ip[i + 1]):
            s += a[k] * x[ix[k]]
        y[i] = s


@nb.njit(cache=True, parallel=True)
def p_spmv(ip, ix, a, x, y):
    n = y.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_spmv(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, x, y)


@nb.njit(cache=True)
def s_spmv(ip, ix, a, x, y):
    n = y.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_spmv(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, x, y)


@nb.njit(cache=True, inline="always")
def _b_spmv_add(lo, hi, ip, ix, a, x, y):
    for i in range(lo, hi):
        s = 0.0
        for k in range(ip[i], ip[i + 1]):
            s += a[k] * x[ix[k]]
        y[i] += s


@nb.njit(cache=True, parallel=True)
def p_spmv_add(ip, ix, a, x, y):
    n = y.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_spmv_add(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, x, y)


@nb.njit(cache=True)
def s_spmv_add(ip, ix, a, x, y):
    n = y.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_spmv_add(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, x, y)


@nb.njit(cache=True, inline="always")
def _b_residual(lo, hi, ip, ix, a, x, b, r):
    acc0 = 0.0
    for i in range(lo, hi):
        s = b[i]
        for k in range(ip[i], ip[i + 1]):
            s -= a[k] * x[ix[k]]
        r[i] = s
        acc0 += s * s
    return acc0


@nb.njit(cache=True, parallel=True)
def p_residual(ip, ix, a, x, b, r):
    n = b.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in nb.prange(nb_):
        part[j] = _b_residual(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, x, b, r)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True)
def s_residual(ip, ix, a, x, b, r):
    n = b.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in range(nb_):
        part[j] = _b_residual(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, x, b, r)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True, inline="always")
def _b_spmv_dot(lo, hi, ip, ix, a, d, q, w):
    acc0 = 0.0
    for i in range(lo, hi):
        s = 0.0
        for k in range(ip[i], ip[i + 1]):
            s += a[k] * d[ix[k]]
        q[i] = s
        acc0 += s * w[i]
    return acc0


@nb.njit(cache=True, parallel=True)
def p_spmv_dot(ip, ix, a, d, q, w):
    n = q.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in nb.prange(nb_):
        part[j] = _b_spmv_dot(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, d, q, w)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True)
def s_spmv_dot(ip, ix, a, d, q, w):
    n = q.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in range(nb_):
        part[j] = _b_spmv_dot(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, d, q, w)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True, inline="always")
def _b_spmv_dot2(lo, hi, ip, ix, a, d, q, w):
    acc0 = 0.0
    acc1 = 0.0
    for i in range(lo, hi):
        s = 0.0
        for k in range(ip[i], ip[i + 1]):
            s += a[k] * d[ix[k]]
        q[i] = s
        acc0 += s * s
        acc1 += s * w[i]
    return acc0, acc1


@nb.njit(cache=True, parallel=True)
def p_spmv_dot2(ip, ix, a, d, q, w):
    n = q.size
    nb_ = _nblk(n)
    part = np.empty((nb_, 2))
    for j in nb.prange(nb_):
        u0, u1 = _b_spmv_dot2(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, d, q, w)
        part[j, 0] = u0
        part[j, 1] = u1
    s0 = 0.0
    s1 = 0.0
    for j in range(nb_):
        s0 += part[j, 0]
        s1 += part[j, 1]
    return s0, s1


@nb.njit(cache=True)
def s_spmv_dot2(ip, ix, a, d, q, w):
    n = q.size
    nb_ = _nblk(n)
    part = np.empty((nb_, 2))
    for j in range(nb_):
        u0, u1 = _b_spmv_dot2(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, d, q, w)
        part[j, 0] = u0
        part[j, 1] = u1
    s0 = 0.0
    s1 = 0.0
    for j in range(nb_):
        s0 += part[j, 0]
        s1 += part[j, 1]
    return s0, s1


@nb.njit(cache=True, inline="always")
def _b_update_xr(lo, hi, x, r, d, q, alpha):
    acc0 = 0.0
    for i in range(lo, hi):
        x[i] += alpha * d[i]
        ri = r[i] - alpha * q[i]
        r[i] = ri
        acc0 += ri * ri
    return acc0


@nb.njit(cache=True, parallel=True)
def p_update_xr(x, r, d, q, alpha):
    n = x.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in nb.prange(nb_):
        part[j] = _b_update_xr(j * BLOCK, min(n, (j + 1) * BLOCK), x, r, d, q, alpha)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True)
def s_update_xr(x, r, d, q, alpha):
    n = x.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in range(nb_):
        part[j] = _b_update_xr(j * BLOCK, min(n, (j + 1) * BLOCK), x, r, d, q, alpha)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True, inline="always")
def _b_total(lo, hi, z):
    acc0 = 0.0
    for i in range(lo, hi):
        acc0 += z[i]
    return acc0


@nb.njit(cache=True, parallel=True)
def p_total(z):
    n = z.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in nb.prange(nb_):
        part[j] = _b_total(j * BLOCK, min(n, (j + 1) * BLOCK), z)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True)
def s_total(z):
    n = z.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in range(nb_):
        part[j] = _b_total(j * BLOCK, min(n, (j + 1) * BLOCK), z)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True, inline="always")
def _b_dot(lo, hi, u, w):
    acc0 = 0.0
    for i in range(lo, hi):
        acc0 += u[i] * w[i]
    return acc0


@nb.njit(cache=True, parallel=True)
def p_dot(u, w):
    n = u.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in nb.prange(nb_):
        part[j] = _b_dot(j * BLOCK, min(n, (j + 1) * BLOCK), u, w)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True)
def s_dot(u, w):
    n = u.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in range(nb_):
        part[j] = _b_dot(j * BLOCK, min(n, (j + 1) * BLOCK), u, w)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True, inline="always")
def _b_shift_dot(lo, hi, z, r, m):
    acc0 = 0.0
    for i in range(lo, hi):
        zi = z[i] - m
        z[i] = zi
        acc0 += r[i] * zi
    return acc0


@nb.njit(cache=True, parallel=True)
def p_shift_dot(z, r, m):
    n = z.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in nb.prange(nb_):
        part[j] = _b_shift_dot(j * BLOCK, min(n, (j + 1) * BLOCK), z, r, m)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True)
def s_shift_dot(z, r, m):
    n = z.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in range(nb_):
        part[j] = _b_shift_dot(j * BLOCK, min(n, (j + 1) * BLOCK), z, r, m)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True, inline="always")
def _b_update_d(lo, hi, d, z, beta):
    for i in range(lo, hi):
        d[i] = z[i] + beta * d[i]


@nb.njit(cache=True, parallel=True)
def p_update_d(d, z, beta):
    n = d.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_update_d(j * BLOCK, min(n, (j + 1) * BLOCK), d, z, beta)


@nb.njit(cache=True)
def s_update_d(d, z, beta):
    n = d.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_update_d(j * BLOCK, min(n, (j + 1) * BLOCK), d, z, beta)


@nb.njit(cache=True, inline="always")
def _b_axpy(lo, hi, x, d, alpha):
    for i in range(lo, hi):
        x[i] += alpha * d[i]


@nb.njit(cache=True, parallel=True)
def p_axpy(x, d, alpha):
    n = x.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_axpy(j * BLOCK, min(n, (j + 1) * BLOCK), x, d, alpha)


@nb.njit(cache=True)
def s_axpy(x, d, alpha):
    n = x.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_axpy(j * BLOCK, min(n, (j + 1) * BLOCK), x, d, alpha)


@nb.njit(cache=True, inline="always")
def _b_cheb_zero(lo, hi, dinv, b, r, d, c):
    for i in range(lo, hi):
        ri = dinv[i] * b[i]
        r[i] = ri
        d[i] = c * ri


@nb.njit(cache=True, parallel=True)
def p_cheb_zero(dinv, b, r, d, c):
    n = b.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_cheb_zero(j * BLOCK, min(n, (j + 1) * BLOCK), dinv, b, r, d, c)


@nb.njit(cache=True)
def s_cheb_zero(dinv, b, r, d, c):
    n = b.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_cheb_zero(j * BLOCK, min(n, (j + 1) * BLOCK), dinv, b, r, d, c)


@nb.njit(cache=True, inline="always")
def _b_cheb_init(lo, hi, ip, ix, a, dinv, b, x, r, d, c):
    for i in range(lo, hi):
        s = b[i]
        for k in range(ip[i], ip[i + 1]):
            s -= a[k] * x[ix[k]]
        ri = dinv[i] * s
        r[i] = ri
        d[i] = c * ri


@nb.njit(cache=True, parallel=True)
def p_cheb_init(ip, ix, a, dinv, b, x, r, d, c):
    n = b.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_cheb_init(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, dinv, b, x, r, d, c)


@nb.njit(cache=True)
def s_cheb_init(ip, ix, a, dinv, b, x, r, d, c):
    n = b.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_cheb_init(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, dinv, b, x, r, d, c)


@nb.njit(cache=True, inline="always")
def _b_cheb_step(lo, hi, ip, ix, a, dinv, d, r, x, dn, c1, c2):
    for i in range(lo, hi):
        s = 0.0
        for k in range(ip[i], ip[i + 1]):
            s += a[k] * d[ix[k]]
        di = d[i]
        x[i] += di
        ri = r[i] - dinv[i] * s
        r[i] = ri
        dn[i] = c1 * di + c2 * ri


@nb.njit(cache=True, parallel=True)
def p_cheb_step(ip, ix, a, dinv, d, r, x, dn, c1, c2):
    n = x.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_cheb_step(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, dinv, d, r, x, dn, c1, c2)


@nb.njit(cache=True)
def s_cheb_step(ip, ix, a, dinv, d, r, x, dn, c1, c2):
    n = x.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_cheb_step(j * BLOCK, min(n, (j + 1) * BLOCK), ip, ix, a, dinv, d, r, x, dn, c1, c2)


@nb.njit(cache=True, inline="always")
def _b_bicg_p(lo, hi, r, p, v, dinv, ph, beta, omega):
    for i in range(lo, hi):
        pi = r[i] + beta * (p[i] - omega * v[i])
        p[i] = pi
        ph[i] = dinv[i] * pi


@nb.njit(cache=True, parallel=True)
def p_bicg_p(r, p, v, dinv, ph, beta, omega):
    n = p.size
    nb_ = _nblk(n)
    for j in nb.prange(nb_):
        _b_bicg_p(j * BLOCK, min(n, (j + 1) * BLOCK), r, p, v, dinv, ph, beta, omega)


@nb.njit(cache=True)
def s_bicg_p(r, p, v, dinv, ph, beta, omega):
    n = p.size
    nb_ = _nblk(n)
    for j in range(nb_):
        _b_bicg_p(j * BLOCK, min(n, (j + 1) * BLOCK), r, p, v, dinv, ph, beta, omega)


@nb.njit(cache=True, inline="always")
def _b_bicg_s(lo, hi, r, v, alpha, s, sh, dinv):
    acc0 = 0.0
    for i in range(lo, hi):
        si = r[i] - alpha * v[i]
        s[i] = si
        sh[i] = dinv[i] * si
        acc0 += si * si
    return acc0


@nb.njit(cache=True, parallel=True)
def p_bicg_s(r, v, alpha, s, sh, dinv):
    n = s.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in nb.prange(nb_):
        part[j] = _b_bicg_s(j * BLOCK, min(n, (j + 1) * BLOCK), r, v, alpha, s, sh, dinv)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True)
def s_bicg_s(r, v, alpha, s, sh, dinv):
    n = s.size
    nb_ = _nblk(n)
    part = np.empty(nb_)
    for j in range(nb_):
        part[j] = _b_bicg_s(j * BLOCK, min(n, (j + 1) * BLOCK), r, v, alpha, s, sh, dinv)
    s = 0.0
    for j in range(nb_):
        s += part[j]
    return s


@nb.njit(cache=True, inline="always")
def _b_bicg_xr(lo, hi, x, ph, sh, r, s, t, rh, alpha, omega):
    acc0 = 0.0
    acc1 = 0.0
    for i in range(lo, hi):
        x[i] += alpha * ph[i] + omega * sh[i]
        ri = s[i] - omega * t[i]
        r[i] = ri
        acc0 += ri * ri
        acc1 += rh[i] * ri
    return acc0, acc1


@nb.njit(cache=True, parallel=True)
def p_bicg_xr(x, ph, sh, r, s, t, rh, alpha, omega):
    n = x.size
    nb_ = _nblk(n)
    part = np.empty((nb_, 2))
    for j in nb.prange(nb_):
        u0, u1 = _b_bicg_xr(j * BLOCK, min(n, (j + 1) * BLOCK), x, ph, sh, r, s, t, rh, alpha, omega)
        part[j, 0] = u0
        part[j, 1] = u1
    s0 = 0.0
    s1 = 0.0
    for j in range(nb_):
        s0 += part[j, 0]
        s1 += part[j, 1]
    return s0, s1


@nb.njit(cache=True)
def s_bicg_xr(x, ph, sh, r, s, t, rh, alpha, omega):
    n = x.size
    nb_ = _nblk(n)
    part = np.empty((nb_, 2))
    for j in range(nb_):
        u0, u1 = _b_bicg_xr(j * BLOCK, min(n, (j + 1) * BLOCK), x, ph, sh, r, s, t, rh, alpha, omega)
        part[j, 0] = u0
        part[j, 1] = u1
    s0 = 0.0
    s1 = 0.0
    for j in range(nb_):
        s0 += part[j, 0]
        s1 += part[j, 1]
    return s0, s1


# ---- restriction by P^T from P's own CSR arrays (no explicit R = P^T: issue 18, memory).  Coarse
# rows in blocks of BLOCK; block b visits the fine rows that reach it (brow[bptr[b]:bptr[b+1]],
# ascending) and adds a[k] x[j] to y[c] in increasing j: the terms, their order and their start
# (0.0) of ``spmv`` over R's rows (R = P^T with sorted rows), bitwise.
@nb.njit(cache=True, inline="always")
def _b_restrict(b, ip, ix, a, x, y, bptr, brow):
    c0 = b * BLOCK
    c1 = min(y.size, c0 + BLOCK)
    for c in range(c0, c1):
        y[c] = 0.0
    for q in range(bptr[b], bptr[b + 1]):
        j = brow[q]
        xj = x[j]
        for k in range(ip[j], ip[j + 1]):
            c = ix[k]
            if c >= c0 and c < c1:
                y[c] += a[k] * xj


@nb.njit(cache=True, parallel=True)
def p_restrict(ip, ix, a, x, y, bptr, brow):
    for b in nb.prange(_nblk(y.size)):
        _b_restrict(b, ip, ix, a, x, y, bptr, brow)


@nb.njit(cache=True)
def s_restrict(ip, ix, a, x, y, bptr, brow):
    for b in range(_nblk(y.size)):
        _b_restrict(b, ip, ix, a, x, y, bptr, brow)


@nb.njit(cache=True)
def _restrict_walk(ip, ix, pos, brow, fill):
    """One pass over P (CSR, fine rows): for each block of BLOCK coarse rows, each fine row
    with an entry in it once, in ascending order: pos[b] += 1 per such row, and with ``fill``
    brow[pos[b]] = the row first (pos then starts at the block's offsets)."""
    last = np.full(pos.size, -1, np.int64)
    for j in range(ip.size - 1):
        for k in range(ip[j], ip[j + 1]):
            b = ix[k] // BLOCK
            if last[b] != j:
                last[b] = j
                if fill:
                    brow[pos[b]] = j
                pos[b] += 1


def restrict_rows(ip, ix, n_coarse):
    """(bptr, brow): per block of BLOCK coarse rows, the fine rows of P (CSR) with an entry in
    it, ascending (brow int32 below 2^31 fine rows)."""
    nb_ = _nblk(n_coarse)
    dtype = np.int32 if ip.size - 1 < 2**31 - 1 else np.int64
    cnt = np.zeros(nb_ + 1, np.int64)
    _restrict_walk(ip, ix, cnt[1:], np.empty(0, dtype), False)  # the count of each block
    np.cumsum(cnt, out=cnt)
    brow = np.empty(int(cnt[-1]), dtype)
    _restrict_walk(ip, ix, cnt[:nb_].copy(), brow, True)
    return cnt, brow


#: the kernels by name, parallel and serial

PAR = types.SimpleNamespace(spmv=p_spmv, spmv_add=p_spmv_add, residual=p_residual, spmv_dot=p_spmv_dot, spmv_dot2=p_spmv_dot2, update_xr=p_update_xr, total=p_total, dot=p_dot, shift_dot=p_shift_dot, update_d=p_update_d, axpy=p_axpy, cheb_zero=p_cheb_zero, cheb_init=p_cheb_init, cheb_step=p_cheb_step, bicg_p=p_bicg_p, bicg_s=p_bicg_s, bicg_xr=p_bicg_xr, restrict=p_restrict)
SER = types.SimpleNamespace(spmv=s_spmv, spmv_add=s_spmv_add, residual=s_residual, spmv_dot=s_spmv_dot, spmv_dot2=s_spmv_dot2, update_xr=s_update_xr, total=s_total, dot=s_dot, shift_dot=s_shift_dot, update_d=s_update_d, axpy=s_axpy, cheb_zero=s_cheb_zero, cheb_init=s_cheb_init, cheb_step=s_cheb_step, bicg_p=s_bicg_p, bicg_s=s_bicg_s, bicg_xr=s_bicg_xr, restrict=s_restrict)


def ops(n: int):
    """The kernel set for vectors of length n: PAR from PAR_MIN rows, SER below."""
    return PAR if n >= PAR_MIN else SER
