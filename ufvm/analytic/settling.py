"""Settling location of a bubble in a steady axisymmetric vortex, eqs 19-23.

At the settling point the bubble is at rest, so the slip is minus the liquid velocity,
|u_b - u_l| = U = u_theta(r_s), and all forces balance (Fig. 1b).  With the net buoyancy
B = (rho_l - rho_b) V_b |g| (F_G + hydrostatic part of F_P, upward):

* azimuthal (eq. 19):  D(r_s) = B cos(theta_s),  D = 1/2 C_D rho_l A_b U^2 = 3 pi mu_l d_b f(Re) U
* radial (eqs 20-21):  B sin(theta_s) + L(r_s) = (1 + C_AM) rho_l V_b U^2 / r_s,
                       L = C_L rho_l V_b U omega   (outward for a bubble at rest)

Dividing by rho_l V_b gives eqs 22-23 with the bracket [1 - rho_b/rho_l]; the paper prints
[rho_b/rho_l - 1], which would make cos(theta_s) < 0 for every bubble lighter than the liquid
(a sign slip; docs/decisions.md "Settling theory", tests/test_settling.py).

We use the force balance directly: eliminating theta_s (sin = +sqrt(1 - cos^2), first
quadrant for the clockwise vortex) leaves one equation h(r_s) = 0 solved with brentq on the
sign changes of h over a radial grid; a root is a candidate where h (the net outward force)
falls through zero, and is checked for linear stability of the full bubble equations of
motion (eigenvalues of the 4x4 Jacobian in (x, y, u, v)) when the vortex has ``fields``; the
innermost stable root is returned.  theta_s is measured as in Fig. 1: from the horizontal, positive upward, on
the side where the liquid moves downward (first quadrant of a clockwise vortex, second
quadrant mirrored for a counter-clockwise one, see :func:`settling_point`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from ufvm import constants as C
from ufvm.bubbles.forces import DRAG, LIFT, BubblePhysics, forces_numpy


class NoSettlingPoint(ValueError):
    """The force balance (eqs 19-21) has no stable solution: the vortex cannot hold the
    bubble (drag at every radius needs more than the available buoyancy, or the radial
    balance has no root)."""


@dataclass
class Settling:
    r_s: float  # settling radius [m]
    theta_s: float  # settling angle [rad], paper's convention (Fig. 1)
    roots: list = field(default_factory=list)  # all (r, theta, stable) found
    u_theta: float = 0.0  # liquid speed at r_s
    re_b: float = 0.0  # bubble Reynolds number at rest there
    c_d: float = 0.0
    c_l: float = 0.0

    def __iter__(self):  # r_s, theta_s = settling_location(...)
        return iter((self.r_s, self.theta_s))


class TabulatedVortex:
    """Axisymmetric vortex given by tabulated magnitudes u_theta(r), omega(r) (e.g. the
    azimuthal means of a computed vortex, :func:`ufvm.diagnostics.vortex.radial_profile`),
    linearly interpolated; u_theta(0) = 0 is added when r[0] > 0.  ``rc``: the radius the
    settling search scales with."""

    def __init__(self, r, u_theta, omega, rc):
        r, ut, om = (np.asarray(a, dtype=float) for a in (r, u_theta, omega))
        ok = np.isfinite(r) & np.isfinite(ut) & np.isfinite(om)
        r, ut, om = r[ok], ut[ok], om[ok]
        o = np.argsort(r)
        r, ut, om = r[o], ut[o], om[o]
        if r.size < 2:
            raise ValueError("a tabulated vortex needs at least two finite (r, u_theta, omega) samples")
        if r[0] > 0:
            r, ut, om = np.r_[0.0, r], np.r_[0.0, ut], np.r_[om[0], om]
        self.r, self.ut, self.om, self.rc = r, ut, om, float(rc)

    def u_theta(self, r):
        return np.interp(r, self.r, self.ut)

    def omega(self, r):
        return np.interp(r, self.r, self.om)


def _balance_terms(vortex, r, d_b, rho_b, rho_l, mu_l, g, drag, lift, c_am, c_l, cl_max):
    U = np.asarray(vortex.u_theta(r), dtype=float)
    om = np.asarray(vortex.omega(r), dtype=float)
    vol = np.pi * d_b**3 / 6
    B = (rho_l - rho_b) * vol * g
    re = rho_l * U * d_b / mu_l
    D = 3 * np.pi * mu_l * d_b * DRAG.get(drag).correction(re) * U  # eq. 6 with f = C_D Re/24
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = om * d_b / (2 * U)  # eq. 9
        cl = LIFT.get(lift).coefficient(alpha, c_l, cl_max)
        L = np.where((U > 0) & (om > 0), cl * rho_l * vol * U * om, 0.0)  # eq. 8 magnitude
    cent = (1 + c_am) * rho_l * vol * U**2 / r  # eq. 21
    return B, D, L, cent, re, cl


def settling_location(vortex, d_b: float, rho_b: float = C.RHO_AIR, rho_l: float = C.RHO_WATER,
                      mu_l: float = C.MU_WATER, g: float = C.G, drag: str = "schiller_naumann",
                      lift: str = "sridhar_katz", c_am: float = C.C_AM, c_l: float = 0.0,
                      cl_max: float = np.inf, r_max: float | None = None, n_grid: int = 4000,
                      check_stability: bool = True) -> Settling:
    """Settling point (r_s, theta_s) of a bubble in the axisymmetric ``vortex`` (anything with
    ``u_theta(r)`` and ``omega(r)``, e.g. :class:`ufvm.analytic.flows.GaussianVortex`).
    Raises :class:`NoSettlingPoint` when there is none."""
    g = float(np.linalg.norm(g)) if np.ndim(g) else float(g)
    if rho_b >= rho_l:
        raise NoSettlingPoint("a bubble heavier than the liquid has no settling point in the core")
    rc = getattr(vortex, "rc", 0.01)
    r_max = r_max or 6.0 * rc
    args = (d_b, rho_b, rho_l, mu_l, g, drag, lift, c_am, c_l, cl_max)

    def cos_theta(r):
        B, D, *_ = _balance_terms(vortex, r, *args)
        return D / B

    def h(r):  # radial balance with theta eliminated through the azimuthal one (eq. 19)
        B, D, L, cent, *_ = _balance_terms(vortex, r, *args)
        return B * np.sqrt(np.clip(1 - (D / B) ** 2, 0, None)) + L - cent

    rr = np.geomspace(1e-5 * rc, r_max, n_grid)
    ok = cos_theta(rr) <= 1.0
    hv = h(rr)
    roots = []
    for i in range(len(rr) - 1):
        if ok[i] and ok[i + 1] and np.sign(hv[i]) != np.sign(hv[i + 1]):
            r = brentq(lambda q: float(h(np.array([q]))[0]), rr[i], rr[i + 1], xtol=1e-14 * rc, rtol=1e-13)
            th = float(np.arccos(np.clip(cos_theta(np.array([r]))[0], -1, 1)))
            # radially stable only where the net outward force h falls through zero
            stable = bool(hv[i] > 0 > hv[i + 1])
            if stable and check_stability:
                stable = _is_stable(vortex, r, th, args)
            roots.append((r, th, stable))
    good = [rt for rt in roots if rt[2]]
    if not good and n_grid < 400_000:
        # a root next to theta_s = 0 sits where cos(theta) reaches 1: it can fall between the
        # grid points that satisfy cos(theta) <= 1; look again on a finer grid before giving up
        return settling_location(vortex, d_b, rho_b, rho_l, mu_l, g, drag, lift, c_am, c_l, cl_max, r_max,
                                 n_grid * 10, check_stability)
    if not good:
        raise NoSettlingPoint(
            f"no stable settling point for d_b={d_b:g} m (roots found: {roots}); "
            f"max cos(theta) needed = {np.nanmin(cos_theta(rr)):.3g} (must be <= 1)")
    r, th, _ = good[0]  # the innermost stable root
    B, D, L, cent, re, cl = _balance_terms(vortex, np.array([r]), *args)
    U = float(vortex.u_theta(np.array([r]))[0])
    cd = 24 / re[0] * DRAG.get(drag).correction(re)[0]
    return Settling(r, th, roots, U, float(re[0]), float(cd), float(cl[0]))


def settling_point(flow, s: Settling, z: float = 0.0) -> np.ndarray:
    """Cartesian position of a settling point: theta_s from the horizontal on the side of
    downward liquid velocity (right of the center for a clockwise vortex, left otherwise)."""
    ang = s.theta_s if getattr(flow, "sense", -1.0) < 0 else np.pi - s.theta_s
    return np.array([flow.center[0] + s.r_s * np.cos(ang), flow.center[1] + s.r_s * np.sin(ang), z])


def _is_stable(vortex, r, th, args) -> bool:
    """Linear stability of the rest state at (r, theta) for the planar bubble equations,
    using the same forces as the integrator (forces_numpy) and the vortex's ``fields``."""
    if not hasattr(vortex, "fields"):
        return True
    d_b, rho_b, rho_l, mu_l, g, drag, lift, c_am, c_l, cl_max = args
    phys = BubblePhysics(rho_l=rho_l, mu_l=mu_l, g=(0.0, -g, 0.0), c_am=c_am, drag=drag, lift=lift,
                         c_l=c_l, cl_max=cl_max)
    sense = getattr(vortex, "sense", -1.0)
    ang = th if sense < 0 else np.pi - th
    x0 = np.array([vortex.center[0] + r * np.cos(ang), vortex.center[1] + r * np.sin(ang), 0.0])
    y0 = np.array([x0[0], x0[1], 0.0, 0.0])

    def F(y):
        x = np.array([[y[0], y[1], 0.0]])
        ub = np.array([[y[2], y[3], 0.0]])
        ul, wl, dul, gp = vortex.fields(x, 0.0)
        acc, _ = forces_numpy(ub, d_b, rho_b, ul, wl, dul, gp, phys)
        return np.array([y[2], y[3], acc[0, 0], acc[0, 1]])

    f0 = F(y0)
    if np.linalg.norm(f0[2:]) > 1e-6 * g:  # not an equilibrium of the integrated equations
        return False
    J = np.empty((4, 4))
    for k in range(4):
        h = 1e-7 * (r if k < 2 else max(1e-3, float(vortex.u_theta(np.array([r]))[0])))
        e = np.zeros(4)
        e[k] = h
        J[:, k] = (F(y0 + e) - F(y0 - e)) / (2 * h)
    return bool(np.all(np.linalg.eigvals(J).real < 0))
