"""Numba kernels of the finite-volume operators, over plain mesh arrays.

Race-free on any number of threads: every ``prange`` loop runs over cells and *gathers*
through the cell->face CSR (``cell_face_ptr/idx/sign``), or runs over faces writing only that
face's own entry.  Scatters from faces into cells (matrix assembly) run serially.  Results are
therefore bitwise identical for 1 or N threads (tests/test_fv_operators.py checks it).

Notation: c cell, f face, s = cell_face_sign (+1 owner, -1 neighbour), S_f area vector out of
the owner, A_f = |S_f|, n_f unit normal, d_f owner->neighbour-image vector (face_shift applied).
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True)
def inv3_sym_pinv(M, out):
    """Pseudo-inverse of symmetric 3x3 matrices M (n,3,3) -> out, via eigen-decomposition.

    Directions with eigenvalue < 1e-10 * max eigenvalue are dropped (rank-deficient stencils,
    e.g. a 2D mesh one cell thick with non-periodic z): the gradient there is zero."""
    for c in range(M.shape[0]):
        w, v = np.linalg.eigh(M[c])
        wmax = max(abs(w[0]), abs(w[1]), abs(w[2]))
        for i in range(3):
            for j in range(3):
                out[c, i, j] = 0.0
        for k in range(3):
            if wmax > 0.0 and w[k] > 1e-10 * wmax:
                for i in range(3):
                    for j in range(3):
                        out[c, i, j] += v[i, k] * v[j, k] / w[k]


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
                    acc += Minv[c, i, j] * r[q, j]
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
                    acc += Ninv[c, i, j] * r[q, j]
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
