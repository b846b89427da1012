"""Malformed meshes, tried systematically: every failure of the importer is a MeshError with
a message, never a traceback from deep inside (issue #8)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ufvm.errors import MeshError
from ufvm.mesh import import_msh
from ufvm.mesh.build import build_mesh
from ufvm.mesh.generate import _boundary_from_blocks, box

BASE = box(3, 3, 2, periodic="")
PTS = BASE.points
CONN = BASE.cell_node_idx.reshape(-1, 8)
BND = _boundary_from_blocks(PTS, [("hexahedron", CONN)], (0, 0, 0), (1, 1, 1))

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _try(points, blocks, bnd, periodic=()):
    try:
        m = build_mesh(points, blocks, bnd, periodic=periodic)
    except MeshError as e:
        assert str(e), "a MeshError must say what is wrong"
        return None
    # whatever is accepted must be a valid finite-volume mesh
    assert np.all(m.cell_volume > 0)
    assert m.volume == pytest.approx(m.meta["domain_volume"], rel=1e-9)
    return m


@SETTINGS
@given(cell=st.integers(0, CONN.shape[0] - 1), perm=st.permutations(list(range(8))))
def test_permuted_cell_nodes(cell, perm):
    conn = CONN.copy()
    conn[cell] = conn[cell][list(perm)]
    _try(PTS, [("hexahedron", conn)], BND)


@SETTINGS
@given(node=st.integers(0, PTS.shape[0] - 1), d=st.tuples(*[st.floats(-0.6, 0.6)] * 3))
def test_moved_node(node, d):
    pts = PTS.copy()
    pts[node] += np.array(d)
    _try(pts, [("hexahedron", CONN)], BND)


@SETTINGS
@given(cell=st.integers(0, CONN.shape[0] - 1), slot=st.integers(0, 7), node=st.integers(-3, PTS.shape[0] + 3))
def test_wrong_node_id(cell, slot, node):
    conn = CONN.copy()
    conn[cell, slot] = node
    _try(PTS, [("hexahedron", conn)], BND)


@SETTINGS
@given(drop=st.sampled_from(sorted(BND)), k=st.integers(0, 5), extra=st.booleans())
def test_broken_boundary_groups(drop, k, extra):
    bnd = {n: [a.copy() for a in v] for n, v in BND.items()}
    arr = bnd[drop][0]
    bnd[drop][0] = np.delete(arr, k % arr.shape[0], axis=0)
    if extra:  # the same faces listed in a second group
        bnd["extra"] = [BND["xmin"][0][:1]]
    _try(PTS, [("hexahedron", CONN)], bnd)


@SETTINGS
@given(pair=st.sampled_from([("xmin", "xmax"), ("xmin", "ymax"), ("zmin", "zmax"), ("xmin", "xmin"), ("xmin", "nope")]))
def test_periodic_pairs(pair):
    _try(PTS, [("hexahedron", CONN)], BND, periodic=[pair])


@SETTINGS
@given(data=st.binary(max_size=400))
def test_random_bytes_as_msh(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("m") / "bad.msh"
    p.write_bytes(data)
    with pytest.raises(MeshError):
        import_msh(p)


@SETTINGS
@given(cut=st.integers(10, 2000))
def test_truncated_msh(tmp_path_factory, cut):
    import gmsh

    d = tmp_path_factory.mktemp("t")
    full = d / "full.msh"
    if not full.exists():
        gmsh.initialize(["", "-nt", "1"])
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("b")
        gmsh.model.occ.addBox(0, 0, 0, 1, 1, 1)
        gmsh.model.occ.synchronize()
        for dim, tag in gmsh.model.getEntities(2):
            gmsh.model.addPhysicalGroup(2, [tag], name=f"s{tag}")
        gmsh.model.addPhysicalGroup(3, [1], name="fluid")
        gmsh.option.setNumber("Mesh.MeshSizeMax", 0.5)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(full))
        gmsh.finalize()
    text = full.read_bytes()
    bad = d / "cut.msh"
    bad.write_bytes(text[: min(cut, len(text) - 1)])
    with pytest.raises(MeshError):
        import_msh(bad)
