"""ufvm.flow.initial: the Taylor-Green vortex carried by a uniform stream (initial.params.U0),
the exact solution of the moving-vortex study (cases/taylor_green/study_moving.toml)."""

import numpy as np
import pytest

from ufvm.flow.initial import taylor_green
from ufvm.flow.verification import tg_advected_exact
from ufvm.study.metrics import reference_velocity

X = np.random.default_rng(3).uniform(-1.0, 8.0, (400, 3))


def test_without_a_stream_the_same_bits():
    for t in (0.0, 0.37):
        u, p = taylor_green(U=1.3, nu=0.05, t=t)(X)
        for U0 in (None, [0.0, 0.0]):
            u2, p2 = taylor_green(U=1.3, nu=0.05, t=t, U0=U0)(X)
            assert np.array_equal(u, u2) and np.array_equal(p, p2)


def test_the_stream_carries_the_vortex():
    """u = U0 + u_TG(x - U0 t, t): bitwise the verification module's advected solution; at t
    the field is the decayed standing vortex shifted by U0 t."""
    for t in (0.0, 0.8, 3.0):
        u, p = taylor_green(nu=0.05, t=t, U0=[1.0, 0.5])(X)
        ue, pe = tg_advected_exact(0.05, (1.0, 0.5, 0.0))(X, t)
        assert np.array_equal(u, ue) and np.array_equal(p, pe)
    shift = np.array([1.0, 0.5, 0.0]) * 0.8
    u, _ = taylor_green(nu=0.05, t=0.8, U0=[1.0, 0.5])(X + shift)
    us, _ = taylor_green(nu=0.05, t=0.8)(X)
    assert np.allclose(u - [1.0, 0.5, 0.0], us, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="U0 is"):
        taylor_green(U0=[1.0, 0.5, 0.0])


def test_the_error_norm_compares_with_the_advected_vortex():
    case = {"initial": {"type": "taylor_green", "params": {"U": 1.0, "nu": 0.05, "U0": [1.0, 0.5]}}}
    f = reference_velocity({"flow": "initial", "params": {}}, case)
    assert np.array_equal(f(X, 2.5), tg_advected_exact(0.05, (1.0, 0.5, 0.0))(X, 2.5)[0])
