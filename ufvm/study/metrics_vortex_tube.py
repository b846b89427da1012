"""Metric kinds of the travelling vortex-tube study (Finn, Shams & Apte 2010, section IV;
``cases/vortex_tube/study.toml``), registered in :data:`ufvm.study.metrics.METRICS`.

* ``vortex_track``: the moving core, sampled every step by the eq-28 vorticity centroid
  (:func:`ufvm.diagnostics.vortex.measure_vortex`: centre, peak vorticity, L_vx of eq. 30,
  circulation, core radius); it ends the run when X_c reaches ``stop_x``, takes the core
  snapshots of Figs 11 and 16, and, on a run that continues its precursor, is the injection
  schedule (``release_offset``: each bubble released at a point fixed relative to the moving
  core).  Value: the travel (U_c, Y_c, the late core velocity), the state at the end, the
  decay rate of L_vx over a window (eq. 31); the series in the run folder (``track.csv``).
  ``decay_fit = "cell_crossing"`` fits that rate with the cell-crossing oscillation modelled,
  ``area_file`` records L_vx with the disc's rim cells weighted by their share of the disc
  (:func:`angular_momentum_area`) beside it (docs/decisions.md "Vortex-tube study: L_vx across
  the cells").
* ``tracked_settling``: every bubble about the tracked core, every step (``bubbles.csv``);
  value: the settling point (r_s / r_c, theta_s) of each diameter, averaged over the bubbles
  still free and the samples with X_c in a window (Table VI).  ``core_time = "bubbles"`` pairs
  the bubbles with the core at their own time level (t^{n+3/2} in the coupled runs, t^{n+1} in
  the one-way run) instead of the flow's.

The cross-run numbers (W of eq. 29 and E of eq. 32 between a coupled run and the one-way run
of its strength, R_rel, the paper's tables beside ours) and the figures are
``cases/vortex_tube/analysis.py``'s, read from these files.

X positions are in h_jet (``h_jet``, 0.1 m), radii in r_c (``r_c``, the paper's 1.145 cm).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ufvm.case.schema import REQUIRED as REQ
from ufvm.case.schema import Key
from ufvm.errors import CaseError
from ufvm.study.metrics import METRICS

H_JET = 0.1         # m, jet height (Table IV)
RC_PAPER = 0.01145  # m, the paper's core radius
T_JET = 0.27        # s, the jet pulse (Table IV)

#: the columns of track.csv
TRACK_KEYS = ("t", "xc", "yc", "omega_peak", "l_vx", "gamma", "r_core")


# ------------------------------------------------------------------------------ helpers
def gamma_eq26(scale: float, coeffs: Sequence[float], t_end: float = T_JET) -> float:
    """Eq. 26: Gamma_0 = int_0^T U_0^2 / 2 dt for U_0 = scale x the Table IV polynomial."""
    t = np.linspace(0.0, t_end, 20001)
    U = scale * np.polyval(coeffs, t)
    return float(np.trapezoid(0.5 * U * U, t))


def write_csv(path: Path, header: Sequence[str], rows) -> None:
    """A CSV of numbers (%.9g; NaN as empty), written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join("" if (isinstance(v, float) and not np.isfinite(v)) else
                              (f"{v:.9g}" if isinstance(v, (float, np.floating)) else str(v)) for v in r) + "\n")
    os.replace(tmp, path)


def core_snapshot(sim, om, centre, r_max):
    """Cells near the core: dx, dy, omega_z (Figs 11, 16) and the radial profile (Fig 11d)."""
    from ufvm.diagnostics.vortex import radial_profile

    x = sim.mesh.cell_centroid
    d = x[:, :2] - np.asarray(centre)[None, :]
    near = np.hypot(d[:, 0], d[:, 1]) < r_max
    cells = np.column_stack([d[near, 0], d[near, 1], om[near]])
    rp = radial_profile(x, om, centre, r_max, n_r=12, volume=sim.mesh.cell_volume)
    return cells, np.column_stack([np.asarray(rp[0]), np.asarray(rp[1])])


def write_end_snapshots(d: Path, spec: dict, sim, centre) -> None:
    """The vortex_track metric's end-of-run files (``end_snapshot_file``: dx, dy, omega_z of the
    cells within 2.5 r_c of ``centre``; ``end_radial_file``: the radial profile) into ``d``,
    from the state ``sim`` holds; none when the spec names neither."""
    if not (spec["end_snapshot_file"] or spec["end_radial_file"]):
        return
    from ufvm.diagnostics.vortex import vorticity

    cells, radial = core_snapshot(sim, vorticity(sim.solver)[:, 2], centre, 2.5 * float(spec["r_c"]))
    if spec["end_snapshot_file"]:
        write_csv(d / spec["end_snapshot_file"], ["dx", "dy", "omega_z"], cells)
    if spec["end_radial_file"]:
        write_csv(d / spec["end_radial_file"], ["r", "omega_z"], radial)


def _out_dir(sim) -> Path:
    if sim.out_dir is None:
        raise CaseError("the vortex-tube metrics write into the run folder (Simulation(case, out_dir))")
    return Path(sim.out_dir)


def _check_window(spec, key, file):
    w = spec.get(key)
    if w is not None and (len(w) != 2 or w[0] > w[1]):
        raise CaseError(f"expected [x0, x1] with x0 <= x1, got {w!r}", file=file, key=f"metric {spec['name']}.{key}")


def angular_momentum_area(centroid, u, volume, centre, radius, cell, rho=1000.0, sense=1, plane=(0, 1), mask=None):
    """L_vx of eq. 30 with each cell counted by its share of the disc r < ``radius``: weight
    clip((radius - r_cv)/cell + 1/2, 0, 1), the area fraction of a cell of width ``cell`` cut
    by the disc's edge (exact for an edge parallel to the cell's faces, a second-order
    approximation otherwise).  eq. 30 counts a cell wholly or not at all, so L_vx jumps by
    rho u_theta r V each time a rim cell's centre crosses r = radius as the core moves (a few
    per cent of L_vx per cell crossing on the paper grid); the weighted sum changes
    continuously with the centre.  Sign and units as
    :func:`ufvm.diagnostics.vortex.angular_momentum`."""
    from ufvm.diagnostics.vortex import azimuthal_velocity

    r, ut = azimuthal_velocity(centroid, u, centre, plane)
    w = np.clip((radius - r) / float(cell) + 0.5, 0.0, 1.0)
    if mask is not None:
        w = np.where(mask, w, 0.0)
    rho = np.broadcast_to(np.asarray(rho, dtype=float), r.shape)
    k = w > 0
    return float(sense * (w[k] * rho[k] * ut[k] * r[k] * np.asarray(volume, dtype=float)[k]).sum())


def cell_size_x(mesh) -> float:
    """The cells' spacing along x: the median centroid distance across the faces normal to x
    (the period of the cell crossings of a core travelling along x; 1.25 mm on the paper
    grid, Table IV)."""
    nb = np.asarray(mesh.face_neighbour)
    f = np.nonzero((nb >= 0) & (np.abs(mesh.face_normal[:, 0]) > 0.99))[0]
    if f.size == 0:
        raise CaseError("no faces normal to x: no cell spacing along the travel")
    x = mesh.cell_centroid[:, 0]
    return float(np.median(np.abs(x[nb[f]] - x[mesh.face_owner[f]])))


# ------------------------------------------------------------------------------ vortex_track
class TrackSampler:
    """The eq-28 centre of the moving core and what is measured on it, one row per sample
    (TRACK_KEYS); a driver plugin (after_step, finish) with state() / set_state()."""

    def __init__(self, spec: dict):
        self.spec = spec
        self.hj = float(spec["h_jet"])
        self.rc = float(spec["r_c"])
        self.rows: list[list[float]] = []
        self.seed: tuple[float, float] | None = None
        self.vel = (0.0, 0.0)  # the precursor's late core velocity (release schedule)
        self.snap_t: float | None = None
        self.snap_cells = np.zeros((0, 3))
        self.fields: list[tuple[float, int, np.ndarray]] = []  # (t, step, omega_z of every cell): field_x
        self.last_omega = None
        self.area_rows: list[list[float]] = []  # (t, l_vx_area): area_file
        self.radii_rows: list[list[float]] = []  # (t, L_vx at each of lvx_radii): lvx_radii_file
        self._next_report = time.perf_counter() + 30
        self._t0 = time.perf_counter()

    # ---- continuation and state -----------------------------------------------------------
    def from_precursor(self, done: dict) -> None:
        """This run continues its precursor: the precursor's last sample is this run's first
        (and the tracking window's seed), its late core velocity moves the release point."""
        name = self.spec["precursor_metric"]
        if name is None:
            return
        m = (done.get("metrics") or {}).get(name)
        if not isinstance(m, dict) or "last_row" not in m:
            raise CaseError(f"the precursor has no vortex_track metric {name!r}", key=f"metric {self.spec['name']}")
        row = [float(v) for v in m["last_row"]]
        self.rows = [row]
        self.seed = (row[1], row[2])
        self.vel = (float(m.get("U_c_late") or 0.0), float(m.get("V_c_late") or 0.0))

    def state(self) -> dict:
        return {"rows": np.array(self.rows, float).reshape(-1, len(TRACK_KEYS)),
                "seed": np.array(self.seed if self.seed is not None else [np.nan, np.nan]),
                "vel": np.array(self.vel, float),
                "snap_t": np.array([np.nan if self.snap_t is None else self.snap_t]),
                "snap_cells": np.asarray(self.snap_cells, float).reshape(-1, 3),
                "field_t": np.array([f[0] for f in self.fields], float),
                "field_step": np.array([f[1] for f in self.fields], float),
                "field_omega": (np.array([f[2] for f in self.fields], np.float32) if self.fields
                                else np.zeros((0, 0), np.float32)),
                **({"area_rows": np.array(self.area_rows, float).reshape(-1, 2)} if self.spec.get("area_file")
                   else {}),
                **({"radii_rows": np.array(self.radii_rows, float).reshape(-1, 1 + len(self.spec["lvx_radii"]))}
                   if self.spec.get("lvx_radii") else {})}

    def set_state(self, st: dict) -> None:
        self.rows = [list(r) for r in np.asarray(st["rows"], float).reshape(-1, len(TRACK_KEYS))]
        sd = np.asarray(st["seed"], float)
        self.seed = None if np.isnan(sd).any() else (float(sd[0]), float(sd[1]))
        if "vel" in st:
            v = np.asarray(st["vel"], float)
            self.vel = (float(v[0]), float(v[1]))
        if "snap_t" in st:
            t = float(np.asarray(st["snap_t"], float).ravel()[0])
            self.snap_t = None if np.isnan(t) else t
            self.snap_cells = np.asarray(st["snap_cells"], float).reshape(-1, 3)
        if "field_t" in st:  # (a checkpoint written before field_x existed has none)
            om = np.asarray(st["field_omega"], np.float32)
            self.fields = [(float(t), int(k), om[i]) for i, (t, k) in
                           enumerate(zip(np.asarray(st["field_t"], float).ravel(),
                                         np.asarray(st["field_step"], float).ravel()))]
        if "area_rows" in st:
            self.area_rows = [list(r) for r in np.asarray(st["area_rows"], float).reshape(-1, 2)]
        if "radii_rows" in st and self.spec.get("lvx_radii"):
            self.radii_rows = [list(r) for r in
                               np.asarray(st["radii_rows"], float).reshape(-1, 1 + len(self.spec["lvx_radii"]))]

    # ---- positions ------------------------------------------------------------------------
    def shift(self) -> float:
        """[h_jet] added to stop_x, snapshot_x, decay_window with relative_to: X_c at the
        run's first sample - relative_to."""
        rel = self.spec["relative_to"]
        if rel is None or not self.rows:
            return 0.0
        return float(self.rows[0][1] / self.hj) - float(rel)

    def _x(self, v) -> float | None:
        return None if v is None else (v + self.shift()) * self.hj

    def place(self, t: float, inj: dict):
        """The injection schedule: the latest tracked centre, advanced with the precursor's
        late core velocity to the release time, plus release_offset r_c (kept half a cell
        inside the domain)."""
        r = self.rows[-1]
        x = r[1] + self.vel[0] * (t - r[0]) + self._off[0]
        y = r[2] + self.vel[1] * (t - r[0]) + self._off[1]
        bb = self._bb
        x = float(np.clip(x, bb[0, 0] + self._h, bb[1, 0] - self._h))
        y = float(np.clip(y, bb[0, 1] + self._h, bb[1, 1] - self._h))
        return [x, y, 0.5 * (bb[0, 2] + bb[1, 2])]

    # ---- measuring ------------------------------------------------------------------------
    def measure(self, sim):
        from ufvm.diagnostics.vortex import measure_vortex, vorticity

        m = sim.mesh
        t = sim.t
        om = vorticity(sim.solver)[:, 2]
        je = float(self.spec["jet_end"])
        # the eq-28 sum over the domain while the jet is on (the shear layer is the vortex),
        # then a window following the core
        glob = (je > 0 and t <= je + 1e-9) or self.seed is None
        R = 1e9 if glob else self.spec["window"] * self.rc
        s = measure_vortex(t, m.cell_centroid, m.cell_volume, om, sim.solver.u, None if glob else self.seed,
                           R, self.rc, self._lz, rho=sim.rho_l, sense=-1, walls=self._walls,
                           wall_margin=self.spec["wall_margin"])
        self.seed = (s.xc, s.yc)
        self.rows.append([s.t, s.xc, s.yc, s.omega_peak, s.l_vx, s.gamma, s.r_core])
        if self.spec.get("area_file") or self.spec.get("lvx_radii"):
            from ufvm.diagnostics.vortex import window_mask

            # the wall-excluding mask of the track's own L_vx, once for both extra records
            base = window_mask(m.cell_centroid, walls=self._walls, wall_margin=self.spec["wall_margin"])
        if self.spec.get("area_file"):
            self.area_rows.append([s.t, angular_momentum_area(m.cell_centroid, sim.solver.u, m.cell_volume,
                                                              (s.xc, s.yc), self.rc, self._cell, rho=sim.rho_l,
                                                              sense=-1, mask=base)])
        if self.spec.get("lvx_radii"):
            from ufvm.diagnostics.vortex import angular_momentum

            self.radii_rows.append([s.t] + [angular_momentum(m.cell_centroid, sim.solver.u, m.cell_volume,
                                                             (s.xc, s.yc), k * self.rc, sim.rho_l, -1, mask=base)
                                            for k in self.spec["lvx_radii"]])
        self.last_omega = om
        return s

    def _geometry(self, sim):
        bb = sim.mesh.bbox
        self._bb = bb
        self._walls = ((0, float(bb[0, 0])), (1, float(bb[0, 1])))
        self._lz = float(bb[1, 2] - bb[0, 2])
        self._h = 0.5 * float(np.median(sim.mesh.cell_volume / (bb[1, 2] - bb[0, 2])) ** 0.5)
        self._off = np.asarray(self.spec["release_offset"] or [0.0, 0.0], float) * self.rc
        if self.spec.get("area_file") or self.spec.get("decay_fit", "linear") != "linear":
            self._cell = float(self.spec.get("cell_size") or cell_size_x(sim.mesh))

    def _arrived(self, sim) -> bool:
        stop = self._x(self.spec["stop_x"])
        return stop is not None and sim.t > self.spec["jet_end"] and bool(self.rows) and self.rows[-1][1] >= stop

    def start(self, drv):
        sim = drv.sim
        self._geometry(sim)
        if self.spec["release_offset"] is not None:
            if sim.cloud is None:
                raise CaseError("release_offset needs bubbles (bubbles.enabled)", key=f"metric {self.spec['name']}")
            if not self.rows:
                raise CaseError("release_offset needs a tracked core at the start (precursor_metric)",
                                key=f"metric {self.spec['name']}")
            sim.injector.place = self.place
        if self._arrived(sim):
            drv.stop("X_c reached stop_x")

    def after_step(self, drv):
        sim = drv.sim
        je = self.spec["jet_end"]
        if sim.step_no % int(self.spec["every"]) == 0 or sim.t > je:
            s = self.measure(sim)
            sx = self._x(self.spec["snapshot_x"])
            if self.snap_t is None and sx is not None and sim.t > je and s.xc >= sx:
                self.snap_cells, _ = core_snapshot(sim, self.last_omega, (s.xc, s.yc), 2.5 * self.rc)
                self.snap_t = float(sim.t)
            fx = sorted(self.spec["field_x"] or ())
            while len(self.fields) < len(fx) and sim.t > je and s.xc >= self._x(fx[len(self.fields)]):
                self.fields.append((float(sim.t), int(sim.step_no), self.last_omega.astype(np.float32)))
        every = self.spec["progress"]
        if every and time.perf_counter() > self._next_report and self.rows:
            self._next_report = time.perf_counter() + every
            xc = self.rows[-1][1]
            frac = progress_fraction(self.rows, sim.t, drv.t_end, self._x(self.spec["stop_x"]),
                                     float(self.spec["jet_end"]))
            print(f"[{time.strftime('%H:%M:%S')}] {Path(sim.out_dir or '.').name}: {100 * frac:5.1f}%  "
                  f"t = {sim.t:.4f} s  X_c/h_jet = {xc / self.hj:.3f}  ({time.perf_counter() - self._t0:.0f} s)",
                  flush=True)
        if self._arrived(sim):
            drv.stop("X_c reached stop_x")

    def finish(self, drv):
        if not self.rows or self.rows[-1][0] != drv.sim.t:  # the final state is measured
            self.measure(drv.sim)

    def arrays(self) -> dict[str, np.ndarray]:
        a = np.array(self.rows, float).reshape(-1, len(TRACK_KEYS))
        return {k: a[:, i] for i, k in enumerate(TRACK_KEYS)}

    def area_arrays(self) -> dict[str, np.ndarray]:
        """The area_file series (t, xc, yc, l_vx_area) on the samples that have it."""
        ar = np.array(self.area_rows, float).reshape(-1, 2)
        a = self.arrays()
        k = np.searchsorted(a["t"], ar[:, 0]) if a["t"].size else np.zeros(0, int)
        k = np.clip(k, 0, max(a["t"].size - 1, 0))
        return {"t": ar[:, 0], "xc": a["xc"][k] if k.size else ar[:, 0] * np.nan,
                "yc": a["yc"][k] if k.size else ar[:, 0] * np.nan, "l_vx_area": ar[:, 1]}


def progress_fraction(rows, t: float, t_end: float, stop_x_m: float | None, jet_end: float) -> float:
    """How far a tracked run is, in [0, 1]: the larger of the fraction of its time span (from
    its first sample's time to t_end) and, with a stop position, the fraction of the way from
    where the core was first tracked to stop_x_m [m], whichever end is nearer.

    The way to stop_x counts from the first sample after jet_end (a precursor) or the run's
    first sample (a run continuing its precursor, whose first sample is the precursor's last):
    before the jet ends the eq-28 sum over the whole domain is not yet a core (its first
    samples may lie anywhere, e.g. near the outlet), so only the time counts then."""
    if not rows:
        return 0.0
    t0 = float(rows[0][0])
    ft = (t - t0) / (t_end - t0) if t_end > t0 else 1.0
    fx = 0.0
    if stop_x_m is not None:
        x0 = next((float(r[1]) for r in rows if r[0] > jet_end), None)
        if x0 is not None:
            xc = float(rows[-1][1])
            fx = 1.0 if stop_x_m <= x0 else (xc - x0) / (stop_x_m - x0)
    f = max(ft, fx)
    return float(min(max(f, 0.0), 1.0)) if np.isfinite(f) else 0.0


def travel_summary(a: dict, jet_end: float, h_jet: float = H_JET) -> dict:
    """The travel of the core from a track: U_c, V_c (the late half), Y_c over the travel
    phase (after the jet, X_c > 2 h_jet or the last half if shorter), and the end state."""
    from ufvm.diagnostics.series import fit_line

    res: dict[str, Any] = {}
    t, X, Y = a["t"], a["xc"], a["yc"]
    if jet_end <= 0:  # no jet (a placed tube): skip the first 10 % (its adjustment)
        m = t > t[0] + 0.1 * (t[-1] - t[0])
    else:
        m = (t > jet_end) & (X > min(2.0 * h_jet, 0.5 * X.max()))
    if m.sum() >= 3:
        Uc, _, r2 = fit_line(t[m], X[m])
        Vc = fit_line(t[m], Y[m])[0]
        k = m & (t >= t[m][0] + 0.5 * (t[m][-1] - t[m][0]))
        if k.sum() >= 3:
            Uc_late = fit_line(t[k], X[k])[0]
            Vc_late = fit_line(t[k], Y[k])[0]
        else:
            Uc_late, Vc_late = Uc, Vc
        res.update({"U_c": Uc, "U_c_late": Uc_late, "V_c_late": Vc_late,
                    "Y_c_mean_over_hjet": float(Y[m].mean() / h_jet), "Y_c_std_over_hjet": float(Y[m].std() / h_jet),
                    "gamma_measured_mean": float(np.nanmean(a["gamma"][m])),
                    "r_core_mean": float(np.nanmean(a["r_core"][m]))})
    res.update({"gamma_end": float(a["gamma"][-1]), "r_core_end": float(a["r_core"][-1]),
                "X_c_end_over_hjet": float(X[-1] / h_jet), "Y_c_end_over_hjet": float(Y[-1] / h_jet),
                "omega_peak_end": float(a["omega_peak"][-1]), "l_vx_end": float(a["l_vx"][-1]),
                "t_end": float(t[-1]) if t.size else 0.0})
    if t.size and t[-1] > jet_end:
        res["gamma_measured_max_after_jet"] = float(np.nanmax(a["gamma"][t > jet_end]))
    return res


@METRICS.register("vortex_track")
class VortexTrack:
    """The moving vortex core (eq-28 centroid in a window that follows it), every step; stops
    the run at X_c = stop_x, core snapshots, the release schedule of a continuing run; writes
    the series (file) into the run folder.  Value: the travel and end state of the core, the
    inlet's eq-26 Gamma_0, the L_vx decay rate over decay_window."""

    keys = [Key("h_jet", "float", H_JET, "the unit of the X positions of this table", unit="m", min=0.0,
                min_inclusive=False),
            Key("r_c", "float", RC_PAPER, "core radius: L_vx radius (eq 30), unit of window and release_offset",
                unit="m", min=0.0, min_inclusive=False),
            Key("window", "float", 4.0, "radius of the tracking window after jet_end [r_c]", min=0.0,
                min_inclusive=False),
            Key("wall_margin", "float", 0.01, "wall layers left out of the eq-28 sum", unit="m", min=0.0),
            Key("jet_end", "float", T_JET, "until this time the eq-28 sum over the whole domain (the jet's "
                "shear layer is the vortex); 0: a window from the start", unit="s", min=0.0),
            Key("every", "int", 1, "steps between samples until jet_end (every step after it)", min=1),
            Key("stop_x", "float", None, "[h_jet] the run ends when X_c reaches it (after jet_end)"),
            Key("relative_to", "float", None, "[h_jet] stop_x, snapshot_x and decay_window are shifted by "
                "X_c at the run's start - relative_to"),
            Key("precursor_metric", "str", None, "the precursor's vortex_track metric this run continues (its "
                "last sample is this run's first; its late core velocity moves the release point)"),
            Key("release_offset", "list[float]", None, "[r_c] bubbles released at the tracked core + this "
                "(x, y) offset (the injection schedule; needs precursor_metric)"),
            Key("snapshot_x", "float", None, "[h_jet] the cells within 2.5 r_c of the core at the first sample "
                "with X_c >= it (after jet_end) go to snapshot_file"),
            Key("snapshot_file", "str", "core_snapshot.csv", "file of that snapshot (dx, dy, omega_z)"),
            Key("end_snapshot_file", "str", None, "the same snapshot at the end of the run"),
            Key("end_radial_file", "str", None, "the radial omega_z profile at the end (r, omega_z)"),
            Key("decay_window", "list[float]", None, "[h_jet] eps: the L_vx decay rate over X_c in this "
                "window (eq 31)"),
            Key("decay_fit", "str", "linear", "how eps is fitted: 'linear' (least-squares line of L_vx, eq 31) "
                "or 'cell_crossing' (the line beside a Fourier series in the core's cell phase; also gives "
                "eps_linear, eps_stderr)", choices=("linear", "cell_crossing")),
            Key("cell_harmonics", "int", 8, "harmonics of the cell-phase series of decay_fit = 'cell_crossing'",
                min=1),
            Key("cell_size", "float", None, "the cells' spacing along the travel (default: from the mesh, "
                "the median across x-normal faces)", unit="m", min=0.0, min_inclusive=False),
            Key("area_file", "str", None, "also record L_vx with the rim cells weighted by their share of "
                "the r_c disc (t, xc, yc, l_vx_area; no jumps as the core crosses the cells); with "
                "decay_window it gives eps_area"),
            Key("lvx_radii", "list[float]", None, "[r_c] also record L_vx of eq 30 over discs of these radii "
                "(t, xc, yc, l_vx_<k> per radius k into lvx_radii_file; the same cells and mask as l_vx, so "
                "1.0 repeats it); with decay_window it gives eps_radii {k: eps}"),
            Key("lvx_radii_file", "str", "lvx_radii.csv", "the file of lvx_radii"),
            Key("field_x", "list[float]", None, "[h_jet] omega_z of every cell at the first sample (after "
                "jet_end) with X_c >= each of these goes to field_file (Fig 8)"),
            Key("field_file", "str", "field_omega.npz", "file of those fields (xy, omega float32, t, step)"),
            Key("file", "str", "track.csv", "the series (t, xc, yc, omega_peak, l_vx, gamma, r_core)"),
            Key("progress", "float", 60.0, "seconds between progress lines (0: none)", unit="s", min=0.0)]

    sampler = TrackSampler

    @staticmethod
    def check(spec, file):
        for k in ("release_offset",):
            if spec[k] is not None and len(spec[k]) != 2:
                raise CaseError(f"expected [dx, dy], got {spec[k]!r}", file=file, key=f"metric {spec['name']}.{k}")
        if spec["release_offset"] is not None and spec["precursor_metric"] is None:
            raise CaseError("release_offset needs precursor_metric (the core it is relative to)", file=file,
                            key=f"metric {spec['name']}.precursor_metric")
        _check_window(spec, "decay_window", file)
        if spec.get("lvx_radii") is not None and (not spec["lvx_radii"] or min(spec["lvx_radii"]) <= 0):
            raise CaseError(f"expected radii > 0 [r_c], got {spec['lvx_radii']!r}", file=file,
                            key=f"metric {spec['name']}.lvx_radii")
        for k in ("file", "snapshot_file", "end_snapshot_file", "end_radial_file", "field_file", "area_file",
                  "lvx_radii_file"):
            v = spec[k]
            if v is not None and (not v or "/" in v or "\\" in v or v.startswith(".")):
                raise CaseError(f"{v!r} is not a plain file name (it is written into the run folder)", file=file,
                                key=f"metric {spec['name']}.{k}")

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        d = _out_dir(sim)
        a = sampler.arrays()
        write_csv(d / spec["file"], TRACK_KEYS, np.column_stack([a[k] for k in TRACK_KEYS]))
        res = travel_summary(a, float(spec["jet_end"]), float(spec["h_jet"]))
        res["last_row"] = [float(v) for v in sampler.rows[-1]]
        inlet = (case.get("boundary") or {}).get("inlet") or {}
        if inlet.get("profile") == "polynomial":
            scale = float(inlet["C"])
            co = list(inlet["coefficients"])
            umax = scale * float(np.polyval(co, np.linspace(0, inlet["t_end"], 2001)).max())
            res.update({"inlet_scale": scale, "U_max_inlet": umax,
                        "gamma0_eq26": gamma_eq26(scale, co, inlet["t_end"])})
            if "U_c" in res:
                res["U_c_over_Umax"] = res["U_c"] / umax
        if sampler.snap_t is not None:
            write_csv(d / spec["snapshot_file"], ["dx", "dy", "omega_z"], sampler.snap_cells)
            res["snapshot_t"] = sampler.snap_t
        if sampler.fields:
            f = d / spec["field_file"]
            tmp = f.with_name(f.name + ".tmp.npz")
            np.savez_compressed(tmp, xy=sim.mesh.cell_centroid[:, :2].astype(np.float32),
                                omega=np.array([q[2] for q in sampler.fields], np.float32),
                                t=np.array([q[0] for q in sampler.fields]), step=np.array([q[1] for q in sampler.fields]))
            os.replace(tmp, f)
            res["field_t"] = [q[0] for q in sampler.fields]
        write_end_snapshots(d, spec, sim, (a["xc"][-1], a["yc"][-1]))
        if spec["decay_window"] is not None:
            from ufvm.diagnostics.series import decay_rate

            xw = tuple(sampler._x(v) for v in spec["decay_window"])
            try:
                if spec.get("decay_fit", "linear") == "linear":
                    res["eps"] = decay_rate(a["t"], a["l_vx"], a["xc"], xw)
                else:
                    res.update(_eps_cell_crossing(a["t"], a["l_vx"], a["xc"], xw, sampler._cell,
                                                  int(spec["cell_harmonics"])))
            except (ValueError, ZeroDivisionError) as e:
                res["eps"], res["eps_error"] = None, str(e)
        if spec.get("area_file"):
            aa = sampler.area_arrays()
            write_csv(d / spec["area_file"], ["t", "xc", "yc", "l_vx_area"],
                      np.column_stack([aa[k] for k in ("t", "xc", "yc", "l_vx_area")]))
            if spec["decay_window"] is not None:
                from ufvm.diagnostics.series import decay_fit

                try:
                    f = decay_fit(aa["t"], aa["l_vx_area"], aa["xc"], xw, cell=None)
                    res["eps_area"], res["eps_area_stderr"] = f.eps, f.stderr
                except ValueError as e:
                    res["eps_area"], res["eps_area_error"] = None, str(e)
        if spec.get("lvx_radii"):
            rr = np.array(sampler.radii_rows, float).reshape(-1, 1 + len(spec["lvx_radii"]))
            k = np.clip(np.searchsorted(a["t"], rr[:, 0]), 0, max(a["t"].size - 1, 0))
            cols = [f"l_vx_{r:g}" for r in spec["lvx_radii"]]
            write_csv(d / spec["lvx_radii_file"], ["t", "xc", "yc", *cols],
                      np.column_stack([rr[:, 0], a["xc"][k], a["yc"][k], rr[:, 1:]]))
            if spec["decay_window"] is not None:
                from ufvm.diagnostics.series import decay_rate

                xw = tuple(sampler._x(v) for v in spec["decay_window"])
                res["eps_radii"] = {}
                for j, r in enumerate(spec["lvx_radii"]):
                    try:
                        res["eps_radii"][f"{r:g}"] = decay_rate(rr[:, 0], rr[:, 1 + j], a["xc"][k], xw)
                    except (ValueError, ZeroDivisionError) as e:
                        res["eps_radii"][f"{r:g}"] = None
                        res.setdefault("eps_radii_error", str(e))
        return res


def _eps_cell_crossing(t, L, X, xw, cell, harmonics) -> dict:
    """eps of decay_fit = 'cell_crossing' with its error, and the plain line's beside it."""
    from ufvm.diagnostics.series import decay_fit

    f = decay_fit(t, L, X, xw, cell=cell, harmonics=harmonics)
    f0 = decay_fit(t, L, X, xw, cell=None, lag=f.lag)
    return {"eps": f.eps, "eps_stderr": f.stderr, "eps_linear": f0.eps, "eps_linear_stderr": f0.stderr,
            "eps_cell": cell, "eps_residual_rms": f.residual_rms, "eps_linear_residual_rms": f0.residual_rms}


# ------------------------------------------------------------------------------ tracked_settling
def settling(x_settle_m, a: dict, B: np.ndarray, diameters, d_of_id, r_c: float = RC_PAPER) -> dict:
    """Table VI: (r_s / r_c, theta_s) per diameter, averaged over the bubbles still free and
    the samples with X_c in x_settle_m = (lo, hi) [m].  a: the core (xc, yc) of each sample;
    B (samples, bubbles, 3): x, y, status (NaN before release).  theta from the horizontal,
    positive upward, on the front side (where the liquid of the clockwise tube moves down):
    theta = atan2(y_b - y_c, x_b - x_c)."""
    out = {}
    xc, yc = a["xc"], a["yc"]
    lo, hi = x_settle_m
    m = (xc >= lo) & (xc <= hi)
    d_of_id = np.asarray(d_of_id)
    for d in diameters:
        blk = B[:, d_of_id == d, :]
        dx = blk[..., 0] - xc[:, None]
        dy = blk[..., 1] - yc[:, None]
        free = np.isfinite(dx) & (blk[..., 2] == 0) & m[:, None]
        if free.sum() == 0:
            out[str(int(d))] = {"r_s_over_rc": None, "theta_s": None, "n_samples": 0,
                                "n_free_end": int(np.sum(blk[-1, :, 2] == 0)) if blk.size else 0}
            continue
        r = np.hypot(dx, dy)[free]
        th = np.arctan2(dy, dx)[free]
        out[str(int(d))] = {"r_s_over_rc": float(r.mean() / r_c), "r_s": float(r.mean()),
                            "r_s_std_over_rc": float(r.std() / r_c),
                            "theta_s": float(np.arctan2(np.sin(th).mean(), np.cos(th).mean())),
                            "n_samples": int(free.sum()), "n_free_end": int(np.sum(blk[-1, :, 2] == 0))}
    return out


def core_at(row_prev, row, t):
    """(xc, yc) of the core at time t, linear through two track rows (t, xc, yc, ...)."""
    t0, t1 = float(row_prev[0]), float(row[0])
    a = (t - t1) / (t1 - t0) if t1 != t0 else 0.0
    return [float(row[1] + a * (row[1] - row_prev[1])), float(row[2] + a * (row[2] - row_prev[2]))]


def bubble_time_core(t_track, xc, yc, t_samples, staggered: bool):
    """The core at the bubbles' time level for samples taken after the steps ending at
    t_samples (track times): t_samples itself in a one-way run, t + dt/2 (dt = that step) in a
    two-way or volumetric run, whose bubbles are advanced to t^{n+3/2} before the flow reaches
    t^{n+1} (ufvm.loop, Fig. 22).  (t_b, xc(t_b), yc(t_b)), linear in the track."""
    t_track = np.asarray(t_track, float)
    ts = np.asarray(t_samples, float)
    if not staggered:
        return ts, np.interp(ts, t_track, xc), np.interp(ts, t_track, yc)
    k = np.clip(np.searchsorted(t_track, ts - 1e-12), 1, t_track.size - 1)
    tb = ts + 0.5 * (ts - t_track[k - 1])
    j = np.clip(np.searchsorted(t_track, tb), 1, t_track.size - 1)  # linear through the bracketing rows
    w = (tb - t_track[j - 1]) / (t_track[j] - t_track[j - 1])
    xc, yc = np.asarray(xc, float), np.asarray(yc, float)
    return tb, xc[j - 1] + w * (xc[j] - xc[j - 1]), yc[j - 1] + w * (yc[j] - yc[j - 1])


class BubbleSampler:
    """Every bubble (x, y, status by id) and the tracked core after each step."""

    def __init__(self, spec: dict):
        self.spec = spec
        self.b: list[np.ndarray] = []
        self.core: list[list[float]] = []  # t, xc, yc of the track at each sample
        self.x0: float | None = None       # [m] X_c at the run's first track sample

    def start(self, drv):
        sim = drv.sim
        self.track = next((p for p in drv.plugins if isinstance(p, TrackSampler)), None)
        if self.track is None or sim.cloud is None:
            raise CaseError("tracked_settling needs bubbles and a vortex_track metric on the same runs",
                            key=f"metric {self.spec['name']}")
        ev = sim.injector.events
        self.n = len(ev)
        self.d_of_id = [int(round(sim.injector.tables[k]["diameter"] * 1e6)) for _, k in ev]
        self.x0 = self.track.rows[0][1] if self.track.rows else None

    def after_step(self, drv):
        out = np.full((self.n, 3), np.nan)
        c = drv.sim.cloud
        if c is not None and c.n:
            ids = np.asarray(c.id, int)
            ok = ids < self.n
            out[ids[ok], 0] = c.x[ok, 0]
            out[ids[ok], 1] = c.x[ok, 1]
            out[ids[ok], 2] = c.status[ok]
        self.b.append(out)
        r = self.track.rows[-1]
        if self.spec.get("core_time", "step") == "bubbles" and len(self.track.rows) >= 2:
            # the core where it is at the bubbles' time level (t^{n+3/2} in a coupled run),
            # extrapolated along its last step
            tb = float(getattr(drv.sim, "t_b", r[0]))
            self.core.append([r[0], *core_at(self.track.rows[-2], r, tb)])
        else:
            self.core.append([r[0], r[1], r[2]])

    def state(self):
        n = getattr(self, "n", 0)
        return {"b": np.array(self.b, float).reshape(len(self.b), -1) if self.b else np.zeros((0, 3 * n)),
                "core": np.array(self.core, float).reshape(-1, 3)}

    def set_state(self, st):
        core = np.asarray(st["core"], float).reshape(-1, 3)
        b = np.asarray(st["b"], float)
        self.core = [list(r) for r in core]
        self.b = [row.reshape(-1, 3) for row in b.reshape(core.shape[0], -1)] if core.shape[0] else []


@METRICS.register("tracked_settling")
class TrackedSettling:
    """Settling point of each bubble diameter about the moving core of the run's
    vortex_track metric, averaged over the samples with X_c in x_window (Table VI); writes
    every bubble's positions (file) into the run folder."""

    keys = [Key("x_window", "list[float]", REQ, "[h_jet] the samples with X_c in this window"),
            Key("relative_to", "float", None, "[h_jet] x_window shifted by X_c at the run's start - relative_to"),
            Key("h_jet", "float", H_JET, "the unit of the X positions", unit="m", min=0.0, min_inclusive=False),
            Key("r_c", "float", RC_PAPER, "r_s is given in r_c", unit="m", min=0.0, min_inclusive=False),
            Key("file", "str", "bubbles.csv", "the positions (t, bubble, d_um, x, y, status, xc, yc)"),
            Key("core_time", "str", "step", "the core the bubbles are measured from: 'step' (the flow's "
                "sample after each step) or 'bubbles' (the core at the bubbles' time level, half a step "
                "later in a two-way or volumetric run)", choices=("step", "bubbles"))]

    sampler = BubbleSampler

    @staticmethod
    def check(spec, file):
        _check_window(spec, "x_window", file)

    @staticmethod
    def window_m(spec, x0_m: float | None):
        """The X_c window [m] of spec (shifted with relative_to by X_c at the start x0_m)."""
        sh = 0.0
        if spec["relative_to"] is not None and x0_m is not None:
            sh = float(x0_m / spec["h_jet"]) - float(spec["relative_to"])
        return tuple((v + sh) * spec["h_jet"] for v in spec["x_window"])

    @staticmethod
    def value(spec, sim, case, summary, sampler=None):
        s = sampler
        core = np.array(s.core, float).reshape(-1, 3)
        B = np.array(s.b, float).reshape(core.shape[0], s.n, 3)
        rows = []
        for k in range(B.shape[0]):
            for j in range(s.n):
                if np.isfinite(B[k, j, 0]):
                    rows.append([core[k, 0], j, s.d_of_id[j], B[k, j, 0], B[k, j, 1], int(B[k, j, 2]),
                                 core[k, 1], core[k, 2]])
        write_csv(_out_dir(sim) / spec["file"], ["t", "bubble", "d_um", "x", "y", "status", "xc", "yc"], rows)
        diam = sorted(set(s.d_of_id))
        win = TrackedSettling.window_m(spec, s.x0)
        return {"diameters_um": diam, "x_window_m": list(win),
                "counts": dict(sim.cloud.counts) if sim.cloud is not None else {},
                "settling": settling(win, {"xc": core[:, 1], "yc": core[:, 2]}, B, diam, s.d_of_id, spec["r_c"])}
