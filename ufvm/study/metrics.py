"""Study metrics: what ``[[metric]]`` of a study file measures on each run (``ufvm study``).

Every metric kind is a name in :data:`METRICS` (the ``type`` of a ``[[metric]]`` table), a class
with

- ``keys``: the schema keys of its table (beside ``type`` and ``name``), validated up front with
  the case schema engine;
- ``check(spec, file)`` (optional): cross-key checks at load time (CaseError);
- ``sampler(spec)`` (optional): a driver plugin (:mod:`ufvm.plugins` protocol) that samples the
  run while it goes, with ``state()`` / ``set_state(st)`` of numpy arrays so a killed study
  resumes it from the run's checkpoint;
- ``value(spec, sim, case, summary, sampler)``: the metric at the end of the run (a number, a
  list or a table; ``summary`` holds the run's summary and the metrics measured before it, under
  ``metrics``).

A case-specific study adds its kinds by registering them here (``@METRICS.register("name")``)
in a module that :func:`load_kinds` imports.
"""

from __future__ import annotations

from typing import Any

from ufvm.case.schema import REQUIRED as REQ
from ufvm.case.schema import Key
from ufvm.errors import CaseError
from ufvm.registry import Registry

METRICS: Registry = Registry("study metric")

#: modules that register more metric kinds (imported by :func:`load_kinds`)
KIND_MODULES: tuple[str, ...] = ("ufvm.study.metrics_vortex_tube",)


def load_kinds() -> Registry:
    """The registry with every metric kind registered (the modules of KIND_MODULES imported)."""
    import importlib

    for mod in KIND_MODULES:
        importlib.import_module(mod)
    return METRICS


def reference_velocity(spec, case):
    """The exact velocity ``f(x (n,3), t) -> (n,3)`` an error norm compares with: the analytic
    flow ``spec["flow"]`` (ufvm.analytic.flows) with ``spec["params"]``, or with ``flow =
    "initial"`` the flow the case starts from (``initial.type``, ``initial.params``): the
    analytic flow of that name where there is one (rankine, lamb_oseen, gaussian), else the
    initial condition's factory taken at time t where it has a ``t`` parameter (taylor_green:
    its exact decay)."""
    import inspect

    from ufvm.analytic.flows import ANALYTIC_FLOWS, make_flow

    if spec["flow"] != "initial":
        return make_flow(spec["flow"], dict(spec["params"])).velocity
    from ufvm.flow.initial import INITIAL_CONDITIONS

    init = case["initial"]
    params = {**dict(init["params"]), **dict(spec["params"])}
    if init["type"] in ANALYTIC_FLOWS.names():  # the vortices: the analytic flow of that name
        return make_flow(init["type"], params).velocity
    make = INITIAL_CONDITIONS.get(init["type"])
    if "t" in inspect.signature(make).parameters:
        return lambda x, t: make(**params, t=t)(x)[0]
    f = make(**params)
    return lambda x, t: f(x)[0]


def cell_average(mesh, f, nsub: int = 4):
    """Volume average of a planar field ``f(x (k,3)) -> (k,3)`` over each wedge of an extruded
    triangle mesh: the bottom triangle split into 4^nsub similar triangles, each sampled at its
    centroid (at the cell centroid's z)."""
    import numpy as np

    ct = np.asarray(mesh.cell_type)
    if not np.all(ct == 13):
        raise CaseError("average = true needs a mesh of wedges (extruded triangles)", key="metric.average")
    nodes = np.asarray(mesh.cell_node_idx).reshape(-1, 6)[:, :3]
    P = mesh.points[nodes]  # (n, 3 vertices, 3)
    z = mesh.cell_centroid[:, 2]
    tri = [np.eye(3)]
    for _ in range(nsub):
        nxt = []
        for t in tri:
            m01, m12, m20 = (t[0] + t[1]) / 2, (t[1] + t[2]) / 2, (t[2] + t[0]) / 2
            nxt += [np.array([t[0], m01, m20]), np.array([m01, t[1], m12]), np.array([m20, m12, t[2]]),
                    np.array([m01, m12, m20])]
        tri = nxt
    out = np.zeros((mesh.n_cells, 3))
    for b in (t.mean(0) for t in tri):
        x = np.einsum("j,cjd->cd", b, P)
        x[:, 2] = z
        out += f(x)
    return out / len(tri)


def error_norm(spec, sim, case, t=None) -> float:
    """The error norm of ``spec`` (an error_norm or error_history table) on the state of
    ``sim`` now (at ``t``, default ``sim.t``)."""
    import numpy as np

    t = sim.t if t is None else t
    ref = reference_velocity(spec, case)
    m = sim.mesh
    s = sim.solver
    if spec["on"] == "faces":  # u_N against u_ref(x_f) . N over the internal faces, area-weighted
        g = s.geom
        ni = g.ni
        uNe = np.einsum("fi,fi->f", ref(m.face_centroid[:ni], t), g.normal[:ni])
        return float(np.sqrt(np.sum((s.uN[:ni] - uNe) ** 2 * g.area[:ni]) / g.area[:ni].sum()) / spec["scale"])
    V = m.cell_volume
    if spec["average"]:
        ue = cell_average(m, lambda x: ref(x, t), spec["subdivisions"])
    else:
        ue = ref(m.cell_centroid, t)
    comp = list(spec["components"])
    d2 = ((s.u - ue)[:, comp] ** 2).sum(1) * V
    if spec["radius"] is not None:
        mask = np.hypot(m.cell_centroid[:, 0], m.cell_centroid[:, 1]) <= spec["radius"]
        return float(np.sqrt(np.sum(d2[mask]) / V[mask].sum()) / spec["scale"])
    return float(np.sqrt(np.sum(d2) / V.sum()) / spec["scale"])


_ERROR_KEYS = [
    Key("flow", "str", "initial", "the exact flow: an analytic flow (ufvm.analytic.flows), or \"initial\": the "
        "case's initial condition at the run's time (its exact decay: taylor_green, lamb_oseen)"),
    Key("params", "table", {}, "parameters of the analytic flow (with flow = \"initial\": over initial.params)"),
    Key("components", "list[int]", [0, 1, 2], "velocity components compared", min=0, max=2),
    Key("scale", "float", 1.0, "the norm is divided by it (e.g. u_max)", unit="m/s",
        min=0.0, min_inclusive=False),
    Key("radius", "float", None, "only cells with sqrt(x^2 + y^2) <= radius", unit="m",
        min=0.0, min_inclusive=False),
    Key("average", "bool", False, "compare with the exact velocity averaged over each cell (wedge meshes) "
        "instead of its value at the centroid"),
    Key("subdivisions", "int", 4, "average = true: each triangle split into 4^subdivisions", min=0, max=8),
    Key("on", "str", "cells", "cells: volume-weighted over the cell velocities; faces: area-weighted over "
        "the internal face velocities u_N", choices=("cells", "faces")),
]


@METRICS.register("error_norm")
class ErrorNorm:
    """Volume-weighted L2 norm of u - u_exact over the cells (optionally within a radius, or
    against cell averages), or area-weighted over the face velocities, divided by ``scale``, at
    the end of the run."""

    keys = _ERROR_KEYS

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        return error_norm(spec, sim, case)


class _ErrorHistorySampler:
    """The error norm at the start and every ``every`` steps (or at ``samples`` evenly spaced
    steps of a fixed-step run, and at its last step)."""

    def __init__(self, spec):
        self.spec = spec
        self.t: list[float] = []
        self.e: list[float] = []
        self.every = spec["every"]
        self.last = None

    def start(self, drv):
        sim = drv.sim
        tm = drv.case["time"]
        if not tm["adaptive"] and tm["dt"]:
            self.last = int(round(tm["end"] / tm["dt"]))
            if self.every is None:
                self.every = max(1, self.last // self.spec["samples"])
        self.every = self.every or 1
        if sim.step_no == 0 and not self.t:
            self._take(drv)

    def _take(self, drv):
        self.t.append(float(drv.sim.t))
        self.e.append(error_norm(self.spec, drv.sim, drv.case))

    def after_step(self, drv):
        k = drv.sim.step_no
        if k % self.every == 0 or k == self.last:
            self._take(drv)

    def state(self):
        import numpy as np

        return {"t": np.array(self.t, float), "e": np.array(self.e, float)}

    def set_state(self, st):
        self.t = [float(x) for x in st["t"]]
        self.e = [float(x) for x in st["e"]]


@METRICS.register("error_history")
class ErrorHistory:
    """The error norm of error_norm over the run: ``{"t": [...], "values": [...]}`` (at the
    start, every ``every`` steps or at ``samples`` evenly spaced steps, and the last step);
    a chart with ``history = true`` draws it against time (paper Fig. 5)."""

    keys = [*_ERROR_KEYS,
            Key("samples", "int", 10, "fixed-step runs: samples over the run (every = steps // samples)", min=1),
            Key("every", "int", None, "steps between samples (default from samples)", min=1)]
    sampler = _ErrorHistorySampler

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        return {"t": list(sampler.t), "values": list(sampler.e)}


class _StartEnergy:
    """The liquid kinetic energy of the run's initial state (step 0)."""

    def __init__(self, spec):
        self.e0 = None

    def start(self, drv):
        if drv.sim.step_no == 0:
            self.e0 = float(drv.sim.solver.kinetic_energy())

    def state(self):
        import numpy as np

        return {"e0": np.array([np.nan if self.e0 is None else self.e0])}

    def set_state(self, st):
        import math

        v = float(st["e0"][0])
        self.e0 = None if math.isnan(v) else v


@METRICS.register("energy_change")
class EnergyChange:
    """E(T) / E(0) - 1 of the liquid kinetic energy (E(0): the initial state after its
    projection; e.g. the energy drift of an inviscid run)."""

    keys: list = []
    sampler = _StartEnergy

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        if sampler is None or sampler.e0 is None:
            return None
        return float(sim.solver.kinetic_energy()) / sampler.e0 - 1.0


@METRICS.register("spacing")
class Spacing:
    """The mesh spacing h: sqrt(A / cells per layer) of a layered mesh, or (V / n)^(1/3)."""

    keys = [Key("dims", "int", 2, "2: in-plane spacing sqrt(A / n) of layered meshes; 3: "
                "(V / n)^(1/3)", min=2, max=3),
            Key("area", "float", None, "dims = 2: the cross-section A (default: the mesh's, "
                "V / L_z)", unit="m^2", min=0.0, min_inclusive=False)]

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        import numpy as np

        m = sim.mesh
        if spec["dims"] == 3:
            return float((m.cell_volume.sum() / m.n_cells) ** (1 / 3))
        z = m.cell_centroid[:, 2]
        lz = float(m.bbox[1, 2] - m.bbox[0, 2])
        nz = len(np.unique(np.round(z / lz, 6)))
        area = spec["area"] if spec["area"] is not None else m.cell_volume.sum() / lz
        return float(np.sqrt(area / (m.n_cells / nz)))


@METRICS.register("summary")
class SummaryValue:
    """A value of the run's summary (docs/summary-keys.md), or of an earlier metric
    (``metrics.NAME.KEY``)."""

    analytic = True  # also measured on a bubble-only run in an analytic flow (flow.mode = "analytic")

    keys = [Key("key", "str", REQ, "a key of the run's summary (docs/summary-keys.md); dotted "
                "for nested keys")]

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        v: Any = summary
        parts = spec["key"].split(".")
        for i, part in enumerate(parts):
            if not isinstance(v, dict) or part not in v:
                if i > 0 and parts[0] == "metrics":  # an earlier metric without that value (no samples)
                    return None
                raise CaseError(f"summary key {spec['key']!r} not in the run's summary (docs/summary-keys.md)",
                                key=f"metric {spec['name']}")
            v = v[part]
        return v


@METRICS.register("cost")
class Cost:
    """Wall time of the run's time loop [s]."""

    analytic = True

    keys: list = []

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        return summary.get("wall_loop_s")


class _SettlingSampler:
    """Bubble positions about the eq-28 vortex centroid, every ``every`` steps inside the
    window."""

    def __init__(self, spec):
        self.spec = spec
        self.rows: list[list[float]] = []  # t, xc, yc, then x, y per bubble id
        self.seed = (0.0, 0.0)

    def after_step(self, drv):
        t0, t1 = self.spec["window"]
        sim = drv.sim
        if not (t0 - 1e-9 <= sim.t <= t1 + 1e-9) or sim.step_no % self.spec["every"]:
            return
        import numpy as np

        from ufvm.plugins import vortex_centre

        c = vortex_centre(sim, seed=self.seed, radius=2 * self.spec["r_c"], sign=self.spec["sense"])
        self.seed = (float(c[0]), float(c[1]))
        order = np.argsort(sim.cloud.id)
        xb = sim.cloud.x[order, :2]
        self.rows.append([sim.t, *self.seed, *xb.ravel().tolist()])

    def state(self):
        import numpy as np

        rows = np.array(self.rows, float) if self.rows else np.zeros((0, 0))
        return {"rows": rows, "seed": np.array(self.seed)}

    def set_state(self, st):
        self.rows = [list(r) for r in st["rows"]]
        self.seed = tuple(float(x) for x in st["seed"])


@METRICS.register("settling")
class Settling:
    """Settling point (r_s / r_c, theta_s) of each bubble: its position about the eq-28
    vorticity centroid averaged over a window; optionally the eqs 19-23 point beside it."""

    keys = [Key("window", "list[float]", REQ, "averaging window [t0, t1]", unit="s"),
            Key("every", "int", 5, "steps between samples in the window", min=1),
            Key("r_c", "float", REQ, "core radius: r_s is given in r_c and the vortex centroid "
                "window is 2 r_c", unit="m", min=0.0, min_inclusive=False),
            Key("sense", "int", -1, "sign of the vortex's omega_z", min=-1, max=1),
            Key("theory_gamma_factor", "float", None, "also the eqs 19-23 settling point of "
                "this fraction of initial.params.gamma (e.g. 0.88)", min=0.0, min_inclusive=False)]

    sampler = _SettlingSampler

    @staticmethod
    def check(spec, file):
        if len(spec["window"]) != 2 or spec["window"][0] > spec["window"][1]:
            raise CaseError(f"expected [t0, t1] with t0 <= t1, got {spec['window']!r}", file=file,
                            key=f"metric {spec['name']}.window")

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        import numpy as np

        if not sampler.rows:
            return {"error": "no samples in the window"}
        a = np.array(sampler.rows)
        dx = a[:, 3::2] - a[:, 1:2]
        dy = a[:, 4::2] - a[:, 2:3]
        rc = spec["r_c"]
        r = np.hypot(dx, dy).mean(0) / rc
        th = np.arctan2(dy, dx).mean(0)
        out = {"r_s_over_rc": r.tolist(), "theta_s": th.tolist(), "n_samples": int(a.shape[0])}
        f = spec["theory_gamma_factor"]
        if f is not None:
            from ufvm.analytic.flows import GaussianVortex
            from ufvm.analytic.settling import NoSettlingPoint, settling_location

            g = f * float(case["initial"]["params"]["gamma"])
            # ids are in release order: all released at the same time here, table order
            d = [inj["diameter"] for inj in case["bubbles"]["inject"] for _ in range(inj["count"])]
            rt, tt, dist = [], [], []
            for j, db in enumerate(d):
                try:
                    s = settling_location(GaussianVortex(gamma0=g, rc=rc), db)
                    rt.append(s.r_s / rc)
                    tt.append(s.theta_s)
                    dist.append(float(np.hypot(r[j] * np.cos(th[j]) - rt[-1] * np.cos(tt[-1]),
                                               r[j] * np.sin(th[j]) - rt[-1] * np.sin(tt[-1]))))
                except NoSettlingPoint:
                    rt.append(float("nan"))
                    tt.append(float("nan"))
                    dist.append(float("nan"))
            out.update({"theory_r_s_over_rc": rt, "theory_theta_s": tt, "distance_to_theory_over_rc": dist,
                        "mean_distance_to_theory_over_rc": float(np.nanmean(dist)) if dist else None})
        return out


@METRICS.register("direct_settling")
class DirectSettling:
    """Settling point of each bubble of a run in an analytic vortex (flow.mode = "analytic",
    no flow solve: the direct integration of section III.A): its (r / r_c, theta) about the
    vortex's centre averaged over the records of a window, and the eqs 19-23 point of the
    same vortex (Gamma_0 times theory_gamma_factor) beside it."""

    analytic = True
    keys = [Key("window", "list[float]", REQ, "averaging window: the run's records (output.every_time "
                "apart) of t0 < t <= t1", unit="s"),
            Key("theory_gamma_factor", "float", 1.0, "the theory's vortex: Gamma_0 times this (the paper's "
                "Fig. 3 curve: 0.88)", min=0.0, min_inclusive=False)]

    @staticmethod
    def check(spec, file):
        Settling.check(spec, file)

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        import dataclasses

        import numpy as np

        from ufvm.analytic.settling import NoSettlingPoint, settling_location

        flow, tr = sim.flow, sim.trajectories
        t0, t1 = spec["window"]
        k = (tr.t > t0 + 1e-9) & (tr.t < t1 + 1e-9)  # the records of t0 < t <= t1
        if not k.any():
            return {"error": f"no records in the window {spec['window']}"}
        rc = flow.rc
        r, th = (a.reshape(int(k.sum()), -1) for a in flow.polar(tr.x[k].reshape(-1, 3)))
        out = {"r_s_over_rc": (r.mean(0) / rc).tolist(), "theta_s": th.mean(0).tolist(), "n_samples": int(k.sum())}
        theory = dataclasses.replace(flow, gamma0=flow.gamma0 * spec["theory_gamma_factor"])
        b = case["bubbles"]
        gx, gy, gz = (float(v) for v in case["physics"]["gravity"])
        if gx or gz:
            return {"error": "the settling theory (eqs 19-23) takes gravity along -y"}
        kw = dict(rho_l=case["fluid"]["rho"], mu_l=case["fluid"]["mu"], g=-gy,
                  drag=b["drag"], lift=b["lift"], c_am=b["C_AM"], c_l=b["C_L"] or 0.0)
        d = [inj["diameter"] for inj in b["inject"] for _ in range(inj["count"])]
        rho = [inj["density"] for inj in b["inject"] for _ in range(inj["count"])]
        cols = {c: [] for c in ("theory_r_s_over_rc", "theory_theta_s", "Re_b", "C_D", "C_L")}
        for db, rb in zip(d, rho):
            try:
                s = settling_location(theory, db, rho_b=rb, **kw)
                vals = (s.r_s / rc, s.theta_s, s.re_b, s.c_d, s.c_l)
            except NoSettlingPoint:
                vals = (float("nan"),) * 5
            for c, v in zip(cols, vals):
                cols[c].append(float(v))
        out.update(cols)
        out["dr_over_rc"] = [a - b_ for a, b_ in zip(out["r_s_over_rc"], cols["theory_r_s_over_rc"])]
        out["dtheta"] = [a - b_ for a, b_ in zip(out["theta_s"], cols["theory_theta_s"])]
        return out


def vortex_state(sim, seed, r_c: float, eta_1: float = 1.27, sense: int = -1, fit_radius: float = 2.5,
                 n_r: int = 40):
    """(centre (2,), fitted Gamma_0, fitted r_c, circulation within 2 r_c) of the vortex of
    omega_z sign ``sense``: the eq-28 centroid in a 2 r_c window about ``seed``, eq. 18 fitted
    to the azimuthally averaged vorticity about it (r < fit_radius r_c)."""
    import numpy as np

    from ufvm.diagnostics.vortex import (circulation, fit_gaussian_profile, radial_profile, vorticity,
                                         vorticity_centroid)

    mesh = sim.mesh
    om = vorticity(sim.solver)[:, 2]
    X = mesh.cell_centroid
    V = mesh.cell_volume
    c = np.array(vorticity_centroid(X, om, V, seed=seed, radius=2 * r_c, sign=sense))
    r, w = radial_profile(X, om, c, fit_radius * r_c, n_r=n_r, volume=V)
    g_fit, rc_fit, _ = fit_gaussian_profile(r, w, eta_1, rc_guess=r_c)
    lz = float(mesh.bbox[1, 2] - mesh.bbox[0, 2])
    circ = sense * circulation(X, om, V, c, 2 * r_c, lz)
    return c, g_fit, rc_fit, circ


class _VortexRecordSampler:
    """The vortex (eq-28 centroid, eq-18 fit, circulation within 2 r_c) and the bubbles (x, y
    and status by id) at the start, every ``every`` steps inside the window, every
    ``record_every`` s outside it, and at the last step of a fixed-step run."""

    FIELDS = ("t", "xb", "status", "centre", "gamma_fit", "rc_fit", "circ2rc")

    def __init__(self, spec):
        self.spec = spec
        self.rec: dict[str, list] = {k: [] for k in self.FIELDS}
        self.last = None
        self.rec_every = None

    def start(self, drv):
        tm = drv.case["time"]
        if not tm["adaptive"] and tm["dt"]:
            self.last = int(round(tm["end"] / tm["dt"]))
            self.rec_every = max(1, int(round(self.spec["record_every"] / tm["dt"])))
        if drv.sim.step_no == 0 and not self.rec["t"]:
            self._take(drv)

    def _take(self, drv):
        import numpy as np

        sp = self.spec
        sim = drv.sim
        seed = self.rec["centre"][-1] if self.rec["centre"] else np.zeros(2)
        c, g, rc, circ = vortex_state(sim, seed, sp["r_c"], sp["eta_1"], sp["sense"])
        order = np.argsort(sim.cloud.id)
        for k, v in (("t", sim.t), ("xb", sim.cloud.x[order, :2].copy()), ("status", sim.cloud.status[order].copy()),
                     ("centre", c), ("gamma_fit", g), ("rc_fit", rc), ("circ2rc", circ)):
            self.rec[k].append(v)

    def after_step(self, drv):
        k = drv.sim.step_no
        t0, t1 = self.spec["window"]
        in_window = t0 - 1e-9 <= drv.sim.t <= t1 + 1e-9
        if (in_window and k % self.spec["every"] == 0) or (self.rec_every and k % self.rec_every == 0) \
                or k == self.last:
            self._take(drv)

    def state(self):
        import numpy as np

        return {k: np.array(v, dtype=np.int64 if k == "status" else float) for k, v in self.rec.items()}

    def set_state(self, st):
        self.rec = {k: [x for x in st[k]] for k in self.FIELDS}


@METRICS.register("vortex_record")
class VortexRecord:
    """The record of :class:`_VortexRecordSampler`: ``{"t", "xb" (samples x bubbles x 2),
    "status", "centre", "gamma_fit", "rc_fit", "circ2rc", "window"}`` (Fig. 3: the settling
    point relative to the vortex and the vortex's own decay; cases/gaussian_vortex/analysis.py)."""

    keys = [Key("window", "list[float]", REQ, "the averaging window [t0, t1]: samples every `every` steps", unit="s"),
            Key("every", "int", 5, "steps between samples in the window", min=1),
            Key("record_every", "float", 0.05, "time between samples outside the window", unit="s",
                min=0.0, min_inclusive=False),
            Key("r_c", "float", REQ, "core radius: the centroid window is 2 r_c, the fit r < 2.5 r_c", unit="m",
                min=0.0, min_inclusive=False),
            Key("eta_1", "float", 1.27, "eta_1 of the fitted eq. 18 profile", min=0.0, min_inclusive=False),
            Key("sense", "int", -1, "sign of the vortex's omega_z", min=-1, max=1)]
    sampler = _VortexRecordSampler

    @staticmethod
    def check(spec, file):
        Settling.check(spec, file)

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        import numpy as np

        out = {k: np.asarray(v).tolist() for k, v in sampler.rec.items()}
        out["window"] = list(spec["window"])
        return out


class _BubbleTrackSampler:
    """Every bubble (by id, release order) after every step (and at the start): x, u, status,
    the flow time t and the bubbles' time level t_b; the eq-28 vortex centroid at the start,
    every ``centroid_every`` steps and at the last step of a fixed-step run; the solver's
    Courant number of the first step."""

    FIELDS = ("t", "t_b", "x", "u", "status", "t_centroid", "centroid")

    def __init__(self, spec):
        self.spec = spec
        self.rec: dict[str, list] = {k: [] for k in self.FIELDS}
        self.cfl0 = None
        self.last = None

    def _n_ids(self, drv):
        return sum(inj["count"] for inj in (drv.case.get("bubbles") or {}).get("inject") or [])

    def _bubbles(self, drv):
        import numpy as np

        n = self._n_ids(drv)
        x, u = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        st = np.full(n, -1, dtype=np.int64)
        c = drv.sim.cloud
        if c is not None and c.n:
            ids = np.asarray(c.id, int)
            x[ids], u[ids], st[ids] = c.x, c.u, c.status
        return x, u, st

    def _centroid(self, drv):
        from ufvm.plugins import vortex_centre

        seed = tuple(self.rec["centroid"][-1]) if self.rec["centroid"] else (0.0, 0.0)
        c = vortex_centre(drv.sim, seed=seed, radius=2 * self.spec["r_c"], sign=self.spec["sense"])
        self.rec["t_centroid"].append(float(drv.sim.t))
        self.rec["centroid"].append([float(c[0]), float(c[1])])

    def start(self, drv):
        sim = drv.sim
        tm = drv.case["time"]
        if not tm["adaptive"] and tm["dt"]:
            self.last = int(round(tm["end"] / tm["dt"]))
            if self.cfl0 is None:
                self.cfl0 = float(sim.solver.cfl(tm["dt"]))
        if sim.step_no == 0 and not self.rec["t"]:
            x, u, st = self._bubbles(drv)
            self.rec["t"].append(float(sim.t))
            self.rec["x"].append(x)
            self.rec["u"].append(u)
            self.rec["status"].append(st)
            self._centroid(drv)

    def after_step(self, drv):
        sim = drv.sim
        x, u, st = self._bubbles(drv)
        self.rec["t"].append(float(sim.t))
        self.rec["t_b"].append(float(getattr(sim, "t_b", sim.t)))
        self.rec["x"].append(x)
        self.rec["u"].append(u)
        self.rec["status"].append(st)
        k = sim.step_no
        if k % self.spec["centroid_every"] == 0 or k == self.last:
            self._centroid(drv)

    def state(self):
        import numpy as np

        st = {k: np.array(v, dtype=np.int64 if k == "status" else float) for k, v in self.rec.items()}
        st["cfl0"] = np.array([np.nan if self.cfl0 is None else self.cfl0])
        return st

    def set_state(self, st):
        import math

        self.rec = {k: [x for x in st[k]] for k in self.FIELDS}
        v = float(st["cfl0"][0])
        self.cfl0 = None if math.isnan(v) else v


@METRICS.register("bubble_track")
class BubbleTrack:
    """The record of :class:`_BubbleTrackSampler`: ``{"t", "t_b", "x" (records x bubbles x 3),
    "u", "status", "t_centroid", "centroid", "cfl0", "u_max_end"}`` (Figs 6-7: the trajectory
    against direct integration, cases/rankine_bubble/analysis.py)."""

    keys = [Key("centroid_every", "int", 5, "steps between vortex-centroid samples", min=1),
            Key("r_c", "float", REQ, "core radius: the centroid window is 2 r_c", unit="m", min=0.0,
                min_inclusive=False),
            Key("sense", "int", -1, "sign of the vortex's omega_z", min=-1, max=1)]
    sampler = _BubbleTrackSampler

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        import numpy as np

        out = {k: np.asarray(v).tolist() for k, v in sampler.rec.items()}
        out["cfl0"] = sampler.cfl0
        out["u_max_end"] = float(np.sqrt((sim.solver.u ** 2).sum(1)).max())
        return out
