"""Bubble -> liquid coupling modes (section II.B): "one-way", "two-way", "volumetric".

Every mode gives, from a :class:`~ufvm.bubbles.cloud.BubbleCloud`, the two Eulerian fields
the flow solver needs (docs/equations_coupling.md):

* ``theta`` (n_cells,) - the liquid volume fraction Theta_l (eq. A.11), 1 for one-/two-way;
  the solver's density is rho = rho_l Theta_l (appendix Step 1), and the A.5 source is
  V_cv (rho^{n+3/2} - rho^{n+1/2}) / dt from Theta_l at the bubble positions x^{n+1/2} and
  x^{n+3/2};
* ``f`` (n_cells, 3) [N/m^3] - the reaction force density of eq. 13,
  f_c = -sum_b w_bc (F_P + F_D + F_L + F_AM)_b / V_c, with the forces the time averages over
  the bubble sub-steps (``cloud.force_avg``, via ``cloud.reaction()``), zero for one-way.
  This is the eq.-12 form: the reaction of the pressure force (including its hydrostatic
  part, since F_P = -V_b (grad p + rho_l g)) is inside f, treated explicitly.

With the solver's dynamic pressure p (docs/decisions.md "Pressure") the momentum equation
gets, besides -grad p and the viscous term, exactly :func:`body_force`:

    b = -(1 - Theta_l) rho_l g_vec + f          [N/m^3]

(zero without bubbles; with Theta_l = 1 in one-/two-way it is just f).

Checks: Theta_l below ``theta_min`` raises :class:`~ufvm.errors.VolumeFractionError` naming
the cell and the bubbles that fill it; a kernel too narrow for the mesh raises
:class:`~ufvm.coupling.kernel.KernelWidthError` naming the bubble.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ufvm.bubbles.cloud import ACTIVE, STUCK_WALL
from ufvm.coupling.kernel import GaussianKernel, KernelWeights
from ufvm.errors import VolumeFractionError
from ufvm.registry import Registry

COUPLING: Registry[type] = Registry("coupling")

THETA_MIN = 0.5  # default lower bound of Theta_l (docs/decisions.md "Coupling: Theta_l bound")


@dataclass
class CouplingFields:
    """What a coupling mode hands the flow solver for one step."""

    theta: np.ndarray  # (n_cells,) Theta_l at the theta positions
    f: np.ndarray  # (n_cells, 3) reaction force density [N/m^3]
    weights_theta: KernelWeights | None = None
    weights_force: KernelWeights | None = None
    theta_min: float = 1.0  # smallest Theta_l found
    displaced_volume: float = 0.0  # sum_c V_c (1 - Theta_l) = sum of V_b (active + stuck)
    total_force: np.ndarray = field(default_factory=lambda: np.zeros(3))  # sum_c V_c f [N]


def body_force(mesh, theta, f, rho_l: float, g_vec) -> np.ndarray:
    """The force density [N/m^3] the flow solver adds to the momentum equation (besides
    -grad p of the dynamic pressure and the viscous term): -(1 - Theta_l) rho_l g_vec + f.

    ``theta`` (n,) liquid fraction, ``f`` (n, 3) from a coupling mode, ``g_vec`` the gravity
    vector (e.g. (0, -9.81, 0)).  For one-/two-way coupling theta = 1 and this is f.
    """
    theta = np.asarray(theta, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    n = mesh.n_cells
    if theta.shape != (n,) or f.shape != (n, 3):
        raise ValueError(f"body_force: theta {theta.shape} / f {f.shape} do not match {n} cells")
    g = np.asarray(g_vec, dtype=np.float64).reshape(3)
    return f - ((1.0 - theta) * rho_l)[:, None] * g[None, :]


class CouplingMode:
    """Base class; subclasses set ``volumetric`` (Theta_l from A.11) and ``two_way``
    (reaction force eq. 13)."""

    name = ""
    volumetric = False
    two_way = False
    doc = ""

    def __init__(self, mesh, kernel: GaussianKernel | None = None, *, theta_min: float = THETA_MIN,
                 theta_clip: float = 0.0, **kernel_kw):
        """``kernel``: a prepared :class:`GaussianKernel` (or built from ``kernel_kw``:
        width, unit, cutoff, min_ratio, taper).  ``theta_min``: Theta_l below it raises
        VolumeFractionError (0 disables).  ``theta_clip``: optional lower clip of Theta_l
        applied after the check (0 = none; a clip breaks sum V (1 - Theta) = sum V_b)."""
        self.mesh = mesh
        self._kernel = kernel
        self._kernel_kw = kernel_kw
        self.theta_min = float(theta_min)
        self.theta_clip = float(theta_clip)

    @property
    def kernel(self) -> GaussianKernel:
        if self._kernel is None:
            self._kernel = GaussianKernel(self.mesh, **self._kernel_kw)
        return self._kernel

    # -- the two fields ---------------------------------------------------------------
    @staticmethod
    def occupies(cloud) -> np.ndarray:
        """Bubbles whose volume is in Theta_l: active and stuck on a wall (still in the
        liquid; dropping them would put a spurious -rho_l V_b / dt into the A.5 source)."""
        return (cloud.status == ACTIVE) | (cloud.status == STUCK_WALL)

    def _force_rows(self, cloud) -> np.ndarray:
        r = cloud.reaction()
        return cloud.active | np.any(r != 0.0, axis=1)

    def _weights(self, cloud, rows, x=None) -> KernelWeights:
        xx = cloud.x[rows] if x is None else np.asarray(x, dtype=np.float64)[rows]
        cells = cloud.cell[rows] if x is None else None
        return self.kernel.weights(xx, d=cloud.d[rows], cells=cells, ids=cloud.id[rows], rows=rows)

    def _scatter(self, W: KernelWeights, q) -> np.ndarray:
        """sum_b w_bc q_b per cell (over MPI ranks: every rank's bubbles, ufvm.parallel.simulation)."""
        return W.scatter(q)

    def theta_from(self, W: KernelWeights, cloud, step=None, time=None) -> np.ndarray:
        """Theta_l = 1 - sum_b V_b w_bc / V_c over the occupying bubbles among W's rows."""
        vb = np.where(self.occupies(cloud)[W.rows], cloud.volume[W.rows], 0.0)
        theta = 1.0 - self._scatter(W, vb) / self.mesh.cell_volume
        self.check_theta(theta, W, cloud, step=step, time=time)
        if self.theta_clip > 0:
            theta = np.maximum(theta, self.theta_clip)
        return theta

    def force_from(self, W: KernelWeights, cloud) -> np.ndarray:
        """f_c = sum_b w_bc R_b / V_c with R_b = cloud.reaction() (eq. 13)."""
        R = cloud.reaction()[W.rows]
        return self._scatter(W, R) / self.mesh.cell_volume[:, None]

    def theta(self, cloud, x=None, *, step=None, time=None) -> np.ndarray:
        """Theta_l (n_cells,) with the active and wall-stuck bubbles at ``x`` (default cloud.x)."""
        if not self.volumetric:
            return np.ones(self.mesh.n_cells)
        W = self._weights(cloud, np.flatnonzero(self.occupies(cloud)), x)
        return self.theta_from(W, cloud, step, time)

    def force_density(self, cloud, x=None) -> np.ndarray:
        """f (n_cells, 3) [N/m^3] from cloud.force_avg, distributed at ``x`` (default
        cloud.x; the loop may pass the mid-interval positions, see :meth:`evaluate`)."""
        if not self.two_way:
            return np.zeros((self.mesh.n_cells, 3))
        W = self._weights(cloud, np.flatnonzero(self._force_rows(cloud)), x)
        return self.force_from(W, cloud)

    @staticmethod
    def snapshot(cloud):
        """(ids, positions) copy of the cloud, taken before Step 1 and passed back to
        :meth:`evaluate` as ``start`` to distribute f at the mid-interval positions."""
        return cloud.id.copy(), cloud.x.copy()

    def mid_positions(self, cloud, start) -> np.ndarray:
        """(n_cloud, 3): midpoint between the ``start`` snapshot and cloud.x (periodic
        minimal image), matched by bubble id; bubbles not in the snapshot (injected during
        the interval) keep cloud.x."""
        ids0, x0 = start
        if len(ids0) == 0 or cloud.n == 0:
            return cloud.x.copy()
        if len(ids0) == cloud.n and np.array_equal(ids0, cloud.id):
            return self.kernel.midpoint(x0, cloud.x)  # the same bubbles in the same rows
        xs = cloud.x.copy()
        order = np.argsort(ids0, kind="stable")
        k = np.searchsorted(ids0[order], cloud.id)
        k = np.minimum(k, len(ids0) - 1)
        hit = ids0[order][k] == cloud.id
        xs[hit] = x0[order][k[hit]]
        return np.where(hit[:, None], self.kernel.midpoint(xs, cloud.x), cloud.x)

    def evaluate(self, cloud, x_theta=None, x_force=None, *, start=None, step=None,
                 time=None) -> CouplingFields:
        """Theta_l with the bubbles at ``x_theta`` and f distributed at ``x_force`` (each
        (n_cloud, 3), default cloud.x; one kernel evaluation when both are the default).
        ``start`` (a :meth:`snapshot` from before the bubble advance) sets x_force to the
        mid-interval positions, the second-order location of the interval-averaged forces.

        Rows used: Theta_l - the active and wall-stuck bubbles (:meth:`occupies`); f - the
        active bubbles and those with a
        non-zero force average (a bubble that left during the last advance still returns
        the momentum it exchanged before it left, at its exit point)."""
        n = self.mesh.n_cells
        out = CouplingFields(theta=np.ones(n), f=np.zeros((n, 3)))
        if not (self.volumetric or self.two_way):
            return out
        if start is not None and self.two_way:
            x_force = self.mid_positions(cloud, start)
        frows = np.flatnonzero(self._force_rows(cloud)) if self.two_way else np.zeros(0, np.int64)
        trows = np.flatnonzero(self.occupies(cloud)) if self.volumetric else np.zeros(0, np.int64)
        shared = x_theta is None and x_force is None
        if shared:
            rows = np.union1d(frows, trows)
            W = self._weights(cloud, rows)
            Wt = W if self.volumetric else None
            Wf = W if self.two_way else None
        else:
            Wt = self._weights(cloud, trows, x_theta) if self.volumetric else None
            Wf = self._weights(cloud, frows, x_force) if self.two_way else None
        if Wt is not None:
            out.theta = self.theta_from(Wt, cloud, step, time)
            out.theta_min = float(out.theta.min()) if n else 1.0
            out.displaced_volume = float(np.sum(self.mesh.cell_volume * (1.0 - out.theta)))  # no BLAS
            out.weights_theta = Wt
        if Wf is not None:
            out.f = self.force_from(Wf, cloud)
            out.total_force = np.einsum("i,ij->j", self.mesh.cell_volume, out.f)
            out.weights_force = Wf
        return out

    # -- checks -----------------------------------------------------------------------
    def check_theta(self, theta, W: KernelWeights, cloud, step=None, time=None):
        """VolumeFractionError when min Theta_l < theta_min, naming the cell and the bubbles
        that fill it (largest contributions first)."""
        if self.theta_min <= 0 or theta.size == 0:
            return
        c = int(np.argmin(theta))
        if not theta[c] < self.theta_min:
            return
        ent = np.flatnonzero(W.cell == c)
        rows = W.row_of_entry()[ent]
        vb = cloud.volume[W.rows[rows]] * W.w[ent]
        order = np.argsort(-vb)[:3]
        who = "; ".join(
            f"bubble id {int(cloud.id[W.rows[rows[j]]])} at ("
            + ", ".join(f"{v:.6g}" for v in W.x[rows[j]])
            + f") m, d_b = {cloud.d[W.rows[rows[j]]]:.4g} m, sigma = {W.sigma[rows[j]]:.4g} m "
            f"({100 * vb[j] / (self.mesh.cell_volume[c] * (1 - theta[c])):.0f} %)"
            for j in order)
        err = VolumeFractionError(
            f"liquid volume fraction Theta_l = {theta[c]:.4g} in cell {c} is below theta_min = "
            f"{self.theta_min:g} (eq. A.11; {int(np.sum(theta < self.theta_min))} cell(s) below); "
            f"filled by {who}. Widen the kernel (bubbles.kernel_width) or lower the bound "
            f"(monitors.theta_l_min)",
            step=step, time=time, index=c, location=self.mesh.cell_centroid[c],
            quantity="theta_l", value=float(theta[c]))
        err.bubble_ids = [int(cloud.id[W.rows[rows[j]]]) for j in order]
        raise err

    def describe(self) -> str:
        k = f"; {self.kernel.describe()}" if (self.volumetric or self.two_way) else ""
        return f"coupling {self.name}: {self.doc}{k}"


@COUPLING.register("one-way")
class OneWay(CouplingMode):
    name = "one-way"
    doc = "passive bubbles, Theta_l = 1, no reaction force"


@COUPLING.register("two-way")
class TwoWay(CouplingMode):
    name = "two-way"
    two_way = True
    doc = "point bubbles, Theta_l = 1, reaction force eq. 13"


@COUPLING.register("volumetric")
class Volumetric(CouplingMode):
    name = "volumetric"
    two_way = True
    volumetric = True
    doc = "Theta_l = 1 - sum V_b G (A.11) and reaction force eq. 13"


def make_coupling(name: str, mesh, **kw) -> CouplingMode:
    """``COUPLING.get(name)(mesh, **kw)``: kw = kernel or width/unit/cutoff/min_ratio/taper,
    theta_min, theta_clip."""
    return COUPLING.get(name)(mesh, **kw)
