"""Forces on one bubble, eqs 3-10 of Finn, Shams & Apte (2010).

Each force is a small jitted function of the bubble state and the liquid quantities at the
bubble (u_l, curl u_l, Du_l/Dt, grad p) with its equation in the comment.  Models are
selected by name through the registries ``DRAG`` and ``LIFT``; each entry carries a numba id
(used inside kernels) and a numpy function (used by the settling theory), so both use the
same law.

Drag is written with the drag correction f(Re) = C_D Re / 24, so that eq. 6 becomes
F_D = -3 pi mu_l d_b f(Re_b) (u_b - u_l): regular at zero slip (no 1/Re).

Lift (eqs 8-9) with Sridhar-Katz C_L = 0.22 alpha^(-3/4), alpha = |w| d_b / (2 |u_l - u_b|),
is evaluated in product form
    F_L = -0.22 (2 |s| / d_b)^(3/4) |w|^(1/4) rho_l V_b  s x w_hat,   s = u_b - u_l,
which equals eq. 8 exactly and tends to 0 (no NaN, no overflow) when |s| -> 0 or |w| -> 0
(alpha -> 0 makes C_L unbounded but |F_L| ~ |s|^(7/4) |w|^(1/4)).  An optional cap
C_L <= cl_max (LiftParams.cl_max, default inf = eq. 9 as printed) is applied to C_L itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numba as nb
import numpy as np

from ufvm import constants as C
from ufvm.registry import Registry

# ------------------------------------------------------------------------ model registry
@dataclass(frozen=True)
class DragLaw:
    name: str
    id: int
    correction: Callable[[np.ndarray], np.ndarray]  # f(Re) = C_D Re / 24
    equation: str


@dataclass(frozen=True)
class LiftLaw:
    name: str
    id: int
    coefficient: Callable  # C_L(alpha, c_l_const, cl_max)
    equation: str


DRAG: Registry[DragLaw] = Registry("drag law")
LIFT: Registry[LiftLaw] = Registry("lift law")

DRAG_SCHILLER_NAUMANN, DRAG_STOKES = 0, 1
LIFT_NONE, LIFT_SRIDHAR_KATZ, LIFT_CONSTANT = 0, 1, 2


def _sn_correction(re):
    return 1.0 + C.SCHILLER_NAUMANN_A * np.asarray(re, dtype=float) ** C.SCHILLER_NAUMANN_B  # eq. 7


def _stokes_correction(re):
    return np.ones_like(np.asarray(re, dtype=float))  # C_D = 24/Re


def _sk_coefficient(alpha, c_l=0.0, cl_max=np.inf):
    alpha = np.asarray(alpha, dtype=float)
    with np.errstate(divide="ignore"):
        cl = C.SRIDHAR_KATZ_A * alpha**C.SRIDHAR_KATZ_EXP  # eq. 9
    return np.minimum(cl, cl_max)


def _const_coefficient(alpha, c_l=0.0, cl_max=np.inf):
    return np.full_like(np.asarray(alpha, dtype=float), min(c_l, cl_max))


def _no_coefficient(alpha, c_l=0.0, cl_max=np.inf):
    return np.zeros_like(np.asarray(alpha, dtype=float))


DRAG.register("schiller_naumann")(DragLaw("schiller_naumann", DRAG_SCHILLER_NAUMANN, _sn_correction, "eq. 7"))
DRAG.register("stokes")(DragLaw("stokes", DRAG_STOKES, _stokes_correction, "C_D = 24/Re"))
LIFT.register("sridhar_katz")(LiftLaw("sridhar_katz", LIFT_SRIDHAR_KATZ, _sk_coefficient, "eq. 9"))
LIFT.register("constant")(LiftLaw("constant", LIFT_CONSTANT, _const_coefficient, "eq. 8, C_L from case"))
LIFT.register("none")(LiftLaw("none", LIFT_NONE, _no_coefficient, "F_L = 0"))


# --------------------------------------------------------------------- physics parameters
@dataclass
class BubblePhysics:
    """Liquid properties and model choices shared by every bubble of a cloud."""

    rho_l: float = C.RHO_WATER
    mu_l: float = C.MU_WATER
    g: tuple[float, float, float] = tuple(C.G_VEC)  # gravity vector (docs/architecture.md)
    c_am: float = C.C_AM  # eq. 10
    drag: str = "schiller_naumann"
    lift: str = "sridhar_katz"
    c_l: float = 0.0  # used by lift "constant"
    cl_max: float = math.inf  # optional cap on C_L (module docstring)

    def array(self) -> np.ndarray:
        """Packed float64 parameter vector for the kernels (see ``_P_*`` indices)."""
        return np.array([self.rho_l, self.mu_l, self.g[0], self.g[1], self.g[2], self.c_am,
                         DRAG.get(self.drag).id, LIFT.get(self.lift).id, self.c_l, self.cl_max],
                        dtype=np.float64)


P_RHO, P_MU, P_GX, P_GY, P_GZ, P_CAM, P_DRAG, P_LIFT, P_CL, P_CLMAX = range(10)


# ------------------------------------------------------------------------ jitted forces
@nb.njit(cache=True, inline="always")
def drag_correction(drag_id, re):
    """f(Re) = C_D Re/24: eq. 7 (Schiller-Naumann) or 1 (Stokes)."""
    if drag_id == DRAG_SCHILLER_NAUMANN:
        return 1.0 + 0.15 * re**0.687
    return 1.0


@nb.njit(cache=True, inline="always")
def drag_force(d, mu, rho, sx, sy, sz, drag_id):
    """Eq. 6: F_D = -1/2 C_D rho_l A_b |s| s = -3 pi mu d f(Re_b) s, Re_b = rho|s|d/mu."""
    smag = math.sqrt(sx * sx + sy * sy + sz * sz)
    re = rho * smag * d / mu
    k = -3.0 * math.pi * mu * d * drag_correction(drag_id, re)
    return k * sx, k * sy, k * sz


@nb.njit(cache=True, inline="always")
def lift_force(d, vol, rho, sx, sy, sz, wx, wy, wz, lift_id, c_l, cl_max):
    """Eq. 8: F_L = -C_L rho_l V_b s x (curl u_l); C_L from eq. 9 or a constant."""
    if lift_id == 0:
        return 0.0, 0.0, 0.0
    wmag = math.sqrt(wx * wx + wy * wy + wz * wz)
    smag = math.sqrt(sx * sx + sy * sy + sz * sz)
    if wmag == 0.0 or smag == 0.0:
        return 0.0, 0.0, 0.0
    cx = sy * wz - sz * wy  # s x w
    cy = sz * wx - sx * wz
    cz = sx * wy - sy * wx
    if lift_id == 1:
        # eq. 9: C_L = 0.22 alpha^-3/4, alpha = |w| d /(2|s|); product form, see docstring
        clw = 0.22 * (2.0 * smag / d) ** 0.75 * wmag**0.25  # C_L * |w|
        if clw > cl_max * wmag:
            clw = cl_max * wmag
        k = -clw * rho * vol / wmag
    else:
        k = -min(c_l, cl_max) * rho * vol
    return k * cx, k * cy, k * cz


@nb.njit(cache=True, inline="always")
def bubble_rhs_row(i, ub, d, rho_b, ul, wl, dul, gp, phys, acc, forces):
    """du_b/dt of bubble i and its forces: row i of ub, ul, wl, dul, gp (n, 3), acc (n, 3)
    and forces (n, 5, 3); d, rho_b its diameter and density.

    Added mass (eq. 10) is folded into the effective mass so that the bubble's own
    acceleration is not lagged:
        (rho_b + C_AM rho_l) V_b du_b/dt = F_G + F_P + F_D + F_L + C_AM rho_l V_b Du_l/Dt.
    forces[i] (5, 3): rows F_G (eq. 4), F_P (eq. 5), F_D (eq. 6), F_L (eq. 8) and F_AM (eq. 10,
    with the actual du_b/dt); their sum is rho_b V_b du_b/dt.  Rows are indexed, not sliced:
    a view per argument and bubble cost as much as the physics (issue 18).
    """
    rho = phys[0]
    mu = phys[1]
    cam = phys[5]
    vol = math.pi * d * d * d / 6.0
    sx = ub[i, 0] - ul[i, 0]
    sy = ub[i, 1] - ul[i, 1]
    sz = ub[i, 2] - ul[i, 2]
    for k in range(3):
        forces[i, 0, k] = rho_b * vol * phys[2 + k]  # eq. 4, F_G = rho_b V_b g_vec
        forces[i, 1, k] = -vol * (gp[i, k] + rho * phys[2 + k])  # eq. 5, grad P = grad p + rho_l g
    forces[i, 2, 0], forces[i, 2, 1], forces[i, 2, 2] = drag_force(d, mu, rho, sx, sy, sz, int(phys[6]))
    forces[i, 3, 0], forces[i, 3, 1], forces[i, 3, 2] = lift_force(d, vol, rho, sx, sy, sz, wl[i, 0], wl[i, 1],
                                                                   wl[i, 2], int(phys[7]), phys[8], phys[9])
    m_eff = (rho_b + cam * rho) * vol
    for k in range(3):
        tot = forces[i, 0, k] + forces[i, 1, k] + forces[i, 2, k] + forces[i, 3, k] + cam * rho * vol * dul[i, k]
        acc[i, k] = tot / m_eff
        forces[i, 4, k] = cam * rho * vol * (dul[i, k] - acc[i, k])  # eq. 10


@nb.njit(cache=True)
def bubble_rhs(ub, d, rho_b, ul, wl, dul, gp, phys, acc, forces):
    """du_b/dt of one bubble and its forces (:func:`bubble_rhs_row` of 3-vectors ub, ul, wl,
    dul, gp; acc (3,), forces (5, 3))."""
    bubble_rhs_row(0, ub.reshape((1, 3)), d, rho_b, ul.reshape((1, 3)), wl.reshape((1, 3)), dul.reshape((1, 3)),
                   gp.reshape((1, 3)), phys, acc.reshape((1, 3)), forces.reshape((1, 5, 3)))


FORCE_NAMES = ("gravity", "pressure", "drag", "lift", "added_mass")


def forces_numpy(ub, d, rho_b, ul, wl, dul, gp, phys: BubblePhysics):
    """Vectorised reference (numpy) of :func:`bubble_rhs` for tests: returns (acc, forces)."""
    ub, ul, wl, dul, gp = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (ub, ul, wl, dul, gp))
    d = np.broadcast_to(np.asarray(d, dtype=float), (ub.shape[0],))
    rho_b = np.broadcast_to(np.asarray(rho_b, dtype=float), (ub.shape[0],))
    g = np.asarray(phys.g, dtype=float)
    vol = np.pi * d**3 / 6
    area = np.pi * d**2 / 4
    s = ub - ul
    smag = np.linalg.norm(s, axis=1)
    re = phys.rho_l * smag * d / phys.mu_l
    with np.errstate(divide="ignore", invalid="ignore"):
        cd = 24.0 / re * DRAG.get(phys.drag).correction(re)
        fd = np.where(smag[:, None] > 0, -0.5 * (cd * phys.rho_l * area * smag)[:, None] * s, 0.0)
        wmag = np.linalg.norm(wl, axis=1)
        alpha = wmag * d / (2 * smag)
        cl = LIFT.get(phys.lift).coefficient(alpha, phys.c_l, phys.cl_max)
        fl = -(cl * phys.rho_l * vol)[:, None] * np.cross(s, wl)
        fl = np.where(((wmag > 0) & (smag > 0))[:, None], fl, 0.0)
    fg = (rho_b * vol)[:, None] * g
    fp = -vol[:, None] * (gp + phys.rho_l * g)
    m_eff = (rho_b + phys.c_am * phys.rho_l) * vol
    acc = (fg + fp + fd + fl + (phys.c_am * phys.rho_l * vol)[:, None] * dul) / m_eff[:, None]
    fam = (phys.c_am * phys.rho_l * vol)[:, None] * (dul - acc)
    return acc, np.stack([fg, fp, fd, fl, fam], axis=1)


def response_time(d, rho_b, phys: BubblePhysics):
    """tau_b = (rho_b + C_AM rho_l) d_b^2 / (18 mu_l)  (Stokes response time with added mass)."""
    return (np.asarray(rho_b) + phys.c_am * phys.rho_l) * np.asarray(d) ** 2 / (18.0 * phys.mu_l)
