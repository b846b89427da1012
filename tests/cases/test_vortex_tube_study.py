"""The vortex-tube study driver (ufvm/study.py, issue #6): a reduced study end to end
(precursor -> checkpoint -> restarted bubble runs under the three couplings -> diagnostics ->
CSV/PNG) and resumability (an interrupted study picks up where it stopped)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from ufvm import study

STUDY = Path(__file__).resolve().parents[2] / "cases" / "vortex_tube" / "study.toml"


def _over(tmp: Path, *extra):
    return [f'study.runs="{tmp / "runs"}"', "study.strengths=[1.0]", "study.diameters_um=[1100]",
            "study.t_max_precursor=0.45", "study.t_max_bubbles=0.12", "study.x_inject=0.3",
            "study.x_stop=5.0", "study.checkpoint_every=4", *extra]


def test_eq26_gamma_and_sqrt_scaling():
    g = [study.gamma_eq26(study.inlet_scale(C, "sqrt")) for C in (1.0, 1.3, 1.6)]
    assert g[0] == pytest.approx(0.01585, rel=1e-3)
    assert g[1] / g[0] == pytest.approx(1.3, rel=1e-9) and g[2] / g[0] == pytest.approx(1.6, rel=1e-9)
    # paper 159, 207, 254 cm^2/s
    assert np.allclose(np.array(g) * 1e4, [159, 207, 254], atol=1.5)
    gC = [study.gamma_eq26(study.inlet_scale(C, "C")) for C in (1.0, 1.3, 1.6)]
    assert gC[2] / gC[0] == pytest.approx(2.56, rel=1e-9)


def test_gaussian_tube_initial_satisfies_symmetry_plane():
    f = study.gaussian_tube_initial(0.0159, 0.01145, 0.4, -0.027)
    x = np.column_stack([np.linspace(0.3, 0.5, 11), np.zeros(11), np.zeros(11)])
    u, _ = f(x)
    assert np.abs(u[:, 1]).max() < 1e-12  # no flow through Y = 0
    # clockwise at the core: u_x > 0 above the centre
    u2, _ = f(np.array([[0.4, -0.027 + 0.005, 0.0]]))
    assert u2[0, 0] > 0


def test_plan_counts_table_v():
    cfg = study.load_study(STUDY)
    runs = study.plan(cfg)
    assert len(runs) == 30  # 3 precursors + 3 x (1 one-way + 4 two-way + 4 volumetric)
    assert sum(r["kind"] == "precursor" for r in runs) == 3
    one = [r for r in runs if r.get("coupling") == "one-way"]
    assert len(one) == 3 and all(r["diameters"] == [500, 700, 900, 1100] for r in one)


def test_workers_take_precursors_first():
    """With the first precursor done, a free worker starts the next precursor before that
    strength's bubble runs (the precursors are the critical path)."""
    cfg = study.load_study(STUDY)
    runs = study.plan(cfg)
    pending = runs[1:]
    order = [r["name"] for r in study.ready_runs(pending, {runs[0]["name"]})]
    pre = [r["name"] for r in runs if r["kind"] == "precursor"]
    assert order[: len(pre) - 1] == pre[1:]
    assert all(r["deps"] == [runs[0]["name"]] for r in study.ready_runs(pending, {runs[0]["name"]})[len(pre) - 1:])
    assert len(order) == len(pre) - 1 + sum(1 for r in runs if r["deps"] == [runs[0]["name"]])


def test_quick_study_end_to_end(tmp_path):
    """tiny mesh, jet precursor, one strength, one size, three couplings: the whole pipeline."""
    out = tmp_path / "results"
    rc = study.run_study(STUDY, out_dir=out, overrides=_over(tmp_path), quick=True, workers=1)
    assert rc == 0
    summ = json.loads((out / "summary.json").read_text())
    assert summ["complete"] and not summ["runs_failed"]
    assert len(summ["runs_done"]) == 4
    pre = summ["precursors"]["C1.0"]
    assert pre["gamma0_eq26"] == pytest.approx(0.01585, rel=1e-3)
    assert np.isfinite(pre["gamma_measured_at_inject"])
    # the bubble runs restarted from the precursor's injection state
    for name in ("C1.0_one-way", "C1.0_d1100_two-way", "C1.0_d1100_volumetric"):
        d = json.loads((tmp_path / "runs" / name / "done.json").read_text())
        assert d["t_inject"] == pytest.approx(pre["t_inject"])
        assert d["t_end"] > d["t_inject"]
        b = _read(tmp_path / "runs" / name / "bubbles.csv")
        # 8 bubbles of 1100 um released from t_inject on, inside the channel
        assert set(b[:, 2]) == {1100} and set(b[:, 1].astype(int)) == set(range(8)) and b[:, 0].min() >= d["t_inject"]
    t6 = list(csv.DictReader((out / "table_VI.csv").open()))
    assert [int(r["d_um"]) for r in t6] == [1100] and float(t6[0]["paper_rs_oneway"]) > 0
    assert "Table VI" in (out / "tables.md").read_text()
    import matplotlib.image as mpimg

    for f, size in (("fig10_trajectory.png", (550, 770)), ("fig15.png", (440, 605)), ("fig18.png", (440, 605)),
                    ("fig21.png", (440, 605)), ("fig16_17.png", (600, 640))):
        assert mpimg.imread(out / f).shape[:2] == size, f  # a real figure of its size (figsize x dpi)
    assert "plot_error" not in summ
    # case numbering against Table V
    assert [c["case"] for c in summ["cases"]] == [10]


def _read(p):
    return np.genfromtxt(p, delimiter=",", skip_header=1)


def test_interrupted_study_resumes(tmp_path):
    """A run stopped mid-way (checkpoint) resumes from it and ends exactly where an
    uninterrupted run ends; finished runs are skipped."""
    a, b = tmp_path / "a", tmp_path / "b"
    extra = ['study.couplings=["one-way"]', "study.t_max_bubbles=0.2", "study.t_max_precursor=0.35"]
    # reference, uninterrupted
    assert study.run_study(STUDY, out_dir=a / "out", overrides=_over(a, *extra), quick=True, workers=1) == 0
    # interrupted in the precursor
    rc = study.run_study(STUDY, out_dir=b / "out", overrides=_over(b, *extra, "study.stop_after_steps=7"),
                         quick=True, workers=1)
    assert rc == study.INCOMPLETE  # runs left: run again to resume (not 3, a case error)
    assert not (b / "runs" / "pre_C1.0" / "done.json").exists()
    assert list((b / "runs" / "pre_C1.0" / "checkpoints").glob("ckpt_*"))
    # resumed: the precursor finishes (max_runs=1: the bubble run is not started)
    rc = study.run_study(STUDY, out_dir=b / "out", overrides=_over(b, *extra), quick=True, workers=1, max_runs=1)
    assert rc == study.INCOMPLETE  # runs left: run again to resume (not 3, a case error)
    assert (b / "runs" / "pre_C1.0" / "done.json").exists()
    done_pre = (b / "runs" / "pre_C1.0" / "done.json").stat().st_mtime_ns
    # the bubble run is interrupted in its turn
    rc = study.run_study(STUDY, out_dir=b / "out", overrides=_over(b, *extra, "study.stop_after_steps=3"),
                         quick=True, workers=1)
    assert rc == study.INCOMPLETE  # runs left: run again to resume (not 3, a case error)
    assert not (b / "runs" / "C1.0_one-way" / "done.json").exists()
    assert list((b / "runs" / "C1.0_one-way" / "checkpoints").glob("ckpt_*"))
    rc = study.run_study(STUDY, out_dir=b / "out", overrides=_over(b, *extra), quick=True, workers=1)
    assert rc == 0
    assert (b / "runs" / "pre_C1.0" / "done.json").stat().st_mtime_ns == done_pre  # skipped
    for run, f in (("pre_C1.0", "track.csv"), ("C1.0_one-way", "track.csv"), ("C1.0_one-way", "bubbles.csv")):
        ra, rb = _read(a / "runs" / run / f), _read(b / "runs" / run / f)
        assert ra.shape == rb.shape, (run, f)
        np.testing.assert_allclose(rb, ra, rtol=1e-10, atol=1e-14, err_msg=f"{run}/{f}")
    # a completed study called again does nothing but re-analyse
    assert study.run_study(STUDY, out_dir=b / "out", overrides=_over(b, *extra), quick=True, workers=1) == 0


@pytest.mark.slow
def test_parallel_workers_match_serial(tmp_path):
    """Two worker processes give the same results as one."""
    extra = ['study.couplings=["one-way", "volumetric"]', "study.t_max_precursor=0.3",
             "study.t_max_bubbles=0.04"]
    s1 = study.run_study(STUDY, out_dir=tmp_path / "s" / "out", overrides=_over(tmp_path / "s", *extra),
                         quick=True, workers=1)
    import os

    env_before = {k: os.environ.get(k) for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")}
    s2 = study.run_study(STUDY, out_dir=tmp_path / "p" / "out", overrides=_over(tmp_path / "p", *extra),
                         quick=True, workers=2)
    assert s1 == s2 == 0
    # the workers' one-thread settings do not leak into the caller's environment
    assert {k: os.environ.get(k) for k in env_before} == env_before
    for run in ("C1.0_one-way", "C1.0_d1100_volumetric"):
        np.testing.assert_allclose(_read(tmp_path / "p" / "runs" / run / "bubbles.csv"),
                                   _read(tmp_path / "s" / "runs" / run / "bubbles.csv"), rtol=1e-9, atol=1e-13)


def test_finished_run_of_another_mesh_is_not_reused(tmp_path):
    """Resume reuses a finished run only if its fingerprint (mesh, precursor, velocity scale)
    matches; the default run folder is per mesh and precursor."""
    import json

    cfg = study.load_study(STUDY, overrides=["study.mesh=\"full-2d\""])
    assert "full-2d" in cfg["runs"] and cfg["precursor"] in cfg["runs"]
    d = tmp_path / "pre_C1.0"
    d.mkdir()
    assert not study.check_done(cfg, d)
    (d / "done.json").write_text(json.dumps({"fingerprint": {"mesh": "quarter", "precursor": cfg["precursor"],
                                                             "velocity_scale": "sqrt"}}))
    with pytest.raises(ValueError, match="mesh 'quarter' != 'full-2d'"):
        study.check_done(cfg, d)
    fp = study.fingerprint(cfg)
    (d / "done.json").write_text(json.dumps({"fingerprint": fp}))
    assert study.check_done(cfg, d)
    # a run made with another version of the solver's default scheme is not reused either
    (d / "done.json").write_text(json.dumps({"fingerprint": {**fp, "scheme": fp["scheme"] - 1}}))
    with pytest.raises(ValueError, match="scheme"):
        study.check_done(cfg, d)


def test_kernel_width_of_the_one_cell_thick_grid(tmp_path):
    """The committed study sets sigma = 1.25 mm (the paper grid's Delta) on the bubble runs of
    the one-cell-thick grid, where V^(1/3) of a 1.25 x 1.25 x 5 mm cell gives 1.98 mm; the
    width is part of a finished run's fingerprint; the quick study keeps the case's 1 cell."""
    from ufvm.coupling.kernel import GaussianKernel
    from ufvm.mesh.generate import box

    cfg = study.load_study(STUDY)
    assert cfg["kernel_width"] == 1.25e-3 and cfg["mesh"] == "full-2d"
    b = study.make_case(cfg, 1.6, "volumetric", [1100], t_inject=6.0, inject_xy=(0.5, -0.03))["bubbles"]
    assert (b["kernel_width"], b["kernel_width_unit"]) == (1.25e-3, "m")
    assert "bubbles" not in study.make_case(cfg, 1.6) or not study.make_case(cfg, 1.6)["bubbles"].get("enabled")
    assert study.fingerprint(cfg, "C1.0_d500_volumetric")["kernel_width"] == 1.25e-3
    # precursors and one-way runs do not use the kernel: another width reuses them
    assert "kernel_width" not in study.fingerprint(cfg, "pre_C1.0")
    assert "kernel_width" not in study.fingerprint(cfg, "C1.0_one-way")
    for name, reused in (("pre_C1.0", True), ("C1.0_one-way", True), ("C1.0_d700_two-way", False)):
        d = tmp_path / name
        d.mkdir()
        (d / "done.json").write_text(json.dumps({"fingerprint": study.fingerprint(cfg, name)}))
        other = study.load_study(STUDY, overrides=["study.kernel_width=2e-3"])
        if reused:
            assert study.check_done(other, d)
        else:
            with pytest.raises(ValueError, match="kernel_width"):
                study.check_done(other, d)
    assert study.load_study(STUDY, quick=True)["kernel_width"] is None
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
