"""The face-velocity scheme registry (ufvm.flow.face_velocity, appendix A.2-A.4): every
solver.face_interp choice is a registered scheme, "auto" picks by mesh geometry, an unknown
name is refused with the closest one, and each scheme forms u^_N as its formula says."""

import logging
import math

import numpy as np
import pytest

from ufvm.case.schema import get_section
from ufvm.flow.face_velocity import FACE_VELOCITY, resolve_face_interp
from ufvm.flow.solver import FACE_INTERP, FlowSolver, StepState
from ufvm.mesh.generate import box
from ufvm.registry import UnknownNameError

L = 2 * np.pi
SCHEMES = ("compact", "increment", "paper", "relaxed", "consistent", "relaxed2")


@pytest.fixture(autouse=True)
def _quiet():
    logging.disable(logging.INFO)
    yield
    logging.disable(logging.NOTSET)


def periodic_box(N, kind, jitter=0.0):
    return box(N, N, 1, (0, 0, 0), (L, L, L / N), periodic="xyz", kind=kind, jitter=jitter, seed=1)


def test_every_face_interp_choice_is_a_registered_scheme():
    assert set(FACE_VELOCITY) == set(SCHEMES)
    assert set(FACE_INTERP) == {"auto", *SCHEMES}
    # the case key solver.face_interp offers exactly the registered schemes and "auto"
    assert set(get_section("solver").keys["face_interp"].allowed_names()) == {"auto", *SCHEMES}
    for name in SCHEMES:
        sch = FACE_VELOCITY.get(name)
        assert sch.name == name and callable(sch.predict) and "u^_N" in sch.equation


@pytest.mark.parametrize("kind,N,jitter,expected", [
    ("hex", 4, 0.0, "compact"),  # orthogonal, face centroids at the midpoints
    ("prism", 4, 0.0, "increment"),  # split-box prisms: orthogonal, skewed
    ("tet", 3, 0.0, "relaxed"),  # non-orthogonal
    ("hex", 4, 0.15, "relaxed"),  # jittered hex: non-orthogonal
])
def test_auto_choice_by_mesh_kind(kind, N, jitter, expected):
    m = periodic_box(N, kind, jitter)
    s = FlowSolver(m, 1.0, 0.01, {})
    assert s.face_interp == expected
    assert resolve_face_interp("auto", s.geom, "a8") == expected
    # the fitted cell velocity carries the face velocity: the consistent increment on any mesh
    assert resolve_face_interp("auto", s.geom, "faces") == "consistent"
    assert FlowSolver(m, 1.0, 0.01, {}, cell_velocity="faces").face_interp == "consistent"
    # a registered name is kept as given
    assert FlowSolver(m, 1.0, 0.01, {}, face_interp="paper").face_interp == "paper"


def test_unknown_name_is_refused_with_the_closest_scheme():
    g = FlowSolver(periodic_box(4, "hex"), 1.0, 0.01, {}).geom
    with pytest.raises(ValueError, match=r"face_interp.*'compac'.*did you mean 'compact'"):
        resolve_face_interp("compac", g, "a8")
    with pytest.raises(ValueError, match=r"face_interp.*did you mean 'relaxed'"):
        FlowSolver(periodic_box(4, "hex"), 1.0, 0.01, {}, face_interp="relax")
    with pytest.raises(UnknownNameError, match="did you mean 'increment'"):
        FACE_VELOCITY.get("increments")
    with pytest.raises(ValueError, match="face_interp 'consistent' needs cell_velocity 'faces'"):
        resolve_face_interp("consistent", g, "a8")


@pytest.mark.parametrize("kind,N", [("prism", 4), ("tet", 3)])
@pytest.mark.parametrize("name", SCHEMES)
@pytest.mark.parametrize("skew", [False, True])
def test_uniform_flow_is_kept_exactly(kind, N, name, skew):
    """A uniform stream is an exact discrete solution of every scheme: after steps, the cell
    velocity is U0 and every face velocity U0.N (to round-off)."""
    m = periodic_box(N, kind)
    U0 = np.array([0.7, -0.3, 0.2])
    cv = "faces" if name == "consistent" else "a8"
    s = FlowSolver(m, 1.0, 0.05, {}, face_interp=name, cell_velocity=cv, skew=skew)
    s.set_initial(lambda x: (np.broadcast_to(U0, x.shape).copy(), None))
    for _ in range(3):
        s.step(0.1)
    assert np.abs(s.u - U0).max() < 1e-12
    assert np.abs(s.uN - s.geom.normal @ U0).max() < 1e-12


def _state(s, dt, ustar):
    """The StepState of a step on a periodic box with rho = 1 (no boundary faces)."""
    n, F = s.geom.n, s.geom.F
    one, nb = np.ones(n), np.zeros((0, 3))
    Gu = s.geom.grad(s.u, nb)
    return StepState(dt, 0.0, one, one, one, one, np.ones(F), np.ones(F), nb, nb, nb, Gu=Gu, ustar=ustar, uhat=ustar)


@pytest.mark.parametrize("name", ["compact", "increment", "paper", "relaxed"])
def test_each_scheme_keeps_or_drops_the_face_memory_as_its_formula_says(name):
    """With no pressure (g_N = 0, grad p = 0), a face memory r = u_N - mean(u).N and a uniform
    predictor increment c: increment keeps the memory (u_N + c.N), compact and paper drop it
    (mean(u*).N), relaxed damps it by e^{-dt/tau}."""
    s = FlowSolver(periodic_box(4, "prism"), 1.0, 0.01, {}, face_interp=name, face_tau=0.3 if name == "relaxed" else None)
    rng = np.random.default_rng(3)
    x = s.mesh.cell_centroid
    s.u = np.stack([np.sin(x[:, 1]), np.cos(x[:, 0]), 0 * x[:, 0]], 1)
    r = 0.1 * rng.standard_normal(s.geom.F)
    s.uN = s.geom.face_normal(s.u, np.zeros((0, 3))) + r
    c = np.array([0.2, -0.1, 0.05])
    ustar = s.u + c
    dt = 0.1
    uhN = FACE_VELOCITY.get(name).predict(s, _state(s, dt, ustar))
    mean_star = s.geom.face_normal(ustar, np.zeros((0, 3)))
    expected = {
        "increment": s.uN + s.geom.normal @ c,
        "compact": mean_star,
        "paper": mean_star,
        "relaxed": mean_star + math.exp(-dt / 0.3) * r,
    }[name]
    assert np.abs(uhN - expected).max() < 1e-13
    assert np.abs(uhN - mean_star).max() > 1e-3 if name in ("increment", "relaxed") else True
