"""Initial conditions of the flow solver, by name (``FlowSolver.set_initial(name, **params)``).

Each entry is a factory ``make(**params) -> f`` with ``f(x (n,3)) -> (u (n,3), p (n,) or None)``
(p is the dynamic pressure where the flow gives one; it sets the pressure that the first
fractional step removes, so a good one keeps the first step second-order accurate).

  taylor_green  u = U (cos kx sin ky, -sin kx cos ky, 0) e^{-2 nu k^2 t},
                p = -rho U^2/4 (cos 2kx + cos 2ky) e^{-4 nu k^2 t},  k = 2 pi / L;
                with a uniform stream U0 = [U0x, U0y] (default none): the vortex carried by
                it, u = U0 + u_TG(x - U0 t, t), p = p_TG(x - U0 t, t) (exact on the periodic box)
  gaussian      eq. 16 (stationary Gaussian vortex), p from dp/dr = rho u_theta^2 / r
  lamb_oseen    Gaussian vortex with viscously spreading core (exact NS solution)
  rankine       eqs 24-25
  quiescent     u = 0, p = 0
  poiseuille    plane Poiseuille u_x = G/(2 mu) (y - y0)(y1 - y) between walls y0, y1
"""

from __future__ import annotations

import numpy as np

from ufvm.registry import Registry

INITIAL_CONDITIONS: Registry = Registry("initial condition")


@INITIAL_CONDITIONS.register("taylor_green")
def taylor_green(U=1.0, L=2 * np.pi, nu=0.0, t=0.0, rho=1.0, origin=(0.0, 0.0), U0=None):
    k = 2 * np.pi / L
    # U0: a uniform stream [U0x, U0y] carrying the vortex (None or zero: the standing vortex, the
    # same bits as without the parameter)
    U0 = None if U0 is None or not np.any(U0) else np.asarray(U0, float)
    if U0 is not None and U0.shape != (2,):
        raise ValueError(f"taylor_green: U0 is [U0x, U0y], got {U0.tolist()}")

    def f(x):
        x0, x1 = x[:, 0], x[:, 1]
        if U0 is not None:
            x0, x1 = x0 - U0[0] * t, x1 - U0[1] * t
        X = k * (x0 - origin[0])
        Y = k * (x1 - origin[1])
        e = np.exp(-2 * nu * k * k * t)
        u = np.zeros((x.shape[0], 3))
        u[:, 0] = U * np.cos(X) * np.sin(Y) * e
        u[:, 1] = -U * np.sin(X) * np.cos(Y) * e
        if U0 is not None:
            u[:, 0] += U0[0]
            u[:, 1] += U0[1]
        p = -rho * U * U / 4 * (np.cos(2 * X) + np.cos(2 * Y)) * e * e
        return u, p

    return f


def _vortex(flow, t=0.0, with_pressure=True, pressure=None):
    def f(x):
        u = flow.fields(x, t)[0]
        if not with_pressure:
            return u, None
        if pressure is not None:
            return u, pressure(x)
        r, _ = flow.polar(x)
        rmax = float(r.max()) * 1.001 + 1e-300
        rr = np.linspace(0.0, rmax, 20001)
        ut = flow.u_theta(rr, t)
        integrand = np.zeros_like(rr)
        integrand[1:] = flow.rho_l * ut[1:] ** 2 / rr[1:]
        P = np.concatenate([[0.0], np.cumsum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(rr))])
        return u, np.interp(r, rr, P)

    return f


@INITIAL_CONDITIONS.register("gaussian")
def gaussian(t=0.0, **params):
    from ufvm.analytic.flows import make_flow  # same parameter names as [flow.analytic]

    return _vortex(make_flow("gaussian", params), t)


@INITIAL_CONDITIONS.register("lamb_oseen")
def lamb_oseen(t=0.0, **params):
    from ufvm.analytic.flows import make_flow

    return _vortex(make_flow("lamb_oseen", params), t)


@INITIAL_CONDITIONS.register("rankine")
def rankine(**params):
    from ufvm.analytic.flows import make_flow

    fl = make_flow("rankine", params)
    return _vortex(fl, 0.0, pressure=fl.pressure)


@INITIAL_CONDITIONS.register("quiescent")
def quiescent():
    return lambda x: (np.zeros((x.shape[0], 3)), np.zeros(x.shape[0]))


@INITIAL_CONDITIONS.register("poiseuille")
def poiseuille(G=1.0, mu=1.0, y0=0.0, y1=1.0, axis=0, wall_axis=1):
    def f(x):
        y = x[:, wall_axis]
        u = np.zeros((x.shape[0], 3))
        u[:, axis] = G / (2 * mu) * (y - y0) * (y1 - y)
        return u, np.zeros(x.shape[0])

    return f
