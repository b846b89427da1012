"""Bubble time integration: explicit Runge-Kutta schemes as Butcher tableaux run by one
generic stepper, with sub-cycling inside a fluid step [t0, t1] (section III.A: RK3 with
sub-cycling, dt_b = 2e-6 s; appendix Step 1).

The state of a bubble is (x_b, u_b); eqs 1-2 give dx_b/dt = u_b and du_b/dt from
:func:`ufvm.bubbles.forces.bubble_rhs` (added mass folded into the effective mass).

Two drivers share the tableau and the per-bubble right-hand side:

* :func:`advance` - the liquid is a Python callback ``fields_at(x, t) -> (u, curl u, Du/Dt,
  grad p)`` (mesh interpolation, linear in time between two fluid levels, or an analytic
  flow); one vectorised call per RK stage; optional cell tracker after each sub-step.
* :func:`advance_analytic` - the liquid is an analytic flow evaluated inside numba (flow id +
  parameter array); each bubble is integrated independently (own adaptive step), used by the
  direct-integration reference and the settling tests.

Sub-step size: fixed ``dt_b`` (shrunk so an integer number of sub-steps fills [t0, t1]) or
adaptive, ``dt_b = min(dt_max, cfl * tau_eff, cfl_flow / Omega)`` with the drag relaxation time
    tau_eff = (rho_b + C_AM rho_l) d_b^2 / (18 mu_l f'(Re_b)),   f'(Re) = d(Re f(Re))/dRe,
i.e. the Stokes response time tau_b = (rho_b + C_AM rho_l) d_b^2/(18 mu_l) shortened by the
linearised Schiller-Naumann drag (f' = 1 + 0.15 * 1.687 Re^0.687) - the stability bound - and
the liquid's own rate at the bubble, Omega = max(|curl u_l|, |Du_l/Dt| / U) (vorticity, and
the turning rate u_theta/r of the liquid velocity, which is nonzero in an irrotational free
vortex; U = max(|u_l|, |u_b|, |g| tau_eff)) - the accuracy bound.  See docs/decisions.md ("Bubble time step") for the measured
stability limit of fixed-step RK3 and the defaults.

Force averages: over [t0, t1] each bubble's forces are averaged with the scheme's own
quadrature, (1/(t1-t0)) sum_steps dt sum_i b_i F(stage i); F_AM uses the stage acceleration,
so the averages of all five forces sum exactly to rho_b V_b (u_b(t1) - u_b(t0))/(t1-t0).
A bubble that leaves the domain mid-interval contributes zero after it left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from ufvm.analytic.flows import AnalyticFlow, eval_flow_point
from ufvm.bubbles.cloud import ACTIVE, BubbleCloud
from ufvm.bubbles.forces import BubblePhysics, bubble_rhs, bubble_rhs_row
from ufvm.jit import ERROR_MODEL
from ufvm.registry import Registry


@dataclass(frozen=True)
class Tableau:
    """Explicit Butcher tableau: stages c, matrix a (strictly lower), weights b."""

    name: str
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    order: int

    @property
    def stages(self) -> int:
        return len(self.b)


INTEGRATORS: Registry[Tableau] = Registry("bubble integrator")


def _tab(name, a, b, order):
    a = np.array(a, dtype=np.float64)
    t = Tableau(name, a, np.array(b, dtype=np.float64), a.sum(axis=1), order)
    INTEGRATORS.register(name)(t)
    return t


_tab("euler", [[0.0]], [1.0], 1)  # forward Euler
_tab("rk2", [[0, 0], [1, 0]], [0.5, 0.5], 2)  # Heun
# Classical third-order Kutta (1901): c = (0, 1/2, 1), b = (1/6, 2/3, 1/6).  This is "rk3".
_tab("rk3", [[0, 0, 0], [0.5, 0, 0], [-1, 2, 0]], [1 / 6, 2 / 3, 1 / 6], 3)
# Shu-Osher SSP-RK3 (strong-stability preserving), same order, same real-axis limit.
_tab("ssprk3", [[0, 0, 0], [1, 0, 0], [0.25, 0.25, 0]], [1 / 6, 1 / 6, 2 / 3], 3)
_tab("rk4", [[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1, 0]], [1 / 6, 1 / 3, 1 / 3, 1 / 6], 4)

DEFAULT_CFL = 0.5  # adaptive step <= DEFAULT_CFL * tau_eff (docs/decisions.md "Bubble time step")
DEFAULT_CFL_FLOW = 0.02  # and <= DEFAULT_CFL_FLOW / Omega (liquid rotation per sub-step, rad)


# ------------------------------------------------------------------------ step size
@nb.njit(cache=True, inline="always")
def _tau_eff(d, rho_b, sx, sy, sz, phys):
    """Linearised drag relaxation time (module docstring)."""
    rho = phys[0]
    mu = phys[1]
    re = rho * math.sqrt(sx * sx + sy * sy + sz * sz) * d / mu
    fp = 1.0
    if int(phys[6]) == 0:
        fp = 1.0 + 0.15 * 1.687 * re**0.687
    return (rho_b + phys[5] * rho) * d * d / (18.0 * mu * fp)


@nb.njit(cache=True, inline="always")
def _dt_adaptive(d, rho_b, ub, ul, wl, dul, phys, cfl, cfl_flow):
    """min(cfl * tau_eff, cfl_flow / Omega), Omega = max(|curl u_l|, |Du_l/Dt| / U) with
    U = max(|u_l|, |u_b|, |g| tau_eff): the liquid's turning rate, floored where the liquid is
    nearly at rest (a start-up acceleration of a tiny velocity must not stall the step)."""
    tau = _tau_eff(d, rho_b, ub[0] - ul[0], ub[1] - ul[1], ub[2] - ul[2], phys)
    dt = cfl * tau
    om = math.sqrt(wl[0] * wl[0] + wl[1] * wl[1] + wl[2] * wl[2])
    umag = math.sqrt(ul[0] * ul[0] + ul[1] * ul[1] + ul[2] * ul[2])
    umag = max(umag, math.sqrt(ub[0] * ub[0] + ub[1] * ub[1] + ub[2] * ub[2]),
               math.sqrt(phys[2] * phys[2] + phys[3] * phys[3] + phys[4] * phys[4]) * tau)
    if umag > 0.0:
        turn = math.sqrt(dul[0] * dul[0] + dul[1] * dul[1] + dul[2] * dul[2]) / umag
        if turn > om:
            om = turn
    if om * dt > cfl_flow:
        dt = cfl_flow / om
    return dt


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _dt_adaptive_batch(d, rho_b, u, ul, wl, dul, phys, cfl, cfl_flow):
    dt = np.inf
    for i in range(d.shape[0]):
        dt = min(dt, _dt_adaptive(d[i], rho_b[i], u[i], ul[i], wl[i], dul[i], phys, cfl, cfl_flow))
    return dt


# ------------------------------------------------------------------- vectorised stage
PARALLEL_MIN = 20000  # prange only above this many bubbles (docs/decisions.md "Serial below ...")


@nb.njit(cache=True, error_model=ERROR_MODEL, parallel=True)
def _rhs_batch_par(u, d, rho_b, ul, wl, dul, gp, phys, acc, forces):
    for i in nb.prange(u.shape[0]):
        bubble_rhs_row(i, u, d[i], rho_b[i], ul, wl, dul, gp, phys, acc, forces)


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _rhs_batch_ser(u, d, rho_b, ul, wl, dul, gp, phys, acc, forces):
    for i in range(u.shape[0]):
        bubble_rhs_row(i, u, d[i], rho_b[i], ul, wl, dul, gp, phys, acc, forces)


def rhs_batch(u, d, rho_b, ul, wl, dul, gp, phys, acc, forces):
    """bubble_rhs over n bubbles: acc (n, 3), forces (n, 5, 3)."""
    k = _rhs_batch_par if u.shape[0] >= PARALLEL_MIN else _rhs_batch_ser
    k(u, d, rho_b, ul, wl, dul, gp, phys, acc, forces)


# fused RK stage kernels of advance(): one pass over the bubbles per stage instead of a
# dozen numpy temporaries (issue 18)
@nb.njit(cache=True, inline="always")
def _stage_state_rows(i, x, u, kx, ku, arow, dt, xs, us):
    for m in range(3):
        xs[i, m] = x[i, m]
        us[i, m] = u[i, m]
    for j in range(arow.size):
        a = arow[j]
        if a != 0.0:
            c = dt * a
            for m in range(3):
                xs[i, m] += c * kx[j, i, m]
                us[i, m] += c * ku[j, i, m]


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _stage_state(x, u, kx, ku, arow, dt, xs, us):
    """Stage state xs = x + dt sum_j a_ij kx_j, us likewise (j < i: arow = a[i, :i])."""
    for i in range(x.shape[0]):
        _stage_state_rows(i, x, u, kx, ku, arow, dt, xs, us)


@nb.njit(cache=True, inline="always")
def _stage_rhs_row(i, us, d, rho_b, ul, wl, dul, gp, phys, kx_i, ku_i, fst, fsum, w):
    bubble_rhs_row(i, us, d[i], rho_b[i], ul, wl, dul, gp, phys, ku_i, fst)
    for m in range(3):
        kx_i[i, m] = us[i, m]
    for k in range(5):
        for m in range(3):
            fsum[i, k, m] += w * fst[i, k, m]


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _stage_rhs_ser(us, d, rho_b, ul, wl, dul, gp, phys, kx_i, ku_i, fst, fsum, w):
    for i in range(us.shape[0]):
        _stage_rhs_row(i, us, d, rho_b, ul, wl, dul, gp, phys, kx_i, ku_i, fst, fsum, w)


@nb.njit(cache=True, error_model=ERROR_MODEL, parallel=True)
def _stage_rhs_par(us, d, rho_b, ul, wl, dul, gp, phys, kx_i, ku_i, fst, fsum, w):
    for i in nb.prange(us.shape[0]):
        _stage_rhs_row(i, us, d, rho_b, ul, wl, dul, gp, phys, kx_i, ku_i, fst, fsum, w)


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _rk_combine(x, u, kx, ku, b, dt, xn, un):
    """xn = x + dt sum_i b_i kx_i, un likewise."""
    for i in range(x.shape[0]):
        for m in range(3):
            sx = 0.0
            su = 0.0
            for j in range(b.size):
                sx += b[j] * kx[j, i, m]
                su += b[j] * ku[j, i, m]
            xn[i, m] = x[i, m] + dt * sx
            un[i, m] = u[i, m] + dt * su


def _c64(a):
    """float64, not copied: the samplers' (n, 3) column views of one (n, 12) array are read in
    place by the stage kernels (rows indexed)."""
    return np.asarray(a, dtype=np.float64)


def _n_substeps(t0, t1, dt_b):
    return max(1, int(math.ceil((t1 - t0) / dt_b * (1 - 1e-12))))


def advance(cloud: BubbleCloud, fields_at, t0: float, t1: float, dt_b: float | None = None,
            scheme: str = "rk3", physics: BubblePhysics | None = None, cfl: float = DEFAULT_CFL,
            dt_max: float = math.inf, tracker=None, cfl_flow: float = DEFAULT_CFL_FLOW, reduce=None) -> dict:
    """Advance the active bubbles of ``cloud`` from t0 to t1 (sub-cycled), in place.

    ``fields_at(x, t)`` returns (u_l, curl u_l, Du_l/Dt, grad p) at x (n, 3), each (n, 3).
    ``dt_b`` fixed sub-step (None: adaptive, min(cfl tau_eff, cfl_flow/Omega, dt_max)).
    ``tracker`` (optional) has ``move(cloud, idx, x_old, x_new, u_new) -> (x, u, alive)``
    and is called after every sub-step (cell search, periodic wrap, outlets, walls).
    ``reduce`` (adaptive sub-steps over MPI ranks, ``ufvm.parallel.simulation``): an object
    with ``min(dt) -> dt`` and ``any(flag) -> flag`` over the ranks, so that every rank takes
    the sub-steps one process holding all the bubbles would take (the smallest of all), a rank
    without bubbles included.
    Fills ``cloud.force_avg`` and returns a small report (sub-steps, dt range).
    """
    if dt_b is not None:
        reduce = None  # fixed sub-steps: the same everywhere already
    phys = (physics or BubblePhysics()).array()
    tab = INTEGRATORS.get(scheme)
    s = tab.stages
    span = t1 - t0
    favg = np.zeros((cloud.n, 5, 3))
    idx = np.flatnonzero(cloud.status == ACTIVE)
    x = cloud.x[idx].copy()
    u = cloud.u[idx].copy()
    d = cloud.d[idx].copy()
    rb = cloud.rho[idx].copy()
    fsum = np.zeros((idx.size, 5, 3))
    t = t0
    nsub = 0
    dts = []
    n_fixed = _n_substeps(t0, t1, dt_b) if dt_b is not None else 0
    if getattr(fields_at, "uses_cells", False):  # mesh samplers walk from the known cells
        def sample(xq, tq):
            return fields_at(xq, tq, cells=cloud.cell[idx])
    else:
        sample = fields_at
    stage_rhs = _stage_rhs_par if idx.size >= PARALLEL_MIN else _stage_rhs_ser
    reuse0 = tab.c[0] == 0.0  # stage 0 samples (x, t): the adaptive step's own sample
    def more() -> bool:
        go = bool(idx.size) and t < t1 - 1e-12 * span
        return go if reduce is None else bool(reduce.any(t < t1 - 1e-12 * span and bool(idx.size)))
    while more():
        f0 = None
        if dt_b is not None:
            dt = span / n_fixed
        else:
            f0 = [_c64(a) for a in sample(x, t)] if idx.size else None
            dt_own = float(_dt_adaptive_batch(d, rb, u, f0[0], f0[1], f0[2], phys, cfl, cfl_flow)) if idx.size \
                else math.inf
            dt = min(dt_max, dt_own if reduce is None else float(reduce.min(dt_own)), t1 - t)
            if t1 - t - dt < 1e-9 * dt:
                dt = t1 - t
        n = idx.size
        kx = np.empty((s, n, 3))
        ku = np.empty((s, n, 3))
        fst = np.empty((n, 5, 3))
        xs = np.empty((n, 3))
        us = np.empty((n, 3))
        for i in range(s):
            _stage_state(x, u, kx, ku, tab.a[i, :i], dt, xs, us)
            if i == 0 and reuse0 and f0 is not None:
                ul, wl, dul, gp = f0
            elif n == 0:  # a rank without bubbles keeps the others' pace (reduce)
                ul = wl = dul = gp = np.empty((0, 3))
            else:
                ul, wl, dul, gp = (_c64(a) for a in sample(xs, t + tab.c[i] * dt))
            stage_rhs(us, d, rb, ul, wl, dul, gp, phys, kx[i], ku[i], fst, fsum, dt * tab.b[i])
        x_old = x
        x = np.empty_like(x_old)
        u_new = np.empty_like(u)
        _rk_combine(x_old, u, kx, ku, tab.b, dt, x, u_new)
        u = u_new
        t = t1 if dt_b is not None and nsub + 1 == n_fixed else t + dt
        nsub += 1
        dts.append(dt)
        if tracker is not None and n:
            x, u, alive = tracker.move(cloud, idx, x_old, x, u)
            if not alive.all():
                gone = idx[~alive]
                cloud.x[gone] = x[~alive]
                cloud.u[gone] = u[~alive]
                favg[gone] = fsum[~alive]
                idx, x, u, d, rb, fsum = idx[alive], x[alive], u[alive], d[alive], rb[alive], fsum[alive]
    cloud.x[idx] = x
    cloud.u[idx] = u
    favg[idx] = fsum
    cloud.set_force_avg(favg / span)
    return {"substeps": nsub, "dt_min": min(dts) if dts else 0.0, "dt_max": max(dts) if dts else 0.0}


# ----------------------------------------------------------- analytic flow, all in numba
@nb.njit(cache=True, error_model=ERROR_MODEL)
def _advance_one(x, u, d, rb, phys, fid, fp, A, B, Cc, t0, t1, dt_fixed, cfl, dt_max, favg, cfl_flow):
    """Integrate one bubble from t0 to t1 in an analytic flow; returns sub-steps taken."""
    s = B.shape[0]
    kx = np.zeros((s, 3))
    ku = np.zeros((s, 3))
    xs = np.empty(3)
    us = np.empty(3)
    fl = np.empty(12)
    F = np.empty((5, 3))
    span = t1 - t0
    for k in range(5):
        for m in range(3):
            favg[k, m] = 0.0
    t = t0
    nsub = 0
    nfix = 0
    if dt_fixed > 0.0:
        nfix = max(1, int(math.ceil(span / dt_fixed * (1.0 - 1e-12))))
    while t < t1 - 1e-12 * span:
        if nfix > 0:
            dt = span / nfix
        else:
            eval_flow_point(fid, fp, x[0], x[1], t, fl)
            dt = _dt_adaptive(d, rb, u, fl[0:3], fl[3:6], fl[6:9], phys, cfl, cfl_flow)
            dt = min(dt, dt_max, t1 - t)
            if t1 - t - dt < 1e-9 * dt:
                dt = t1 - t
        for i in range(s):
            for m in range(3):
                xs[m] = x[m]
                us[m] = u[m]
            for j in range(i):
                a = A[i, j]
                if a != 0.0:
                    for m in range(3):
                        xs[m] += dt * a * kx[j, m]
                        us[m] += dt * a * ku[j, m]
            eval_flow_point(fid, fp, xs[0], xs[1], t + Cc[i] * dt, fl)
            bubble_rhs(us, d, rb, fl[0:3], fl[3:6], fl[6:9], fl[9:12], phys, ku[i], F)
            for m in range(3):
                kx[i, m] = us[m]
            w = dt * B[i]
            for k in range(5):
                for m in range(3):
                    favg[k, m] += w * F[k, m]
        for i in range(s):
            for m in range(3):
                x[m] += dt * B[i] * kx[i, m]
                u[m] += dt * B[i] * ku[i, m]
        nsub += 1
        if nfix > 0 and nsub == nfix:
            t = t1
        else:
            t += dt
    for k in range(5):
        for m in range(3):
            favg[k, m] /= span
    return nsub


@nb.njit(cache=True, error_model=ERROR_MODEL, parallel=True)
def _advance_analytic_par(x, u, d, rb, status, phys, fid, fp, A, B, Cc, t0, t1, dt_fixed, cfl, dt_max, favg, nsub,
                          cfl_flow):
    for i in nb.prange(x.shape[0]):
        if status[i] != 0:
            nsub[i] = 0
            continue
        nsub[i] = _advance_one(x[i], u[i], d[i], rb[i], phys, fid, fp, A, B, Cc, t0, t1, dt_fixed, cfl,
                               dt_max, favg[i], cfl_flow)


@nb.njit(cache=True, error_model=ERROR_MODEL)
def _advance_analytic_ser(x, u, d, rb, status, phys, fid, fp, A, B, Cc, t0, t1, dt_fixed, cfl, dt_max, favg, nsub,
                          cfl_flow):
    for i in range(x.shape[0]):
        if status[i] != 0:
            nsub[i] = 0
            continue
        nsub[i] = _advance_one(x[i], u[i], d[i], rb[i], phys, fid, fp, A, B, Cc, t0, t1, dt_fixed, cfl,
                               dt_max, favg[i], cfl_flow)


def advance_analytic(cloud: BubbleCloud, flow: AnalyticFlow, t0: float, t1: float,
                     dt_b: float | None = None, scheme: str = "rk3",
                     physics: BubblePhysics | None = None, cfl: float = DEFAULT_CFL,
                     dt_max: float = math.inf, cfl_flow: float = DEFAULT_CFL_FLOW) -> np.ndarray:
    """Like :func:`advance` for an analytic flow, entirely in numba; each bubble takes its
    own (fixed or adaptive) sub-steps.  Returns the number of sub-steps per bubble."""
    phys = physics or BubblePhysics(rho_l=flow.rho_l, mu_l=flow.mu_l)
    tab = INTEGRATORS.get(scheme)
    favg = np.zeros((cloud.n, 5, 3))
    nsub = np.zeros(cloud.n, np.int64)
    kern = _advance_analytic_par if cloud.n >= 256 else _advance_analytic_ser
    kern(cloud.x, cloud.u, cloud.d, cloud.rho, cloud.status, phys.array(),
                             flow.flow_id, flow.params, tab.a, tab.b, tab.c, float(t0), float(t1),
                             float(dt_b or 0.0), float(cfl), float(dt_max), favg, nsub, float(cfl_flow))
    cloud.set_force_avg(favg)
    return nsub
