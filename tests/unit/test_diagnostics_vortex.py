"""Vortex-tube diagnostics on discretised vortices (eq. 28 centroid, Figs 11-12 mappings,
core radius, circulation, L_vx of eq. 30)."""

import numpy as np
import pytest

from ufvm.diagnostics import vortex as V
from ufvm.mesh.generate import box

RC = 1.145e-2
ETA = 1.27
GAM = 0.0159
LZ = 0.005
R_UMAX = 0.9946436106988626 * RC  # root of 2 eta x^2 e^{-eta x^2} = 1 - e^{-eta x^2} (eta = 1.27)


def gauss_fields(x, x0, y0, gamma0=GAM, rc=RC, eta=ETA, sense=-1, stretch=1.0):
    """Clockwise (sense=-1) Gaussian vortex eqs 16-18 at cell centroids: (omega_z, u)."""
    dx = (x[:, 0] - x0) / stretch
    dy = (x[:, 1] - y0) * stretch
    r2 = dx * dx + dy * dy
    a = eta / rc**2
    f = gamma0 / (2 * np.pi) * np.where(r2 > 0, -np.expm1(-a * r2) / np.where(r2 > 0, r2, 1), a)
    u = np.zeros_like(x)
    u[:, 0] = -sense * f * dy
    u[:, 1] = sense * f * dx
    om = sense * gamma0 * a / np.pi * np.exp(-a * r2)
    return om, u


@pytest.fixture(scope="module")
def tube_mesh():
    # 8 r_c x 6 r_c, h = r_c / 10; bottom wall at y = -0.15 m
    lo = (0.40, -0.15, 0.0)
    hi = (0.40 + 8 * RC, -0.15 + 6 * RC, LZ)
    return box(80, 60, 1, lo, hi, periodic="z")


def add_wall_layer(x, om, y_wall, h, strength):
    """Spurious wall boundary-layer vorticity of the vortex's own sign in the 2 rows next to the wall."""
    om = om.copy()
    layer = x[:, 1] < y_wall + 2 * h
    om[layer] += strength
    return om, layer


@pytest.mark.parametrize("kind,jitter,tol", [("hex", 0.0, 0.01), ("prism", 0.0, 0.02), ("hex", 0.25, 0.1)])
def test_centroid_eq28_recovers_shifted_vortex_and_excludes_wall_layer(kind, jitter, tol):
    lo = (0.40, -0.15, 0.0)
    hi = (0.40 + 8 * RC, -0.15 + 6 * RC, LZ)
    m = box(80, 60, 1, lo, hi, periodic="z", kind=kind, jitter=jitter, seed=3)
    h = RC / 10
    x = m.cell_centroid
    x0, y0 = 0.40 + 4.37 * RC, -0.15 + 2.63 * RC  # off the cell centres
    om, u = gauss_fields(x, x0, y0)
    om, layer = add_wall_layer(x, om, -0.15, h, strength=1.5 * om.min())  # stronger than the core
    seed = (x0 + 1.2 * RC, y0 - 0.8 * RC)  # a poor first guess: the window must re-centre
    walls = [(1, -0.15)]
    xc, yc = V.vorticity_centroid(x, om, m.cell_volume, seed=seed, radius=3 * RC, walls=walls,
                                  wall_margin=3 * h, sign=-1)
    assert abs(xc - x0) < tol * h and abs(yc - y0) < tol * h
    # without the wall exclusion the same window is pulled into the wall layer
    xb, yb = V.vorticity_centroid(x, om, m.cell_volume, seed=seed, radius=3 * RC, sign=-1)
    assert np.hypot(xb - x0, yb - y0) > 2 * h
    # a 'y above a bound' window works as well
    xc2, yc2 = V.vorticity_centroid(x, om, m.cell_volume, seed=seed, radius=3 * RC,
                                    bounds={1: (-0.15 + 3 * h, 1.0)}, sign=-1)
    assert np.hypot(xc2 - x0, yc2 - y0) < tol * h


def test_centroid_sign_filter_and_errors(tube_mesh):
    x = tube_mesh.cell_centroid
    x0, y0 = 0.40 + 2.1 * RC, -0.15 + 3.1 * RC
    om, _ = gauss_fields(x, x0, y0)
    om2, _ = gauss_fields(x, x0 + 4 * RC, y0, sense=+1)  # a counter-rotating neighbour
    xc, yc = V.vorticity_centroid(x, om + om2, seed=(x0, y0), radius=5 * RC, sign=-1)
    h = RC / 10
    assert np.hypot(xc - x0, yc - y0) < 0.1 * h
    xa, _ = V.vorticity_centroid(x, om + om2, seed=(x0, y0), radius=5 * RC, sign=0)
    assert xa - x0 > RC  # both signs weigh equally in omega^2: pulled towards the neighbour
    with pytest.raises(ValueError):
        V.vorticity_centroid(x, om, seed=(x0, y0), radius=3 * RC, bounds={1: (10.0, 11.0)})


def test_radial_and_azimuthal_maps_gaussian_vs_rankine(tube_mesh):
    x, vol = tube_mesh.cell_centroid, tube_mesh.cell_volume
    x0, y0 = 0.40 + 4.02 * RC, -0.15 + 2.96 * RC
    om, _ = gauss_fields(x, x0, y0)
    r, prof = V.radial_profile(x, om, (x0, y0), 2 * RC, n_r=16, volume=vol)
    assert np.all(np.isfinite(prof))
    err_g = V.gaussian_profile_error(r, prof, RC, omega_max=om.min())
    assert err_g < 0.01
    g0, rc_fit, res = V.fit_gaussian_profile(r, prof)
    assert abs(g0 - GAM) / GAM < 0.01 and abs(rc_fit - RC) / RC < 0.01 and res < 0.01
    # a Rankine core (uniform vorticity inside r_c) is clearly not Gaussian
    rr = np.hypot(x[:, 0] - x0, x[:, 1] - y0)
    r2, prof2 = V.radial_profile(x, np.where(rr < RC, -1.0, 0.0), (x0, y0), 2 * RC, n_r=16, volume=vol)
    assert V.gaussian_profile_error(r2, prof2, RC) > 0.15
    # azimuthal distribution: flat for the axisymmetric vortex
    th, az = V.azimuthal_distribution(x, om, (x0, y0), RC, n_theta=8, volume=vol)
    assert np.std(az) / abs(np.mean(az)) < 0.04  # sampling noise of ~40 cells per sector
    assert abs(np.sum(az * np.cos(2 * th)) / np.sum(np.abs(az))) < 0.01
    # ... and a cos(2 theta) pattern for a vortex elongated along x (Fig 12a)
    om_e, _ = gauss_fields(x, x0, y0, stretch=1.3)
    th, az_e = V.azimuthal_distribution(x, np.abs(om_e), (x0, y0), RC, n_theta=8, volume=vol)
    c2 = np.sum(az_e * np.cos(2 * th)) / np.sum(np.abs(az_e))
    assert c2 > 0.08
    pm = V.polar_map(x, om, (x0, y0), RC, n_r=5, n_theta=8, volume=vol)
    assert pm.mean.shape == (5, 8) and pm.count.sum() == np.sum(rr < RC)


def test_core_radius_is_rc_within_a_cell(tube_mesh):
    x, vol = tube_mesh.cell_centroid, tube_mesh.cell_volume
    h = RC / 10
    for fx, fy in ((4.0, 3.0), (4.33, 2.71), (3.77, 3.49)):
        x0, y0 = 0.40 + fx * RC, -0.15 + fy * RC
        _, u = gauss_fields(x, x0, y0)
        rcore = V.core_radius(x, u, (x0, y0), 2.5 * RC, n_bins=25, volume=vol, sense=-1)
        assert abs(rcore - RC) < h  # the paper's definition of r_c
        assert abs(rcore - R_UMAX) < 0.25 * h  # and the true maximum of eq. 16 with eta_1 = 1.27
    # a vortex twice as big: r_c doubles
    _, u = gauss_fields(x, x0, y0, rc=1.5 * RC)
    assert abs(V.core_radius(x, u, (x0, y0), 2.8 * RC, 28, vol, -1) - 1.5 * R_UMAX) < 0.3 * h


def test_circulation_area_and_line_integrals(tube_mesh):
    x, vol = tube_mesh.cell_centroid, tube_mesh.cell_volume
    x0, y0 = 0.40 + 4.11 * RC, -0.15 + 3.05 * RC
    om, u = gauss_fields(x, x0, y0)
    R = 2.8 * RC
    exact = GAM * -np.expm1(-ETA * (R / RC) ** 2)
    g_area = -V.circulation(x, om, vol, (x0, y0), R, LZ)
    assert abs(g_area - exact) / exact < 0.01
    g_line = -V.circulation_line(x, u, (x0, y0), R, width=0.2 * RC, volume=vol)
    assert abs(g_line - exact) / exact < 0.005
    assert abs(V.gamma0_gaussian(g_line, R, RC) - GAM) / GAM < 0.005


def _lvx_error(n, R=RC):
    L = 3.2 * RC
    m = box(n, n, 1, (-L / 2, -L / 2, 0), (L / 2, L / 2, LZ), periodic="z")
    x0, y0 = 0.137 * L / n, -0.291 * L / n
    _, u = gauss_fields(m.cell_centroid, x0, y0)
    L_num = V.angular_momentum(m.cell_centroid, u, m.cell_volume, (x0, y0), R, rho=1000.0, sense=-1)
    L_ex = V.angular_momentum_gaussian(GAM, RC, R, LZ, 1000.0)
    return abs(L_num - L_ex) / L_ex, L_num


def test_angular_momentum_eq30_converges_to_gaussian_integral():
    e1, L1 = _lvx_error(16)
    e2, _ = _lvx_error(48)
    e3, L3 = _lvx_error(128)
    assert L1 > 0 and L3 > 0  # sense=-1: clockwise vortex gives a positive L_vx
    assert e3 < 0.01
    assert e3 < 0.35 * e1 and e2 < e1
    # analytic integral: for R -> infinity the bracket -> R^2/2 - r_c^2/(2 eta)
    big = V.angular_momentum_gaussian(GAM, RC, 50 * RC, LZ)
    assert np.isclose(big, 1000 * LZ * GAM * ((50 * RC) ** 2 / 2 - RC**2 / (2 * ETA)))


def test_peak_vorticity_and_measure_vortex(tube_mesh):
    x, vol = tube_mesh.cell_centroid, tube_mesh.cell_volume
    x0, y0 = 0.40 + 4.0 * RC, -0.15 + 2.5 * RC
    h = RC / 10
    om, u = gauss_fields(x, x0, y0)
    om_w, _ = add_wall_layer(x, om, -0.15, h, 3 * om.min())
    snap = V.measure_vortex(0.1, x, vol, om_w, u, seed=(x0 + 0.5 * RC, y0), window_radius=3 * RC, core_r=RC,
                            thickness=LZ, walls=[(1, -0.15)], wall_margin=3 * h)
    peak = GAM * ETA / (np.pi * RC**2)
    assert abs(snap.omega_peak - peak) / peak < 0.01  # not the wall layer's 3x larger value
    assert np.hypot(snap.xc - x0, snap.yc - y0) < 0.05 * h
    assert abs(snap.r_core - R_UMAX) < 0.3 * h
    assert abs(snap.gamma - GAM) / GAM < 0.02
    assert snap.l_vx > 0


@pytest.mark.parametrize("kind", ["hex", "prism"])
def test_measure_vortex_on_the_paper_grid(kind):
    # the paper's vortex-tube grid: h = h_jet/80 = 1.25 mm (about r_c/9), L_z = 5 mm over 4 cells
    h = 1.25e-3
    m = box(48, 40, 4, (0.50, -0.15, 0.0), (0.50 + 48 * h, -0.15 + 40 * h, LZ), periodic="z", kind=kind)
    x, vol = m.cell_centroid, m.cell_volume
    x0, y0 = 0.50 + 24.3 * h, -0.15 + 21.6 * h
    om, u = gauss_fields(x, x0, y0, gamma0=0.0207)
    s = V.measure_vortex(0.0, x, vol, om, u, seed=(x0 - 5 * h, y0 + 4 * h), window_radius=3 * RC, core_r=RC,
                         thickness=LZ, walls=[(1, -0.15)], wall_margin=3 * h)
    assert np.hypot(s.xc - x0, s.yc - y0) < 0.05 * h
    assert abs(s.r_core - RC) < h
    assert abs(V.gamma0_gaussian(s.gamma, 3 * RC, RC) - 0.0207) / 0.0207 < 0.03


_GRID = None


def _grid():
    global _GRID
    if _GRID is None:
        h = RC / 8
        g = (np.arange(64) + 0.5) * h
        X, Y = np.meshgrid(g, g, indexing="ij")
        _GRID = (np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1), h)
    return _GRID


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(fx=st.floats(0.0, 1.0), fy=st.floats(0.0, 1.0), rw=st.floats(2.5, 3.5))
def test_centroid_subcell_for_any_offset(fx, fy, rw):
    x, h = _grid()
    x0, y0 = (32 + fx) * h, (30 + fy) * h
    om, _ = gauss_fields(x, x0, y0)
    xc, yc = V.vorticity_centroid(x, om, seed=(x0 + h, y0 - h), radius=rw * RC, sign=-1)
    assert abs(xc - x0) < 0.02 * h and abs(yc - y0) < 0.02 * h
