"""The vortex-tube study (cases/vortex_tube/study.toml, a sweep study of ufvm/study/sweep.py
with the metric kinds of ufvm/study/metrics_vortex_tube.py, issue #15): the plan of Table V,
a reduced study end to end (precursor per strength -> its final state -> bubble runs released
relative to the moving core under the three couplings -> the series -> analysis.py's tables
and figures), resumability (an interrupted run picks up where it stopped, its samplers too)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ufvm.errors import CaseError, RunFolderError
from ufvm.study import metrics_vortex_tube as mvt
from ufvm.study import sweep

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "cases" / "vortex_tube" / "study.toml"

D1100 = "0.0010999999999999998"


def _inj(d: str) -> str:
    return f"{{position = [0.5, -0.03, 0.0025], diameter = {d}, density = 1.2, count = 8, interval = 0.01}}"


def _bubbles(couplings=("one-way", "two-way", "volumetric"), d=D1100, label="d1100") -> str:
    """--set sweep.bubbles={values, labels}: one size, the given couplings (kernel: 1 cell)."""
    vals = ", ".join(f'[true, "{cp}", 1.0, "cells", [{_inj(d)}]]' for cp in couplings)
    labs = ", ".join(f'"{cp}"' if cp == "one-way" else f'"{label}_{cp}"' for cp in couplings)
    return f"sweep.bubbles={{values = [{vals}], labels = [{labs}]}}"


def _over(tmp: Path, *extra, couplings=("one-way", "two-way", "volumetric")):
    """A small study: C = 1, 1100 um, the release at X_c = 0.3 h_jet, bubble runs that stop 0.02
    h_jet later (about 15 steps: the 8 releases, 10 ms apart, and a few samples after)."""
    return [f'study.runs="{tmp / "runs"}"', "sweep.strength=[1.0]", _bubbles(couplings),
            "metric.pre_track.stop_x=0.3", "metric.track.relative_to=0.3", "metric.track.stop_x=0.32",
            "metric.track.snapshot_x=0.31", "metric.track.decay_window=[0.303, 0.318]",
            "metric.settling.relative_to=0.3", "metric.settling.x_window=[0.3, 0.32]",
            "study.checkpoint_every=4", *extra]


def _read(p):
    return np.genfromtxt(p, delimiter=",", skip_header=1)


def test_eq26_gamma_and_velocity_x_c():
    """The study's inlet factors are the paper's C (velocity x C, docs/decisions.md): eq. 26
    gives Gamma_0 ~ C^2 (159 / 268 / 406 cm^2/s); velocity x sqrt(C), the alternative, gives the
    paper's printed 159 / 207 / 254."""
    cfg = sweep.load_study(STUDY)
    ax = next(a for a in cfg["sweep"] if a["name"] == "strength")
    assert ax["keys"] == ["boundary.inlet.C"] and ax["labels"] == ["C1.0", "C1.3", "C1.6"]
    assert ax["values"] == [1.0, 1.3, 1.6]
    co = sweep.make_case(cfg, sweep.plan(cfg)[0])["boundary"]["inlet"]["coefficients"]
    g = [mvt.gamma_eq26(s, co) for s in ax["values"]]
    assert g[0] == pytest.approx(0.01585, rel=1e-3)
    assert g[1] / g[0] == pytest.approx(1.69, rel=1e-9) and g[2] / g[0] == pytest.approx(2.56, rel=1e-9)
    assert np.allclose(np.array(g) * 1e4, [159, 268, 406], atol=1.5)
    gs = [mvt.gamma_eq26(math.sqrt(c), co) for c in ax["values"]]
    assert np.allclose(np.array(gs) * 1e4, [159, 207, 254], atol=1.5)


def test_default_plan_is_the_x_c_study_started_with_overrides():
    """The file's default plan is the velocity x C study that was started before it was the
    default (--set sweep.strength=[1.0,1.3,1.6] --set case.solver.threads=1): every run's
    fingerprint (case hash), name and precursor are the same, so the plain command resumes it.
    (The process started with the former file, whose strength values were sqrt(C), named its
    C = 1.3 / 1.6 runs 1.3_... / pre_1.3: those values had no label there.)"""
    cfg = sweep.load_study(STUDY)
    old = sweep.load_study(STUDY, ["sweep.strength=[1.0,1.3,1.6]", "case.solver.threads=1"])
    a, b = sweep.plan(cfg), sweep.plan(old)
    assert len(a) == len(b) == 30
    for ra, rb in zip(a, b):
        assert ra["name"] == rb["name"] and ra["deps"] == rb["deps"]
        assert sweep._fingerprint(sweep.make_case(cfg, ra)) == sweep._fingerprint(sweep.make_case(old, rb)), ra["name"]
    assert sweep.make_case(cfg, a[0])["solver"]["threads"] == 1


def test_progress_fraction_before_the_core_is_tracked():
    """The progress line: the larger of the time fraction and the fraction of the way to
    stop_x from where the core was first tracked after the jet; the jet-phase samples (the
    eq-28 sum over the domain: at t = dt its centroid was at X = 0.95 m, beyond stop_x = 0.5 m,
    which printed -93944476134.9 %) do not count."""
    rows = [[0.001, 0.9536, -0.01], [0.17, 0.0142, -0.02], [0.26, 0.020, -0.02]]
    # during the jet: only the time counts (t / time.end = 0.17 / 15 at the logged sample)
    assert mvt.progress_fraction(rows[:2], 0.17, 15.0, 0.5, 0.27) == pytest.approx((0.17 - 0.001) / (15 - 0.001))
    rows += [[0.30, 0.025, -0.027], [2.0, 0.2625, -0.028]]
    f = mvt.progress_fraction(rows, 2.0, 15.0, 0.5, 0.27)
    assert f == pytest.approx((0.2625 - 0.025) / (0.5 - 0.025))  # halfway from X = 0.025 m to 0.5 m
    assert mvt.progress_fraction(rows, 14.0, 15.0, 0.5, 0.27) == pytest.approx(13.999 / 14.999)  # time nearer
    assert mvt.progress_fraction(rows + [[2.1, 0.51, -0.03]], 2.1, 15.0, 0.5, 0.27) == 1.0
    # a run continuing its precursor: from its first sample (the precursor's last) on
    cont = [[5.0, 0.500, -0.028], [5.5, 0.545, -0.028]]
    assert mvt.progress_fraction(cont, 5.5, 8.0, 0.595, 0.27) == pytest.approx(0.045 / 0.095)
    # no stop position: the time; no samples: 0
    assert mvt.progress_fraction(cont, 5.5, 8.0, None, 0.27) == pytest.approx(0.5 / 3.0)
    assert mvt.progress_fraction([], 1.0, 2.0, 0.5, 0.27) == 0.0


def test_plan_counts_table_v():
    """30 runs: a precursor per strength first (the critical path: a pool takes them before any
    bubble run), one one-way run per strength carrying the 4 sizes, a two-way and a volumetric
    run per strength and size, each starting from the precursor of its strength."""
    cfg = sweep.load_study(STUDY)
    runs = sweep.plan(cfg)
    assert len(runs) == 30
    pre = [r for r in runs if r["kind"] == "precursor"]
    assert [r["name"] for r in pre] == ["pre_C1.0", "pre_C1.3", "pre_C1.6"] and runs[:3] == pre
    assert all("bubbles.inject" not in r["values"] for r in pre)
    one = [r for r in runs if r["name"].endswith("_one-way")]
    assert len(one) == 3
    for r in runs[3:]:
        assert r["deps"] == [f"pre_{r['name'].split('_')[0]}"]
    case = sweep.make_case(cfg, one[0])
    assert [i["diameter"] * 1e6 for i in case["bubbles"]["inject"]] == pytest.approx([500, 700, 900, 1100])
    assert all(i["count"] == 8 and i["interval"] == 0.01 for i in case["bubbles"]["inject"])
    names = {r["name"] for r in runs}
    for C in ("C1.0", "C1.3", "C1.6"):
        for d in (500, 700, 900, 1100):
            assert {f"{C}_d{d}_two-way", f"{C}_d{d}_volumetric"} <= names
    # the quick plan: 2 strengths x (precursor, one-way, 2 sizes x 2 couplings)
    q = sweep.plan(sweep.load_study(STUDY, quick=True))
    assert len(q) == 12 and [r["name"] for r in q[:2]] == ["pre_C1.0", "pre_C1.6"]
    assert "C1.6_d1100_volumetric" in {r["name"] for r in q}


def test_bubble_runs_count_from_their_precursor(tmp_path):
    """[precursor] relative_time: a bubble run's time.end and release times are those of the
    study file after the precursor's final time (0 before the precursor ran)."""
    cfg = sweep.load_study(STUDY, [f'study.runs="{tmp_path}"'])
    run = next(r for r in sweep.plan(cfg) if r["name"] == "C1.3_d700_volumetric")
    c0 = sweep.make_case(cfg, run)
    assert c0["time"]["end"] == 3.0 and c0["bubbles"]["inject"][0]["time"] == 0.0
    (tmp_path / "pre_C1.3").mkdir()
    (tmp_path / "pre_C1.3" / "done.json").write_text(json.dumps({"time": 6.25}))
    c1 = sweep.make_case(cfg, run)
    assert c1["time"]["end"] == 9.25 and c1["bubbles"]["inject"][0]["time"] == 6.25
    assert c1["bubbles"]["coupling"] == "volumetric" and c1["mesh"]["resolution"] == "full-2d"
    assert sweep.make_case(cfg, next(r for r in sweep.plan(cfg) if r["name"] == "pre_C1.3"))["time"]["end"] == 15.0


def test_quick_study_end_to_end(tmp_path):
    """tiny mesh, jet precursor, one strength, one size, three couplings: the whole pipeline,
    with analysis.py's tables and figures."""
    out = tmp_path / "results"
    rc = sweep.run_study(STUDY, out_dir=out, overrides=_over(tmp_path, "metric.pre_track.field_x=[0.1, 0.3]"),
                         quick=True, workers=1)
    assert rc == 0
    summ = json.loads((out / "summary.json").read_text())
    assert summ["complete"] and not summ["runs_failed"] and len(summ["runs_done"]) == 4
    runs = {r["name"]: r for r in summ["runs"]}
    pre = runs["pre_C1.0"]
    pt = pre["metrics"]["pre_track"]
    assert "track" not in pre["metrics"] and "settling" not in pre["metrics"]  # measured_on = "precursor"
    assert pt["gamma0_eq26"] == pytest.approx(0.01585, rel=1e-3) and np.isfinite(pt["gamma_end"])
    # it stopped when the core reached X_c = 0.3 h_jet after the jet (t > 0.27 s)
    assert pt["X_c_end_over_hjet"] >= 0.3 and pre["time"] > 0.27 and pt["last_row"][0] == pre["time"]
    tr_pre = _read(tmp_path / "runs" / "pre_C1.0" / "track.csv")
    assert tr_pre[-2, 1] < 0.03 <= tr_pre[-1, 1] or tr_pre[-2, 0] <= 0.27
    for name in ("C1.0_one-way", "C1.0_d1100_two-way", "C1.0_d1100_volumetric"):
        r = runs[name]
        assert "pre_track" not in r["metrics"]
        tr = _read(tmp_path / "runs" / name / "track.csv")
        # the bubble runs restarted from the precursor's final state: their first core sample is
        # the precursor's last, and they stop when X_c passes 0.32 + (X_c at release - 0.3) h_jet
        np.testing.assert_array_equal(tr[0], tr_pre[-1])
        assert tr[-1, 1] >= (0.32 + tr[0, 1] / 0.1 - 0.3) * 0.1 > tr[-2, 1]
        b = _read(tmp_path / "runs" / name / "bubbles.csv")
        # 8 bubbles of 1100 um released from the precursor's end on, 10 ms apart, at (+1, -1) r_c
        # from the moving core
        assert set(b[:, 2]) == {1100} and set(b[:, 1].astype(int)) == set(range(8))
        assert b[:, 0].min() > pre["time"]
        first = b[b[:, 1] == 0][0]
        assert abs(first[3] - first[6] - 0.01145) < 0.005 and abs(first[4] - first[7] + 0.01145) < 0.005
        s = r["metrics"]["settling"]
        assert s["diameters_um"] == [1100] and s["settling"]["1100"]["n_samples"] > 0
        assert 0 < s["settling"]["1100"]["r_s_over_rc"] < 3
        core = _read(tmp_path / "runs" / name / "core_fig16.csv")  # dx, dy, omega_z about the core
        assert core.ndim == 2 and core.shape[1] == 3 and len(core) > 0 and np.isfinite(core).all()
    # analysis.py ran after the runs: Tables VI-VII beside the paper's, W and E, the figures
    t6 = list(csv.DictReader((out / "table_VI.csv").open()))
    assert [int(r["d_um"]) for r in t6] == [1100] and float(t6[0]["paper_rs_oneway"]) > 0
    assert t6[0]["rs_volumetric"] != "" and t6[0]["rs_two-way"] != ""
    tables = json.loads((out / "tables.json").read_text())
    assert [c["case"] for c in tables["cases"]] == [10]  # case numbering against Table V
    row = tables["cases"][0]
    assert math.isfinite(row["W"]) and math.isfinite(row["E"]) and math.isfinite(row["E_twoway"])
    # the settling point of the table is the run's own metric (the same samples, from the CSVs)
    assert row["rs_volumetric"] == pytest.approx(
        runs["C1.0_d1100_volumetric"]["metrics"]["settling"]["settling"]["1100"]["r_s_over_rc"], rel=1e-6)
    assert "Table VI" in (out / "tables.md").read_text()
    import matplotlib.image as mpimg

    for f, size in (("fig9.png", (440, 605)), ("fig10_trajectory.png", (605, 770)), ("fig11.png", (858, 1045)),
                    ("fig12.png", (462, 1100)), ("fig13.png", (792, 1100)), ("fig14.png", (594, 616)),
                    ("fig15.png", (462, 605)), ("fig16.png", (360, 660)), ("fig17.png", (330, 580)),
                    ("fig18.png", (473, 660)), ("fig20.png", (462, 638)), ("fig21.png", (462, 605))):
        assert mpimg.imread(out / f).shape[:2] == size, f  # a real figure of its size (figsize x dpi)
    # Fig 8 from the precursor's field_x snapshots: omega_z of every cell at the first sample after
    # the jet with X_c >= 0.1 and >= 0.3 h_jet (the stop: the last one is the final state's)
    fz = np.load(tmp_path / "runs" / "pre_C1.0" / "field_fig8.npz")
    assert fz["omega"].shape[0] == 2 and fz["omega"].shape[1] == fz["xy"].shape[0]
    assert np.all(fz["t"] > 0.27) and fz["t"][0] <= fz["t"][1] == pre["time"]
    k = np.searchsorted(tr_pre[:, 0], fz["t"])
    assert np.all(tr_pre[k, 1] >= [0.01, 0.03])
    assert tr_pre[k[0] - 1, 0] <= 0.27 or tr_pre[k[0] - 1, 1] < 0.01  # the first such sample
    assert pt["field_t"] == list(fz["t"])
    assert mpimg.imread(out / "fig8.png").shape[:2] == (450, 950) and (out / "fig8_vorticity.npz").is_file()
    assert "plot_error" not in tables
    # Fig 10 leaves out the jet-phase samples (tracked = 0), which its CSV keeps
    f10 = np.genfromtxt(out / "fig10_trajectory.csv", delimiter=",", names=True)
    assert set(f10["tracked"]) == {0.0, 1.0} and np.all((f10["t"] > 0.27) == (f10["tracked"] == 1))
    assert (out / "runs" / "C1.0_d1100_volumetric__bubbles.csv").read_bytes() == \
        (tmp_path / "runs" / "C1.0_d1100_volumetric" / "bubbles.csv").read_bytes()  # the series copied beside
    # cases/vortex_tube/backfill_precursor_files.py makes a precursor's end snapshot files from
    # its final state as the metric does (for a precursor run under a study file without them):
    # byte for byte the metric's own
    import importlib.util

    spec = importlib.util.spec_from_file_location("vt_backfill", ROOT / "cases" / "vortex_tube" /
                                                  "backfill_precursor_files.py")
    bf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bf)
    files = bf.end_files(STUDY, tmp_path / "runs" / "pre_C1.0", quick=True,
                         overrides=_over(tmp_path, "metric.pre_track.field_x=[0.1, 0.3]"))
    assert sorted(files) == ["core_fig11cd.csv", "radial_fig11d.csv"]
    for name, text in files.items():
        assert text == (tmp_path / "runs" / "pre_C1.0" / name).read_text(), name


def test_lvx_over_other_discs(tmp_path):
    """metric.track.lvx_radii: L_vx of eq 30 over discs of other radii beside the track's, the
    r_c disc repeating the track's l_vx bit for bit, and their eps (issue 20: the paper's E
    implies a one-way decay our r_c disc does not have)."""
    out = tmp_path / "results"
    over = _over(tmp_path, "metric.track.lvx_radii=[1.0, 1.5, 2.0]", couplings=("one-way",))
    assert sweep.run_study(STUDY, out_dir=out, overrides=over, quick=True, workers=1) == 0
    d = tmp_path / "runs" / "C1.0_one-way"
    tr = np.genfromtxt(d / "track.csv", delimiter=",", names=True)
    lr = np.genfromtxt(d / "lvx_radii.csv", delimiter=",", names=True)
    assert lr.dtype.names == ("t", "xc", "yc", "l_vx_1", "l_vx_15", "l_vx_2")  # genfromtxt drops the dot
    k = np.searchsorted(tr["t"], lr["t"])
    np.testing.assert_array_equal(tr["t"][k], lr["t"])
    np.testing.assert_array_equal(tr["l_vx"][k], lr["l_vx_1"])
    np.testing.assert_array_equal(tr["xc"][k], lr["xc"])
    # more of the vortex on a larger disc (the tiny mesh's 25 mm cells: some discs hold the same cells)
    assert np.all(lr["l_vx_15"] >= lr["l_vx_1"]) and np.all(lr["l_vx_2"] >= lr["l_vx_15"])
    assert np.all(lr["l_vx_2"] > lr["l_vx_1"])
    m = json.loads((d / "done.json").read_text())["metrics"]["track"]
    assert set(m["eps_radii"]) == {"1", "1.5", "2"} and m["eps_radii"]["1"] == m["eps"]
    # a radius must be positive
    with pytest.raises(CaseError, match="lvx_radii"):
        sweep.load_study(STUDY, ["metric.track.lvx_radii=[0.0]"], quick=True)


def test_interrupted_study_resumes(tmp_path, monkeypatch):
    """A run interrupted mid-way resumes from its newest checkpoint (the flow and the samplers:
    the core track, the bubble rows) and ends exactly where an uninterrupted run ends; finished
    runs are skipped."""
    a, b = tmp_path / "a", tmp_path / "b"
    over = dict(couplings=("one-way",))
    assert sweep.run_study(STUDY, out_dir=a / "out", overrides=_over(a, **over), quick=True, workers=1) == 0
    calls = {"n": 0}
    real = mvt.BubbleSampler.after_step

    def killed(self, drv):  # the process dies in the 7th step of the bubble run (after the 4-step checkpoint)
        calls["n"] += 1
        if calls["n"] == 7:
            raise KeyboardInterrupt
        real(self, drv)

    monkeypatch.setattr(mvt.BubbleSampler, "after_step", killed)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_study(STUDY, out_dir=b / "out", overrides=_over(b, **over), quick=True, workers=1)
    monkeypatch.setattr(mvt.BubbleSampler, "after_step", real)
    one = b / "runs" / "C1.0_one-way"
    assert (b / "runs" / "pre_C1.0" / "done.json").exists() and not (one / "done.json").exists()
    assert [c.name for c in (one / "checkpoints").glob("ckpt_*")] and not (one / "running.pid").exists()
    done_pre = (b / "runs" / "pre_C1.0" / "done.json").stat().st_mtime_ns
    assert sweep.run_study(STUDY, out_dir=b / "out", overrides=_over(b, **over), quick=True, workers=1) == 0
    assert (b / "runs" / "pre_C1.0" / "done.json").stat().st_mtime_ns == done_pre  # skipped
    for run, f in (("pre_C1.0", "track.csv"), ("C1.0_one-way", "track.csv"), ("C1.0_one-way", "bubbles.csv")):
        assert (a / "runs" / run / f).read_bytes() == (b / "runs" / run / f).read_bytes(), (run, f)
    da = json.loads((a / "runs" / "C1.0_one-way" / "done.json").read_text())
    db = json.loads((b / "runs" / "C1.0_one-way" / "done.json").read_text())
    ma, mb = da["metrics"], db["metrics"]
    assert ma["settling"] == mb["settling"] and ma["track"] == mb["track"]
    # the run's cost counts both calls (the time loop up to the checkpoint it resumed from, then
    # the resumed call's), and is the cost metric of the summary
    assert (da["calls"], db["calls"]) == (1, 2) and da["wall_loop_s_complete"] and db["wall_loop_s_complete"]
    assert da["wall_loop_s"] == da["wall_loop_s_this_call"]
    assert db["wall_loop_s"] > db["wall_loop_s_this_call"] > 0
    summ = json.loads((b / "out" / "summary.json").read_text())
    one = next(r for r in summ["runs"] if r["name"] == "C1.0_one-way")
    assert one["metrics"]["cost"] == one["wall_loop_s"] == db["wall_loop_s"]
    # a completed study called again runs nothing and analyses again
    assert sweep.run_study(STUDY, out_dir=b / "out", overrides=_over(b, **over), quick=True, workers=1) == 0


@pytest.mark.slow
def test_parallel_workers_match_serial(tmp_path):
    """Two worker processes give the same results as one."""
    over = dict(couplings=("one-way", "volumetric"))
    s1 = sweep.run_study(STUDY, out_dir=tmp_path / "s" / "out", overrides=_over(tmp_path / "s", **over),
                         quick=True, workers=1)
    import os

    env_before = {k: os.environ.get(k) for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
    s2 = sweep.run_study(STUDY, out_dir=tmp_path / "p" / "out", overrides=_over(tmp_path / "p", **over),
                         quick=True, workers=2)
    assert s1 == s2 == 0
    # the workers' one-thread settings do not leak into the caller's environment
    assert {k: os.environ.get(k) for k in env_before} == env_before
    for run in ("C1.0_one-way", "C1.0_d1100_volumetric"):
        np.testing.assert_allclose(_read(tmp_path / "p" / "runs" / run / "bubbles.csv"),
                                   _read(tmp_path / "s" / "runs" / run / "bubbles.csv"), rtol=1e-9, atol=1e-13)


def test_finished_run_of_another_configuration_is_not_reused(tmp_path):
    """Resume reuses a finished run only if it ran this very case (its case hash: another mesh
    is refused, naming the folder) with this version of the solver's default scheme."""
    from ufvm.flow.solver import SCHEME_VERSION

    cfg = sweep.load_study(STUDY, [f'study.runs="{tmp_path}"'])
    run = sweep.plan(cfg)[0]
    assert not sweep.check_done(cfg, run)
    d = tmp_path / run["name"]
    d.mkdir()
    other = sweep.load_study(STUDY, [f'study.runs="{tmp_path}"', 'case.mesh.resolution="quarter"'])
    (d / "done.json").write_text(json.dumps({"case_hash": sweep._fingerprint(sweep.make_case(other, run)),
                                             "scheme": SCHEME_VERSION}))
    with pytest.raises(RunFolderError, match="pre_C1.0.*another case"):
        sweep.check_done(cfg, run)
    h = sweep._fingerprint(sweep.make_case(cfg, run))
    (d / "done.json").write_text(json.dumps({"case_hash": h, "scheme": SCHEME_VERSION}))
    assert sweep.check_done(cfg, run)
    # a run made with another version of the solver's default scheme is not reused either
    (d / "done.json").write_text(json.dumps({"case_hash": h, "scheme": SCHEME_VERSION - 1}))
    with pytest.raises(RunFolderError, match="scheme"):
        sweep.check_done(cfg, run)


def test_kernel_width_of_the_one_cell_thick_grid():
    """The committed study sets sigma = 1.25 mm (the paper grid's Delta) on the bubble runs of
    the one-cell-thick grid, where V^(1/3) of a 1.25 x 1.25 x 5 mm cell gives 1.98 mm (the
    one-way runs carry it, as the former engine's did); the quick study keeps the case's 1
    cell; the width is part of the run's case (hash)."""
    from ufvm.coupling.kernel import GaussianKernel
    from ufvm.mesh.generate import box

    cfg = sweep.load_study(STUDY)
    runs = {r["name"]: r for r in sweep.plan(cfg)}
    b = sweep.make_case(cfg, runs["C1.6_d1100_volumetric"])["bubbles"]
    assert (b["kernel_width"], b["kernel_width_unit"]) == (1.25e-3, "m") and b["coupling"] == "volumetric"
    assert [i["diameter"] for i in b["inject"]] == [1100 * 1e-6]  # the committed runs' value, bitwise
    one = sweep.make_case(cfg, runs["C1.6_one-way"])["bubbles"]
    assert (one["kernel_width"], one["kernel_width_unit"]) == (1.25e-3, "m") and one["coupling"] == "one-way"
    assert not sweep.make_case(cfg, runs["pre_C1.6"])["bubbles"]["enabled"]
    assert sweep.make_case(cfg, runs["C1.0_d500_volumetric"])["mesh"]["resolution"] == "full-2d"
    wide = sweep.load_study(STUDY, ["case.bubbles.kernel_width=2e-3"])
    assert sweep._fingerprint(sweep.make_case(wide, runs["C1.0_d700_two-way"])) != \
        sweep._fingerprint(sweep.make_case(cfg, runs["C1.0_d700_two-way"]))
    q = sweep.load_study(STUDY, quick=True)
    for r in sweep.plan(q):
        if r["kind"] != "precursor":
            assert sweep.make_case(q, r)["bubbles"]["kernel_width_unit"] == "cells"
    # on a slab of 1.25 x 1.25 x 5 mm cells the in-plane second moment of the discrete kernel
    # is sigma^2 (to the discretisation), 1.25 mm with the study's width, 1.98 mm with 1 cell
    m = box(24, 24, 1, (0, 0, 0), (0.03, 0.03, 0.005), periodic="z")
    xb = np.array([[0.0151, 0.0148, 0.0025]])
    for k, sig in ((GaussianKernel(m, 1.25e-3, "m"), 1.25e-3), (GaussianKernel(m), np.cbrt(1.25e-3 ** 2 * 5e-3))):
        w = k.weights(xb, np.array([1e-3]))
        c = w.cell
        assert abs(w.w.sum() - 1.0) < 1e-12
        d2 = ((m.cell_centroid[c, :2] - xb[0, :2]) ** 2).sum(axis=1)
        second = np.sqrt(0.5 * np.sum(w.w * d2))
        assert abs(second / sig - 1.0) < 0.15, (second, sig)


@pytest.mark.parametrize("over,key", [
    ("metric.track.release_offset=[1.0]", "release_offset"),
    ("metric.settling.x_window=[5.9, 5.2]", "x_window"),
    ("metric.track.stop_x=\"far\"", "stop_x"),
    ("metric.pre_track.snapshot_file=\"../x.csv\"", "snapshot_file"),
    ("metric.track.precursor_metric=\"nope\"", None),
])
def test_vortex_metric_tables_are_checked_up_front(over, key):
    """The vortex-tube metric keys are validated when the study is loaded (types, pairs,
    windows, file names), before any run; a precursor metric that is not there fails the run
    that needs it (one line)."""
    if key is None:
        cfg = sweep.load_study(STUDY, [over])
        t = next(m for m in cfg["metric"] if m["name"] == "track")
        s = mvt.TrackSampler(t)
        with pytest.raises(CaseError, match="no vortex_track metric 'nope'"):
            s.from_precursor({"metrics": {"pre_track": {"last_row": [0.0] * 7}}})
        return
    with pytest.raises(CaseError, match=key):
        sweep.load_study(STUDY, [over])


def test_analysis_regenerates_the_committed_tables(tmp_path):
    """analysis.py reads the committed results of the former engine (results/vortex_tube/velocity_sqrtC:
    summary.json with its configuration, runs/<run>__<file>) and writes the committed Tables VI
    and VII and tables.md byte for byte."""
    import subprocess
    import sys

    res = ROOT / "results" / "vortex_tube" / "velocity_sqrtC"
    if not (res / "runs" / "pre_C1.0__track.csv").is_file():
        pytest.skip("the committed run data is not in this checkout")
    r = subprocess.run([sys.executable, str(ROOT / "cases" / "vortex_tube" / "analysis.py"), str(res),
                        "--out", str(tmp_path), "--lvx-disc", "1"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    for f in ("table_VI.csv", "table_VII.csv", "tables.md", "fig15.csv", "fig21.csv", "fig18.csv"):
        assert (tmp_path / f).read_bytes() == (res / f).read_bytes(), f
    old = json.loads((res / "summary.json").read_text())
    new = json.loads((tmp_path / "tables.json").read_text())
    assert new["cases"] == old["cases"] and new["fig21_fit"] == old["fig21_fit"]


def test_analysis_reads_strength_labels_with_or_without_c(tmp_path):
    """analysis.py finds the runs of a study whose strength labels are C1.3 or 1.3 (a study
    started with --set sweep.strength values the file had no label for), and tells the two
    Gamma_0 readings apart by the inlet factors."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("vt_analysis", ROOT / "cases" / "vortex_tube" / "analysis.py")
    an = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(an)
    cfg = sweep.load_study(STUDY, [f'study.runs="{tmp_path}"'])
    conf = {k: cfg[k] for k in ("study", "base", "precursor", "sweep", "metric", "runs")}
    ax = next(a for a in conf["sweep"] if a["name"] == "strength")
    for labels, names in ((["C1.0", "C1.3", "C1.6"], ["pre_C1.0", "pre_C1.3", "pre_C1.6"]),
                          (["C1.0", "1.3", "1.6"], ["pre_C1.0", "pre_1.3", "pre_1.6"])):
        ax["labels"] = labels
        (tmp_path / "summary.json").write_text(json.dumps({"config": conf}, default=str))
        c, runs = an.config(tmp_path)
        assert c["strengths"] == [1.0, 1.3, 1.6] and c["velocity_scale"] == "C" and c["scales"] == [1.0, 1.3, 1.6]
        assert [an._pre_name(c, C) for C in c["strengths"]] == names
        assert c["field_file"] == "field_fig8.npz" and runs.folder == tmp_path
    ax["values"] = [1.0, 1.140175425099138, 1.2649110640673518]
    (tmp_path / "summary.json").write_text(json.dumps({"config": conf}, default=str))
    assert an.config(tmp_path)[0]["velocity_scale"] == "sqrt"


def test_backfill_formation_snapshot_needs_the_same_run(tmp_path):
    """backfill_precursor_files.formation copies a short rerun's formation snapshot only when its
    track is the start of the precursor's, and records the time and where it came from."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("vt_backfill", ROOT / "cases" / "vortex_tube" /
                                                  "backfill_precursor_files.py")
    bf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bf)
    head = "t,xc,yc,omega_peak,l_vx,gamma,r_core"
    rows = [f"{0.1 * k:.9g},{0.01 * k:.9g},-0.03,70,1e-6,0.02,0.012" for k in range(6)]
    pre, short, other = tmp_path / "pre", tmp_path / "short", tmp_path / "other"
    for d, n, t_snap in ((pre, 6, None), (short, 3, 0.2), (other, 3, 0.2)):
        d.mkdir()
        (d / "track.csv").write_text("\n".join([head, *rows[:n]]) + "\n")
        m = {"last_row": [0.1 * (n - 1)] + [0.0] * 6, **({"snapshot_t": t_snap} if t_snap else {})}
        (d / "done.json").write_text(json.dumps({"case_hash": "h", "metrics": {"pre_track": m}}))
    (short / "core_fig11ab.csv").write_text("dx,dy,omega_z\n0,0,-70\n")
    (other / "core_fig11ab.csv").write_text("dx,dy,omega_z\n0,0,-70\n")
    (other / "track.csv").write_text("\n".join([head, rows[0], rows[1].replace(",-0.03,", ",-0.031,"), rows[2]]) + "\n")
    with pytest.raises(SystemExit, match="not the same run"):
        bf.formation(pre, other)
    assert not (pre / "core_fig11ab.csv").exists()
    assert bf.formation(pre, short) == {"snapshot_t": 0.2, "rows_equal": 3}
    assert (pre / "core_fig11ab.csv").read_text() == (short / "core_fig11ab.csv").read_text()
    m = json.loads((pre / "done.json").read_text())["metrics"]["pre_track"]
    assert m["snapshot_t"] == 0.2 and "core_fig11ab.csv" in m["backfilled"] and m["last_row"][0] == 0.5
