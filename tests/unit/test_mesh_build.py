"""Connectivity builder: geometry identities on every cell type, and each bad-mesh error."""

import numpy as np
import pytest

from ufvm.errors import MeshError
from ufvm.mesh import native
from ufvm.mesh.build import build_mesh
from ufvm.mesh.generate import _boundary_from_blocks, box

KINDS = ["hex", "prism", "tet"]


def closure(m):
    S = np.zeros((m.n_cells, 3))
    own, nb = m.face_owner, m.face_neighbour
    np.add.at(S, own, m.face_area_vec)
    ni = m.n_internal
    np.add.at(S, nb[:ni], -m.face_area_vec[:ni])
    return S


@pytest.mark.parametrize("kind", KINDS)
def test_box_geometry(kind):
    lo, hi = np.array([-1.0, 0.0, 0.0]), np.array([2.0, 1.5, 0.3])
    m = box(6, 5, 3, lo, hi, periodic="xz", kind=kind, jitter=0.2)
    # closed cells, to round-off
    scale = np.zeros(m.n_cells)
    np.add.at(scale, m.face_owner, m.face_area)
    np.add.at(scale, m.face_neighbour[: m.n_internal], m.face_area[: m.n_internal])
    assert np.all(np.linalg.norm(closure(m), axis=1) <= 1e-13 * scale)
    assert np.all(m.cell_volume > 0)
    assert m.volume == pytest.approx(np.prod(hi - lo), rel=1e-13)
    # exact boundary areas of the remaining patches
    for p, area in (("ymin", 3.0 * 0.3), ("ymax", 3.0 * 0.3)):
        f = m.patch(p)
        assert m.face_area[f].sum() == pytest.approx(area, rel=1e-13)
    assert set(m.patch_names) == {"ymin", "ymax"}
    # periodic faces: the neighbour image lies across the face
    for pair, trans in (("xmin:xmax", [3.0, 0, 0]), ("zmin:zmax", [0, 0, 0.3])):
        info = m.periodic[pair]
        np.testing.assert_allclose(info["translation"], trans, atol=1e-12)
        f = info["faces"]
        d = m.cell_centroid[m.face_neighbour[f]] + m.face_shift[f] - m.cell_centroid[m.face_owner[f]]
        assert np.all(np.einsum("ij,ij->i", d, m.face_normal[f]) > 0)
    # centroid of a linear function: sum V x_c = integral of x = domain volume * centre
    np.testing.assert_allclose((m.cell_volume[:, None] * m.cell_centroid).sum(0) / m.volume, (lo + hi) / 2, atol=1e-12)
    # CSR consistency
    assert m.cell_face_ptr[-1] == m.n_faces + m.n_internal
    assert m.cell_cell_ptr[-1] == 2 * m.n_internal


def test_native_roundtrip(tmp_path):
    m = box(4, 3, 2, periodic="z", kind="prism")
    p = native.save(m, tmp_path / "m.npz")
    m2 = native.load(p)
    for k in ("cell_volume", "face_area_vec", "cell_face_idx", "face_shift"):
        np.testing.assert_array_equal(getattr(m, k), getattr(m2, k))
    assert m2.patch_slices == m.patch_slices
    np.testing.assert_array_equal(m2.periodic["zmin:zmax"]["faces"], m.periodic["zmin:zmax"]["faces"])


def test_native_corrupt(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"not a mesh")
    with pytest.raises(MeshError, match="bad.npz"):
        native.load(p)


def _hex_blocks(nx=3, ny=3, nz=2):
    m = box(nx, ny, nz, periodic="")
    conn = m.cell_node_idx.reshape(-1, 8).copy()
    return m.points.copy(), conn


def test_inverted_cell_named():
    pts, conn = _hex_blocks()
    conn[4] = conn[4][[4, 5, 6, 7, 0, 1, 2, 3]]  # mirror cell 4 (top and bottom swapped)
    bnd = _boundary_from_blocks(pts, [("hexahedron", conn)], (0, 0, 0), (1, 1, 1))
    with pytest.raises(MeshError, match=r"cell 4 .*inverted"):
        build_mesh(pts, [("hexahedron", conn)], bnd)


def test_missing_group_named():
    pts, conn = _hex_blocks()
    bnd = _boundary_from_blocks(pts, [("hexahedron", conn)], (0, 0, 0), (1, 1, 1))
    del bnd["ymax"]
    with pytest.raises(MeshError, match="in no named boundary group"):
        build_mesh(pts, [("hexahedron", conn)], bnd)
    with pytest.raises(MeshError, match="missing boundary group 'ymax'"):
        build_mesh(pts, [("hexahedron", conn)], bnd, periodic=[("ymin", "ymax")])


def test_unpaired_periodic_face():
    pts, conn = _hex_blocks()
    # move one node on the xmax side so one face there no longer matches xmin
    on = np.nonzero((np.abs(pts[:, 0] - 1) < 1e-12) & (np.abs(pts[:, 1] - 1 / 3) < 1e-12) & (pts[:, 2] > 0.4) & (pts[:, 2] < 0.6))[0]
    pts[on, 1] += 0.05
    bnd = _boundary_from_blocks(pts, [("hexahedron", conn)], (0, 0, 0), (1, 1, 1))
    with pytest.raises(MeshError, match="no partner on 'xmax'"):
        build_mesh(pts, [("hexahedron", conn)], bnd, periodic=[("xmin", "xmax")])


def test_non_manifold_face():
    pts, conn = _hex_blocks(2, 1, 1)
    conn = np.vstack([conn, conn[:1]])  # a duplicated cell: its faces are shared by 3+ cells
    bnd = _boundary_from_blocks(pts, [("hexahedron", conn[:2])], (0, 0, 0), (1, 1, 1))
    with pytest.raises(MeshError, match="non-manifold"):
        build_mesh(pts, [("hexahedron", conn)], bnd)


def test_degenerate_cell():
    pts, conn = _hex_blocks(2, 1, 1)
    # collapse cell 0's x-extent to almost nothing by moving the shared nodes at x = 0.5
    x = pts[:, 0]
    pts[np.abs(x - 0.5) < 1e-12, 0] = 1e-12
    bnd = _boundary_from_blocks(pts, [("hexahedron", conn)], (0, 0, 0), (1, 1, 1))
    with pytest.raises(MeshError, match="degenerate"):
        build_mesh(pts, [("hexahedron", conn)], bnd)


@pytest.mark.parametrize("kind", KINDS)
def test_cell_volumes_agree_with_vtk(kind):
    """Our node orderings are VTK's: VTK's own cell volumes are positive and equal ours."""
    pv = pytest.importorskip("pyvista")
    m = box(3, 2, 2, periodic="", kind=kind, jitter=0.2)
    counts = np.diff(m.cell_node_ptr)
    cells = np.insert(m.cell_node_idx, m.cell_node_ptr[:-1], counts)
    grid = pv.UnstructuredGrid(cells, m.cell_type.astype(np.uint8), m.points)
    np.testing.assert_allclose(grid.compute_cell_sizes()["Volume"], m.cell_volume, rtol=1e-10)
