"""Run folders, received files and hostile inputs (issue 17): nothing lost, nothing written
outside --out, nothing hangs.  One test (or parametrized group) per failure the audit found,
numbered F1-F21 as in docs/reliability.md; each failed before the fix."""

import contextlib
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from _cases import tiny_case
from ufvm.cli import main
from ufvm.io import checkpoint

# tests/_cases.py: the 4 x 4 x 1 Taylor-Green box, written every step, checkpoints every step
OUTPUT = """
    [output]
    every_steps = 1
    [checkpoint]
    every_steps = 1
    keep = 2
    """
TINY = tiny_case(sections=OUTPUT)
BUBBLES = tiny_case("bub", sections=OUTPUT, bubble=True)


def write(p: Path, text: str) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


@pytest.fixture
def tiny(tmp_path):
    return write(tmp_path / "case" / "tiny.toml", TINY)


@pytest.fixture
def bub(tmp_path):
    return write(tmp_path / "case" / "bub.toml", BUBBLES)


def run(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("ufvm: "), err
    return lines[0]


def ufvm(*args, cwd=None, timeout=120, env=None):
    return subprocess.run([sys.executable, "-m", "ufvm", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=env)


def files_under(root: Path) -> set[Path]:
    return {p for p in root.rglob("*")}


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def pvd(path: Path) -> list[tuple[float, str]]:
    import xml.etree.ElementTree as ET

    return [(float(d.get("timestep")), d.get("file")) for d in ET.parse(path).getroot().iter("DataSet")]


# ---- 1. run folders ---------------------------------------------------------------------


def test_F1_rerun_into_a_finished_run_is_refused_and_overwrite_replaces_it(tiny, tmp_path, capsys):
    out = tmp_path / "run"
    assert run(["run", tiny, "--out", out, "-q"], capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in (out / "checkpoints").iterdir()}
    rc, _, err = run(["run", tiny, "--out", out, "--set", "time.end=0.003", "-q"], capsys)
    assert rc == 8 and "--overwrite" in one_line(err) and "--restart" in err
    assert {p.name: p.read_bytes() for p in (out / "checkpoints").iterdir()} == before
    # --overwrite: the old run's files go, the new run's final checkpoint exists
    rc, _, err = run(["run", tiny, "--out", out, "--set", "time.end=0.003", "--overwrite", "-q"],
                     capsys)
    assert rc == 0, err
    s = summary(out)
    st, _ = checkpoint.read(Path(s["final_checkpoint"]))
    assert s["steps"] == 3 and int(st["step"]) == 3 and np.isfinite(st["flow"]["u"]).all()
    assert [p.name for p in checkpoint.list_checkpoints(out / "checkpoints")] == \
        ["ckpt_000000002.ufvmck", "ckpt_000000003.ufvmck"]
    # and a restart continues *this* run (step 3), not the old one (step 5)
    rc, _, err = run(["run", tiny, "--out", out, "--restart", out, "--set", "time.end=0.004",
                      "-q"], capsys)
    assert rc == 0, err
    assert summary(out)["steps"] == 4


def _start_slow(case: Path, out: Path):
    p = subprocess.Popen([sys.executable, "-m", "ufvm", "run", str(case), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "UFVM_LOG_LEVEL": "DEBUG"})  # the solver's per-step lines
    deadline = time.time() + 120
    while time.time() < deadline:
        log = out / "ufvm.log"
        if log.is_file() and "step 3 " in log.read_text():
            return p
        if p.poll() is not None:
            pytest.fail(f"the run ended: {p.communicate()[1]}")
        time.sleep(0.1)
    p.kill()
    pytest.fail("the run never reached step 3")


def test_F2_a_second_writer_is_refused_and_a_stale_lock_is_detected(tmp_path, capsys):
    case = write(tmp_path / "slow.toml", TINY.replace("end = 0.005", "end = 1000.0")
                 .replace("[output]\nevery_steps = 1", "[output]\nevery_steps = 100000"))
    out = tmp_path / "run"
    p = _start_slow(case, out)
    try:
        few = ["--set", "time.max_steps=3", "-q"]  # (bounded: before the fix it ran)
        rc, _, err = run(["run", case, "--out", out, *few], capsys)
        assert rc == 8 and f"process {p.pid}" in one_line(err)
        rc, _, err = run(["run", case, "--out", out, "--restart", out, *few], capsys)
        assert rc == 8 and "in use" in one_line(err)
        rc, _, err = run(["run", case, "--out", out, "--overwrite", *few], capsys)
        assert rc == 8  # --overwrite never takes a live run's folder
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    # the killed run's lock is stale: a restart takes it over
    k = checkpoint.read(checkpoint.latest(out / "checkpoints"))[1]["step"]
    rc, _, err = run(["run", case, "--out", out, "--restart", out, "--set",
                      f"time.end={(k + 2) * 1e-3}", "-q"], capsys)
    assert rc == 0, err
    assert "was killed" in (out / "ufvm.log").read_text()


def test_F3_an_invalid_case_leaves_a_finished_run_untouched(tiny, tmp_path, capsys):
    out = tmp_path / "run"
    assert run(["run", tiny, "--out", out, "-q"], capsys)[0] == 0
    snap = {p: p.read_bytes() for p in files_under(out) if p.is_file()}
    rc, _, err = run(["run", tiny, "--out", out, "--set", "fluid.rho=-1"], capsys)
    assert rc == 3 and "fluid.rho" in one_line(err)
    assert {p: p.read_bytes() for p in files_under(out) if p.is_file()} == snap


# ---- 2. paths from received files ----------------------------------------------------------


def test_F4_case_name_cannot_leave_the_runs_folder(tmp_path, monkeypatch, capsys):
    cwd = tmp_path / "a" / "b" / "c" / "d"
    cwd.mkdir(parents=True)
    case = write(cwd / "case.toml", TINY.replace('name = "tiny"', 'name = "../../../../x"'))
    monkeypatch.chdir(cwd)
    before = files_under(tmp_path)
    rc, _, err = run(["run", case, "-q"], capsys)
    assert rc == 3 and "case.name" in one_line(err)
    assert files_under(tmp_path) == before


@pytest.mark.parametrize("body,key", [
    ('name = "../../x"\n', "study.name"), ('runs = "../../x"\n', "study.runs"),
    ('runs = "/tmp/ufvm-evil-runs"\n', "study.runs"), ('out = "../out"\n', "study.out"),
    ('[[sweep]]\nkey = "bubbles.coupling"\nvalues = ["one-way"]\nlabels = ["../../evil"]\n', "sweep[0].labels"),
    ('[precursor]\nname = "../p"\n', "precursor.name")])
def test_F5_study_file_paths_and_names_are_confined(tmp_path, body, key):
    """The names that become folders (the study's, the precursor's, the run labels) are plain,
    and the study file's out / runs stay inside the folder the study runs in."""
    from ufvm import study
    from ufvm.errors import CaseError

    f = write(tmp_path / "s.toml", f'[study]\ncase = "{Path(study.__file__).parents[2]}/cases/'
                                   f'vortex_tube/case.toml"\n{body}')
    with pytest.raises(CaseError, match=key.replace("[", r"\[").replace("]", r"\]")):
        study.load_study(f)
    # the command line may name any place
    ok = write(tmp_path / "ok.toml", f'[study]\ncase = "{Path(study.__file__).parents[2]}/cases/vortex_tube/case.toml"\n')
    assert study.load_study(ok, [f'study.runs="{tmp_path / "elsewhere"}"'])["runs"] == str(tmp_path / "elsewhere")


def test_F5_study_name_outside_creates_nothing(tmp_path, monkeypatch, capsys):
    from ufvm import study

    cwd = tmp_path / "a" / "b"
    cwd.mkdir(parents=True)
    f = write(cwd / "s.toml", f'[study]\ncase = "{Path(study.__file__).parents[2]}/cases/'
                              'vortex_tube/case.toml"\nname = "../../evil"\n')
    monkeypatch.chdir(cwd)
    before = files_under(tmp_path)
    rc, _, err = run(["study", f, "--max-runs", "0"], capsys)
    assert rc == 3 and "study.name" in one_line(err)
    assert files_under(tmp_path) == before


def test_F6_mesh_build_runs_only_shipped_scripts(tmp_path, capsys):
    from ufvm.case.loader import meshes_dir

    marker = tmp_path / "pwned"
    evil = write(tmp_path / "evil.py", f"open({str(marker)!r}, 'w').write('x')\n"
                                       "def build(resolution=None, path=None):\n    pass\n")
    name = os.path.relpath(evil.with_suffix(""), meshes_dir())
    rc, _, err = run(["mesh", "build", name, "--out", tmp_path / "m.msh"], capsys)
    assert rc == 4 and "not a shipped mesh name" in one_line(err)
    assert not marker.exists()


# ---- 3. hangs and crashes ----------------------------------------------------------------

INLET = TINY.replace('[boundary.xmin]\ntype = "slip"',
                     '[boundary.xmin]\ntype = "velocity_inlet"\nprofile = "expression"\n'
                     'expression = "EXPR"').replace('[boundary.xmax]\ntype = "slip"',
                     '[boundary.xmax]\ntype = "pressure_reference"')


def test_F7_huge_power_is_refused_at_once(tmp_path):
    case = write(tmp_path / "c.toml", INLET.replace("EXPR", "9**9**9"))
    t = time.perf_counter()
    r = ufvm("run", case, "--out", tmp_path / "run", timeout=60)
    assert r.returncode == 3, r.stderr
    assert "Overflow" in one_line(r.stderr) and "boundary.xmin" in r.stderr
    assert time.perf_counter() - t < 30
    r = ufvm("check", write(tmp_path / "d.toml", INLET.replace("EXPR", "x**100000")), timeout=60)
    assert r.returncode == 3 and "exponent" in one_line(r.stderr)


def test_F7_sigterm_is_honoured_within_a_second(tmp_path):
    case = write(tmp_path / "c.toml", INLET.replace("EXPR", "1e-3*sin(t)")
                 .replace("end = 0.005", "end = 1000.0")
                 .replace("[output]\nevery_steps = 1", "[output]\nevery_steps = 100000"))
    out = tmp_path / "run"
    p = _start_slow(case, out)
    try:
        t = time.perf_counter()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
        dt = time.perf_counter() - t
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143 and "interrupted" in one_line(err)
    assert dt < 1.0, f"SIGTERM took {dt:.2f} s"


def test_F7_sigterm_stops_a_step_that_never_ends(bub, tmp_path):
    """A step of a million bubble sub-steps (the most a case may ask for) takes far longer
    than a second: SIGTERM does not wait for it."""
    case = write(tmp_path / "c.toml", BUBBLES.replace('coupling = "one-way"',
                                                      'coupling = "one-way"\ndt = 1e-9'))
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "ufvm", "run", str(case), "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:  # the set-up is done: the first step has begun
            log = out / "ufvm.log"
            if log.is_file() and "cells" in log.read_text():
                break
            time.sleep(0.05)
        time.sleep(0.5)
        assert p.poll() is None
        t = time.perf_counter()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
        dt = time.perf_counter() - t
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143 and "did not end within" in one_line(err)
    assert dt < 1.0, f"SIGTERM took {dt:.2f} s"
    s = summary(out)
    assert s["status"] == "interrupted" and s["exit_code"] == 143


def test_F7_cost_bombs_of_the_bubbles_are_case_errors(bub, capsys):
    for over, key in ((["time.dt=1e3", "time.end=1e4"], "bubbles.inject[0].diameter"),
                      (["bubbles.inject.0.diameter=1e-300"], "bubbles.inject[0].diameter"),
                      (["bubbles.dt=1e-300"], "bubbles.dt"),
                      (["bubbles.inject.0.density=0", "bubbles.C_AM=0"], "density")):
        rc, _, err = run(["check", bub, "--no-mesh", *[a for o in over for a in ("--set", o)]],
                         capsys)
        assert rc == 3 and key in one_line(err), (over, err)


def test_F8_string_in_expression_is_a_case_error(tmp_path, capsys):
    case = write(tmp_path / "c.toml", INLET.replace("EXPR", '\\"abc\\"*3'))
    rc, _, err = run(["run", case, "--out", tmp_path / "run"], capsys)
    assert rc == 3 and "not a number" in one_line(err)


@pytest.fixture
def finished(tiny, tmp_path, capsys):
    out = tmp_path / "done"
    rc, _, err = run(["run", tiny, "--out", out, "-q"], capsys)
    assert rc == 0, err
    return out, checkpoint.latest(out / "checkpoints")


def _reencode(src: Path, dst: Path, state_fn=None, meta_fn=None) -> Path:
    st, meta = checkpoint.read(src)
    if state_fn:
        st = state_fn(st)
    if meta_fn:
        meta = meta_fn(meta)
    dst.write_bytes(checkpoint.encode(st, meta))
    return dst


def test_F9_checkpoint_without_case_hash_is_refused(finished, tiny, tmp_path, capsys):
    _, ck = finished
    bad = _reencode(ck, tmp_path / "nohash.ufvmck", meta_fn=lambda m: {**m, "case_hash": ""})
    rc, _, err = run(["run", tiny, "--out", tmp_path / "r", "--restart", bad,
                      "--set", "fluid.mu=2e-3", "--set", "time.end=0.01", "-q"], capsys)
    assert rc == 6 and "no case hash" in one_line(err)
    assert not (tmp_path / "r").exists()


def test_F10_mesh_changed_under_the_same_path_is_another_case(tmp_path, capsys):
    from ufvm.mesh import generate, native

    mesh_file = tmp_path / "case" / "box.npz"
    mesh_file.parent.mkdir()
    native.save(generate.box(4, 4, 1, hi=(0.01, 0.01, 0.0025), periodic="z"), mesh_file)
    case = write(tmp_path / "case" / "c.toml", TINY.replace(
        'generator = "box"\nparams = {nx = 4, ny = 4, nz = 1, hi = [0.01, 0.01, 0.0025], '
        'periodic = "z"}', 'file = "box.npz"'))
    out = tmp_path / "run"
    rc, _, err = run(["run", case, "--out", out, "-q"], capsys)
    assert rc == 0, err
    native.save(generate.box(5, 4, 1, hi=(0.01, 0.01, 0.0025), periodic="z"), mesh_file)
    rc, _, err = run(["run", case, "--out", tmp_path / "r2", "--restart", out,
                      "--set", "time.end=0.01", "-q"], capsys)
    assert rc == 6 and "different case" in one_line(err)


def _meta_bytes(meta_raw: bytes, payload_src: Path) -> bytes:
    """A checkpoint whose checksum is right but whose metadata is ``meta_raw``."""
    import hashlib
    import io
    import struct

    st, _ = checkpoint.read(payload_src)
    buf = io.BytesIO()
    np.savez(buf, **checkpoint._flatten(st))
    payload = buf.getvalue()
    header = json.dumps({"meta_bytes": len(meta_raw), "payload_bytes": len(payload),
                         "sha256": hashlib.sha256(meta_raw + payload).hexdigest()}).encode()
    return checkpoint.MAGIC + struct.pack("<Q", len(header)) + header + meta_raw + payload


BAD_STATES = {
    "shape": lambda st: {**st, "flow": {**st["flow"], "u": st["flow"]["u"][:-1]}},
    "missing key": lambda st: {**st, "flow": {k: v for k, v in st["flow"].items() if k != "p"}},
    "dtype": lambda st: {**st, "flow": {**st["flow"], "u": st["flow"]["u"].astype(complex)}},
    "scalar": lambda st: {**st, "step": np.arange(3)},
    "no flow": lambda st: {k: v for k, v in st.items() if k != "flow"},
}


@pytest.mark.parametrize("what", sorted(BAD_STATES))
def test_F11_inconsistent_checksummed_state_is_exit_6(finished, tiny, tmp_path, capsys, what):
    out, ck = finished
    bad = _reencode(ck, tmp_path / "bad.ufvmck", state_fn=BAD_STATES[what])
    rc, _, err = run(["run", tiny, "--out", tmp_path / "r", "--restart", bad,
                      "--set", "time.end=0.01", "-q"], capsys)
    assert rc == 6 and "bad.ufvmck" in one_line(err)


@pytest.mark.parametrize("meta", [b"[1, 2]", b'{"step": "x", "time": 0.0, "case_hash": "a"}',
                                  b'{"time": 0.0}', b"not json", b'{"step": 1, "time": NaN}'])
def test_F11_bad_metadata_is_exit_6(finished, tiny, tmp_path, capsys, meta):
    _, ck = finished
    bad = tmp_path / "meta.ufvmck"
    bad.write_bytes(_meta_bytes(meta, ck))
    rc, _, err = run(["run", tiny, "--out", tmp_path / "r", "--restart", bad], capsys)
    assert rc == 6 and "metadata" in one_line(err)


def test_F11_bad_bubble_json_is_exit_6(bub, tmp_path, capsys):
    out = tmp_path / "b"
    rc, _, err = run(["run", bub, "--out", out, "-q"], capsys)
    assert rc == 0, err
    ck = checkpoint.latest(out / "checkpoints")
    bad = _reencode(ck, tmp_path / "rng.ufvmck", state_fn=lambda st: {
        **st, "bubbles": {**st["bubbles"], "rng": np.frombuffer(b"{not json", np.uint8)}})
    rc, _, err = run(["run", bub, "--out", tmp_path / "r", "--restart", bad,
                      "--set", "time.end=0.01", "-q"], capsys)
    assert rc == 6 and "rng.ufvmck" in one_line(err)


# ---- 4. other failures ----------------------------------------------------------------------


def test_F12_inviscid_liquid_with_bubbles_is_a_case_error(bub, tmp_path, capsys):
    rc, _, err = run(["run", bub, "--out", tmp_path / "r", "--set", "fluid.mu=0"], capsys)
    assert rc == 3 and "fluid.mu" in one_line(err)
    rc, _, err = run(["check", bub, "--set", "fluid.mu=0", "--set", "bubbles.enabled=false"],
                     capsys)
    assert rc == 0, err  # mu = 0 stays allowed without bubbles


def test_F13_non_numeric_initial_parameter_is_a_case_error(tiny, tmp_path, capsys):
    rc, _, err = run(["run", tiny, "--out", tmp_path / "r", "--set", "initial.type=lamb_oseen",
                      "--set", 'initial.params={gamma = "big"}'], capsys)
    assert rc == 3 and "initial.params" in one_line(err) and "big" in err


def test_F14_injection_outside_the_mesh_fails_check(bub, tmp_path, capsys):
    over = ["--set", "bubbles.inject.0.position=[0.02, 0.005, 0.00125]",
            "--set", "bubbles.inject.0.time=0.01"]
    rc, _, err = run(["check", bub, *over], capsys)
    assert rc == 3 and "outside the mesh" in one_line(err)
    rc, _, err = run(["run", bub, "--out", tmp_path / "r", "--set", "time.end=0.02", *over],
                     capsys)
    assert rc == 3 and "outside the mesh" in one_line(err)
    assert not (tmp_path / "r" / "checkpoints").exists()  # refused before the first step
    # a spread whose disk leaves the mesh is found too
    rc, _, err = run(["check", bub, "--set", "bubbles.inject.0.spread=0.006"], capsys)
    assert rc == 3 and "release disk" in one_line(err)


@contextlib.contextmanager
def tmpfs(path: Path, opts: str):
    path.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def test_F15_read_only_output_is_exit_9(tiny, tmp_path):
    with tmpfs(tmp_path / "ro", "ro,size=1m") as ro:
        for out in (ro, ro / "run"):
            r = ufvm("run", tiny, "--out", out)
            assert r.returncode == 9, r.stderr
            assert "Read-only file system" in one_line(r.stderr)
        r = ufvm("mesh", "build", "gaussian_box", "--out", ro / "sub" / "m.msh")
        assert r.returncode == 9 and "Read-only file system" in one_line(r.stderr)


def test_F15_read_only_output_is_exit_9_without_root(tiny, tmp_path, capsys, monkeypatch):
    """The same path where no tmpfs can be mounted: every create fails with EROFS."""
    import ufvm.io.rundir as rd

    real_open = os.open

    def ro_open(path, flags, *a, **k):
        if flags & os.O_CREAT and str(tmp_path / "ro") in str(path):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real_open(path, flags, *a, **k)

    (tmp_path / "ro").mkdir()
    monkeypatch.setattr(rd.os, "open", ro_open)
    rc, _, err = run(["run", tiny, "--out", tmp_path / "ro"], capsys)
    assert rc == 9 and "Read-only" in one_line(err)


def test_F16_disk_full_mid_run_is_exit_9_and_the_last_checkpoint_loads(tiny, tmp_path, capsys,
                                                                       monkeypatch):
    from ufvm.io import checkpoint as ckmod

    real = ckmod.write
    calls = []

    def full(*a, **k):
        calls.append(1)
        if len(calls) >= 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(a[0]))
        return real(*a, **k)

    monkeypatch.setattr(ckmod, "write", full)
    out = tmp_path / "run"
    rc, _, err = run(["run", tiny, "--out", out, "-q"], capsys)
    assert rc == 9 and "No space left on device" in one_line(err)
    s = summary(out)
    assert s["status"] == "failed" and s["exit_code"] == 9
    state, meta = checkpoint.read(s["last_good_checkpoint"])
    assert meta["step"] == 2
    monkeypatch.setattr(ckmod, "write", real)
    rc, _, err = run(["run", tiny, "--out", out, "--restart", out, "-q"], capsys)
    assert rc == 0, err
    assert summary(out)["steps"] == 5


def test_F16_real_full_disk(tiny, tmp_path):
    case = write(tmp_path / "long.toml", TINY.replace("end = 0.005", "end = 1.0"))
    with tmpfs(tmp_path / "small", "size=160k") as small:
        out = small / "run"
        r = ufvm("run", case, "--out", out, "-q")
        assert r.returncode == 9, r.stderr
        assert "No space left on device" in one_line(r.stderr)
        cks = checkpoint.list_checkpoints(out / "checkpoints")
        assert cks
        for ck in cks:
            checkpoint.read(ck)
        assert not [p for p in files_under(out) if p.name.endswith(".tmp")]
        last = cks[-1]
        r = ufvm("run", case, "--out", tmp_path / "more", "--restart", last,
                 "--set", f"time.end={checkpoint.read(last)[1]['time'] + 0.002}", "-q")
        assert r.returncode == 0, r.stderr


def test_F17_series_after_restarts_matches_the_uninterrupted_run(tiny, tmp_path, capsys):
    case = write(tmp_path / "t.toml", TINY.replace("[output]\nevery_steps = 1",
                                                   "[output]\nevery_time = 0.003"))
    straight = tmp_path / "straight"
    assert run(["run", case, "--out", straight, "--set", "time.end=0.01", "-q"], capsys)[0] == 0
    out = tmp_path / "pieces"
    assert run(["run", case, "--out", out, "--set", "time.end=0.005", "-q"], capsys)[0] == 0
    for _ in range(3):  # the same restart three times, then on to the end
        assert run(["run", case, "--out", out, "--restart", out, "--set", "time.end=0.005",
                    "-q"], capsys)[0] == 0
    assert run(["run", case, "--out", out, "--restart", out, "--set", "time.end=0.01",
                "-q"], capsys)[0] == 0
    a, b = pvd(out / "fields.pvd"), pvd(straight / "fields.pvd")
    assert a == b
    times = [t for t, _ in a]
    assert times == sorted(set(times)) and times[1:4] == [0.003, 0.006, 0.009]
    x, _ = checkpoint.read(checkpoint.latest(out / "checkpoints"))
    y, _ = checkpoint.read(checkpoint.latest(straight / "checkpoints"))
    np.testing.assert_array_equal(x["flow"]["u"], y["flow"]["u"])


def test_F17_a_lost_collection_is_rebuilt_from_the_files(tiny, tmp_path, capsys):
    case = write(tmp_path / "t.toml", TINY.replace("[output]\nevery_steps = 1",
                                                   "[output]\nevery_time = 0.002"))
    straight = tmp_path / "straight"
    assert run(["run", case, "--out", straight, "--set", "time.end=0.008", "-q"], capsys)[0] == 0
    out = tmp_path / "pieces"
    assert run(["run", case, "--out", out, "--set", "time.end=0.004", "-q"], capsys)[0] == 0
    (out / "fields.pvd").unlink()  # e.g. a kill between a frame's file and its entry
    assert run(["run", case, "--out", out, "--restart", out, "--set", "time.end=0.008",
                "-q"], capsys)[0] == 0
    assert pvd(out / "fields.pvd") == pvd(straight / "fields.pvd")


def test_F18_restart_past_time_end_is_refused(finished, tiny, tmp_path, capsys):
    out, _ = finished
    rc, _, err = run(["run", tiny, "--out", out, "--restart", out, "--set", "time.end=0.002"],
                     capsys)
    assert rc == 3 and "time.end" in one_line(err) and "before the checkpoint" in err
    assert summary(out)["status"] == "ok" and summary(out)["steps"] == 5


def test_F19_study_workers_die_with_their_parent(tmp_path):
    from ufvm import study

    st = Path(study.__file__).parents[2] / "cases" / "vortex_tube" / "study.toml"
    runs = tmp_path / "runs"
    p = subprocess.Popen([sys.executable, "-m", "ufvm", "study", str(st), "--quick", "--workers",
                          "2", "--set", f'study.runs="{runs}"', "--out", str(tmp_path / "out")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pids = []
    try:
        deadline = time.time() + 180
        while time.time() < deadline and len(pids) < 2:
            pids = [int(f.read_text().split()[0]) for f in runs.glob("*/running.pid")
                    if f.read_text().strip()]
            if p.poll() is not None:
                pytest.fail(f"the study ended: {p.communicate()[1][-2000:]}")
            time.sleep(0.1)
        assert len(pids) == 2, "two workers never ran at once"
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=30)
        deadline = time.time() + 5
        alive = pids
        while time.time() < deadline and alive:
            alive = [q for q in pids if _alive(q)]
            time.sleep(0.1)
        assert not alive, f"workers {alive} outlived the study"
    finally:
        if p.poll() is None:
            p.kill()
        for q in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(q, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (dead, not reaped) counts as dead
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


STUDY_HEAD = '[study]\ncase = "CASE"\n'


@pytest.mark.parametrize("body,key", [
    ("label = [1.0\n", "TOML syntax"),
    ('strengths = [1.0]\n', "unknown key 'study.strengths'"),
    ('workers = "fast"\n', "study.workers"),
    ("wrokers = 2\n", "did you mean 'study.workers'"),
    ("[studdy]\nx = 1\n", "did you mean 'study'"),
    ('[[sweep]]\nkey = "bubbles.coupling"\nvalues = ["one-way", "volumetrc"]\n', "did you mean 'volumetric'"),
    ('[[sweep]]\nkey = "fluid.rhoo"\nvalues = [1.0]\n', "fluid.rhoo"),
    ('[[metric]]\nname = "t"\ntype = "vortex_track"\nstop_x = "far"\n', "metric[0].stop_x"),
    ('[[metric]]\nname = "s"\ntype = "tracked_settling"\n', "x_window"),
    ('[precursor]\nper = ["strenght"]\n[[sweep]]\nname = "strength"\nkey = "boundary.inlet.C"\nvalues = [1.0]\n',
     "unknown sweep 'strenght'"),
])
def test_F20_study_file_errors_are_one_line_before_any_run(tmp_path, monkeypatch, capsys, body,
                                                           key):
    from ufvm import study

    tpl = Path(study.__file__).parents[2] / "cases" / "vortex_tube" / "case.toml"
    f = write(tmp_path / "s.toml", STUDY_HEAD.replace("CASE", str(tpl)) + body)
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(["study", f, "--workers", "1", "--set", f'study.runs="{tmp_path / "runs"}"',
                      "--out", tmp_path / "out", "--max-runs", "0"], capsys)
    assert rc == 3 and key in one_line(err)
    assert not (tmp_path / "runs").exists() and not (tmp_path / "out").exists()


def test_F20_bad_case_override_on_the_command_line(tmp_path, monkeypatch, capsys):
    from ufvm import study

    st = Path(study.__file__).parents[2] / "cases" / "vortex_tube" / "study.toml"
    monkeypatch.chdir(tmp_path)
    rc, _, err = run(["study", st, "--quick", "--workers", "1", "--max-runs", "1",
                      "--set", "case.fluid.mu=-1",
                      "--set", f'study.runs="{tmp_path / "runs"}"', "--out", tmp_path / "out"],
                     capsys)
    assert rc == 3 and "fluid.mu" in one_line(err)
    assert not (tmp_path / "runs").exists()


def test_F21_stray_temporaries_are_removed_by_the_next_writer(finished, tiny, capsys):
    out, _ = finished
    strays = [out / ".summary.json.abc123.tmp", out / "checkpoints" / ".ckpt_000000006.ufvmck.x1.tmp",
              out / "vtk" / ".fields_00000006.tmp4242.vtu", out / ".fields.pvd.zz.tmp"]
    for s in strays:
        s.write_bytes(b"partial")
    keep = out / "notes.tmp"  # not one of ufvm's temporaries: left alone
    keep.write_text("mine")
    rc, _, err = run(["run", tiny, "--out", out, "--restart", out, "--set", "time.end=0.006",
                      "-q"], capsys)
    assert rc == 0, err
    assert not [s for s in strays if s.exists()] and keep.read_text() == "mine"


def test_restart_without_out_continues_the_run_in_place(tiny, tmp_path, capsys):
    out = tmp_path / "run"
    assert run(["run", tiny, "--out", out, "-q"], capsys)[0] == 0
    rc, _, err = run(["run", tiny, "--restart", out, "--set", "time.end=0.007", "-q"], capsys)
    assert rc == 0, err
    assert summary(out)["steps"] == 7 and not (Path("runs") / "tiny").exists()


def test_shipped_cases_validate_without_noise(capsys):
    """The new validation (trial evaluations, injection and cost checks) accepts every shipped
    case and prints nothing on stderr (a singular point of an initial flow is no warning)."""
    from ufvm import study

    root = Path(study.__file__).parents[2] / "cases"
    cases = sorted(root.glob("*/case.toml"))
    assert len(cases) >= 4
    for c in cases:
        rc, _, err = run(["check", c, "--no-mesh"], capsys)
        assert rc == 0 and err == "", (c, err)


@pytest.mark.parametrize("U,what", [(87955, ("broke down inside a step", "Courant number")),
                                    (7, ("last good state",))])
def test_fuzz_found_a_flow_beyond_the_step_is_a_one_line_divergence(tiny, tmp_path, capsys, U,
                                                                     what):
    """Found by the case fuzz: a Courant number of 1e7 made the momentum solve divide by zero
    (a traceback), and a monitor's stop printed a second line on stderr.  Either way it is one
    line, exit 5: the arithmetic failure inside the step, or (with the solver since a4486af,
    which gets through that step) the CFL monitor after it."""
    out = tmp_path / "run"
    rc, _, err = run(["run", tiny, "--out", out, "--set", f"initial.params.U={U}", "-q"], capsys)
    assert rc == 5 and any(w in one_line(err) for w in what)
    assert summary(out)["status"] == "diverged"
