"""The liquid fields the bubbles interpolate, computed only in the cells they sample.

``FlowSolver.interp_fields()`` computes, over every cell, u, curl u, Du/Dt = (u^n -
u^{n-1})/dt + (grad u) u and grad p with their least-squares cell gradients.  A handful of
bubbles reads a handful of cells, so :class:`LocalLevel` (one per flow time level) does the
same arithmetic lazily, cell by cell, the first time a cell is asked for:

* ring 1 ("point" quantities) at a cell: grad u (LSQ with boundary values, ``Minv``),
  curl u and Du/Dt, which need u at the cell and its face neighbours;
* ring 2 ("rows") at a cell: the 12 values [u, curl u, Du/Dt, grad p] and their gradients
  [grad u, grad_int curl u, grad_int Du/Dt, grad_int grad p] (LSQ over internal faces,
  ``Minv_int``), which need ring 1 at the cell and its internal-face neighbours.

The kernels repeat ``ufvm.fv.kernels.lsq_grad`` operation for operation (same face order, same
association), so a row is bitwise equal to the row ``interp_fields()`` + ``set_level`` give
(tests/unit/test_local_fields.py).  The one reduction numpy does its own way, the einsum of
(grad u) u, is matched by probing numpy's association once (:func:`einsum_order`).

A level keeps *references* to the solver's arrays at its time (u, u^{n-1}, grad p, boundary
velocity): ``FlowSolver.step`` rebinds them (``self.u = u_new``) and never writes into them
after the step, so a level stays valid after the solver has moved on.  Computed rows live in
compact slot storage (``slot[cell]`` -> row, -1 if not computed yet), grown by doubling.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ufvm.fv.kernels import SYM  # the packed symmetric storage of Minv, Minv_int

PARALLEL_CELLS = 4096  # prange in the fill kernels only above this many new cells


# --------------------------------------------------------------------------- numpy's einsum
_EINSUM_ORDER: int | None = None


def einsum_order() -> int:
    """How ``np.einsum("cij,cj->ci")`` associates its 3-term sum on this numpy build:
    0 for (p0 + p1) + p2, 1 for (p0 + p2) + p1 (two-lane SIMD accumulation).  Probed once."""
    global _EINSUM_ORDER
    if _EINSUM_ORDER is None:
        rng = np.random.default_rng(12345)
        G = rng.normal(size=(512, 3, 3)) * 10.0 ** rng.uniform(-3, 3, (512, 3, 3))
        u = rng.normal(size=(512, 3)) * 10.0 ** rng.uniform(-3, 3, (512, 3))
        e = np.einsum("cij,cj->ci", G, u)
        p = [G[:, :, j] * u[:, None, j] for j in range(3)]
        _EINSUM_ORDER = 1 if np.array_equal(e, (p[0] + p[2]) + p[1]) and not np.array_equal(e, (p[0] + p[1]) + p[2]) else 0
    return _EINSUM_ORDER


# --------------------------------------------------------------------------- kernels
@nb.njit(cache=True)
def plan_cells(cells, slot_a, slot_b, n_a, n_b, cfp, cfi, cfs, owner, neigh, n_internal):
    """New row cells (slot_b < 0 among ``cells``) and the new ring-1 cells they need (the
    row cells and their internal-face neighbours with slot_a < 0).  Slots are assigned in
    place, consecutively from n_b / n_a.  Returns (new_b, new_a)."""
    new_b = np.empty(cells.shape[0], np.int64)
    nb_ = 0
    for k in range(cells.shape[0]):
        c = cells[k]
        if slot_b[c] < 0:
            slot_b[c] = n_b + nb_
            new_b[nb_] = c
            nb_ += 1
    cap = 0
    for k in range(nb_):
        c = new_b[k]
        cap += cfp[c + 1] - cfp[c] + 1
    new_a = np.empty(cap, np.int64)
    na = 0
    for k in range(nb_):
        c = new_b[k]
        if slot_a[c] < 0:
            slot_a[c] = n_a + na
            new_a[na] = c
            na += 1
        for j in range(cfp[c], cfp[c + 1]):
            f = cfi[j]
            if f < n_internal:
                o = neigh[f] if cfs[j] > 0 else owner[f]
                if slot_a[o] < 0:
                    slot_a[o] = n_a + na
                    new_a[na] = o
                    na += 1
    return new_b[:nb_], new_a[:na]


@nb.njit(cache=True, inline="always")
def _point_one(c, sa, cfp, cfi, cfs, owner, neigh, d, w, Minv, n_internal, u, u_prev, ub, has_dt, dt, esum,
               r, A_gu, A_curl, A_dudt):
    # grad u: ufvm.fv.kernels.lsq_grad with every boundary face in (FlowSolver.geom.grad(u, ub))
    for q in range(3):
        for i in range(3):
            r[q, i] = 0.0
    for k in range(cfp[c], cfp[c + 1]):
        f = cfi[k]
        s = cfs[k]
        if f < n_internal:
            o = neigh[f] if s > 0 else owner[f]
            for q in range(3):
                dphi = u[o, q] - u[c, q]
                for i in range(3):
                    r[q, i] += w[f] * s * d[f, i] * dphi
        else:
            for q in range(3):
                dphi = ub[f - n_internal, q] - u[c, q]
                for i in range(3):
                    r[q, i] += w[f] * d[f, i] * dphi
    for q in range(3):
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += Minv[c, SYM[i, j]] * r[q, j]
            A_gu[sa, q, i] = acc
    G = A_gu[sa]
    A_curl[sa, 0] = G[2, 1] - G[1, 2]
    A_curl[sa, 1] = G[0, 2] - G[2, 0]
    A_curl[sa, 2] = G[1, 0] - G[0, 1]
    for i in range(3):
        ddt = (u[c, i] - u_prev[c, i]) / dt if has_dt else 0.0
        p0 = G[i, 0] * u[c, 0]
        p1 = G[i, 1] * u[c, 1]
        p2 = G[i, 2] * u[c, 2]
        adv = (p0 + p2) + p1 if esum == 1 else (p0 + p1) + p2
        A_dudt[sa, i] = ddt + adv


@nb.njit(cache=True)
def point_fields(cells, slot_a, cfp, cfi, cfs, owner, neigh, d, w, Minv, n_internal, u, u_prev, ub, has_dt, dt,
                 esum, A_gu, A_curl, A_dudt):
    """Ring 1 at ``cells``: grad u, curl u, Du/Dt into rows slot_a[c] of A_gu, A_curl, A_dudt."""
    r = np.empty((3, 3))
    for k in range(cells.shape[0]):
        c = cells[k]
        _point_one(c, slot_a[c], cfp, cfi, cfs, owner, neigh, d, w, Minv, n_internal, u, u_prev, ub, has_dt, dt,
                   esum, r, A_gu, A_curl, A_dudt)


@nb.njit(cache=True, parallel=True)
def point_fields_par(cells, slot_a, cfp, cfi, cfs, owner, neigh, d, w, Minv, n_internal, u, u_prev, ub, has_dt, dt,
                     esum, A_gu, A_curl, A_dudt):
    """:func:`point_fields` over threads (each cell writes only its own slot row)."""
    for k in nb.prange(cells.shape[0]):
        r = np.empty((3, 3))
        c = cells[k]
        _point_one(c, slot_a[c], cfp, cfi, cfs, owner, neigh, d, w, Minv, n_internal, u, u_prev, ub, has_dt, dt,
                   esum, r, A_gu, A_curl, A_dudt)


@nb.njit(cache=True, inline="always")
def _row_one(c, sb, slot_a, cfp, cfi, cfs, owner, neigh, d, w, Minv_int, n_internal, u, grad_p,
             A_gu, A_curl, A_dudt, r, vals, grads):
    sa = slot_a[c]
    for q in range(3):
        vals[sb, q] = u[c, q]
        vals[sb, 3 + q] = A_curl[sa, q]
        vals[sb, 6 + q] = A_dudt[sa, q]
        vals[sb, 9 + q] = grad_p[c, q]
        for i in range(3):
            grads[sb, q, i] = A_gu[sa, q, i]
    # grad_int of curl u, Du/Dt, grad p: lsq_grad over internal faces only (geom.grad_int)
    for q in range(9):
        for i in range(3):
            r[q, i] = 0.0
    for k in range(cfp[c], cfp[c + 1]):
        f = cfi[k]
        if f < n_internal:
            s = cfs[k]
            o = neigh[f] if s > 0 else owner[f]
            oa = slot_a[o]
            for q in range(3):
                dphi = A_curl[oa, q] - A_curl[sa, q]
                for i in range(3):
                    r[q, i] += w[f] * s * d[f, i] * dphi
            for q in range(3):
                dphi = A_dudt[oa, q] - A_dudt[sa, q]
                for i in range(3):
                    r[3 + q, i] += w[f] * s * d[f, i] * dphi
            for q in range(3):
                dphi = grad_p[o, q] - grad_p[c, q]
                for i in range(3):
                    r[6 + q, i] += w[f] * s * d[f, i] * dphi
    for q in range(9):
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += Minv_int[c, SYM[i, j]] * r[q, j]
            grads[sb, 3 + q, i] = acc


@nb.njit(cache=True)
def row_fields(cells, slot_b, slot_a, cfp, cfi, cfs, owner, neigh, d, w, Minv_int, n_internal, u, grad_p,
               A_gu, A_curl, A_dudt, vals, grads):
    """Ring 2 at ``cells`` (ring 1 present at them and their neighbours): rows slot_b[c] of
    vals (., 12) and grads (., 12, 3) in the MeshFieldSampler layout."""
    r = np.empty((9, 3))
    for k in range(cells.shape[0]):
        c = cells[k]
        _row_one(c, slot_b[c], slot_a, cfp, cfi, cfs, owner, neigh, d, w, Minv_int, n_internal, u, grad_p,
                 A_gu, A_curl, A_dudt, r, vals, grads)


@nb.njit(cache=True, parallel=True)
def row_fields_par(cells, slot_b, slot_a, cfp, cfi, cfs, owner, neigh, d, w, Minv_int, n_internal, u, grad_p,
                   A_gu, A_curl, A_dudt, vals, grads):
    """:func:`row_fields` over threads (each cell writes only its own slot row)."""
    for k in nb.prange(cells.shape[0]):
        r = np.empty((9, 3))
        c = cells[k]
        _row_one(c, slot_b[c], slot_a, cfp, cfi, cfs, owner, neigh, d, w, Minv_int, n_internal, u, grad_p,
                 A_gu, A_curl, A_dudt, r, vals, grads)


# --------------------------------------------------------------------------- the level
def _grow(a: np.ndarray, need: int) -> np.ndarray:
    if a.shape[0] >= need:
        return a
    out = np.empty((max(need, 2 * a.shape[0]),) + a.shape[1:])
    out[: a.shape[0]] = a
    return out


class LocalLevel:
    """One flow time level of the bubble fields, filled on demand.

    ``LocalLevel(geom, u, u_prev, grad_p, ub, last_dt)`` (``geom`` a ``ufvm.fv.fvc.Geometry``)
    or :meth:`from_solver`.  :meth:`ensure` computes the rows of the given cells;
    ``vals[slot_b[c]]`` (12,) and ``grads[slot_b[c]]`` (12, 3) are then the row of cell c in
    the layout of ``MeshFieldSampler`` ([u, curl u, Du/Dt, grad p]).  :meth:`dense` gives
    every cell (the Gaussian interpolation, checks)."""

    kind = "local"

    def __init__(self, geom, u, u_prev, grad_p, ub, last_dt=None, capacity: int = 64):
        g = geom
        self.geom = g
        self.n = int(g.n)
        self.u = np.ascontiguousarray(u, dtype=np.float64)
        self.u_prev = np.ascontiguousarray(u_prev, dtype=np.float64)
        self.grad_p = np.ascontiguousarray(grad_p, dtype=np.float64)
        self.ub = np.ascontiguousarray(ub, dtype=np.float64).reshape(g.F - g.ni, 3)
        self.last_dt = None if last_dt is None or not np.isfinite(last_dt) else float(last_dt)
        self.esum = einsum_order()
        self.slot_a = np.full(self.n, -1, np.int64)
        self.slot_b = np.full(self.n, -1, np.int64)
        self.n_a = 0
        self.n_b = 0
        self.A_gu = np.empty((capacity, 3, 3))
        self.A_curl = np.empty((capacity, 3))
        self.A_dudt = np.empty((capacity, 3))
        self.vals = np.empty((capacity, 12))
        self.grads = np.empty((capacity, 12, 3))
        self._dense = None

    @classmethod
    def from_solver(cls, solver, **kw) -> "LocalLevel":
        """The level at the solver's current time (references to its arrays, no copy)."""
        return cls(solver.geom, solver.u, solver.u_prev, solver.grad_p, solver.ub, solver.last_dt, **kw)

    # ---- filling
    def ensure(self, cells) -> int:
        """Compute the rows of ``cells`` not computed yet; returns how many were new."""
        g = self.geom
        cells = np.ascontiguousarray(cells, dtype=np.int64)
        new_b, new_a = plan_cells(cells, self.slot_a, self.slot_b, self.n_a, self.n_b, g.cfp, g.cfi, g.cfs, g.owner,
                                  g.neigh, g.ni)
        if new_b.size == 0:
            return 0
        if new_a.size:
            need = self.n_a + new_a.size
            self.A_gu = _grow(self.A_gu, need)
            self.A_curl = _grow(self.A_curl, need)
            self.A_dudt = _grow(self.A_dudt, need)
            kern = point_fields_par if new_a.size >= PARALLEL_CELLS else point_fields
            kern(new_a, self.slot_a, g.cfp, g.cfi, g.cfs, g.owner, g.neigh, g.d, g.w, g.Minv, g.ni, self.u,
                 self.u_prev, self.ub, bool(self.last_dt), self.last_dt or 1.0, self.esum,
                 self.A_gu, self.A_curl, self.A_dudt)
            self.n_a = need
        need = self.n_b + new_b.size
        self.vals = _grow(self.vals, need)
        self.grads = _grow(self.grads, need)
        kern = row_fields_par if new_b.size >= PARALLEL_CELLS else row_fields
        kern(new_b, self.slot_b, self.slot_a, g.cfp, g.cfi, g.cfs, g.owner, g.neigh, g.d, g.w, g.Minv_int, g.ni,
             self.u, self.grad_p, self.A_gu, self.A_curl, self.A_dudt, self.vals, self.grads)
        self.n_b = need
        self._dense = None
        return int(new_b.size)

    @property
    def n_computed(self) -> int:
        """Cells whose rows are computed."""
        return self.n_b

    def rows(self, cells):
        """(vals (k, 12), grads (k, 12, 3)) of ``cells`` (computed first if needed)."""
        cells = np.asarray(cells, dtype=np.int64)
        self.ensure(cells)
        s = self.slot_b[cells]
        return self.vals[s], self.grads[s]

    def dense(self):
        """(n_cells, 12) values and (n_cells, 12, 3) gradients of every cell."""
        if self._dense is None:
            self.ensure(np.arange(self.n, dtype=np.int64))
            self._dense = (self.vals[self.slot_b], self.grads[self.slot_b])
        return self._dense

    # ---- checkpoints
    def state(self) -> dict:
        """The arrays the level is computed from (enough to rebuild it bitwise)."""
        return {"u": self.u, "u_prev": self.u_prev, "grad_p": self.grad_p, "ub": self.ub,
                "last_dt": np.array(np.nan if self.last_dt is None else self.last_dt)}

    @classmethod
    def from_state(cls, geom, d: dict) -> "LocalLevel":
        ld = float(d["last_dt"])
        return cls(geom, np.array(d["u"]), np.array(d["u_prev"]), np.array(d["grad_p"]), np.array(d["ub"]),
                   None if np.isnan(ld) else ld)
