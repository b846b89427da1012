"""Sweep studies (ufvm/study/sweep.py, issue #15): a study file over any case keys,
validated up front, with a precursor, metrics, charts, resume, --quick and --set."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from _cases import check_png, tiny_case
from ufvm.cli import main
from ufvm.errors import CaseError
from ufvm.study import sweep

ROOT = Path(__file__).resolve().parents[2]

CASE = tiny_case("tg", end=0.004, sections="""
    [fluid]
    rho = 1000.0
    mu = 1e-3
    [output]
    vtk = false
    """)  # tests/_cases.py: the 4 x 4 x 1 Taylor-Green box

STUDY = textwrap.dedent(
    """
    [study]
    name = "tgsweep"
    case = "case.toml"
    exact_steps = true
    checkpoint_every = 1

    [base]
    time.end = 0.004

    [precursor]
    set = { time = { end = 0.002 } }

    [[sweep]]
    name = "mu"
    key = "fluid.mu"
    values = [1e-3, 4e-3]
    labels = ["mu1", "mu4"]

    [[metric]]
    name = "rms"
    type = "error_norm"
    flow = "quiescent"

    [[metric]]
    name = "ke"
    type = "summary"
    key = "kinetic_energy"

    [[metric]]
    name = "h"
    type = "spacing"

    [[metric]]
    name = "cost"
    type = "cost"

    [[chart]]
    x = "mu"
    y = ["rms"]
    log = true
    orders = true

    [quick]
    study.label = "quick"
    sweep.mu = [1e-3]
    """
)


def _files(tmp_path, study=STUDY, case=CASE):
    (tmp_path / "case.toml").write_text(case)
    (tmp_path / "study.toml").write_text(study)
    return tmp_path / "study.toml"


def _run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def test_rankine_and_gaussian_study_files_plan_the_shipped_levels():
    cfg = sweep.load_study(ROOT / "cases" / "rankine" / "study.toml")
    runs = sweep.plan(cfg)
    assert [r["name"] for r in runs][:3] == ["rankine_a8_tiny", "rankine_a8_small", "rankine_a8_medium"]
    assert len(runs) == 12 and runs[-1]["name"] == "lamb_oseen_faces_medium"
    assert [r["values"]["mesh.resolution"] for r in runs[:3]] == ["tiny", "small", "medium"]
    # the steps of the former cases/rankine/run_study.py: 0.5 ms / 23, 46, 91
    assert [round(5e-4 / r["values"]["time.dt"]) for r in runs[:3]] == [23, 46, 91]
    cases = [sweep.make_case(cfg, r) for r in runs]
    assert [c["mesh"]["resolution"] for c in cases[:3]] == ["tiny", "small", "medium"]
    # the Lamb-Oseen control has a slip wall, the Rankine runs the paper's no-slip wall
    assert {(c["initial"]["type"], c["boundary"]["wall"]["type"]) for c in cases} == {("rankine", "wall"),
                                                                                     ("lamb_oseen", "slip")}
    assert {c["solver"]["cell_velocity"] for c in cases} == {"a8", "faces"}
    q = sweep.load_study(ROOT / "cases" / "rankine" / "study.toml", quick=True)
    assert [r["name"] for r in sweep.plan(q)][:2] == ["rankine_a8_tiny", "rankine_a8_small"]
    assert len(sweep.plan(q)) == 8
    g = sweep.load_study(ROOT / "cases" / "gaussian_vortex" / "study.toml", quick=True)
    cases = [sweep.make_case(g, r) for r in sweep.plan(g)]
    assert [c["initial"]["params"]["gamma"] for c in cases] == [0.03, 0.05]
    assert {c["mesh"]["resolution"] for c in cases} == {"16x2"}
    assert next(m for m in g["metric"] if m["name"] == "settling")["window"] == [0.15, 0.2]


def test_the_command_line_wins_over_quick(tmp_path):
    f = _files(tmp_path)
    cfg = sweep.load_study(f, ["sweep.mu=[4e-3]", "study.label=\"mine\""], quick=True)
    assert [r["name"] for r in sweep.plan(cfg)] == ["precursor", "mu4"]  # label of the file's value kept
    assert cfg["study"]["label"] == "mine"
    cfg = sweep.load_study(f, quick=True)
    assert [r["name"] for r in sweep.plan(cfg)] == ["precursor", "mu1"] and cfg["study"]["label"] == "quick"


@pytest.mark.parametrize("body,key", [
    ("[study]\ntype = \"sweep\"\nname = \"x\"\ncase = \"case.toml\"\nworkers = \"fast\"\n", "study.workers"),
    ("[study]\ntype = \"sweep\"\ncase = \"case.toml\"\nwrokers = 2\n", "did you mean 'study.workers'"),
    ("[study]\ncase = \"case.toml\"\n[[sweep]]\nkey = \"time.dt\"\nvalues = [1e-3]\nvaleus = 1\n",
     "did you mean 'sweep[0].values'"),
    ("[study]\ncase = \"case.toml\"\n[[metric]]\nname = \"e\"\ntype = \"error_nrom\"\n",
     "did you mean 'error_norm'"),
    ("[study]\ncase = \"case.toml\"\n[[sweep]]\nkey = \"bubbles.coupling\"\nvalues = [\"one-way\", \"volumetrc\"]\n",
     "did you mean 'volumetric'"),
    ("[study]\ncase = \"case.toml\"\n[[sweep]]\nkey = \"time.dtt\"\nvalues = [1e-3]\n", "time.dtt"),
])
def test_bad_study_files_are_one_line_before_any_run(tmp_path, monkeypatch, capsys, body, key):
    f = _files(tmp_path, study=body)
    monkeypatch.chdir(tmp_path)
    rc, _, err = _run(["study", f, "--max-runs", "0"], capsys)
    assert rc == 3, err
    assert len(err.strip().splitlines()) == 1 and key in err and "Traceback" not in err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "results").exists()


def test_bad_override_names_the_sweep(tmp_path):
    f = _files(tmp_path)
    with pytest.raises(CaseError, match="did you mean 'mu'"):
        sweep.load_study(f, ["sweep.muu=[1e-3]"])


def test_sweep_with_precursor_metrics_resume_and_orders(tmp_path, monkeypatch, capsys):
    f = _files(tmp_path)
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(["study", f, "--max-runs", "0"], capsys)
    assert rc == sweep.INCOMPLETE and "3 runs left" in out, (out, err)  # not 3 (a case error)
    rc, out, _ = _run(["study", f, "--max-runs", "1"], capsys)
    assert rc == sweep.INCOMPLETE
    pre = tmp_path / "runs" / "tgsweep" / "precursor" / "done.json"
    t_pre = pre.stat().st_mtime_ns
    rc, out, err = _run(["study", f], capsys)
    assert rc == 0, (out, err)
    assert pre.stat().st_mtime_ns == t_pre  # resumed: the finished precursor was not rerun
    s = json.loads((tmp_path / "results" / "tgsweep" / "summary.json").read_text())
    assert s["complete"] and sorted(s["runs_done"]) == ["mu1", "mu4", "precursor"]
    runs = {r["name"]: r for r in s["runs"]}
    # the swept runs start from the precursor's final state (t = 2 ms) and end at 4 ms
    assert runs["precursor"]["steps"] == 2 and runs["mu1"]["steps"] == 4 and runs["mu1"]["time"] == pytest.approx(4e-3)
    for r in ("mu1", "mu4"):
        m = runs[r]["metrics"]
        # the norm against the quiescent flow is the rms velocity: sqrt(2 KE / (rho V))
        assert m["rms"] == pytest.approx(math.sqrt(2 * m["ke"] / (1000.0 * 0.01 * 0.01 * 0.0025)), rel=1e-12)
        assert m["h"] == pytest.approx(0.0025)
    # more viscous: the vortex decays faster over the same 2 ms after the common precursor
    assert runs["mu4"]["metrics"]["ke"] < runs["mu1"]["metrics"]["ke"] < runs["precursor"]["metrics"]["ke"]
    ch = s["charts"][0]
    assert ch["x_values"] == pytest.approx([1e-3, 4e-3])
    e = ch["series"]["rms"]["values"]
    assert ch["series"]["rms"]["orders"][0] == pytest.approx(math.log(e[0] / e[1]) / math.log(0.25))
    check_png(tmp_path / "results" / "tgsweep" / ch["file"], (462, 605))  # 5.5 x 4.2 in at 110 dpi
    rows = (tmp_path / "results" / "tgsweep" / "runs.csv").read_text().splitlines()
    assert rows[0].startswith("run,mu,cells") and len(rows) == 3


def test_a_precursor_does_not_seed_another_mesh(tmp_path, monkeypatch, capsys):
    body = STUDY.replace('key = "fluid.mu"\nvalues = [1e-3, 4e-3]', 'key = "mesh.params.nx"\nvalues = [8]').replace(
        'labels = ["mu1", "mu4"]', 'labels = ["n8"]').replace('x = "mu"', 'x = "h"')
    f = _files(tmp_path, study=body)
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(["study", f], capsys)
    assert rc == 1 and "n8: failed: CaseError" in out and "its own mesh" in out and "Traceback" not in out


def test_a_failed_run_is_one_line_without_debug(tmp_path, monkeypatch, capsys):
    body = STUDY.replace('key = "kinetic_energy"', 'key = "no_such_key"').replace("[precursor]\nset = { time = { end = 0.002 } }\n", "")
    f = _files(tmp_path, study=body)
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(["study", f, "--quick"], capsys)
    assert rc == 1
    lines = [ln for ln in out.splitlines() if "failed:" in ln]
    assert len(lines) == 1 and "no_such_key" in lines[0] and "Traceback" not in out + err


def test_observed_orders_known_answer():
    assert sweep._orders([1.0, 0.5, 0.25], [4.0, 1.0, 0.25]) == pytest.approx([2.0, 2.0])


def test_a_killed_study_resumes_from_the_run_checkpoint_bitwise(tmp_path):
    """SIGKILL in the middle of a run; the same command continues from that run's newest
    checkpoint and ends with the metrics of an uninterrupted study, bitwise."""
    import os
    import signal
    import subprocess
    import sys
    import time

    body = STUDY.replace("[precursor]\nset = { time = { end = 0.002 } }\n", "").replace(
        "values = [1e-3, 4e-3]", "values = [1e-3]").replace('labels = ["mu1", "mu4"]', 'labels = ["mu1"]').replace(
        "time.end = 0.004", "time.end = 0.3").replace("checkpoint_every = 1", "checkpoint_every = 25")
    f = _files(tmp_path, study=body)
    cmd = [sys.executable, "-m", "ufvm", "study", str(f)]
    env = {**os.environ, "UFVM_QUIET": "1"}
    ref = tmp_path / "ref"
    ref.mkdir()
    assert sweep.run_study(f, out_dir=ref / "results" / "tgsweep", overrides=[f'study.runs="{ref / "runs"}"']) == 0
    work = tmp_path / "work"
    work.mkdir()
    p = subprocess.Popen(cmd, cwd=work, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = work / "runs" / "tgsweep" / "mu1" / "checkpoints"
    deadline = time.time() + 120
    while time.time() < deadline and not (ck.is_dir() and len(list(ck.glob("ckpt_*"))) >= 1 and
                                          max(int(c.stem.split("_")[1]) for c in ck.glob("ckpt_*")) >= 50):
        time.sleep(0.05)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert not (work / "runs" / "tgsweep" / "mu1" / "done.json").exists(), "the run ended before the kill"
    # the killed run's running.pid names a dead process: taken over
    r = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    a = json.loads((ref / "results" / "tgsweep" / "summary.json").read_text())["runs"][0]
    b = json.loads((work / "results" / "tgsweep" / "summary.json").read_text())["runs"][0]
    assert b["steps"] == a["steps"] == 300
    assert b["metrics"]["ke"] == a["metrics"]["ke"] and b["metrics"]["rms"] == a["metrics"]["rms"]


HISTORY = textwrap.dedent(
    """
    [study]
    name = "tghist"
    case = "case.toml"
    exact_steps = true

    [base]
    time.end = 0.005
    # the vortex cells aligned with the slip walls (u.n = 0 there), decaying with nu = mu / rho
    initial.params = { U = 0.01, L = 0.01, origin = [0.0025, 0.0025], nu = 1e-6 }

    [[sweep]]
    name = "nx"
    keys = ["mesh.params.nx", "mesh.params.ny"]
    values = [[8, 8], [16, 16]]
    labels = ["n8", "n16"]

    [[sweep]]
    name = "wall"
    key = "boundary.xmin.type"
    values = ["slip", "wall"]

    [[metric]]
    name = "err"
    type = "error_norm"

    [[metric]]
    name = "err_faces"
    type = "error_norm"
    on = "faces"

    [[metric]]
    name = "rms"
    type = "error_norm"
    flow = "quiescent"

    [[metric]]
    name = "hist"
    type = "error_history"
    every = 2

    [[metric]]
    name = "h"
    type = "spacing"

    [[chart]]
    x = "h"
    y = ["err"]
    by = ["wall"]
    log = true
    orders = true

    [[chart]]
    x = "t"
    y = ["hist"]
    history = true
    """
)


def test_error_against_the_initial_flow_history_and_grouped_charts(tmp_path, monkeypatch, capsys):
    """flow = "initial": the exact Taylor-Green decay of the case's own initial condition at
    the run's time; the error history samples the same norm (its last sample is the final
    metric); a chart with ``by`` has one line (and its orders) per wall type."""
    f = _files(tmp_path, study=HISTORY)
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(["study", f], capsys)
    assert rc == 0, (out, err)
    s = json.loads((tmp_path / "results" / "tghist" / "summary.json").read_text())
    runs = {r["name"]: r for r in s["runs"]}
    for name, r in runs.items():
        m = r["metrics"]
        # the error against the decaying vortex is far below its size (the rms velocity)
        assert 0 < m["err"] < 0.01 * m["rms"], name
        assert 0 < m["err_faces"] < 0.2 * m["rms"], name
        h = m["hist"]
        assert h["t"] == pytest.approx([0.0, 0.002, 0.004, 0.005])  # the start, every 2 steps, the last step
        assert h["values"][-1] == m["err"]
    # refining the mesh lowers the error
    assert runs["n16_slip"]["metrics"]["err"] < runs["n8_slip"]["metrics"]["err"]
    ch = s["charts"][0]
    assert [g["by"] for g in ch["groups"]] == [{"wall": "slip"}, {"wall": "wall"}]
    for g in ch["groups"]:
        e = g["series"]["err"]["values"]
        w = g["by"]["wall"]
        assert e == [runs[f"n16_{w}"]["metrics"]["err"], runs[f"n8_{w}"]["metrics"]["err"]]  # sorted by h
        assert g["series"]["err"]["orders"][0] == pytest.approx(math.log(e[0] / e[1]) / math.log(
            g["x_values"][0] / g["x_values"][1]))
    hist = s["charts"][1]
    assert hist["history"] and set(hist["runs"]) == set(runs)
    for ch in s["charts"]:
        check_png(tmp_path / "results" / "tghist" / ch["file"], (462, 605))


def test_cell_average_of_a_linear_field_is_its_centroid_value():
    """On wedges a linear field's cell average is its value at the cell centroid (exact for
    any subdivision); a quadratic field's is not."""
    from ufvm.mesh.generate import box
    from ufvm.study.metrics import cell_average

    m = box(4, 4, 2, (0, 0, 0), (1.0, 1.0, 0.5), periodic="z", kind="prism")

    def lin(x):
        return np.stack([1 + 2 * x[:, 0] - x[:, 1], 3 * x[:, 1], x[:, 2]], axis=1)

    for n in (0, 2):
        assert np.allclose(cell_average(m, lin, n), lin(m.cell_centroid), rtol=0, atol=1e-13)
    quad = lambda x: np.stack([x[:, 0] ** 2, 0 * x[:, 0], 0 * x[:, 0]], axis=1)  # noqa: E731
    assert np.max(np.abs(cell_average(m, quad, 4) - quad(m.cell_centroid))) > 1e-4
    with pytest.raises(CaseError, match="wedges"):
        cell_average(box(2, 2, 1, (0, 0, 0), (1, 1, 1), kind="hex"), lin)


def test_taylor_green_studies_plan_the_former_matrix():
    """The study files of cases/taylor_green plan the runs of the former run_convergence.py:
    the same levels per mesh kind, dt = 0.1/N to T = 0.25 (space), CFL 0.5 to T = 2 (inviscid),
    dt = T/8..T/32 and T/128 on the middle level (time)."""
    tg = ROOT / "cases" / "taylor_green"
    cfg = sweep.load_study(tg / "study.toml")
    runs = sweep.plan(cfg)
    assert [r["name"] for r in runs] == ["hex_8", "hex_16", "hex_32", "prism_12", "prism_24", "prism_48",
                                         "delaunay_16", "delaunay_32", "delaunay_64", "tet_12", "tet_24", "tet_48"]
    for r in runs:
        n = int(r["name"].split("_")[1])
        c = sweep.make_case(cfg, r)
        assert r["values"]["param.refinement"] == 1 / n and c["time"]["dt"] == 0.1 / n and c["time"]["end"] == 0.25
        assert "param.mesh" not in str(c)  # run parameters are not case keys
        if r["name"].startswith("delaunay"):
            assert c["mesh"]["generator"] == "taylor_green_box" and c["mesh"]["resolution"] == f"{n}x1-prism"
        else:
            assert c["mesh"]["params"]["nx"] == n and c["mesh"]["params"]["hi"][2] == pytest.approx(2 * math.pi / n)
    inv = sweep.load_study(tg / "study_inviscid.toml")
    for r in sweep.plan(inv):
        n = int(r["name"].split("_")[1])
        c = sweep.make_case(inv, r)
        assert c["fluid"]["mu"] == 0.0 and c["time"]["end"] == 2.0
        assert c["time"]["dt"] == 2.0 / math.ceil(2.0 / (0.5 * 2 * math.pi / n))
    t = sweep.load_study(tg / "study_time.toml")
    assert [r["name"] for r in sweep.plan(t)][:4] == ["hex_16_T8", "hex_16_T16", "hex_16_T32", "hex_16_T128"]
    mov = sweep.load_study(tg / "study_moving.toml")  # the former "moving" test: U0 = (1, 0.5), CFL 0.25, T = 3
    runs = sweep.plan(mov)
    assert [r["name"] for r in runs] == [r["name"] for r in sweep.plan(cfg)]
    for r in runs:
        n = int(r["name"].split("_")[1])
        c = sweep.make_case(mov, r)
        assert c["initial"]["params"] == {"U": 1.0, "nu": 0.05, "U0": [1.0, 0.5]} and c["fluid"]["mu"] == 0.05
        assert c["time"]["end"] == 3.0 and c["mesh"] == sweep.make_case(cfg, r)["mesh"]
        assert c["time"]["dt"] == 3.0 / math.ceil(3.0 / (0.25 * (2 * math.pi / n) / (1.0 + math.hypot(1.0, 0.5))))


def test_moving_taylor_green_study_reproduces_the_former_script(tmp_path, monkeypatch, capsys):
    """The first run of study_moving.toml (hex 8 x 8, 33 steps) gives the former
    run_convergence.py's moving-vortex error (results/taylor_green/verification.json at 67b12bc:
    0.18236525254072652); the exact solution is the advected vortex of ufvm.flow.initial."""
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(["study", ROOT / "cases" / "taylor_green" / "study_moving.toml", "--quick", "--max-runs", "1"],
                        capsys)
    assert rc == 10, (out, err)  # one run of three done: the rest on resume
    summ = json.loads((tmp_path / "results" / "taylor_green_moving_quick" / "summary.json").read_text())
    (run,) = summ["runs"]
    assert run["name"] == "hex_8" and run["steps"] == 33
    assert run["metrics"]["error"] == pytest.approx(0.18236525254072652, rel=1e-9)


def test_taylor_green_quick_studies_and_their_analysis(tmp_path, monkeypatch, capsys):
    """--quick (hex only): second order in space, the inviscid error falls faster than second
    order with the energy drift E(T)/E0 - 1 < 0 shrinking; the analysis tabulates both."""
    monkeypatch.chdir(tmp_path)
    tg = ROOT / "cases" / "taylor_green"
    for s in ("study", "study_inviscid"):
        rc, out, err = _run(["study", tg / f"{s}.toml", "--quick"], capsys)
        assert rc == 0, (out, err)
    sp = json.loads((tmp_path / "results" / "taylor_green_space_quick" / "summary.json").read_text())
    o = sp["charts"][0]["groups"][0]["series"]["error"]["orders"]
    assert sp["charts"][0]["groups"][0]["by"] == {"param.mesh": "hex"} and min(o) > 1.9 and max(o) < 2.1
    inv = json.loads((tmp_path / "results" / "taylor_green_inviscid_quick" / "summary.json").read_text())
    g = inv["charts"][0]["groups"][0]
    assert min(g["series"]["error"]["orders"]) > 3.5
    dE = [r["metrics"]["energy_change"] for r in sorted(inv["runs"], key=lambda r: r["cells"])]
    assert all(v < 0 for v in dE) and abs(dE[0]) > abs(dE[1]) > abs(dE[2])
    import importlib.util

    spec = importlib.util.spec_from_file_location("tg_analysis", tg / "analysis.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--space", "results/taylor_green_space_quick", "--inviscid", "results/taylor_green_inviscid_quick",
              "--time-runs", str(tmp_path / "no_runs"), "--out", "tg"])
    rows = (tmp_path / "tg" / "verification.csv").read_text().splitlines()
    assert rows[0] == "mesh,test,level,refinement,error,order_to_next,energy_change" and len(rows) == 7
    assert rows[1].startswith("hex,space,0,0.125,") and rows[4].startswith("hex,inviscid,0,0.125,")


def test_a_precursor_without_its_final_state_runs_again(tmp_path, monkeypatch, capsys):
    """A runs folder kept without its checkpoints (the small files of finished runs): the
    finished swept run stays done, the precursor a run not done needs runs again, bitwise the
    same final state, and the study completes (it failed: no final/ to seed from)."""
    import shutil

    from ufvm.io import checkpoint

    f = _files(tmp_path)
    monkeypatch.chdir(tmp_path)
    rc, out, err = _run(["study", f, "--max-runs", "2"], capsys)
    assert rc == sweep.INCOMPLETE, (out, err)
    runs = tmp_path / "runs" / "tgsweep"
    first = checkpoint.read(checkpoint.latest(runs / "precursor" / "final"))[0]["flow"]
    done_run = next(n for n in ("mu1", "mu4") if (runs / n / "done.json").is_file())
    t_done = (runs / done_run / "done.json").stat().st_mtime_ns
    for d in runs.iterdir():  # keep only the small files
        for sub in ("final", "checkpoints"):
            shutil.rmtree(d / sub, ignore_errors=True)
    rc, out, err = _run(["study", f], capsys)
    assert rc == 0, (out, err)
    assert "precursor: finished, but its final state" in out and "it runs again" in out
    assert (runs / done_run / "done.json").stat().st_mtime_ns == t_done  # kept, not rerun
    again = checkpoint.read(checkpoint.latest(runs / "precursor" / "final"))[0]["flow"]
    for k in ("u", "p", "uN"):
        assert np.array_equal(first[k], again[k]), k
    s = json.loads((tmp_path / "results" / "tgsweep" / "summary.json").read_text())
    assert s["complete"] and sorted(s["runs_done"]) == ["mu1", "mu4", "precursor"]
