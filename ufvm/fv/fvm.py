"""Implicit finite-volume operators: sparse matrices on the cell adjacency (OpenFOAM
``fvm``-style).

``Pattern(geom)`` builds the CSR sparsity (diagonal + one (own,nb) and (nb,own) entry per
internal face, duplicates and periodic self-faces merged) once per mesh, with the slot of each
face's entries, so that a matrix with new coefficients is filled in O(F) without re-sorting.

Sign convention: each matrix is written for the cell balance  sum over faces of the cell
(out of the cell) = sources, i.e. row c holds the coefficients of the *outgoing* face terms.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ufvm.fv import kernels as K


class Pattern:
    """CSR pattern of the cell adjacency, with per-face slots."""

    def __init__(self, geom):
        n, ni = geom.n, geom.ni
        own = geom.owner[:ni]
        nb = geom.neigh[:ni]
        ar = np.arange(n, dtype=np.int64)
        # the keys in int64 whatever the mesh's index type (row * n overflows int32)
        key = np.concatenate([own, nb, ar]).astype(np.int64) * n + np.concatenate([nb, own, ar])
        del ar
        uniq, inv = np.unique(key, return_inverse=True)
        del key
        self.n = n
        self.ni = ni
        self.indices = (uniq % n).astype(np.int32)
        r = uniq // n
        self.indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount(r, minlength=n), out=self.indptr[1:])
        del r, uniq
        self.nnz = int(self.indices.size)
        # slots in int32 while the matrix has fewer than 2^31 entries (issue 18, memory)
        st = np.int32 if self.nnz < 2**31 - 1 else np.int64
        self.slot_on = np.ascontiguousarray(inv[:ni], dtype=st)
        self.slot_no = np.ascontiguousarray(inv[ni : 2 * ni], dtype=st)
        self.diag_slot = np.ascontiguousarray(inv[2 * ni :], dtype=st)
        self.owner = geom.owner
        self.neigh = geom.neigh

    def matrix(self, a_on, a_no, diag):
        """CSR matrix with (own,nb) += a_on[f], (nb,own) += a_no[f] (internal faces), diag."""
        data = K.scatter_matrix(self.owner, self.neigh, self.ni, self.slot_on, self.slot_no, self.diag_slot,
                                np.ascontiguousarray(a_on, float), np.ascontiguousarray(a_no, float),
                                np.ascontiguousarray(diag, float), self.nnz)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


def face_pair_matrix(pat, geom, c_on, c_no, d_own, d_nb, d_bnd=None, d_cell=None):
    """Generic face-pair operator.  For internal face f with owner a and neighbour b:
    row a gets d_own[f] on a and c_on[f] on b; row b gets d_nb[f] on b and c_no[f] on a.
    Boundary faces add d_bnd[f - ni] to their owner's diagonal; d_cell (n,) is added to the
    diagonal as it is (e.g. rho V / dt)."""
    ni = geom.ni
    n = geom.n
    diag = np.bincount(geom.owner[:ni], weights=d_own, minlength=n) + np.bincount(geom.neigh[:ni], weights=d_nb, minlength=n)
    if d_bnd is not None:
        diag += np.bincount(geom.owner[ni:], weights=d_bnd, minlength=n)
    if d_cell is not None:
        diag += d_cell
    return pat.matrix(c_on, c_no, diag)


def convection_diffusion_matrix(pat, geom, conv, visc, d_bnd, d_cell):
    """``face_pair_matrix(pat, geom, conv - visc, -conv - visc, conv + visc, -conv + visc, d_bnd,
    d_cell)`` bit for bit, without its four coefficient arrays (issue 18, memory): conv, visc
    (n_internal,), d_bnd (F - n_internal,), d_cell (n,)."""
    data = K.convection_diffusion_matrix(pat.owner, pat.neigh, pat.ni, pat.slot_on, pat.slot_no, pat.diag_slot,
                                         np.ascontiguousarray(conv, float), np.ascontiguousarray(visc, float),
                                         np.ascontiguousarray(d_bnd, float), np.ascontiguousarray(d_cell, float), pat.nnz)
    return sp.csr_matrix((data, pat.indices, pat.indptr), shape=(pat.n, pat.n))


def neg_laplacian(pat, geom, coef_int, coef_bnd_dirichlet=None):
    """-L with L phi_c = sum_f coef_f (phi_other - phi_c): the SPD (or semi-definite)
    constant-coefficient operator of A.5 (coef_f = A_f/dn_f).  ``coef_bnd_dirichlet``
    (F-ni,) adds coef to the owner diagonal of Dirichlet boundary faces (0 elsewhere)."""
    return face_pair_matrix(pat, geom, -coef_int, -coef_int, coef_int, coef_int, coef_bnd_dirichlet)
