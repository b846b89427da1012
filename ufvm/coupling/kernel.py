"""Lagrangian -> Eulerian Gaussian kernel, eqs A.9-A.11 of Finn, Shams & Apte (2010).

For bubble b at x_b with width sigma_b (eq. A.9)

    G(x, x_b) = exp(-|x - x_b|^2 / (2 sigma_b^2)) / (sigma_b sqrt(2 pi))^3

is evaluated at the cell centroids x_c within the cutoff radius R_b = ``cutoff`` sigma_b
(cells found on a cell list of the centroids, built once per mesh) and normalised
discretely as eq. A.10 over the cells it reaches:

    w_bc = V_c G(x_c, x_b) / sum_c' V_c' G(x_c', x_b),        sum_c w_bc = 1 exactly.

``w_bc`` ("V_cv G" with the normalised G) gives both Eulerian fields of the coupling
(:class:`KernelWeights`: its ``scatter`` runs one fused numba pass straight into the cell
array, bitwise the product with the CSR, which is built only where asked for):

    Theta_l,c = 1 - sum_b V_b w_bc / V_c                      (eq. A.11)
    f_c       = - sum_b w_bc F_b / V_c                        (eq. 13, force density N/m^3)

so that sum_c V_c (1 - Theta_l,c) = sum_b V_b and sum_c V_c f_c = -sum_b F_b to round-off,
wherever the bubbles are (see docs/equations_coupling.md).

Periodicity: the mesh's periodic translations t_p (``mesh.periodic[pair]["translation"]``)
give the image points x_b + sum_p k_p t_p, k_p in {-K..K} (K = 1 unless the cutoff exceeds a
period); the distance of a cell reached through an image is measured to that image.  Images
whose cutoff ball misses the domain's bounding box are not queried.  A cell reached through
two images (period shorter than 2 R) gets both contributions (the periodic kernel sum).

Walls: only cells inside the domain exist, so the kernel is truncated at walls and A.10
renormalises it (the bubble's volume and force are kept, pushed into the domain).

Taper (``taper``): "shift" (default) uses G - G(R_b) inside the ball, so a cell enters the
kernel with weight 0 and Theta_l, f are continuous in x_b; "none" is the hard cut of A.9.

Width (``unit``): "cells" - sigma_b = width * h(x_b), h the local cell size (default
``cell_size="smooth"``: a continuous average of V^(1/3) over the 12 nearest centroids, equal to
V^(1/3) on uniform meshes; ``"cell"``: V^(1/3) of the bubble's cell); "m" - absolute;
"diameters" - sigma_b = width * d_b.  Default: 1 cell (docs/decisions.md, "Coupling").  A kernel
narrower than ``min_ratio`` h_b (h_b = V^(1/3) of the bubble's own cell) puts nearly all of
the bubble in one cell and raises :class:`KernelWidthError` naming the bubble.
"""

from __future__ import annotations

import itertools
import math

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

from ufvm.errors import CaseError, NonFiniteError

WIDTH_UNITS = ("m", "cells", "diameters")
DEFAULT_WIDTH = 1.0  # sigma = 1 local cell size (docs/decisions.md "Coupling kernel width")
DEFAULT_UNIT = "cells"
DEFAULT_CUTOFF = 3.0  # cutoff radius in sigma: exp(-9/2) = 1.1e-2 of the peak is dropped
TAPERS = ("shift", "none")
CELL_SIZES = ("smooth", "cell")  # h for unit "cells": smoothed (continuous) or the bubble's cell
DEFAULT_CELL_SIZE = "smooth"
SMOOTH_K = 12  # centroids in the smoothed cell size
DEFAULT_TAPER = "shift"
MIN_RATIO = 0.5  # sigma / h below this: the kernel is (nearly) one cell, see decisions.md

_INV_SQRT_2PI3 = 1.0 / (2.0 * math.pi) ** 1.5


class KernelWidthError(CaseError):
    """The Gaussian kernel is narrower than the mesh can represent (sigma < min_ratio h)."""

    def __init__(self, message: str, *, bubble: int, bubble_id: int, position, ratio: float,
                 min_ratio: float, key: str = "bubbles.kernel_width"):
        self.bubble = int(bubble)
        self.bubble_id = int(bubble_id)
        self.position = tuple(float(v) for v in position)
        self.ratio = float(ratio)
        self.min_ratio = float(min_ratio)
        super().__init__(message, key=key)


# ------------------------------------------------------------------------ the sparse result
class KernelWeights:
    """Kernel weights of bubbles ``x`` (row i = cloud index ``rows[i]``): as CSR, bubble i
    reaches cells ``cell[ptr[i]:ptr[i+1]]`` (sorted, unique) with weights ``w`` = V_c G (sum 1
    per row).

    The CSR (``ptr``, ``cell``, ``w``) is built on first use only.  :meth:`scatter` without it
    runs one fused pass (:func:`_deposit`: ball query, A.9 weights, A.10 normalisation, images
    merged, scattered straight into the cell array) that gives bitwise the CSR product: every
    (row, cell) weight is summed in the same order and each cell receives its rows in ascending
    row order (issue 18: building the CSR cost ~130 ns per entry at 1e4 bubbles, its one
    product ~5)."""

    def __init__(self, ptr, cell, w, rows, sigma, h, home, mass, m1, x, n_cells, kernel=None):
        self._ptr, self._cell, self._w = ptr, cell, w
        self.rows = rows  # (nb,) index of each row in the cloud arrays
        self.sigma = sigma  # (nb,) kernel width [m]
        self.h = h  # (nb,) local cell size V^(1/3) of the bubble's cell [m]
        self.home = home  # (nb,) the bubble's cell (given or nearest centroid)
        # mass (nb,): sum_c V_c G before normalisation (inside: 0.89 shift / 0.97 none taper at
        # 3 sigma; about half of that on a wall); m1 (nb, 3): sum_c w_bc (x_c - x_b), offset of
        # the discrete kernel centroid
        self._mass, self._m1 = mass, m1
        self.x = x  # (nb, 3) bubble positions used (wrapped into the periodic box)
        self.n_cells = int(n_cells)
        self._kernel = kernel  # the GaussianKernel that builds the CSR / runs the fused pass

    def __repr__(self) -> str:
        return (f"KernelWeights({self.n_bubbles} bubbles, {self.n_cells} cells, "
                f"CSR {'built' if self._ptr is not None else 'not built'})")

    # -- the CSR, built on first use -------------------------------------------------------
    def _build(self):
        if self._ptr is None:
            self._ptr, self._cell, self._w, self._mass, self._m1 = self._kernel._csr(self.x, self.sigma, self.home)

    @property
    def ptr(self) -> np.ndarray:  # (nb+1,) int64
        self._build()
        return self._ptr

    @property
    def cell(self) -> np.ndarray:  # (nnz,) int64
        self._build()
        return self._cell

    @property
    def w(self) -> np.ndarray:  # (nnz,) float64, normalised V_c G (A.10)
        self._build()
        return self._w

    @property
    def mass(self) -> np.ndarray:
        if self._mass is None:
            self._fused(np.zeros((self.n_bubbles, 0)))
        return self._mass

    @property
    def m1(self) -> np.ndarray:
        if self._m1 is None:
            self._fused(np.zeros((self.n_bubbles, 0)))
        return self._m1

    @property
    def n_bubbles(self) -> int:
        return int(self.rows.shape[0])

    @property
    def nnz(self) -> int:
        return int(self.cell.shape[0])

    def row_of_entry(self) -> np.ndarray:
        """(nnz,) row index of every entry."""
        return np.repeat(np.arange(self.n_bubbles), np.diff(self.ptr))

    def row_sums(self) -> np.ndarray:
        return np.add.reduceat(self.w, self.ptr[:-1]) if self.nnz else np.zeros(self.n_bubbles)

    def max_fraction(self) -> np.ndarray:
        """(nb,) largest single-cell weight of each bubble (1 = the kernel is one cell)."""
        return np.maximum.reduceat(self.w, self.ptr[:-1]) if self.nnz else np.zeros(self.n_bubbles)

    def _fused(self, q2: np.ndarray) -> np.ndarray:
        out, mass, m1 = self._kernel._deposit(self.x, self.sigma, self.home, q2)
        self._mass, self._m1 = mass, m1
        return out

    def scatter(self, q: np.ndarray) -> np.ndarray:
        """sum_b w_bc q_b for per-row values q (nb,) or (nb, k) -> (n_cells,) or (n_cells, k).
        An integral quantity per cell (divide by V_c for a density)."""
        q = np.asarray(q, dtype=np.float64)
        scalar = q.ndim == 1
        q2 = np.ascontiguousarray(q[:, None] if scalar else q)
        if self._ptr is None and self._kernel is not None:
            out = self._fused(q2)
        else:
            out = np.zeros((self.n_cells, q2.shape[1]))
            _scatter(self._ptr, self._cell, self._w, q2, out)
        return out[:, 0] if scalar else out

    def gather(self, phi: np.ndarray) -> np.ndarray:
        """sum_c w_bc phi_c: kernel interpolation of cell values (n_cells,) or (n_cells, k)
        to the bubbles -> (nb,) or (nb, k)."""
        phi = np.asarray(phi, dtype=np.float64)
        scalar = phi.ndim == 1
        p2 = np.ascontiguousarray(phi[:, None] if scalar else phi)
        out = np.zeros((self.n_bubbles, p2.shape[1]))
        _gather(self.ptr, self.cell, self.w, p2, out)
        return out[:, 0] if scalar else out


@nb.njit(cache=True)
def _scatter(ptr, cell, w, q, out):
    for i in range(ptr.shape[0] - 1):
        for j in range(ptr[i], ptr[i + 1]):
            c = cell[j]
            for k in range(q.shape[1]):
                out[c, k] += w[j] * q[i, k]


@nb.njit(cache=True)
def _gather(ptr, cell, w, phi, out):
    for i in range(ptr.shape[0] - 1):
        for j in range(ptr[i], ptr[i + 1]):
            c = cell[j]
            for k in range(phi.shape[1]):
                out[i, k] += w[j] * phi[c, k]


@nb.njit(cache=True)
def _raw_weights(qbub, qcell, qshift, x, shifts, sigma, centroid, volume, gcut, g, r):
    """Unnormalised V_c (G - gcut G(0)) for every (query, cell) entry (gcut = exp(-cutoff^2/2)
    for the continuous "shift" taper, 0 for the hard cut), and r = x_c - (x_b + s)."""
    for e in range(qbub.shape[0]):
        b = qbub[e]
        c = qcell[e]
        s = qshift[e]
        d2 = 0.0
        for k in range(3):
            rk = centroid[c, k] - (x[b, k] + shifts[s, k])
            r[e, k] = rk
            d2 += rk * rk
        sg = sigma[b]
        val = math.exp(-0.5 * d2 / (sg * sg)) - gcut
        if val < 0.0:
            val = 0.0
        g[e] = volume[c] * _INV_SQRT_2PI3 / (sg * sg * sg) * val


@nb.njit(cache=True)
def _assemble(qbub, qcell, w, nrows, ncells):
    """CSR by row with the cells of a row ascending and duplicates (a cell reached through two
    periodic images) merged: two stable counting sorts (by cell, then by row; O(entries +
    cells), no per-row sort), then one merging pass.  Duplicates are summed in entry order."""
    ne = qbub.shape[0]
    # pass 1: stable counting sort by cell
    cnt = np.zeros(ncells + 1, np.int64)
    for e in range(ne):
        cnt[qcell[e] + 1] += 1
    for c in range(ncells):
        cnt[c + 1] += cnt[c]
    o1 = np.empty(ne, np.int64)
    for e in range(ne):
        c = qcell[e]
        o1[cnt[c]] = e
        cnt[c] += 1
    # pass 2: stable counting sort by row
    rc = np.zeros(nrows + 1, np.int64)
    for e in range(ne):
        rc[qbub[e] + 1] += 1
    for i in range(nrows):
        rc[i + 1] += rc[i]
    pos = rc[:-1].copy()
    o2 = np.empty(ne, np.int64)
    for t in range(ne):
        e = o1[t]
        b = qbub[e]
        o2[pos[b]] = e
        pos[b] += 1
    # merge
    ptr = np.zeros(nrows + 1, np.int64)
    out_c = np.empty(ne, np.int64)
    out_w = np.empty(ne, np.float64)
    k = 0
    for i in range(nrows):
        last = -1
        for t in range(rc[i], rc[i + 1]):
            e = o2[t]
            if qcell[e] == last:
                out_w[k - 1] += w[e]
            else:
                out_c[k] = qcell[e]
                out_w[k] = w[e]
                last = qcell[e]
                k += 1
        ptr[i + 1] = k
    return ptr, out_c[:k].copy(), out_w[:k].copy()


@nb.njit(cache=True)
def _bin_cells(centroid, lo, size, nbin):
    """Cell list: the cells of every bin of a uniform grid over the centroids (CSR by bin,
    ascending cell id within a bin)."""
    n = centroid.shape[0]
    key = np.empty(n, np.int64)
    for c in range(n):
        k = 0
        for a in range(3):
            j = int((centroid[c, a] - lo[a]) / size[a])
            j = min(max(j, 0), nbin[a] - 1)
            k = k * nbin[a] + j
        key[c] = k
    nb_tot = nbin[0] * nbin[1] * nbin[2]
    ptr = np.zeros(nb_tot + 1, np.int64)
    for c in range(n):
        ptr[key[c] + 1] += 1
    for k in range(nb_tot):
        ptr[k + 1] += ptr[k]
    pos = ptr[:-1].copy()
    cells = np.empty(n, np.int64)
    for c in range(n):
        cells[pos[key[c]]] = c
        pos[key[c]] += 1
    return ptr, cells


@nb.njit(cache=True, inline="always")
def _box_gap2(q0, q1, q2, blo, bhi):
    """Squared distance from the point (q0, q1, q2) to the box [blo, bhi] (0 inside): a
    periodic image of a bubble farther than its kernel radius from the mesh is skipped."""
    g2 = 0.0
    for a, qa in ((0, q0), (1, q1), (2, q2)):
        gap = max(max(blo[a] - qa, qa - bhi[a]), 0.0)
        g2 += gap * gap
    return g2


@nb.njit(cache=True)
def _ball_query(x, R, shifts, blo, bhi, centroid, glo, size, nbin, bptr, bcells, fill, qbub, qcell, qshift):
    """Every (bubble, cell, image) with |x_c - (x_b + s)| <= R_b: images s (shift 0 first) whose
    ball reaches the box [blo, bhi]; cells from the bins the ball overlaps.  ``fill`` False:
    count only (returns the total); True: write the entries (shift-major, then bubble, then
    bin order, ascending cell id within a bin)."""
    tot = 0
    for si in range(shifts.shape[0]):
        for b in range(x.shape[0]):
            q0 = x[b, 0] + shifts[si, 0]
            q1 = x[b, 1] + shifts[si, 1]
            q2 = x[b, 2] + shifts[si, 2]
            r = R[b]
            if si > 0:
                if _box_gap2(q0, q1, q2, blo, bhi) > r * r:
                    continue
            i0 = max(int(math.floor((q0 - r - glo[0]) / size[0])), 0)
            i1 = min(int(math.floor((q0 + r - glo[0]) / size[0])), nbin[0] - 1)
            j0 = max(int(math.floor((q1 - r - glo[1]) / size[1])), 0)
            j1 = min(int(math.floor((q1 + r - glo[1]) / size[1])), nbin[1] - 1)
            k0 = max(int(math.floor((q2 - r - glo[2]) / size[2])), 0)
            k1 = min(int(math.floor((q2 + r - glo[2]) / size[2])), nbin[2] - 1)
            r2 = r * r
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    for k in range(k0, k1 + 1):
                        bn = (i * nbin[1] + j) * nbin[2] + k
                        for t in range(bptr[bn], bptr[bn + 1]):
                            c = bcells[t]
                            d0 = centroid[c, 0] - q0
                            d1 = centroid[c, 1] - q1
                            d2 = centroid[c, 2] - q2
                            if d0 * d0 + d1 * d1 + d2 * d2 <= r2:
                                if fill:
                                    qbub[tot] = b
                                    qcell[tot] = c
                                    qshift[tot] = si
                                tot += 1
    return tot


@nb.njit(cache=True)
def _bin_boxes(bcent, bptr):
    """(nbins, 3) lower and upper corners of the centroids of every bin (+inf / -inf: empty)."""
    nbt = bptr.shape[0] - 1
    lo = np.full((nbt, 3), np.inf)
    hi = np.full((nbt, 3), -np.inf)
    for bn in range(nbt):
        for t in range(bptr[bn], bptr[bn + 1]):
            for a in range(3):
                lo[bn, a] = min(lo[bn, a], bcent[t, a])
                hi[bn, a] = max(hi[bn, a], bcent[t, a])
    return lo, hi


@nb.njit(cache=True)
def _deposit(x, R, sigma, home, shifts, blo, bhi, volume, centroid, glo, size, nbin, bptr, bcells, bcent,
             bin_lo, bin_hi, gcut, q, out, mass, m1, slot, upto=4):
    """out[c, :] += sum_b w_bc q[b, :], mass and m1 of every bubble, in one pass per bubble
    (row order) without the CSR (``upto`` < 4 stops every bubble after that stage, for the
    benchmark's breakdown, benchmarks/bench_bubbles.py):

    1. the entries of :func:`_ball_query` in its order (images in shift order, then bins,
       then cells; ``bcent`` = centroid[bcells], the centroids in bin order); a bin whose
       centroids' box [bin_lo, bin_hi] lies beyond the cutoff is skipped (its distances,
       rounded, are no smaller than the box's: it has no entry);
    2. the weights of :func:`_raw_weights` (exp in a loop of its own) and the A.10 mass
       summed in entry order;
    3. w = g / mass, zero weights dropped, m1 = sum w (x_c - x_b) in entry order, a cell
       reached through two images merged (summed in entry order; ``slot`` (n_cells,) all -1
       on entry, restored);
    4. out[c, k] += w_bc q[b, k], so every cell gets its rows in ascending row order.

    The arithmetic and its order are those of the CSR path (GaussianKernel._csr, then
    KernelWeights.scatter), so ``out``, ``mass`` and ``m1`` are bitwise its results.  A bubble
    without a centroid within the cutoff goes to its home cell with weight 1 (mass 0)."""
    nbub = x.shape[0]
    nsh = shifts.shape[0]
    ncol = q.shape[1]
    n1 = nbin[1]
    n2 = nbin[2]
    # the bins of every (bubble, image) (-1: the image's ball misses the box) and the
    # buffers' size: the most candidates (cells of the bins) of one bubble
    rng = np.empty((nbub, nsh, 6), np.int64)
    cap = 1
    for b in range(nbub):
        r = R[b]
        m = 0
        for si in range(nsh):
            q0 = x[b, 0] + shifts[si, 0]
            q1 = x[b, 1] + shifts[si, 1]
            q2 = x[b, 2] + shifts[si, 2]
            if si > 0:
                if _box_gap2(q0, q1, q2, blo, bhi) > r * r:
                    rng[b, si, 0] = -1
                    continue
            i0 = max(int(math.floor((q0 - r - glo[0]) / size[0])), 0)
            i1 = min(int(math.floor((q0 + r - glo[0]) / size[0])), nbin[0] - 1)
            j0 = max(int(math.floor((q1 - r - glo[1]) / size[1])), 0)
            j1 = min(int(math.floor((q1 + r - glo[1]) / size[1])), n1 - 1)
            k0 = max(int(math.floor((q2 - r - glo[2]) / size[2])), 0)
            k1 = min(int(math.floor((q2 + r - glo[2]) / size[2])), n2 - 1)
            if i0 > i1 or j0 > j1 or k0 > k1:
                rng[b, si, 0] = -1
                continue
            rng[b, si, 0] = i0
            rng[b, si, 1] = i1
            rng[b, si, 2] = j0
            rng[b, si, 3] = j1
            rng[b, si, 4] = k0
            rng[b, si, 5] = k1
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    bn = (i * n1 + j) * n2
                    m += bptr[bn + k1 + 1] - bptr[bn + k0]
        cap = max(cap, m)
    et = np.empty(cap, np.int64)  # entry: position in the bin order, then its cell
    eg = np.empty(cap)  # squared distance, then exp(-d^2 / 2 sigma^2), then the weight g
    er = np.empty((cap, 3))  # x_c - (x_b + s)
    uc = np.empty(cap, np.int64)  # the row's cells (images merged) and their weights
    uw = np.empty(cap)
    for b in range(nbub):
        n = 0
        r = R[b]
        r2 = r * r
        sg = sigma[b]
        s2 = sg * sg
        s3 = sg * sg * sg
        for si in range(nsh):
            if rng[b, si, 0] < 0:
                continue
            q0 = x[b, 0] + shifts[si, 0]
            q1 = x[b, 1] + shifts[si, 1]
            q2 = x[b, 2] + shifts[si, 2]
            for i in range(rng[b, si, 0], rng[b, si, 1] + 1):
                for j in range(rng[b, si, 2], rng[b, si, 3] + 1):
                    for k in range(rng[b, si, 4], rng[b, si, 5] + 1):
                        bn = (i * n1 + j) * n2 + k
                        h0 = max(max(bin_lo[bn, 0] - q0, q0 - bin_hi[bn, 0]), 0.0)
                        h1 = max(max(bin_lo[bn, 1] - q1, q1 - bin_hi[bn, 1]), 0.0)
                        h2 = max(max(bin_lo[bn, 2] - q2, q2 - bin_hi[bn, 2]), 0.0)
                        if h0 * h0 + h1 * h1 + h2 * h2 > r2:
                            continue
                        for t in range(bptr[bn], bptr[bn + 1]):
                            d0 = bcent[t, 0] - q0
                            d1 = bcent[t, 1] - q1
                            d2 = bcent[t, 2] - q2
                            dd = d0 * d0 + d1 * d1 + d2 * d2
                            if dd <= r2:
                                et[n] = t
                                eg[n] = dd
                                er[n, 0] = d0
                                er[n, 1] = d1
                                er[n, 2] = d2
                                n += 1
        if upto < 2:
            continue
        for e in range(n):
            eg[e] = math.exp(-0.5 * eg[e] / s2)
        ms = 0.0
        for e in range(n):
            c = bcells[et[e]]
            et[e] = c
            val = eg[e] - gcut
            if val < 0.0:
                val = 0.0
            g = volume[c] * _INV_SQRT_2PI3 / s3 * val
            eg[e] = g
            ms += g
        if upto < 3:
            continue
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        nu = 0
        if not ms > 0.0:
            # no centroid within the cutoff: the sigma -> 0 limit of A.10, all in the home cell
            mass[b] = 0.0
            c = home[b]
            a0 += centroid[c, 0] - x[b, 0]
            a1 += centroid[c, 1] - x[b, 1]
            a2 += centroid[c, 2] - x[b, 2]
            uc[0] = c
            uw[0] = 1.0
            nu = 1
        else:
            mass[b] = ms
            for e in range(n):
                wn = eg[e] / ms
                if wn > 0.0:  # cells exactly on the tapered edge carry nothing
                    a0 += wn * er[e, 0]
                    a1 += wn * er[e, 1]
                    a2 += wn * er[e, 2]
                    c = et[e]
                    u = slot[c]
                    if u < 0:
                        slot[c] = nu
                        uc[nu] = c
                        uw[nu] = wn
                        nu += 1
                    else:
                        uw[u] += wn
        m1[b, 0] = a0
        m1[b, 1] = a1
        m1[b, 2] = a2
        if upto < 4:
            for u in range(nu):
                slot[uc[u]] = -1
            continue
        for u in range(nu):
            c = uc[u]
            slot[c] = -1
            for k in range(ncol):
                out[c, k] += uw[u] * q[b, k]

@nb.njit(cache=True)
def _nearest(x, glo, size, nbin, bptr, bcells, bcent, bin_lo, bin_hi, home, near_tie):
    """Nearest centroid of every point over the cell list: home[p] and near_tie[p] (another
    centroid within 1e-12 relative of the nearest squared distance: the caller asks the
    KD-tree, whose rounding may order the two differently).  The point's bin first, then the
    bins around it not farther than the best so far, widened until the bins scanned cover the
    ball of the nearest distance."""
    n0, n1, n2 = nbin[0], nbin[1], nbin[2]
    tie = 1e-12
    for p in range(x.shape[0]):
        q0, q1, q2 = x[p, 0], x[p, 1], x[p, 2]
        c0 = min(max(int(math.floor((q0 - glo[0]) / size[0])), 0), n0 - 1)
        c1 = min(max(int(math.floor((q1 - glo[1]) / size[1])), 0), n1 - 1)
        c2 = min(max(int(math.floor((q2 - glo[2]) / size[2])), 0), n2 - 1)
        rho = 1
        best = np.inf
        second = np.inf
        bc = -1
        while True:
            i0, i1 = max(c0 - rho, 0), min(c0 + rho, n0 - 1)
            j0, j1 = max(c1 - rho, 0), min(c1 + rho, n1 - 1)
            k0, k1 = max(c2 - rho, 0), min(c2 + rho, n2 - 1)
            best = np.inf
            second = np.inf
            bc = -1
            for sweep in range(2):  # the point's own bin, then the others
                for i in range(i0, i1 + 1):
                    for j in range(j0, j1 + 1):
                        for k in range(k0, k1 + 1):
                            own = i == c0 and j == c1 and k == c2
                            if own != (sweep == 0):
                                continue
                            bn = (i * n1 + j) * n2 + k
                            h0 = max(max(bin_lo[bn, 0] - q0, q0 - bin_hi[bn, 0]), 0.0)
                            h1 = max(max(bin_lo[bn, 1] - q1, q1 - bin_hi[bn, 1]), 0.0)
                            h2 = max(max(bin_lo[bn, 2] - q2, q2 - bin_hi[bn, 2]), 0.0)
                            if h0 * h0 + h1 * h1 + h2 * h2 > best * (1.0 + 4 * tie):
                                continue
                            for t in range(bptr[bn], bptr[bn + 1]):
                                d0 = bcent[t, 0] - q0
                                d1 = bcent[t, 1] - q1
                                d2 = bcent[t, 2] - q2
                                dd = d0 * d0 + d1 * d1 + d2 * d2
                                if dd < best:
                                    second = best
                                    best = dd
                                    bc = bcells[t]
                                elif dd < second:
                                    second = dd
            whole = i0 == 0 and i1 == n0 - 1 and j0 == 0 and j1 == n1 - 1 and k0 == 0 and k1 == n2 - 1
            if whole:
                break
            if bc >= 0:
                # the bins scanned hold every centroid closer than L to the point (no centroid
                # lies beyond the grid's outer bins)
                L = np.inf
                for a, qa, a0, a1, na in ((0, q0, i0, i1, n0), (1, q1, j0, j1, n1), (2, q2, k0, k1, n2)):
                    if a0 > 0:
                        L = min(L, qa - (glo[a] + a0 * size[a]) - 1e-9 * size[a])
                    if a1 < na - 1:
                        L = min(L, (glo[a] + (a1 + 1) * size[a]) - qa - 1e-9 * size[a])
                if L > 0.0 and best * (1.0 + 8 * tie) < L * L:
                    break
            rho *= 2
        home[p] = bc
        near_tie[p] = second <= best * (1.0 + tie)


# ------------------------------------------------------------------------ the kernel
class GaussianKernel:
    """The A.9 kernel on one mesh (KD-tree and periodic images prepared once)."""

    def __init__(self, mesh, width: float = DEFAULT_WIDTH, unit: str = DEFAULT_UNIT,
                 cutoff: float = DEFAULT_CUTOFF, min_ratio: float = MIN_RATIO,
                 taper: str = DEFAULT_TAPER, cell_size: str = DEFAULT_CELL_SIZE):
        if cell_size not in CELL_SIZES:
            raise CaseError(f"unknown cell size definition {cell_size!r} (one of {', '.join(CELL_SIZES)})")
        self.cell_size = cell_size
        if taper not in TAPERS:
            raise CaseError(f"unknown kernel taper {taper!r} (one of {', '.join(TAPERS)})")
        self.taper = taper
        if unit not in WIDTH_UNITS:
            raise CaseError(f"unknown kernel width unit {unit!r} (one of {', '.join(WIDTH_UNITS)})",
                            key="bubbles.kernel_width_unit")
        if not (width > 0 and math.isfinite(width)):
            raise CaseError(f"kernel width must be > 0, got {width!r}", key="bubbles.kernel_width")
        if not cutoff > 0:
            raise CaseError(f"kernel cutoff must be > 0 sigma, got {cutoff!r}")
        self.mesh = mesh
        self.width = float(width)
        self.unit = unit
        self.cutoff = float(cutoff)
        self.min_ratio = float(min_ratio)
        self.centroid = np.ascontiguousarray(mesh.cell_centroid, dtype=np.float64)
        self.volume = np.ascontiguousarray(mesh.cell_volume, dtype=np.float64)
        self.h = np.cbrt(self.volume)
        # all cells of one size: the smoothed size is h itself (skip the k-NN queries)
        self.uniform = bool(self.h.size and np.ptp(self.h) <= 1e-12 * self.h.max())
        self.tree = cKDTree(self.centroid)
        self.bbox = np.asarray(mesh.bbox, dtype=np.float64)
        # cell list of the centroids (bins of ~2 mean cell sizes) for the ball queries
        n = self.centroid.shape[0]
        if n:
            glo = self.centroid.min(axis=0)
            ext = np.maximum(self.centroid.max(axis=0) - glo, 1e-300)
            bs = 2.0 * float(np.mean(self.h)) if self.h.size else 1.0
            nbin = np.minimum(np.maximum(np.ceil(ext / bs), 1), max(1, int(round(n ** (1 / 3))) * 2)).astype(np.int64)
            self._grid = (glo, np.ascontiguousarray(ext / nbin * (1 + 1e-12)), nbin)
            self._bins = _bin_cells(self.centroid, glo, self._grid[1], nbin)
            self._bin_centroid = np.ascontiguousarray(self.centroid[self._bins[1]])  # in bin order
            self._bin_box = _bin_boxes(self._bin_centroid, self._bins[0])
        self.translations = np.array([np.asarray(v["translation"], dtype=np.float64)
                                      for v in (mesh.periodic or {}).values()]).reshape(-1, 3)

    # -- geometry helpers --------------------------------------------------------------
    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Map points into the periodic box (along each translation whose length equals the
        bounding box extent in that direction); other coordinates unchanged."""
        x = np.array(np.atleast_2d(x), dtype=np.float64)
        lo, hi = self.bbox
        for t in self.translations:
            tt = float(t @ t)
            ext = float(np.abs(hi - lo) @ np.abs(t)) / math.sqrt(tt)
            if abs(ext - math.sqrt(tt)) > 1e-9 * math.sqrt(tt):
                continue  # not a box period: leave to the tracker
            s = np.floor(((x - lo) * t).sum(axis=1) / tt)  # (no BLAS: thread start-up)
            x -= s[:, None] * t
        return x

    def midpoint(self, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
        """Mid positions 0.5 (xa + xb) with xa moved to the periodic image nearest xb (a
        bubble that wrapped during the interval), wrapped into the box."""
        xa = np.array(np.atleast_2d(xa), dtype=np.float64)
        xb = np.asarray(np.atleast_2d(xb), dtype=np.float64)
        for t in self.translations:
            k = np.rint(((xb - xa) * t).sum(axis=1) / float(t @ t))
            xa += k[:, None] * t
        return self.wrap(0.5 * (xa + xb))

    def _shifts(self, rmax: float) -> np.ndarray:
        """All image translations sum_p k_p t_p with |k_p| <= floor(rmax/|t_p|) + 1."""
        if self.translations.shape[0] == 0:
            return np.zeros((1, 3))
        ranges = []
        for t in self.translations:
            kmax = int(math.floor(rmax / math.sqrt(float(t @ t)))) + 1
            ranges.append(range(-kmax, kmax + 1))
        ks = np.array(list(itertools.product(*ranges)), dtype=np.float64)
        s = ks @ self.translations
        order = np.argsort(np.abs(ks).sum(axis=1), kind="stable")  # k = 0 first
        return np.ascontiguousarray(s[order])

    def home_cells(self, x: np.ndarray, cells=None) -> np.ndarray:
        """The bubbles' cells: ``cells`` where given (>= 0), else the nearest centroid."""
        n = x.shape[0]
        home = np.full(n, -1, np.int64) if cells is None else np.array(cells, dtype=np.int64).reshape(n)
        miss = np.flatnonzero(home < 0)
        if miss.size:
            # nearest centroid over the cell list (numba; the KD-tree's query cost ~0.9 us a
            # point at 1e4 bubbles, issue 18), the KD-tree where two are within round-off
            xm = np.ascontiguousarray(x[miss], dtype=np.float64)
            hm = np.empty(miss.size, np.int64)
            tie = np.zeros(miss.size, np.bool_)
            glo, gsize, nbin = self._grid
            _nearest(xm, glo, gsize, nbin, *self._bins, self._bin_centroid, *self._bin_box, hm, tie)
            if tie.any():
                _, hm[tie] = self.tree.query(xm[tie])
            home[miss] = hm
        return home

    def smooth_size(self, x: np.ndarray) -> np.ndarray:
        """Cell size continuous in x: sum_i phi_i h_i / sum_i phi_i over the ``SMOOTH_K``
        nearest centroids (periodic images included), phi_i = 1 - d_i^2 / D^2 with D the
        distance of the next nearest one, so a centroid enters/leaves with weight 0.  Equals
        h on a uniform mesh."""
        k = min(SMOOTH_K, self.mesh.n_cells - 1)
        if k < 1:
            return self.h[np.zeros(x.shape[0], np.int64)]
        dist, idx = self.tree.query(x, k=k + 1)
        hmax = float(self.h.max())
        lo, hi = self.bbox
        shifts = self._shifts(0.0)
        if shifts.shape[0] > 1:
            reach = dist[:, -1]
            dd, ii = [dist], [idx]
            for s in shifts[1:]:
                q = x + s
                gap = np.maximum(np.maximum(lo - q, q - hi), 0.0)
                sel = np.flatnonzero((gap * gap).sum(axis=1) <= (reach + hmax) ** 2)
                di = np.full(dist.shape, np.inf)
                ix = np.zeros(idx.shape, np.int64)
                if sel.size:
                    di[sel], ix[sel] = self.tree.query(q[sel], k=k + 1)
                dd.append(di)
                ii.append(ix)
            dist = np.concatenate(dd, axis=1)
            idx = np.concatenate(ii, axis=1)
            o = np.argsort(dist, axis=1, kind="stable")[:, :k + 1]
            dist = np.take_along_axis(dist, o, axis=1)
            idx = np.take_along_axis(idx, o, axis=1)
        D2 = dist[:, -1:] ** 2
        phi = np.maximum(1.0 - dist[:, :-1] ** 2 / D2, 0.0)
        return (phi * self.h[idx[:, :-1]]).sum(axis=1) / phi.sum(axis=1)

    def sigma_of(self, h: np.ndarray, d: np.ndarray | None) -> np.ndarray:
        if self.unit == "cells":
            return self.width * h
        if self.unit == "m":
            return np.full(h.shape, self.width)
        if d is None:
            raise CaseError("kernel width in diameters needs the bubble diameters",
                            key="bubbles.kernel_width_unit")
        return self.width * np.broadcast_to(np.asarray(d, dtype=np.float64), h.shape)

    # -- the weights -------------------------------------------------------------------
    def weights(self, x, d=None, cells=None, ids=None, rows=None) -> KernelWeights:
        """Kernel weights of bubbles at ``x`` (nb, 3) with diameters ``d`` (for the
        "diameters" unit), known cells ``cells`` (-1 = unknown), persistent ``ids`` (for
        messages) and cloud row indices ``rows`` (stored in the result)."""
        x = self.wrap(x)
        nb_ = x.shape[0]
        ids = np.arange(nb_) if ids is None else np.asarray(ids)
        bad_x = np.flatnonzero(~np.isfinite(x).all(axis=1))
        if bad_x.size:
            i = int(bad_x[0])
            raise NonFiniteError(f"bubble id {int(ids[i])} (row {i}) has a non-finite position "
                                 f"({', '.join(f'{v:.6g}' for v in x[i])}) in the coupling kernel",
                                 index=int(ids[i]), quantity="bubble position")
        rows = np.arange(nb_) if rows is None else np.asarray(rows, dtype=np.int64)
        home = self.home_cells(x, cells)
        h = self.h[home]
        smooth = self.cell_size == "smooth" and self.unit == "cells" and nb_ and not self.uniform
        hs = self.smooth_size(x) if smooth else h
        sigma = np.ascontiguousarray(self.sigma_of(hs, d), dtype=np.float64)
        ratio = sigma / h
        bad = np.flatnonzero(~(ratio >= self.min_ratio))
        if bad.size:
            i = int(bad[np.argmin(ratio[bad])])
            p = ", ".join(f"{v:.6g}" for v in x[i])
            raise KernelWidthError(
                f"Gaussian kernel too narrow for the mesh: bubble id {int(ids[i])} (row {i}) "
                f"at ({p}) m has sigma = {sigma[i]:.4g} m = {ratio[i]:.3g} x the local cell size "
                f"h = V^(1/3) = {h[i]:.4g} m of cell {int(home[i])}; the minimum is "
                f"{self.min_ratio:g} x h (below it nearly all of the bubble lands in one cell); "
                f"{bad.size} bubble(s) affected - widen the kernel",
                bubble=i, bubble_id=int(ids[i]), position=x[i], ratio=ratio[i],
                min_ratio=self.min_ratio)
        if nb_ == 0:
            return KernelWeights(np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(0), rows,
                                 sigma, h, home, np.zeros(0), np.zeros((0, 3)), x, self.mesh.n_cells)
        return KernelWeights(None, None, None, rows, sigma, h, home, None, None, x, self.mesh.n_cells, kernel=self)

    def _query(self, sigma):
        R = np.ascontiguousarray(self.cutoff * sigma, dtype=np.float64)
        shifts = self._shifts(float(R.max()))
        gcut = math.exp(-0.5 * self.cutoff**2) if self.taper == "shift" else 0.0
        return R, shifts, gcut

    def _deposit(self, x, sigma, home, q, upto=4):
        """The fused pass (:func:`_deposit`): out (n_cells, k) = sum_b w_bc q_b, mass, m1."""
        R, shifts, gcut = self._query(sigma)
        lo, hi = self.bbox
        glo, gsize, nbin = self._grid
        bptr, bcells = self._bins
        if getattr(self, "_slot", None) is None:
            self._slot = np.full(self.mesh.n_cells, -1, np.int64)
        nb_ = x.shape[0]
        out = np.zeros((self.mesh.n_cells, q.shape[1]))
        mass = np.empty(nb_)
        m1 = np.empty((nb_, 3))
        _deposit(np.ascontiguousarray(x), R, sigma, np.ascontiguousarray(home, dtype=np.int64), shifts, lo, hi,
                 self.volume, self.centroid, glo, gsize, nbin, bptr, bcells, self._bin_centroid, *self._bin_box, gcut,
                 q, out, mass, m1, self._slot, upto)
        return out, mass, m1

    def _csr(self, x, sigma, home):
        """(ptr, cell, w, mass, m1): the CSR of the weights (ball queries, A.9, A.10, images
        merged; cells ascending in a row)."""
        nb_ = x.shape[0]
        R, shifts, gcut = self._query(sigma)
        lo, hi = self.bbox
        # ball queries over the cell list, in numba (the KD-tree's Python lists of cell ids cost
        # ~30 us per bubble at ~200 cells per ball: issue 18)
        xq = np.ascontiguousarray(x)
        glo, gsize, nbin = self._grid
        bptr, bcells = self._bins
        e0 = np.zeros(0, np.int64)
        tot = _ball_query(xq, R, shifts, lo, hi, self.centroid, glo, gsize, nbin, bptr, bcells, False, e0, e0, e0)
        qbub = np.empty(tot, np.int64)
        qcell = np.empty(tot, np.int64)
        qshift = np.empty(tot, np.int64)
        _ball_query(xq, R, shifts, lo, hi, self.centroid, glo, gsize, nbin, bptr, bcells, True, qbub, qcell, qshift)
        g = np.empty(qbub.shape[0])
        r = np.empty((qbub.shape[0], 3))
        _raw_weights(qbub, qcell, qshift, x, shifts, sigma, self.centroid, self.volume, gcut, g, r)
        mass = np.bincount(qbub, weights=g, minlength=nb_)
        empty = np.flatnonzero(~(mass > 0))
        if empty.size:
            # no centroid within the cutoff (a very narrow kernel in a large cell): the
            # sigma -> 0 limit of A.10, all of the bubble in its own cell
            qbub = np.concatenate([qbub, empty])
            qcell = np.concatenate([qcell, home[empty]])
            g = np.concatenate([g, np.ones(empty.size)])
            r = np.concatenate([r, self.centroid[home[empty]] - x[empty]])
            mass[empty] = 0.0
            mass_n = mass.copy()
            mass_n[empty] = 1.0
        else:
            mass_n = mass
        wn = g / mass_n[qbub]
        keep = wn > 0.0  # cells exactly on the tapered edge carry nothing
        if not keep.all():
            qbub, qcell, wn, r = qbub[keep], qcell[keep], wn[keep], r[keep]
        m1 = np.stack([np.bincount(qbub, weights=wn * r[:, k], minlength=nb_) for k in range(3)], axis=1)
        # CSR by bubble, cells sorted, cells reached through two images merged
        ptr, qcell, wn = _assemble(qbub, qcell, wn, nb_, self.mesh.n_cells)
        return ptr, np.ascontiguousarray(qcell), np.ascontiguousarray(wn), mass, m1

    def for_cloud(self, cloud, mask=None) -> KernelWeights:
        """Weights of the cloud's bubbles selected by ``mask`` (default: the active ones)."""
        rows = np.flatnonzero(cloud.active if mask is None else mask)
        return self.weights(cloud.x[rows], d=cloud.d[rows], cells=cloud.cell[rows],
                            ids=cloud.id[rows], rows=rows)

    def describe(self) -> str:
        return (f"Gaussian kernel A.9: sigma = {self.width:g} {self.unit}, cutoff {self.cutoff:g} sigma, "
                f"min sigma/h {self.min_ratio:g}, {self.translations.shape[0]} periodic translation(s)")


def make_kernel(mesh, width: float = DEFAULT_WIDTH, unit: str = DEFAULT_UNIT, **kw) -> GaussianKernel:
    """Convenience constructor (case keys bubbles.kernel_width / kernel_width_unit)."""
    return GaussianKernel(mesh, width=width, unit=unit, **kw)
