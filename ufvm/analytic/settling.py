"""Settling location of a bubble in a steady axisymmetric vortex, eqs 19-23.

At the settling point the bubble is at rest, so the slip is minus the liquid velocity,
|u_b - u_l| = U = u_theta(r_s), and all forces balance (Fig. 1b).  With the net buoyancy
B = (rho_l - rho_b) V_b |g| (F_G + hydrostatic part of F_P, upward):

* azimuthal (eq. 19):  D(r_s) = B cos(theta_s),  D = 1/2 C_D rho_l A_b U^2 = 3 pi mu_l d_b f(Re) U
* radial (eqs 20-21):  B sin(theta_s) + L(r_s) = (1 + C_AM) rho_l V_b U^2 / r_s,
                       L = C_L rho_l V_b U omega   (outward for a bubble at rest)

Dividing by rho_l V_b gives eqs 22-23 with the bracket [1 - rho_b/rho_l]; the paper prints
[rho_b/rho_l - 1], which would make cos(theta_s) < 0 for every bubble lighter than the liquid
(a sign slip; docs/decisions.md "Settling theory", tests/verification/test_settling.py).

We solve the force balance directly over the full angle range.  The two balances give
cos(theta_s) = D/B and sin(theta_s) = (cent - L)/B, so theta_s = atan2(cent - L, D) lies in
(-pi/2, pi/2) (D > 0), below the horizontal where the lift exceeds the centripetal term, and
r_s is a root of the reduced equation

    H(r) = (D/B)^2 + ((cent - L)/B)^2 - 1 = 0.

H -> -1 at the axis and far out, so the roots come in pairs around the maxima of H.  They are
bracketed from a coarse logarithmic sample of H (sign changes) and from every local maximum of
the sample refined by a bounded maximisation (a pair of roots closer together than the sample
spacing, next to the threshold where the vortex can no longer hold the bubble); each is then
solved with brentq to xtol = 1e-13 r_c.  Every root is returned with its stability: the
eigenvalues of the 4x4 Jacobian of the full bubble equations of motion in (x, y, u, v) when the
vortex has ``fields``, otherwise the radial criterion (the net outward force at the settling
angle falls through zero).  The innermost stable root is the settling point; with none,
:class:`NoSettlingPoint` says why (the largest H reached, i.e. how far the drag balance is from
being met).  theta_s is measured as in Fig. 1: from the horizontal, positive upward, on the side
where the liquid moves downward (right of a clockwise vortex, mirrored for a counter-clockwise
one, see :func:`settling_point`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from ufvm import constants as C
from ufvm.bubbles.forces import DRAG, LIFT, BubblePhysics, forces_numpy


#: points of the coarse logarithmic sample of H(r) that brackets the settling roots (the roots
#: themselves are solved to round-off; close pairs are caught by the local maximisation)
N_BRACKET = 400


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
                      cl_max: float = np.inf, r_max: float | None = None, n_grid: int = N_BRACKET,
                      check_stability: bool = True) -> Settling:
    """Settling point (r_s, theta_s) of a bubble in the axisymmetric ``vortex`` (anything with
    ``u_theta(r)`` and ``omega(r)``, e.g. :class:`ufvm.analytic.flows.GaussianVortex`), searched
    over 1e-5 r_c < r < ``r_max`` (default 6 r_c).  ``n_grid``: points of the coarse sample
    that brackets the roots (the roots themselves are solved to round-off).  Returns the
    innermost stable root; ``Settling.roots`` lists every root (r, theta, stable).  Raises
    :class:`NoSettlingPoint` when there is none."""
    g = float(np.linalg.norm(g)) if np.ndim(g) else float(g)
    if rho_b >= rho_l:
        raise NoSettlingPoint("a bubble heavier than the liquid has no settling point in the core")
    rc = getattr(vortex, "rc", 0.01)
    r_max = r_max or 6.0 * rc
    args = (d_b, rho_b, rho_l, mu_l, g, drag, lift, c_am, c_l, cl_max)
    radii, H = _reduced_roots(vortex, args, 1e-5 * rc, r_max, int(n_grid), rc)
    roots = []
    for r in radii:
        B, D, L, cent, *_ = _balance_terms(vortex, np.array([r]), *args)
        th = float(np.arctan2(cent[0] - L[0], D[0]))
        stable = _is_stable(vortex, r, th, args) if check_stability else True
        roots.append((float(r), th, bool(stable)))
    good = [rt for rt in roots if rt[2]]
    if not good:
        why = ("the vortex cannot hold the bubble: the drag balance D = B cos(theta) is met nowhere "
               f"(max of (D/B)^2 + ((cent - L)/B)^2 = {H + 1:.6g} < 1)") if not roots else \
              f"every root of the force balance is unstable: {roots}"
        raise NoSettlingPoint(f"no stable settling point for d_b = {d_b:g} m in r < {r_max:g} m; {why}")
    r, th, _ = good[0]  # the innermost stable root
    B, D, L, cent, re, cl = _balance_terms(vortex, np.array([r]), *args)
    U = float(vortex.u_theta(np.array([r]))[0])
    cd = 24 / re[0] * DRAG.get(drag).correction(re)[0]
    return Settling(r, th, roots, U, float(re[0]), float(cd), float(cl[0]))


def _reduced(vortex, r, args):
    """H(r) = (D/B)^2 + ((cent - L)/B)^2 - 1: zero at a settling radius (any theta_s)."""
    B, D, L, cent, *_ = _balance_terms(vortex, np.atleast_1d(np.asarray(r, float)), *args)
    return (D / B) ** 2 + ((cent - L) / B) ** 2 - 1.0


def _reduced_roots(vortex, args, r_lo, r_hi, n, rc):
    """All roots of H in (r_lo, r_hi), ascending, and the largest H found.  Brackets: sign
    changes of a logarithmic sample, and the two sides of every sampled local maximum whose
    bounded maximisation rises above zero (a close pair of roots)."""
    rr = np.geomspace(r_lo, r_hi, max(n, 8))
    with np.errstate(divide="ignore", invalid="ignore"):
        hv = _reduced(vortex, rr, args)
    hv = np.where(np.isfinite(hv), hv, -1.0)
    f = lambda q: float(_reduced(vortex, q, args)[0])  # noqa: E731
    brackets = [(rr[i], rr[i + 1]) for i in range(rr.size - 1) if np.sign(hv[i]) * np.sign(hv[i + 1]) < 0]
    h_best = float(hv.max())
    for i in range(1, rr.size - 1):
        if hv[i] >= hv[i - 1] and hv[i] >= hv[i + 1] and hv[i] < 0:
            opt = minimize_scalar(lambda q: -f(q), bounds=(rr[i - 1], rr[i + 1]), method="bounded",
                                  options={"xatol": 1e-14 * rc})
            h_best = max(h_best, -float(opt.fun))
            if -opt.fun > 0:
                brackets += [(rr[i - 1], float(opt.x)), (float(opt.x), rr[i + 1])]
    out = sorted(brentq(f, a, b, xtol=1e-13 * rc, rtol=4 * np.finfo(float).eps) for a, b in brackets)
    return out, h_best


def settling_point(flow, s: Settling, z: float = 0.0) -> np.ndarray:
    """Cartesian position of a settling point: theta_s from the horizontal on the side of
    downward liquid velocity (right of the center for a clockwise vortex, left otherwise)."""
    ang = s.theta_s if getattr(flow, "sense", -1.0) < 0 else np.pi - s.theta_s
    return np.array([flow.center[0] + s.r_s * np.cos(ang), flow.center[1] + s.r_s * np.sin(ang), z])


def _profile_fields(vortex, rho_l):
    """``fields(x, t)`` of the steady axisymmetric vortex given only by ``u_theta(r)`` and
    ``omega(r)`` (clockwise about the origin unless it has ``sense`` / ``center``): u, curl u,
    Du/Dt = -u_theta^2/r e_r and the dynamic grad p = rho_l u_theta^2/r e_r (section III.A)."""
    sense = getattr(vortex, "sense", -1.0)
    cx, cy = getattr(vortex, "center", (0.0, 0.0))[:2]

    def fields(x, t=0.0):
        x = np.atleast_2d(x)
        dx, dy = x[:, 0] - cx, x[:, 1] - cy
        r = np.hypot(dx, dy)
        ut = np.asarray(vortex.u_theta(r), float)
        om = np.asarray(vortex.omega(r), float)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.where(r > 0, ut / r, 0.0)
        z = np.zeros_like(r)
        u = np.stack([-sense * f * dy, sense * f * dx, z], axis=1)
        w = np.stack([z, z, sense * om], axis=1)
        dudt = np.stack([-f * f * dx, -f * f * dy, z], axis=1)
        return u, w, dudt, -rho_l * dudt

    return fields


def _is_stable(vortex, r, th, args) -> bool:
    """Linear stability of the rest state at (r, theta) for the planar bubble equations:
    eigenvalues of the 4x4 Jacobian in (x, y, u, v) of the same forces as the integrator
    (forces_numpy), with the vortex's ``fields`` (or those of its u_theta/omega profile)."""
    d_b, rho_b, rho_l, mu_l, g, drag, lift, c_am, c_l, cl_max = args
    fields = vortex.fields if hasattr(vortex, "fields") else _profile_fields(vortex, rho_l)
    phys = BubblePhysics(rho_l=rho_l, mu_l=mu_l, g=(0.0, -g, 0.0), c_am=c_am, drag=drag, lift=lift,
                         c_l=c_l, cl_max=cl_max)
    sense = getattr(vortex, "sense", -1.0)
    cx, cy = getattr(vortex, "center", (0.0, 0.0))[:2]
    ang = th if sense < 0 else np.pi - th
    y0 = np.array([cx + r * np.cos(ang), cy + r * np.sin(ang), 0.0, 0.0])

    def F(y):
        x = np.array([[y[0], y[1], 0.0]])
        ub = np.array([[y[2], y[3], 0.0]])
        ul, wl, dul, gp = fields(x, 0.0)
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
