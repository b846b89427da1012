"""Fast pipeline checks of the Fig. 3 (cases/gaussian_vortex/run_fig3.py) and Figs 6-7
(cases/rankine_bubble/run.py) study scripts: measurement functions on synthetic data and the
quick modes end to end on tiny meshes."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _load(name, rel):
    spec = importlib.util.spec_from_file_location(name, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


fig3 = _load("run_fig3", "cases/gaussian_vortex/run_fig3.py")
rkb = _load("rankine_bubble_run", "cases/rankine_bubble/run.py")


def test_settling_relative_to_drifting_centre_recovers_known_point():
    """A bubble sitting at a fixed offset from a vortex centre that drifts (and oscillating
    about it) averages to that offset once measured relative to the per-sample centre."""
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 2.0, 401)
    centre = np.stack([1e-3 * t + 2e-4 * np.sin(7 * t), -5e-4 * t], axis=1)
    r0, th0 = 0.3 * fig3.RC, 0.6
    wob = 1e-5 * np.sin(2 * np.pi * 40 * t)  # symmetric oscillation, averages out over whole periods
    xb = np.empty((t.size, 2, 2))
    for j, (r, th) in enumerate([(r0, th0), (0.5 * r0, 1.2)]):
        xb[:, j, 0] = centre[:, 0] + (r + wob) * np.cos(th)
        xb[:, j, 1] = centre[:, 1] + (r + wob) * np.sin(th)
    r, th, sr, sth, n = fig3.settling_average(t, xb, centre, 1.8, 1.9)
    assert n == 21
    assert r[0] == pytest.approx(r0, rel=1e-3) and th[0] == pytest.approx(th0, abs=1e-9)
    assert r[1] == pytest.approx(0.5 * r0, rel=2e-3) and th[1] == pytest.approx(1.2, abs=1e-9)
    # measured from the fixed origin instead, the drift would bias it by ~1.8 mm
    r_abs, _, _, _, _ = fig3.settling_average(t, xb, np.zeros_like(centre), 1.8, 1.9)
    assert abs(r_abs[0] - r0) > 1e-4
    del rng


def test_vortex_state_on_exact_gaussian_field():
    """Centroid and eq. 18 fit of the initial Navier-Stokes field (eq. 16 on the 32x32x2 box)."""
    from ufvm.loop import Simulation

    case = fig3.build_case(0.04, "32x2", t_end=0.0004)
    sim = Simulation(case)
    c, g, rc, circ = fig3.vortex_state(sim.mesh, sim.solver, np.zeros(2))
    assert np.hypot(*c) < 1e-6
    assert g == pytest.approx(0.04, rel=0.02)
    assert rc == pytest.approx(fig3.RC, rel=0.03)
    assert circ == pytest.approx(0.04 * (1 - np.exp(-4 * fig3.ETA1)), rel=0.03)


def test_fig3_quick_writes_csv_columns(tmp_path):
    fig3.main(["--quick", "--serial", "--gammas", "0.04", "--out", str(tmp_path)])
    with (tmp_path / "fig3_quick.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["case"]) for r in rows] == [2, 5, 7, 10, 13]
    assert list(rows[0]) == fig3.COLUMNS
    for r in rows:
        assert float(r["Gamma_0"]) == 0.04
        assert np.isfinite(float(r["rs_dem"])) and np.isfinite(float(r["rs_th12"]))
    meta = json.loads((tmp_path / "fig3_quick.json").read_text())
    assert meta["command"].startswith("python cases/gaussian_vortex/run_fig3.py") and meta["commit"]
    import matplotlib.image as mpimg

    assert mpimg.imread(tmp_path / "fig3_quick.png").shape[:2] == (780, 1560)  # 12 x 6 in at 130 dpi


def test_rankine_error_norm_known_answer():
    """r_err from a reference shifted by a known radial offset: L2 = offset / r_c."""
    t = np.linspace(0, 1e-3, 101)
    th = 3000 * t
    ref = np.stack([0.009 * np.cos(th), 0.009 * np.sin(th)], axis=1)
    run = {"t_bubble": t, "x": ref * (1 + 0.01)}
    e = rkb.errors(run, t, ref, rc=0.009)
    assert e["L2"] == pytest.approx(0.01, rel=1e-9)
    assert e["max"] == pytest.approx(0.01, rel=1e-9)
    assert rkb.choose_dt(3e-5, 1e-4) == (pytest.approx(2.5e-5), 4)
