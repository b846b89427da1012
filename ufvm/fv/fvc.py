"""Explicit finite-volume operators (fields in, fields out), OpenFOAM ``fvc``-style.

``Geometry(mesh)`` precomputes, once per mesh, everything the operators reuse:
  d_f      owner -> neighbour-image vector (face_shift applied) or owner -> face centroid
  dn_f     d_f . N_f  (> 0), the distance used by the face-normal two-point gradient
  k_f      N_f - d_f / dn_f, the non-orthogonal part (zero on orthogonal meshes; built on
           first use, like rskew, the skewness vectors x_f - x_mid)
  Minv     per-cell pseudo-inverse of the area-weighted least-squares matrix
           sum_f w_f d_f d_f^T,  w_f = A_f / |d_f|^2 (cell-value gradient; boundary faces in)
  Minv_int the same over internal faces only (pressure: no boundary values; built on first
           use, Minv itself on a mesh without boundary faces)
  Ninv     per-cell inverse of sum_f A_f N_f N_f^T (A.6 reconstruction)
(the three matrices symmetric, stored packed (n, 6): ``ufvm.fv.kernels.SYM``, ``Geometry.full``)
Index arrays stay in the mesh's integer type (int32 below 2^31 entries); |d_f| and the d-N
angles are not kept (issue 18, memory: ``dlen``, ``nonorth_deg`` recompute them).

Operators:
  grad(phi, phib)           least-squares cell gradient, exact for linear phi (with exact phib)
  grad_int(phi)             the same without boundary faces (pseudo-inverse where deficient)
  reconstruct(gN)           A.6: cell gradient from face-normal gradients
  face_mean(phi, phib)      arithmetic-mean face interpolation (Mahesh et al. 2004)
  face_normal(u, ub)        u_N = mean(u) . N  (A.4 interpolation)
  div(flux)                 sum_f s_cf flux_f   (not divided by volume)
  snGrad(phi, phib, g)      face-normal gradient (phi_nb - phi_c)/dn + k . mean(g)  (A.4 +
                            deferred correction; g=None gives the plain two-point A.4)
  face_recon(uN)            cell vectors from face-normal components: quadratic (or linear)
                            least-squares fit over the faces of two cell rings, exact for
                            quadratic fields (built on first use; docs/decisions.md "cell
                            velocity from the face velocities")
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from ufvm.fv import kernels as K


def _as_index(a):
    """A contiguous integer index array in its own type (int32 or int64), never a copy to widen it."""
    a = np.asarray(a)
    if a.dtype not in (np.int32, np.int64):
        a = a.astype(np.int64)
    return np.ascontiguousarray(a)


def _as2d(a):
    a = np.asarray(a, float)
    return a[:, None] if a.ndim == 1 else a


class Geometry:
    """Per-mesh precomputed operator data (see module docstring)."""

    def __init__(self, mesh):
        m = mesh
        self.mesh = m
        self.n = m.n_cells
        self.F = m.n_faces
        self.ni = m.n_internal
        # index arrays in the mesh's own integer type (int32 below 2^31 entries: no int64 copies)
        self.owner = _as_index(m.face_owner)
        self.neigh = _as_index(m.face_neighbour)
        self.cfp = _as_index(m.cell_face_ptr)
        self.cfi = _as_index(m.cell_face_idx)
        self.cfs = np.ascontiguousarray(m.cell_face_sign)  # int8 +1/-1 (the kernels' s * x is exact)
        self.area = np.ascontiguousarray(m.face_area, dtype=np.float64)
        self.normal = np.ascontiguousarray(m.face_normal, dtype=np.float64)
        self.volume = np.ascontiguousarray(m.cell_volume, dtype=np.float64)
        self.d = np.ascontiguousarray(m.face_delta())
        self.dn = np.einsum("fi,fi->f", self.d, self.normal)
        if np.any(self.dn <= 0):
            bad = int(np.argmin(self.dn))
            raise ValueError(f"face {bad}: centroid distance . normal = {self.dn[bad]:.3e} <= 0 (inverted or badly skewed cell)")
        # what set-up needs but the operators do not read is not kept (issue 18, memory): |d|,
        # the angles (their maximum is), the skewness vectors and k (built on first use, the
        # same arithmetic: ``rskew``, ``kvec``, ``nonorth_deg``)
        dlen = np.linalg.norm(self.d, axis=1)
        self.nonorth_deg_max = float(self._angles(dlen).max())
        rs = self._skew_vectors()
        self.skewed = bool(np.max(np.linalg.norm(rs, axis=1) / dlen) > 1e-8)
        del rs
        self.w = self.area / dlen**2
        del dlen
        nb_ = self.F - self.ni
        self.all_bnd = np.ones(nb_, dtype=np.bool_)
        self.no_bnd = np.zeros(nb_, dtype=np.bool_)
        self.Minv = self._pinv(K.lsq_cell_matrix(self.cfp, self.cfi, self.cfs, self.owner, self.neigh, self.d, self.w, self.all_bnd, self.ni, self.n))
        if nb_ == 0:
            # no boundary face (periodic box): the internal-face matrix is the same one
            self.Minv_int = self.Minv
        # A.6 normal matrix sum A N N^T: same kernel with d := N, w := A
        self.Ninv = self._pinv(K.lsq_cell_matrix(self.cfp, self.cfi, self.cfs, self.owner, self.neigh, self.normal, self.area, self.all_bnd, self.ni, self.n))

    def _angles(self, dlen):
        """Non-orthogonality angle between d and N per face [deg]."""
        return np.degrees(np.arccos(np.clip(self.dn / dlen, -1, 1)))

    def _skew_vectors(self):
        """Face centroid minus the midpoint of the two centroids (zero on boundary faces)."""
        mid = self.mesh.cell_centroid[self.owner] + 0.5 * self.d
        r = self.mesh.face_centroid - mid
        r[self.ni :] = 0.0
        return r

    @cached_property
    def Minv_int(self):
        """Pseudo-inverse of the least-squares matrix over internal faces only (built on first use)."""
        return self._pinv(K.lsq_cell_matrix(self.cfp, self.cfi, self.cfs, self.owner, self.neigh, self.d, self.w, self.no_bnd, self.ni, self.n))

    @cached_property
    def kvec(self):
        """k_f = N_f - d_f / dn_f, the non-orthogonal part (built on first use)."""
        return self.normal - self.d / self.dn[:, None]

    @cached_property
    def rskew(self):
        """Skewness vectors x_f - x_mid, zero on boundary faces (built on first use)."""
        return self._skew_vectors()

    @property
    def dlen(self):
        """|d_f| (computed on each use)."""
        return np.linalg.norm(self.d, axis=1)

    @property
    def nonorth_deg(self):
        """Non-orthogonality angle between d and N per face [deg] (computed on each use)."""
        return self._angles(self.dlen)

    @staticmethod
    def _pinv(M):
        """The pseudo-inverses, packed (n, 6) (``ufvm.fv.kernels.SYM``; ``full`` unpacks)."""
        out = np.empty((M.shape[0], 6))
        K.inv3_sym_pinv(M, out)
        return out

    @staticmethod
    def full(M6):
        """(n, 3, 3) matrices from the packed (n, 6) ``Minv``, ``Minv_int``, ``Ninv``."""
        return M6[:, K.SYM]

    #: largest d-N angle [deg] still counted as orthogonal: round-off of the centroids of
    #: split-box prisms reaches 1.5e-6 deg, the least non-orthogonal gmsh Delaunay face is far
    #: above (docs/decisions.md "relaxed face velocity on non-orthogonal cells")
    ORTHOGONAL_DEG = 1e-4

    @property
    def orthogonal(self) -> bool:
        return self.nonorth_deg_max < self.ORTHOGONAL_DEG

    # ---------------------------------------------------------------- operators
    def grad(self, phi, phib):
        """LSQ gradient (n,) -> (n,3) or (n,k) -> (n,k,3), boundary values phib (F-ni[,k])."""
        p2 = _as2d(phi)
        pb = _as2d(phib)
        g = K.lsq_grad(self.cfp, self.cfi, self.cfs, self.owner, self.neigh, self.d, self.w, self.Minv, p2, pb, self.all_bnd, self.ni)
        return g[:, 0, :] if np.ndim(phi) == 1 else g

    def grad_int(self, phi):
        """LSQ gradient from neighbour cells only (no boundary values)."""
        p2 = _as2d(phi)
        pb = np.zeros((self.F - self.ni, p2.shape[1]))
        g = K.lsq_grad(self.cfp, self.cfi, self.cfs, self.owner, self.neigh, self.d, self.w, self.Minv_int, p2, pb, self.no_bnd, self.ni)
        return g[:, 0, :] if np.ndim(phi) == 1 else g

    def set_reconstruct_faces(self, use_bnd):
        """Restrict the A.6 reconstruction to internal faces plus the boundary faces where
        ``use_bnd`` (F-ni,) bool is True (faces with a known face-normal gradient)."""
        self.Ninv = self._pinv(K.lsq_cell_matrix(self.cfp, self.cfi, self.cfs, self.owner, self.neigh, self.normal,
                                                 np.where(np.concatenate([np.ones(self.ni, bool), use_bnd]), self.area, 0.0),
                                                 self.all_bnd, self.ni, self.n))
        self._rec_area = np.where(np.concatenate([np.ones(self.ni, bool), use_bnd]), self.area, 0.0)

    def reconstruct(self, gN):
        """A.6: cell gradient from face-normal gradients gN (F,) -> (n,3) or (F,k) -> (n,k,3)."""
        g = K.normal_grad_reconstruct(self.cfp, self.cfi, self.cfs, getattr(self, "_rec_area", self.area), self.normal, self.Ninv, _as2d(gN))
        return g[:, 0, :] if np.ndim(gN) == 1 else g

    def face_mean(self, phi, phib):
        out = K.face_mean(self.owner, self.neigh, _as2d(phi), _as2d(phib), self.ni)
        return out[:, 0] if np.ndim(phi) == 1 else out

    def face_normal(self, u, ub):
        """Face-normal component of the arithmetic-mean face vector, boundary value on boundary."""
        return K.face_normal_dot(self.owner, self.neigh, np.ascontiguousarray(u), np.ascontiguousarray(ub), self.normal, self.ni)

    def div(self, flux):
        """Cell sums sum_f s_cf flux_f (flux out of the owner); (F,) -> (n,), (F,k) -> (n,k)."""
        out = K.cell_sum(self.cfp, self.cfi, self.cfs, _as2d(flux))
        return out[:, 0] if np.ndim(flux) == 1 else out

    def snGrad(self, phi, phib=None, gcell=None):
        """Face-normal gradient along +N_f: internal (phi_nb - phi_own)/dn, boundary
        (phib - phi_own)/dn (0 where phib is None), plus k_f . mean(gcell) if gcell is given."""
        phi = np.asarray(phi, float)
        g = np.zeros(self.F)
        ni = self.ni
        g[:ni] = (phi[self.neigh[:ni]] - phi[self.owner[:ni]]) / self.dn[:ni]
        if phib is not None:
            g[ni:] = (phib - phi[self.owner[ni:]]) / self.dn[ni:]
        if gcell is not None:
            g += self.corr(gcell)
        return g

    def skew_corr(self, gcell):
        """r_f . mean(grad) on every face (r_f = x_f - x_mid; zero on boundary faces)."""
        g3 = gcell[:, None, :] if gcell.ndim == 2 else gcell
        out = K.face_grad_corr(self.owner, self.neigh, self.rskew, np.ascontiguousarray(g3), self.ni)
        return out[:, 0] if gcell.ndim == 2 else out

    def face_recon(self, uN, use_bnd=None, quadratic=True):
        """Cell vectors (n,3) from face-normal components uN (F,): u_c = a of the weighted
        least-squares fit u(x) = a + B (x - x_c) [+ Q(x - x_c, x - x_c)/2 if ``quadratic``] to
        uN at the face centroids of the cells within two rings (three where two cannot
        determine the linear fit; periodic images placed by face_shift; weights |x_f - x_c|^-2).
        Exact for linear (quadratic) fields on any cell, so second (third) order pointwise on
        irregular cells, where A.6 (sum A N N^T)^-1 sum A N uN is exact only for constant
        fields.  The quadratic fit falls back to the linear one where the stencil cannot
        determine it.  ``use_bnd`` (F-ni,) bool: the boundary faces that take part (default
        all).  Stencil and weights are built on first use per choice."""
        key = (bool(quadratic), None if use_bnd is None else np.asarray(use_bnd, bool).tobytes())
        cache = self.__dict__.setdefault("_recon", {})
        if key not in cache:
            m = self.mesh
            use = np.ones(self.F, np.bool_)
            if use_bnd is not None:
                use[self.ni:] = np.asarray(use_bnd, bool)
            hc = np.cbrt(self.volume)
            args = (self.cfp, self.cfi, self.cfs, self.owner, self.neigh, self.ni,
                    np.ascontiguousarray(m.face_centroid, dtype=np.float64),
                    np.ascontiguousarray(m.face_shift, dtype=np.float64),
                    np.ascontiguousarray(m.cell_centroid, dtype=np.float64), self.d)
            # two rings; three where two cannot determine the linear fit (corner cells of tet
            # boxes).  Where two rings cannot determine the quadratic fit (cells at walls) the
            # linear one is used: three one-sided rings there were measured worse (Lamb-Oseen
            # on the small cylinder mesh: L2 error 4.45e-4 against 2.64e-4)
            rings = np.full(self.n, 2, np.int64)
            st = K.face_recon_stencil(*args, rings)
            W, rl, rq = K.face_recon_weights(*st, self.normal, hc, use, bool(quadratic))
            short = rl < 12
            if short.any():
                rings[short] = 3
                st = K.face_recon_stencil(*args, rings)
                W, rl, rq = K.face_recon_weights(*st, self.normal, hc, use, bool(quadratic))
            cache[key] = (st[0], st[1], W)
        ptr, idx, W = cache[key]
        return K.face_recon_apply(ptr, idx, W, np.ascontiguousarray(uN, dtype=np.float64))

    def corr(self, gcell):
        """Deferred non-orthogonal correction k_f . mean(grad) on every face; (n,3) -> (F,)
        or (n,k,3) -> (F,k)."""
        g3 = gcell[:, None, :] if gcell.ndim == 2 else gcell
        out = K.face_grad_corr(self.owner, self.neigh, self.kvec, np.ascontiguousarray(g3), self.ni)
        return out[:, 0] if gcell.ndim == 2 else out
