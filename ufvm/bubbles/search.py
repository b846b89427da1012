"""Cell search for bubbles on an unstructured mesh (any convex cells: hex, wedge, tet,
pyramid), coded against the Mesh contract (docs/architecture.md).

* point in cell: x is inside cell c when (x - x_f) . n_f <= tol for every face f of c, with
  n_f the unit normal oriented out of c (face_normal * cell_face_sign); planar faces exact.
  A warped quad is replaced by the plane through its area centroid with its mean normal;
  both cells sharing the face use the same plane, so the approximated cells still tile space
  (no gap where a point would belong to no cell); tol = ``TOL_REL`` * cell size.
* :func:`locate` (visibility walk): from a start cell step through the face with the largest
  positive (x - x_f) . n_out until x is inside.  Crossing a periodic face maps the point into
  the next cell's frame (x -= face_shift when leaving the owner, += when leaving the
  neighbour).  A walk that wants to leave through a boundary face stops there ("outside").
  Used for RK stage positions and for seeding; a walk that does not finish in ``MAX_WALK``
  steps falls back to the KD-tree + brute force.
* :func:`track` (segment tracking, after every bubble sub-step): follows the straight segment
  x_old -> x_new from the cell containing x_old through the faces it crosses (exit face =
  smallest crossing parameter lambda in (0, 1]); at a boundary face the patch's action applies:
    outlet  - bubble removed (status REMOVED_OUTLET), counted; position = exit point;
    stick   - bubble stops on the wall (status STUCK_WALL, u = 0), counted (the default for
              walls: a bubble reaching a no-slip wall in these cases ends its trajectory);
    reflect - specular reflection of the rest of the segment and of u (normal component
              reversed), counted, tracking continues.
  Periodic wraps are counted as well.
* KD-tree (scipy cKDTree over cell centroids) seeds the first location and relocates bubbles
  whose walk failed; a point in no cell is LOST (counted).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

from ufvm.bubbles.cloud import ACTIVE, LOST, REMOVED_OUTLET, STUCK_WALL
from ufvm.jit import ERROR_MODEL
from ufvm.registry import Registry

ACT_STICK, ACT_OUTLET, ACT_REFLECT = 0, 1, 2
WALL_ACTIONS: Registry[int] = Registry("bubble boundary action")
WALL_ACTIONS.register("stick")(ACT_STICK)
WALL_ACTIONS.register("outlet")(ACT_OUTLET)
WALL_ACTIONS.register("reflect")(ACT_REFLECT)

TOL_REL = 1e-9  # point-in-cell tolerance relative to the cell size V^(1/3)
MAX_WALK = 10000  # steps before a walk is declared failed (then: KD-tree + brute force)
N_CANDIDATES = 16  # nearest centroids tried by the brute-force fallback


# ------------------------------------------------------------------------- kernels
@nb.njit(cache=True, inline="always")
def _face_dist(x0, x1, x2, f, sgn, fc, fn, fsh):
    """(x - x_f) . n_out for face f seen from a cell with sign sgn.  Seen from the neighbour
    of a periodic face the face lies at x_f - face_shift (the neighbour's frame)."""
    if sgn > 0.0:
        return (x0 - fc[f, 0]) * fn[f, 0] + (x1 - fc[f, 1]) * fn[f, 1] + (x2 - fc[f, 2]) * fn[f, 2]
    return -((x0 - fc[f, 0] + fsh[f, 0]) * fn[f, 0] + (x1 - fc[f, 1] + fsh[f, 1]) * fn[f, 1]
             + (x2 - fc[f, 2] + fsh[f, 2]) * fn[f, 2])


@nb.njit(cache=True, inline="always")
def _max_face_dist(x0, x1, x2, c, cfp, cfi, cfs, fc, fn, fsh):
    best = -1e300
    bf = -1
    for k in range(cfp[c], cfp[c + 1]):
        f = cfi[k]
        d = _face_dist(x0, x1, x2, f, cfs[k], fc, fn, fsh)
        if d > best:
            best = d
            bf = f
    return best, bf


@nb.njit(cache=True, inline="always")
def _locate_one(x, c, cfp, cfi, cfs, fc, fn, fo, fnb, fsh, tol, max_walk):
    """Visibility walk; x (3,) is shifted in place.  Returns (cell, code): code 0 inside,
    1 outside through a boundary face (cell = last cell), 2 walk failed."""
    for _ in range(max_walk):
        best, bf = _max_face_dist(x[0], x[1], x[2], c, cfp, cfi, cfs, fc, fn, fsh)
        if best <= tol[c]:
            return c, 0
        nb_ = fnb[bf]
        if nb_ < 0:
            return c, 1
        if fo[bf] == c:
            for m in range(3):
                x[m] -= fsh[bf, m]
            c = nb_
        else:
            for m in range(3):
                x[m] += fsh[bf, m]
            c = fo[bf]
    return c, 2


PARALLEL_MIN = 20000  # prange only above this many bubbles (docs/decisions.md "Serial below ...")


@nb.njit(cache=True, error_model=ERROR_MODEL, parallel=True)
def _locate_par(x, cells, cfp, cfi, cfs, fc, fn, fo, fnb, fsh, tol, max_walk, codes):
    for i in nb.prange(x.shape[0]):
        c, code = _locate_one(x[i], cells[i], cfp, cfi, cfs, fc, fn, fo, fnb, fsh, tol, max_walk)
        cells[i] = c
        codes[i] = code


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _locate_ser(x, cells, cfp, cfi, cfs, fc, fn, fo, fnb, fsh, tol, max_walk, codes):
    for i in range(x.shape[0]):
        c, code = _locate_one(x[i], cells[i], cfp, cfi, cfs, fc, fn, fo, fnb, fsh, tol, max_walk)
        cells[i] = c
        codes[i] = code


def locate_kernel(x, cells, *args):
    (_locate_par if x.shape[0] >= PARALLEL_MIN else _locate_ser)(x, cells, *args)


@nb.njit(cache=True, inline="always")
def _track_one(i, xo, xn, u, c, cfp, cfi, cfs, fc, fn, fo, fnb, fsh, fpatch, pact, max_walk):
    """Follow bubble i's segment xo[i] -> xn[i] (xo[i] inside c); rows i of xo, xn, u (n, 3)
    updated in place (indexed, not sliced: a view per row costs as much as the walk).
    Returns (cell, status, n_wraps, n_reflections)."""
    nwrap = 0
    nrefl = 0
    for _ in range(max_walk):
        d0 = xn[i, 0] - xo[i, 0]
        d1 = xn[i, 1] - xo[i, 1]
        d2 = xn[i, 2] - xo[i, 2]
        lam_min = 1.0
        fmin = -1
        smin = 1.0
        for k in range(cfp[c], cfp[c + 1]):
            f = cfi[k]
            s = cfs[k]
            den = s * (d0 * fn[f, 0] + d1 * fn[f, 1] + d2 * fn[f, 2])
            if den > 0.0:
                num = -_face_dist(xo[i, 0], xo[i, 1], xo[i, 2], f, s, fc, fn, fsh)
                lam = num / den
                if lam < lam_min:
                    lam_min = lam
                    fmin = f
                    smin = s
        if fmin < 0:
            return c, 0, nwrap, nrefl  # x_new is in c
        if lam_min < 0.0:
            lam_min = 0.0
        xo[i, 0] += lam_min * d0
        xo[i, 1] += lam_min * d1
        xo[i, 2] += lam_min * d2
        nb_ = fnb[fmin]
        if nb_ >= 0:
            sh = -1.0 if fo[fmin] == c else 1.0
            if fsh[fmin, 0] != 0.0 or fsh[fmin, 1] != 0.0 or fsh[fmin, 2] != 0.0:
                nwrap += 1
                for m in range(3):
                    xo[i, m] += sh * fsh[fmin, m]
                    xn[i, m] += sh * fsh[fmin, m]
            c = nb_ if fo[fmin] == c else fo[fmin]
            continue
        act = pact[fpatch[fmin]]
        n0 = smin * fn[fmin, 0]
        n1 = smin * fn[fmin, 1]
        n2 = smin * fn[fmin, 2]
        if act == 1:  # outlet
            for m in range(3):
                xn[i, m] = xo[i, m]
            return c, 1, nwrap, nrefl
        if act == 2:  # reflect the remaining segment and the velocity
            dn = (xn[i, 0] - xo[i, 0]) * n0 + (xn[i, 1] - xo[i, 1]) * n1 + (xn[i, 2] - xo[i, 2]) * n2
            un = u[i, 0] * n0 + u[i, 1] * n1 + u[i, 2] * n2
            xn[i, 0] -= 2 * dn * n0
            xn[i, 1] -= 2 * dn * n1
            xn[i, 2] -= 2 * dn * n2
            if un > 0.0:
                u[i, 0] -= 2 * un * n0
                u[i, 1] -= 2 * un * n1
                u[i, 2] -= 2 * un * n2
            nrefl += 1
            continue
        # stick: stop on the wall
        for m in range(3):
            xn[i, m] = xo[i, m]
            u[i, m] = 0.0
        return c, 2, nwrap, nrefl
    return c, 3, nwrap, nrefl


@nb.njit(cache=True, error_model=ERROR_MODEL, parallel=True)
def _track_par(xo, xn, u, cells, cfp, cfi, cfs, fc, fn, fo, fnb, fsh, fpatch, pact, max_walk, status, nwrap, nrefl):
    for i in nb.prange(xo.shape[0]):
        c, st, nw, nr = _track_one(i, xo, xn, u, cells[i], cfp, cfi, cfs, fc, fn, fo, fnb, fsh, fpatch, pact,
                                   max_walk)
        cells[i] = c
        status[i] = st
        nwrap[i] = nw
        nrefl[i] = nr


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _track_ser(xo, xn, u, cells, cfp, cfi, cfs, fc, fn, fo, fnb, fsh, fpatch, pact, max_walk, status, nwrap, nrefl):
    for i in range(xo.shape[0]):
        c, st, nw, nr = _track_one(i, xo, xn, u, cells[i], cfp, cfi, cfs, fc, fn, fo, fnb, fsh, fpatch, pact,
                                   max_walk)
        cells[i] = c
        status[i] = st
        nwrap[i] = nw
        nrefl[i] = nr


def track_kernel(xo, *args):
    (_track_par if xo.shape[0] >= PARALLEL_MIN else _track_ser)(xo, *args)


@nb.njit(cache=True)
def point_in_cell(x, c, cfp, cfi, cfs, fc, fn, fsh, tol):
    best, _ = _max_face_dist(x[0], x[1], x[2], c, cfp, cfi, cfs, fc, fn, fsh)
    return best <= tol[c]


@nb.njit(cache=True)
def _brute_kernel(x, cand, cfp, cfi, cfs, fc, fn, fsh, tol, out):
    for i in range(x.shape[0]):
        out[i] = -1
        for j in range(cand.shape[1]):
            c = cand[i, j]
            if c >= 0 and point_in_cell(x[i], c, cfp, cfi, cfs, fc, fn, fsh, tol):
                out[i] = c
                break


# ------------------------------------------------------------------------ python API
class CellTracker:
    """Locates and tracks bubbles on ``mesh``.

    ``actions`` maps boundary patch names to "outlet", "stick" or "reflect" (WALL_ACTIONS);
    patches not named get ``default``.  Counts accumulate in ``cloud.counts``.
    """

    def __init__(self, mesh, actions: dict[str, str] | None = None, default: str = "stick"):
        self.mesh = mesh
        m = mesh
        self.cfp = np.ascontiguousarray(m.cell_face_ptr, dtype=np.int64)
        self.cfi = np.ascontiguousarray(m.cell_face_idx, dtype=np.int64)
        self.cfs = np.ascontiguousarray(m.cell_face_sign, dtype=np.float64)
        self.fc = np.ascontiguousarray(m.face_centroid, dtype=np.float64)
        self.fn = np.ascontiguousarray(m.face_normal, dtype=np.float64)
        self.fo = np.ascontiguousarray(m.face_owner, dtype=np.int64)
        self.fnb = np.ascontiguousarray(m.face_neighbour, dtype=np.int64)
        self.fsh = np.ascontiguousarray(m.face_shift, dtype=np.float64)
        self.fpatch = np.ascontiguousarray(np.maximum(m.face_patch, 0), dtype=np.int64)
        self.tol = np.ascontiguousarray(TOL_REL * np.cbrt(m.cell_volume), dtype=np.float64)
        actions = dict(actions or {})
        unknown = set(actions) - set(m.patch_names)
        if unknown:
            raise KeyError(f"bubble boundary actions name unknown patches {sorted(unknown)} (mesh has {list(m.patch_names)})")
        self.pact = np.array([WALL_ACTIONS.get(actions.get(p, default)) for p in m.patch_names] or [0], dtype=np.int64)
        self.tree = cKDTree(m.cell_centroid)

    # -- arbitrary points
    def brute_force(self, x) -> np.ndarray:
        """Cell containing each point: the nearest N_CANDIDATES cells first, then all (-1: none)."""
        x = np.ascontiguousarray(np.atleast_2d(x), dtype=np.float64)
        k = min(N_CANDIDATES, self.mesh.n_cells)
        _, cand = self.tree.query(x, k=k)
        cand = np.ascontiguousarray(np.atleast_2d(cand).reshape(x.shape[0], k), dtype=np.int64)
        out = np.empty(x.shape[0], np.int64)
        _brute_kernel(x, cand, self.cfp, self.cfi, self.cfs, self.fc, self.fn, self.fsh, self.tol, out)
        miss = np.flatnonzero(out < 0)
        if miss.size:  # not among the nearest centroids: scan every cell
            allc = np.broadcast_to(np.arange(self.mesh.n_cells, dtype=np.int64), (miss.size, self.mesh.n_cells))
            o2 = np.empty(miss.size, np.int64)
            _brute_kernel(x[miss], np.ascontiguousarray(allc), self.cfp, self.cfi, self.cfs, self.fc, self.fn,
                          self.fsh, self.tol, o2)
            out[miss] = o2
        return out

    def locate(self, x, start=None):
        """(cells, x_mapped, inside) for points x (n, 3); ``start`` cells to walk from
        (None: KD-tree nearest centroid).  x_mapped is x moved into the found cell's frame
        across periodic faces; inside False where the point lies outside the domain (the
        cell is then the boundary cell the walk reached)."""
        x = np.array(np.atleast_2d(x), dtype=np.float64)
        if start is None:
            start = self.tree.query(x)[1]
        cells = np.array(start, dtype=np.int64)
        bad = cells < 0
        if bad.any():
            cells[bad] = self.tree.query(x[bad])[1]
        codes = np.empty(x.shape[0], np.int64)
        locate_kernel(x, cells, self.cfp, self.cfi, self.cfs, self.fc, self.fn, self.fo, self.fnb, self.fsh,
                      self.tol, MAX_WALK, codes)
        failed = codes == 2
        if failed.any():  # rare: walk cycled; brute force among the nearest cells
            c = self.brute_force(x[failed])
            cells[failed] = np.where(c >= 0, c, cells[failed])
            codes[failed] = np.where(c >= 0, 0, 1)
        return cells, x, codes == 0

    def seed(self, cloud):
        """Find the cells of all active bubbles (KD-tree + walk); outside -> LOST."""
        act = np.flatnonzero(cloud.status == ACTIVE)
        cells, x, inside = self.locate(cloud.x[act])
        cloud.x[act] = x
        cloud.cell[act] = cells
        lost = act[~inside]
        cloud.status[lost] = LOST
        cloud.counts["lost"] = cloud.counts.get("lost", 0) + int(lost.size)
        return inside.all()

    # -- after a bubble sub-step (the integrator's tracker hook)
    def move(self, cloud, idx, x_old, x_new, u_new):
        """Track bubbles idx from x_old (in cloud.cell[idx]) to x_new; returns (x, u, alive)."""
        xo = np.array(x_old, dtype=np.float64)
        xn = np.array(x_new, dtype=np.float64)
        u = np.array(u_new, dtype=np.float64)
        cells = cloud.cell[idx].copy()
        if (cells < 0).any():
            bad = cells < 0
            cells[bad], xo[bad], _ = self.locate(xo[bad])
        n = idx.size
        st = np.empty(n, np.int64)
        nw = np.empty(n, np.int64)
        nr = np.empty(n, np.int64)
        track_kernel(xo, xn, u, cells, self.cfp, self.cfi, self.cfs, self.fc, self.fn, self.fo, self.fnb, self.fsh,
                     self.fpatch, self.pact, MAX_WALK, st, nw, nr)
        failed = st == 3
        if failed.any():
            c, xf, inside = self.locate(xn[failed])
            cells[failed] = c
            xn[failed] = xf
            st[failed] = np.where(inside, 0, 3)
        cloud.cell[idx] = cells
        status = np.select([st == 1, st == 2, st == 3], [REMOVED_OUTLET, STUCK_WALL, LOST], ACTIVE).astype(np.int8)
        cloud.status[idx] = status
        cnt = cloud.counts
        cnt["removed_outlet"] = cnt.get("removed_outlet", 0) + int((st == 1).sum())
        cnt["stuck_wall"] = cnt.get("stuck_wall", 0) + int((st == 2).sum())
        cnt["lost"] = cnt.get("lost", 0) + int((st == 3).sum())
        cnt["wrapped"] = cnt.get("wrapped", 0) + int(nw.sum())
        cnt["reflected"] = cnt.get("reflected", 0) + int(nr.sum())
        return xn, u, status == ACTIVE


def brute_force_all(mesh, x, tol_rel: float = TOL_REL) -> np.ndarray:
    """Reference search over every cell (tests): first cell containing each point, -1 none."""
    x = np.atleast_2d(x)
    n = mesh.n_cells
    owner = np.repeat(np.arange(n), np.diff(mesh.cell_face_ptr))
    f = mesh.cell_face_idx
    sgn = mesh.cell_face_sign
    nrm = mesh.face_normal[f] * sgn[:, None]
    xf = mesh.face_centroid[f] - np.where(sgn[:, None] < 0, mesh.face_shift[f], 0.0)  # cell's frame
    out = np.full(x.shape[0], -1, np.int64)
    tol = tol_rel * np.cbrt(mesh.cell_volume)
    for i, p in enumerate(x):
        d = np.einsum("ij,ij->i", p - xf, nrm)
        worst = np.full(n, -np.inf)
        np.maximum.at(worst, owner, d)
        inside = np.flatnonzero(worst <= tol)
        if inside.size:
            out[i] = inside[0]
    return out
