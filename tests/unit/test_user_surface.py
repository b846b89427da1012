"""What a user of ``ufvm run`` / ``ufvm study`` sees (issue #15, the user's surface): the log's
closing line, the progress bar's postfix, file modes under the user's umask, no environment
left behind by ``-q``, help texts that cite files which exist, validation that a broken
extension cannot skip."""

from __future__ import annotations

import os
import re
import stat
import sys
import time
from pathlib import Path

import pytest

from _cases import gaussian_tiny_case, tiny_case
from ufvm.cli import build_parser, main
from ufvm.io import checkpoint  # noqa: F401  imported here, long before a test sets its umask

ROOT = Path(__file__).resolve().parents[2]


def _write(tmp_path: Path, text: str, name: str = "tiny.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _last_message(log: Path) -> str:
    """The message of ufvm.log's last line (after 'LEVEL name: ')."""
    return log.read_text().splitlines()[-1].split(": ", 1)[1]


def test_the_log_ends_with_the_runs_closing_line(tmp_path):
    f = _write(tmp_path, tiny_case())
    assert main(["run", str(f), "--out", str(tmp_path / "ok"), "-q"]) == 0
    last = _last_message(tmp_path / "ok" / "ufvm.log")
    assert re.fullmatch(r"ufvm run ended: status ok, exit code 0, 5 steps, t = 0\.005 s, [0-9.e+-]+ s wall "
                        r"\(summary\.json\)", last), last
    # a run a monitor stops: the same line with its status and exit code
    assert main(["run", str(f), "--out", str(tmp_path / "bad"), "-q", "--set", "monitors.cfl_max=1e-9"]) == 5
    last = _last_message(tmp_path / "bad" / "ufvm.log")
    assert last.startswith("ufvm run ended: status diverged, exit code 5, 1 steps"), last


def test_quiet_leaves_the_environment_as_it_was(tmp_path, monkeypatch):
    monkeypatch.delenv("UFVM_QUIET", raising=False)
    f = _write(tmp_path, tiny_case(end=0.002))
    assert main(["run", str(f), "--out", str(tmp_path / "a"), "-q"]) == 0
    assert "UFVM_QUIET" not in os.environ
    monkeypatch.setenv("UFVM_QUIET", "0")
    assert main(["run", str(f), "--out", str(tmp_path / "b"), "-q"]) == 0
    assert os.environ["UFVM_QUIET"] == "0"


def test_the_progress_postfix_is_the_step_just_taken(capsys):
    """Each drawn bar shows the step that brought it there (not the step before)."""
    from ufvm.progress import progress

    bar = progress(total=3.0, desc="p", enabled=True)
    for k in (1, 2, 3):
        time.sleep(0.15)  # past tqdm's 0.1 s redraw interval: every update is drawn
        bar.advance_to(float(k), step=k, dt=1.0)
    bar.close()
    drawn = [ln for ln in capsys.readouterr().err.replace("\r", "\n").splitlines() if "step=" in ln]
    assert len(drawn) >= 3, drawn
    for ln in drawn:
        pos = int(re.search(r"\| (\d)/3 ", ln).group(1))
        assert f"step={pos}," in ln, ln


def test_outputs_and_lock_follow_the_umask_set_after_import(tmp_path):
    """summary.json, case.json, the series, the checkpoints and the lock: 0666 less the
    umask the process has when it writes them (set here long after ufvm was imported)."""
    f = _write(tmp_path, tiny_case(end=0.002, bubble=True, sections="[checkpoint]\nevery_steps = 1\n"))
    out = tmp_path / "run"
    old = os.umask(0o002)
    try:
        assert main(["run", str(f), "--out", str(out), "-q"]) == 0
    finally:
        os.umask(old)
    files = [out / n for n in ("summary.json", "case.json", "run.json", "ufvm.log", "fields.pvd", "bubbles.pvd",
                               ".ufvm.lock")]
    files += sorted((out / "checkpoints").glob("*.ufvmck")) + sorted((out / "vtk").glob("*"))
    assert len(files) > 9
    modes = {p.name: oct(stat.S_IMODE(p.stat().st_mode)) for p in files}
    assert set(modes.values()) == {"0o664"}, modes


def test_help_cites_only_files_that_exist():
    ap = build_parser()
    texts = [ap.format_help()]
    sub = next(a for a in ap._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        texts.append(p.format_help())
        for a in p._actions:
            if a.__class__.__name__ == "_SubParsersAction":
                texts += [q.format_help() for q in a.choices.values()]
    cited = set()
    for t in texts:
        cited |= set(re.findall(r"\b((?:[\w.*-]+/)+[\w.*-]+\.(?:py|toml|md|json))\b", " ".join(t.split())))
    assert cited, "no file cited at all: the pattern is wrong"
    cited = {c for c in cited if not c.split("/")[0].isupper()}  # DIR/summary.json: a placeholder
    missing = [c for c in sorted(cited) if not list(ROOT.glob(c))]
    assert not missing, f"ufvm --help cites files that do not exist: {missing}"


def test_study_set_help_names_the_study_keys():
    ps = build_parser()._subparsers._group_actions[0].choices["study"]
    text = " ".join(ps.format_help().split())
    assert "study.KEY=V" in text and "sweep.NAME=" in text and "case.SECTION.KEY=V" in text
    assert "--set time.end" not in text  # a bare case key is refused by ufvm study


def test_a_broken_schema_extension_fails_every_validation(tmp_path, monkeypatch):
    """An extension module that raises on import is not skipped by the next validation."""
    from ufvm.case import schema
    from ufvm.case.loader import load_case_text

    (tmp_path / "ufvm_broken_ext.py").write_text("raise RuntimeError('broken extension')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(schema, "EXTENSION_MODULES", [*schema.EXTENSION_MODULES, "ufvm_broken_ext"])
    monkeypatch.setattr(schema, "_extensions_loaded", False)
    for _ in range(2):
        with pytest.raises(RuntimeError, match="broken extension"):
            load_case_text(tiny_case())
    sys.modules.pop("ufvm_broken_ext", None)


def test_pvd_times_are_the_steps_times_a_reader_finds(tmp_path):
    """dt = 0.1 s three times adds up to 0.30000000000000004 s; the series says 0.3, and
    pyvista finds that frame by set_active_time_value(0.3); the bubbles' VTP names its units and
    status codes."""
    pv = pytest.importorskip("pyvista")
    text = tiny_case(end=0.3, bubble=True, sections="[output]\nevery_steps = 1\n").replace("dt = 1e-3", "dt = 0.1")
    f = _write(tmp_path, text)
    out = tmp_path / "run"
    assert main(["run", str(f), "--out", str(out), "-q"]) == 0
    for series in ("fields", "bubbles"):
        r = pv.get_reader(str(out / f"{series}.pvd"))
        assert list(r.time_values) == [0.0, 0.1, 0.2, 0.3], r.time_values
        r.set_active_time_value(0.3)
        block = r.read()[0]
        assert float(block.field_data["TimeValue"][0]) == 0.3
    units = [str(u) for u in block.field_data["units"]]
    assert "velocity [m/s]" in units and "diameter [m]" in units
    assert any(u.startswith("status [0 active, 1 left through an outlet, 2 stuck to a wall, 3 lost") for u in units)
    assert block["status"].tolist() == [0]


STUDY = """\
[study]
name = "dt_pair"
case = "tiny.toml"
workers = WORKERS

[[sweep]]
name = "dt"
key = "time.dt"
values = [1e-3, 5e-4]

[[metric]]
name = "energy"
type = "energy_change"
"""


@pytest.mark.parametrize("workers", [1, 2])
def test_run_and_study_leave_the_process_as_they_found_it(tmp_path, workers):
    """ufvm run and ufvm study called from Python (main([...]), ufvm.study.run_study): the
    environment, the SIGTERM handler, numba's thread count and the umask afterwards are those
    before (the study's workers set their own threads in their own processes)."""
    import signal

    import numba

    from ufvm.study import run_study

    _write(tmp_path, tiny_case(end=0.002))
    study = _write(tmp_path, STUDY.replace("WORKERS", str(workers)), "study.toml")

    def snapshot():
        mask = os.umask(0o022)
        os.umask(mask)
        return dict(os.environ), signal.getsignal(signal.SIGTERM), numba.get_num_threads(), mask

    before = snapshot()
    assert main(["run", str(tmp_path / "tiny.toml"), "--out", str(tmp_path / "run"), "-q"]) == 0
    assert snapshot() == before
    assert main(["study", str(study), "--out", str(tmp_path / "res")]) == 0
    assert snapshot() == before
    assert run_study(study, tmp_path / "res2") == 0
    assert snapshot() == before
    rows = (tmp_path / "res" / "runs.csv").read_text().splitlines()
    assert len(rows) == 3 and "energy" in rows[0]


def test_verbose_and_debug_after_the_mesh_actions(tmp_path, capsys):
    assert main(["mesh", "list", "-v"]) == 0
    assert main(["mesh", "list", "--debug"]) == 0
    assert "gaussian_box" in capsys.readouterr().out
    # parsed (not a usage error, 2): the import's own error, a mesh error (4)
    assert main(["mesh", "import", str(tmp_path / "none.msh"), "-v"]) == 4


def test_a_closed_pipe_is_no_traceback():
    """`ufvm mesh list | head -1`: the reader closes the pipe; ufvm exits 141, silently."""
    import subprocess

    p = subprocess.Popen([sys.executable, "-m", "ufvm", "mesh", "list"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, cwd=ROOT)
    p.stdout.close()  # before ufvm writes: its first write meets a closed pipe
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141 and err == "", err


GAUSSIAN_TINY = gaussian_tiny_case()


def test_runs_take_a_shipped_mesh_from_the_cache(tmp_path, monkeypatch):
    """A shipped mesh is built once into the mesh cache and every run reads it from there: no
    gmsh build and no copy of the mesh in each run folder (a vortex-tube run folder held 78 MB)."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("UFVM_MESH_CACHE", str(cache))
    f = _write(tmp_path, GAUSSIAN_TINY, "g.toml")
    assert main(["run", str(f), "--out", str(tmp_path / "a"), "-q"]) == 0
    built = sorted(cache.glob("gaussian_box_tiny_*.msh"))
    assert len(built) == 1 and (cache / (built[0].name + ".ufvm.npz")).is_file()
    stamp = built[0].stat().st_mtime_ns
    assert main(["run", str(f), "--out", str(tmp_path / "b"), "-q"]) == 0
    assert sorted(cache.glob("*.msh")) == built and built[0].stat().st_mtime_ns == stamp  # not rebuilt
    for run in ("a", "b"):
        assert not list((tmp_path / run).glob("*.msh*")), sorted(p.name for p in (tmp_path / run).iterdir())
    import json

    ka, kb = (json.loads((tmp_path / r / "summary.json").read_text())["kinetic_energy"] for r in ("a", "b"))
    assert ka == kb


def test_an_unwritable_cache_falls_back_to_the_run_folder(tmp_path, monkeypatch):
    """A cache that cannot be made (here: below a plain file, which even root cannot write
    into) is not an error: the mesh is built into the run folder."""
    from ufvm.case.loader import load_case_mesh, load_case_text

    (tmp_path / "file").write_text("not a folder")
    monkeypatch.setenv("UFVM_MESH_CACHE", str(tmp_path / "file" / "cache"))
    mesh = load_case_mesh(load_case_text(GAUSSIAN_TINY), tmp_path / "run")
    assert mesh.n_cells == 512 and len(list((tmp_path / "run").glob("gaussian_box_tiny_*.msh"))) == 1


def test_concurrent_runs_build_a_shipped_mesh_once(tmp_path, monkeypatch):
    """Two builders at once (a study's workers starting together): the cache's lock lets one
    build, the other waits and takes its file."""
    import threading

    from ufvm.case import loader

    calls = []

    def slow_build(name, resolution, out):
        calls.append(name)
        time.sleep(0.3)
        Path(out).write_text(f"{name} {resolution}")
        return Path(out)

    monkeypatch.setattr(loader, "build_shipped_mesh", slow_build)
    monkeypatch.setenv("UFVM_MESH_CACHE", str(tmp_path / "cache"))
    got = []
    ts = [threading.Thread(target=lambda: got.append(loader.cached_shipped_mesh("gaussian_box", "tiny")))
          for _ in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(30)
    assert len(got) == 2 and got[0] == got[1] and got[0].read_text() == "gaussian_box tiny"
    assert calls == ["gaussian_box"]
