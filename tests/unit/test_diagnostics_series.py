"""Trajectory tools, decay rate (eq. 31), W (eq. 29) and E (eq. 32) on synthetic series with
known answers, and the vortex tracker on a moving discretised vortex."""

import numpy as np
import pytest

from ufvm.diagnostics import series as S
from ufvm.mesh.generate import box

H = S.H_JET


def test_fit_line_exact_slope_and_r2():
    x = np.linspace(0.0, 2.0, 12)
    # residual orthogonal to [1, x] with known norm: R^2 = 1 - |e|^2 / (a^2 Sxx + |e|^2)
    e = np.cos(3.1 * x)
    A = np.stack([np.ones_like(x), x], axis=1)
    e = e - A @ np.linalg.lstsq(A, e, rcond=None)[0]
    e *= 0.7 / np.linalg.norm(e)
    a, b = 2.5, -1.0
    sl, ic, r2 = S.fit_line(x, a * x + b + e)
    sxx = ((x - x.mean()) ** 2).sum()
    assert np.isclose(sl, a, atol=1e-12) and np.isclose(ic, b, atol=1e-12)
    assert np.isclose(r2, 1 - 0.49 / (a * a * sxx + 0.49), atol=1e-12)


def test_convective_speed_and_mean_height():
    t = np.linspace(0.0, 10.0, 1000)
    U = 0.14 * 0.33
    X = 0.05 + U * t + 1e-3 * np.sin(7 * t)
    Y = -0.27 * H + 2e-4 * np.sin(11 * t)
    assert abs(S.convective_speed(t, X) - U) / U < 0.02
    assert abs(S.convective_speed(t, X, x_window=(0.2, 0.5)) - U) / U < 0.02
    m, sd = S.mean_height(Y, X, x_window=(0.2 * 1, 0.5))
    assert abs(m + 0.27 * H) < 2e-5 and 1e-4 < sd < 2e-4
    with pytest.raises(ValueError):
        S.convective_speed(t, X, x_window=(5.0, 6.0))


def _runs(eps_ref=-2.0e-4, ratio=1.3, U1=0.046, U2=0.044, noise=0.0, seed=0):
    """Two runs crossing the window at different speeds, L linear in t with slopes eps, ratio*eps."""
    rng = np.random.default_rng(seed)
    t1 = np.linspace(0, 20, 801)
    t2 = np.linspace(0, 20, 613)
    X1 = 0.45 + U1 * t1
    X2 = 0.45 + U2 * t2
    L1 = 1e-3 + eps_ref * t1 + noise * rng.standard_normal(t1.size)
    L2 = 1e-3 + ratio * eps_ref * t2 + noise * rng.standard_normal(t2.size)
    return t1, L1, X1, t2, L2, X2


def test_decay_rate_and_E_known_answer():
    t1, L1, X1, t2, L2, X2 = _runs()
    assert np.isclose(S.decay_rate(t1, L1, X1, S.X_WINDOW), -2.0e-4, rtol=1e-10)
    E = S.decay_rate_change(t1, L1, X1, t2, L2, X2)
    assert np.isclose(E, 30.0, rtol=1e-9)  # faster decay with volumetric coupling: E > 0
    # slower decay gives E < 0
    assert S.decay_rate_change(*_runs(ratio=0.8)) == pytest.approx(-20.0)
    # invariant under L -> -L (clockwise/ccw sign of L_vx)
    assert S.decay_rate_change(t1, -L1, X1, t2, -L2, X2) == pytest.approx(30.0)
    # noisy series: the least-squares slope still recovers E
    En = S.decay_rate_change(*_runs(noise=2e-7, seed=4))
    assert abs(En - 30.0) < 2.0
    # only the window matters: a different rate outside it does not change E
    L2b = np.where(X2 < S.X_WINDOW[0], L2 + 5e-4 * (X2 - S.X_WINDOW[0]), L2)
    assert S.decay_rate_change(t1, L1, X1, t2, L2b, X2) == pytest.approx(30.0)


def test_W_known_answer_on_common_x():
    X1 = np.linspace(0.45, 0.62, 57)
    X2 = np.sort(np.random.default_rng(1).uniform(0.45, 0.62, 91))
    X2[0], X2[-1] = 0.45, 0.62
    wp = lambda X: 120.0 - 50.0 * (X - 0.5)  # noqa: E731  linear: interpolation is exact
    assert S.peak_vorticity_increase(X1, wp(X1), X2, 1.1 * wp(X2)) == pytest.approx(10.0, abs=1e-9)
    assert S.peak_vorticity_increase(X1, wp(X1), X2, 1.1 * wp(X2), mode="mean_of_ratio") == pytest.approx(10.0)
    # sign of omega does not matter (clockwise vortex: omega_p negative)
    assert S.peak_vorticity_increase(X1, -wp(X1), X2, -1.1 * wp(X2)) == pytest.approx(10.0, abs=1e-9)
    # a bump of the volumetric run outside the window is ignored, inside it counts
    bump = lambda X, c: 1.0 + 0.5 * np.exp(-((X - c) / 0.005) ** 2)  # noqa: E731
    assert S.peak_vorticity_increase(X1, wp(X1), X2, wp(X2) * bump(X2, 0.46)) == pytest.approx(0.0, abs=1e-6)
    assert S.peak_vorticity_increase(X1, wp(X1), X2, wp(X2) * bump(X2, 0.55)) > 1.0
    with pytest.raises(ValueError):  # the series must cover the window
        S.peak_vorticity_increase(X1[X1 < 0.56], wp(X1[X1 < 0.56]), X2, wp(X2))


RC, LZ = 1.145e-2, 0.005


def gauss_fields(x, x0, y0, gamma0=0.0159, rc=RC, eta=1.27):
    """Clockwise Gaussian vortex (eqs 16, 18) at the cell centroids: (omega_z, u)."""
    dx, dy = x[:, 0] - x0, x[:, 1] - y0
    r2 = dx * dx + dy * dy
    a = eta / rc**2
    f = gamma0 / (2 * np.pi) * -np.expm1(-a * r2) / r2
    u = np.stack([f * dy, -f * dx, 0 * dx], axis=1)
    return -gamma0 * a / np.pi * np.exp(-a * r2), u


def test_tracker_follows_a_moving_vortex():
    m = box(90, 40, 1, (0.4, -0.15, 0), (0.4 + 9 * RC, -0.15 + 4 * RC, LZ), periodic="z")
    x, vol = m.cell_centroid, m.cell_volume
    U = 0.046
    tr = S.VortexTracker(window_radius=1.8 * RC, core_r=RC, thickness=LZ, seed=(0.4 + 2.5 * RC, -0.15 + 2 * RC),
                         walls=[(1, -0.15)], wall_margin=2e-3, measure_core=False)
    ts = np.linspace(0, 0.8, 9)
    for t in ts:
        om, u = gauss_fields(x, 0.4 + 2.2 * RC + U * t, -0.15 + 2.03 * RC)
        tr.update(t, x, vol, om, u)
    a = tr.arrays()
    assert set(a) >= {"t", "xc", "yc", "omega_peak", "l_vx", "gamma"}
    assert abs(S.convective_speed(a["t"], a["xc"]) - U) / U < 1e-3
    assert abs(S.mean_height(a["yc"])[0] - (-0.15 + 2.03 * RC)) < 1e-5
    assert np.allclose(a["l_vx"], a["l_vx"][0], rtol=0.02)
