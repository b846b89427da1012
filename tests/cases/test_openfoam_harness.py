"""Tests of the OpenFOAM icoFoam reference harness (benchmarks/openfoam/).

The pure-Python parts (field I/O, log parsing, dictionaries, exact solution, meshes)
always run; the tests that call OpenFOAM skip cleanly when it is not installed
(benchmarks/openfoam/install.sh installs it; the ufvm suite never needs it).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.openfoam import icofoam as of

needs_foam = pytest.mark.skipif(not of.available(), reason="OpenFOAM (icoFoam) not installed")


def test_field_roundtrip_vector_and_scalar(tmp_path):
    rng = np.random.default_rng(0)
    u = rng.normal(size=(37, 3))
    p = rng.normal(size=37)
    bnd = '    "cyc_.*" { type cyclic; }\n    frontAndBack { type empty; }\n'
    of.write_field(tmp_path / "U", "U", u, "[0 1 -1 0 0 0 0]", bnd)
    of.write_field(tmp_path / "p", "p", p, "[0 2 -2 0 0 0 0]", bnd)
    np.testing.assert_allclose(of.read_internal_field(tmp_path / "U"), u, rtol=1e-14)
    np.testing.assert_allclose(of.read_internal_field(tmp_path / "p"), p, rtol=1e-14)
    text = (tmp_path / "U").read_text()
    assert "class       volVectorField;" in text and "frontAndBack" in text


def test_read_uniform_and_inline_fields(tmp_path):
    (tmp_path / "a").write_text("FoamFile{}\ninternalField   uniform (1 2 3);\n")
    (tmp_path / "b").write_text("FoamFile{}\ninternalField   uniform 0.5;\n")
    (tmp_path / "c").write_text("FoamFile{}\ninternalField   nonuniform List<scalar> 3(1 2 3);\n"
                                "boundaryField\n{\n    a { type fixedValue; value nonuniform List<scalar> 2\n(\n1\n2\n)\n; }\n}\n")
    np.testing.assert_allclose(of.read_internal_field(tmp_path / "a"), [[1, 2, 3]])
    np.testing.assert_allclose(of.read_internal_field(tmp_path / "b"), [0.5])
    np.testing.assert_allclose(of.read_internal_field(tmp_path / "c"), [1, 2, 3])


LOG = """\
Starting time loop

Courant Number mean: 0.04 max: 0.05
Time = 0.01

smoothSolver:  Solving for Ux, Initial residual = 0.01, Final residual = 1e-11, No Iterations 2
smoothSolver:  Solving for Uy, Initial residual = 0.01, Final residual = 1e-11, No Iterations 2
DICPCG:  Solving for p, Initial residual = 1, Final residual = 9e-09, No Iterations 20
time step continuity errors : sum local = 1e-10, global = 1e-20, cumulative = 1e-20
DICPCG:  Solving for p, Initial residual = 0.1, Final residual = 8e-09, No Iterations 10
ExecutionTime = 0.02 s  ClockTime = 0 s

Time = 0.02

smoothSolver:  Solving for Ux, Initial residual = 0.01, Final residual = 1e-11, No Iterations 3
smoothSolver:  Solving for Uy, Initial residual = 0.01, Final residual = 1e-11, No Iterations 3
DICPCG:  Solving for p, Initial residual = 1, Final residual = 9e-09, No Iterations 16
DICPCG:  Solving for p, Initial residual = 0.1, Final residual = 8e-09, No Iterations 6
ExecutionTime = 0.04 s  ClockTime = 1 s

End
"""


def test_parse_log():
    s = of.parse_log(LOG)
    assert s["log_steps"] == 2
    assert s["p_iterations_per_step"] == pytest.approx(26.0)
    assert s["p_iterations_per_solve"] == pytest.approx(13.0)
    assert s["p_solves_per_step"] == pytest.approx(2.0)
    assert s["U_iterations_per_step"] == pytest.approx(5.0)
    assert s["exec_time_s"] == pytest.approx(0.04)
    assert s["loop_cpu_s"] == pytest.approx(0.04)  # (0.04 - 0.02) * 2 / 1


def test_dictionaries():
    cp = of._createpatchdict("empty", 0.2)
    assert cp.count("type cyclic;") == 4 and "type empty;" in cp
    assert "neighbourPatch cyc_xmax" in cp and "patches (zmin zmax)" in cp
    cpz = of._createpatchdict("cyclic", 0.2)
    assert cpz.count("type cyclic;") == 6 and "separationVector (0 0 0.2)" in cpz
    fs = of._fvsolution(1e-8, "PCG", 1e-10, 2, 0)
    assert "tolerance 1e-08; relTol 0;" in fs and "nCorrectors              2;" in fs
    assert "GAMG" in of._fvsolution(1e-8, "GAMG", 1e-10, 2, 0)
    assert "default CrankNicolson 0.9;" in of._fvschemes("CrankNicolson 0.9")
    assert "n (2 1 1)" in of._decomposepar(2) and "n (2 2 1)" in of._decomposepar(4)


def test_exact_taylor_green_is_divergence_free_and_decays():
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 2 * math.pi, size=(50, 3))
    h = 1e-6
    nu, t = 0.01, 0.5
    u = lambda q: of.tg_velocity(q, t, nu)  # noqa: E731
    ex, ey = np.array([h, 0, 0]), np.array([0, h, 0])
    div = (u(x + ex)[:, 0] - u(x - ex)[:, 0] + u(x + ey)[:, 1] - u(x - ey)[:, 1]) / (2 * h)
    assert np.max(np.abs(div)) < 1e-8
    r = of.tg_velocity(x, t, nu)[:, :2] / of.tg_velocity(x, 0.0, nu)[:, :2]
    np.testing.assert_allclose(r, math.exp(-2 * nu * t), rtol=1e-12)
    assert of.rel_l2(of.tg_velocity(x, 0, nu), of.tg_velocity(x, 0, nu), np.ones(50)) == 0.0


def test_tg_mesh_writes_identical_22_and_41(tmp_path):
    meshio = pytest.importorskip("meshio")
    from benchmarks.openfoam import tg_mesh as tgm

    r = tgm.build(4, "hex", tmp_path / "tg4")
    assert r["cells"] == 16
    head = r["msh22"].read_text().splitlines()[1]
    assert head.startswith("2.2 0")
    a = meshio.read(r["msh22"], file_format="gmsh")
    b = meshio.read(r["msh41"], file_format="gmsh")
    np.testing.assert_allclose(a.points, b.points)
    ca = {c.type: c.data for c in a.cells}
    cb = {c.type: c.data for c in b.cells}
    np.testing.assert_array_equal(ca["hexahedron"], cb["hexahedron"])
    names = set(a.field_data)
    assert {"xmin", "xmax", "ymin", "ymax", "zmin", "zmax", "fluid"} <= names
    assert not of._msh_has_tets(r["msh22"])
    z0, z1 = of._msh_bounds_z(r["msh22"])
    assert z0 == 0.0 and z1 == pytest.approx(2 * math.pi / 4)


@needs_foam
def test_icofoam_taylor_green_small(tmp_path):
    from benchmarks.openfoam import tg_mesh as tgm

    m = tgm.build(8, "hex", tmp_path / "tg8")
    r = of.run_taylor_green(m["msh22"], 0.01, 0.05, 0.01, 1e-8, 1, tmp_path / "case")
    assert r["cells"] == 64 and r["steps"] == 5
    assert r["t_final"] == pytest.approx(0.05)
    assert r["options"]["z_bc"] == "empty"
    assert 0 < r["l2_error_u"] < 0.05
    assert r["p_iterations_per_step"] > 0 and r["wall_s"] > 0
    assert r["time_per_cell_step"] == pytest.approx(r["wall_s"] / (64 * 5))
