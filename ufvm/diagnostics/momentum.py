"""Momentum budget of the liquid and the bubbles, for every coupling mode.

The staggered loop (ufvm.loop, Fig. 22) hands each bubble impulse to the liquid in exactly one
flow step, so the conserved pair is the liquid at t^{n+1} and the bubbles at t^{n+3/2}:

    P_liquid(t^{n+1})  = sum_c V_c rho_c^{n+1} u_c^{n+1},  rho^{n+1} = (rho^{n+1/2} + rho^{n+3/2}) / 2
                         (the mass the solver itself advances; FlowSolver.liquid_momentum)
    P_bubbles(t_b)     = sum_b rho_b V_b u_b over the active bubbles (one-way: t_b = t^{n+1})

Between two outputs the budget says

    P(t) - P(0) = sum of the impulses of the external forces + residual

with the impulses accumulated step by step from what the discretisation applies
(FlowSolver.last_impulse and the bubbles' interval-averaged forces):

* ``buoyancy_liquid``    the displaced-volume term -(1 - Theta_l) rho_l g of the liquid
                         (volumetric coupling; ufvm.coupling.modes.body_force)
* ``gravity_bubbles``    F_G = rho_b V_b g of the bubbles (eq. 4)
* ``reaction_not_returned``  one-way only: the impulse of F_P + F_D + F_L + F_AM the bubbles got
                         from the liquid, which one-way coupling does not hand back (eq. 13)
* ``boundary_pressure``, ``boundary_viscous``, ``boundary_convective``  the liquid's boundary
                         faces: walls (pressure and shear) and open boundaries (momentum flux)
* ``bubbles_injected``   momentum of the bubbles released
* ``bubbles_stopped``    impulse of walls and outlets on bubbles that stopped on a wall, left
                         through an outlet or were lost: their momentum before minus after

The residual is what the discretisation does not conserve: round-off (and the linear solvers'
tolerances) where every interior flux telescopes.  ``pressure_interior`` is reported beside it:
the part of -sum_c V_c grad p_c that is not a boundary sum.  It is zero with the Green-Gauss
cell pressure gradient (``solver.pressure_gradient = "gauss"``) and with the paper's A.6
reconstruction on orthogonal hex grids, and it is the whole residual of A.6 elsewhere
(docs/decisions.md "Cell pressure gradient and momentum conservation").
"""

from __future__ import annotations

import numpy as np

#: the impulse terms of the budget, in the order they are reported
TERMS = ("buoyancy_liquid", "gravity_bubbles", "reaction_not_returned", "boundary_pressure",
         "boundary_viscous", "boundary_convective", "bubbles_injected", "bubbles_stopped")


def bubble_momentum(cloud) -> np.ndarray:
    """sum_b rho_b V_b u_b over the active bubbles [kg m/s], (3,)."""
    if cloud is None or cloud.n == 0:
        return np.zeros(3)
    a = cloud.active
    return ((cloud.rho * cloud.volume)[a, None] * cloud.u[a]).sum(0)


class MomentumBudget:
    """Accumulates the momentum budget of a :class:`ufvm.loop.Simulation` step by step.

    Call :meth:`before_bubbles` before the bubbles are advanced over an interval,
    :meth:`after_bubbles` after (with the interval's length), :meth:`after_flow` after each
    flow step; :meth:`report` gives the summary table."""

    def __init__(self, sim):
        self.sim = sim
        self.g = np.asarray(sim.g, float)
        self.rho_l = float(sim.rho_l)
        self.two_way = sim.cloud is not None and sim.bub["coupling"] != "one-way"
        self.acc = {k: np.zeros(3) for k in TERMS}
        self.since_step = int(sim.step_no)
        self.since_time = float(sim.t)
        self.pressure_interior = np.zeros(3)
        self.P0 = self.total()
        self._pre = None

    # ---- the two momenta ---------------------------------------------------------------
    def liquid(self) -> np.ndarray:
        return self.sim.solver.liquid_momentum()

    def bubbles(self) -> np.ndarray:
        return bubble_momentum(self.sim.cloud)

    def total(self) -> np.ndarray:
        return self.liquid() + self.bubbles()

    # ---- bubbles -----------------------------------------------------------------------
    def before_bubbles(self):
        c = self.sim.cloud
        if c is None or c.n == 0:
            self._pre = None
            return
        self._pre = {"id": c.id.copy(), "u": c.u.copy(), "active": c.active.copy(), "m": c.rho * c.volume}

    def after_bubbles(self, interval: float):
        """Book the bubble side of one interval: gravity, the reaction one-way coupling keeps,
        the bubbles released and those that stopped."""
        c = self.sim.cloud
        if c is None or c.n == 0:
            return
        from ufvm.bubbles.cloud import ACTIVE

        m = c.rho * c.volume
        f = c.force_avg
        pre = self._pre
        n_old = 0 if pre is None else pre["id"].size
        # rows kept in order by the cloud; new bubbles are appended (ufvm.loop._append)
        was_active = np.zeros(c.n, bool)
        was_active[:n_old] = pre["active"] if pre is not None else False
        new = np.zeros(c.n, bool)
        new[n_old:] = True
        felt = was_active | new  # bubbles that were active during (part of) the interval
        self.acc["gravity_bubbles"] += interval * f["gravity"][felt].sum(0)
        internal = f["pressure"] + f["drag"] + f["lift"] + f["added_mass"]
        if not self.two_way:
            self.acc["reaction_not_returned"] += interval * internal[felt].sum(0)
        impulse = interval * (f["gravity"] + internal)  # what each bubble received this interval
        # released: their momentum at release, m u_0 = m u_now - (impulse since release)
        if new.any():
            self.acc["bubbles_injected"] += (m[new, None] * c.u[new] - impulse[new]).sum(0)
        # stopped during the interval: what they would have had minus what is still counted
        stopped = felt & (c.status != ACTIVE)
        if stopped.any():
            u0 = np.zeros((c.n, 3))
            u0[:n_old] = pre["u"] if pre is not None else 0.0
            start = np.where(new[:, None], m[:, None] * c.u - impulse, m[:, None] * u0)
            self.acc["bubbles_stopped"] -= (start[stopped] + impulse[stopped]).sum(0)
        self._pre = None

    # ---- liquid ------------------------------------------------------------------------
    def after_flow(self, buoyancy_impulse=None):
        """Book one flow step: the solver's boundary impulses and the displaced-volume
        buoyancy (``buoyancy_impulse``, (3,) N s, volumetric coupling)."""
        imp = getattr(self.sim.solver, "last_impulse", None)
        if imp is None:
            return
        for k in ("boundary_pressure", "boundary_viscous", "boundary_convective"):
            self.acc[k] += imp[k]
        self.pressure_interior += imp["pressure_interior"]
        if buoyancy_impulse is not None:
            self.acc["buoyancy_liquid"] += np.asarray(buoyancy_impulse, float)

    # ---- report ------------------------------------------------------------------------
    def report(self) -> dict:
        liq, bub = self.liquid(), self.bubbles()
        P = liq + bub
        ext = sum(self.acc.values())
        res = P - self.P0 - ext
        scale = max(float(np.abs(self.P0).max()), float(np.abs(P).max()),
                    max(float(np.abs(v).max()) for v in self.acc.values()), 1e-300)
        s = self.sim
        return {
            "since_step": self.since_step,
            "since_time": self.since_time,
            "time_liquid": float(s.t),
            "time_bubbles": float(getattr(s, "t_b", s.t)) if s.cloud is not None else None,
            "liquid": liq.tolist(),
            "bubbles": bub.tolist(),
            "total": P.tolist(),
            "initial_total": self.P0.tolist(),
            "impulses": {k: v.tolist() for k, v in self.acc.items()},
            "residual": res.tolist(),
            "scale": scale,
            "relative_residual": float(np.abs(res).max() / scale),
            "pressure_interior": self.pressure_interior.tolist(),
        }
