"""The Fig. 3 study (cases/gaussian_vortex/study_fig3.toml + analysis.py) and the Figs 6-7 study
(cases/rankine_bubble/study.toml + analysis.py): the measurement functions on synthetic data
and exact fields, and the quick studies end to end on tiny meshes."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from ufvm.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _load(name, rel):
    spec = importlib.util.spec_from_file_location(name, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


fig3 = _load("fig3_analysis", "cases/gaussian_vortex/analysis.py")
rkb = _load("rankine_bubble_analysis", "cases/rankine_bubble/analysis.py")


def test_settling_relative_to_drifting_centre_recovers_known_point():
    """A bubble sitting at a fixed offset from a vortex centre that drifts (and oscillating
    about it) averages to that offset once measured relative to the per-sample centre."""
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


def test_vortex_state_on_exact_gaussian_field():
    """Centroid and eq. 18 fit of the initial Navier-Stokes field (eq. 16 on the 32x32x2 box)
    of the study's Gamma_0 = 0.04 run."""
    from ufvm.loop import Simulation
    from ufvm.study import sweep
    from ufvm.study.metrics import vortex_state

    cfg = sweep.load_study(ROOT / "cases" / "gaussian_vortex" / "study_fig3.toml",
                           ['case.mesh.resolution="32x2"', "case.time.end=0.0004"])
    run = next(r for r in sweep.plan(cfg) if r["name"] == "G0.04")
    sim = Simulation(sweep.make_case(cfg, run))
    assert len(sim.case["bubbles"]["inject"]) == 5  # Table I cases 2, 5, 7, 10, 13
    c, g, rc, circ = vortex_state(sim, np.zeros(2), fig3.RC)
    assert np.hypot(*c) < 1e-6
    assert g == pytest.approx(0.04, rel=0.02)
    assert rc == pytest.approx(fig3.RC, rel=0.03)
    assert circ == pytest.approx(0.04 * (1 - np.exp(-4 * fig3.ETA1)), rel=0.03)


def test_fig3_study_plans_the_table_I_cases():
    from ufvm import constants as C
    from ufvm.study import sweep

    cfg = sweep.load_study(ROOT / "cases" / "gaussian_vortex" / "study_fig3.toml")
    cases = {r["name"]: sweep.make_case(cfg, r) for r in sweep.plan(cfg)}
    assert list(cases) == ["G0.02", "G0.03", "G0.04", "G0.05"]
    got = sorted((c["initial"]["params"]["gamma"], inj["diameter"]) for c in cases.values()
                 for inj in c["bubbles"]["inject"])
    assert got == sorted((g, d) for d, g, _ in C.TABLE_I.values())  # all 14, each in its Gamma_0 run
    for c in cases.values():
        assert c["mesh"]["resolution"] == "64x1" and c["time"]["end"] == 1.9 and c["time"]["dt"] == 4e-4
        assert c["bubbles"]["adaptive"] and c["bubbles"]["coupling"] == "one-way"
        assert {tuple(i["position"]) for i in c["bubbles"]["inject"]} == {(0.01145, 0.0, 0.00229)}


def test_fig3_quick_study_and_analysis(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["study", str(ROOT / "cases" / "gaussian_vortex" / "study_fig3.toml"), "--quick"]) == 0
    s = json.loads((tmp_path / "results" / "fig3_quick" / "summary.json").read_text())
    for r in s["runs"]:  # the start, every 0.05 s (none here) and the window 0.01-0.02 s every 5 steps
        t = r["metrics"]["track"]["t"]
        assert t[0] == 0.0 and t[-1] == pytest.approx(0.02) and len(t) == 7
        assert np.allclose(np.diff(t[1:]), 0.002)  # 5 steps of 4e-4 s
    # [study] analysis: the study ran analysis.py on its results folder; by hand it makes the same table
    made = (tmp_path / "results" / "fig3_quick" / "fig3_quick.csv").read_text()
    fig3.main(["results/fig3_quick", "--out", str(tmp_path / "out")])
    assert (tmp_path / "out" / "fig3_quick.csv").read_text() == made
    with (tmp_path / "out" / "fig3_quick.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["case"]) for r in rows] == list(range(1, 15))
    assert list(rows[0]) == fig3.COLUMNS
    for r in rows:
        assert int(r["n_samples"]) == 6  # 0.01, 0.012, ..., 0.02 s
        assert np.isfinite(float(r["rs_dem"])) and np.isfinite(float(r["rs_th12"]))
    meta = json.loads((tmp_path / "out" / "fig3_quick.json").read_text())
    assert meta["command"].startswith("python cases/gaussian_vortex/analysis.py") and meta["commit"]
    assert meta["study_command"].startswith("ufvm study") and meta["n_cases"] == 14
    import matplotlib.image as mpimg

    assert mpimg.imread(tmp_path / "out" / "fig3_quick.png").shape[:2] == (780, 1560)  # 12 x 6 in at 130 dpi


def test_rankine_error_norm_known_answer():
    """r_err from a reference shifted by a known radial offset: L2 = offset / r_c."""
    t = np.linspace(0, 1e-3, 101)
    th = 3000 * t
    ref = np.stack([0.009 * np.cos(th), 0.009 * np.sin(th)], axis=1)
    run = {"t_bubble": t, "x": ref * (1 + 0.01)}
    e = rkb.errors(run, t, ref, rc=0.009)
    assert e["L2"] == pytest.approx(0.01, rel=1e-9)
    assert e["max"] == pytest.approx(0.01, rel=1e-9)


def test_rankine_bubble_study_steps_land_on_the_end_time():
    """dt = T / n per level, n = 132, 269, 544 (CFL 1 at t = 0: the former run.py --cfl 1.0)."""
    from ufvm.study import sweep

    cfg = sweep.load_study(ROOT / "cases" / "rankine_bubble" / "study.toml")
    cases = [sweep.make_case(cfg, r) for r in sweep.plan(cfg)]
    assert [c["mesh"]["resolution"] for c in cases] == ["tiny", "small", "medium"]
    assert [c["time"]["dt"] for c in cases] == [4e-3 / 132, 4e-3 / 269, 4e-3 / 544]
    assert all(c["bubbles"]["coupling"] == "volumetric" and c["bubbles"]["dt"] == 1e-6 for c in cases)


def test_rankine_bubble_quick_study_and_analysis(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["study", str(ROOT / "cases" / "rankine_bubble" / "study.toml"), "--quick"]) == 0
    s = json.loads((tmp_path / "results" / "rankine_bubble_quick" / "summary.json").read_text())
    (run,) = s["runs"]
    tr = run["metrics"]["track"]
    assert run["steps"] == 17 and len(tr["t"]) == 18 and len(tr["t_b"]) == 17
    # volumetric coupling is staggered: the bubbles live half a step ahead of the flow
    assert tr["t_b"][-1] - tr["t"][-1] == pytest.approx(0.5 * 5e-4 / 17)
    assert 0.9 < tr["cfl0"] < 1.0  # the rounded step is just under CFL 1
    made = json.loads((tmp_path / "results" / "rankine_bubble_quick" / "quick_errors.json").read_text())
    rkb.main(["--quick", "--out", str(tmp_path / "out")])
    e = json.loads((tmp_path / "out" / "quick_errors.json").read_text())
    assert e["levels"] == made["levels"] and e["order"] == made["order"]  # [study] analysis: the same errors
    lv = e["levels"]["tiny"]
    # 0.5 ms: the bubble has spiralled in from 0.95 r_c to ~0.73 r_c, the NS trajectory within
    # 3 % of r_c of direct integration all along and 0.5 % at the end
    assert 0.6 < lv["r_end_over_rc"] < 0.85 and abs(lv["r_end_over_rc"] - lv["r_end_dirint_over_rc"]) < 0.005
    assert 0 < lv["L2_r_err"] < 0.02 and lv["max_r_err"] < 0.03
    rows = (tmp_path / "out" / "quick_trajectories.csv").read_text().splitlines()
    assert rows[0].startswith("level,t_s,x_over_rc") and len(rows) == 19
