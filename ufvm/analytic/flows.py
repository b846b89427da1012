"""Analytic planar flows for bubble verification (section III): the stationary Gaussian
vortex (eqs 16-18), the Rankine vortex (eqs 24-25), solid-body rotation, quiescent liquid
and the viscously decaying Lamb-Oseen vortex.

Each flow gives, at points ``x`` (n, 3) and time ``t``, the four liquid quantities a bubble
needs: velocity u, vorticity curl u, material derivative Du/Dt and the *dynamic* pressure
gradient grad p (hydrostatics removed; see docs/decisions.md "Pressure").

All vortices are axisymmetric about a line parallel to z through ``center``; ``sense`` is
+1 for counter-clockwise and -1 for clockwise rotation seen from +z (the paper's vortices are
clockwise).  Writing f(r) = u_theta(r)/r (regular at r = 0):
    u      = sense * f(r) * (-dy, dx, 0)
    curl u = sense * omega(r) * e_z
    Du/Dt  = du/dt - f(r)^2 (dx, dy, 0)          (centripetal, plus du/dt if unsteady)
    grad p = rho_l f(r)^2 (dx, dy, 0)            (dp/dr = rho u_theta^2 / r, section III.A)

For numba, a flow is a small integer id plus a float64 parameter array (``flow_id``,
``params``); :func:`eval_flow_point` is the jitted evaluator that the bubble kernels call.
Parameter layout: [xc, yc, sense, strength, r_c, eta_1, rho_l, nu, t_offset]
(strength = Gamma for the vortices, Omega [1/s] for solid-body rotation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ufvm import constants as C
from ufvm.registry import Registry

ANALYTIC_FLOWS: Registry[type] = Registry("analytic flow")

QUIESCENT, GAUSSIAN, RANKINE, SOLID_BODY, LAMB_OSEEN = 0, 1, 2, 3, 4
N_PARAMS = 9


# ------------------------------------------------------------------------- numba kernels
@nb.njit(cache=True, inline="always")
def _f_omega_dfdt(fid, p, r2, t):
    """Return (f = u_theta/r, omega, d f/dt) at squared radius r2 for flow ``fid``."""
    gam = p[3]
    rc = p[4]
    eta = p[5]
    if fid == GAUSSIAN or fid == LAMB_OSEEN:
        rc2 = rc * rc
        dfdt = 0.0
        if fid == LAMB_OSEEN:
            # Lamb-Oseen: r_c(t)^2 = r_c0^2 + 4 eta_1 nu t keeps eq. 16's shape while the
            # core spreads viscously (exact solution of the unsteady Stokes/NS equations).
            rc2 = rc2 + 4.0 * eta * p[7] * (t + p[8])
        a = eta / rc2  # eq. 16: exponent eta_1 (r/r_c)^2 = a r^2
        ar2 = a * r2
        e = math.exp(-ar2)
        if ar2 < 1e-6:  # series of (1 - e^{-x})/x, avoids 0/0 at the axis
            g = a * (1.0 - 0.5 * ar2 + ar2 * ar2 / 6.0)
        else:
            g = -math.expm1(-ar2) / r2
        f = gam / (2.0 * math.pi) * g  # eq. 16 divided by r
        omega = gam * a / math.pi * e  # eq. 18
        if fid == LAMB_OSEEN:
            dadt = -4.0 * p[7] * a * a
            dfdt = gam / (2.0 * math.pi) * e * dadt
        return f, omega, dfdt
    elif fid == RANKINE:
        rc2 = rc * rc
        if r2 <= rc2:  # eq. 24, forced-vortex core
            f = gam / (2.0 * math.pi * rc2)
            return f, 2.0 * f, 0.0
        return gam / (2.0 * math.pi * r2), 0.0, 0.0  # eq. 24, free vortex
    elif fid == SOLID_BODY:
        return gam, 2.0 * gam, 0.0
    return 0.0, 0.0, 0.0


@nb.njit(cache=True)
def eval_flow_point(fid, p, x0, x1, t, out):
    """Fill out[0:3]=u, out[3:6]=curl u, out[6:9]=Du/Dt, out[9:12]=grad p at (x0, x1)."""
    dx = x0 - p[0]
    dy = x1 - p[1]
    s = p[2]
    r2 = dx * dx + dy * dy
    f, om, dfdt = _f_omega_dfdt(fid, p, r2, t)
    out[0] = -s * f * dy
    out[1] = s * f * dx
    out[2] = 0.0
    out[3] = 0.0
    out[4] = 0.0
    out[5] = s * om
    f2 = f * f
    out[6] = -s * dfdt * dy - f2 * dx
    out[7] = s * dfdt * dx - f2 * dy
    out[8] = 0.0
    rho = p[6]
    out[9] = rho * f2 * dx
    out[10] = rho * f2 * dy
    out[11] = 0.0


@nb.njit(cache=True)
def eval_flow(fid, p, x, t, out):
    """Vectorised :func:`eval_flow_point`: x (n, 3) -> out (n, 12)."""
    for i in range(x.shape[0]):
        eval_flow_point(fid, p, x[i, 0], x[i, 1], t, out[i])


# ------------------------------------------------------------------------ python objects
@dataclass
class AnalyticFlow:
    """Base class: an axisymmetric planar flow about ``center`` with rotation ``sense``."""

    center: tuple[float, float] = (0.0, 0.0)
    sense: float = -1.0  # -1 clockwise (the paper's vortices), +1 counter-clockwise
    rho_l: float = C.RHO_WATER
    mu_l: float = C.MU_WATER
    flow_id: int = field(default=QUIESCENT, init=False)

    # parameters specific to the flow: (strength, r_c, eta_1, t_offset)
    def _specific(self) -> tuple[float, float, float, float]:
        return 0.0, 1.0, 1.0, 0.0

    @property
    def params(self) -> np.ndarray:
        s, rc, eta, t0 = self._specific()
        return np.array(
            [self.center[0], self.center[1], float(np.sign(self.sense) or 1.0), s, rc, eta,
             self.rho_l, self.mu_l / self.rho_l, t0], dtype=np.float64)

    def fields(self, x: np.ndarray, t: float = 0.0):
        """(u, curl u, Du/Dt, grad p), each (n, 3), at points x (n, 3)."""
        x = np.ascontiguousarray(np.atleast_2d(x), dtype=np.float64)
        out = np.empty((x.shape[0], 12))
        eval_flow(self.flow_id, self.params, x, float(t), out)
        return out[:, 0:3], out[:, 3:6], out[:, 6:9], out[:, 9:12]

    __call__ = fields  # a flow is a ``fields_at(x, t)`` callback for the integrator

    def velocity(self, x, t=0.0):
        return self.fields(x, t)[0]

    def vorticity(self, x, t=0.0):
        return self.fields(x, t)[1]

    def material_derivative(self, x, t=0.0):
        return self.fields(x, t)[2]

    def pressure_gradient(self, x, t=0.0):
        return self.fields(x, t)[3]

    # radial profiles (magnitudes, independent of sense) used by the settling theory
    def u_theta(self, r, t: float = 0.0):
        r = np.asarray(r, dtype=np.float64)
        pts = np.zeros((r.size, 3))
        pts[:, 0] = self.center[0] + r.ravel()
        pts[:, 1] = self.center[1]
        u = self.fields(pts, t)[0]
        return np.abs(u[:, 1]).reshape(r.shape)

    def omega(self, r, t: float = 0.0):
        r = np.asarray(r, dtype=np.float64)
        pts = np.zeros((r.size, 3))
        pts[:, 0] = self.center[0] + r.ravel()
        pts[:, 1] = self.center[1]
        w = self.fields(pts, t)[1]
        return np.abs(w[:, 2]).reshape(r.shape)

    def polar(self, x):
        """(r, theta) of points relative to the center, theta from +x, counter-clockwise."""
        x = np.atleast_2d(x)
        dx = x[:, 0] - self.center[0]
        dy = x[:, 1] - self.center[1]
        return np.hypot(dx, dy), np.arctan2(dy, dx)

    def point(self, r, theta, z=0.0):
        """Cartesian point at polar (r, theta) about the center."""
        return np.array([self.center[0] + r * np.cos(theta), self.center[1] + r * np.sin(theta), z])


@ANALYTIC_FLOWS.register("quiescent")
@dataclass
class Quiescent(AnalyticFlow):
    """Liquid at rest (hydrostatics only): used for terminal rise and stability tests."""

    def __post_init__(self):
        self.flow_id = QUIESCENT


@ANALYTIC_FLOWS.register("gaussian")
@dataclass
class GaussianVortex(AnalyticFlow):
    """Stationary Gaussian vortex, eqs 16-18 (Table II parameters by default)."""

    gamma0: float = 0.03
    rc: float = C.GAUSS_RC
    eta1: float = C.GAUSS_ETA1

    def __post_init__(self):
        self.flow_id = GAUSSIAN

    def _specific(self):
        return self.gamma0, self.rc, self.eta1, 0.0

    @property
    def u_c(self) -> float:
        """Peak velocity, eq. 17 with eta_2 from Table II (u_c = eta_2 Gamma_0/(2 pi r_c))."""
        return C.GAUSS_ETA2 * self.gamma0 / (2.0 * np.pi * self.rc)


@ANALYTIC_FLOWS.register("lamb_oseen")
@dataclass
class LambOseenVortex(AnalyticFlow):
    """Gaussian vortex decaying viscously: r_c(t)^2 = r_c^2 + 4 eta_1 nu (t + t_offset)."""

    gamma0: float = 0.03
    rc: float = C.GAUSS_RC
    eta1: float = C.GAUSS_ETA1
    t_offset: float = 0.0

    def __post_init__(self):
        self.flow_id = LAMB_OSEEN

    def _specific(self):
        return self.gamma0, self.rc, self.eta1, self.t_offset


@ANALYTIC_FLOWS.register("rankine")
@dataclass
class RankineVortex(AnalyticFlow):
    """Rankine vortex, eqs 24-25 (Table III parameters by default)."""

    gamma: float = C.RANKINE_GAMMA
    rc: float = C.RANKINE_RC

    def __post_init__(self):
        self.flow_id = RANKINE

    def _specific(self):
        return self.gamma, self.rc, 1.0, 0.0

    def pressure(self, x, p_inf: float = 0.0):
        """Eq. 25 (dynamic pressure relative to p_inf)."""
        r, _ = self.polar(x)
        g2 = self.gamma**2
        rc = self.rc
        inner = p_inf - self.rho_l * g2 / (4 * np.pi**2 * rc**2) + self.rho_l * g2 * r**2 / (8 * np.pi**2 * rc**4)
        outer = p_inf - self.rho_l * g2 / (8 * np.pi**2 * np.maximum(r, 1e-300) ** 2)
        return np.where(r <= rc, inner, outer)


@ANALYTIC_FLOWS.register("solid_body")
@dataclass
class SolidBody(AnalyticFlow):
    """Solid-body rotation u_theta = Omega r (forced vortex, Van Nierop et al.)."""

    omega0: float = 1.0  # angular velocity Omega [1/s]; vorticity 2 Omega

    def __post_init__(self):
        self.flow_id = SOLID_BODY

    def _specific(self):
        return self.omega0, 1.0, 1.0, 0.0


# ------------------------------------------------------------------ from a case file
_ALIASES = {
    "gamma": "gamma0", "gamma_0": "gamma0", "Gamma": "gamma0", "Gamma_0": "gamma0",
    "r_c": "rc", "eta_1": "eta1", "omega": "omega0", "Omega": "omega0", "rho": "rho_l", "mu": "mu_l",
}


def make_flow(name: str, params: dict | None = None, **defaults) -> AnalyticFlow:
    """Analytic flow ``name`` (ANALYTIC_FLOWS) from case-file parameters.

    Accepted spellings: gamma/gamma0/Gamma_0, r_c/rc, eta_1/eta1, omega/omega0 (solid body),
    center [x, y] (or [x, y, z]), sense = -1/+1 or "clockwise"/"counter-clockwise",
    rho_l/rho, mu_l/mu, t_offset (lamb_oseen).  ``defaults`` (e.g. rho_l, mu_l from [fluid])
    apply unless params override them.  An unknown parameter is an error naming it."""
    import dataclasses
    import difflib

    cls = ANALYTIC_FLOWS.get(name)
    allowed = {f.name for f in dataclasses.fields(cls) if f.init}
    kw = {k: v for k, v in defaults.items() if k in allowed}
    for k, v in (params or {}).items():
        key = k if k in allowed else _ALIASES.get(k, k)
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed) + sorted(_ALIASES), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise KeyError(f"analytic flow {name!r} has no parameter {k!r}{hint} (known: {', '.join(sorted(allowed))})")
        if key == "sense" and isinstance(v, str):
            v = {"clockwise": -1.0, "cw": -1.0, "counter-clockwise": 1.0, "counterclockwise": 1.0, "ccw": 1.0}[v.lower()]
        if key == "center":
            v = (float(v[0]), float(v[1]))
        kw[key] = v
    return cls(**kw)
