"""The driver loop's built-in plugins (:mod:`ufvm.driver`), each registered under the name a
case file's ``[[plugins]]`` table or a study uses.

Run plugins (what ``ufvm run`` attaches, in this order): :class:`MonitorGuard` (the case's
monitors; the state before a rejected step is written as the last good checkpoint),
:class:`StepLog`, :class:`ProgressBar`, :class:`VTKOutput`, :class:`Checkpoints`,
:class:`SignalStop`.

Samplers (what studies and case scripts attach): :class:`VortexSampler` (eq-28 centroid and
the fitted core every N steps), :class:`BubbleRecorder` (bubble positions per step),
:class:`Probe` (a callable every N steps), :class:`StopWhen` (a condition ends the loop).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ufvm.driver import PLUGINS, Plugin
from ufvm.errors import DivergenceError, Interrupted

log = logging.getLogger("ufvm.loop")


# ------------------------------------------------------------------------------ run plugins
@PLUGINS.register("monitors")
class MonitorGuard(Plugin):
    """The case's monitors after every step (``sim.monitors``); when one rejects the step, the
    state before it is written as the last good checkpoint and the DivergenceError goes on
    with the summary attached."""

    name = "monitors"

    def __init__(self, checkpoints: "Checkpoints | None" = None):
        self.ck = checkpoints
        self.good = None

    def before_step(self, drv):
        sim = drv.sim
        self.good = (sim.state(), sim.step_no, sim.t) if len(sim.monitors) else None

    def after_step(self, drv):
        sim = drv.sim
        try:
            sim.monitors(sim.monitor_state())
        except DivergenceError as e:
            e.summary = sim.summary()
            last_good = None
            if self.good is not None and self.ck is not None:
                g = self.good
                last_good = self.ck.write_state(g[0], g[1], g[2], keep=None,
                                                extra={"note": f"last good state before: {e}"})
            if last_good is not None:
                log.error("stopped: %s; last good state written to %s", e, last_good,
                          extra={"file_only": True})  # the CLI's one line names it
                e.summary["last_good_checkpoint"] = str(last_good)
            raise


@PLUGINS.register("step_log")
class StepLog(Plugin):
    """One ufvm.log line (INFO) every ``every`` steps: step, t, dt, Poisson iterations and
    residual, continuity residual; and one summary line at the end."""

    name = "step_log"

    def __init__(self, every: int = 100):
        self.every = max(1, int(every))
        self.T0 = time.perf_counter()

    def start(self, drv):
        self.T0 = time.perf_counter()

    def after_step(self, drv):
        sim = drv.sim
        if sim.step_no % self.every == 0:
            li = sim.last_info
            log.info("step %d t=%.6g dt=%.3g poisson %d it res %.2e cont %.2e", sim.step_no, sim.t, drv.dt,
                      li.poisson_iterations, li.poisson_residual, li.continuity_residual)

    def finish(self, drv):
        sim = drv.sim
        pit = sim.stats["poisson_iterations"] or [0]
        log.info("run finished: %d steps (%d this call), t = %.6g s, %.3g s wall, Poisson %.1f iterations per "
                 "step, max continuity residual %.2e", sim.step_no, drv.n, sim.t, time.perf_counter() - self.T0,
                 float(np.mean(pit)), sim.stats["continuity_residual"])


@PLUGINS.register("progress")
class ProgressBar(Plugin):
    """The terminal progress bar over simulated time, with step, dt and CFL (silent when
    stderr is not a terminal, under CI or UFVM_QUIET)."""

    name = "progress"

    def __init__(self, desc: str = "run"):
        self.desc = desc
        self.bar = None

    def start(self, drv):
        try:
            from ufvm.progress import progress_bar

            self.bar = progress_bar(total=drv.t_end, desc=self.desc)
            self.bar.advance_to(drv.sim.t)
        except ImportError:  # tqdm missing: no bar
            self.bar = None

    def after_step(self, drv):
        if self.bar is not None:
            sim = drv.sim
            from ufvm.progress import _Quiet

            if type(self.bar) is _Quiet:  # not a terminal: nothing to show, nothing to compute
                self.bar.advance_to(sim.t)
                return
            cfl = sim.solver.cfl(drv.dt) if hasattr(sim.solver, "cfl") else None
            post = {"step": sim.step_no, "dt": float(drv.dt)}
            if cfl is not None:
                post["CFL"] = float(cfl)
            self.bar.advance_to(sim.t, **post)

    def close(self, drv):
        if self.bar is not None:
            self.bar.close()
            self.bar = None


@PLUGINS.register("vtk")
class VTKOutput(Plugin):
    """VTU/VTP/PVD series on the output cadence (``output.every_steps`` / ``every_time``); the
    first frame at the start of a fresh run, the final fields always.  On a restart the
    series is cut after the restart time and the cadence replayed, so that the frames are
    those of the uninterrupted run."""

    name = "vtk"

    def __init__(self, out_dir, every_steps=None, every_time=None, restart: bool = False):
        self.out_dir = Path(out_dir)
        self.every_steps, self.every_time = every_steps, every_time
        self.restart = restart
        self.series = None
        self.written = None

    def _series(self, sim):
        """The series written to (``ufvm.parallel.run.ParallelVTK``: one piece per rank)."""
        from ufvm.io.vtk import VTKSeries

        return VTKSeries(self.out_dir, sim.mesh, resume=self.restart)

    def start(self, drv):
        from ufvm.monitors import Cadence

        sim = drv.sim
        self.series = self._series(sim)
        self.cad = Cadence(self.every_steps, self.every_time)
        if self.restart:
            self.series.truncate_after(sim.t)
            # the output times of the uninterrupted run: its cadence replayed to the step before
            self.cad.due(max(sim.step_no - 1, 0), sim.t - (sim.solver.last_dt or 0.0))
            if not self.cad.due(sim.step_no, sim.t):
                self.series.drop_step(sim.step_no)  # the last segment's closing frame, off the cadence
        else:
            self.write(drv)

    def write(self, drv):
        sim = drv.sim
        T = time.perf_counter()
        self.series.write(sim.step_no, sim.t, sim.cell_data(), sim.bubble_data())
        self.written = sim.step_no
        sim.stats["timings"]["output"] += time.perf_counter() - T

    def after_step(self, drv):
        if self.cad.due(drv.sim.step_no, drv.sim.t):
            self.write(drv)

    def finish(self, drv):
        if self.written != drv.sim.step_no:
            self.write(drv)  # the final fields are always written


@PLUGINS.register("checkpoints")
class Checkpoints(Plugin):
    """Checkpoints every ``every_steps`` steps (``keep`` newest kept) and a final one."""

    name = "checkpoints"

    def __init__(self, folder, case_hash: str | None = None, every_steps: int | None = None,
                 keep: int | None = None, final: bool = True, case_view: dict | None = None):
        self.folder = Path(folder)
        self.case_hash = case_hash
        self.case_view = case_view  # kept in the metadata: a restart mismatch names the keys
        self.every = every_steps
        self.keep = keep
        self.final = final
        self.last = None

    def write_state(self, st, step, t, keep="default", extra=None):
        from ufvm.io import checkpoint

        meta = dict(extra or {})
        if self.case_view is not None:
            meta.setdefault("case_view", self.case_view)
        return checkpoint.write(self.folder, st, step=step, time=t, case_hash=self.case_hash,
                                keep=self.keep if keep == "default" else keep, extra=meta)

    def write(self, drv):
        sim = drv.sim
        self.last = self.write_state(sim.state(), sim.step_no, sim.t)
        return self.last

    def after_step(self, drv):
        if self.every and drv.sim.step_no % self.every == 0:
            self.write(drv)

    def finish(self, drv):
        if self.final:
            self.write(drv)


@PLUGINS.register("signal_stop")
class SignalStop(Plugin):
    """When ``flag`` is set (the TerminationFlag of ``ufvm.monitors.graceful_termination``,
    handed in by the caller: no module-level state): a checkpoint, then
    :class:`ufvm.errors.Interrupted` with the summary."""

    name = "signal_stop"

    def __init__(self, checkpoints: Checkpoints, flag=None):
        self.ck = checkpoints
        self.flag = flag

    def after_step(self, drv):
        if self.flag is not None and self.flag:
            sim = drv.sim
            p = self.ck.write(drv)
            err = Interrupted(f"stopped by a signal at step {sim.step_no}, t = {sim.t:.6g} s; checkpoint {p}")
            err.summary = sim.summary()
            raise err


# ------------------------------------------------------------------------------ samplers
@PLUGINS.register("probe")
class Probe(Plugin):
    """``fn(drv)`` at the start (``at_start``) and after every ``every`` steps of this call
    (or, given ``when``, after the steps where ``when(drv)`` is true); its return values are
    kept in ``self.values`` with the times in ``self.t``."""

    name = "probe"

    def __init__(self, fn: Callable[[Any], Any], every: int = 1, when: Callable[[Any], bool] | None = None,
                 at_start: bool = False):
        self.fn = fn
        self.every = max(1, int(every))
        self.when = when
        self.at_start = at_start
        self.t: list[float] = []
        self.values: list[Any] = []

    def _take(self, drv):
        self.t.append(drv.sim.t)
        self.values.append(self.fn(drv))

    def start(self, drv):
        if self.at_start:
            self._take(drv)

    def after_step(self, drv):
        if (self.when(drv) if self.when is not None else drv.n % self.every == 0):
            self._take(drv)


@PLUGINS.register("stop_when")
class StopWhen(Plugin):
    """Ends the loop when ``cond(drv)`` is true (checked at the start and after each step)."""

    name = "stop_when"

    def __init__(self, cond: Callable[[Any], bool], reason: str = "stop condition met"):
        self.cond = cond
        self.reason = reason

    def start(self, drv):
        if self.cond(drv):
            drv.stop(self.reason)

    def after_step(self, drv):
        if self.cond(drv):
            drv.stop(self.reason)


@PLUGINS.register("bubble_recorder")
class BubbleRecorder(Plugin):
    """The bubbles after every step: time, bubble time level, and per bubble id (release
    order) x, u, status; ``n_ids`` rows per sample (NaN before release)."""

    name = "bubble_recorder"

    def __init__(self, n_ids: int, at_start: bool = True):
        self.n_ids = int(n_ids)
        self.at_start = at_start
        self.t: list[float] = []
        self.t_b: list[float] = []
        self.x: list[np.ndarray] = []
        self.u: list[np.ndarray] = []
        self.status: list[np.ndarray] = []

    def _take(self, drv):
        sim = drv.sim
        x = np.full((self.n_ids, 3), np.nan)
        u = np.full((self.n_ids, 3), np.nan)
        st = np.full(self.n_ids, -1, dtype=np.int64)
        c = sim.cloud
        if c is not None and c.n:
            ids = np.asarray(c.id, int)
            ok = ids < self.n_ids
            x[ids[ok]] = c.x[ok]
            u[ids[ok]] = c.u[ok]
            st[ids[ok]] = c.status[ok]
        self.t.append(sim.t)
        self.t_b.append(getattr(sim, "t_b", sim.t))
        self.x.append(x)
        self.u.append(u)
        self.status.append(st)

    def start(self, drv):
        if self.at_start:
            self._take(drv)

    def after_step(self, drv):
        self._take(drv)


@PLUGINS.register("probe_csv")
class CSVProbe(Plugin):
    """A case file's ``[[plugins]] type = "probe_csv"``: one CSV row (step, t, quantities)
    every ``every`` steps into ``out_dir/file`` (appended on a restart, rows after the
    restart step dropped first)."""

    name = "probe_csv"

    def __init__(self, out_dir, every: int = 1, file: str = "probes.csv",
                 quantities=("kinetic_energy", "max_velocity"), vortex_radius: float = 0.0229,
                 vortex_sense: int = -1):
        self.path = Path(out_dir) / file
        self.every = max(1, int(every))
        self.q = list(quantities)
        self.radius, self.sense = float(vortex_radius), int(vortex_sense)
        self.seed = (0.0, 0.0)

    def _header(self):
        cols = ["step", "t"]
        for q in self.q:
            cols += {"liquid_momentum": ["Px", "Py", "Pz"], "vortex_centre": ["vortex_x", "vortex_y"]}.get(q, [q])
        return cols

    def _row(self, drv):
        sim = drv.sim
        s = sim.solver
        out = [str(sim.step_no), f"{sim.t:.12g}"]
        for q in self.q:
            if q == "kinetic_energy":
                v = [float(s.kinetic_energy())]
            elif q == "max_velocity":
                v = [float(np.sqrt((s.u ** 2).sum(1)).max())]
            elif q == "cfl":
                v = [float(s.cfl(drv.dt)) if drv.dt else 0.0]
            elif q == "liquid_momentum":
                v = [float(x) for x in s.liquid_momentum()]
            elif q == "n_bubbles":
                v = [float(sim.cloud.n if sim.cloud is not None else 0)]
            else:  # vortex_centre
                c = vortex_centre(sim, seed=self.seed, radius=self.radius, sign=self.sense)
                self.seed = (float(c[0]), float(c[1]))
                v = list(self.seed)
            out += [f"{x:.10g}" for x in v]
        return ",".join(out)

    def start(self, drv):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        keep = []
        if self.path.is_file():  # a restart: the rows up to the restart step
            lines = self.path.read_text().splitlines()
            keep = [ln for ln in lines[1:] if ln.split(",")[0].isdigit() and int(ln.split(",")[0]) <= drv.sim.step_no]
        self.fh = open(self.path, "w")
        self.fh.write(",".join(self._header()) + "\n" + "".join(ln + "\n" for ln in keep))
        if not keep and drv.sim.step_no == 0:
            self.fh.write(self._row(drv) + "\n")

    def after_step(self, drv):
        if drv.sim.step_no % self.every == 0:
            self.fh.write(self._row(drv) + "\n")
            self.fh.flush()

    def close(self, drv):
        fh = getattr(self, "fh", None)
        if fh is not None:
            fh.close()
            self.fh = None


def vortex_centre(sim, seed=(0.0, 0.0), radius: float = 0.0229, sign: int = -1):
    """Eq. 28 centroid of omega_z of one sign in a window about ``seed``."""
    from ufvm.diagnostics.vortex import vorticity, vorticity_centroid

    m = sim.mesh
    return vorticity_centroid(m.cell_centroid, vorticity(sim.solver)[:, 2], m.cell_volume, seed=seed,
                              radius=radius, sign=sign)
