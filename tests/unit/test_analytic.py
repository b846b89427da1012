"""Analytic flows (eqs 16-18, 24-25): velocity, vorticity, Du/Dt and grad p are mutually
consistent (checked by finite differences), and match the printed formulas."""

import numpy as np
import pytest

from ufvm import constants as C
from ufvm.analytic.flows import (ANALYTIC_FLOWS, GaussianVortex, LambOseenVortex, Quiescent,
                                 RankineVortex, SolidBody)
from ufvm.registry import UnknownNameError

FLOWS = [
    GaussianVortex(gamma0=0.04, center=(0.01, -0.02)),
    GaussianVortex(gamma0=0.03, sense=+1.0),
    RankineVortex(center=(0.003, 0.001)),
    SolidBody(omega0=3.0, sense=-1.0),
    LambOseenVortex(gamma0=0.03, t_offset=0.5, mu_l=1e-2),
    Quiescent(),
]


def _pts(n=40, seed=0, scale=0.03):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-scale, scale, (n, 3))
    return x


def _jac(flow, x, t, h=1e-7):
    """du_i/dx_j by central differences, (n, 3, 3)."""
    J = np.zeros((x.shape[0], 3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        J[:, :, j] = (flow.velocity(x + e, t) - flow.velocity(x - e, t)) / (2 * h)
    return J


def test_registry_names():
    assert {"gaussian", "rankine", "solid_body", "quiescent", "lamb_oseen"} <= set(ANALYTIC_FLOWS.names())
    with pytest.raises(UnknownNameError, match="gausian|gaussian"):
        ANALYTIC_FLOWS.get("gausian")


@pytest.mark.parametrize("flow", FLOWS, ids=lambda f: type(f).__name__ + str(f.sense))
def test_vorticity_is_curl(flow):
    x = _pts()
    if isinstance(flow, RankineVortex):  # avoid the vorticity jump at r = r_c
        r, _ = flow.polar(x)
        x = x[np.abs(r - flow.rc) > 1e-4]
    J = _jac(flow, x, 0.1)
    curl = np.stack([J[:, 2, 1] - J[:, 1, 2], J[:, 0, 2] - J[:, 2, 0], J[:, 1, 0] - J[:, 0, 1]], axis=1)
    w = flow.vorticity(x, 0.1)
    scale = np.abs(w).max() + 1e-12
    assert np.abs(curl - w).max() <= 1e-5 * scale + 1e-9


@pytest.mark.parametrize("flow", FLOWS, ids=lambda f: type(f).__name__ + str(f.sense))
def test_material_derivative(flow):
    """Du/Dt = du/dt + (u . grad) u."""
    x = _pts(seed=1)
    t, ht = 0.2, 1e-5
    J = _jac(flow, x, t)
    u = flow.velocity(x, t)
    dudt = (flow.velocity(x, t + ht) - flow.velocity(x, t - ht)) / (2 * ht)
    ref = dudt + np.einsum("nij,nj->ni", J, u)
    D = flow.material_derivative(x, t)
    assert np.abs(D - ref).max() <= 1e-5 * (np.abs(ref).max() + 1e-12) + 1e-9


@pytest.mark.parametrize("flow", FLOWS[:4], ids=lambda f: type(f).__name__ + str(f.sense))
def test_steady_euler_balance(flow):
    """Steady axisymmetric vortices: rho Du/Dt = -grad p (grad p radial, rho u_theta^2/r)."""
    x = _pts(seed=2)
    assert np.allclose(flow.rho_l * flow.material_derivative(x), -flow.pressure_gradient(x), rtol=1e-12, atol=1e-12)


def test_gaussian_profiles_eq16_18():
    f = GaussianVortex(gamma0=0.03)
    r = np.linspace(1e-4, 0.05, 200)
    ut = f.gamma0 / (2 * np.pi * r) * (1 - np.exp(-f.eta1 * (r / f.rc) ** 2))  # eq. 16
    om = f.gamma0 * f.eta1 / (np.pi * f.rc**2) * np.exp(-f.eta1 * (r / f.rc) ** 2)  # eq. 18
    assert np.allclose(f.u_theta(r), ut, rtol=1e-12)
    assert np.allclose(f.omega(r), om, rtol=1e-12)
    # eq. 17: the maximum lies at r ~ r_c with u_c = eta_2 Gamma_0/(2 pi r_c) (Table II eta's)
    rr = np.linspace(0.5, 1.5, 20001) * f.rc
    i = np.argmax(f.u_theta(rr))
    assert abs(rr[i] / f.rc - 1) < 0.01
    assert abs(f.u_theta(rr)[i] / f.u_c - 1) < 0.01
    # regular at the axis: u -> 0, omega -> omega_max
    assert np.all(np.isfinite(f.fields(np.zeros((1, 3)))[0]))
    assert f.omega(np.array([0.0]))[0] == pytest.approx(f.gamma0 * f.eta1 / (np.pi * f.rc**2))


def test_clockwise_sense():
    """The paper's clockwise vortex: at theta = 0 the liquid moves down, vorticity is -z."""
    f = GaussianVortex(gamma0=0.03)
    u, w, D, gp = f.fields(f.point(f.rc, 0.0)[None])
    assert u[0, 1] < 0 and abs(u[0, 0]) < 1e-15 and w[0, 2] < 0
    assert D[0, 0] < 0 and gp[0, 0] > 0  # centripetal, pressure rising outward


def test_rankine_pressure_eq25():
    f = RankineVortex()
    x = _pts(seed=3, scale=3 * f.rc)
    h = 1e-8
    gp = np.zeros_like(x)
    for j in range(2):
        e = np.zeros(3)
        e[j] = h
        gp[:, j] = (f.pressure(x + e) - f.pressure(x - e)) / (2 * h)
    assert np.allclose(gp, f.pressure_gradient(x), rtol=1e-5, atol=1e-6 * np.abs(gp).max())
    ut = f.u_theta(np.array([0.5 * f.rc, f.rc, 2 * f.rc]))  # eq. 24
    g = f.gamma
    assert np.allclose(ut, [g * 0.5 / (2 * np.pi * f.rc), g / (2 * np.pi * f.rc), g / (4 * np.pi * f.rc)])


def test_lamb_oseen_solves_navier_stokes():
    """du_theta/dt = nu (Laplacian u)_theta for the decaying vortex (azimuthal momentum)."""
    f = LambOseenVortex(gamma0=0.03, t_offset=0.3, mu_l=1e-2)
    nu = f.mu_l / f.rho_l
    x = _pts(seed=4, scale=0.02)
    x[:, 2] = 0
    h, t, ht = 1e-5, 0.1, 1e-5
    lap = -4 * f.velocity(x, t)
    for j in range(2):
        e = np.zeros(3)
        e[j] = h
        lap += f.velocity(x + e, t) + f.velocity(x - e, t)
    lap /= h * h
    dudt = (f.velocity(x, t + ht) - f.velocity(x, t - ht)) / (2 * ht)
    assert np.allclose(dudt, nu * lap, rtol=2e-3, atol=2e-3 * np.abs(dudt).max())


def test_constants_cite_table_I():
    assert len(C.TABLE_I) == 14
    for d, g0, st in C.TABLE_I.values():  # St_b = omega_bar d^2/(36 nu) reproduces Table I
        assert C.stokes_number(d, g0) == pytest.approx(st, abs=0.011)


def test_make_flow_from_case_params():
    from ufvm.analytic.flows import make_flow

    f = make_flow("gaussian", {"gamma": 0.04, "r_c": 0.01, "center": [0.1, 0.2, 0.0], "sense": "clockwise"},
                  rho_l=998.0)
    assert isinstance(f, GaussianVortex) and f.gamma0 == 0.04 and f.rc == 0.01 and f.sense == -1.0
    assert f.center == (0.1, 0.2) and f.rho_l == 998.0
    assert make_flow("solid_body", {"omega": 2.0}).omega0 == 2.0
    with pytest.raises(KeyError, match="gama"):
        make_flow("rankine", {"gama": 1.0})
