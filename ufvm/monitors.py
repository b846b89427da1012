"""Monitors: watchdogs that fire every N steps (PyFR's plugins) and stop a failing run with
a clear reason.  Each raises a :class:`ufvm.errors.DivergenceError` subclass naming the step,
time, the offending cell or bubble, and its location; the loop then writes the last good
state and the CLI exits with code 5.

Protocol: a monitor is called with a :class:`MonitorState` (or any object with the same
attributes): ``step``, ``time``, ``dt``, ``mesh`` (may be None), and ``fields``, a dict of
named arrays.  Conventional field names:

=================  ============  ==============================================
name               shape         meaning
=================  ============  ==============================================
``u``              (n_cells, 3)  liquid velocity
``p``              (n_cells,)    dynamic pressure
``phi``            (n_faces,)    volumetric face flux (for the Courant number)
``cfl``            (n_cells,)    Courant number per cell (if the solver has it)
``theta_l``        (n_cells,)    liquid volume fraction
``bubble_x``       (n_b, 3)      bubble positions
``bubble_cell``    (n_b,)        cell of each bubble, -1 = in no cell
``bubble_active``  (n_b,)        False for bubbles that left through an outlet
=================  ============  ==============================================

``state.info`` holds scalars such as ``info["poisson"] = {"converged": bool,
"iterations": int, "residual": float, "tol": float}``.

    monitors = MonitorSet.from_case(case)
    with graceful_termination() as stop:
        for step ...:
            monitors(MonitorState(step, t, dt, mesh, {"u": u, "p": p, "phi": phi}))
            if stop:              # SIGTERM: write a final checkpoint, raise Interrupted
                ...

(``ufvm run`` hands the flag to ``ufvm.loop.run_case(..., stop=flag)``: no module-level state.)

:class:`Cadence` says when output/checkpoint plugins fire (every N steps or every dt_out).
"""

from __future__ import annotations

import signal
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from ufvm.errors import (
    CFLError,
    LostBubbleError,
    NonFiniteError,
    PoissonNotConverged,
    VolumeFractionError,
)


@dataclass
class MonitorState:
    """What a monitor sees at the end of a step."""

    step: int
    time: float
    dt: float = 0.0
    mesh: Any = None
    fields: Mapping[str, Any] = field(default_factory=dict)
    info: Mapping[str, Any] = field(default_factory=dict)
    #: optional names of the entries in messages: ``{"cell": ids, "bubble": ids}`` (a rank's
    #: cells by their global ids, bubbles by their ids, over MPI); default their index
    ids: Mapping[str, Any] = field(default_factory=dict)


def _named(state, kind: str, i: int) -> int:
    """How the messages name entry ``i`` of a cell or bubble field."""
    ids = state.ids.get(kind) if state.ids else None
    return int(ids[i]) if ids is not None and 0 <= i < len(ids) else i


def _cell_location(state, i: int):
    mesh = state.mesh
    if mesh is not None and getattr(mesh, "cell_centroid", None) is not None:
        c = np.asarray(mesh.cell_centroid)
        if 0 <= i < c.shape[0]:
            return c[i]
    return None


def _bubble_location(state, i: int):
    x = state.fields.get("bubble_x")
    if x is not None:
        x = np.asarray(x)
        if x.ndim == 2 and 0 <= i < x.shape[0]:
            return x[i]
    return None


def _location(state, name: str, i: int):
    """Where entry ``i`` of field ``name`` lives: a bubble, a cell, or a face."""
    if name.startswith("bubble"):
        return _bubble_location(state, i)
    mesh = state.mesh
    n_cells = getattr(mesh, "n_cells", None) if mesh is not None else None
    n = np.asarray(state.fields[name]).shape[0]
    if n_cells is not None and n == n_cells:
        return _cell_location(state, i)
    if mesh is not None and getattr(mesh, "face_centroid", None) is not None and \
            n == np.asarray(mesh.face_centroid).shape[0]:
        return np.asarray(mesh.face_centroid)[i]
    return None


class Monitor:
    """Base class: ``every`` steps, :meth:`check` runs and raises on failure."""

    name = "monitor"

    def __init__(self, every: int = 1):
        if every < 1:
            raise ValueError("every must be >= 1")
        self.every = int(every)

    def due(self, step: int) -> bool:
        return step % self.every == 0

    def __call__(self, state) -> None:
        if self.due(state.step):
            self.check(state)

    def check(self, state) -> None:  # pragma: no cover - interface
        raise NotImplementedError


class NaNMonitor(Monitor):
    """Every floating field (and Poisson residual) must be finite."""

    name = "nan"

    def __init__(self, every: int = 1, fields: Iterable[str] | None = None):
        super().__init__(every)
        self.only = None if fields is None else list(fields)

    def check(self, state) -> None:
        names = self.only if self.only is not None else list(state.fields)
        for name in names:
            if name not in state.fields:
                continue
            a = np.asarray(state.fields[name])
            if a.size == 0 or not np.issubdtype(a.dtype, np.inexact):
                continue
            bad = ~np.isfinite(a)
            if bad.any():
                flat = int(np.flatnonzero(bad.reshape(a.shape[0], -1).any(axis=1))[0]) \
                    if a.ndim else 0
                val = a[flat] if a.ndim else a
                what = "bubble" if name.startswith("bubble") else "entry"
                n_cells = getattr(state.mesh, "n_cells", None)
                kind = "bubble" if what == "bubble" else ("cell" if a.ndim and a.shape[0] == n_cells else "")
                named = _named(state, kind, flat)
                raise NonFiniteError(
                    f"non-finite value in field {name!r} ({int(bad.sum())} entries, "
                    f"first at {what} {named})",
                    step=state.step, time=state.time, index=named,
                    location=_location(state, name, flat) if a.ndim else None,
                    quantity=name, value=np.asarray(val).ravel()[0])


def courant(state) -> np.ndarray | None:
    """Courant number per cell: ``cfl`` if given; else dt/(2 V_c) sum_f |phi_f| from the
    face flux; else |u| dt / V_c^(1/3).  None when there is nothing to compute it from."""
    f = state.fields
    if "cfl" in f:
        return np.asarray(f["cfl"], float)
    mesh = state.mesh
    if mesh is None or not state.dt:
        return None
    vol = np.asarray(mesh.cell_volume, float)
    if "phi" in f:
        phi = np.abs(np.asarray(f["phi"], float))
        own = np.asarray(mesh.face_owner)
        nb = np.asarray(mesh.face_neighbour)
        s = np.bincount(own, weights=phi, minlength=vol.size)
        internal = nb >= 0
        s += np.bincount(nb[internal], weights=phi[internal], minlength=vol.size)
        return state.dt * s / (2.0 * vol)
    if "u" in f:
        u = np.asarray(f["u"], float).reshape(vol.size, -1)
        return np.linalg.norm(u, axis=1) * state.dt / np.cbrt(vol)
    return None


class CFLMonitor(Monitor):
    """Courant number at most ``cfl_max``."""

    name = "cfl"

    def __init__(self, cfl_max: float, every: int = 1):
        super().__init__(every)
        self.cfl_max = float(cfl_max)

    def check(self, state) -> None:
        c = courant(state)
        if c is None or c.size == 0:
            return
        i = int(np.nanargmax(c)) if np.isfinite(c).any() else 0
        if not np.isfinite(c[i]) or c[i] > self.cfl_max:
            raise CFLError(f"Courant number {c[i]:.4g} exceeds monitors.cfl_max = "
                           f"{self.cfl_max:g} in cell {_named(state, 'cell', i)} (reduce time.dt or set "
                           "time.adaptive = true)",
                           step=state.step, time=state.time, index=_named(state, "cell", i),
                           location=_cell_location(state, i), quantity="cfl",
                           value=float(c[i]))


class PoissonMonitor(Monitor):
    """The pressure Poisson solve converged (``info["poisson"]["converged"]``)."""

    name = "poisson"

    def check(self, state) -> None:
        info = state.info.get("poisson")
        if not info:
            return
        res = info.get("residual")
        if not info.get("converged", True) or (res is not None and not np.isfinite(res)):
            it = info.get("iterations")
            tol = info.get("tol")
            raise PoissonNotConverged(
                f"Poisson solve did not converge: residual {res if res is not None else '?'}"
                f" after {it if it is not None else '?'} iterations"
                + (f" (tolerance {tol:g})" if tol is not None else "")
                + " (raise solver.poisson_maxiter or loosen solver.poisson_tol)",
                step=state.step, time=state.time, quantity="poisson_residual", value=res)


class ThetaMonitor(Monitor):
    """Liquid volume fraction ``theta_l`` at least ``theta_min``."""

    name = "theta_l"

    def __init__(self, theta_min: float, every: int = 1):
        super().__init__(every)
        self.theta_min = float(theta_min)

    def check(self, state) -> None:
        th = state.fields.get("theta_l")
        if th is None:
            return
        th = np.asarray(th, float)
        if th.size == 0:
            return
        i = int(np.argmin(th))
        if th[i] < self.theta_min:
            raise VolumeFractionError(
                f"liquid volume fraction Theta_l = {th[i]:.4g} below monitors.theta_l_min "
                f"= {self.theta_min:g} in cell {_named(state, 'cell', i)} (too many bubbles in one cell: widen "
                "bubbles.kernel_width or refine less)",
                step=state.step, time=state.time, index=_named(state, "cell", i),
                location=_cell_location(state, i), quantity="theta_l", value=float(th[i]))


class LostBubbleMonitor(Monitor):
    """Every active bubble lies in a cell (``bubble_cell >= 0``)."""

    name = "lost_bubble"

    def check(self, state) -> None:
        cell = state.fields.get("bubble_cell")
        if cell is None:
            return
        cell = np.asarray(cell)
        lost = cell < 0
        active = state.fields.get("bubble_active")
        if active is not None:
            lost &= np.asarray(active, bool)
        if lost.any():
            i = int(np.flatnonzero(lost)[0])
            raise LostBubbleError(
                f"bubble {_named(state, 'bubble', i)} is in no cell ({int(lost.sum())} lost): it left the domain "
                "through a boundary that is not an outlet, or the cell search failed",
                step=state.step, time=state.time, index=_named(state, "bubble", i),
                location=_bubble_location(state, i), quantity="bubble_cell")


class MonitorSet:
    """The monitors of a run; calling it runs those that are due."""

    def __init__(self, monitors: Iterable[Monitor] = ()):
        self.monitors = list(monitors)

    def __call__(self, state) -> None:
        for m in self.monitors:
            m(state)

    def __iter__(self):
        return iter(self.monitors)

    def __len__(self) -> int:
        return len(self.monitors)

    @classmethod
    def from_case(cls, case: Mapping[str, Any]) -> "MonitorSet":
        """The monitors that the case's ``[monitors]`` section asks for."""
        m = case["monitors"]
        every = m["every_steps"]
        mons: list[Monitor] = []
        if m["check_nan"]:
            mons.append(NaNMonitor(every))
        if m["cfl_max"] is not None:
            mons.append(CFLMonitor(m["cfl_max"], every))
        if m["poisson_must_converge"]:
            mons.append(PoissonMonitor(every))
        bubbles = case.get("bubbles", {})
        if bubbles.get("enabled") and bubbles.get("coupling") == "volumetric" and \
                m["theta_l_min"] is not None:
            mons.append(ThetaMonitor(m["theta_l_min"], every))
        if bubbles.get("enabled") and m["lost_bubbles"]:
            mons.append(LostBubbleMonitor(every))
        return cls(mons)


class Cadence:
    """When a plugin (output, checkpoint, monitor) fires: every ``every_steps`` steps or
    every ``every_time`` seconds of simulated time (neither: never, except when forced).

        out = Cadence(case["output"]["every_steps"], case["output"]["every_time"])
        if out.due(step, t): write(...)
    """

    def __init__(self, every_steps: int | None = None, every_time: float | None = None,
                 t0: float = 0.0):
        if every_steps is not None and every_steps < 0:
            raise ValueError("every_steps must be >= 0")
        if every_time is not None and every_time <= 0:
            raise ValueError("every_time must be > 0")
        self.every_steps = every_steps or None
        self.every_time = every_time
        self._next_t = None if every_time is None else t0 + every_time

    def due(self, step: int, time: float) -> bool:
        """True if the plugin fires after ``step`` reaching ``time`` (advances the next time
        when it does).  A relative tolerance of 1e-9 absorbs round-off in t."""
        if self.every_steps is not None:
            return step % self.every_steps == 0
        if self._next_t is not None and time >= self._next_t - 1e-9 * max(self.every_time,
                                                                            abs(time)):
            while self._next_t <= time + 1e-9 * max(self.every_time, abs(time)):
                self._next_t += self.every_time
            return True
        return False


class TerminationFlag:
    """Set when SIGTERM (or another caught signal) arrives; the loop polls ``requested``."""

    def __init__(self):
        self.requested = False
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.requested

    def set(self, signum: int | None = None) -> None:
        self.requested = True
        self.signum = signum


class graceful_termination:
    """Context manager turning SIGTERM (and with ``sigint=True`` also Ctrl-C) into a flag
    that the loop checks each step so that it can write a final checkpoint::

        with graceful_termination() as stop:
            while t < end:
                step()
                if stop:
                    checkpoint.write(...); raise Interrupted("SIGTERM at step ...")

    A second signal while the flag is already set restores the default behaviour (the
    process exits at once).  Outside the main thread it only yields a flag."""

    def __init__(self, sigint: bool = False):
        self.flag = TerminationFlag()
        self.signals = [signal.SIGTERM] + ([signal.SIGINT] if sigint else [])
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame):
        if self.flag.requested:  # second signal: give up gracefully, act as default
            signal.signal(signum, self._old.get(signum, signal.SIG_DFL))
            signal.raise_signal(signum)
            return
        self.flag.set(signum)

    def __enter__(self) -> TerminationFlag:
        for s in self.signals:
            try:
                self._old[s] = signal.signal(s, self._handler)
            except ValueError:  # not the main thread
                pass
        return self.flag

    def __exit__(self, *exc) -> None:
        for s, old in self._old.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        self._old.clear()
