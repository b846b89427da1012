"""A case over MPI ranks: ``mpirun -n N ufvm run CASE.toml`` (issue 19).

:class:`ParallelSimulation` is :class:`ufvm.loop.Simulation` on a rank's share of the mesh: the
flow is a :class:`~ufvm.parallel.dsolver.PartitionedFlowSolver`; the bubbles are owned by the
rank of their cell and migrate after every advance (``ufvm.parallel.bubbles``); the coupling's
kernel sums (eqs 11-15, A.9-A.11) are taken on the whole mesh and added over the ranks
(:class:`ParallelCoupling`); the momentum budget adds its bubble terms over the ranks.  Its
``state()`` is the whole mesh's, in the serial checkpoint layout, so a checkpoint restarts on
any number of ranks (1 included) and a serial checkpoint restarts here.

The run plugins that write files (checkpoints, the VTK series, the last good state of a
rejected step) write from rank 0, the fields as one ``.vtu`` piece per rank under a ``.pvtu``;
the decisions every rank must take alike (a monitor's rejection, a signal's stop, a volume
fraction below the limit) are agreed over the ranks first, so that every rank raises the same
error and the run ends cleanly.  An error that only one rank meets (a bubble beyond the halo)
cannot be agreed: that rank prints it and aborts the job (``MPI_Abort``): checkpoints already
written stay.

Bounds (tests/unit/test_mpi.py, docs/parallel.md): the global sums are added in another order
(and the momentum system's Krylov iterates differ), so the results equal the serial run's to
round-off, not bitwise.
"""

from __future__ import annotations

import copy
import logging
from pathlib import Path

import numpy as np

from ufvm.errors import UfvmError
from ufvm.loop import Simulation
from ufvm.parallel.reduce import allmax, allmin, allsum, allsum_int, anyrank

log = logging.getLogger("ufvm.parallel")


def agreed(comm, err: BaseException | None) -> BaseException | None:
    """The error one or more ranks met (the lowest rank's; among several, the longest message,
    i.e. the one that names most), the same on every rank, marked ``collective``; None when
    no rank had one."""
    errs = comm.allgather(err)
    got = [e for e in errs if e is not None]
    if not got:
        return None
    e = max(got, key=lambda x: len(str(x)))
    e.collective = True
    return e


def on_root_first(comm, fn):
    """``fn()`` on rank 0, then (when it succeeded) on the other ranks: e.g. a mesh that rank 0
    builds into the cache and the others then read.  An error of rank 0 is raised on every rank."""
    err, out = None, None
    if comm.rank == 0:
        try:
            out = fn()
        except Exception as e:  # handed to the other ranks, then raised everywhere
            err = e
    err = comm.bcast(err, root=0)
    if err is not None:
        err.collective = True
        raise err
    return out if comm.rank == 0 else fn()


class _RankSums:
    """Mixed into a coupling mode's class over MPI ranks: the kernel sums of every rank's bubbles
    added (one allreduce of a whole-mesh array each), and a volume fraction below the limit
    agreed over the ranks (the rank whose bubbles fill the cell names them)."""

    comm = None

    def _scatter(self, W, q):
        from mpi4py import MPI

        part = np.ascontiguousarray(super()._scatter(W, q))
        total = np.empty_like(part)
        self.comm.Allreduce(part, total, op=MPI.SUM)
        return total

    def check_theta(self, theta, W, cloud, step=None, time=None):
        err = None
        try:
            super().check_theta(theta, W, cloud, step=step, time=time)
        except UfvmError as e:
            err = e
        err = agreed(self.comm, err)
        if err is not None:
            raise err


class ParallelCoupling:
    """A coupling mode (``ufvm.coupling.modes``) over the ranks: each rank distributes the
    volume and reaction of its bubbles with the kernel on the whole mesh (the mode's own
    ``evaluate``, its sums added over the ranks by :class:`_RankSums`), and keeps its cells."""

    def __init__(self, sim: "ParallelSimulation", mode):
        self.sim = sim
        mode.__class__ = type(f"Ranks{type(mode).__name__}", (_RankSums, type(mode)), {})
        mode.comm = sim.comm
        self.mode = mode

    def __getattr__(self, name):  # name, volumetric, two_way, kernel, describe(), ...
        return getattr(self.mode, name)

    def snapshot(self, cloud):
        """The (ids, positions) of every rank's bubbles before the advance: a bubble that
        migrates during it finds its start position on its new rank (the reaction is spread
        at the mid-interval point, ``CouplingMode.mid_positions``)."""
        parts = self.sim.comm.allgather(self.mode.snapshot(cloud))
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def evaluate(self, cloud, x_theta=None, x_force=None, *, start=None, step=None, time=None):
        """The mode's fields for this rank's cells, from every rank's bubbles."""
        g = copy.copy(cloud)  # the cloud with its cells as global ids: the kernel's mesh is the whole one
        lid = self.sim.solver.plan.local_ids
        g.cell = np.where(cloud.cell >= 0, lid[np.clip(cloud.cell, 0, None)], -1)
        out = self.mode.evaluate(g, x_theta, x_force, start=start, step=step, time=time)
        out.theta = out.theta[lid]
        out.f = out.f[lid]
        return out


def _budget_class():
    from ufvm.diagnostics.momentum import MomentumBudget, bubble_momentum

    class ParallelBudget(MomentumBudget):
        """The momentum budget with its bubble terms added over the ranks (the liquid's sums
        are the partitioned solver's, already global)."""

        def bubbles(self):
            return self.sim.allsum(bubble_momentum(self.sim.cloud))

        def after_bubbles(self, interval):
            before = {k: v.copy() for k, v in self.acc.items()}
            super().after_bubbles(interval)
            keys = sorted(self.acc)
            delta = self.sim.allsum(np.array([self.acc[k] - before[k] for k in keys]))
            for k, d in zip(keys, delta):
                self.acc[k] = before[k] + d

    return ParallelBudget


#: halo layers with bubbles: the fields a bubble samples (A.8-like second-order interpolation:
#: a cell's gradient of curl u and of Du/Dt reaches two face layers further) equal the serial
#: ones in the owned cells and the first L - 2 halo layers (measured: layer 3 of 4 differs by 0.25
#: in curl u); a sub-step near a tet edge crosses up to three face layers (tests/unit/mpi/
#: bubbles_check.py), and a bubble starts each advance in an owned cell: 4
BUBBLE_HALO_LAYERS = 4


class _Reduce:
    def __init__(self, comm):
        self.comm = comm

    def min(self, v: float) -> float:
        return allmin(self.comm, v)

    def any(self, flag: bool) -> bool:
        return anyrank(self.comm, flag)


class ParallelSimulation(Simulation):
    """``ParallelSimulation(case, out_dir, comm, method="metis", halo_layers=None)``: this
    rank's share of the case.  ``halo_layers`` default: 3 with bubbles (a sub-cell move near
    an edge of a tet crosses three face layers), else 2."""

    def __init__(self, case: dict, out_dir=None, comm=None, method: str = "metis", halo_layers: int | None = None):
        if comm is None:
            from mpi4py import MPI

            comm = MPI.COMM_WORLD
        self.comm = comm
        self.method = method
        self.halo_layers = int(halo_layers or (BUBBLE_HALO_LAYERS if case["bubbles"]["enabled"] else 2))
        super().__init__(case, out_dir)

    @property
    def plan(self):
        """This rank's halo plan (local numbering: owned cells first)."""
        return self.solver.plan

    @property
    def part(self):
        """The rank of every cell of the whole mesh."""
        return self.solver.part

    @property
    def bubble_reduce(self):
        """The adaptive bubble sub-step taken over every rank's bubbles (the serial sub-step)."""
        return _Reduce(self.comm)

    # ---- extension points of Simulation --------------------------------------------------
    def _load_mesh(self, case):
        from ufvm.case.loader import load_case_mesh

        self.global_mesh = on_root_first(self.comm, lambda: load_case_mesh(case, self.out_dir))
        return self.global_mesh

    def _make_solver(self, **kw):
        from ufvm.parallel.dsolver import PartitionedFlowSolver

        return PartitionedFlowSolver(self.comm, self.global_mesh, self.rho_l, self.mu_l, method=self.method,
                                     halo_layers=self.halo_layers, **kw)

    def _make_budget(self):
        return _budget_class()(self)

    def _make_coupling(self, name, **kw):
        from ufvm.coupling.modes import make_coupling

        return ParallelCoupling(self, make_coupling(name, self.global_mesh, **kw))

    def _owns_release(self, x, t_rel):
        """The rank of the cell a bubble is released in releases it (every rank draws the same
        release points).  A point outside the mesh: every rank goes on, so that every rank
        raises the serial error."""
        if getattr(self, "_gtracker", None) is None:
            from ufvm.bubbles.search import CellTracker

            self._gtracker = CellTracker(self.global_mesh)
        cells, _, inside = self._gtracker.locate(np.atleast_2d(x))
        if not inside.all():
            return True
        return bool(self.part[int(cells[0])] == self.comm.rank)

    def _advance_bubbles(self, t0, t1):
        from ufvm.parallel.bubbles import migrate

        err = None
        try:
            super()._advance_bubbles(t0, t1)
        except UfvmError as e:  # e.g. a release point outside the mesh: met by every rank
            err = e
        err = agreed(self.comm, err)
        if err is not None:
            raise err
        c = self.cloud
        act = (c.status == 0) & (c.cell >= 0)
        if act.any():  # how deep into the halo the bubbles went (exact fields: layers <= L - 2)
            deepest = int(self._halo_depth()[c.cell[act]].max())
            if deepest > getattr(self, "deepest_halo_layer", 0):
                self.deepest_halo_layer = deepest
                if deepest > self.halo_layers - 2:
                    log.warning("a bubble reached halo layer %d of %d on rank %d: the fields it sampled there are "
                                "not the serial ones (reduce time.dt)", deepest, self.halo_layers, self.comm.rank)
        self.cloud, sent = migrate(self.comm, self.plan, self.part, self.cloud)
        self.migrated = getattr(self, "migrated", 0) + sent

    def _halo_depth(self) -> np.ndarray:
        """The halo layer of every local cell (0: owned)."""
        if getattr(self, "_depth", None) is None:
            from ufvm.parallel.partition import halo_layers

            d = np.zeros(self.plan.n_local, np.int64)
            for k, layer in enumerate(halo_layers(self.global_mesh, self.part, self.comm.rank, self.halo_layers), 1):
                d[self.plan.to_local(np.asarray(layer, np.int64))] = k
            self._depth = d
        return self._depth

    def _buoyancy(self, theta):
        no = self.plan.n_owned
        return -self.rho_l * float(self.allsum(np.sum(self.mesh.cell_volume[:no] * (1.0 - theta[:no])))) * self.g

    # ---- sums over the ranks ----------------------------------------------------------
    def allsum(self, a):
        return allsum(self.comm, a)

    def allmax(self, v: float) -> float:
        return allmax(self.comm, v)

    # ---- the whole mesh's state (serial layout) ----------------------------------------
    def local_state(self) -> dict:
        """This rank's state (local numbering): cheap, kept before each monitored step."""
        return super().state()

    def globalize(self, st: dict) -> dict:
        """A :meth:`local_state` in the serial layout (collective)."""
        from ufvm.parallel.bubbles import gather_cloud

        out = dict(st)
        out["flow"] = self.solver.global_state(st["flow"])
        if "bubbles" in st:
            import json

            from ufvm.bubbles.cloud import BubbleCloud

            b = dict(st["bubbles"])
            c = BubbleCloud.from_state(b)
            counts = c.counts
            g = gather_cloud(self.comm, self.plan, c)
            tot = self._total_counts(counts)
            b.update({"x": g.x, "u": g.u, "d": g.d, "rho": g.rho, "cell": g.cell, "status": g.status, "id": g.id,
                      "force_avg": g.force_avg_array(),
                      "counts": np.frombuffer(json.dumps(tot).encode(), np.uint8)})
            out["bubbles"] = b
        for key in ("levels", "prev_level"):
            if key in st:
                out[key] = self.solver.globalize(dict(st[key]))
        return out

    def _total_counts(self, counts: dict) -> dict:
        """The cloud's tallies (removed, stuck, lost, wrapped) added over the ranks."""
        tot: dict = {}
        for cnt in self.comm.allgather(dict(counts)):
            for k, v in cnt.items():
                tot[k] = tot.get(k, 0) + int(v)
        return tot

    def state(self) -> dict:
        return self.globalize(self.local_state())

    def set_state(self, st: dict):
        import json

        from ufvm.bubbles.cloud import BubbleCloud
        from ufvm.parallel.bubbles import owned_cloud

        loc = dict(st)
        loc["flow"] = self.solver._localize({k: (np.asarray(v) if k not in ("t", "nstep", "last_dt") and not
                                                 k.startswith("bc:") else v) for k, v in st["flow"].items()}, flip=True)
        lm, gm = self.mesh, self.global_mesh
        for name in [k for k in st["flow"] if k.startswith("bc:")]:
            pname = name.split(":")[1]
            a, b = lm.patch_slices[pname]
            ga, _ = gm.patch_slices[pname]
            loc["flow"][name] = np.asarray(st["flow"][name])[self.solver.gface[a:b] - ga]
        if "bubbles" in st and self.cloud is not None:
            b = dict(st["bubbles"])
            c = BubbleCloud.from_state(b)
            gcell = np.asarray(c.cell, np.int64)
            # a bubble without a cell (it left the domain) stays with rank 0
            home = np.where(gcell >= 0, gcell, int(np.flatnonzero(self.part == 0)[0]))
            mine = owned_cloud(c, home, self.plan, self.part)
            mine.cell[np.isin(mine.id, c.id[gcell < 0])] = -1
            counts = c.counts if self.comm.rank == 0 else {k: 0 for k in c.counts}
            b.update({"x": mine.x, "u": mine.u, "d": mine.d, "rho": mine.rho, "cell": mine.cell,
                      "status": mine.status, "id": mine.id, "force_avg": mine.force_avg_array(),
                      "counts": np.frombuffer(json.dumps(counts).encode(), np.uint8)})
            loc["bubbles"] = b
        for key in ("levels", "prev_level"):
            if key in st:
                loc[key] = self.solver.localize(dict(st[key]))
        super().set_state(loc)
        self.solver._refresh()

    # ---- monitors: each rank checks its own cells (named by their global ids) and bubbles
    def monitor_state(self):
        from dataclasses import replace
        from types import SimpleNamespace

        st = super().monitor_state()
        no, n = self.plan.n_owned, self.mesh.n_cells
        fields = {k: (np.asarray(v)[:no] if np.ndim(v) and np.shape(v)[0] == n else v) for k, v in st.fields.items()}
        m = self.mesh
        view = SimpleNamespace(n_cells=no, cell_centroid=np.asarray(m.cell_centroid)[:no],
                               cell_volume=np.asarray(m.cell_volume)[:no])
        ids = {"cell": self.plan.owned}
        if self.cloud is not None and self.cloud.n:
            ids["bubble"] = self.cloud.id
        return replace(st, mesh=view, fields=fields, ids=ids)

    # ---- summary and diagnostics over the ranks ------------------------------------------
    def summary(self) -> dict:
        from ufvm.diagnostics.vortex import vorticity

        out = super().summary()  # the partitioned solver's energy and momentum are global already
        no = self.plan.n_owned
        s = self.solver
        out["cells"] = int(self.global_mesh.n_cells)
        out["mesh"] = self.global_mesh.name
        out["max_velocity"] = self.allmax(np.sqrt((s.u[:no] ** 2).sum(1)).max(initial=0.0))
        out["max_abs_vorticity_z"] = self.allmax(np.abs(vorticity(s)[:no, 2]).max(initial=0.0))
        out["max_continuity_residual"] = self.allmax(self.stats["continuity_residual"])
        cells_steps = max(1, self.global_mesh.n_cells * max(1, self.step_no))
        out["time_per_cell_step_s"] = self.stats["timings"]["flow_total"] / cells_steps
        out["ranks"] = int(self.comm.size)
        import resource

        out["peak_memory_mb"] = self.comm.allgather(round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1))
        out["partition"] = {"method": self.method, "halo_layers": self.halo_layers,
                            "owned_cells": self.comm.allgather(int(no)),
                            "bubbles_migrated": allsum_int(self.comm, getattr(self, "migrated", 0)),
                            "deepest_halo_layer_of_a_bubble": int(self.allmax(getattr(self, "deepest_halo_layer", 0)))}
        if self.cloud is not None:
            from ufvm.parallel.bubbles import gather_cloud

            g = gather_cloud(self.comm, self.plan, self.cloud)
            tot = self._total_counts(self.cloud.counts)
            out["bubbles"].update({"n": int(g.n), "active": int((g.status == 0).sum()), "counts": tot,
                                   "x": g.x.tolist(), "u": g.u.tolist(), "diameter": g.d.tolist()})
            if self.coupling.volumetric:
                out["theta_l_min"] = -self.allmax(-float(s.theta[:no].min(initial=1.0)))
                out["displaced_volume"] = float(self.allsum(np.sum(self.mesh.cell_volume[:no] * (1 - s.theta[:no]))))
        return out

    def bubble_data(self):
        """The whole cloud on every rank (rank 0 writes it)."""
        if self.cloud is None:
            return None
        from ufvm.parallel.bubbles import gather_cloud

        c = gather_cloud(self.comm, self.plan, self.cloud)
        if c.n == 0:
            return None
        return {"x": c.x, "velocity": c.u, "diameter": c.d, "id": c.id, "status": c.status.astype(np.int32),
                "cell": c.cell}
