"""The package stands on its own (issue #15): what a non-editable ``pip install .`` puts in
site-packages runs from a folder outside the checkout.

The build is setuptools' ``build_py`` on a copy of pyproject.toml, README.md and ufvm/ (the
step of ``pip install .`` that decides which files the wheel holds: the packages found and
their package-data), run without a network or the ``wheel`` package, so the test costs
seconds.  The copy's ``ufvm`` is then put first on PYTHONPATH of a fresh interpreter whose
working folder, home and mesh cache are temporary folders: nothing of the checkout (cases/,
meshes/, benchmarks/) can be found from there.

The fast tests check the file list, ``ufvm mesh list``, ``ufvm check`` on a shipped mesh (built
with gmsh into the user's cache, not the checkout's), the case reference and its example case
(``python -m ufvm.case.schema --markdown``: a user without the checkout has no cases/) and
``ufvm bench`` (exit 7: it needs a source checkout).  The slow one runs ``ufvm run`` on a shipped mesh and ``ufvm study`` on a
two-run study, which compile the numba kernels afresh for the copied package (about a minute).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from _cases import gaussian_tiny_case

ROOT = Path(__file__).resolve().parents[2]
CACHE_SUFFIXES = (".pyc", ".nbi", ".nbc")

#: a case a user writes for a shipped mesh: the Gaussian-vortex box of Table II at its
#: "tiny" resolution (16 x 16 x 2 hexahedra), a weak vortex, 2 steps of 0.1 s, one bubble;
#: no [case].name, so it is named after its file
USER_CASE = gaussian_tiny_case(output="every_steps = 1", sections="""
    [bubbles]
    enabled = true
    coupling = "one-way"
    [[bubbles.inject]]
    position = [0.01145, 0.0, 0.00229]
    diameter = 500e-6
    """)

USER_STUDY = textwrap.dedent(
    """\
    [study]
    name = "dt_sweep"
    case = "mycase.toml"
    workers = 1

    [[sweep]]
    name = "dt"
    key = "time.dt"
    values = [0.1, 0.05]

    [[metric]]
    name = "energy"
    type = "energy_change"
    """
)


def _package_files(root: Path) -> set[str]:
    """The files of ufvm/ that the checkout holds (git's list where there is one, so that a
    colleague's untracked work in progress does not count), without compiled caches."""
    try:
        out = subprocess.run(["git", "ls-files", "ufvm"], cwd=root, capture_output=True, text=True,
                             timeout=60, check=True).stdout.split()
        files = {f for f in out if (root / f).is_file()}
    except (OSError, subprocess.SubprocessError):
        files = set()
    if not files:
        files = {p.relative_to(root).as_posix() for p in (root / "ufvm").rglob("*") if p.is_file()}
    return {f for f in files if "__pycache__" not in f and not f.endswith(CACHE_SUFFIXES)}


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """The package as ``pip install .`` would lay it out (the build_py tree of a copy)."""
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for f in _package_files(ROOT):
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, src / f)
    lib = tmp / "lib"
    r = subprocess.run([sys.executable, "-c", "import setuptools; setuptools.setup()", "-q", "build_py",
                        "--build-lib", str(lib)], cwd=src, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return lib


def _user_env(tmp: Path, lib: Path) -> dict:
    """A user's environment: the built package first on the path, a home of their own, no
    mesh-cache setting, one thread."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "UFVM_MESH_CACHE", "XDG_CACHE_HOME", "NUMBA_CACHE_DIR", "UFVM_QUIET")}
    home = tmp / "home"
    home.mkdir(exist_ok=True)
    env.update(PYTHONPATH=str(lib), HOME=str(home), NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1")
    return env


def _ufvm(args, cwd: Path, env: dict, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ufvm", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_the_build_holds_every_file_of_the_package(built):
    """Every file of ufvm/ (modules, the mesh library, the paper's tables, the README of the
    library) is in what the install copies; a data file left out of package-data fails."""
    shipped = {p.relative_to(built).as_posix() for p in built.rglob("*") if p.is_file()}
    missing = sorted(_package_files(ROOT) - shipped)
    assert not missing, f"pip install . would leave out {missing} (pyproject.toml package-data)"
    assert {"ufvm/data/paper_tables.json", "ufvm/mesh/library/rankine.py",
            "ufvm/mesh/library/_gmsh_util.py"} <= shipped


def test_the_installed_package_works_outside_the_checkout(built, tmp_path):
    where = tmp_path / "elsewhere"
    where.mkdir()
    env = _user_env(tmp_path, built)
    r = subprocess.run([sys.executable, "-c", "import ufvm, ufvm.data; print(ufvm.__file__); "
                        "print(sorted(ufvm.data.load_paper_tables()))"],
                       cwd=where, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.splitlines()[0]).resolve().is_relative_to(built.resolve()), r.stdout
    assert "citation" in r.stdout
    # the shipped meshes come with the package
    r = _ufvm(["mesh", "list"], where, env)
    names = [ln.split()[0] for ln in r.stdout.splitlines() if ln.strip()]
    assert r.returncode == 0 and {"gaussian_box", "rankine", "vortex_tube"} <= set(names), r.stdout + r.stderr
    # a user's case on a shipped mesh: built with gmsh into the user's cache (~/.cache/ufvm/meshes)
    (where / "mycase.toml").write_text(USER_CASE)
    r = _ufvm(["check", "mycase.toml"], where, env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "case 'mycase' is valid" in r.stdout and "512 cells" in r.stdout, r.stdout
    cached = list((tmp_path / "home" / ".cache" / "ufvm" / "meshes").glob("gaussian_box_tiny_*.msh"))
    assert len(cached) == 1, "the shipped mesh was not built into the user's cache"
    assert not (built / "meshes").exists() and not (where / "meshes").exists()
    # the case reference comes with the package (ufvm run --help says how), and its example validates
    r = subprocess.run([sys.executable, "-m", "ufvm.case.schema", "--markdown"], cwd=where, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("# Case-file reference"), r.stderr
    (where / "example.toml").write_text(r.stdout.split("```toml\n", 1)[1].split("```", 1)[0])
    r = _ufvm(["check", "example.toml", "--no-mesh"], where, env)
    assert r.returncode == 0 and "is valid" in r.stdout, r.stdout + r.stderr
    assert "python -m ufvm.case.schema --markdown" in " ".join(_ufvm(["run", "--help"], where, env).stdout.split())
    # the benchmarks are not part of the package: a one-line refusal, exit 7
    r = _ufvm(["bench"], where, env)
    assert r.returncode == 7 and "source checkout" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.slow
def test_the_installed_package_runs_a_case_and_a_study(built, tmp_path):
    where = tmp_path / "elsewhere"
    where.mkdir()
    env = _user_env(tmp_path, built)
    env["UFVM_MESH_CACHE"] = str(tmp_path / "meshcache")
    (where / "mycase.toml").write_text(USER_CASE)
    r = _ufvm(["run", "mycase.toml", "-q"], where, env, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    run = where / "runs" / "mycase"
    s = json.loads((run / "summary.json").read_text())
    assert s["status"] == "ok" and s["steps"] == 2 and s["case_name"] == "mycase"
    pvd = (run / "fields.pvd").read_text()
    assert 'timestep="0.2"' in pvd and (run / "bubbles.pvd").is_file()
    assert (run / "ufvm.log").read_text().splitlines()[-1].split("ufvm.cli: ", 1)[1].startswith(
        "ufvm run ended: status ok, exit code 0, 2 steps")
    (where / "study.toml").write_text(USER_STUDY)
    r = _ufvm(["study", "study.toml", "--out", "results"], where, env, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = (where / "results" / "runs.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].split(",")[0] == "run" and "energy" in rows[0], rows
    steps = sorted(int(row.split(",")[rows[0].split(",").index("steps")]) for row in rows[1:])
    assert steps == [2, 4], rows
