"""The one driver loop of ufvm, with extension points (PyFR-style plugins).

Every time loop of the code is :meth:`Driver.run`: ``ufvm run`` (``ufvm.loop.run_case``), the
studies (``ufvm.study``) and the case scripts (cases/*/run*.py).  What differs between them is
a list of *plugins*, each an object with some of these hooks (all optional):

=================  ==========================================================================
``start(drv)``     once, before the first step (after a restart has been restored)
``before_step(drv)`` before each step (``drv.dt`` is the step about to be taken)
``after_step(drv)``  after each step, in the order of the plugin list; may call
                     ``drv.stop(reason)`` to end the loop after this step
``finish(drv)``    once, after the last step (not after an exception)
``close(drv)``     always, last (also after an exception): release what ``start`` opened
=================  ==========================================================================

The time step comes from the case (``time.dt``, or ``time.adaptive`` with ``time.cfl`` and
``time.dt_max``: :func:`time_step`) or is fixed by the caller (``dt=``); the loop ends at
``t_end`` (the last step is shortened to land on it) or after ``n_steps`` steps of exactly
``dt`` (no shortened step: the case scripts' fixed-step runs), or when a plugin stops it.

Plugins the case file can name are in :data:`PLUGINS` (``ufvm.plugins`` registers them: the
VTK writer, checkpoints, monitors, the progress bar, the signal stop, probes and samplers).
"""

from __future__ import annotations

import logging
from typing import Any, Callable, Iterable

import numpy as np

from ufvm.errors import CaseError
from ufvm.registry import Registry

log = logging.getLogger("ufvm.driver")

#: plugins by the name a case file (``[[plugins]] type = NAME``) or a study uses
PLUGINS: Registry[Callable[..., Any]] = Registry("plugin")

HOOKS = ("start", "before_step", "after_step", "finish", "close")


def time_step(sim, case: dict) -> float:
    """The next flow step of ``sim`` from ``case["time"]``: the fixed ``time.dt``, or with
    ``time.adaptive`` the step of Courant number ``time.cfl`` capped at ``time.dt_max``
    (or ``time.dt``).  A CaseError names the key when neither gives a step."""
    tm = case["time"]
    if tm["adaptive"]:
        dt_max = tm["dt_max"] or tm["dt"] or np.inf
        dt = sim.solver.dt_for_cfl(tm["cfl"], dt_max=dt_max)
        if not np.isfinite(dt):
            raise CaseError("adaptive time step: the flow is at rest; give time.dt_max", key="time.dt_max")
        return dt
    if tm["dt"] is None:
        raise CaseError("time.dt is required unless time.adaptive = true", key="time.dt")
    return tm["dt"]


class run_threads:
    """While a loop runs: numba uses ``threads`` threads (0: leave as is) and BLAS one thread
    (threadpoolctl); both restored after, so that nothing is changed process-wide."""

    def __init__(self, threads: int = 0):
        self.threads = int(threads or 0)

    def __enter__(self):
        self._prev = None
        if self.threads:
            import numba

            self._prev = numba.get_num_threads()
            numba.set_num_threads(max(1, min(self.threads, numba.config.NUMBA_NUM_THREADS)))
        try:
            from threadpoolctl import threadpool_limits

            self._blas = threadpool_limits(1, user_api="blas")
        except ImportError:  # threadpoolctl is a dependency; without it BLAS keeps its threads
            self._blas = None
        return self

    def __exit__(self, *exc):
        if self._blas is not None:
            self._blas.restore_original_limits()
        if self._prev is not None:
            import numba

            numba.set_num_threads(self._prev)
        return False


class Plugin:
    """Base class of the loop's plugins (any object with the hooks will do).  ``every``: the
    after_step hook of a subclass that calls :meth:`due` fires every N steps."""

    name = "plugin"

    def start(self, drv: "Driver") -> None:
        pass

    def before_step(self, drv: "Driver") -> None:
        pass

    def after_step(self, drv: "Driver") -> None:
        pass

    def finish(self, drv: "Driver") -> None:
        pass

    def close(self, drv: "Driver") -> None:
        pass


class Driver:
    """Advance ``sim`` (a :class:`ufvm.loop.Simulation`) with the plugins' hooks around each
    step.

    ``t_end``    end time [s] (default ``case["time"]["end"]``); the last step lands on it
    ``max_steps`` at most this many steps in total (``sim.step_no``; default the case's)
    ``n_steps``  exactly this many steps of the fixed ``dt`` in this call (no t_end clipping)
    ``dt``       a fixed step [s] instead of :func:`time_step` (a float, or a callable
                 ``dt(drv) -> float``)
    """

    def __init__(self, sim, plugins: Iterable[Any] = (), *, case: dict | None = None,
                 t_end: float | None = None, max_steps: int | None = None, n_steps: int | None = None,
                 dt: float | Callable[["Driver"], float] | None = None):
        self.sim = sim
        self.case = case if case is not None else sim.case
        tm = self.case["time"]
        self.t_end = float(tm["end"] if t_end is None else t_end)
        self.max_steps = tm.get("max_steps") if max_steps is None else max_steps
        self.n_steps = n_steps
        if n_steps is not None and dt is None:
            raise ValueError("n_steps needs a fixed dt")
        self._dt = dt
        self.plugins = list(plugins)
        self.n = 0               # steps taken in this call
        self.dt = None           # the step being (or last) taken
        self.t_before = sim.t    # time before the step
        self.stop_reason: str | None = None
        self._hooks = {h: [getattr(p, h) for p in self.plugins if callable(getattr(p, h, None))]
                       for h in HOOKS}

    # ---- control ---------------------------------------------------------------------------
    def stop(self, reason: str = "stopped by a plugin") -> None:
        """End the loop after the current hook round (the first reason is kept)."""
        if self.stop_reason is None:
            self.stop_reason = reason

    def plugin(self, kind: type):
        """The first plugin that is an instance of ``kind`` (None if there is none)."""
        return next((p for p in self.plugins if isinstance(p, kind)), None)

    def _more(self) -> bool:
        if self.stop_reason is not None:
            return False
        if self.n_steps is not None:
            return self.n < self.n_steps
        sim = self.sim
        return sim.t < self.t_end * (1 - 1e-12) and (self.max_steps is None or sim.step_no < self.max_steps)

    def _next_dt(self) -> float:
        if self.n_steps is not None:
            return float(self._dt)
        d = self._dt
        dt = time_step(self.sim, self.case) if d is None else (d(self) if callable(d) else float(d))
        return min(dt, self.t_end - self.sim.t)

    def _call(self, hook: str) -> None:
        for fn in self._hooks[hook]:
            fn(self)

    # ---- the loop --------------------------------------------------------------------------
    def run(self):
        """Run to the end (or a plugin's stop); returns ``self``."""
        sim = self.sim
        threads = (self.case.get("solver") or {}).get("threads", 0)
        with run_threads(threads):
            self._loop()
        return self

    def _loop(self):
        sim = self.sim
        try:
            self._call("start")
            while self._more():
                dt = self._next_dt()
                sim.dt = dt
                self.dt = dt
                self.t_before = sim.t
                self._call("before_step")
                sim.step(dt)
                self.n += 1
                self._call("after_step")
            if self.stop_reason is not None:
                log.info("loop stopped at step %d, t = %.6g s: %s", sim.step_no, sim.t, self.stop_reason)
            self._call("finish")
        finally:
            self._call("close")


def make_plugins(specs: Iterable[dict], out_dir=None) -> list:
    """Plugins from the ``[[plugins]]`` tables of a case: ``{"type": NAME, **params}``; a
    plugin class that takes ``out_dir`` gets the run folder."""
    import inspect

    import ufvm.plugins  # noqa: F401  (registers the built-in plugins)

    out = []
    for spec in specs:
        spec = {k: v for k, v in dict(spec).items() if v is not None}
        cls = PLUGINS.get(spec.pop("type"))
        if "out_dir" in inspect.signature(cls).parameters:
            spec["out_dir"] = out_dir
        out.append(cls(**spec))
    return out
