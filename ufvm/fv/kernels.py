"""Numba kernels of the finite-volume operators, over plain mesh arrays.

Race-free on any number of threads: every ``prange`` loop runs over cells and *gathers*
through the cell->face CSR (``cell_face_ptr/idx/sign``), or runs over faces writing only that
face's own entry.  Scatters from faces into cells (matrix assembly) run serially.  Results are
therefore bitwise identical for 1 or N threads (tests/unit/test_fv_operators.py checks it).

Notation: c cell, f face, s = cell_face_sign (+1 owner, -1 neighbour), S_f area vector out of
the owner, A_f = |S_f|, n_f unit normal, d_f owner->neighbour-image vector (face_shift applied).
"""

from __future__ import annotations

import numba as nb
import numpy as np


#: packed symmetric 3x3 storage: entry (i, j) of a cell's matrix is column SYM[i, j] of its (6,)
#: row (00, 01, 02, 11, 12, 22); ``M6[:, SYM]`` gives the (n, 3, 3) matrices
SYM = np.array([[0, 1, 2], [1, 3, 4], [2, 4, 5]], dtype=np.int64)


@nb.njit(cache=True)
def inv3_sym_pinv(M, out):
    """Pseudo-inverse of symmetric 3x3 matrices M (n,3,3) -> out (n,6), packed (``SYM``), via
    eigen-decomposition: sum_k v_ik v_jk / w_k, the same number for (i, j) and (j, i), so the
    packed upper triangle is the whole matrix bit for bit (issue 18, memory: 48 B per cell and
    matrix instead of 72).

    Directions with eigenvalue < 1e-10 * max eigenvalue are dropped (rank-deficient stencils,
    e.g. a 2D mesh one cell thick with non-periodic z): the gradient there is zero."""
    for c in range(M.shape[0]):
        w, v = np.linalg.eigh(M[c])
        wmax = max(abs(w[0]), abs(w[1]), abs(w[2]))
        for p in range(6):
            out[c, p] = 0.0
        for k in range(3):
            if wmax > 0.0 and w[k] > 1e-10 * wmax:
                for i in range(3):
                    for j in range(i, 3):
                        out[c, SYM[i, j]] += v[i, k] * v[j, k] / w[k]


@nb.njit(cache=True, parallel=True)
def lsq_cell_matrix(cfp, cfi, cfs, owner, neigh, d, w, use_bnd, n_internal, n_cells):
    """Weighted least-squares normal matrix  M_c = sum_f w_f d_f d_f^T  (d seen from c).

    Internal faces always count; a boundary face counts where ``use_bnd[f - n_internal]``."""
    M = np.zeros((n_cells, 3, 3))
    for c in nb.prange(n_cells):
        for k in range(cfp[c], cfp[c + 1]):
            f = cfi[k]
            if f >= n_internal and not use_bnd[f - n_internal]:
                continue
            s = cfs[k]
            for i in range(3):
                for j in range(3):
                    M[c, i, j] += w[f] * (s * d[f, i]) * (s * d[f, j])
    return M


@nb.njit(cache=True, parallel=True)
def lsq_grad(cfp, cfi, cfs, owner, neigh, d, w, Minv, phi, phib, use_bnd, n_internal):
    """Least-squares cell gradient of phi (n, k) -> (n, k, 3):
    grad_c = Minv_c sum_f w_f d_f (phi_other - phi_c), phi_other = neighbour value, or the
    boundary face value ``phib[f - n_internal]`` where ``use_bnd``.  Exact for linear phi."""
    n, m = phi.shape
    g = np.zeros((n, m, 3))
    for c in nb.prange(n):
        r = np.zeros((m, 3))
        for k in range(cfp[c], cfp[c + 1]):
            f = cfi[k]
            s = cfs[k]
            if f < n_internal:
                o = neigh[f] if s > 0 else owner[f]
                for q in range(m):
                    dphi = phi[o, q] - phi[c, q]
                    for i in range(3):
                        r[q, i] += w[f] * s * d[f, i] * dphi
            elif use_bnd[f - n_internal]:
                for q in range(m):
                    dphi = phib[f - n_internal, q] - phi[c, q]
                    for i in range(3):
                        r[q, i] += w[f] * d[f, i] * dphi
        for q in range(m):
            for i in range(3):
                acc = 0.0
                for j in range(3):
                    acc += Minv[c, SYM[i, j]] * r[q, j]
                g[c, q, i] = acc
    return g


@nb.njit(cache=True, parallel=True)
def normal_grad_reconstruct(cfp, cfi, cfs, area, normal, Ninv, gN):
    """A.6: area-weighted least squares  min_G sum_f A_f (G . N_f - P'_f)^2  per cell, i.e.
    G_c = (sum A N N^T)^-1 sum A N P'_f, from face-normal gradients gN (F, k) -> (n, k, 3).
    (P'_f is the gradient along +N_f of the owner; the sign cancels in N P'.)"""
    n = cfp.shape[0] - 1
    m = gN.shape[1]
    g = np.zeros((n, m, 3))
    for c in nb.prange(n):
        r = np.zeros((m, 3))
        for k in range(cfp[c], cfp[c + 1]):
            f = cfi[k]
            for q in range(m):
                for i in range(3):
                    r[q, i] += area[f] * normal[f, i] * gN[f, q]
        for q in range(m):
            for i in range(3):
                acc = 0.0
                for j in range(3):
                    acc += Ninv[c, SYM[i, j]] * r[q, j]
                g[c, q, i] = acc
    return g


@nb.njit(cache=True, parallel=True)
def face_mean(owner, neigh, phi, phib, n_internal):
    """Face values (F, k): plain arithmetic mean 0.5 (phi_own + phi_nb) on internal faces
    (the energy-conserving choice of Mahesh et al. 2004), boundary values phib on boundary."""
    F = owner.shape[0]
    m = phi.shape[1]
    out = np.empty((F, m))
    for f in nb.prange(F):
        if f < n_internal:
            for q in range(m):
                out[f, q] = 0.5 * (phi[owner[f], q] + phi[neigh[f], q])
        else:
            for q in range(m):
                out[f, q] = phib[f - n_internal, q]
    return out


@nb.njit(cache=True, parallel=True)
def cell_sum(cfp, cfi, cfs, flux):
    """Divergence-type gather: out_c = sum_f s_cf flux_f  (flux (F, k) defined out of the owner)."""
    n = cfp.shape[0] - 1
    m = flux.shape[1]
    out = np.zeros((n, m))
    for c in nb.prange(n):
        for k in range(cfp[c], cfp[c + 1]):
            f = cfi[k]
            s = cfs[k]
            for q in range(m):
                out[c, q] += s * flux[f, q]
    return out


@nb.njit(cache=True, parallel=True)
def momentum_flux_div(cfp, cfi, cfs, owner, neigh, n_internal, u, ubar_b, ub, rfm, wv):
    """The cell sums (n, 3) of the A.1 explicit face fluxes  F_f = -0.5 rfm_f ubar_f + wv_f du_f
    (ubar the face mean of u, ``ubar_b`` on boundary faces; du = u_nb - u_own, ``ub`` - u_own on
    boundary faces), each face's flux computed where it is summed: ``cell_sum`` of the (F, 3)
    flux array FlowSolver built, the same operations in the same order, without the three (F, 3)
    arrays (issue 18, memory)."""
    n = cfp.shape[0] - 1
    out = np.zeros((n, 3))
    for c in nb.prange(n):
        for k in range(cfp[c], cfp[c + 1]):
            f = cfi[k]
            s = cfs[k]
            a = -0.5 * rfm[f]
            w = wv[f]
            o = owner[f]
            if f < n_internal:
                b = neigh[f]
                for q in range(3):
                    fx = a * (0.5 * (u[o, q] + u[b, q]))
                    fx = fx + w * (u[b, q] - u[o, q])
                    out[c, q] += s * fx
            else:
                j = f - n_internal
                for q in range(3):
                    fx = a * ubar_b[j, q]
                    fx = fx + w * (ub[j, q] - u[o, q])
                    out[c, q] += s * fx
    return out


@nb.njit(cache=True, parallel=True)
def face_normal_dot(owner, neigh, vec_cell, vec_b, normal, n_internal):
    """u_N on faces: (mean of the two cells' vectors) . N (internal), vec_b . N (boundary)."""
    F = owner.shape[0]
    out = np.empty(F)
    for f in nb.prange(F):
        if f < n_internal:
            a = owner[f]
            b = neigh[f]
            out[f] = 0.5 * ((vec_cell[a, 0] + vec_cell[b, 0]) * normal[f, 0]
                            + (vec_cell[a, 1] + vec_cell[b, 1]) * normal[f, 1]
                            + (vec_cell[a, 2] + vec_cell[b, 2]) * normal[f, 2])
        else:
            j = f - n_internal
            out[f] = vec_b[j, 0] * normal[f, 0] + vec_b[j, 1] * normal[f, 1] + vec_b[j, 2] * normal[f, 2]
    return out


@nb.njit(cache=True, parallel=True)
def face_grad_corr(owner, neigh, kvec, gcell, n_internal):
    """Deferred non-orthogonal correction on faces: k_f . mean(grad phi)_f  (F, k);
    gcell (n, k, 3); boundary faces use the owner's gradient."""
    F = owner.shape[0]
    m = gcell.shape[1]
    out = np.empty((F, m))
    for f in nb.prange(F):
        a = owner[f]
        for q in range(m):
            acc = 0.0
            for i in range(3):
                gi = gcell[a, q, i]
                if f < n_internal:
                    gi = 0.5 * (gi + gcell[neigh[f], q, i])
                acc += kvec[f, i] * gi
            out[f, q] = acc
    return out


@nb.njit(cache=True)
def scatter_matrix(owner, neigh, n_internal, slot_on, slot_no, diag_slot, a_on, a_no, diag_c, nnz):
    """Serial assembly of CSR data: off-diagonal (own,nb) += a_on[f], (nb,own) += a_no[f],
    diagonal from the per-cell array diag_c.  Serial because two faces may share a slot."""
    data = np.zeros(nnz)
    for f in range(n_internal):
        data[slot_on[f]] += a_on[f]
        data[slot_no[f]] += a_no[f]
    for c in range(diag_c.shape[0]):
        data[diag_slot[c]] += diag_c[c]
    return data


@nb.njit(cache=True)
def convection_diffusion_matrix(owner, neigh, n_internal, slot_on, slot_no, diag_slot, conv, visc, d_bnd, d_cell, nnz):
    """``scatter_matrix`` of the face-pair operator with a_on = conv - visc, a_no = -conv - visc,
    d_own = conv + visc, d_nb = -conv + visc (``fvm.face_pair_matrix``: its diagonal from the
    owner and neighbour sums as np.bincount forms them, in face order, then the boundary sum
    and d_cell added), each coefficient formed where it is summed: the same operations in the
    same order without the four (n_internal,) coefficient arrays (issue 18, memory)."""
    n = d_cell.shape[0]
    bo = np.zeros(n)
    bn = np.zeros(n)
    for f in range(n_internal):
        bo[owner[f]] += conv[f] + visc[f]
    for f in range(n_internal):
        bn[neigh[f]] += -conv[f] + visc[f]
    bb = np.zeros(n)
    for f in range(n_internal, owner.shape[0]):
        bb[owner[f]] += d_bnd[f - n_internal]
    data = np.zeros(nnz)
    for f in range(n_internal):
        data[slot_on[f]] += conv[f] - visc[f]
        data[slot_no[f]] += -conv[f] - visc[f]
    for c in range(n):
        data[diag_slot[c]] += ((bo[c] + bn[c]) + bb[c]) + d_cell[c]
    return data


# --------------------------------------------------------------------------------------------
# Cell velocity from face-normal velocities: a linear least-squares fit over two rings
# (docs/decisions.md "cell velocity from the face velocities").  For each cell c, the vector
# field u(x) = a + B (x - x_c) (12 unknowns) is fitted to the face-normal components u_N,f at the
# face centroids of c, its face neighbours and theirs (weights |x_f - x_c|^-2); u_c = a.  Exact
# for linear fields on any cell, so second-order accurate pointwise.

@nb.njit(cache=True)
def _recon_cells(cfp, cfi, cfs, owner, neigh, n_internal, d, c, maxc, rings):
    """Cells of the ``rings``-ring neighbourhood of c with the offsets of their images from c
    (periodic images kept apart by their offsets, duplicates removed)."""
    ids = np.empty(maxc, np.int64)
    off = np.zeros((maxc, 3))
    ids[0] = c
    k = 1
    start = 0
    for _ring in range(rings):
        stop = k
        for a in range(start, stop):
            ca = ids[a]
            for j in range(cfp[ca], cfp[ca + 1]):
                f0 = cfi[j]
                if f0 >= n_internal:
                    continue
                s = cfs[j]
                nbc = neigh[f0] if s > 0 else owner[f0]
                o0 = off[a, 0] + s * d[f0, 0]
                o1 = off[a, 1] + s * d[f0, 1]
                o2 = off[a, 2] + s * d[f0, 2]
                tol = 1e-9 * (abs(o0) + abs(o1) + abs(o2) + 1e-300)
                dup = False
                for b in range(k):
                    if ids[b] == nbc and abs(off[b, 0] - o0) + abs(off[b, 1] - o1) + abs(off[b, 2] - o2) < tol:
                        dup = True
                        break
                if not dup and k < maxc:
                    ids[k] = nbc
                    off[k, 0] = o0
                    off[k, 1] = o1
                    off[k, 2] = o2
                    k += 1
        start = stop
    return ids[:k], off[:k]


@nb.njit(cache=True)
def face_recon_stencil(cfp, cfi, cfs, owner, neigh, n_internal, face_centroid, face_shift, cell_centroid, d, rings):
    """CSR stencil of the face-velocity reconstruction: per cell c, the faces of the cells
    within rings[c] rings (ptr (n+1,), idx) and each face centroid's position relative to the
    cell (rel)."""
    n = cfp.shape[0] - 1
    maxc = 192
    cnt = np.zeros(n + 1, np.int64)
    for c in range(n):
        ids, off = _recon_cells(cfp, cfi, cfs, owner, neigh, n_internal, d, c, maxc, rings[c])
        k = 0
        for a in range(ids.shape[0]):
            k += cfp[ids[a] + 1] - cfp[ids[a]]
        cnt[c + 1] = k
    ptr = np.cumsum(cnt)
    idx = np.empty(ptr[-1], np.int64)
    rel = np.empty((ptr[-1], 3))
    for c in range(n):
        ids, off = _recon_cells(cfp, cfi, cfs, owner, neigh, n_internal, d, c, maxc, rings[c])
        q = ptr[c]
        for a in range(ids.shape[0]):
            ca = ids[a]
            for j in range(cfp[ca], cfp[ca + 1]):
                f = cfi[j]
                idx[q] = f
                for i in range(3):
                    rel[q, i] = off[a, i] + face_centroid[f, i] - cell_centroid[ca, i] - (0.0 if cfs[j] > 0 else face_shift[f, i])
                q += 1
    return ptr, idx, rel


@nb.njit(cache=True)
def _recon_fit(phi, wt, nu, out_rows):
    """First three rows of the pseudo-inverse of sum w phi phi^T (nu unknowns) applied to the
    rows w phi: out_rows (m, 3).  Returns the rank (eigenvalues above 1e-10 of the largest)."""
    m = phi.shape[0]
    M = np.zeros((nu, nu))
    for k in range(m):
        for p in range(nu):
            wp = wt[k] * phi[k, p]
            for q in range(nu):
                M[p, q] += wp * phi[k, q]
    ev, V = np.linalg.eigh(M)
    emax = ev.max()
    Mi = np.zeros((3, nu))
    rank = 0
    for e in range(nu):
        if ev[e] > 1e-10 * emax:
            rank += 1
            for p in range(3):
                for q in range(nu):
                    Mi[p, q] += V[p, e] * V[q, e] / ev[e]
    for k in range(m):
        for p in range(3):
            acc = 0.0
            for q in range(nu):
                acc += Mi[p, q] * phi[k, q]
            out_rows[k, p] = acc * wt[k]
    return rank


@nb.njit(cache=True, parallel=True)
def face_recon_weights(ptr, idx, rel, normal, hc, use_face, quadratic):
    """Weights W (nnz, 3) with u_c = sum_k W[k] u_N[idx[k]]: the first three rows of the
    pseudo-inverse of the weighted normal equations of the fit (lengths scaled by the cell size
    hc; directions with eigenvalue < 1e-10 of the largest dropped; faces with use_face[f] False
    weigh 0).  ``quadratic``: u(x) = a + B r + Q(r, r)/2 (30 unknowns, exact for quadratic
    fields), falling back to the linear fit (12 unknowns) where the stencil cannot determine
    the quadratic one (rank < 30 and rank of the linear fit 12).  Also returns the ranks of the
    linear and the quadratic fits per cell."""
    n = ptr.shape[0] - 1
    W = np.zeros((ptr[-1], 3))
    rank_l = np.zeros(n, np.int64)
    rank_q = np.zeros(n, np.int64)
    for c in nb.prange(n):
        a = ptr[c]
        b = ptr[c + 1]
        nu = 30 if quadratic else 12
        phi = np.zeros((b - a, 30))
        wt = np.zeros(b - a)
        h2 = hc[c] * hc[c]
        for k in range(a, b):
            f = idx[k]
            rr = rel[k, 0] ** 2 + rel[k, 1] ** 2 + rel[k, 2] ** 2
            wt[k - a] = h2 / max(rr, 1e-30 * h2) if use_face[f] else 0.0
            x0 = rel[k, 0] / hc[c]
            x1 = rel[k, 1] / hc[c]
            x2 = rel[k, 2] / hc[c]
            for i in range(3):
                ni_ = normal[f, i]
                phi[k - a, i] = ni_
                phi[k - a, 3 + 3 * i] = ni_ * x0
                phi[k - a, 4 + 3 * i] = ni_ * x1
                phi[k - a, 5 + 3 * i] = ni_ * x2
                phi[k - a, 12 + 6 * i] = ni_ * x0 * x0
                phi[k - a, 13 + 6 * i] = ni_ * x1 * x1
                phi[k - a, 14 + 6 * i] = ni_ * x2 * x2
                phi[k - a, 15 + 6 * i] = ni_ * x0 * x1
                phi[k - a, 16 + 6 * i] = ni_ * x0 * x2
                phi[k - a, 17 + 6 * i] = ni_ * x1 * x2
        rows = np.zeros((b - a, 3))
        rl_rows = np.zeros((b - a, 3))
        rl = _recon_fit(phi[:, :12], wt, 12, rl_rows)
        rank_l[c] = rl
        if quadratic:
            rq = _recon_fit(phi, wt, 30, rows)
            rank_q[c] = rq
            if rq < 30 and rl == 12:
                rows = rl_rows
        else:
            rows = rl_rows
        for k in range(a, b):
            for p in range(3):
                W[k, p] = rows[k - a, p]
    return W, rank_l, rank_q


@nb.njit(cache=True, parallel=True)
def face_recon_apply(ptr, idx, W, uN):
    """u_c = sum_k W[k] u_N[idx[k]] (n, 3): a gather per cell (bitwise the same on any thread count)."""
    n = ptr.shape[0] - 1
    out = np.zeros((n, 3))
    for c in nb.prange(n):
        for k in range(ptr[c], ptr[c + 1]):
            v = uN[idx[k]]
            for p in range(3):
                out[c, p] += W[k, p] * v
    return out
