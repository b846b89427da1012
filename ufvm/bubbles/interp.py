"""Interpolation of liquid fields from cells to bubble positions.

* :func:`interp_linear` (default, second order): phi(x) = phi_c + (grad phi)_c . (x - x_c) in
  the cell c containing x (x mapped into c's frame across periodic faces by the search); the
  cell gradients (least squares, ufvm.fv) are passed in by the caller.  Exact for linear
  fields.
* :func:`interp_gaussian` (alternative): the Gaussian kernel of eq. A.9,
  phi(x) = sum_c G(x_c, x) V_c phi_c / sum_c G(x_c, x) V_c over cells within ``cutoff`` sigma
  (the discrete normalisation A.10), found with a KD-tree.  Periodic images are not summed
  (use it away from periodic faces or with sigma << period).
* :class:`MeshFieldSampler` - the ``fields_at(x, t)`` callback of the bubble integrator for a
  mesh-based flow: two fluid levels (t_a, t_b), each with cell values and gradients of
  u, curl u, Du/Dt and grad p, interpolated in space as above and linearly in time.  A level
  is either dense (:class:`DenseLevel`, arrays over every cell: tests, analytic flows) or a
  ``ufvm.bubbles.local_fields.LocalLevel`` that computes the rows of the cells the bubbles
  sample on demand (the coupled loop).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

from ufvm.jit import ERROR_MODEL
from ufvm.bubbles.local_fields import LocalLevel
from ufvm.bubbles.search import CellTracker
from ufvm.registry import Registry

FIELD_NAMES = ("u", "curl_u", "DuDt", "grad_p")
INTERPOLATION: Registry[str] = Registry("bubble interpolation")
INTERPOLATION.register("linear")("cell value + gradient . (x - x_c), second order")
INTERPOLATION.register("gaussian")("Gaussian kernel A.9 normalised as A.10")


PARALLEL_MIN = 20000  # prange only above this many bubbles (docs/decisions.md "Serial below ...")


@nb.njit(cache=True, inline="always")
def _linear_one(vals, grads, centroid, c, x, out):
    r0 = x[0] - centroid[c, 0]
    r1 = x[1] - centroid[c, 1]
    r2 = x[2] - centroid[c, 2]
    for k in range(vals.shape[1]):
        out[k] = vals[c, k] + grads[c, k, 0] * r0 + grads[c, k, 1] * r1 + grads[c, k, 2] * r2


@nb.njit(cache=True, parallel=True)
def _linear_par(vals, grads, centroid, cells, x, out):
    for i in nb.prange(x.shape[0]):
        _linear_one(vals, grads, centroid, cells[i], x[i], out[i])


@nb.njit(cache=True)
def _linear_ser(vals, grads, centroid, cells, x, out):
    for i in range(x.shape[0]):
        _linear_one(vals, grads, centroid, cells[i], x[i], out[i])


@nb.njit(cache=True, inline="always")
def _linear_slot_one(vals, grads, centroid, c, s, x, out):
    r0 = x[0] - centroid[c, 0]
    r1 = x[1] - centroid[c, 1]
    r2 = x[2] - centroid[c, 2]
    for k in range(vals.shape[1]):
        out[k] = vals[s, k] + grads[s, k, 0] * r0 + grads[s, k, 1] * r1 + grads[s, k, 2] * r2


@nb.njit(cache=True)
def _linear_slot_ser(vals, grads, slot, centroid, cells, x, out):
    missing = 0
    for i in range(x.shape[0]):
        s = slot[cells[i]]
        if s < 0:
            missing += 1
        else:
            _linear_slot_one(vals, grads, centroid, cells[i], s, x[i], out[i])
    return missing


@nb.njit(cache=True, parallel=True)
def _linear_slot_par(vals, grads, slot, centroid, cells, x, out):
    missing = 0
    for i in nb.prange(x.shape[0]):
        s = slot[cells[i]]
        if s < 0:
            missing += 1
        else:
            _linear_slot_one(vals, grads, centroid, cells[i], s, x[i], out[i])
    return missing


@nb.njit(cache=True, inline="always")
def _blend_one(i, va, ga, sa, vb, gb, sb, w, centroid, cells, x, out):
    """Bubble i: level a's row interpolated into out[i], then blended with level b's,
    (1 - w) a + w b; False where a level lacks the cell's row.  (Two plain loops over the 12
    columns: LLVM vectorises them; a loop over (field, component) pairs ran 4x slower.)"""
    c = cells[i]
    ra = sa[c]
    rb = sb[c]
    if ra < 0 or rb < 0:
        return False
    r0 = x[i, 0] - centroid[c, 0]
    r1 = x[i, 1] - centroid[c, 1]
    r2 = x[i, 2] - centroid[c, 2]
    for k in range(12):
        out[i, k] = va[ra, k] + ga[ra, k, 0] * r0 + ga[ra, k, 1] * r1 + ga[ra, k, 2] * r2
    for k in range(12):
        out[i, k] = (1.0 - w) * out[i, k] + w * (vb[rb, k] + gb[rb, k, 0] * r0 + gb[rb, k, 1] * r1 + gb[rb, k, 2] * r2)
    return True


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _blend_ser(va, ga, sa, vb, gb, sb, w, centroid, cells, x, out):
    missing = 0
    for i in range(x.shape[0]):
        if not _blend_one(i, va, ga, sa, vb, gb, sb, w, centroid, cells, x, out):
            missing += 1
    return missing


@nb.njit(cache=True, error_model=ERROR_MODEL, parallel=True)
def _blend_par(va, ga, sa, vb, gb, sb, w, centroid, cells, x, out):
    missing = 0
    for i in nb.prange(x.shape[0]):
        if not _blend_one(i, va, ga, sa, vb, gb, sb, w, centroid, cells, x, out):
            missing += 1
    return missing


def interp_blend_levels(la, lb, w, centroid, cells, x):
    """The two LocalLevels interpolated at x in ``cells`` and blended in time, (1 - w) a + w b,
    in one pass: (n, 12) [u, curl u, Du/Dt, grad p].  The same operations in the same order as
    :func:`interp_linear_level` of each level and the blend (bit for bit), without the second
    (n, 12) array and the blend's temporaries."""
    x = np.ascontiguousarray(np.atleast_2d(x), dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    out = np.empty((x.shape[0], 12))
    kern = _blend_par if x.shape[0] >= PARALLEL_MIN else _blend_ser
    args = (la.vals, la.grads, la.slot_b, lb.vals, lb.grads, lb.slot_b, float(w), centroid, cells, x, out)
    if kern(*args):
        la.ensure(cells)
        lb.ensure(cells)
        kern(la.vals, la.grads, la.slot_b, lb.vals, lb.grads, lb.slot_b, float(w), centroid, cells, x, out)
    return out


def interp_linear_level(level, centroid, cells, x):
    """:func:`interp_linear` from a LocalLevel: the rows of ``cells`` are computed first
    where missing (one kernel call when they all are there already).  (n, 12)."""
    x = np.ascontiguousarray(np.atleast_2d(x), dtype=np.float64)
    cells = np.ascontiguousarray(cells, dtype=np.int64)
    out = np.empty((x.shape[0], 12))
    kern = _linear_slot_par if x.shape[0] >= PARALLEL_MIN else _linear_slot_ser
    if kern(level.vals, level.grads, level.slot_b, centroid, cells, x, out):
        level.ensure(cells)
        kern(level.vals, level.grads, level.slot_b, centroid, cells, x, out)
    return out


def _linear_kernel(vals, grads, centroid, cells, x, out):
    (_linear_par if x.shape[0] >= PARALLEL_MIN else _linear_ser)(vals, grads, centroid, cells, x, out)


def interp_linear(values, grads, centroid, cells, x):
    """values (n_cells, k) or (n_cells,), grads (n_cells, k, 3) or (n_cells, 3) -> (n, k)."""
    v = np.asarray(values, dtype=np.float64)
    g = np.asarray(grads, dtype=np.float64)
    scalar = v.ndim == 1
    if scalar:
        v = v[:, None]
        g = g[:, None, :]
    x = np.ascontiguousarray(np.atleast_2d(x), dtype=np.float64)
    out = np.empty((x.shape[0], v.shape[1]))
    _linear_kernel(np.ascontiguousarray(v), np.ascontiguousarray(g), np.ascontiguousarray(centroid, dtype=np.float64),
                   np.ascontiguousarray(cells, dtype=np.int64), x, out)
    return out[:, 0] if scalar else out


def gaussian_weights(d2, sigma):
    """Eq. A.9: G = (sigma sqrt(2 pi))^-3 exp(-|x - x_b|^2 / (2 sigma^2))."""
    return np.exp(-0.5 * d2 / sigma**2) / (sigma * np.sqrt(2 * np.pi)) ** 3


def interp_gaussian(values, centroid, volume, x, sigma, cutoff: float = 3.0, tree=None):
    """Gaussian-kernel interpolation (A.9, normalised as A.10) of cell values to points x."""
    v = np.asarray(values, dtype=np.float64)
    scalar = v.ndim == 1
    if scalar:
        v = v[:, None]
    x = np.atleast_2d(x)
    tree = tree or cKDTree(centroid)
    out = np.zeros((x.shape[0], v.shape[1]))
    for i, nbrs in enumerate(tree.query_ball_point(x, cutoff * sigma)):
        nbrs = np.asarray(nbrs, dtype=np.int64)
        if nbrs.size == 0:
            out[i] = np.nan
            continue
        w = gaussian_weights(((centroid[nbrs] - x[i]) ** 2).sum(axis=1), sigma) * volume[nbrs]
        out[i] = w @ v[nbrs] / w.sum()
    return out[:, 0] if scalar else out


class DenseLevel:
    """A fluid level given over every cell: vals (n_cells, 12), grads (n_cells, 12, 3)."""

    kind = "dense"

    def __init__(self, vals: np.ndarray, grads: np.ndarray):
        self.vals = vals
        self.grads = grads

    @classmethod
    def from_fields(cls, n: int, fields: dict, grads: dict | None = None) -> "DenseLevel":
        """Pack dicts over FIELD_NAMES of (n, 3) values and (n, 3, 3) gradients."""
        vals = np.zeros((n, 12))
        gr = np.zeros((n, 12, 3))
        for k, name in enumerate(FIELD_NAMES):
            if name in fields:
                vals[:, 3 * k:3 * k + 3] = fields[name]
            if grads and name in grads and grads[name] is not None:
                gr[:, 3 * k:3 * k + 3, :] = grads[name]
        return cls(vals, gr)

    def dense(self):
        return self.vals, self.grads


class MeshFieldSampler:
    """``fields_at(x, t, cells=...)`` for the bubble integrator on a mesh.

    ``set_level(which, t, fields, grads)`` stores a fluid level ("a" = t_n, "b" = t_n+1):
    fields/grads are dicts over FIELD_NAMES of (n_cells, 3) values and (n_cells, 3, 3)
    gradients d(phi_k)/d(x_j) (a missing gradient means piecewise-constant in that cell);
    or ``fields`` is a ``LocalLevel`` (ufvm.bubbles.local_fields), which computes the rows of
    the sampled cells on demand.  ``levels[which] = (t, level)``, level a :class:`DenseLevel`
    or a LocalLevel.  With one level only, the fields are frozen in time.

    ``method`` (INTERPOLATION): "linear" (default) or "gaussian" (kernel width ``sigma`` [m],
    default the mean cell size, summed over ``cutoff`` sigma; gradients unused; a LocalLevel
    is then computed in every cell).
    """

    uses_cells = True

    def __init__(self, mesh, tracker: CellTracker | None = None, method: str = "linear",
                 sigma: float | None = None, cutoff: float = 3.0):
        INTERPOLATION.get(method)
        self.mesh = mesh
        self.tracker = tracker or CellTracker(mesh)
        self.centroid = np.ascontiguousarray(mesh.cell_centroid, dtype=np.float64)
        self.levels: dict[str, tuple[float, DenseLevel | LocalLevel]] = {}
        self.method = method
        self.sigma = float(sigma) if sigma else float(np.cbrt(mesh.cell_volume.mean()))
        self.cutoff = cutoff

    def set_level(self, which: str, t: float, fields, grads: dict | None = None):
        if isinstance(fields, (LocalLevel, DenseLevel)):
            if fields.kind == "local" and fields.n != self.mesh.n_cells:
                raise ValueError(f"level over {fields.n} cells for a mesh of {self.mesh.n_cells}")
            self.levels[which] = (float(t), fields)
            return
        self.levels[which] = (float(t), DenseLevel.from_fields(self.mesh.n_cells, fields, grads))

    def shift(self):
        """Level b becomes level a (after the fluid step)."""
        self.levels["a"] = self.levels.pop("b")

    def _space(self, level, cells, xm):
        if self.method == "linear":
            if level.kind == "local":
                return interp_linear_level(level, self.centroid, cells, xm)
            return interp_linear(level.vals, level.grads, self.centroid, cells, xm)
        vals, _ = level.dense()
        return interp_gaussian(vals, self.centroid, self.mesh.cell_volume, xm, self.sigma, self.cutoff,
                               tree=self.tracker.tree)

    def sample(self, x, t, cells=None):
        """(n, 12) [u, curl u, Du/Dt, grad p] at x, t."""
        cells, xm, _inside = self.tracker.locate(x, cells)
        ta, la = self.levels["a"]
        out = self._space(la, cells, xm)
        if "b" in self.levels:
            tb, lb = self.levels["b"]
            w = 0.0 if tb == ta else (t - ta) / (tb - ta)
            if w != 0.0:
                out = (1 - w) * out + w * self._space(lb, cells, xm)
        return out

    def __call__(self, x, t, cells=None):
        """(u, curl u, Du/Dt, grad p) at x, t, each (n, 3)."""
        if self.method == "linear" and "b" in self.levels:
            (ta, la), (tb, lb) = self.levels["a"], self.levels["b"]
            w = 0.0 if tb == ta else (t - ta) / (tb - ta)
            if w != 0.0 and la.kind == "local" and lb.kind == "local":  # the coupled loop's case, one pass
                cells, xm, _inside = self.tracker.locate(x, cells)
                out = interp_blend_levels(la, lb, w, self.centroid, cells, xm)
                return out[:, 0:3], out[:, 3:6], out[:, 6:9], out[:, 9:12]
        out = self.sample(x, t, cells)
        return out[:, 0:3], out[:, 3:6], out[:, 6:9], out[:, 9:12]
