"""``ufvm run`` over MPI ranks: the run plugins made rank-aware, and :func:`run_case`, the
parallel twin of :func:`ufvm.loop.run_case` (which the CLI calls on every rank; docs/parallel.md).

Every rank runs the same driver loop (:class:`ufvm.driver.Driver`) over its share of the case
(:class:`~ufvm.parallel.simulation.ParallelSimulation`).  The plugins:

* :class:`ParallelMonitors`: each rank checks its cells and bubbles; the first rejection is
  agreed over the ranks, the last good state (kept per rank, in local numbering) is written in
  the serial layout by rank 0, and every rank raises the same DivergenceError;
* :class:`ParallelCheckpoints`: the whole state gathered (collective), written by rank 0 in the
  serial layout (a restart works on any number of ranks);
* :class:`ParallelVTK`: one ``.vtu`` piece per rank under a ``.pvtu`` (fields), the whole cloud
  as one ``.vtp`` (bubbles), both series in the usual ``fields.pvd`` / ``bubbles.pvd``;
* :class:`ParallelSignalStop`: a SIGTERM seen by any rank stops every rank after the same step;
* the step log and the progress bar on rank 0 (the bar's CFL is a reduction all ranks take).
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import numpy as np

from ufvm.errors import DivergenceError, FeatureUnavailable, Interrupted, UfvmError
from ufvm.plugins import Checkpoints, MonitorGuard, ProgressBar, SignalStop, StepLog, VTKOutput

log = logging.getLogger("ufvm.loop")


class ParallelMonitors(MonitorGuard):
    def before_step(self, drv):
        sim = drv.sim
        self.good = (sim.local_state(), sim.step_no, sim.t) if len(sim.monitors) else None

    def after_step(self, drv):
        from ufvm.parallel.simulation import agreed

        sim = drv.sim
        err = None
        try:
            sim.monitors(sim.monitor_state())
        except DivergenceError as e:
            err = e
        err = agreed(sim.comm, err)
        if err is None:
            return
        err.summary = sim.summary()
        if self.good is not None and self.ck is not None:
            g = self.good
            last_good = self.ck.write_state(sim.globalize(g[0]), g[1], g[2], keep=None,
                                            extra={"note": f"last good state before: {err}"})
            if sim.comm.rank == 0:
                log.error("stopped: %s; last good state written to %s", err, last_good, extra={"file_only": True})
            err.summary["last_good_checkpoint"] = str(last_good)
        raise err


class ParallelCheckpoints(Checkpoints):
    """Rank 0 writes (the state is gathered by every rank before); every rank gets the path."""

    def __init__(self, comm, *a, **kw):
        super().__init__(*a, **kw)
        self.comm = comm

    def write_state(self, st, step, t, keep="default", extra=None):
        path, err = None, None
        if self.comm.rank == 0:
            try:
                path = super().write_state(st, step, t, keep=keep, extra=extra)
            except Exception as e:  # e.g. a full disk: raised on every rank
                err = e
        path, err = self.comm.bcast((path, err), root=0)
        if err is not None:
            err.collective = True
            raise err
        return path


class _ParallelSeries:
    """VTKSeries' contract over the ranks (``write``, ``drop_step``, ``truncate_after``)."""

    def __init__(self, comm, out_dir, sim, resume: bool):
        from ufvm.io.vtk import PVDWriter
        from ufvm.parallel.pvtu import owned_view

        self.comm = comm
        self.out_dir = Path(out_dir)
        self.no = sim.plan.n_owned
        self.view = owned_view(sim.mesh, self.no)
        self.gids = sim.plan.owned
        if comm.rank == 0:
            self.fields = PVDWriter(self.out_dir / "fields.pvd", resume=resume)
            self.bubbles = PVDWriter(self.out_dir / "bubbles.pvd", resume=resume)
        comm.Barrier()

    def write(self, step, t, cell_data=None, bubbles=None):
        from ufvm.io.vtk import write_vtp
        from ufvm.parallel.pvtu import write_pvtu

        vtk = self.out_dir / "vtk"
        if self.comm.rank == 0:
            vtk.mkdir(parents=True, exist_ok=True)
        self.comm.Barrier()
        if cell_data is not None:
            data = {k: np.asarray(v)[: self.no] for k, v in cell_data.items()}
            p = write_pvtu(self.comm, vtk / f"fields_{step:08d}.pvtu", self.view, data, self.gids, time=t)
            if self.comm.rank == 0:
                self.fields.add(t, p)
        if bubbles is not None and self.comm.rank == 0:
            data = dict(bubbles)
            x = data.pop("x")
            self.bubbles.add(t, write_vtp(vtk / f"bubbles_{step:08d}.vtp", x, data, time=t))

    def drop_step(self, step):
        if self.comm.rank == 0:
            vtk = self.out_dir / "vtk"
            for pvd, name in ((self.fields, f"fields_{step:08d}.pvtu"), (self.bubbles, f"bubbles_{step:08d}.vtp")):
                rel = f"vtk/{name}"
                if any(e[2] == rel for e in pvd.entries):
                    pvd.entries = [e for e in pvd.entries if e[2] != rel]
                    pvd.write()
            for f in [*vtk.glob(f"fields_{step:08d}*"), *vtk.glob(f"bubbles_{step:08d}.vtp")]:
                f.unlink()
        self.comm.Barrier()

    def truncate_after(self, t):
        if self.comm.rank == 0:
            self.fields.truncate_after(t)
            self.bubbles.truncate_after(t)


class ParallelVTK(VTKOutput):
    def __init__(self, comm, *a, **kw):
        super().__init__(*a, **kw)
        self.comm = comm

    def _series(self, sim):
        return _ParallelSeries(self.comm, self.out_dir, sim, resume=self.restart)


class ParallelSignalStop(SignalStop):
    def after_step(self, drv):
        from ufvm.parallel.reduce import anyrank

        sim = drv.sim
        if not anyrank(sim.comm, bool(self.flag) if self.flag is not None else False):
            return
        p = self.ck.write(drv)
        err = Interrupted(f"stopped by a signal at step {sim.step_no}, t = {sim.t:.6g} s; checkpoint {p}")
        err.summary = sim.summary()
        err.collective = True
        raise err


class _RootStepLog(StepLog):
    def __init__(self, comm, every):
        super().__init__(every)
        self.comm = comm

    def after_step(self, drv):
        if self.comm.rank == 0:
            super().after_step(drv)

    def finish(self, drv):
        if self.comm.rank == 0:
            super().finish(drv)


class _RootProgress(ProgressBar):
    """The bar on rank 0; when it shows (a terminal), every rank takes the CFL reduction."""

    def __init__(self, comm, desc):
        super().__init__(desc)
        self.comm = comm
        self.shows = False

    def start(self, drv):
        if self.comm.rank == 0:
            super().start(drv)
            from ufvm.progress import _Quiet

            self.shows = self.bar is not None and type(self.bar) is not _Quiet
        self.shows = self.comm.bcast(self.shows, root=0)

    def after_step(self, drv):
        cfl = drv.sim.solver.cfl(drv.dt) if self.shows else None
        if self.comm.rank == 0 and self.bar is not None:
            post = {"step": drv.sim.step_no, "dt": float(drv.dt)}
            if cfl is not None:
                post["CFL"] = float(cfl)
            self.bar.advance_to(drv.sim.t, **post)

    def close(self, drv):
        if self.comm.rank == 0:
            super().close(drv)


def parallel_plugins(sim, case: dict, out_dir: Path, restart=None, case_hash: str | None = None, stop=None) -> list:
    """:func:`ufvm.loop.run_plugins`' list, rank-aware."""
    from ufvm.case.loader import hashed_view

    comm = sim.comm
    o, ck = case["output"], case["checkpoint"]
    cks = ParallelCheckpoints(comm, out_dir / "checkpoints", case_hash=case_hash, every_steps=ck["every_steps"],
                              keep=ck["keep"], case_view=hashed_view(case))
    plugins = [ParallelMonitors(cks), _RootStepLog(comm, o.get("log_every", 100)),
               _RootProgress(comm, case["case"]["name"] or "run")]
    if o["vtk"]:
        plugins.append(ParallelVTK(comm, out_dir, o["every_steps"], o["every_time"], restart=restart is not None))
    plugins += [cks, ParallelSignalStop(cks, stop)]
    return plugins


def _abort(comm, e: BaseException):
    """An error only this rank met: the others wait in a collective call; say it and end the
    job (checkpoints already written stay)."""
    sys.stderr.write(f"ufvm: rank {comm.rank} of {comm.size}: {type(e).__name__}: {e}; aborting the MPI job\n")
    sys.stderr.flush()
    comm.Abort(1)


def run_case(case: dict, out_dir, restart=None, stop=None, comm=None) -> dict:
    """Run a validated case over the ranks of ``comm`` (default COMM_WORLD): every rank calls
    it; rank 0's return value is the run's summary (every rank gets the same dict)."""
    from mpi4py import MPI

    from ufvm.case.loader import case_hash
    from ufvm.driver import Driver
    from ufvm.parallel.simulation import ParallelSimulation, agreed

    comm = MPI.COMM_WORLD if comm is None else comm
    out_dir = Path(out_dir)
    try:
        refuse = None
        if case["flow"]["mode"] == "analytic":
            refuse = FeatureUnavailable("flow.mode = \"analytic\" has no mesh to partition: run it without mpirun")
        elif case.get("plugins"):
            names = ", ".join(str(p.get("type")) for p in case["plugins"])
            refuse = FeatureUnavailable(f"the case's [[plugins]] ({names}) do not run over MPI yet: run it without "
                                        "mpirun (docs/parallel.md)")
        if refuse is not None:  # the same on every rank
            refuse.collective = True
            raise refuse
        err, sim = None, None
        try:
            sim = ParallelSimulation(case, out_dir, comm)
        except UfvmError as e:
            err = e
        err = agreed(comm, err)
        if err is not None:
            raise err
        h = case_hash(case)
        if restart is not None:
            from ufvm.case.loader import hashed_view
            from ufvm.io import checkpoint

            st, meta = checkpoint.read(restart, case_hash=h, case_view=hashed_view(case))
            checkpoint.restore_state(sim, st, restart)
            if comm.rank == 0:
                log.info("restarted from %s at step %d, t = %.6g s (%d ranks)", restart, sim.step_no, sim.t,
                         comm.size)
        plugins = parallel_plugins(sim, case, out_dir, restart, h, stop=stop)
        T0 = time.perf_counter()
        from ufvm.driver import run_threads

        # one numba thread per rank unless solver.threads says otherwise (the ranks share the cores)
        with run_threads(0 if case["solver"].get("threads") else 1):
            Driver(sim, plugins, case=case).run()
        final = next(p for p in plugins if isinstance(p, Checkpoints)).last
        summ = sim.summary()
        summ["wall_loop_s"] = round(comm.bcast(time.perf_counter() - T0, root=0), 3)
        summ["final_checkpoint"] = str(final)
        if comm.rank == 0:
            from ufvm.loop import _log_budget

            _log_budget(summ["momentum_budget"])
        return summ
    except Exception as e:  # noqa: BLE001
        if getattr(e, "collective", False):
            raise  # every rank raises it: the run ends cleanly
        _abort(comm, e)  # a rank alone: the job cannot go on
