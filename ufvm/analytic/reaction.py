"""Reaction of settled bubbles on the liquid (eqs 13, 36-44) evaluated with the bubble force
model itself, as a cross-check of the closed forms in :mod:`ufvm.diagnostics.reaction`.

For a bubble at rest at its settling point (:func:`ufvm.analytic.settling.settling_location`)
the forces of eqs 4-10 are evaluated with :func:`ufvm.bubbles.forces.forces_numpy`; then
    f_b->l  = -(F_P + F_D + F_L + F_AM)          eq. 13 (per bubble; = F_G by eq. 39)
    Delta R = (C - C^) + (B^ - B) + f_b->l        eqs 36-38, per bubble volume V_b:
            = V_b rho_l Du_l/Dt - V_b rho_l g_vec + f_b->l
            = V_b [rho_l Du_l/Dt + (rho_b - rho_l) g_vec]                    eq. 40
with g_vec the gravity vector (eq. 40 writes g(rho_l - rho_b) with g "up"-signed magnitude),
decomposed in the counter-clockwise polar frame at the vortex center (eqs 41-42) and combined
into R_net, theta_R (eqs 43-44; theta_R as the true direction atan2, like the diagnostics).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ufvm import constants as C
from ufvm.analytic.settling import Settling, settling_point
from ufvm.bubbles.forces import FORCE_NAMES, BubblePhysics, forces_numpy


@dataclass
class SettledReaction:
    forces: dict  # name -> (3,) force on one settled bubble [N] (FORCE_NAMES)
    f_b_to_l: np.ndarray  # (3,) eq. 13 reaction of one bubble on the liquid [N]
    delta_R: np.ndarray  # (3,) eq. 40 total reaction of n_b bubbles [N]
    R_r: float  # eq. 41, radially outward positive [N]
    R_theta: float  # eq. 42, counter-clockwise positive [N]
    R_net: float  # eq. 43 [N]
    theta_R: float  # direction of Delta R from the horizontal [rad]


def settled_reaction(flow, s: Settling, d_b: float, rho_b: float = C.RHO_AIR, n_b: int = 1,
                     physics: BubblePhysics | None = None) -> SettledReaction:
    phys = physics or BubblePhysics(rho_l=flow.rho_l, mu_l=flow.mu_l)
    x = settling_point(flow, s)[None]
    ul, wl, dul, gp = flow.fields(x)
    _, F = forces_numpy(np.zeros((1, 3)), d_b, rho_b, ul, wl, dul, gp, phys)
    F = F[0]
    forces = dict(zip(FORCE_NAMES, F))
    f = -(forces["pressure"] + forces["drag"] + forces["lift"] + forces["added_mass"])  # eq. 13
    vol = np.pi * d_b**3 / 6
    g = np.asarray(phys.g, dtype=float)
    dR = n_b * (vol * phys.rho_l * dul[0] - vol * phys.rho_l * g + f)  # eqs 36-40
    dx = x[0, :2] - np.asarray(flow.center)
    th = np.arctan2(dx[1], dx[0])
    e_r = np.array([np.cos(th), np.sin(th), 0.0])
    e_t = np.array([-np.sin(th), np.cos(th), 0.0])
    R_r, R_t = float(dR @ e_r), float(dR @ e_t)
    return SettledReaction(forces, f, dR, R_r, R_t, float(np.hypot(R_r, R_t)), float(np.arctan2(dR[1], dR[0])))
