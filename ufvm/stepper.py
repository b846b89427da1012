"""What the driver loop (:class:`ufvm.driver.Driver`) steps besides a Simulation, and the plugin
that times its steps: how the benchmarks (``benchmarks/*.py``) time a bare solver or a bubble
cloud through the one loop instead of a loop of their own (issue 15).

=============================  ===============================================================
``FlowStepper(solver)``        a bare ``FlowSolver`` (or ``PartitionedFlowSolver``):
                               ``step(dt)`` is one ``solver.step(dt)``; its StepInfo in
                               ``last_info``
``BubbleStepper(cloud, flow)`` a bubble cloud in a given flow: ``step(dt)`` advances it over
                               [t, t + dt] (``advance_analytic`` in an AnalyticFlow, else
                               ``advance`` with ``flow`` as the ``fields_at`` sampler; keyword
                               arguments go to the integrator); its return in ``last_info``
``Lockstep(sims)``             several sims stepped in turn as one step (A, B, A, B, ...: the
                               background load hits each alike); each member's wall time of
                               the last step in ``walls``
``StepTimer()``                a plugin: the wall and CPU seconds of every ``sim.step`` and
                               the step's ``sim.last_info``
``run_steps(sim, n, dt)``      ``Driver(sim, [StepTimer(), *plugins], n_steps=n, dt=dt).run()``;
                               returns the timer
=============================  ===============================================================

Each stepper has what Driver asks of a sim: ``step(dt)``, ``t``, ``step_no``, ``dt`` and a
``case`` whose ``time.end`` is infinite (give ``n_steps`` with a fixed ``dt``, or ``t_end``)
and whose ``solver.threads`` is 0 (numba's threads left as the caller set them; Driver.run
holds BLAS at one thread, as for every run).  A stepper's ``step`` is one step and no loop:
the loop test (tests/unit/test_driver.py) checks that.
"""

from __future__ import annotations

import math
import time
from typing import Any, Iterable

from ufvm.driver import Driver, Plugin


def _case(threads: int = 0) -> dict:
    """The part of a case Driver reads: no end time of its own, a fixed step given by the caller."""
    return {"time": {"end": math.inf, "max_steps": None, "adaptive": False, "dt": None},
            "solver": {"threads": int(threads)}}


class FlowStepper:
    """A bare flow solver as the sim of the driver loop: ``step(dt)`` is ``solver.step(dt)``
    (the solver's own time ``solver.t``); the StepInfo of the last step in ``last_info``."""

    def __init__(self, solver, threads: int = 0):
        self.solver = solver
        self.mesh = getattr(solver, "mesh", None)
        self.case = _case(threads)
        self.step_no = 0
        self.dt: float | None = None
        self.last_info = None

    @property
    def t(self) -> float:
        return self.solver.t

    def step(self, dt: float):
        info = self.solver.step(dt)
        self.step_no += 1
        self.last_info = info
        return info


class BubbleStepper:
    """A bubble cloud in a given flow as the sim of the driver loop: ``step(dt)`` advances the
    cloud in place from ``t`` to ``t + dt`` with the bubble integrator (``advance_analytic``
    for an :class:`ufvm.analytic.flows.AnalyticFlow`, entirely in numba; else ``advance`` with
    ``flow`` as the ``fields_at(x, t)`` sampler), ``integrator_kw`` passed on (dt_b, scheme,
    cfl, tracker, physics ...); the integrator's return value in ``last_info``."""

    def __init__(self, cloud, flow, t: float = 0.0, **integrator_kw):
        from ufvm.analytic.flows import AnalyticFlow

        self.cloud = cloud
        self.flow = flow
        self.analytic = isinstance(flow, AnalyticFlow)
        self.kw = integrator_kw
        self.t = float(t)
        self.case = _case()
        self.step_no = 0
        self.dt: float | None = None
        self.last_info = None

    def step(self, dt: float):
        from ufvm.bubbles.integrate import advance, advance_analytic

        t0, t1 = self.t, self.t + dt
        integrate = advance_analytic if self.analytic else advance
        self.last_info = integrate(self.cloud, self.flow, t0, t1, **self.kw)
        self.t = t1
        self.step_no += 1
        return self.last_info


class Lockstep:
    """Several sims stepped in turn as one: ``step(dt)`` steps each member by ``dt``, in the
    order given, and keeps each member's wall time of that step in ``walls`` (interleaved
    timing: what loads the machine during the run loads every member alike).  ``t`` is the
    first member's time."""

    def __init__(self, sims: Iterable[Any], threads: int = 0):
        self.sims = list(sims)
        self.case = _case(threads)
        self.step_no = 0
        self.dt: float | None = None
        self.walls = [0.0] * len(self.sims)

    @property
    def t(self) -> float:
        return self.sims[0].t

    @property
    def last_info(self) -> list:
        return [getattr(s, "last_info", None) for s in self.sims]

    def step(self, dt: float):
        for i, sim in enumerate(self.sims):
            t0 = time.perf_counter()
            sim.step(dt)
            self.walls[i] = time.perf_counter() - t0
        self.step_no += 1


class StepTimer(Plugin):
    """The cost of each step of the loop: ``wall`` and ``cpu`` (perf_counter and process_time
    seconds from this plugin's ``before_step`` to its ``after_step``) and ``infos`` (the
    sim's ``last_info`` after the step: a FlowSolver's StepInfo, ...).  Put it first in the
    plugin list (:func:`run_steps` does): the time then holds the step and the ``before_step``
    hooks of the plugins after it, and none of their ``after_step`` hooks."""

    name = "step_timer"

    def __init__(self):
        self.wall: list[float] = []
        self.cpu: list[float] = []
        self.infos: list[Any] = []

    def before_step(self, drv):
        self._c0 = time.process_time()
        self._t0 = time.perf_counter()

    def after_step(self, drv):
        self.wall.append(time.perf_counter() - self._t0)
        self.cpu.append(time.process_time() - self._c0)
        self.infos.append(getattr(drv.sim, "last_info", None))

    @property
    def wall_s(self) -> float:
        """Wall seconds of all the timed steps."""
        return float(sum(self.wall))

    @property
    def cpu_s(self) -> float:
        """CPU seconds (this process) of all the timed steps."""
        return float(sum(self.cpu))

    def timings(self, keys: Iterable[str] = ("momentum", "poisson", "gradients", "total")) -> dict:
        """The solver's own timings (``StepInfo.timings``) summed over the steps."""
        return {k: float(sum(i.timings[k] for i in self.infos)) for k in keys}


def run_steps(sim, n_steps: int, dt: float, plugins: Iterable[Any] = (), timer: StepTimer | None = None) -> StepTimer:
    """``n_steps`` steps of exactly ``dt`` by the driver loop with a :class:`StepTimer` first
    (``timer``, or a new one: pass one to keep the steps timed before an exception) and then
    ``plugins``; returns the timer."""
    timer = StepTimer() if timer is None else timer
    Driver(sim, [timer, *plugins], n_steps=int(n_steps), dt=float(dt)).run()
    return timer
