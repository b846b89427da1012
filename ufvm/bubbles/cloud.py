"""BubbleCloud: the Lagrangian phase as a struct of arrays (a few to ~1e5 bubbles)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ufvm.bubbles.forces import FORCE_NAMES

ACTIVE, REMOVED_OUTLET, STUCK_WALL, LOST = 0, 1, 2, 3
STATUS_NAMES = {ACTIVE: "active", REMOVED_OUTLET: "removed-outlet", STUCK_WALL: "stuck-wall", LOST: "lost"}


@dataclass
class BubbleCloud:
    """Bubbles as parallel arrays; row i of every array is bubble i."""

    x: np.ndarray  # (n, 3) position [m]
    u: np.ndarray  # (n, 3) velocity [m/s]
    d: np.ndarray  # (n,) diameter [m]
    rho: np.ndarray  # (n,) density [kg/m^3]
    cell: np.ndarray  # (n,) containing cell, -1 unknown (mesh-free runs)
    status: np.ndarray  # (n,) ACTIVE / REMOVED_OUTLET / STUCK_WALL / LOST
    id: np.ndarray  # (n,) persistent bubble id
    # time average over the last advance() interval of each force the bubble felt,
    # name -> (n, 3) [N]; names: gravity, pressure, drag, lift, added_mass (forces.FORCE_NAMES).
    # Two-way coupling (eq. 13) uses -(pressure + drag + lift + added_mass).
    force_avg: dict[str, np.ndarray] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)  # removed/stuck/lost/wrapped tallies

    @classmethod
    def create(cls, x, u=None, d=1e-3, rho=1.2, ids=None) -> "BubbleCloud":
        x = np.array(np.atleast_2d(x), dtype=np.float64)
        n = x.shape[0]
        u = np.zeros((n, 3)) if u is None else np.array(np.broadcast_to(u, (n, 3)), dtype=np.float64)
        d = np.array(np.broadcast_to(d, (n,)), dtype=np.float64)
        rho = np.array(np.broadcast_to(rho, (n,)), dtype=np.float64)
        ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
        c = cls(x=x, u=u, d=d, rho=rho, cell=np.full(n, -1, np.int64),
                status=np.zeros(n, np.int8), id=ids)
        c.reset_force_avg()
        c.counts = {"removed_outlet": 0, "stuck_wall": 0, "lost": 0, "wrapped": 0}
        return c

    @classmethod
    def from_state(cls, b) -> "BubbleCloud":
        """The cloud of a checkpoint's ``bubbles`` table (``ufvm.loop.Simulation.state``)."""
        import json

        c = cls(np.array(b["x"]), np.array(b["u"]), np.array(b["d"]), np.array(b["rho"]), np.array(b["cell"]),
                np.array(b["status"]), np.array(b["id"]))
        c.set_force_avg(np.array(b["force_avg"]).reshape(c.n, len(FORCE_NAMES), 3))
        c.counts = json.loads(bytes(np.asarray(b["counts"], np.uint8)).decode())
        return c

    def reset_force_avg(self):
        self.force_avg = {k: np.zeros((self.n, 3)) for k in FORCE_NAMES}

    def force_avg_array(self) -> np.ndarray:
        """(n, 5, 3) stacked in FORCE_NAMES order."""
        return np.stack([self.force_avg[k] for k in FORCE_NAMES], axis=1)

    def set_force_avg(self, arr: np.ndarray):
        for i, k in enumerate(FORCE_NAMES):
            self.force_avg[k] = np.ascontiguousarray(arr[:, i, :])

    def reaction(self) -> np.ndarray:
        """Force of each bubble on the liquid, eq. 13: -(F_P + F_D + F_L + F_AM), (n, 3)."""
        f = self.force_avg
        return -(f["pressure"] + f["drag"] + f["lift"] + f["added_mass"])

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @property
    def active(self) -> np.ndarray:
        return self.status == ACTIVE

    @property
    def volume(self) -> np.ndarray:
        return np.pi * self.d**3 / 6.0

    def copy(self) -> "BubbleCloud":
        c = BubbleCloud(self.x.copy(), self.u.copy(), self.d.copy(), self.rho.copy(),
                        self.cell.copy(), self.status.copy(), self.id.copy())
        c.force_avg = {k: v.copy() for k, v in self.force_avg.items()}
        c.counts = dict(self.counts)
        return c
