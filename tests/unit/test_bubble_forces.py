"""Forces eqs 4-10: the jitted kernel against a numpy transcription of the printed
equations, limits without NaN, directions in the paper's clockwise vortex."""

import numpy as np
import pytest

from ufvm import constants as C
from ufvm.analytic.flows import GaussianVortex
from ufvm.bubbles.forces import (DRAG, LIFT, BubblePhysics, bubble_rhs, forces_numpy,
                                 response_time)
from ufvm.registry import UnknownNameError


def _kernel(ub, d, rb, ul, wl, dul, gp, phys):
    acc = np.zeros(3)
    F = np.zeros((5, 3))
    bubble_rhs(np.asarray(ub, float), d, rb, np.asarray(ul, float), np.asarray(wl, float),
               np.asarray(dul, float), np.asarray(gp, float), phys.array(), acc, F)
    return acc, F


@pytest.mark.parametrize("drag", DRAG.names())
@pytest.mark.parametrize("lift", LIFT.names())
def test_kernel_matches_printed_equations(drag, lift):
    phys = BubblePhysics(drag=drag, lift=lift, c_l=0.3)
    rng = np.random.default_rng(42)
    for _ in range(20):
        ub, ul, wl, dul, gp = rng.normal(size=(5, 3)) * [[0.3], [0.3], [50], [5], [3000]]
        d = rng.uniform(1e-4, 1.5e-3)
        acc, F = _kernel(ub, d, 1.2, ul, wl, dul, gp, phys)
        acc_ref, F_ref = forces_numpy(ub, d, 1.2, ul, wl, dul, gp, phys)
        assert np.allclose(F, F_ref[0], rtol=1e-10, atol=1e-18)
        assert np.allclose(acc, acc_ref[0], rtol=1e-10)
        # Newton (eq. 2): the five forces add up to rho_b V_b du_b/dt
        vol = np.pi * d**3 / 6
        assert np.allclose(F.sum(axis=0), 1.2 * vol * acc, rtol=1e-9, atol=1e-18)


def test_schiller_naumann_eq7():
    re = np.array([0.1, 1.0, 50.0, 300.0])
    cd = 24 / re * DRAG.get("schiller_naumann").correction(re)
    assert np.allclose(cd, 24 / re * (1 + 0.15 * re**0.687))


def test_sridhar_katz_eq9_and_cap():
    a = np.array([0.05, 0.3, 1.0])
    assert np.allclose(LIFT.get("sridhar_katz").coefficient(a), 0.22 * a**-0.75)
    assert np.allclose(LIFT.get("sridhar_katz").coefficient(a, cl_max=1.0), np.minimum(0.22 * a**-0.75, 1.0))


@pytest.mark.parametrize("slip, w", [(0.0, 30.0), (0.2, 0.0), (0.0, 0.0), (1e-300, 30.0), (0.2, 1e-300)])
def test_lift_limits_finite(slip, w):
    """alpha -> 0 (w -> 0) and slip -> 0: no NaN, force -> 0 (|F_L| ~ |s|^7/4 |w|^1/4)."""
    phys = BubblePhysics()
    acc, F = _kernel([slip, 0, 0], 1e-3, 1.2, [0, 0, 0], [0, 0, w], [0, 0, 0], [0, 0, 0], phys)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(acc))
    assert np.linalg.norm(F[3]) < 1e-12


def test_lift_capped_kernel():
    phys = BubblePhysics(cl_max=0.5)
    s, w, d = 0.3, 5.0, 1e-3  # alpha = 0.0083, C_L (eq 9) = 8.0 > cap
    acc, F = _kernel([s, 0, 0], d, 1.2, [0, 0, 0], [0, 0, w], [0, 0, 0], [0, 0, 0], phys)
    vol = np.pi * d**3 / 6
    assert np.linalg.norm(F[3]) == pytest.approx(0.5 * C.RHO_WATER * vol * s * w, rel=1e-12)


def test_force_directions_at_rest_in_clockwise_vortex():
    """Fig. 1b: for a bubble at rest in the first quadrant of a clockwise vortex the drag
    points along the liquid velocity, lift outward, dynamic pressure + added mass inward,
    net buoyancy (F_G + hydrostatic F_P) upward."""
    f = GaussianVortex(gamma0=0.04)
    th = 0.4
    x = f.point(0.3 * f.rc, th)[None]
    ul, wl, dul, gp = f.fields(x)
    phys = BubblePhysics()
    d = 900e-6
    _, F = forces_numpy(np.zeros((1, 3)), d, 1.2, ul, wl, dul, gp, phys)
    F = F[0]
    er = np.array([np.cos(th), np.sin(th), 0])
    assert np.dot(F[2], ul[0]) > 0 and np.allclose(np.cross(F[2], ul[0]), 0, atol=1e-20)  # drag
    assert np.dot(F[3], er) > 0 and np.allclose(np.cross(F[3], er), 0, atol=1e-20)  # lift outward
    vol = np.pi * d**3 / 6
    hydro = -vol * C.RHO_WATER * np.asarray(phys.g)
    fpd = F[1] - hydro  # dynamic part of eq. 5
    assert np.dot(fpd, er) < 0 and np.dot(F[4], er) < 0
    assert (F[0] + hydro)[1] > 0


def test_response_time():
    phys = BubblePhysics()
    assert response_time(1e-3, 1.2, phys) == pytest.approx((1.2 + 500) * 1e-6 / 18e-3)


def test_unknown_model_name():
    with pytest.raises(UnknownNameError, match="schiller_naumann"):
        BubblePhysics(drag="schiller_neumann").array()
