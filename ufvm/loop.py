"""The coupled time loop: the appendix's Step 1 (bubbles, Theta_l) then Steps 2-7 (flow).

``run_case(case, out_dir, restart=None) -> summary dict`` is what ``ufvm run`` calls.

One flow step t^n -> t^{n+1} (``Simulation.step``), following the time staggering of Fig. 22:

* one-way coupling: the flow is advanced first (Steps 2-7), then the bubbles over
  [t^n, t^{n+1}] with the liquid fields interpolated linearly in time between the two
  known flow levels (the bubbles cannot change the flow, so nothing is lost);
* two-way / volumetric coupling (the appendix's order): Step 1 advances the bubbles, which
  live at t^{n+1/2}, to t^{n+3/2} with the liquid fields extrapolated linearly from the flow
  levels t^{n-1}, t^n; Theta_l^{n+3/2} follows from the new positions (A.11); the reaction
  force of eq. 13 is the time average of the forces the bubbles felt over that interval;
  Steps 2-7 then advance the flow with the density source
  (rho^{n+3/2} - rho^{n+1/2}) / dt of A.5.  Each bubble impulse is handed to the liquid in
  exactly one flow step, so liquid (t^{n+1}) plus bubble (t^{n+3/2}) momentum is conserved
  (docs/decisions.md "Loop: time levels of the coupling").

With ``flow.mode = "analytic"`` there is no flow solve: the bubbles are integrated in the
prescribed flow (the paper's "direct integration"), with no mesh.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np

from ufvm.diagnostics.vortex import vorticity
from ufvm.driver import time_step  # noqa: F401  (re-exported: the step of a case)
from ufvm.errors import CaseError

log = logging.getLogger("ufvm.loop")


# --------------------------------------------------------------------------- helpers
class Injector:
    """Releases the bubbles of the [[bubbles.inject]] tables at their times.

    Extension point (the injection schedule): ``place(t_release, table) -> position`` (m),
    when set, gives the release point of each bubble instead of the table's ``position``
    (e.g. the vortex-tube study releases at a point fixed relative to the moving core);
    ``spread`` still applies."""

    def __init__(self, case: dict, place=None):
        self.place = place
        b = case["bubbles"]
        self.rng = np.random.default_rng(b.get("seed", 0))
        ev = []
        for k, inj in enumerate(b["inject"]):
            for j in range(inj["count"]):
                ev.append((inj["time"] + j * inj["interval"], k))
        ev.sort()
        self.events = ev
        self.tables = b["inject"]
        self.next = 0
        self.next_id = 0

    def due(self, t_end: float) -> list[tuple[float, dict]]:
        out = []
        while self.next < len(self.events) and self.events[self.next][0] <= t_end + 1e-12:
            t_rel, k = self.events[self.next]
            tbl = self.tables[k]
            if self.place is not None:
                tbl = {**tbl, "position": self.place(t_rel, tbl)}
            out.append((t_rel, tbl))
            self.next += 1
        return out

    def position(self, inj: dict) -> np.ndarray:
        x = np.array(inj["position"], dtype=float)
        if inj["spread"] > 0:
            a, r = self.rng.uniform(0, 2 * np.pi), inj["spread"] * np.sqrt(self.rng.uniform())
            x[:2] += r * np.array([np.cos(a), np.sin(a)])
        return x


from ufvm.io.vtk import BUBBLE_FIELDS, CELL_FIELDS  # noqa: E402,F401  (names and units)

#: [solver] keys passed to FlowSolver only when set (unset: the solver's own default)
SOLVER_OPTIONS = ("nonorth", "nonorth_iters", "transpose", "a6_boundary", "momentum_backend",
                  "cell_velocity", "convection_face", "face_fit", "poisson_smoother")


# --------------------------------------------------------------------------- simulation
class Simulation:
    """A flow solver and a bubble cloud side by side, coupled in :meth:`step`."""

    #: the adaptive bubble sub-step's reduction over MPI ranks (``ufvm.bubbles.integrate.advance``)
    bubble_reduce = None

    def __init__(self, case: dict, out_dir: Path | None = None, bubble_levels: str = "local"):
        """``bubble_levels``: "local" (default) computes the fields the bubbles interpolate only
        in the cells they sample (ufvm.bubbles.local_fields); "dense" computes them over every
        cell with ``FlowSolver.interp_fields()`` (the reference: same numbers, bitwise)."""
        from ufvm.case.loader import check_case_mesh

        if bubble_levels not in ("local", "dense"):
            raise ValueError(f"bubble_levels must be 'local' or 'dense', not {bubble_levels!r}")
        self.bubble_levels = bubble_levels
        self.case = case
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.rho_l = case["fluid"]["rho"]
        self.mu_l = case["fluid"]["mu"]
        self.g = np.asarray(case["physics"]["gravity"], float)
        self.mesh = self._load_mesh(case)
        check_case_mesh(case, self.mesh)
        log.info("%s", self.mesh.summary())
        s = case["solver"]  # solver.threads: set by the Driver while it runs (ufvm.driver.run_threads)
        bcs = {p: {k: v for k, v in tbl.items()} for p, tbl in case["boundary"].items()
               if tbl["type"] != "periodic"}
        self.solver = self._make_solver(bcs=bcs, poisson_tol=s["poisson_tol"],
                                 amg=s["amg"], momentum_tol=s["momentum_tol"], poisson_maxiter=s["poisson_maxiter"],
                                 face_interp=s["face_interp"], face_tau=s["face_tau"], face_lambda=s["face_lambda"],
                                 face_tau_strain=s["face_tau_strain"], poisson_guess=s["poisson_guess"],
                                 pressure_gradient=s["pressure_gradient"],
                                 **{k: s[k] for k in SOLVER_OPTIONS if s.get(k) is not None})
        self.mesh = self.solver.mesh  # the mesh the solver steps (a rank's local mesh over MPI)
        init = case["initial"]
        self.solver.set_initial(init["type"], **dict(init["params"]))
        self.t = 0.0
        self.step_no = 0
        self.dt = case["time"]["dt"]
        # bubbles
        self.bub = case["bubbles"]
        self.cloud = None
        if self.bub["enabled"]:
            self._setup_bubbles()
        from ufvm.monitors import MonitorSet

        self.monitors = MonitorSet.from_case(case)
        self.stats = {"poisson_iterations": [], "momentum_iterations": [], "continuity_residual": 0.0,
                      "timings": {"momentum": 0.0, "poisson": 0.0, "gradients": 0.0, "flow_total": 0.0, "bubbles": 0.0,
                                  "coupling": 0.0, "output": 0.0}}
        self.budget = self._make_budget()

    # ---- extension points (ufvm.parallel.simulation overrides them over MPI) ----------------
    def _load_mesh(self, case: dict):
        from ufvm.case.loader import load_case_mesh

        return load_case_mesh(case, self.out_dir)

    def _make_solver(self, **kw):
        from ufvm.flow.solver import FlowSolver

        return FlowSolver(self.mesh, self.rho_l, self.mu_l, **kw)

    def _make_budget(self):
        from ufvm.diagnostics.momentum import MomentumBudget

        return MomentumBudget(self)

    def _make_coupling(self, name: str, **kw):
        from ufvm.coupling.modes import make_coupling

        return make_coupling(name, self.mesh, **kw)

    def _owns_release(self, x: np.ndarray, t_rel: float) -> bool:
        """True when this process releases the bubble at ``x`` (always, serially)."""
        return True

    # ---- bubbles ---------------------------------------------------------------------
    def _setup_bubbles(self):
        from ufvm.bubbles.cloud import BubbleCloud
        from ufvm.bubbles.direct import physics_from_case
        from ufvm.bubbles.interp import MeshFieldSampler
        from ufvm.bubbles.search import CellTracker
        b = self.bub
        actions = {}
        for p, tbl in self.case["boundary"].items():
            if p in self.mesh.patch_names:
                actions[p] = "outlet" if tbl["type"] in ("convective_outlet", "pressure_reference") else "stick"
        self.tracker = CellTracker(self.mesh, actions=actions, default="stick")
        self.sampler = MeshFieldSampler(self.mesh, self.tracker)
        self.physics = physics_from_case(self.case)
        self.cloud = BubbleCloud.create(np.zeros((0, 3)))
        self.injector = Injector(self.case)
        self.coupling = self._make_coupling(b["coupling"], width=b["kernel_width"], unit=b["kernel_width_unit"],
                                      theta_min=self.case["monitors"]["theta_l_min"] or 0.0,
                                      theta_clip=b["theta_min"])
        self.staggered = b["coupling"] != "one-way"
        self.dt_b = None if (b["adaptive"] and b["dt"] is None) else b["dt"]
        self.t_b = 0.0  # time level of the bubble state
        self.f_couple = np.zeros((self.mesh.n_cells, 3))
        self.reset_levels()
        self._inject(0.0)

    def _new_level(self):
        """The sampler level of the flow's current time: a LocalLevel (references to the
        solver's arrays, rows computed when the bubbles ask) or, with bubble_levels="dense",
        every cell from ``interp_fields()``."""
        if self.bubble_levels == "local":
            from ufvm.bubbles.local_fields import LocalLevel

            return LocalLevel.from_solver(self.solver)
        return self._dense_level(self.solver.interp_fields())

    def _dense_level(self, fl):
        """A DenseLevel from an ``interp_fields()`` dict."""
        from ufvm.bubbles.interp import FIELD_NAMES, DenseLevel

        vals = {k: fl[k] for k in FIELD_NAMES}
        grads = {"u": fl["grad_u"], "curl_u": fl["grad_curl_u"], "DuDt": fl["grad_DuDt"], "grad_p": fl["grad_grad_p"]}
        return DenseLevel.from_fields(self.mesh.n_cells, vals, grads)

    def reset_levels(self, both: bool = False):
        """The sampler holds the flow's current time only, as level "a" (and "b" with
        ``both``); start of the run, or bubbles released into a restored flow (ufvm.study)."""
        lvl = self._new_level()
        self.sampler.levels = {}
        self.sampler.set_level("a", self.t, lvl)
        if both:
            self.sampler.set_level("b", self.t, lvl)
        self._level_prev = (self.t, lvl)

    def _inject(self, t_to: float, t_from: float | None = None):
        """Add the bubbles released up to t_to, each advanced from its release time to the
        cloud's time level t_b (their first sub-interval).  Their force averages are rescaled
        to the whole interval [t_from, t_to] the rest of the cloud just covered, so that the
        impulse handed to the liquid (eq. 13) is the one they exchanged."""
        from ufvm.bubbles.cloud import BubbleCloud
        from ufvm.bubbles.integrate import advance

        new = self.injector.due(t_to)
        if not new:
            return
        for t_rel, inj in new:
            x = self.injector.position(inj)[None, :]
            bid = self.injector.next_id
            self.injector.next_id += 1
            if not self._owns_release(x, t_rel):
                continue
            if inj["velocity"] == "fluid":
                u = self.sampler(x, t_rel)[0]
            else:
                u = np.asarray(inj["velocity"], float)[None, :]
            c = BubbleCloud.create(x, u, d=inj["diameter"], rho=inj["density"], ids=[bid])
            ok = self.tracker.seed(c)
            if not ok:
                raise CaseError(
                    f"bubble injected at {x[0].tolist()} m (t = {t_rel:.6g} s) is outside the mesh",
                    key="bubbles.inject.position")
            if t_rel < self.t_b - 1e-14:
                advance(c, self.sampler, t_rel, self.t_b, dt_b=self.dt_b, scheme=self.bub["integrator"],
                        physics=self.physics, tracker=self.tracker)
                if t_from is not None and self.t_b > t_from:
                    w = (self.t_b - t_rel) / (self.t_b - t_from)
                    c.set_force_avg(w * c.force_avg_array())
            self._append(c)

    def _append(self, c):
        from ufvm.bubbles.cloud import BubbleCloud

        a = self.cloud
        if a.n == 0:
            counts = a.counts
            self.cloud = c
            self.cloud.counts = {k: counts.get(k, 0) + c.counts.get(k, 0) for k in set(counts) | set(c.counts)}
            return
        m = BubbleCloud(np.vstack([a.x, c.x]), np.vstack([a.u, c.u]), np.concatenate([a.d, c.d]),
                        np.concatenate([a.rho, c.rho]), np.concatenate([a.cell, c.cell]),
                        np.concatenate([a.status, c.status]), np.concatenate([a.id, c.id]))
        m.force_avg = {k: np.vstack([a.force_avg[k], c.force_avg[k]]) for k in a.force_avg}
        m.counts = {k: a.counts.get(k, 0) + c.counts.get(k, 0) for k in set(a.counts) | set(c.counts)}
        self.cloud = m

    def _advance_bubbles(self, t0: float, t1: float):
        from ufvm.bubbles.integrate import advance

        T = time.perf_counter()
        self.budget.before_bubbles()
        if self.cloud.n or self.bubble_reduce is not None:  # over MPI every rank keeps the sub-steps' pace
            advance(self.cloud, self.sampler, t0, t1, dt_b=self.dt_b, scheme=self.bub["integrator"],
                    physics=self.physics, tracker=self.tracker, reduce=self.bubble_reduce)
        self.t_b = t1
        self._inject(t1, t0)
        self.budget.after_bubbles(t1 - t0)
        self.stats["timings"]["bubbles"] += time.perf_counter() - T

    # ---- one step ---------------------------------------------------------------------
    def step(self, dt: float):
        s = self.solver
        t0 = self.t
        theta_new = None
        body = buoy = None
        if self.cloud is not None and self.staggered:
            # Step 1: bubbles t^{n+1/2} -> t^{n+3/2} with the liquid extrapolated from t^{n-1}, t^n
            if self.step_no == 0 and self.t_b == 0.0:
                self._advance_bubbles(0.0, 0.5 * dt)  # stagger: bubbles to t^{1/2}
                T = time.perf_counter()
                cf = self.coupling.evaluate(self.cloud, step=self.step_no, time=self.t)
                s.theta = cf.theta.copy()
                s.rho = self.rho_l * s.theta
                s.rho_old = s.rho.copy()
                # what the bubbles did to the liquid over [0, dt/2] (reaction and displaced-volume
                # buoyancy together, so that held bubbles stay in equilibrium): delivered with the
                # first step, which applies its body force over dt
                from ufvm.coupling.modes import body_force

                self._f_pending = 0.5 * body_force(self.mesh, s.theta, cf.f, self.rho_l, self.g)
                self._buoy_pending = 0.5 * self._buoyancy(s.theta)
                self.stats["timings"]["coupling"] += time.perf_counter() - T
            snap = self.coupling.snapshot(self.cloud)
            self._advance_bubbles(self.t_b, t0 + 1.5 * dt)
            T = time.perf_counter()
            # Theta_l at the new positions (t^{n+3/2}); f at the mid-interval positions,
            # where the interval-averaged forces belong
            cf = self.coupling.evaluate(self.cloud, start=snap, step=self.step_no, time=self.t_b)
            theta_new = cf.theta if self.coupling.volumetric else None
            from ufvm.coupling.modes import body_force

            body = body_force(self.mesh, s.theta, cf.f, self.rho_l, self.g)
            buoy = self._buoyancy(s.theta)
            if getattr(self, "_f_pending", None) is not None:
                body = body + self._f_pending
                self._f_pending = None
                buoy = buoy + getattr(self, "_buoy_pending", 0.0)
            self.last_coupling = cf
            self.stats["timings"]["coupling"] += time.perf_counter() - T
        info = s.step(dt, t0, theta_new=theta_new, body_force=body)
        self.budget.after_flow(None if body is None else dt * buoy)
        self.t = info.t
        self.step_no += 1
        for k in ("momentum", "poisson", "gradients"):
            self.stats["timings"][k] += info.timings.get(k, 0.0)
        self.stats["timings"]["flow_total"] += info.timings.get("total", 0.0)
        self.stats["poisson_iterations"].append(info.poisson_iterations)
        self.stats["momentum_iterations"].append(int(np.sum(info.momentum_iterations)))
        self.stats["continuity_residual"] = max(self.stats["continuity_residual"], info.continuity_residual)
        self.last_info = info
        if self.cloud is not None:
            T = time.perf_counter()
            lvl = self._new_level()
            if self.staggered:
                # the sampler extrapolates from the two newest flow levels
                tprev, lp = self._level_prev
                self.sampler.set_level("a", tprev, lp)
                self.sampler.set_level("b", self.t, lvl)
                self._level_prev = (self.t, lvl)
            else:
                self.sampler.set_level("b", self.t, lvl)
                self.stats["timings"]["bubbles"] += time.perf_counter() - T
                self._advance_bubbles(t0, self.t)
                T = time.perf_counter()
                self.sampler.shift()
            self.stats["timings"]["bubbles"] += time.perf_counter() - T
        return info

    def _buoyancy(self, theta) -> np.ndarray:
        """sum_c V_c of the displaced-volume force -(1 - Theta_l) rho_l g [N] (body_force's
        external part; zero for one-/two-way)."""
        return -self.rho_l * float(self.mesh.cell_volume @ (1.0 - theta)) * self.g

    # ---- monitors, output, checkpoints ---------------------------------------------------
    def monitor_state(self):
        from ufvm.monitors import MonitorState

        s = self.solver
        fields = {"u": s.u, "p": s.p, "cfl": self._cell_cfl()}
        if self.cloud is not None and self.cloud.n:
            fields["bubble_x"] = self.cloud.x
            fields["bubble_cell"] = np.where(self.cloud.status == 3, -1, self.cloud.cell)
            fields["bubble_active"] = self.cloud.status == 0
            if self.coupling.volumetric:
                fields["theta_l"] = s.theta
        info = {}
        li = getattr(self, "last_info", None)
        if li is not None:
            info["poisson"] = {"converged": bool(li.poisson_residual <= self.case["solver"]["poisson_tol"] * 1.0001),
                               "iterations": li.poisson_iterations, "residual": li.poisson_residual,
                               "tol": self.case["solver"]["poisson_tol"]}
        return MonitorState(self.step_no, self.t, self.dt or 0.0, self.mesh, fields, info)

    def _cell_cfl(self):
        s = self.solver
        m = self.mesh
        flux = np.abs(s.uN) * m.face_area
        acc = np.zeros(m.n_cells)
        np.add.at(acc, m.face_owner, flux)
        np.add.at(acc, m.face_neighbour[: m.n_internal], flux[: m.n_internal])
        return 0.5 * acc * (self.dt or 0.0) / m.cell_volume

    def cell_data(self):
        """The cell fields of ``output.fields`` (names and units: :data:`CELL_FIELDS`)."""
        s = self.solver
        out = {}
        want = self.case["output"]["fields"]
        w = vorticity(s) if ("vorticity" in want or "omega_z" in want) else None
        for name in want:
            if name == "velocity":
                out[name] = s.u
            elif name == "pressure":
                out[name] = s.p
            elif name == "vorticity":
                out[name] = w
            elif name == "omega_z":
                out[name] = w[:, 2]
            elif name == "theta_l":
                out[name] = s.theta
            elif name == "void_fraction":
                out[name] = 1.0 - s.theta
            elif name == "grad_p":
                out[name] = s.grad_p
        return out

    def bubble_data(self):
        c = self.cloud
        if c is None or c.n == 0:
            return None
        return {"x": c.x, "velocity": c.u, "diameter": c.d, "id": c.id, "status": c.status.astype(np.int32),
                "cell": c.cell}

    def state(self) -> dict:
        st = {"flow": self.solver.state(), "t": np.array(self.t), "step": np.array(self.step_no)}
        if self.cloud is not None:
            c = self.cloud
            st["bubbles"] = {"x": c.x, "u": c.u, "d": c.d, "rho": c.rho, "cell": c.cell, "status": c.status, "id": c.id,
                             "force_avg": c.force_avg_array(), "t_b": np.array(self.t_b),
                             "inj_next": np.array(self.injector.next), "inj_id": np.array(self.injector.next_id),
                             "rng": np.frombuffer(json.dumps(self.injector.rng.bit_generator.state).encode(), np.uint8),
                             "counts": np.frombuffer(json.dumps(c.counts).encode(), np.uint8)}
            lv = {}
            for which, (tl, level) in self.sampler.levels.items():
                lv[f"{which}_t"] = np.array(tl)
                lv.update({f"{which}_{k}": v for k, v in _level_state(level).items()})
            st["levels"] = lv
            if self.staggered:
                tprev, lp = self._level_prev
                b = self.sampler.levels.get("b")
                st["prev_level"] = {"t": np.array(tprev), **_level_state(lp),
                                    "same_as_b": np.array(b is not None and b[1] is lp)}
        return st

    def set_state(self, st: dict):
        from ufvm.bubbles.cloud import BubbleCloud

        self.solver.set_state(st["flow"])
        self.t = float(st["t"])
        self.step_no = int(st["step"])
        if self.cloud is not None and "bubbles" in st:
            b = st["bubbles"]
            self.cloud = BubbleCloud.from_state(b)
            self.t_b = float(b["t_b"])
            self.injector.next = int(b["inj_next"])
            self.injector.next_id = int(b["inj_id"])
            self.injector.rng.bit_generator.state = json.loads(bytes(np.asarray(b["rng"], np.uint8)).decode())
            self.sampler.levels = {}
            lv = st.get("levels", {})
            for which in ("a", "b"):
                if f"{which}_t" in lv:
                    pre = f"{which}_"
                    d = {k[len(pre):]: v for k, v in lv.items() if k.startswith(pre) and k != f"{which}_t"}
                    self.sampler.set_level(which, float(lv[f"{which}_t"]), self._level_from_state(d))
            if "prev_level" in st:
                pr = dict(st["prev_level"])
                tprev = float(pr.pop("t"))
                same = bool(pr.pop("same_as_b", False))
                if same and "b" in self.sampler.levels:
                    self._level_prev = (tprev, self.sampler.levels["b"][1])
                else:
                    self._level_prev = (tprev, self._level_from_state(pr))
        self.budget = self._make_budget()  # the budget of a restarted run starts at the restart

    def _level_from_state(self, d: dict):
        """A sampler level from its checkpoint arrays: a LocalLevel (u, u_prev, grad_p, ub,
        last_dt), a dense one (vals, grads), or the interp_fields() dict of older checkpoints."""
        from ufvm.bubbles.interp import DenseLevel
        from ufvm.bubbles.local_fields import LocalLevel

        if "u_prev" in d:
            return LocalLevel.from_state(self.solver.geom, d)
        if "vals" in d:
            return DenseLevel(np.array(d["vals"]), np.array(d["grads"]))
        return self._dense_level({k: np.array(v) for k, v in d.items()})

    def summary(self) -> dict:
        s = self.solver
        m = self.mesh
        pit = np.array(self.stats["poisson_iterations"] or [0])
        tim = self.stats["timings"]
        cells_steps = max(1, m.n_cells * max(1, self.step_no))
        out = {
            "steps": self.step_no,
            "time": self.t,
            "cells": m.n_cells,
            "mesh": m.name,
            "kinetic_energy": float(s.kinetic_energy()),
            "max_velocity": float(np.sqrt((s.u**2).sum(1)).max()),
            "liquid_momentum": s.liquid_momentum().tolist(),
            "max_continuity_residual": self.stats["continuity_residual"],
            "poisson_iterations_mean": float(pit.mean()),
            "poisson_iterations_max": int(pit.max()),
            "timings_s": {k: round(v, 4) for k, v in tim.items()},
            "time_per_cell_step_s": tim["flow_total"] / cells_steps,
        }
        w = vorticity(s)[:, 2]
        out["max_abs_vorticity_z"] = float(np.abs(w).max())
        if self.cloud is not None:
            c = self.cloud
            out["coupling"] = self.bub["coupling"]
            out["bubbles"] = {
                "n": int(c.n),
                "active": int((c.status == 0).sum()),
                "counts": {k: int(v) for k, v in c.counts.items()},
                "x": c.x.tolist(),
                "u": c.u.tolist(),
                "diameter": c.d.tolist(),
                "time_level": self.t_b,
            }
            if self.coupling.volumetric:
                out["theta_l_min"] = float(s.theta.min())
                out["displaced_volume"] = float(m.cell_volume @ (1 - s.theta))
            out["bubble_momentum"] = self.budget.bubbles().tolist()
        out["momentum_budget"] = self.budget.report()
        return out


def _level_state(level) -> dict:
    """Checkpoint arrays of a sampler level (see Simulation._level_from_state)."""
    if level.kind == "local":
        return level.state()
    return {"vals": level.vals, "grads": level.grads}


# --------------------------------------------------------------------------- run
def run_plugins(sim: Simulation, case: dict, out_dir: Path, restart=None, case_hash: str | None = None,
                extra=(), stop=None) -> list:
    """The plugins of ``ufvm run``, in their order: monitors (the last good state written
    when one rejects a step), the step log, the progress bar, the VTK series, checkpoints,
    the signal stop; then ``extra`` (e.g. the case's ``[[plugins]]``)."""
    from ufvm.plugins import Checkpoints, MonitorGuard, ProgressBar, SignalStop, StepLog, VTKOutput

    o, ck = case["output"], case["checkpoint"]
    from ufvm.case.loader import hashed_view

    cks = Checkpoints(out_dir / "checkpoints", case_hash=case_hash, every_steps=ck["every_steps"], keep=ck["keep"],
                      case_view=hashed_view(case))
    plugins = [MonitorGuard(cks), StepLog(case["output"].get("log_every", 100)),
               ProgressBar(case["case"]["name"] or "run")]
    if o["vtk"]:
        plugins.append(VTKOutput(out_dir, o["every_steps"], o["every_time"], restart=restart is not None))
    plugins += [cks, SignalStop(cks, stop), *extra]
    return plugins


def run_case(case: dict, out_dir, restart=None, stop=None) -> dict:
    """Run a validated case; write VTU/PVD, checkpoints and return the summary dict.
    ``stop``: a flag (``ufvm.monitors.graceful_termination``'s); when it is set the run
    writes a checkpoint and raises Interrupted after the step."""
    out_dir = Path(out_dir)
    if case["flow"]["mode"] == "analytic":
        return _run_analytic(case, out_dir)
    from ufvm.case.loader import case_hash
    from ufvm.driver import Driver, make_plugins
    from ufvm.io import checkpoint
    from ufvm.plugins import Checkpoints

    sim = Simulation(case, out_dir)
    h = case_hash(case)
    if restart is not None:
        from ufvm.case.loader import hashed_view

        st, meta = checkpoint.read(restart, case_hash=h, case_view=hashed_view(case))
        checkpoint.restore_state(sim, st, restart)  # field by field: CheckpointError, never a traceback
        log.info("restarted from %s at step %d, t = %.6g s", restart, sim.step_no, sim.t)
    plugins = run_plugins(sim, case, out_dir, restart, h, extra=make_plugins(case.get("plugins", ()), out_dir),
                          stop=stop)
    T0 = time.perf_counter()
    Driver(sim, plugins, case=case).run()
    final = next(p for p in plugins if isinstance(p, Checkpoints)).last
    summ = sim.summary()
    summ["wall_loop_s"] = round(time.perf_counter() - T0, 3)
    summ["final_checkpoint"] = str(final)
    _log_budget(summ["momentum_budget"])
    return summ


def _log_budget(b: dict):
    """One ufvm.log line for the momentum budget of summary.json (ufvm.diagnostics.momentum)."""
    imp = {k: v for k, v in b["impulses"].items() if any(v)}
    log.info("momentum budget since step %d [kg m/s]: liquid %s + bubbles %s = %s, initial %s, impulses %s; "
             "residual %s (%.2e of the scale %.3e)%s", b["since_step"], _vec(b["liquid"]), _vec(b["bubbles"]),
             _vec(b["total"]), _vec(b["initial_total"]), {k: _vec(v) for k, v in imp.items()} or "none",
             _vec(b["residual"]), b["relative_residual"], b["scale"],
             f"; A.6 interior pressure imbalance {_vec(b['pressure_interior'])}" if any(b["pressure_interior"]) else "")


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def _run_analytic(case: dict, out_dir: Path) -> dict:
    """Bubble-only run in a prescribed analytic flow (no mesh): the paper's direct
    integration.  Writes bubbles.csv (trajectories) and, with output.vtk, a VTP series."""
    from ufvm.bubbles.direct import run_case as run_direct_case

    T0 = time.perf_counter()
    tr = run_direct_case(case, record_dt=case["output"]["every_time"])
    out_dir.mkdir(parents=True, exist_ok=True)
    tr.write_csv(out_dir / "bubbles.csv")
    if case["output"]["vtk"]:
        from ufvm.io.vtk import VTKSeries

        series = VTKSeries(out_dir, None, resume=False)
        for k in range(tr.t.size):
            series.write(k, float(tr.t[k]), None, {"x": tr.x[k], "velocity": tr.u[k], "status": tr.status[k].astype(np.int32)})
    return {
        "steps": int(tr.t.size - 1),
        "time": float(tr.t[-1]),
        "flow": case["flow"]["analytic"]["name"],
        "bubbles": {"n": int(tr.x.shape[1]), "x": tr.x[-1].tolist(), "u": tr.u[-1].tolist()},
        "wall_loop_s": round(time.perf_counter() - T0, 3),
    }
