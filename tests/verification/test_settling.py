"""Settling theory eqs 19-23 against direct integration of the bubble equations in the
steady Gaussian vortex for all 14 cases of Table I (section III.A, Fig. 3)."""

import numpy as np
import pytest

from ufvm import constants as C
from ufvm.analytic.flows import GaussianVortex, RankineVortex, SolidBody
from ufvm.analytic.settling import NoSettlingPoint, settling_location, settling_point
from ufvm.bubbles.cloud import BubbleCloud
from ufvm.bubbles.forces import BubblePhysics
from ufvm.bubbles.integrate import advance_analytic

T_SETTLE = 3.0  # s; the paper averages over 0.1 s starting 1.8 s after injection


def _settle(flow, d, physics=None, cfl=0.5, t_end=T_SETTLE, r0=None, release="fluid"):
    """Release at r = r_c, theta = 0 with the local liquid velocity (or at rest); integrate to
    t_end and average (r, theta) over the last 0.1 s (as the paper does)."""
    r0 = flow.rc if r0 is None else r0
    x0 = flow.point(r0, 0.0 if flow.sense < 0 else np.pi)[None]
    u0 = flow.velocity(x0) if release == "fluid" else np.zeros((1, 3))
    c = BubbleCloud.create(x0, u0, d=d, rho=C.RHO_AIR)
    advance_analytic(c, flow, 0.0, t_end - 0.1, dt_b=None, cfl=cfl, physics=physics)
    rs, ths = [], []
    for k in range(10):
        advance_analytic(c, flow, t_end - 0.1 + 0.01 * k, t_end - 0.09 + 0.01 * k, dt_b=None, cfl=cfl, physics=physics)
        r, th = flow.polar(c.x)
        rs.append(r[0])
        ths.append(th[0])
    return np.mean(rs), np.mean(ths), c


@pytest.mark.parametrize("release", ["fluid", "rest"])
@pytest.mark.parametrize("case", sorted(C.TABLE_I))
def test_table_I_settling(case, release):
    d, gamma0, _ = C.TABLE_I[case]
    flow = GaussianVortex(gamma0=gamma0)
    s = settling_location(flow, d)
    r, th, c = _settle(flow, d, release=release)
    assert abs(r - s.r_s) / flow.rc <= 0.005
    assert abs(th - s.theta_s) <= 0.01
    assert 0 < s.theta_s < np.pi / 2  # first quadrant of the clockwise vortex (Fig. 1)
    assert np.linalg.norm(c.u) < 1e-6  # at rest


def test_settling_independent_of_step():
    """The adaptive step (cfl 0.5) and a 10x smaller one settle at the same point."""
    d, gamma0, _ = C.TABLE_I[14]
    flow = GaussianVortex(gamma0=gamma0)
    a = _settle(flow, d, cfl=0.5)
    b = _settle(flow, d, cfl=0.05)
    assert abs(a[0] - b[0]) / flow.rc < 1e-6 and abs(a[1] - b[1]) < 1e-6


def test_corrected_eqs_22_23():
    """The root satisfies eqs 22-23 with the bracket [1 - rho_b/rho_l]; with the printed
    [rho_b/rho_l - 1] eq. 22 would need cos(theta_s) < 0 (no first-quadrant solution)."""
    d, gamma0, _ = C.TABLE_I[7]
    flow = GaussianVortex(gamma0=gamma0)
    s = settling_location(flow, d)
    U = flow.u_theta(np.array([s.r_s]))[0]
    om = flow.omega(np.array([s.r_s]))[0]
    br = 1 - C.RHO_AIR / C.RHO_WATER
    cos22 = 3 * s.c_d * U**2 / (4 * d * C.G * br)  # eq. 22, corrected sign
    r23 = (1 + C.C_AM) * U**2 / (br * C.G * np.sin(s.theta_s) + s.c_l * U * om)  # eq. 23
    assert np.cos(s.theta_s) == pytest.approx(cos22, rel=1e-9)
    assert s.r_s == pytest.approx(r23, rel=1e-9)
    assert 3 * s.c_d * U**2 / (4 * d * C.G * (C.RHO_AIR / C.RHO_WATER - 1)) < 0  # as printed
    assert s.c_l == pytest.approx(0.22 * (om * d / (2 * U)) ** -0.75)


def test_solid_body_closed_form():
    """Solid-body rotation, Stokes drag, constant C_L: eliminating theta gives
    r^2 [((1 + C_AM - 2 C_L) rho V Omega^2)^2 + (3 pi mu d Omega)^2] = B^2."""
    om, d, cl = 10.0, 800e-6, 0.25
    flow = SolidBody(omega0=om)
    phys = dict(drag="stokes", lift="constant", c_l=cl)
    s = settling_location(flow, d, r_max=0.2, **phys)
    vol = np.pi * d**3 / 6
    B = (C.RHO_WATER - C.RHO_AIR) * vol * C.G
    a = (1 + C.C_AM - 2 * cl) * C.RHO_WATER * vol * om**2
    b = 3 * np.pi * C.MU_WATER * d * om
    assert s.r_s == pytest.approx(B / np.hypot(a, b), rel=1e-9)
    assert np.tan(s.theta_s) == pytest.approx(a / b, rel=1e-8)
    r, th, _ = _settle(flow, d, physics=BubblePhysics(**phys), r0=0.02, t_end=6.0)
    assert abs(r - s.r_s) / s.r_s < 1e-4 and abs(th - s.theta_s) < 1e-4


def test_counter_clockwise_mirror():
    d, gamma0, _ = C.TABLE_I[10]
    cw = GaussianVortex(gamma0=gamma0)
    ccw = GaussianVortex(gamma0=gamma0, sense=+1.0)
    s1, s2 = settling_location(cw, d), settling_location(ccw, d)
    assert s1.r_s == pytest.approx(s2.r_s) and s1.theta_s == pytest.approx(s2.theta_s)
    p = settling_point(ccw, s2)
    assert p[0] < 0 < p[1]  # second quadrant: where the ccw liquid moves down
    r, th, _ = _settle(ccw, d)
    assert np.hypot(*(np.array([r * np.cos(th), r * np.sin(th)]) - p[:2])) / cw.rc < 0.005


def test_no_settling_point_weak_vortex():
    """A weak vortex cannot hold a large bubble: drag > buoyancy at every radius."""
    with pytest.raises(NoSettlingPoint):
        settling_location(GaussianVortex(gamma0=0.002), 1300e-6)
    with pytest.raises(NoSettlingPoint):
        settling_location(GaussianVortex(gamma0=0.03), 500e-6, rho_b=2000.0)
    # and the integrated bubble indeed escapes (rises out of the core)
    flow = GaussianVortex(gamma0=0.002)
    r, _, _ = _settle(flow, 1300e-6, t_end=1.0)
    assert r > 3 * flow.rc


def test_rankine_core_settling():
    """Rankine vortex (Table III) with the 100 um bubble: a settling point in the forced core,
    reached by direct integration."""
    flow = RankineVortex()
    s = settling_location(flow, C.RANKINE_D_B, rho_b=C.RANKINE_RHO_B)
    assert s.r_s < flow.rc
    r, th, _ = _settle(flow, C.RANKINE_D_B, r0=0.95 * flow.rc, t_end=0.5)
    assert abs(r - s.r_s) / flow.rc < 1e-4 and abs(th - s.theta_s) < 0.01


def test_gaussian_direct_case_file():
    """cases/gaussian_direct/case.toml (Table I case 10) loads, runs bubble-only and settles
    at the theory's point."""
    from pathlib import Path

    from ufvm.bubbles.direct import run_case
    from ufvm.case.loader import load_case

    case = load_case(Path(__file__).parents[2] / "cases" / "gaussian_direct" / "case.toml")
    tr = run_case(case, record_dt=0.05)
    d, gamma0, _ = C.TABLE_I[10]
    flow = GaussianVortex(gamma0=gamma0)
    s = settling_location(flow, d)
    r, th = flow.polar(tr.x[-1])
    assert tr.t[-1] == pytest.approx(3.0)
    assert abs(r[0] - s.r_s) / flow.rc < 0.005 and abs(th[0] - s.theta_s) < 0.01


@pytest.mark.parametrize("case", [1, 7, 14])
def test_settled_reaction_eqs_39_44(case):
    """At the settling point the force model gives f_b->l = F_G (eq. 39) and the reaction
    Delta R of eq. 40 whose polar components are eqs 41-42 (diagnostics closed form)."""
    from ufvm.analytic.reaction import settled_reaction
    from ufvm.diagnostics.reaction import reaction_force

    d, gamma0, _ = C.TABLE_I[case]
    flow = GaussianVortex(gamma0=gamma0)
    s = settling_location(flow, d)
    rx = settled_reaction(flow, s, d, n_b=8)
    fg = rx.forces["gravity"]
    assert np.allclose(rx.f_b_to_l, fg, rtol=1e-8, atol=1e-9 * np.abs(rx.forces["pressure"]).max())
    ref = reaction_force(s.r_s, s.theta_s, d, gamma0, rc=flow.rc, n_b=8)
    assert rx.R_r == pytest.approx(ref.R_r, rel=1e-8)
    assert rx.R_theta == pytest.approx(ref.R_theta, rel=1e-8)
    assert rx.R_net == pytest.approx(ref.R_net, rel=1e-8)
    assert abs(np.angle(np.exp(1j * (rx.theta_R - ref.theta_R)))) < 1e-8  # angle difference, wrapped
    assert np.pi / 2 < rx.theta_R < np.pi  # "up and to the left" of the settling point (section V)


def test_settling_unpacks_as_tuple():
    r_s, theta_s = settling_location(GaussianVortex(gamma0=0.04), 900e-6)
    assert 0 < r_s < GaussianVortex().rc and 0 < theta_s < np.pi / 2


def test_settling_for_any_axisymmetric_profile():
    """settling_location takes any object with u_theta(r) and omega(r) (no fields: no
    stability check) and agrees with the GaussianVortex result."""
    from types import SimpleNamespace

    d, gamma0, _ = C.TABLE_I[9]
    g = GaussianVortex(gamma0=gamma0)
    prof = SimpleNamespace(
        rc=g.rc,
        u_theta=lambda r: gamma0 / (2 * np.pi * r) * (1 - np.exp(-g.eta1 * (r / g.rc) ** 2)),
        omega=lambda r: gamma0 * g.eta1 / (np.pi * g.rc**2) * np.exp(-g.eta1 * (r / g.rc) ** 2))
    a, b = settling_location(g, d), settling_location(prof, d)
    assert b.r_s == pytest.approx(a.r_s, rel=1e-9) and b.theta_s == pytest.approx(a.theta_s, rel=1e-9)


def test_root_next_to_theta_zero_is_found():
    """A settling point with theta_s close to 0 (cos theta_s -> 1) lies at the edge of the
    admissible range; it is found (finer grid) instead of reported missing."""
    from ufvm.analytic.flows import GaussianVortex
    from ufvm.analytic.settling import settling_location

    s = settling_location(GaussianVortex(gamma0=0.0195), 700e-6)
    r_s, th = s
    assert 0 < r_s < 0.5 * GaussianVortex().rc and 0 <= th < 0.2


def test_make_flow_rankine_gamma():
    from ufvm.analytic.flows import make_flow

    assert make_flow("rankine", {"gamma": 1.0}).gamma == 1.0


def test_tabulated_vortex_from_cell_means_gives_the_analytic_settling_point():
    """The settling point of the azimuthal means of a Gaussian vortex sampled at the cell
    centroids of the paper's 1.25 mm grid (what cases/vortex_tube/settling_theory.py does with a
    computed vortex) is within 2 % of the analytic vortex's."""
    from ufvm.analytic.flows import GaussianVortex
    from ufvm.analytic.settling import TabulatedVortex
    from ufvm.diagnostics.vortex import azimuthal_velocity, radial_profile

    rc, h = 11.45e-3, 1.25e-3
    v = GaussianVortex(gamma0=0.0254, rc=rc, center=(0.0, 0.0, 0.0))
    n = 64
    xs = (np.arange(n) - n / 2 + 0.37) * h  # centre off the grid lines
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    u, w = v.fields(x)[:2]
    _, ut = azimuthal_velocity(x, u, (0.0, 0.0))
    r_max, n_r = 2.5 * rc, int(round(2.5 * rc / 0.5e-3))
    r, utm = radial_profile(x, -ut, (0.0, 0.0), r_max, n_r=n_r)
    _, omm = radial_profile(x, -w[:, 2], (0.0, 0.0), r_max, n_r=n_r)
    tab = TabulatedVortex(r, utm, omm, rc)
    for d in (500e-6, 1100e-6):
        exact = settling_location(v, d).r_s
        got = settling_location(tab, d, r_max=0.98 * r_max).r_s
        assert abs(got / exact - 1) < 0.02, (d, got / rc, exact / rc)
    with pytest.raises(ValueError, match="two finite"):
        TabulatedVortex([np.nan, 1.0], [0.0, 1.0], [1.0, 1.0], rc)


# --------------------------------------------------------------------------- full angle range
# (issue #16) cases of the sweep cases/gaussian_direct/settling_sweep.py: theta_s < 0, a pair
# of roots next to the threshold, no settling point; the direct integration settles at the
# theory's point to 1e-6 r_c and 1e-5 rad, or neither finds one
_SWEEP_SAMPLE = [
    (1000e-6, 0.025, 0.015),  # theta_s = -0.0077 (below the horizontal)
    (600e-6, 0.025, 0.015),  # theta_s = +0.0012, next to zero
    (300e-6, 0.01, 0.015),  # theta_s = -0.031, slow spiral (settles after ~80 s)
    (1500e-6, 0.06, 0.005),
    (1300e-6, 0.01, 0.02),  # no settling point
    (700e-6, 0.04, 0.01),
]


@pytest.mark.parametrize("d,gamma0,rc", _SWEEP_SAMPLE)
def test_settling_theory_matches_direct_integration_full_angle(d, gamma0, rc):
    from ufvm.bubbles.direct import integrate_to_rest

    flow = GaussianVortex(gamma0=gamma0, rc=rc)
    try:
        s = settling_location(flow, d)
    except NoSettlingPoint as e:
        s = None
        assert "no stable settling point" in str(e)
    x0 = flow.point(rc, 0.0)[None]
    st = integrate_to_rest(flow, [d], x0, flow.velocity(x0))
    if s is None:
        assert not st.settled[0]
        return
    if not st.settled[0]:  # another basin from r_c: start next to the theory's point
        x0 = flow.point(1.01 * s.r_s, s.theta_s)[None]
        st = integrate_to_rest(flow, [d], x0, np.zeros((1, 3)))
    assert st.settled[0]
    assert abs(st.r[0] - s.r_s) <= 1e-6 * rc
    assert abs(np.angle(np.exp(1j * (st.theta[0] - s.theta_s)))) <= 1e-5


def test_settling_roots_carry_their_stability():
    """Every root of the reduced balance is returned with its stability: an inner stable and
    an outer unstable one for the theta_s < 0 case of the issue."""
    s = settling_location(GaussianVortex(gamma0=0.025, rc=0.015), 1000e-6)
    assert s.theta_s == pytest.approx(-0.0077, abs=1e-4)
    assert [st for _, _, st in s.roots] == [True, False]
    assert s.roots[0][0] < s.roots[1][0]


def test_close_pair_of_roots_found_by_the_maximisation():
    """Next to the threshold the two roots of H can fall between two bracket samples; the
    bounded maximisation of H finds them: the same point with 400 or 40 samples."""
    flow = GaussianVortex(gamma0=0.025, rc=0.015)
    a = settling_location(flow, 600e-6)
    b = settling_location(flow, 600e-6, n_grid=40)
    assert b.r_s == pytest.approx(a.r_s, rel=1e-10) and b.theta_s == pytest.approx(a.theta_s, abs=1e-10)


def test_no_settling_point_says_why():
    with pytest.raises(NoSettlingPoint, match="cannot hold the bubble"):
        settling_location(GaussianVortex(gamma0=0.01, rc=0.02), 1300e-6)
