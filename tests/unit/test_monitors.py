"""Monitors on synthetic data: each failure names step, time, index and location."""

import os
import signal

import numpy as np
import pytest

from ufvm.case.loader import load_case_text
from ufvm.errors import (
    CFLError,
    DivergenceError,
    LostBubbleError,
    NonFiniteError,
    PoissonNotConverged,
    VolumeFractionError,
)
from ufvm.monitors import (
    CFLMonitor,
    LostBubbleMonitor,
    MonitorSet,
    MonitorState,
    NaNMonitor,
    PoissonMonitor,
    ThetaMonitor,
    courant,
    graceful_termination,
)
from ufvm.mesh.generate import box


@pytest.fixture(scope="module")
def mesh():
    return box(4, 4, 1, hi=(1.0, 1.0, 0.25), periodic="z")


def st(mesh, **fields):
    info = fields.pop("info", {})
    return MonitorState(step=7, time=0.07, dt=0.01, mesh=mesh, fields=fields, info=info)


def test_nan_names_cell_and_location(mesh):
    u = np.zeros((mesh.n_cells, 3))
    u[5, 1] = np.nan
    with pytest.raises(NonFiniteError) as e:
        NaNMonitor()(st(mesh, u=u, p=np.zeros(mesh.n_cells)))
    err = e.value
    assert isinstance(err, DivergenceError)
    assert (err.step, err.time, err.index, err.quantity) == (7, 0.07, 5, "u")
    np.testing.assert_allclose(err.location, mesh.cell_centroid[5])
    assert "step 7" in str(err) and "index 5" in str(err) and "'u'" in str(err)
    d = err.as_dict()
    assert d["type"] == "NonFiniteError" and d["index"] == 5


def test_nan_in_bubbles_located_at_bubble(mesh):
    x = np.array([[0.1, 0.2, 0.1], [0.5, 0.5, 0.1]])
    ub = np.array([[0.0, 0, 0], [np.inf, 0, 0]])
    with pytest.raises(NonFiniteError) as e:
        NaNMonitor()(st(mesh, bubble_x=x, bubble_u=ub))
    assert e.value.index == 1
    assert e.value.location == (0.5, 0.5, 0.1)


def test_finite_passes(mesh):
    NaNMonitor()(st(mesh, u=np.ones((mesh.n_cells, 3)), cell=np.arange(mesh.n_cells)))


def test_cfl_from_velocity_and_flux(mesh):
    n = mesh.n_cells
    u = np.zeros((n, 3))
    u[3] = [100.0, 0, 0]
    with pytest.raises(CFLError) as e:
        CFLMonitor(1.0)(st(mesh, u=u))
    assert e.value.index == 3 and e.value.value > 1
    # uniform flux u = (1, 0, 0): phi_f = u . S_f; CFL = dt * |u| / h = 0.01 * 4 = 0.04
    phi = mesh.face_area_vec @ np.array([1.0, 0.0, 0.0])
    c = courant(st(mesh, phi=phi))
    np.testing.assert_allclose(c, 0.04, rtol=1e-12)
    CFLMonitor(0.5)(st(mesh, phi=phi))
    with pytest.raises(CFLError):
        CFLMonitor(0.03)(st(mesh, phi=phi))
    with pytest.raises(CFLError, match="cell 2"):
        CFLMonitor(1.0)(st(mesh, cfl=np.array([0.1, 0.2, 3.0])))


def test_poisson(mesh):
    PoissonMonitor()(st(mesh, info={"poisson": {"converged": True, "residual": 1e-9}}))
    with pytest.raises(PoissonNotConverged, match="200 iterations"):
        PoissonMonitor()(st(mesh, info={"poisson": {"converged": False, "iterations": 200,
                                                     "residual": 1e-3, "tol": 1e-8}}))


def test_theta(mesh):
    th = np.ones(mesh.n_cells)
    th[9] = 0.05
    with pytest.raises(VolumeFractionError) as e:
        ThetaMonitor(0.1)(st(mesh, theta_l=th))
    assert e.value.index == 9
    np.testing.assert_allclose(e.value.location, mesh.cell_centroid[9])


def test_lost_bubble(mesh):
    x = np.array([[0.1, 0.1, 0.1], [2.0, 0.5, 0.1], [3.0, 0.5, 0.1]])
    cell = np.array([0, -1, -1])
    with pytest.raises(LostBubbleError) as e:
        LostBubbleMonitor()(st(mesh, bubble_x=x, bubble_cell=cell))
    assert e.value.index == 1 and e.value.location == (2.0, 0.5, 0.1)
    # bubbles that left through an outlet are inactive, not lost
    LostBubbleMonitor()(st(mesh, bubble_x=x, bubble_cell=cell,
                           bubble_active=np.array([True, False, False])))


def test_cadence(mesh):
    u = np.full((mesh.n_cells, 3), np.nan)
    m = NaNMonitor(every=5)
    m(MonitorState(step=7, time=0.0, mesh=mesh, fields={"u": u}))  # not due
    with pytest.raises(NonFiniteError):
        m(MonitorState(step=10, time=0.0, mesh=mesh, fields={"u": u}))


def test_from_case():
    text = ('[mesh]\ngenerator = "box"\n[time]\ndt = 1e-3\nend = 1.0\n'
            '[bubbles]\nenabled = true\ncoupling = "volumetric"\n')
    case = load_case_text(text, file="c.toml")
    names = [m.name for m in MonitorSet.from_case(case)]
    assert names == ["nan", "cfl", "poisson", "theta_l", "lost_bubble"]
    case = load_case_text(text, file="c.toml", overrides=["monitors.check_nan=false",
                                                          "bubbles.enabled=false"])
    assert [m.name for m in MonitorSet.from_case(case)] == ["cfl", "poisson"]


def test_sigterm_sets_flag_and_restores_handler():
    before = signal.getsignal(signal.SIGTERM)
    with graceful_termination() as stop:
        assert not stop
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop and stop.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) == before


def test_nested_flags_are_separate_and_not_global():
    """Each graceful_termination has its own flag (no module-level list): the inner handler
    takes the signal, the outer flag sees nothing."""
    import ufvm.monitors as M

    assert not hasattr(M, "_ACTIVE_FLAGS") and not hasattr(M, "stop_requested")
    with graceful_termination() as outer:
        with graceful_termination() as inner:
            os.kill(os.getpid(), signal.SIGTERM)
            assert inner
        assert not outer


def test_cadence():
    from ufvm.monitors import Cadence

    c = Cadence(every_steps=3)
    assert [s for s in range(1, 10) if c.due(s, s * 0.1)] == [3, 6, 9]
    c = Cadence(every_time=0.25)
    dt = 0.1
    fired = [round(k * dt, 10) for k in range(1, 13) if c.due(k, k * dt)]
    assert fired == [0.3, 0.5, 0.8, 1.0]  # targets 0.25, 0.5, 0.75, 1.0 (1.25 not reached)
    c = Cadence(every_time=0.1)
    assert [k for k in range(1, 6) if c.due(k, k * 0.1)] == [1, 2, 3, 4, 5]  # round-off
    assert not any(Cadence().due(k, k * 1.0) for k in range(1, 5))
