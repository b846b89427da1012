"""``ufvm study`` with runs over MPI ranks (``[study] ranks = 2``, issue 19): the same metrics as
the serial study (within 1e-8 relative: an error norm against the exact solution differences two
states that agree to ~1e-14), resume of finished runs, and a clear refusal of the metric kinds
that sample a run while it goes."""

import json
import textwrap
from pathlib import Path

import pytest

from ufvm.cli import main
from ufvm.parallel import mpiexec

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(mpiexec() is None, reason="MPI not installed (pip install -e .[mpi]: mpi4py and "
                                                          "the mpich wheel)")

STUDY = textwrap.dedent("""
    [study]
    name = "tg_mpi"
    case = "{case}"
    exact_steps = true

    [base]
    time.end = 0.05

    [[sweep]]
    name = "n"
    keys = ["mesh.params.nx", "mesh.params.ny", "time.dt"]
    values = [[8, 8, 0.0125], [16, 16, 0.00625]]
    labels = ["n8", "n16"]

    [[metric]]
    name = "error"
    type = "error_norm"

    [[metric]]
    name = "h"
    type = "spacing"

    [[chart]]
    x = "h"
    y = ["error"]
    log = true
    orders = true
""")


def _study(tmp_path, ranks):
    f = tmp_path / f"s{ranks}.toml"
    f.write_text(STUDY.format(case=ROOT / "cases" / "taylor_green" / "case.toml"))
    out = tmp_path / f"out{ranks}"
    rc = main(["study", str(f), "--set", f"study.ranks={ranks}", "--set", f"study.out={out}",
               "--set", f"study.runs={tmp_path / f'runs{ranks}'}"])
    return rc, out


def test_a_study_over_two_ranks_measures_what_the_serial_study_measures(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc1, out1 = _study(tmp_path, 1)
    rc2, out2 = _study(tmp_path, 2)
    assert rc1 == 0 and rc2 == 0
    runs1 = {r["name"]: r for r in (json.loads(f.read_text()) for f in (tmp_path / "runs1").glob("*/done.json"))}
    runs2 = {r["name"]: r for r in (json.loads(f.read_text()) for f in (tmp_path / "runs2").glob("*/done.json"))}
    assert set(runs1) == set(runs2) == {"n8", "n16"}
    for name in runs1:
        a, b = runs1[name], runs2[name]
        assert b["ranks"] == 2 and b["cells"] == a["cells"] and b["steps"] == a["steps"]
        assert abs(a["metrics"]["error"] - b["metrics"]["error"]) <= 1e-8 * a["metrics"]["error"], name
        assert a["metrics"]["h"] == b["metrics"]["h"]
    # a second call finds every run done (done.json written by rank 0): nothing is rerun
    before = {n: (tmp_path / "runs2" / n / "done.json").stat().st_mtime_ns for n in runs2}
    rc, _ = _study(tmp_path, 2)
    assert rc == 0 and before == {n: (tmp_path / "runs2" / n / "done.json").stat().st_mtime_ns for n in runs2}


def test_a_sampling_metric_over_mpi_ranks_is_refused_naming_it(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc = main(["study", str(ROOT / "cases" / "gaussian_vortex" / "study.toml"), "--quick", "--set", "study.ranks=2"])
    err = capsys.readouterr().err
    assert rc == 3 and "settling" in err and "not measured over MPI ranks" in err, err
