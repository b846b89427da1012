"""mesh.node_map (ufvm/mesh/node_map.py): the nodes of a .msh moved before it is read."""

from __future__ import annotations

import numpy as np
import pytest

from ufvm.case.loader import load_case_mesh, validate_dict
from ufvm.errors import CaseError, MeshError
from ufvm.mesh.node_map import make_map


def _case(**mesh):
    return validate_dict({"case": {"name": "m"}, "mesh": {"generator": "rankine", "resolution": "tiny",
                                                          "periodic": ["zmin:zmax"], **mesh},
                          "boundary": {"wall": {"type": "wall"}}, "time": {"dt": 1e-5, "end": 1e-5}})


def test_the_maps():
    x = np.array([[0.0, 0.0, 0.1], [0.5, 0.0, 0.2], [0.0, 1.0, 0.3], [0.6, 0.8, 0.0]])
    y = make_map({"type": "radial", "a": 0.4, "radius": 1.0})(x)
    r0, r1 = np.hypot(x[:, 0], x[:, 1]), np.hypot(y[:, 0], y[:, 1])
    assert np.allclose(r1, r0 + 0.4 * r0 * (r0 - 1.0)) and np.array_equal(y[:, 2], x[:, 2])
    assert np.allclose(r1[2:], 1.0)  # the wall circle stays
    s = make_map({"type": "sine", "a": 0.25})(np.array([[0.0, np.pi, 1.0], [2 * np.pi, 1.0, 2.0]]))
    assert np.allclose(s[:, :2], [[0.0, np.pi], [2 * np.pi, 1.0 + 0.25 * np.sin(1.0)]]) and list(s[:, 2]) == [1.0, 2.0]


def test_graded_rankine_mesh_keeps_the_disc():
    """The radial map of the Rankine mesh: the same cells and disc (the wall circle does not
    move), cells 0.6x the uniform size at the centre."""
    plain = load_case_mesh(_case())
    graded = load_case_mesh(_case(node_map={"type": "radial", "a": 0.4, "radius": 0.04743}))
    assert graded.n_cells == plain.n_cells
    assert graded.cell_volume.sum() == pytest.approx(plain.cell_volume.sum(), rel=1e-12)
    near = np.hypot(*plain.cell_centroid[:, :2].T) < 0.005
    near_g = np.hypot(*graded.cell_centroid[:, :2].T) < 0.005 * 0.6
    assert np.median(graded.cell_volume[near_g]) == pytest.approx(0.36 * np.median(plain.cell_volume[near]), rel=0.15)


@pytest.mark.parametrize("spec,msg", [({"type": "radail", "a": 0.4, "radius": 1.0}, "did you mean 'radial'"),
                                      ({"type": "sine"}, "takes a"),
                                      ({"type": "sine", "a": "big"}, "numbers")])
def test_bad_node_maps_are_refused(spec, msg):
    with pytest.raises(CaseError, match=msg):
        _case(node_map=spec)


def _box_case(nmap=None, **params):
    L = 2 * np.pi
    p = {"nx": 6, "ny": 6, "nz": 1, "lo": [0.0, 0.0, 0.0], "hi": [L, L, L / 6], "periodic": "xyz", "kind": "tet", **params}
    mesh = {"generator": "box", "params": p, **({"node_map": nmap} if nmap else {})}
    return validate_dict({"case": {"name": "b"}, "mesh": mesh, "time": {"dt": 1e-3, "end": 1e-3}})


def test_a_box_is_graded_before_its_cells_are_made():
    """mesh.node_map on generator = "box": the grid's nodes moved before the cells are made,
    the same mesh, bit for bit, as ufvm.flow.verification.tg_graded_tet_mesh (the former
    script's graded tets); node spacing (1 + a)/(1 - a) times larger at pi than at 0."""
    from ufvm.flow.verification import tg_graded_tet_mesh

    m = load_case_mesh(_box_case({"type": "sine", "a": 0.25}))
    ref = tg_graded_tet_mesh(6)
    for k in ("points", "cell_volume", "cell_centroid", "face_owner", "face_neighbour", "face_area"):
        assert np.array_equal(getattr(m, k), getattr(ref, k)), k
    plain = load_case_mesh(_box_case())
    assert m.n_cells == plain.n_cells and not np.array_equal(m.points, plain.points)
    assert m.cell_volume.sum() == pytest.approx(plain.cell_volume.sum(), rel=1e-12)
    dx = np.diff(np.unique(np.round(m.points[:, 0], 12)))
    assert dx.max() / dx.min() > 1.5


def test_a_map_that_moves_the_box_sides_is_refused():
    with pytest.raises(MeshError, match="off the box side"):
        load_case_mesh(_box_case({"type": "radial", "a": 0.3, "radius": 10.0}))


def test_a_node_map_in_the_box_params_is_refused():
    with pytest.raises(CaseError, match="give the node map as mesh.node_map"):
        _box_case(None, node_map={"type": "sine", "a": 0.1})


def test_a_generator_without_a_node_map_refuses_it(monkeypatch):
    """A ufvm.mesh.generate function that takes no node_map refuses mesh.node_map when the case
    is validated (check_mesh_keys) and when the mesh is built (load_case_mesh)."""
    import ufvm.mesh.generate as G
    from ufvm.case.loader import check_mesh_keys

    def plain(nx=2):
        return G.box(nx, nx, 1)

    monkeypatch.setattr(G, "plain", plain, raising=False)
    case = {"mesh": {"generator": "plain", "params": {}, "node_map": {"type": "sine", "a": 0.1}, "periodic": [],
                     "file": None, "resolution": None}, "flow": {"mode": "solve"}, "_source": {"file": "x.toml"}}
    with pytest.raises(CaseError, match="generator 'plain' takes none"):
        check_mesh_keys(case)
    with pytest.raises(CaseError, match="generator 'plain' takes none"):
        load_case_mesh(case)
