"""Bubble time integration: observed order of every registered tableau, terminal rise
velocity (drag balance), fixed-step stability limit against the tableau's stability
polynomial, force averages for two-way coupling, generic (callback) == numba driver."""

import numpy as np
import pytest
from scipy.optimize import brentq

from ufvm import constants as C
from ufvm.analytic.flows import GaussianVortex, LambOseenVortex, Quiescent, RankineVortex
from ufvm.bubbles.cloud import BubbleCloud
from ufvm.bubbles.direct import rankine_reference_cloud, run_direct
from ufvm.bubbles.forces import FORCE_NAMES, BubblePhysics, response_time
from ufvm.bubbles.integrate import INTEGRATORS, advance, advance_analytic

FLOW = GaussianVortex(gamma0=0.04)
# unsteady: nu = 2e-3 m^2/s (flow only) doubles r_c^2 within T_ORDER; checks the stage times c_i
DECAYING = LambOseenVortex(gamma0=0.04, mu_l=2.0)
WATER = BubblePhysics()
T_ORDER = 0.02


def _final_state(n_steps, scheme, generic=False, flow=FLOW):
    x0 = flow.point(flow.rc, 0.0)[None]
    c = BubbleCloud.create(x0, [0, 0, 0], d=700e-6, rho=C.RHO_AIR)
    (advance if generic else advance_analytic)(c, flow, 0.0, T_ORDER, dt_b=T_ORDER / n_steps, scheme=scheme,
                                               physics=WATER)
    return np.concatenate([c.x[0] / flow.rc, c.u[0] / FLOW.u_c])


@pytest.mark.parametrize("flow", [FLOW, DECAYING], ids=["gaussian", "lamb_oseen"])
@pytest.mark.parametrize("scheme", INTEGRATORS.names())
def test_observed_order(scheme, flow):
    """Released at rest at r = r_c in the Gaussian vortex (smooth, strongly curved, drag-
    dominated trajectory) and in a fast-decaying Lamb-Oseen vortex (time-dependent liquid);
    error vs a fine RK4 solution; log-log slope = tableau order."""
    order = INTEGRATORS.get(scheme).order
    ref = _final_state(20000, "rk4", flow=flow)
    ns = np.array([200, 400, 800])
    err = np.array([np.linalg.norm(_final_state(n, scheme, flow=flow) - ref) for n in ns])
    slope = np.polyfit(np.log(1.0 / ns), np.log(err), 1)[0]
    assert abs(slope - order) < 0.2, (scheme, err, slope)


@pytest.mark.parametrize("flow", [FLOW, DECAYING], ids=["gaussian", "lamb_oseen"])
def test_generic_driver_equals_numba_driver(flow):
    a = _final_state(80, "rk3", generic=True, flow=flow)
    b = _final_state(80, "rk3", generic=False, flow=flow)
    assert np.abs(a - b).max() < 1e-12


def _terminal_velocity(d, rho_b=C.RHO_AIR, rho_l=C.RHO_WATER, mu=C.MU_WATER, g=C.G):
    """(rho_l - rho_b) V g = 1/2 C_D rho_l A u^2 with eq. 7, solved with brentq."""
    vol, area = np.pi * d**3 / 6, np.pi * d**2 / 4

    def bal(u):
        re = rho_l * u * d / mu
        return (rho_l - rho_b) * vol * g - 0.5 * 24 / re * (1 + 0.15 * re**0.687) * rho_l * area * u * u

    return brentq(bal, 1e-8, 10.0, xtol=1e-15, rtol=1e-14)


@pytest.mark.parametrize("d_um", [500, 700, 900, 1100, 1300])
def test_terminal_rise_velocity(d_um):
    d = d_um * 1e-6
    c = BubbleCloud.create([[0, 0, 0]], [0, 0, 0], d=d, rho=C.RHO_AIR)
    advance_analytic(c, Quiescent(), 0.0, 0.1, dt_b=C.GAUSS_DT_B)  # the paper's dt_b, ~15 tau_b
    advance_analytic(c, Quiescent(), 0.1, 1.5, dt_b=None)  # adaptive for the rest
    ut = _terminal_velocity(d)
    assert abs(c.u[0, 1] / ut - 1) < 1e-3
    assert abs(c.u[0, 0]) < 1e-12 and abs(c.u[0, 2]) < 1e-12
    assert c.force_avg["lift"].max() == 0.0  # no vorticity, no lift


def _real_axis_limit(tab):
    """Most negative real z with |R(z)| <= 1, R(z) = 1 + z b^T (I - z A)^-1 1."""
    s = tab.stages

    def R(z):
        return 1 + z * tab.b @ np.linalg.solve(np.eye(s) - z * tab.a, np.ones(s))

    z = -1e-3
    while abs(R(z)) <= 1:
        z -= 1e-3
    return brentq(lambda q: abs(R(q)) - 1, z, z + 1e-3, xtol=1e-12)


@pytest.mark.parametrize("scheme", ["rk3", "euler"])
def test_fixed_step_stability_limit(scheme):
    """Bisect the fixed sub-step at which a bubble perturbed from terminal rise stops
    relaxing; it equals |z_max| * tau_eff with tau_eff the linearised drag time."""
    d = 900e-6
    ut = _terminal_velocity(d)
    phys = BubblePhysics()
    re = C.RHO_WATER * ut * d / C.MU_WATER
    tau_b = response_time(d, C.RHO_AIR, phys)
    tau_eff = tau_b / (1 + 0.15 * 1.687 * re**0.687)

    def stable(ratio):
        c = BubbleCloud.create([[0, 0, 0]], [0, ut * 1.001, 0], d=d, rho=C.RHO_AIR)
        dt = ratio * tau_b
        advance_analytic(c, Quiescent(), 0.0, 400 * dt, dt_b=dt, scheme=scheme)
        return abs(c.u[0, 1] - ut) < 1e-3 * ut

    lo, hi = 0.01, 2.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    z = _real_axis_limit(INTEGRATORS.get(scheme))
    assert lo * tau_b / tau_eff == pytest.approx(-z, rel=0.01)
    if scheme == "rk3":
        assert -z == pytest.approx(2.5127, abs=1e-3)


def test_force_average_momentum_balance():
    """sum of time-averaged forces = rho_b V_b (u(t1) - u(t0))/(t1 - t0) (module docstring)."""
    x0 = np.array([FLOW.point(r * FLOW.rc, th) for r, th in [(1.0, 0.0), (0.5, 1.0), (2.0, -2.0)]])
    for drv in (advance, advance_analytic):
        c = BubbleCloud.create(x0, FLOW.velocity(x0), d=[500e-6, 900e-6, 1300e-6], rho=C.RHO_AIR)
        u0 = c.u.copy()
        drv(c, FLOW, 0.0, C.GAUSS_DT, dt_b=C.GAUSS_DT_B)
        tot = sum(c.force_avg[k] for k in FORCE_NAMES)
        ref = (c.rho * c.volume)[:, None] * (c.u - u0) / C.GAUSS_DT
        assert np.allclose(tot, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
        assert np.allclose(c.reaction(), -(tot - c.force_avg["gravity"]))


def test_adaptive_matches_fixed_on_trajectory():
    """Adaptive sub-steps (cfl * tau_eff) vs the paper's dt_b = 2e-6 s over a full orbit."""
    x0 = FLOW.point(FLOW.rc, 0.0)[None]
    out = []
    for dtb, cfl in [(C.GAUSS_DT_B, 0.5), (None, 0.1)]:
        c = BubbleCloud.create(x0, FLOW.velocity(x0), d=1100e-6, rho=C.RHO_AIR)
        advance_analytic(c, FLOW, 0.0, 0.3, dt_b=dtb, cfl=cfl)
        out.append(c.x[0])
    assert np.linalg.norm(out[0] - out[1]) / FLOW.rc < 1e-4


def test_subcycles_fill_the_fluid_step():
    c = BubbleCloud.create([[0, 0, 0]], [0, 0, 0], d=500e-6)
    rep = advance(c, Quiescent(), 0.0, 4e-4, dt_b=3e-5)
    assert rep["substeps"] == 14 and rep["dt_max"] == pytest.approx(4e-4 / 14)


def test_run_direct_rankine_reference():
    """Section III.B bubble (100 um, rho_b = 1) spirals inward from r_0 = 0.95 r_c; the
    callback driver and the numba driver give the same trajectory."""
    flow = RankineVortex()
    tr = run_direct(flow, rankine_reference_cloud(flow), t_end=0.006, dt_b=2e-6, record_every=50)
    r, th = flow.polar(tr.x[:, 0])
    r = r / flow.rc
    assert r[0] == pytest.approx(0.95)
    assert np.all(np.diff(r) < 0) and r[-1] < 0.01  # spirals into the core
    assert np.all(np.diff(np.unwrap(th)) < 0)  # clockwise, with the liquid
    assert tr.t.shape == (61,) and tr.x.shape == (61, 1, 3)
    tr2 = run_direct(lambda x, t: flow.fields(x, t), rankine_reference_cloud(flow), t_end=0.0002,
                     dt_b=2e-6, record_every=50)
    assert np.allclose(tr2.x, tr.x[:3], rtol=0, atol=1e-12)


def test_adaptive_step_resolves_fast_vortex():
    """Rankine reference bubble (u_theta ~ 32 m/s at r_c, r/u_theta ~ 0.3 ms): the adaptive
    step must follow the liquid's rate, not only tau_eff.  Adaptive (default cfl_flow) vs the
    fixed 1e-6 s step over the 6 ms inward spiral: < 1e-5 r_c; drag-time step alone is wrong."""
    flow = RankineVortex()

    def track(**kw):  # positions every 1 ms
        c = rankine_reference_cloud(flow)
        out = []
        for k in range(6):
            advance_analytic(c, flow, 1e-3 * k, 1e-3 * (k + 1), **kw)
            out.append(c.x[0, :2].copy())
        return np.array(out)

    ref = track(dt_b=1e-6)
    err = np.linalg.norm(track(dt_b=None) - ref, axis=1).max() / flow.rc
    err_tau = np.linalg.norm(track(dt_b=None, cfl_flow=np.inf) - ref, axis=1).max() / flow.rc
    assert err < 1e-5
    assert err_tau > 1e-2  # the drag-time bound alone does not resolve the orbit


def test_adaptive_step_does_not_stall_in_starting_flow():
    """A liquid nearly at rest that accelerates (u = a (t + 1e-8 s)): |Du/Dt|/|u_l| = 1e8 /s
    at t = 0; the step must not collapse (floor U = max(|u_l|, |u_b|, |g| tau_eff))."""
    def starting(x, t):
        n = x.shape[0]
        a = np.array([0.5, 0.0, 0.0])
        z = np.zeros((n, 3))
        return np.broadcast_to(a * (t + 1e-8), (n, 3)), z, np.broadcast_to(a, (n, 3)), np.broadcast_to(C.RHO_WATER * -a, (n, 3))

    c = BubbleCloud.create([[0.0, 0.0, 0.0]], [0, 0, 0], d=500e-6)
    rep = advance(c, starting, 0.0, 4e-4)
    assert rep["substeps"] < 50 and np.isfinite(c.x).all()
