"""The graded Taylor-Green studies (cases/taylor_green/study_graded*.toml, issue 15): the
former run_convergence.py's --kinds gdelaunay,gtet as study files.  Their rows are the
ungraded studies' rows with mesh.node_map = {type = "sine", a = 0.25}, the mapped meshes are
graded (and are the former script's meshes), and the first run gives the committed error."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ufvm.case.loader import load_case_mesh
from ufvm.cli import main
from ufvm.study import sweep

ROOT = Path(__file__).resolve().parents[2]
TG = ROOT / "cases" / "taylor_green"
SINE = {"type": "sine", "a": 0.25}
#: graded study -> the ungraded study whose set-up (time step, end time, physics) it shares
PAIRS = {"study_graded": "study", "study_graded_time": "study_time", "study_graded_moving": "study_moving",
         "study_graded_inviscid": "study_inviscid"}


def _ungraded_name(name: str) -> str:
    return name.replace("gdelaunay", "delaunay").replace("gtet", "tet")


@pytest.mark.parametrize("graded,plain", sorted(PAIRS.items()))
def test_graded_rows_are_the_ungraded_rows_with_the_sine_map(graded, plain):
    g = sweep.load_study(TG / f"{graded}.toml")
    p = sweep.load_study(TG / f"{plain}.toml")
    plain_runs = {r["name"]: r for r in sweep.plan(p)}
    runs = sweep.plan(g)
    assert len(runs) == (8 if graded.endswith("time") else 6)
    for r in runs:
        c, ref = sweep.make_case(g, r), sweep.make_case(p, plain_runs[_ungraded_name(r["name"])])
        assert c["mesh"]["node_map"] == SINE and ref["mesh"]["node_map"] is None
        assert {**c["mesh"], "node_map": None} == ref["mesh"]
        assert r["values"]["param.mesh"] == "graded " + ref_values(plain_runs, r)["param.mesh"]
        for k in ("time", "fluid", "initial", "solver"):
            assert c[k] == ref[k], k
        assert c["monitors"]["cfl_max"] == 3.0


def ref_values(plain_runs, r):
    return plain_runs[_ungraded_name(r["name"])]["values"]


def test_the_graded_rows_build_graded_meshes_the_former_script_built(tmp_path):
    """gtet_12 and gdelaunay_16 of study_graded.toml: the meshes of
    ufvm.flow.verification.tg_graded_tet_mesh(12) / tg_graded_delaunay_mesh(16) bit for bit, and the
    ungraded rows' cells with their nodes moved: cell sizes (the square root of the graded over
    the ungraded cell volume, the map's Jacobian) >= 1.5 times larger at the box's corner than
    at its centre ((1 + a)/(1 - a) = 1.67 at the points x, y = 0 and pi)."""
    from ufvm.flow.verification import tg_graded_delaunay_mesh, tg_graded_tet_mesh

    g = sweep.load_study(TG / "study_graded.toml")
    p = sweep.load_study(TG / "study.toml")
    runs = {r["name"]: r for r in sweep.plan(g)}
    plain = {r["name"]: r for r in sweep.plan(p)}
    for name, ref in (("gtet_12", lambda: tg_graded_tet_mesh(12)), ("gdelaunay_16", lambda: tg_graded_delaunay_mesh(16, tmp_path))):
        m = load_case_mesh(sweep.make_case(g, runs[name]))
        r = ref()
        for k in ("points", "cell_volume", "cell_centroid", "face_owner", "face_neighbour", "face_area"):
            assert np.array_equal(getattr(m, k), getattr(r, k)), (name, k)
        u = load_case_mesh(sweep.make_case(p, plain[_ungraded_name(name)]))
        assert m.n_cells == u.n_cells and np.array_equal(m.cell_type, u.cell_type)
        J = m.cell_volume / u.cell_volume  # the same cells, their nodes moved: the map's Jacobian
        assert np.sqrt(J.max() / J.min()) >= 1.5, name
        xy = u.cell_centroid[:, :2]
        corner = np.hypot(*np.minimum(xy, 2 * np.pi - xy).T) < 0.8
        centre = np.hypot(*(xy - np.pi).T) < 0.8
        assert J[corner].min() > 1.0 > J[centre].max(), name  # larger cells at x, y = 0 than at pi


def test_first_graded_run_gives_the_former_scripts_error(tmp_path, monkeypatch, capsys):
    """The first run of study_graded.toml --quick with the faces scheme (graded Delaunay prisms
    16, 40 steps) gives the former script's error (cell_velocity_faces/verification.json,
    a2d7740: 0.03758247...) to 1e-9."""
    former = json.loads((ROOT / "results" / "taylor_green" / "cell_velocity_faces" / "verification.json").read_text())
    want = next(r for r in former["rows"] if r["kind"] == "gdelaunay" and r["test"] == "space")["errors"][0]
    monkeypatch.chdir(tmp_path)
    rc = main(["study", str(TG / "study_graded.toml"), "--quick", "--max-runs", "1",
               "--set", "case.solver.cell_velocity=faces"])
    out, err = capsys.readouterr()
    assert rc == 10, (out, err)  # one run of two done
    (run,) = json.loads((tmp_path / "results" / "taylor_green_graded_space_quick" / "summary.json").read_text())["runs"]
    assert run["name"] == "gdelaunay_16" and run["steps"] == 40
    assert run["metrics"]["error"] == pytest.approx(want, rel=1e-9)
