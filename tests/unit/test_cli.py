"""The ufvm command: verbs, one-line errors with documented exit codes, summary.json."""

import json
import os
import logging
import re
import signal
import subprocess
import sys
import textwrap
import time
import types

import numpy as np
import pytest

from _cases import tiny_case
from ufvm.cli import main
from ufvm.errors import CFLError
from ufvm.io import checkpoint

CASE = textwrap.dedent(
    """
    [case]
    name = "tiny"
    [mesh]
    generator = "box"
    params = {nx = 4, ny = 4, nz = 1, periodic = "z"}
    [time]
    dt = 1e-3
    end = 0.01
    [boundary.xmin]
    type = "wall"
    [boundary.xmax]
    type = "wall"
    [boundary.ymin]
    type = "wall"
    [boundary.ymax]
    type = "moving_wall"
    velocity = [1, 0, 0]
    """
)


@pytest.fixture
def case(tmp_path):
    p = tmp_path / "case.toml"
    p.write_text(CASE)
    return p


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("verb", [[], ["mesh"], ["mesh", "build"], ["mesh", "import"],
                                  ["mesh", "list"], ["run"], ["check"], ["study"], ["bench"]])
def test_help(verb, capsys):
    with pytest.raises(SystemExit) as e:
        main(verb + ["--help"])
    assert e.value.code == 0
    assert "usage: ufvm" in capsys.readouterr().out


def test_module_entry_point():
    r = subprocess.run([sys.executable, "-m", "ufvm", "--version"], capture_output=True,
                       text=True)
    assert r.returncode == 0 and r.stdout.startswith("ufvm ")


def test_check_ok(case, capsys):
    rc, out, _ = run(["check", case], capsys)
    assert rc == 0
    assert "valid" in out and "16 cells" in out


def test_check_missing_group(case, capsys):
    rc, _, err = run(["check", case, "--set", "boundary.top.type=wall"], capsys)
    assert rc == 4
    line = one_line_error(err)
    assert line.startswith("ufvm: mesh error:") and "'top'" in line


def test_check_patch_without_bc(case, tmp_path, capsys):
    case.write_text(CASE.replace('[boundary.xmin]\ntype = "wall"\n', ""))
    rc, _, err = run(["check", case], capsys)
    assert rc == 4 and "'xmin'" in one_line_error(err)


def test_case_error_is_one_line(case, capsys):
    rc, _, err = run(["check", case, "--set", "time.ed=3"], capsys)
    assert rc == 3
    line = one_line_error(err)
    assert "time.ed" in line and "time.end" in line


def test_missing_case_file(tmp_path, capsys):
    rc, _, err = run(["run", tmp_path / "none.toml"], capsys)
    assert rc == 3 and "not found" in one_line_error(err)


def fake_loop(monkeypatch, fn):
    mod = types.ModuleType("ufvm.loop")
    mod.run_case = fn
    monkeypatch.setitem(sys.modules, "ufvm.loop", mod)


def test_run_writes_summary_and_log(case, tmp_path, capsys, monkeypatch):
    seen = {}

    def run_case(c, out_dir, restart):
        seen.update(case=c, out=out_dir, restart=restart)
        logging.getLogger("ufvm.flow.poisson").info("poisson: 7 iterations")
        return {"steps": 10, "time": 0.01, "status": "ignored"}

    fake_loop(monkeypatch, run_case)
    out = tmp_path / "run"
    rc, _, err = run(["run", case, "--out", out, "--set", "time.end=0.01", "-q"], capsys)
    assert rc == 0, err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["exit_code"] == 0 and s["steps"] == 10
    assert s["case_name"] == "tiny" and s["overrides"] == ["time.end=0.01"]
    assert s["command"][:2] == ["ufvm", "run"] and "--out" in s["command"]
    assert s["error"] is None and s["wall_s"] >= 0
    assert "poisson: 7 iterations" in (out / "ufvm.log").read_text()
    assert json.loads((out / "case.json").read_text())["time"]["end"] == 0.01
    assert seen["out"] == out and seen["restart"] is None
    assert seen["case"]["boundary"]["ymax"]["velocity"] == [1.0, 0.0, 0.0]


def test_run_divergence(case, tmp_path, capsys, monkeypatch):
    def run_case(c, out_dir, restart):
        raise CFLError("Courant number 3.2 exceeds 1", step=4, time=0.004, index=9,
                       location=(0.1, 0.2, 0.0), quantity="cfl", value=3.2)

    fake_loop(monkeypatch, run_case)
    out = tmp_path / "run"
    rc, _, err = run(["run", case, "--out", out], capsys)
    assert rc == 5
    assert "step 4" in one_line_error(err)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "diverged" and s["error"]["index"] == 9
    assert s["error"]["location"] == [0.1, 0.2, 0.0] and s["error"]["type"] == "CFLError"


def test_run_without_loop(case, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ufvm.loop", None)
    out = tmp_path / "run"
    rc, _, err = run(["run", case, "--out", out], capsys)
    assert rc == 7 and "not implemented yet" in one_line_error(err)
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"


def test_restart(case, tmp_path, capsys, monkeypatch):
    from ufvm.case.loader import case_hash, load_case

    got = {}
    fake_loop(monkeypatch, lambda c, o, r: got.setdefault("restart", r) and {})
    ckdir = tmp_path / "prev" / "checkpoints"
    h = case_hash(load_case(case))
    ck = checkpoint.write(ckdir, {"u": np.zeros(3)}, step=5, time=0.005, case_hash=h)
    rc, _, err = run(["run", case, "--out", tmp_path / "r", "--restart", tmp_path / "prev",
                      "--set", "time.end=0.02"], capsys)
    assert rc == 0, err
    assert got["restart"] == ck
    # another case's checkpoint, and a corrupt one, are refused with the file named
    rc, _, err = run(["run", case, "--out", tmp_path / "r", "--restart", ck,
                      "--set", "fluid.mu=2e-3"], capsys)
    assert rc == 6 and "different case" in one_line_error(err)
    ck.write_bytes(ck.read_bytes()[:-10])
    rc, _, err = run(["run", case, "--out", tmp_path / "r", "--restart", ck], capsys)
    assert rc == 6 and str(ck) in one_line_error(err)


def test_study_not_implemented(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ufvm.study", None)
    (tmp_path / "s.toml").write_text("")
    rc, _, err = run(["study", tmp_path / "s.toml"], capsys)
    assert rc == 7 and "not implemented yet" in one_line_error(err)


def test_mesh_list_and_unknown(capsys):
    rc, out, _ = run(["mesh", "list"], capsys)
    assert rc == 0
    rc, _, err = run(["mesh", "build", "no_such_mesh_xyz"], capsys)
    assert rc == 4 and "no shipped mesh" in one_line_error(err)


def test_mesh_build_import_check(tmp_path, capsys):
    pytest.importorskip("gmsh")
    from ufvm.case.loader import shipped_meshes

    if "gaussian_box" not in shipped_meshes():
        pytest.skip("gaussian_box mesh script not shipped")
    msh = tmp_path / "g.msh"
    rc, out, err = run(["mesh", "build", "gaussian_box", "--res", "8x1", "--out", msh], capsys)
    assert rc == 0, err
    assert msh.is_file()
    npz = tmp_path / "g.npz"
    rc, out, err = run(["mesh", "import", msh, "--periodic", "zmin:zmax", "--out", npz],
                       capsys)
    assert rc == 0, err
    from ufvm.mesh import native

    assert "64 cells" in out and native.load(npz).n_cells == 64
    c = tmp_path / "c.toml"
    c.write_text(textwrap.dedent(
        """
        [mesh]
        file = "g.npz"
        [time]
        dt = 1e-3
        end = 0.01
        [boundary.xmin]
        type = "wall"
        [boundary.xmax]
        type = "wall"
        [boundary.ymin]
        type = "wall"
        [boundary.ymax]
        type = "wall"
        """))
    rc, out, err = run(["check", c], capsys)
    assert rc == 0, err


def test_mesh_import_unreadable(tmp_path, capsys):
    bad = tmp_path / "bad.msh"
    bad.write_text("not a mesh\n")
    rc, out, err = run(["mesh", "import", bad], capsys)
    assert rc == 4 and str(bad) in one_line_error(err)
    assert out == ""
    rc, _, err = run(["mesh", "import", tmp_path / "none.msh"], capsys)
    assert rc == 4 and "not found" in one_line_error(err)
    rc, _, err = run(["mesh", "import", bad, "--periodic", "zmin"], capsys)
    assert rc == 4 and "a:b" in one_line_error(err)


DRIVER = textwrap.dedent(
    """
    import sys, time, types
    import numpy as np
    from ufvm.errors import Interrupted
    from ufvm.io import checkpoint

    def run_case(case, out_dir, restart, stop=None):
        # the pattern ufvm.loop.run_case follows on SIGTERM
        print("running", flush=True)
        for step in range(1, 100000):
            time.sleep(0.01)
            if stop:
                checkpoint.write(out_dir / "checkpoints", {"u": np.zeros(3)}, step=step,
                                 time=step * 1e-3)
                raise Interrupted(f"SIGTERM at step {step}; final checkpoint written")
        return {}

    mod = types.ModuleType("ufvm.loop")
    mod.run_case = run_case
    sys.modules["ufvm.loop"] = mod
    from ufvm.cli import main
    sys.exit(main(sys.argv[1:]))
    """
)


def test_sigterm_writes_checkpoint_and_exits_143(case, tmp_path):
    import signal as _signal

    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-c", DRIVER, "run", str(case), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "running"
        p.send_signal(_signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, err
    assert "ufvm: interrupted: SIGTERM at step" in err and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["exit_code"] == 143
    assert checkpoint.latest(out / "checkpoints") is not None


# ---- end to end with the real time loop (ufvm.loop) on a tiny box ----------------------

E2E_CASE = tiny_case("e2e", end=0.003, sections="[output]\nevery_steps = 1\n")  # tests/_cases.py


def ufvm_cmd(*args, **kw):
    return subprocess.run([sys.executable, "-m", "ufvm", *map(str, args)], capture_output=True,
                          text=True, timeout=300, **kw)


@pytest.mark.slow
def test_e2e_run_writes_readable_output(tmp_path):
    pytest.importorskip("ufvm.loop")
    pv = pytest.importorskip("pyvista")
    case = tmp_path / "case.toml"
    case.write_text(E2E_CASE)
    out = tmp_path / "run"
    r = ufvm_cmd("run", case, "--out", out)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["steps"] == 3 and abs(s["time"] - 0.003) < 1e-12
    reader = pv.get_reader(str(out / "fields.pvd"))
    assert len(reader.time_values) == 4
    reader.set_active_time_value(reader.time_values[-1])
    grid = reader.read()[0]
    assert grid.n_cells == 16
    assert np.isfinite(np.asarray(grid.cell_data[grid.cell_data.keys()[0]])).all()
    assert "poisson" in (out / "ufvm.log").read_text().lower()


@pytest.mark.slow
def test_e2e_sigterm_then_restart(tmp_path):
    pytest.importorskip("ufvm.loop")
    case = tmp_path / "case.toml"
    case.write_text(E2E_CASE.replace("end = 0.003", "end = 1000.0")
                    .replace("every_steps = 1", "every_steps = 1000000"))
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "ufvm", "run", str(case), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "UFVM_LOG_LEVEL": "DEBUG"})  # the per-step lines
    try:
        log = out / "ufvm.log"
        deadline = time.time() + 120
        while time.time() < deadline:  # wait until the loop has taken a few steps
            if log.is_file() and re.search(r"step 3\b", log.read_text()):
                break
            time.sleep(0.2)
        else:
            pytest.fail("the run never reached step 3")
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, err
    assert err.strip().splitlines()[-1].startswith("ufvm: interrupted:")
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted"
    steps_done = s["steps"]
    assert steps_done >= 3
    # continue from the final checkpoint to a near end time
    end = (steps_done + 2) * 1e-3
    r = ufvm_cmd("run", case, "--out", tmp_path / "run2", "--restart", out,
             "--set", f"time.end={end}")
    assert r.returncode == 0, r.stderr
    s2 = json.loads((tmp_path / "run2" / "summary.json").read_text())
    assert s2["status"] == "ok" and s2["restart"] and s2["steps"] == steps_done + 2


def test_study_dispatch(tmp_path, capsys, monkeypatch):
    got = {}
    mod = types.ModuleType("ufvm.study")

    def run_study(path, out_dir=None, overrides=None, quick=None, workers=None):
        got.update(path=path, out_dir=out_dir, overrides=overrides, quick=quick,
                   workers=workers)
        return 0

    mod.run_study = run_study
    monkeypatch.setitem(sys.modules, "ufvm.study", mod)
    (tmp_path / "s.toml").write_text("")
    rc, _, err = run(["study", tmp_path / "s.toml", "--quick", "--workers", "2", "--set",
                      "study.x=1"], capsys)
    assert rc == 0, err
    assert got["quick"] is True and got["workers"] == 2 and got["overrides"] == ["study.x=1"]
    rc, _, err = run(["study", tmp_path / "s.toml", "--max-runs", "1"], capsys)
    assert rc == 7 and "max_runs" in one_line_error(err)
    rc, _, err = run(["study", tmp_path / "none.toml"], capsys)
    assert rc == 3


def test_run_case_error_still_writes_summary(case, tmp_path, capsys):
    out = tmp_path / "run"
    rc, _, err = run(["run", case, "--out", out, "--set", "fluid.rho=-1"], capsys)
    assert rc == 3 and "fluid.rho" in one_line_error(err)
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["exit_code"] == 3 and s["error"]["type"] == "CaseError"


@pytest.mark.slow
def test_e2e_sigkill_loses_only_steps_since_checkpoint(tmp_path):
    """SIGKILL mid-run: every checkpoint on disk is readable (atomic writes, no partial file),
    and a restart from the newest one reproduces the uninterrupted run bitwise."""
    pytest.importorskip("ufvm.loop")
    from ufvm.io import checkpoint

    case = tmp_path / "case.toml"
    case.write_text(E2E_CASE.replace("end = 0.003", "end = 1000.0").replace("every_steps = 1", "every_steps = 1000000")
                    + "\n[checkpoint]\nevery_steps = 2\nkeep = 3\n")
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "ufvm", "run", str(case), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            if len(checkpoint.list_checkpoints(out / "checkpoints")) >= 2:
                break
            time.sleep(0.05)
        else:
            pytest.fail("no checkpoints were written")
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == -signal.SIGKILL
    cks = checkpoint.list_checkpoints(out / "checkpoints")
    for ck in cks:  # none is corrupt
        checkpoint.read(ck)
    # (a temporary file of an interrupted write may remain; it never carries a checkpoint name)
    _, meta = checkpoint.read(cks[-1])
    k = meta["step"]
    end = (k + 2) * 1e-3
    r = ufvm_cmd("run", case, "--out", tmp_path / "resumed", "--restart", cks[-1], "--set", f"time.end={end}")
    assert r.returncode == 0, r.stderr
    r = ufvm_cmd("run", case, "--out", tmp_path / "straight", "--set", f"time.end={end}")
    assert r.returncode == 0, r.stderr
    a, _ = checkpoint.read(checkpoint.latest(tmp_path / "resumed" / "checkpoints"))
    b, _ = checkpoint.read(checkpoint.latest(tmp_path / "straight" / "checkpoints"))
    for key in ("u", "p", "uN"):
        np.testing.assert_array_equal(a["flow"][key], b["flow"][key])


def test_bench_passes_options_through(monkeypatch):
    """`ufvm bench --quick` hands --quick to benchmarks/run_all.py (not to argparse)."""
    from ufvm import cli

    seen = {}
    monkeypatch.setattr(cli.subprocess, "call", lambda cmd: seen.setdefault("cmd", cmd) and 0)
    assert cli.main(["bench", "--quick", "--sections", "tg"]) == 0
    assert seen["cmd"][-3:] == ["--quick", "--sections", "tg"]
