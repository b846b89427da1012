"""VTU/VTP/PVD output read back with pyvista."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")

from ufvm.io.vtk import PVDWriter, VTKSeries, write_vtp, write_vtu  # noqa: E402
from ufvm.mesh.generate import box  # noqa: E402


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_vtu_round_trip(tmp_path, kind):
    mesh = box(3, 2, 2, hi=(1.0, 0.5, 0.5), periodic="z", kind=kind)
    n = mesh.n_cells
    p = np.arange(n, dtype=float) * 0.5
    u = mesh.cell_centroid * [1.0, 2.0, 3.0]
    path = write_vtu(tmp_path / "f.vtu", mesh, {"pressure": p, "velocity": u,
                                                "flag": np.arange(n) % 2 == 0})
    g = pv.read(path)
    assert g.n_cells == n and g.n_points == mesh.points.shape[0]
    np.testing.assert_array_equal(np.asarray(g.celltypes), mesh.cell_type)
    np.testing.assert_allclose(g.cell_data["pressure"], p)
    np.testing.assert_allclose(g.cell_data["velocity"], u)
    # the cells are the mesh's cells: their centres match the centroids for hex
    if kind == "hex":
        np.testing.assert_allclose(g.cell_centers().points, mesh.cell_centroid, atol=1e-12)
    np.testing.assert_allclose(g.volume, mesh.cell_volume.sum(), rtol=1e-10)
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_vtu_shape_checked(tmp_path):
    mesh = box(2, 2, 1)
    with pytest.raises(ValueError, match="'p'"):
        write_vtu(tmp_path / "x.vtu", mesh, {"p": np.zeros(mesh.n_cells + 1)})


def test_vtp_bubbles(tmp_path):
    x = np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    d = np.array([1e-3, 5e-4])
    ub = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    q = pv.read(write_vtp(tmp_path / "b.vtp", x, {"diameter": d, "velocity": ub}))
    np.testing.assert_allclose(q.points, x)
    np.testing.assert_allclose(q.point_data["diameter"], d)
    np.testing.assert_allclose(q.point_data["velocity"], ub)
    e = pv.read(write_vtp(tmp_path / "e.vtp", np.zeros((0, 3)), {"diameter": np.zeros(0)}))
    assert e.n_points == 0


def test_series_and_pvd(tmp_path):
    mesh = box(2, 2, 1)
    s = VTKSeries(tmp_path, mesh)
    for step, t in ((0, 0.0), (10, 0.1), (20, 0.2)):
        s.write(step, t, {"p": np.full(mesh.n_cells, t)},
                bubbles={"x": np.array([[0.5, 0.5, 0.5]]), "diameter": np.array([1e-3])})
    root = ET.parse(tmp_path / "fields.pvd").getroot()
    ds = root.findall("./Collection/DataSet")
    assert [float(d.get("timestep")) for d in ds] == [0.0, 0.1, 0.2]
    assert ds[1].get("file") == "vtk/fields_00000010.vtu"
    g = pv.read(tmp_path / ds[2].get("file"))
    np.testing.assert_allclose(g.cell_data["p"], 0.2)
    # a restart from t = 0.1 resumes the collections and drops the later entry
    s2 = VTKSeries(tmp_path, mesh)
    s2.truncate_after(0.1)
    s2.write(15, 0.15, {"p": np.zeros(mesh.n_cells)})
    times = [float(d.get("timestep")) for d in
             ET.parse(tmp_path / "fields.pvd").getroot().iter("DataSet")]
    assert times == [0.0, 0.1, 0.15]
    reader = pv.get_reader(str(tmp_path / "bubbles.pvd"))
    assert len(reader.time_values) == 2


def test_pvd_writer_standalone(tmp_path):
    w = PVDWriter(tmp_path / "a.pvd")
    w.add(0.5, tmp_path / "x.vtu", part=1)
    ds = ET.parse(tmp_path / "a.pvd").getroot().find("./Collection/DataSet")
    assert ds.get("part") == "1" and ds.get("file") == "x.vtu"


def test_orientation_fix_leaves_correct_cells_alone():
    from ufvm.io.vtk import _vtk_oriented

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1]], float)
    good = np.array([0, 1, 2, 3, 4, 5, 0, 1, 2, 3])  # a VTK wedge, then a VTK tet
    ptr = np.array([0, 6, 10])
    ctype = np.array([13, 10])
    np.testing.assert_array_equal(_vtk_oriented(good.copy(), ptr, ctype, pts), good)
    bad = np.array([0, 2, 1, 3, 5, 4, 0, 2, 1, 3])
    np.testing.assert_array_equal(_vtk_oriented(bad.copy(), ptr, ctype, pts), good)
