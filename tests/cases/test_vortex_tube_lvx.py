"""The L_vx estimators of the vortex-tube study (docs/decisions.md "Vortex-tube study: L_vx
across the cells") and the bubbles' time level of Table VI, on synthetic data and on the
committed runs of results/vortex_tube/velocity_sqrtC/runs (a few seconds, no flow solved)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ufvm.diagnostics.series import cell_phase, decay_fit, decay_rate, remove_cell_oscillation
from ufvm.diagnostics.vortex import angular_momentum, angular_momentum_gaussian
from ufvm.study.metrics_vortex_tube import (RC_PAPER, VortexTrack, TrackedSettling, angular_momentum_area,
                                            bubble_time_core, settling)

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "results/vortex_tube/velocity_sqrtC/runs"
H = 1.25e-3  # the paper grid's spacing (Table IV)
XW = (0.52, 0.58)  # the W/E window, X_c = 5.2-5.8 h_jet


def _gaussian_grid(centre, n=48, h=H, gamma0=0.0159, rc=RC_PAPER, lz=5e-3):
    """Cell centres, volumes and the velocity of eq. 16's clockwise vortex on a uniform grid."""
    from ufvm.analytic.flows import GaussianVortex

    g = (np.arange(n) - n / 2 + 0.5) * h
    X, Y = np.meshgrid(g, g)
    x = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    v = GaussianVortex(gamma0=gamma0, rc=rc, center=(centre[0], centre[1]), sense=-1.0)
    u = v.velocity(x)
    return x, np.full(X.size, h * h * lz), u, lz


def test_area_weighted_lvx_does_not_jump_across_a_cell():
    """A Gaussian vortex moved across one cell: eq. 30 with whole cells jumps by a few per
    cent, the area-weighted sum by far less, and both approach the analytic integral."""
    hard, area = [], []
    for s in np.linspace(0.0, H, 33):
        x, V, u, lz = _gaussian_grid((s, 0.3 * s))
        c = (s, 0.3 * s)
        hard.append(angular_momentum(x, u, V, c, RC_PAPER, sense=-1))
        area.append(angular_momentum_area(x, u, V, c, RC_PAPER, H, sense=-1))
    hard, area = np.array(hard), np.array(area)
    exact = angular_momentum_gaussian(0.0159, RC_PAPER, RC_PAPER, 5e-3)
    assert np.ptp(hard) / exact > 0.01
    assert np.ptp(area) < 0.1 * np.ptp(hard)
    assert abs(area.mean() / exact - 1) < 5e-3


def test_decay_fit_recovers_the_rate_beside_a_cell_oscillation():
    """L = a + eps t + a step function of the cell phase + noise: the cell-phase model finds
    eps with a smaller error and a smaller residual than the line; without a cell it is the line."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 0.9, 611)
    X = 0.52 + 0.0672 * t
    ph = cell_phase(X, H)
    osc = np.where((ph > 0.25) & (ph < 0.4), -0.8, 0.0) + np.where(ph > 0.85, 0.5, 0.0)
    eps = -1.2
    L = 3.6 + eps * t + 0.6 * (osc - osc.mean()) + 0.02 * rng.standard_normal(t.size)
    f0 = decay_fit(t, L, X, cell=None)
    f1 = decay_fit(t, L, X, cell=H, harmonics=12)
    assert f0.eps == pytest.approx(decay_rate(t, L), rel=1e-12)
    assert f1.residual_rms < 0.5 * f0.residual_rms
    assert abs(f1.eps - eps) < 3 * f1.stderr + 1e-9
    assert f1.stderr_ols < f0.stderr_ols
    with pytest.raises(ValueError, match="cell crossings"):  # a window within one cell: no model
        decay_fit(t[:20], L[:20], X[:20], cell=H, harmonics=2)
    m, clean = remove_cell_oscillation(t, L, X, H, 12, degree=1)
    assert m.all() and np.std(clean - (3.6 + eps * t)) < 0.5 * np.std(L - (3.6 + eps * t))


def _track(name):
    return np.genfromtxt(RUNS / f"{name}__track.csv", delimiter=",", names=True)


def test_committed_lvx_oscillation_and_the_cell_model():
    """The one-way C = 1.0 run: the peak-to-peak L_vx about the eq-31 line over the W/E window
    is ~1.5x the decay there; the cell-phase model halves it (and more for the rms), and eps
    moves by under 0.5 %."""
    a = _track("C1.0_one-way")
    f0 = decay_fit(a["t"], a["l_vx"], a["xc"], XW, cell=None)
    f1 = decay_fit(a["t"], a["l_vx"], a["xc"], XW, cell=H, harmonics=8, lag=f0.lag)
    assert 1.3 < f0.residual_ptp / f0.decay < 1.7
    assert f1.residual_ptp < 0.6 * f0.residual_ptp
    assert f1.residual_rms < 0.4 * f0.residual_rms
    assert abs(f1.eps / f0.eps - 1) < 5e-3
    f0 = decay_fit(a["t"], a["l_vx"], a["xc"], XW, cell=None, lag=f1.lag)
    assert f1.stderr < f0.stderr


def _settle(run, d, core_time):
    b = np.genfromtxt(RUNS / f"{run}__bubbles.csv", delimiter=",", names=True)
    tr = _track(run)
    t_s = tr["t"][1:]
    ids = np.unique(b["bubble"]).astype(int)
    B = np.full((t_s.size, ids.max() + 1, 3), np.nan)
    k = np.searchsorted(t_s, b["t"] - 1e-12)
    B[k, b["bubble"].astype(int), 0] = b["x"]
    B[k, b["bubble"].astype(int), 1] = b["y"]
    B[k, b["bubble"].astype(int), 2] = b["status"]
    d_of_id = np.zeros(ids.max() + 1, int)
    d_of_id[b["bubble"].astype(int)] = b["d_um"].astype(int)
    xc, yc = tr["xc"][1:], tr["yc"][1:]
    if core_time == "bubbles":
        _, xb, yb = bubble_time_core(tr["t"], tr["xc"], tr["yc"], t_s, staggered=not run.endswith("one-way"))
        w = (xc >= 0.52) & (xc <= 0.59)
        B[~w] = np.nan
        return settling((-np.inf, np.inf), {"xc": xb, "yc": yb}, B, [d], d_of_id)[str(d)]["r_s_over_rc"]
    return settling((0.52, 0.59), {"xc": xc, "yc": yc}, B, [d], d_of_id)[str(d)]["r_s_over_rc"]


@pytest.mark.parametrize("C,d", [(1.0, 500), (1.6, 700)])
def test_two_way_r_s_against_one_way_at_the_bubbles_time_level(C, d):
    """The two-way runs' bubbles live half a step after the flow (t^{n+3/2}): measured from the
    core of the flow's step, their r_s lies 1-2.5 % above the one-way run's (the committed
    Table VI); from the core at their own time level, within 0.3 % (the paper: under 1 %)."""
    one = _settle(f"C{C}_one-way", d, "step")
    assert _settle(f"C{C}_one-way", d, "bubbles") == pytest.approx(one, rel=1e-12)
    step = _settle(f"C{C}_d{d}_two-way", d, "step")
    bub = _settle(f"C{C}_d{d}_two-way", d, "bubbles")
    assert 0.01 < step / one - 1 < 0.025
    assert abs(bub / one - 1) < 3e-3


def test_bubble_time_core_is_half_a_step_later():
    t = np.array([0.0, 0.1, 0.3, 0.6])
    x = 2.0 * t
    tb, xb, yb = bubble_time_core(t, x, -t, t[1:], staggered=True)
    assert np.allclose(tb, [0.15, 0.4, 0.75]) and np.allclose(xb, 2 * tb) and np.allclose(yb, -tb)
    tb, xb, _ = bubble_time_core(t, x, -t, t[1:], staggered=False)
    assert np.allclose(tb, t[1:]) and np.allclose(xb, x[1:])


def test_the_new_keys_default_to_todays_measurement():
    """decay_fit, area_file and core_time default to what the running studies measure (the
    line, no area series, the flow's core), so their outputs keep their meaning."""
    k = {key.name: key.default for key in VortexTrack.keys}
    assert k["decay_fit"] == "linear" and k["area_file"] is None and k["cell_size"] is None
    s = {key.name: key.default for key in TrackedSettling.keys}
    assert s["core_time"] == "step"
