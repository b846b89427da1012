"""mesh.node_map (ufvm/mesh/node_map.py): the nodes of a .msh moved before it is read."""

from __future__ import annotations

import numpy as np
import pytest

from ufvm.case.loader import load_case_mesh, validate_dict
from ufvm.errors import CaseError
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


def test_a_generated_mesh_has_no_nodes_to_map():
    case = validate_dict({"case": {"name": "b"}, "mesh": {"generator": "box", "params": {"nx": 2, "ny": 2, "nz": 1},
                                                          "node_map": {"type": "sine", "a": 0.1}},
                          "time": {"dt": 1e-3, "end": 1e-3}})
    with pytest.raises(CaseError, match="not of generator 'box'"):
        load_case_mesh(case)
