"""Face keys of the mesh builder: meshes beyond ~1.66e6 points (where one int64 key of three node
ids would overflow) key their faces by two integers in the same order, so the mesh built either
way is the same, array for array."""

import dataclasses

import numpy as np
import pytest

import ufvm.mesh.build as B
from ufvm.mesh.generate import box


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_two_integer_face_keys_build_the_same_mesh(kind, monkeypatch):
    one = box(5, 4, 3, periodic="z", kind=kind)
    monkeypatch.setattr(B, "ONE_INT_KEY_POINTS", 0)  # every mesh takes the two-integer path
    two = box(5, 4, 3, periodic="z", kind=kind)
    for f in dataclasses.fields(one):
        a, b = getattr(one, f.name), getattr(two, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b), f.name
    k, low = B._face_keys(np.array([[7, 3, 9, 1], [-1, 4, 2, 8]]), 10, pair=True)
    assert k.dtype == B.PAIR_KEY and low.tolist() == [1, -1]
    assert k["hi"].tolist() == [3, 2] and k["lo"].tolist() == [7 * 11 + 9, 4 * 11 + 8]


def test_the_one_integer_key_is_used_where_it_fits():
    assert B.ONE_INT_KEY_POINTS ** 3 < 2 ** 62 and (B.ONE_INT_KEY_POINTS + 3) ** 3 >= 2 ** 62
