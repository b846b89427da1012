"""``ufvm study``: the travelling vortex-tube parametric study (Finn, Shams & Apte 2010,
section IV, Tables V-VII, Figs 10-18 and 21).

    ufvm study cases/vortex_tube/study.toml                 # the study (see study.toml)
    ufvm study cases/vortex_tube/study.toml --set study.quick=true   # reduced configuration
    python -m ufvm.study cases/vortex_tube/study.toml --quick --workers 2

What runs (each a *run* with its own folder ``<runs>/<name>/``, checkpointed, skipped when its
``done.json`` exists, so an interrupted study resumes where it stopped):

* ``pre_C<c>``     one precursor per vortex strength: the jet pulse, the roll-up and the
                   travel of the tube to X_c = x_inject (5 h_jet), tracked every step with
                   the eq-28 centroid; its final state is the common start of every bubble run.
* ``C<c>_one-way`` one fluid run per strength carrying the 8 bubbles of *every* diameter
                   (passive bubbles share the flow); it is also the no-bubble reference flow.
* ``C<c>_d<um>_two-way`` / ``C<c>_d<um>_volumetric``  one run per diameter and coupling.

Bubble injection (docs/decisions.md "Vortex-tube study"): 8 bubbles per diameter, 10 ms
apart, released at a point fixed relative to the moving core, ``inject_offset`` (in r_c,
default (+1, -1): in front of and below the core); the release point is the latest tracked
centre plus the precursor's fitted core velocity times the time since that measurement.

Everything is written to ``<out>`` (default ``results/vortex_tube``): per-run series CSVs,
figures' CSVs and PNGs, Tables VI and VII next to the paper's, ``summary.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Sequence

import numpy as np

log = logging.getLogger("ufvm.study")

H_JET = 0.1
LZ = 0.005
RC_PAPER = 0.01145
RHO_B = 1.2
T_JET = 0.27
GAMMA_PAPER = {1.0: 0.0159, 1.3: 0.0207, 1.6: 0.0254}
INLET_COEFFS = [62278.0, -47082.0, 13686.0, -2062.0, 159.5, -1.289, 0.006]

DEFAULTS: dict[str, Any] = {
    "type": "vortex_tube",          # the kind of study file (ufvm.study)
    "name": "vortex_tube",
    "case": "case.toml",            # template, relative to the study file
    "out": None,                    # results folder (default: results/<name>)
    "runs": None,                   # run folders with checkpoints (default: runs/<name>)
    "label": "",                    # e.g. "REDUCED: quarter mesh"
    "mesh": "quarter",
    "strengths": [1.0, 1.3, 1.6],   # the paper's C
    "velocity_scale": "sqrt",       # inlet velocity factor: sqrt(C) (Gamma_0 ~ C) or "C" (Gamma_0 ~ C^2)
    "diameters_um": [500, 700, 900, 1100],
    "couplings": ["one-way", "two-way", "volumetric"],
    "x_inject": 5.0,                # [h_jet] release when X_c reaches this
    "x_stop": 5.95,                 # [h_jet] bubble runs end when X_c passes this
    "x_settle": [5.2, 5.9],         # [h_jet] Table VI averaging window
    "x_window": [5.2, 5.8],         # [h_jet] W and E windows (eqs 29, 32)
    "x_fig16": 5.8,                 # [h_jet] Figs 16-17 snapshot (8 cm after injection)
    "x_fig11a": 0.1,                # [h_jet] Fig 11a/b snapshot (formation)
    "t_max_precursor": 15.0,        # [s] safety limit
    "t_max_bubbles": 3.0,           # [s] after injection, safety limit
    "n_bubbles": 8,
    "inject_interval": 0.01,
    "inject_offset": [1.0, -1.0],   # [r_c] release point relative to the core (front, below)
    "window_radius": 4.0,           # [r_c] tracking window (moving, after the jet)
    "wall_margin": 0.01,            # [m] wall layers excluded from the eq-28 window
    "core_radius": RC_PAPER,        # [m] L_vx core (eq 30)
    "kernel_width": None,           # [m] bubble runs' kernel sigma (A.9); None: the case's (1 local cell)
    "track_every": 1,               # precursor: measure every N steps
    "checkpoint_every": 200,        # steps
    "workers": 2,
    "cfl": 0.5,
    "dt_max": 0.01,
    "quick": False,
    "stop_after_steps": 0,          # testing: a run stops (checkpoint, Interrupted) after N steps
    "rrel_variant": "printed",
    "precursor": "jet",             # "jet": Table IV pulse + roll-up; "gaussian": eq-16 tube (+ image) placed at
                                    # (gaussian_x0, gaussian_y0) h_jet with Gamma_0 of eq 26 and r_c (decisions.md)
    "gaussian_x0": 4.0,             # [h_jet]
    "gaussian_y0": -0.27,           # [h_jet] the paper's path
    "gaussian_rc": RC_PAPER,        # [m]
    "windows_relative": False,      # shift x_settle/x_window/x_fig16/x_stop by (X_c at release - x_inject)
}

# the reduced configuration (--quick / study.quick = true): the tiny mesh, short times
QUICK = {
    "mesh": "tiny", "precursor": "jet",
    "strengths": [1.0, 1.6],
    "diameters_um": [700, 1100],
    "x_inject": 0.4, "x_stop": 0.6, "x_settle": [0.45, 0.6], "x_window": [0.45, 0.58],
    "x_fig16": 0.55, "x_fig11a": 0.1,
    "t_max_precursor": 1.0, "t_max_bubbles": 0.4,
    "window_radius": 8.0, "wall_margin": 0.02,
    "dt_max": 0.02, "checkpoint_every": 10, "label": "REDUCED (quick): tiny mesh, short times",
    "windows_relative": True,
    "kernel_width": None,  # the tiny mesh's cells are wider than the paper grid's sigma
}


# ------------------------------------------------------------------------------ config
_STUDY_TABLES = ("study", "quick", "case_overrides")
#: keys whose default is None: what they take
_NONE_TYPES = {"out": "path", "runs": "path", "kernel_width": "number"}
_CHOICES = {"couplings": ("one-way", "two-way", "volumetric"), "precursor": ("jet", "gaussian"),
            "velocity_scale": ("sqrt", "C"), "rrel_variant": None}
_PLAIN = __import__("re").compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}$")


def _study_error(msg: str, file, key: str | None = None):
    from ufvm.errors import CaseError

    return CaseError(msg, file=str(file), key=key)


def _check_study_value(k: str, v: Any, file, where: str) -> Any:
    """``v`` for study key ``k`` (from ``where``: "file" or "--set"), or a CaseError naming
    the file and the key: unknown keys (with the closest valid one), wrong types, names that
    would become paths."""
    import difflib

    if k not in DEFAULTS:
        close = difflib.get_close_matches(k, list(DEFAULTS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise _study_error(f"unknown study key {k!r}{hint}", file, f"study.{k}")
    d = DEFAULTS[k]
    want = _NONE_TYPES.get(k) if d is None else (
        "bool" if isinstance(d, bool) else "number" if isinstance(d, (int, float)) else
        "str" if isinstance(d, str) else "list" if isinstance(d, list) else None)

    def num(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    ok = {"bool": lambda x: isinstance(x, bool), "number": num,
          "str": lambda x: isinstance(x, str), "path": lambda x: isinstance(x, str),
          "list": lambda x: isinstance(x, list) and len(x) <= 1000}.get(want, lambda x: True)
    if not (ok(v) or (d is None and v is None)):
        raise _study_error(f"expected {'a ' + want if want != 'list' else 'an array'}, got "
                           f"{v!r:.60} ({type(v).__name__})", file, f"study.{k}")
    if isinstance(d, list) and d and isinstance(v, list):
        kind = str if isinstance(d[0], str) else None
        for x in v:
            if (kind is str and not isinstance(x, str)) or (kind is None and not num(x)):
                raise _study_error(f"expected an array of {'strings' if kind else 'numbers'}, "
                                   f"got the element {x!r:.60}", file, f"study.{k}")
    if k == "couplings":
        bad = [c for c in v if c not in _CHOICES["couplings"]]
        if bad or not v:
            raise _study_error(f"unknown coupling {bad[0]!r} (allowed: "
                               f"{', '.join(_CHOICES['couplings'])})" if bad else
                               "give at least one coupling", file, "study.couplings")
    if k == "type" and v != "vortex_tube":
        raise _study_error(f"{v!r}: this is a vortex-tube study file (type = \"vortex_tube\"); a sweep "
                           "study has [[sweep]] tables", file, "study.type")
    if k in ("precursor", "velocity_scale") and v not in _CHOICES[k]:
        raise _study_error(f"{v!r} is not one of {', '.join(_CHOICES[k])}", file, f"study.{k}")
    if k in ("name", "mesh") and (not _PLAIN.match(v) or ".." in v):
        raise _study_error(f"{v!r} is not a plain name (letters, digits, '_', '-', '.'; no "
                           "'/' or '..'): it names folders", file, f"study.{k}")
    if want == "path" and v is not None and where == "file":
        pv = Path(v)
        if not v or pv.is_absolute() or ".." in pv.parts or v.startswith("~"):
            raise _study_error(f"{v!r}: a path in a study file must be relative and stay "
                               "inside the folder the study runs in (no absolute path, no "
                               "'..'); give another place with --out or --set on the command "
                               "line", file, f"study.{k}")
    return v


def load_study(path, overrides: Sequence[str] = (), quick: bool | None = None) -> dict:
    """Study configuration: DEFAULTS < [study] of the file < (QUICK if quick) < overrides
    (``study.KEY=VALUE``, TOML values; ``case.X.Y=V`` goes to the case template).

    Every key is checked (unknown keys with the closest valid one, types, names); paths in
    the file (``out``, ``runs``) must stay inside the current folder.  A CaseError (exit 3)
    names the file and the key."""
    from ufvm.case.loader import parse_override, parse_toml

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise _study_error(f"cannot read: {e.strerror or e}", path) from None
    raw = parse_toml(data, file=str(path))  # syntax error: CaseError naming line and column
    for t, v in raw.items():
        if t not in _STUDY_TABLES:
            import difflib

            close = difflib.get_close_matches(t, _STUDY_TABLES, n=1)
            raise _study_error(f"unknown table [{t}]" + (f"; did you mean [{close[0]}]?" if close
                                                          else f" (allowed: {', '.join(_STUDY_TABLES)})"),
                               path, t)
        if not isinstance(v, dict):
            raise _study_error(f"[{t}] must be a table", path, t)
    for t in ("study", "quick"):
        for k, v in raw.get(t, {}).items():
            _check_study_value(k, v, path, "file")
    co = raw.get("case_overrides", {})
    for k in co:
        if k != "set":
            raise _study_error(f"unknown key {k!r} (only set = [\"section.key=value\", ...])",
                               path, f"case_overrides.{k}")
    case_over = co.get("set", [])
    if not isinstance(case_over, list) or not all(isinstance(x, str) for x in case_over):
        raise _study_error("expected an array of \"section.key=value\" strings", path,
                           "case_overrides.set")
    case_over = list(case_over)
    for o in case_over:
        parse_override(o)
    st = dict(DEFAULTS)
    st.update(raw.get("study", {}))
    ov_study = {}
    for o in overrides or ():
        if "=" not in o:
            raise _study_error(f"override {o!r} must look like study.key=value or "
                               "case.section.key=value", "--set")
        if o.strip().startswith("case."):
            case_over.append(o.strip()[5:])
            parse_override(case_over[-1])  # a malformed case key: CaseError now
            continue
        parts, val = parse_override(o if "." in o.partition("=")[0] else f"study.{o.strip()}")  # the loader's parser
        keys = [str(p) for p in parts]
        k = ".".join(keys[1:]) if keys[0] == "study" else ".".join(keys)
        ov_study[k] = _check_study_value(k, val, "--set", "--set")
    if quick is None:
        quick = bool(ov_study.get("quick", st.get("quick", False)))
    if quick:
        st.update(QUICK)
        st.update(raw.get("quick", {}))
        st["quick"] = True
    st.update(ov_study)
    st["case_overrides"] = case_over
    st["study_file"] = str(path.resolve())
    st["case_path"] = str((path.parent / st["case"]).resolve())
    root = Path.cwd()
    st["out"] = str(Path(st["out"]) if st["out"] else root / "results" / (st["name"] + ("_quick" if quick else "")))
    # run folders are per configuration (mesh, precursor): a finished run of another mesh in the
    # same folder would otherwise be taken as done on resume
    st["runs"] = str(Path(st["runs"]) if st["runs"] else
                     root / "runs" / (f"{st['name']}-{st['mesh']}-{st['precursor']}" + ("_quick" if quick else "")))
    return st


def validate_runs(cfg: dict) -> None:
    """Build the case of one run of each kind (precursor, each coupling) now, so that a bad
    case template or ``case.`` override is one CaseError before any run starts (not one
    traceback per run)."""
    from ufvm.errors import CaseError

    if not Path(cfg["case_path"]).is_file():
        raise CaseError("case template not found", file=cfg["study_file"], key="study.case")
    if not cfg["strengths"]:
        raise CaseError("give at least one strength", file=cfg["study_file"], key="study.strengths")
    C = cfg["strengths"][0]
    make_case(cfg, C)
    for cp in cfg["couplings"]:
        make_case(cfg, C, coupling=cp, diameters_um=cfg["diameters_um"][:1])


#: the configuration a finished run must match to be reused on resume
FINGERPRINT = ("mesh", "precursor", "velocity_scale")
FINGERPRINT_COUPLED = ("kernel_width",)  # only two-way / volumetric runs use the kernel


def _coupled(name: str) -> bool:
    return name.endswith("_two-way") or name.endswith("_volumetric")


def fingerprint(cfg: dict, name: str | None = None) -> dict:
    """What a finished run records about its configuration (and the solver's scheme version);
    ``name`` the run's name: two-way / volumetric runs add the kernel width (None: all keys)."""
    from ufvm.flow.solver import SCHEME_VERSION

    keys = FINGERPRINT + (FINGERPRINT_COUPLED if name is None or _coupled(name) else ())
    return {**{k: cfg[k] for k in keys}, "scheme": SCHEME_VERSION}


from ufvm.errors import RunFolderError as _RunFolderError  # noqa: E402


class _OtherConfiguration(_RunFolderError, ValueError):
    """A finished run of another configuration in the study's runs folder (exit 8)."""


def check_done(cfg: dict, run_dir: Path) -> bool:
    """True when run_dir holds a finished run of this configuration; a finished run of another
    mesh / precursor / solver scheme version (or, for a coupled run, kernel width) raises
    (naming the folder) instead of being reused."""
    f = Path(run_dir) / "done.json"
    if not f.is_file():
        return False
    try:
        d = json.loads(f.read_text())
        d = d if isinstance(d, dict) else {}
    except (OSError, ValueError, UnicodeDecodeError):
        from ufvm.errors import RunFolderError

        raise RunFolderError(f"{f}: unreadable record of a finished run; remove the folder to "
                             "rerun it") from None
    fp = d.get("fingerprint")
    if fp is not None:
        want = fingerprint(cfg, Path(run_dir).name)
        bad = {k: (fp.get(k), want[k]) for k in want if k in fp and fp[k] != want[k]}
        if bad:
            raise _OtherConfiguration(f"{f}: finished run of another configuration ({', '.join(f'{k} {a!r} != {b!r}' for k, (a, b) in bad.items())}); "
                             f"use another study.runs folder")
    return True


def inlet_scale(C: float, mode: str) -> float:
    return math.sqrt(C) if mode == "sqrt" else float(C)


def gamma_eq26(scale: float, coeffs=INLET_COEFFS, t_end=T_JET) -> float:
    """Eq. 26: Gamma_0 = int_0^T U_0^2/2 dt for U_0 = scale * polynomial."""
    t = np.linspace(0.0, t_end, 20001)
    U = scale * np.polyval(coeffs, t)
    return float(np.trapezoid(0.5 * U * U, t))


def _ctag(C: float) -> str:
    return f"C{C:.1f}"


def make_case(cfg: dict, C: float, coupling: str | None = None, diameters_um=(), t_inject=0.0,
              inject_xy=(0.0, 0.0)) -> dict:
    """The validated case dict of one run (template + study settings)."""
    from ufvm.case.loader import validate_dict

    from ufvm.case.loader import parse_toml

    try:
        raw = parse_toml(Path(cfg["case_path"]).read_bytes(), file=cfg["case_path"])
    except OSError as e:
        from ufvm.errors import CaseError

        raise CaseError(f"cannot read the case template: {e.strerror or e}",
                        file=cfg["case_path"]) from None
    raw.setdefault("mesh", {})["resolution"] = str(cfg["mesh"])
    raw.setdefault("boundary", {}).setdefault("inlet", {})["C"] = inlet_scale(C, cfg["velocity_scale"])
    tm = raw.setdefault("time", {})
    tm.update({"adaptive": True, "cfl": float(cfg["cfl"]), "dt_max": float(cfg["dt_max"]),
               "end": float(t_inject + (cfg["t_max_bubbles"] if coupling else cfg["t_max_precursor"]))})
    tm.setdefault("dt", min(1e-3, cfg["dt_max"]))
    raw.setdefault("output", {})["vtk"] = False
    raw.setdefault("case", {})["name"] = f"{cfg['name']}_{_ctag(C)}" + (f"_{coupling}" if coupling else "")
    if cfg.get("precursor", "jet") == "gaussian":  # the jet is over: the inlet is a no-slip wall
        raw["boundary"]["inlet"] = {"type": "wall"}
    if coupling:
        b = raw.setdefault("bubbles", {})
        b.update({"enabled": True, "coupling": coupling})
        b["inject"] = [{"position": [float(inject_xy[0]), float(inject_xy[1]), 0.5 * LZ],
                        "diameter": d * 1e-6, "density": RHO_B, "time": float(t_inject),
                        "count": int(cfg["n_bubbles"]), "interval": float(cfg["inject_interval"])}
                       for d in diameters_um]
        if cfg.get("kernel_width") is not None:
            # an absolute sigma: on a grid coarsened only in Z (one cell of L_z = 5 mm) the local
            # V^(1/3) is not the in-plane spacing (docs/decisions.md "kernel width on the
            # one-cell-thick grid")
            b.update({"kernel_width": float(cfg["kernel_width"]), "kernel_width_unit": "m"})
    raw.setdefault("monitors", {}).setdefault("theta_l_min", 0.1)
    return validate_dict(raw, cfg.get("case_overrides", ()), name=raw["case"]["name"])


def windows(cfg: dict, pre: dict | None) -> dict:
    """The X positions [h_jet] of one strength: as configured, or (windows_relative) shifted by
    where the precursor actually stopped (X_c at release - x_inject)."""
    w = {k: cfg[k] for k in ("x_stop", "x_settle", "x_window", "x_fig16")}
    if cfg.get("windows_relative") and pre is not None:
        sh = float(pre["X_c_at_inject_over_hjet"]) - float(cfg["x_inject"])
        w = {"x_stop": w["x_stop"] + sh, "x_settle": [v + sh for v in w["x_settle"]],
             "x_window": [v + sh for v in w["x_window"]], "x_fig16": w["x_fig16"] + sh}
    return w


def plan(cfg: dict) -> list[dict]:
    """The runs of the study, in dependency order."""
    runs = []
    for C in cfg["strengths"]:
        pre = f"pre_{_ctag(C)}"
        runs.append({"name": pre, "kind": "precursor", "C": C, "deps": []})
        for cp in cfg["couplings"]:
            if cp == "one-way":
                runs.append({"name": f"{_ctag(C)}_one-way", "kind": "bubbles", "C": C, "coupling": cp,
                             "diameters": list(cfg["diameters_um"]), "deps": [pre]})
            else:
                for d in cfg["diameters_um"]:
                    runs.append({"name": f"{_ctag(C)}_d{int(d)}_{cp}", "kind": "bubbles", "C": C,
                                 "coupling": cp, "diameters": [d], "deps": [pre]})
    return runs


def ready_runs(pending: list[dict], done: set) -> list[dict]:
    """The pending runs whose dependencies are done, in the order free workers take them:
    precursors first (each one gates the bubble runs of its strength: the critical path), then
    plan order."""
    return sorted((r for r in pending if all(dp in done for dp in r["deps"])),
                  key=lambda r: r["kind"] != "precursor")


# ------------------------------------------------------------------------------ tracking
def gaussian_tube_initial(gamma, rc, x0, y0):
    """Initial field of the "gaussian" precursor: the eq-16 clockwise tube at (x0, y0) plus its
    counter-clockwise image at (x0, -y0), so that the free-slip plane Y = 0 holds; pressure:
    the sum of the two vortices' radial-equilibrium pressures (the first step corrects it)."""
    from ufvm.analytic.flows import make_flow
    from ufvm.flow.initial import _vortex

    a = make_flow("gaussian", {"gamma": gamma, "r_c": rc, "center": [x0, y0], "sense": "clockwise"})
    b = make_flow("gaussian", {"gamma": gamma, "r_c": rc, "center": [x0, -y0], "sense": "counter-clockwise"})
    fa, fb = _vortex(a), _vortex(b)

    def f(x):
        ua, pa = fa(x)
        ub, pb = fb(x)
        return ua + ub, pa + pb

    return f


class Track:
    """The vortex centre (eq. 28) and the quantities measured on it, one row per sample."""

    KEYS = ("t", "xc", "yc", "omega_peak", "l_vx", "gamma", "r_core")

    def __init__(self, cfg: dict, mesh):
        self.cfg = cfg
        self.rc = float(cfg["core_radius"])
        bb = mesh.bbox
        self.walls = ((0, float(bb[0, 0])), (1, float(bb[0, 1])))
        self.lz = float(bb[1, 2] - bb[0, 2])
        self.rows: list[list[float]] = []
        self.seed = None
        self.jet = cfg.get("precursor", "jet") == "jet"
        if not self.jet:
            self.seed = (cfg["gaussian_x0"] * H_JET, cfg["gaussian_y0"] * H_JET)

    def measure(self, sim, t):
        from ufvm.diagnostics.vortex import measure_vortex, vorticity

        m = sim.mesh
        om = vorticity(sim.solver)[:, 2]
        jet = (self.jet and t <= T_JET + 1e-9) or self.seed is None
        R = None if jet else self.cfg["window_radius"] * self.rc
        seed = None if jet else self.seed
        # the global eq-28 sum while the jet is on (the shear layer is the vortex), then a
        # window following the core
        s = measure_vortex(t, m.cell_centroid, m.cell_volume, om, sim.solver.u, seed,
                           R if R is not None else 1e9, self.rc, self.lz, rho=sim.rho_l, sense=-1,
                           walls=self.walls, wall_margin=self.cfg["wall_margin"])
        self.seed = (s.xc, s.yc)
        self.rows.append([s.t, s.xc, s.yc, s.omega_peak, s.l_vx, s.gamma, s.r_core])
        self.last_omega = om
        return s

    def arrays(self) -> dict[str, np.ndarray]:
        a = np.array(self.rows, float).reshape(-1, len(self.KEYS))
        return {k: a[:, i] for i, k in enumerate(self.KEYS)}

    def state(self):
        return {"rows": np.array(self.rows, float).reshape(-1, len(self.KEYS)),
                "seed": np.array(self.seed if self.seed is not None else [np.nan, np.nan])}

    def set_state(self, st):
        self.rows = [list(r) for r in np.asarray(st["rows"], float)]
        sd = np.asarray(st["seed"], float)
        self.seed = None if np.isnan(sd).any() else (float(sd[0]), float(sd[1]))


def _write_csv(path: Path, header: Sequence[str], rows) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join("" if (isinstance(v, float) and not np.isfinite(v)) else
                              (f"{v:.9g}" if isinstance(v, (float, np.floating)) else str(v)) for v in r) + "\n")
    os.replace(tmp, path)


def _write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=_jsonable) + "\n")
    os.replace(tmp, path)


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)


def _snapshot(sim, om, centre, r_max):
    """Cells near the core: dx, dy, omega_z (Figs 11, 16) and the polar maps (Figs 11-12, 17)."""
    from ufvm.diagnostics.vortex import polar_map, radial_profile

    x = sim.mesh.cell_centroid
    d = x[:, :2] - np.asarray(centre)[None, :]
    near = np.hypot(d[:, 0], d[:, 1]) < r_max
    cells = np.column_stack([d[near, 0], d[near, 1], om[near]])
    n_r = 12
    rp = radial_profile(x, om, centre, r_max, n_r=n_r, volume=sim.mesh.cell_volume)
    pm = polar_map(x, om, centre, r_max / 2.5, n_r=4, n_theta=16, volume=sim.mesh.cell_volume)
    return {"cells": cells, "radial": rp, "polar": pm}


# ------------------------------------------------------------------------------ runs
from ufvm.study.pool import Stopped as _Stop  # noqa: E402  (a run stopped on purpose: stop_after_steps)


def _ckpt_dir(run_dir: Path) -> Path:
    return run_dir / "checkpoints"


def _flat(extra: dict) -> dict:
    """{"track": {...}, "fig11a": {...}, "bubbles": arr} -> one level (checkpoint format)."""
    out = {}
    for k, v in extra.items():
        if isinstance(v, dict):
            out.update({f"{k}__{k2}": np.asarray(v2) for k2, v2 in v.items()})
        else:
            out[k] = np.asarray(v)
    return out


def _unflat(flat: dict) -> dict:
    out: dict[str, Any] = {}
    for k, v in flat.items():
        if "__" in k:
            a, b = k.split("__", 1)
            out.setdefault(a, {})[b] = v
        else:
            out[k] = v
    return out


def _save(sim, run_dir: Path, extra_state: dict):
    from ufvm.io import checkpoint

    st = sim.state()
    st["study"] = _flat(extra_state)
    return checkpoint.write(_ckpt_dir(run_dir), st, step=sim.step_no, time=sim.t, keep=2)


def _progress(name: str, frac: float, t: float, xc: float, t0: float):
    print(f"[{time.strftime('%H:%M:%S')}] {name}: {100 * min(frac, 1):5.1f}%  t = {t:.4f} s  "
          f"X_c/h_jet = {xc / H_JET:.3f}  ({time.perf_counter() - t0:.0f} s)", flush=True)


def _study_step(drv, cfg, run_dir, extra) -> None:
    """After each step of a study run: its checkpoint every checkpoint_every steps, and the
    testing stop after stop_after_steps steps of this call (checkpoint, then _Stop)."""
    sim = drv.sim
    if sim.step_no % int(cfg["checkpoint_every"]) == 0:
        _save(sim, run_dir, extra())
    if cfg["stop_after_steps"] and drv.n >= cfg["stop_after_steps"]:
        _save(sim, run_dir, extra())
        raise _Stop(f"{run_dir.name}: stopped after {drv.n} steps (stop_after_steps)")


def run_precursor(cfg: dict, C: float, run_dir: Path) -> dict:
    """Jet pulse -> roll-up -> travel to X_c = x_inject; final state in run_dir/inject/."""
    from ufvm.diagnostics.vortex import vorticity
    from ufvm.driver import Driver, Plugin
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation

    run_dir = Path(run_dir)
    case = make_case(cfg, C)
    sim = Simulation(case)
    gauss = cfg.get("precursor", "jet") == "gaussian"
    if gauss:
        sim.solver.set_initial(gaussian_tube_initial(gamma_eq26(inlet_scale(C, cfg["velocity_scale"])),
                                                     cfg["gaussian_rc"], cfg["gaussian_x0"] * H_JET,
                                                     cfg["gaussian_y0"] * H_JET))
    t_after = 0.0 if gauss else T_JET
    tr = Track(cfg, sim.mesh)
    snaps: dict[str, Any] = {}
    last = checkpoint.latest(_ckpt_dir(run_dir))
    if last is not None:
        st, _ = checkpoint.read(last)
        st["study"] = _unflat(st["study"])
        sim.set_state(st)
        tr.set_state(st["study"]["track"])
        if "fig11a" in st["study"]:
            snaps["fig11a"] = st["study"]["fig11a"]
        print(f"{run_dir.name}: resumed from {last.name} (t = {sim.t:.4f} s)", flush=True)
    x_inj = cfg["x_inject"] * H_JET
    t_max = cfg["t_max_precursor"]
    T0 = time.perf_counter()

    class Hooks(Plugin):
        """Track the core every track_every steps (every step after the jet), the Fig 11a
        snapshot, checkpoints; stop when X_c reaches x_inject."""

        def __init__(self):
            self.xc = tr.rows[-1][1] if tr.rows else 0.0
            self.next_report = time.perf_counter() + 30

        def arrived(self):
            return sim.t > t_after and self.xc >= x_inj

        def start(self, drv):
            if self.arrived():
                drv.stop("X_c reached x_inject")

        def after_step(self, drv):
            if sim.step_no % int(cfg["track_every"]) == 0 or sim.t > t_after:
                s = tr.measure(sim, sim.t)
                self.xc = s.xc
                if "fig11a" not in snaps and sim.t > t_after and \
                        self.xc >= (cfg["x_fig11a"] * H_JET if not gauss else 0):
                    sn = _snapshot(sim, tr.last_omega, (s.xc, s.yc), 2.5 * cfg["core_radius"])
                    snaps["fig11a"] = {"t": np.array(sim.t), "xc": np.array(s.xc), "cells": sn["cells"]}
            _study_step(drv, cfg, run_dir, lambda: {"track": tr.state(), **snaps})
            if time.perf_counter() > self.next_report:
                self.next_report = time.perf_counter() + 60
                _progress(run_dir.name, max(sim.t / t_max, self.xc / x_inj), sim.t, self.xc, T0)
            if self.arrived():
                drv.stop("X_c reached x_inject")

    Driver(sim, [Hooks()], case=case, t_end=t_max).run()
    s = tr.measure(sim, sim.t) if not tr.rows or tr.rows[-1][0] != sim.t else None
    a = tr.arrays()
    # final state for the bubble runs
    st = sim.state()
    st["study"] = _flat({"track": tr.state()})
    inj = checkpoint.write(run_dir / "inject", st, step=sim.step_no, time=sim.t, keep=1)
    # results
    om = vorticity(sim.solver)[:, 2]
    centre = (a["xc"][-1], a["yc"][-1])
    sn = _snapshot(sim, om, centre, 2.5 * cfg["core_radius"])
    res = _precursor_summary(cfg, C, a, sim, t_after)
    res.update({"inject_checkpoint": str(inj), "t_inject": sim.t, "steps": sim.step_no,
                "cells": sim.mesh.n_cells, "wall_s": time.perf_counter() - T0})
    _write_csv(run_dir / "track.csv", Track.KEYS, np.column_stack([a[k] for k in Track.KEYS]))
    _write_csv(run_dir / "core_fig11cd.csv", ["dx", "dy", "omega_z"], sn["cells"])
    if "fig11a" in snaps:
        _write_csv(run_dir / "core_fig11ab.csv", ["dx", "dy", "omega_z"], np.asarray(snaps["fig11a"]["cells"]))
        res["fig11a_t"] = float(snaps["fig11a"]["t"])
    rp = sn["radial"]
    _write_csv(run_dir / "radial_fig11d.csv", ["r", "omega_z"],
               np.column_stack([np.asarray(rp[0]), np.asarray(rp[1])]) if isinstance(rp, tuple)
               else np.column_stack([rp.r_mid, np.asarray(getattr(rp, "mean", rp.values)).ravel()]))
    _write_json(run_dir / "done.json", res)
    return res


def _precursor_summary(cfg, C, a, sim, t_after=T_JET) -> dict:
    from ufvm.diagnostics.series import fit_line

    scale = inlet_scale(C, cfg["velocity_scale"])
    umax = scale * float(np.polyval(INLET_COEFFS, np.linspace(0, T_JET, 2001)).max())
    res = {"C": C, "inlet_scale": scale, "U_max_inlet": umax, "gamma0_eq26": gamma_eq26(scale),
           "gamma0_paper": GAMMA_PAPER.get(round(C, 1)), "precursor": cfg.get("precursor", "jet")}
    t, X, Y = a["t"], a["xc"], a["yc"]
    # travel phase: after the roll-up (X_c > 2 h_jet as in Fig 10, or the last half if shorter)
    if t_after < T_JET:  # gaussian precursor: skip the first 10 % (adjustment of the placed tube)
        m = t > t[0] + 0.1 * (t[-1] - t[0])
    else:
        m = (t > T_JET) & (X > min(2.0 * H_JET, 0.5 * X.max()))
    if m.sum() >= 3:
        Uc, _, r2 = fit_line(t[m], X[m])
        Vc = fit_line(t[m], Y[m])[0]
        k = m & (t >= t[m][0] + 0.5 * (t[m][-1] - t[m][0]))
        if k.sum() >= 3:
            Uc_late = fit_line(t[k], X[k])[0]
            Vc_late = fit_line(t[k], Y[k])[0]
        else:
            Uc_late, Vc_late = Uc, Vc
        res.update({"U_c": Uc, "U_c_over_Umax": Uc / umax, "U_c_late": Uc_late, "V_c_late": Vc_late,
                    "Y_c_mean_over_hjet": float(Y[m].mean() / H_JET), "Y_c_std_over_hjet": float(Y[m].std() / H_JET),
                    "gamma_measured_mean": float(np.nanmean(a["gamma"][m])),
                    "r_core_mean": float(np.nanmean(a["r_core"][m]))})
    res.update({"gamma_measured_at_inject": float(a["gamma"][-1]), "r_core_at_inject": float(a["r_core"][-1]),
                "X_c_at_inject_over_hjet": float(X[-1] / H_JET), "Y_c_at_inject_over_hjet": float(Y[-1] / H_JET),
                "omega_peak_at_inject": float(a["omega_peak"][-1]), "l_vx_at_inject": float(a["l_vx"][-1]),
                "t_end": float(t[-1]) if t.size else 0.0})
    if t.size and t[-1] > t_after:
        gmax = a["gamma"][t > t_after]
        res["gamma_measured_max_after_jet"] = float(np.nanmax(gmax))
    return res


def run_bubbles(cfg: dict, C: float, coupling: str, diameters, run_dir: Path, pre_dir: Path) -> dict:
    """Restart from the precursor's injection state, release the bubbles relative to the core,
    run until X_c passes x_stop; every step: track + bubble positions."""
    from ufvm.driver import Driver, Plugin
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation

    run_dir = Path(run_dir)
    pre = json.loads((Path(pre_dir) / "done.json").read_text())
    inj_ck = checkpoint.latest(Path(pre_dir) / "inject")
    st0, _ = checkpoint.read(inj_ck)
    st0["study"] = _unflat(st0["study"])
    t_inj = float(st0["t"])
    Uc, Vc = float(pre.get("U_c_late", 0.0)), float(pre.get("V_c_late", 0.0))
    off = np.asarray(cfg["inject_offset"], float) * float(cfg["core_radius"])
    case = make_case(cfg, C, coupling, diameters, t_inject=t_inj)
    cfg = {**cfg, **windows(cfg, pre)}
    sim = Simulation(case)
    bb = sim.mesh.bbox
    tr = Track(cfg, sim.mesh)
    h = 0.5 * float(np.median(sim.mesh.cell_volume / (bb[1, 2] - bb[0, 2])) ** 0.5)

    def locate(t):
        r = tr.rows[-1]
        x = r[1] + Uc * (t - r[0]) + off[0]
        y = r[2] + Vc * (t - r[0]) + off[1]
        x = float(np.clip(x, bb[0, 0] + h, bb[1, 0] - h))
        y = float(np.clip(y, bb[0, 1] + h, bb[1, 1] - h))
        return [x, y, 0.5 * (bb[0, 2] + bb[1, 2])]

    sim.injector.place = lambda t, inj: locate(t)  # the injection schedule: relative to the core
    nb_total = len(diameters) * int(cfg["n_bubbles"])
    # ids are given in release order (events sorted by (time, table)): id -> diameter
    d_of_id = [diameters[k] for _, k in sim.injector.events]
    bx: list[np.ndarray] = []  # per sample: (nb_total, 3) x, y, status (NaN before release)
    last = checkpoint.latest(_ckpt_dir(run_dir))
    snaps: dict[str, Any] = {}
    if last is not None:
        st, _ = checkpoint.read(last)
        st["study"] = _unflat(st["study"])
        sim.set_state(st)
        tr.set_state(st["study"]["track"])
        bx = list(np.asarray(st["study"]["bubbles"], float).reshape(-1, nb_total, 3))
        if "fig16" in st["study"]:
            snaps["fig16"] = st["study"]["fig16"]
        print(f"{run_dir.name}: resumed from {last.name} (t = {sim.t:.4f} s)", flush=True)
    else:
        # flow of the precursor, bubble bookkeeping fresh at t_inj
        sim.set_state({k: v for k, v in st0.items() if k in ("flow", "t", "step")})
        tr.set_state(st0["study"]["track"])
        tr.rows = tr.rows[-1:]
        sim.t_b = sim.t
        sim.reset_levels(both=sim.staggered)
    x_stop = cfg["x_stop"] * H_JET
    t_end = case["time"]["end"]
    T0 = time.perf_counter()

    def bubble_rows():
        out = np.full((nb_total, 3), np.nan)
        c = sim.cloud
        if c is not None and c.n:
            ids = np.asarray(c.id, int)
            ok = ids < nb_total
            out[ids[ok], 0] = c.x[ok, 0]
            out[ids[ok], 1] = c.x[ok, 1]
            out[ids[ok], 2] = c.status[ok]
        return out

    def extra():
        e = {"track": tr.state(), "bubbles": np.array(bx, float).reshape(-1, nb_total * 3)}
        e.update(snaps)
        return e

    class Hooks(Plugin):
        """Every step: the core, the bubble rows, the Fig 16 snapshot, checkpoints; stop when
        X_c passes x_stop."""

        def __init__(self):
            self.next_report = time.perf_counter() + 30

        def start(self, drv):
            if tr.rows[-1][1] >= x_stop:
                drv.stop("X_c passed x_stop")

        def after_step(self, drv):
            s = tr.measure(sim, sim.t)
            bx.append(bubble_rows())
            if "fig16" not in snaps and s.xc >= cfg["x_fig16"] * H_JET:
                sn = _snapshot(sim, tr.last_omega, (s.xc, s.yc), 2.5 * cfg["core_radius"])
                snaps["fig16"] = {"t": np.array(sim.t), "xc": np.array(s.xc), "yc": np.array(s.yc),
                                  "cells": sn["cells"]}
            _study_step(drv, cfg, run_dir, extra)
            if time.perf_counter() > self.next_report:
                self.next_report = time.perf_counter() + 60
                x0 = cfg["x_inject"] * H_JET
                _progress(run_dir.name, (s.xc - x0) / max(x_stop - x0, 1e-9), sim.t, s.xc, T0)
            if tr.rows[-1][1] >= x_stop:
                drv.stop("X_c passed x_stop")

    Driver(sim, [Hooks()], case=case, t_end=t_end).run()
    a = tr.arrays()
    B = np.array(bx, float).reshape(-1, nb_total, 3)
    # series CSV: one row per step
    rows = []
    for k in range(B.shape[0]):
        for j in range(nb_total):
            if np.isfinite(B[k, j, 0]):
                rows.append([a["t"][k + 1], j, d_of_id[j], B[k, j, 0], B[k, j, 1],
                             int(B[k, j, 2]), a["xc"][k + 1], a["yc"][k + 1]])
    _write_csv(run_dir / "track.csv", Track.KEYS, np.column_stack([a[k] for k in Track.KEYS]))
    _write_csv(run_dir / "bubbles.csv", ["t", "bubble", "d_um", "x", "y", "status", "xc", "yc"], rows)
    if "fig16" in snaps:
        _write_csv(run_dir / "core_fig16.csv", ["dx", "dy", "omega_z"], np.asarray(snaps["fig16"]["cells"]))
    res = {"C": C, "coupling": coupling, "diameters_um": list(diameters), "t_inject": t_inj, "t_end": sim.t,
           "steps": sim.step_no, "wall_s": time.perf_counter() - T0, "cells": sim.mesh.n_cells,
           "X_c_end_over_hjet": float(a["xc"][-1] / H_JET), "counts": dict(sim.cloud.counts) if sim.cloud else {},
           "settling": settling(cfg, a, B, diameters, d_of_id)}
    if "fig16" in snaps:
        res["fig16_t"] = float(snaps["fig16"]["t"])
    _write_json(run_dir / "done.json", res)
    return res


def settling(cfg, a, B, diameters, d_of_id=None) -> dict:
    """Table VI: (r_s/r_c, theta_s) averaged over the bubbles (still free) and the samples with
    X_c in x_settle.  theta from the horizontal, positive upward, on the front side (where the
    liquid of the clockwise tube moves down): theta = atan2(y_b - y_c, x_b - x_c)."""
    out = {}
    nb = int(cfg["n_bubbles"])
    xc, yc = a["xc"][1:], a["yc"][1:]
    lo, hi = (v * H_JET for v in cfg["x_settle"])
    m = (xc >= lo) & (xc <= hi)
    d_of_id = np.asarray(d_of_id if d_of_id is not None else np.repeat(diameters, nb))
    for i, d in enumerate(diameters):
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
        out[str(int(d))] = {"r_s_over_rc": float(r.mean() / RC_PAPER), "r_s": float(r.mean()),
                            "r_s_std_over_rc": float(r.std() / RC_PAPER),
                            "theta_s": float(np.arctan2(np.sin(th).mean(), np.cos(th).mean())),
                            "n_samples": int(free.sum()), "n_free_end": int(np.sum(blk[-1, :, 2] == 0))}
    return out


# ------------------------------------------------------------------------------ driver
def _run_one(cfg: dict, run: dict) -> dict:
    from ufvm.study.pool import claim

    runs = Path(cfg["runs"])
    d = runs / run["name"]
    d.mkdir(parents=True, exist_ok=True)
    lock = claim(d, run["name"])
    T = time.perf_counter()
    try:
        if run["kind"] == "precursor":
            res = run_precursor(cfg, run["C"], d)
        else:
            res = run_bubbles(cfg, run["C"], run["coupling"], run["diameters"], d, runs / run["deps"][0])
        res["wall_s"] = time.perf_counter() - T
        res["fingerprint"] = fingerprint(cfg, run["name"])
        _write_json(d / "done.json", res)
    finally:
        lock.unlink(missing_ok=True)
    return res


class _RunOne:
    """The picklable ``fn(run)`` of the pool: one run of this configuration."""

    def __init__(self, cfg):
        self.cfg = cfg

    def __call__(self, run):
        return _run_one(self.cfg, run)


def _worker(cfg, run):
    from ufvm.study.pool import call

    return call(_run_one, cfg, run)


#: exit code of a study that stopped with runs left (--max-runs, a stopped run): run it again
INCOMPLETE = 10


def run_study(path, out_dir=None, overrides=None, quick=None, workers=None, max_runs=None, debug=False) -> int:
    """Run (or resume) the study; returns 0 when every run finished and the results are
    written, 1 when a run failed, INCOMPLETE (10) when runs are left for a later call."""
    from ufvm.study.pool import run_graph

    cfg = load_study(path, overrides or (), quick)
    if out_dir is not None:
        cfg["out"] = str(Path(out_dir))
    if workers is not None:
        cfg["workers"] = int(workers)
    if int(cfg["workers"]) < 1:
        from ufvm.errors import CaseError

        raise CaseError("workers must be >= 1", file=cfg["study_file"], key="study.workers")
    validate_runs(cfg)  # a bad template or case. override: one CaseError before any run
    out = Path(cfg["out"])
    runs_dir = Path(cfg["runs"])
    try:
        out.mkdir(parents=True, exist_ok=True)
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        from ufvm.errors import OutputError

        raise OutputError.from_oserror(e, "cannot create the study's folders") from None
    T0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    todo = plan(cfg)
    done = {r["name"] for r in todo if check_done(cfg, runs_dir / r["name"])}
    print(f"ufvm study {cfg['name']}{' [' + cfg['label'] + ']' if cfg['label'] else ''}: {len(todo)} runs, "
          f"{len(done)} already done, mesh {cfg['mesh']}, {cfg['workers']} worker(s); runs in {runs_dir}",
          flush=True)
    done_now = set(done)

    def on_done(r, res):
        done_now.add(r["name"])
        print(f"[{len(done_now)}/{len(todo)}] {r['name']} done ({res['wall_s']:.0f} s)", flush=True)

    w = int(cfg["workers"])
    # parallel: precursors first (each one gates the bubble runs of its strength: the critical
    # path), then plan order
    done, failed, stopped = run_graph(todo, done, _RunOne(cfg), workers=w, max_runs=max_runs, debug=debug,
                                      order=(lambda r: r["kind"] != "precursor") if w > 1 else None,
                                      on_done=on_done)
    wall = time.perf_counter() - T0
    complete = all(r["name"] in done for r in todo)
    summ = analyse(cfg, runs_dir, out) if done else {}
    summ.update({"study": cfg["name"], "label": cfg["label"], "started_utc": started, "wall_s_this_call": wall,
                 "runs_total": len(todo), "runs_done": sorted(done), "runs_failed": failed, "complete": complete,
                 "config": {k: v for k, v in cfg.items() if k not in ("case_overrides",)}})
    prev = out / "summary.json"
    tot = wall
    if prev.is_file():
        try:
            tot += float(json.loads(prev.read_text()).get("wall_s_total", 0.0))
        except (ValueError, OSError):
            pass
    summ["wall_s_total"] = tot
    summ["run_wall_s_sum"] = sum(float(json.loads((runs_dir / n / "done.json").read_text()).get("wall_s", 0))
                                 for n in done)
    _write_json(prev, summ)
    print(f"ufvm study: {len(done)}/{len(todo)} runs done, {len(failed)} failed; this call {wall:.0f} s; "
          f"results in {out}", flush=True)
    if not complete and not failed:
        print(f"ufvm study: {len(todo) - len(done)} runs left; run the same command again to resume", flush=True)
    hard = [v for v in failed.values() if v != "dependency failed" and "(stop_after_steps)" not in v]
    return 0 if complete and not failed else (1 if hard else INCOMPLETE)


# ------------------------------------------------------------------------------ analysis
def _load_run(runs_dir: Path, name: str):
    d = runs_dir / name
    if not (d / "done.json").is_file():
        return None
    res = json.loads((d / "done.json").read_text())
    tr = np.genfromtxt(d / "track.csv", delimiter=",", names=True)
    res["_track"] = {k: np.atleast_1d(tr[k]) for k in tr.dtype.names}
    res["_dir"] = d
    return res


def _settling_from_csv(cfg, rr, win) -> dict:
    """Table VI from a run's bubbles.csv and track.csv (ids in release order; every size is
    released at the same times, so id -> diameters[id % n_sizes])."""
    f = rr["_dir"] / "bubbles.csv"
    diam = list(rr["diameters_um"])
    tr = rr["_track"]
    if not f.is_file() or f.stat().st_size < 60:
        return {}
    b = np.genfromtxt(f, delimiter=",", names=True)
    b = np.atleast_1d(b)
    t_s = tr["t"][1:]
    nb = int(cfg["n_bubbles"]) * len(diam)
    B = np.full((t_s.size, nb, 3), np.nan)
    k = np.searchsorted(t_s, b["t"] - 1e-12)
    ok = (k < t_s.size) & (b["bubble"] < nb)
    ids = b["bubble"][ok].astype(int)
    B[k[ok], ids, 0] = b["x"][ok]
    B[k[ok], ids, 1] = b["y"][ok]
    B[k[ok], ids, 2] = b["status"][ok]
    d_of_id = [diam[i % len(diam)] for i in range(nb)]
    return settling({**cfg, **win}, {"xc": tr["xc"], "yc": tr["yc"]}, B, diam, d_of_id)


def analyse(cfg: dict, runs_dir: Path, out: Path) -> dict:
    """Tables VI-VII, W, E, R_rel and the figures from the finished runs."""
    import shutil

    from ufvm.data import load_paper_tables
    from ufvm.diagnostics.reaction import relative_reaction
    from ufvm.diagnostics.series import decay_rate, fit_line, peak_vorticity_increase

    P = load_paper_tables()
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"precursors": {}, "cases": []}
    table_v = {(int(db), round(g, 4)): int(c) for c, db, g in P["table_V"]}
    for r in plan(cfg):
        d = runs_dir / r["name"]
        if (d / "done.json").is_file():
            for f in d.glob("*.csv"):
                shutil.copy2(f, out / "runs" / f"{r['name']}__{f.name}")
            shutil.copy2(d / "done.json", out / "runs" / f"{r['name']}__done.json")
    case_rows = []
    for C in cfg["strengths"]:
        pre = _load_run(runs_dir, f"pre_{_ctag(C)}")
        if pre is None:
            continue
        summary["precursors"][_ctag(C)] = {k: v for k, v in pre.items() if not k.startswith("_")}
        one = _load_run(runs_dir, f"{_ctag(C)}_one-way")
        xw = tuple(v * H_JET for v in windows(cfg, pre)["x_window"])
        gp = GAMMA_PAPER.get(round(C, 1))
        for d in cfg["diameters_um"]:
            caseno = table_v.get((int(d), gp)) or (table_v.get((int(d), 0.0257)) if gp == 0.0254 else None)
            row = {"case": caseno, "C": C, "d_um": int(d), "gamma0_paper": gp,
                   "gamma0_eq26": pre["gamma0_eq26"], "gamma0_measured": pre.get("gamma_measured_at_inject"),
                   "param_gd3_8G2": 9.81 * (d * 1e-6) ** 3 / (8 * gp ** 2) if gp else None}
            runs = {"one-way": one, "two-way": _load_run(runs_dir, f"{_ctag(C)}_d{int(d)}_two-way"),
                    "volumetric": _load_run(runs_dir, f"{_ctag(C)}_d{int(d)}_volumetric")}
            for cp, rr in runs.items():
                if rr is None:
                    continue
                s = _settling_from_csv(cfg, rr, windows(cfg, pre)).get(str(int(d)), {})
                row[f"rs_{cp}"] = s.get("r_s_over_rc")
                row[f"theta_{cp}"] = s.get("theta_s")
            if caseno:
                k = caseno - 1
                row["paper_rs_oneway"], row["paper_theta_oneway"] = P["table_VI_oneway_rs_theta"][k]
                row["paper_rs_volumetric"], row["paper_theta_volumetric"] = P["table_VI_volumetric_rs_theta"][k]
                row["paper_W"], row["paper_E"] = P["table_VII_W_percent"][k], P["table_VII_E_percent"][k]
            if one is not None:
                to = one["_track"]
                for cp in ("two-way", "volumetric"):
                    rr = runs[cp]
                    if rr is None:
                        continue
                    tv = rr["_track"]
                    tag = "" if cp == "volumetric" else "_twoway"
                    try:
                        row["W" + tag] = peak_vorticity_increase(to["xc"], to["omega_peak"], tv["xc"],
                                                                 tv["omega_peak"], x_window=xw)
                    except ValueError as e:
                        row["W" + tag + "_error"] = str(e)
                    try:
                        e1 = decay_rate(to["t"], to["l_vx"], to["xc"], xw)
                        e2 = decay_rate(tv["t"], tv["l_vx"], tv["xc"], xw)
                        row["eps_oneway"] = e1
                        row["eps" + tag if tag else "eps_volumetric"] = e2
                        row["E" + tag] = (e2 - e1) / e1 * 100.0
                    except (ValueError, ZeroDivisionError) as e:
                        row["E" + tag + "_error"] = str(e)
            if row.get("rs_volumetric") is not None and gp:
                try:
                    row["R_rel"] = relative_reaction(row["rs_volumetric"] * RC_PAPER, row["theta_volumetric"],
                                                     d * 1e-6, gp, variant=cfg["rrel_variant"])
                except Exception as e:  # noqa: BLE001 - reported, not fatal
                    row["R_rel_error"] = str(e)
            if caseno:
                from ufvm.diagnostics.reaction import paper_rrel

                row["paper_R_rel"] = float(paper_rrel("volumetric", cfg["rrel_variant"])[caseno - 1])
            case_rows.append(row)
    summary["cases"] = case_rows
    # fit of E against R_rel (Fig 21)
    ok = [r for r in case_rows if r.get("E") is not None and r.get("R_rel") is not None]
    if len(ok) >= 2:
        sl, ic, r2 = fit_line([r["R_rel"] for r in ok], [r["E"] for r in ok])
        summary["fig21_fit"] = {"slope": sl, "intercept": ic, "R2": r2, "n": len(ok)}
    pr = [r for r in case_rows if r.get("paper_R_rel") is not None]
    if len(pr) >= 2:
        sl, ic, r2 = fit_line([r["paper_R_rel"] for r in pr], [r["paper_E"] for r in pr])
        summary["fig21_fit_paper"] = {"slope": sl, "intercept": ic, "R2": r2, "n": len(pr)}
    _write_outputs(cfg, runs_dir, out, summary)
    return summary


def _fmt(v, f="{:.3g}"):
    return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f.format(v)


def _write_outputs(cfg, runs_dir: Path, out: Path, summary: dict):
    rows = summary["cases"]
    lab = cfg["label"] or ""
    # Tables VI and VII, side by side with the paper
    h6 = ["case", "d_um", "C", "gamma0_paper", "rs_one-way", "theta_one-way", "rs_two-way", "theta_two-way",
          "rs_volumetric", "theta_volumetric", "paper_rs_oneway", "paper_theta_oneway", "paper_rs_volumetric",
          "paper_theta_volumetric", "param_gd3_8G2"]
    _write_csv(out / "table_VI.csv", h6, [[r.get(k) for k in h6] for r in rows])
    h7 = ["case", "d_um", "C", "W", "paper_W", "E", "paper_E", "W_twoway", "E_twoway", "eps_oneway",
          "eps_volumetric", "R_rel", "paper_R_rel"]
    _write_csv(out / "table_VII.csv", h7, [[r.get(k) for k in h7] for r in rows])
    md = [f"# Vortex-tube study results{' — ' + lab if lab else ''}", "",
          f"mesh `{cfg['mesh']}`, inlet velocity scale `{cfg['velocity_scale']}`(C), injection offset "
          f"{cfg['inject_offset']} r_c, r_c = {RC_PAPER * 100:.3f} cm (paper) for r_s/r_c.", "",
          "## Precursors (section IV.A)", "",
          "| C | Gamma_0 eq26 [cm^2/s] | paper | measured at injection | U_c/U_max (paper 0.14) | "
          "Y_c/h_jet (paper -0.27) | r_core [cm] (paper 1.145) | t_inject [s] |", "|---|---|---|---|---|---|---|---|"]
    for k, p in summary["precursors"].items():
        md.append(f"| {p['C']} | {_fmt(p['gamma0_eq26'] * 1e4, '{:.1f}')} | "
                  f"{_fmt((p.get('gamma0_paper') or 0) * 1e4, '{:.0f}')} | "
                  f"{_fmt(p.get('gamma_measured_at_inject', np.nan) * 1e4, '{:.1f}')} | "
                  f"{_fmt(p.get('U_c_over_Umax'))} | {_fmt(p.get('Y_c_mean_over_hjet'))} | "
                  f"{_fmt(p.get('r_core_at_inject', np.nan) * 100)} | {_fmt(p.get('t_inject'), '{:.3f}')} |")
    md += ["", "## Table VI: settling coordinates (r_s/r_c, theta_s [rad]) — ours | paper", "",
           "| case | d_b | Gamma_0 | one-way | two-way | volumetric | paper 1-way & 2-way | paper volumetric |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        def pair(a, b):
            return f"{_fmt(r.get(a), '{:.2f}')}, {_fmt(r.get(b), '{:.2f}')}"
        md.append(f"| {r['case']} | {r['d_um']} | {r['gamma0_paper']} | {pair('rs_one-way', 'theta_one-way')} | "
                  f"{pair('rs_two-way', 'theta_two-way')} | {pair('rs_volumetric', 'theta_volumetric')} | "
                  f"{pair('paper_rs_oneway', 'paper_theta_oneway')} | "
                  f"{pair('paper_rs_volumetric', 'paper_theta_volumetric')} |")
    md += ["", "## Table VII: W and E [%] — ours | paper; R_rel (eq 47 " + cfg["rrel_variant"] + ")", "",
           "| case | W | paper W | E | paper E | E two-way | R_rel | paper R_rel |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['case']} | {_fmt(r.get('W'), '{:.2f}')} | {_fmt(r.get('paper_W'), '{:.2f}')} | "
                  f"{_fmt(r.get('E'), '{:.2f}')} | {_fmt(r.get('paper_E'), '{:.2f}')} | "
                  f"{_fmt(r.get('E_twoway'), '{:.2f}')} | {_fmt(r.get('R_rel'))} | {_fmt(r.get('paper_R_rel'))} |")
    if "fig21_fit" in summary:
        f = summary["fig21_fit"]
        md += ["", f"Fig 21 fit (ours): E = {f['slope']:.4g} R_rel + {f['intercept']:.4g}, R^2 = {f['R2']:.3f} "
                   f"(n = {f['n']})"]
    if "fig21_fit_paper" in summary:
        f = summary["fig21_fit_paper"]
        md += [f"Fig 21 fit (paper's Tables VI-VII): E = {f['slope']:.4g} R_rel + {f['intercept']:.4g}, "
               f"R^2 = {f['R2']:.3f}"]
    (out / "tables.md").write_text("\n".join(md) + "\n")
    # figure CSVs
    _write_csv(out / "fig15.csv", ["case", "param_gd3_8G2", "rs_two-way", "rs_volumetric", "paper_rs_oneway",
                                   "paper_rs_volumetric"],
               [[r.get(k) for k in ("case", "param_gd3_8G2", "rs_two-way", "rs_volumetric", "paper_rs_oneway",
                                    "paper_rs_volumetric")] for r in rows])
    _write_csv(out / "fig21.csv", ["case", "R_rel", "E", "paper_R_rel", "paper_E"],
               [[r.get(k) for k in ("case", "R_rel", "E", "paper_R_rel", "paper_E")] for r in rows])
    try:
        _plots(cfg, runs_dir, out, summary)
    except Exception as e:  # noqa: BLE001 - figures are best effort, the tables are written
        summary["plot_error"] = f"{type(e).__name__}: {e}"
        log.warning("plots failed: %s", traceback.format_exc())


def _plots(cfg, runs_dir: Path, out: Path, summary: dict):
    """The study's figures, one function each (figures are best effort: _write_outputs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for fig in (_fig10, _fig11_12, _fig15, _fig16_17, _fig18, _fig21):
        fig(plt, cfg, runs_dir, out, summary)


def _fig10(plt, cfg, runs_dir: Path, out: Path, summary: dict):
    """Fig 10: the core trajectories of the precursors (and fig10_trajectory.csv)."""
    lab = cfg["label"]
    # Fig 10: trajectories
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    traj = []
    for C in cfg["strengths"]:
        p = _load_run(runs_dir, f"pre_{_ctag(C)}")
        if p is None:
            continue
        tr = p["_track"]
        ax[0].plot(tr["xc"] / H_JET, tr["yc"] / H_JET, label=f"C = {C}")
        ax[1].plot(tr["xc"] / H_JET, tr["r_core"] * 100, label=f"C = {C}")
        traj += [[C, t, x, y, g, rc] for t, x, y, g, rc in zip(tr["t"], tr["xc"], tr["yc"], tr["gamma"], tr["r_core"])]
    _write_csv(out / "fig10_trajectory.csv", ["C", "t", "xc", "yc", "gamma", "r_core"], traj)
    ax[0].axhline(-0.27, color="k", ls=":", lw=0.8)
    ax[0].set_ylabel("Y_c / h_jet")
    ax[1].axhline(RC_PAPER * 100, color="k", ls=":", lw=0.8)
    ax[1].set_ylabel("r_core [cm]")
    ax[1].set_xlabel("X_c / h_jet")
    ax[0].legend(fontsize=7)
    ax[0].set_title(f"Fig 10: vortex core trajectory {lab}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fig10_trajectory.png", dpi=110)
    plt.close(fig)


def _fig11_12(plt, cfg, runs_dir: Path, out: Path, summary: dict):
    """Figs 11-12: the core maps of the first precursor (formation, at injection)."""
    lab = cfg["label"]
    # Figs 11-12: core maps of the first precursor
    p = _load_run(runs_dir, f"pre_{_ctag(cfg['strengths'][0])}")
    if p is not None:
        fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
        for k, (fn, ttl) in enumerate((("core_fig11ab.csv", "Fig 11a: formation"),
                                       ("core_fig11cd.csv", "Fig 11c: at injection"))):
            f = p["_dir"] / fn
            if not f.is_file():
                continue
            a = np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)
            if a.shape[0] >= 3:
                wmax = np.abs(a[:, 2]).max() or 1.0
                tc = ax[k].tricontourf(a[:, 0] / RC_PAPER, a[:, 1] / RC_PAPER, a[:, 2] / wmax, 20, cmap="RdBu_r")
                fig.colorbar(tc, ax=ax[k])
                ax[k].set_aspect("equal")
                ax[k].set_title(ttl, fontsize=9)
                r = np.hypot(a[:, 0], a[:, 1])
                o = np.argsort(r)
                ax[2].plot(r[o] / RC_PAPER, -a[o, 2] / wmax, ".", ms=2, label=ttl.split(":")[0])
        from ufvm.diagnostics.vortex import gaussian_profile

        rr = np.linspace(0, 2.5, 100)
        g = gaussian_profile(rr * RC_PAPER, 1.0, RC_PAPER)
        ax[2].plot(rr, g / g.max(), "k--", label="Gaussian (r_c = 1.145 cm)")
        ax[2].set_xlabel("r / r_c")
        ax[2].set_ylabel("-omega / |omega|max")
        ax[2].legend(fontsize=7)
        ax[2].set_title(f"Figs 11b/d, 12b {lab}", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "fig11_12_core.png", dpi=110)
        plt.close(fig)


def _fig15(plt, cfg, runs_dir: Path, out: Path, summary: dict):
    """Fig 15: r_s / r_c against g d^3 / 8 Gamma_0^2, ours and the paper's."""
    lab = cfg["label"]
    rows = summary["cases"]
    # Fig 15
    fig, ax = plt.subplots(figsize=(5.5, 4))
    x = np.array([r["param_gd3_8G2"] or np.nan for r in rows], float) * 1e6
    for key, mk, lb in (("rs_two-way", "s", "two-way (ours)"), ("rs_volumetric", "^", "volumetric (ours)"),
                        ("paper_rs_oneway", "x", "paper 1-/2-way"), ("paper_rs_volumetric", "+", "paper volumetric")):
        y = np.array([r.get(key) if r.get(key) is not None else np.nan for r in rows], float)
        ax.plot(x, y, mk, mfc="none" if "paper" not in key else None, label=lb)
    ax.set_xlabel("g d_b^3 / 8 Gamma_0^2 (x 1e6)")
    ax.set_ylabel("r_s / r_c")
    ax.legend(fontsize=7)
    ax.set_title(f"Fig 15 {lab}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fig15.png", dpi=110)
    plt.close(fig)


def _fig16_17(plt, cfg, runs_dir: Path, out: Path, summary: dict):
    """Figs 16-17: the core of the weakest vortex at x_fig16, one-way and volumetric per diameter."""
    lab = cfg["label"]
    rows = summary["cases"]
    # Figs 16-17: core of the weakest vortex at x_fig16, one-way and volumetric per diameter
    C0 = cfg["strengths"][0]
    names = [("one-way (no feedback)", f"{_ctag(C0)}_one-way")] + \
            [(f"{d} um volumetric", f"{_ctag(C0)}_d{int(d)}_volumetric") for d in cfg["diameters_um"]]
    fig, ax = plt.subplots(2, len(names), figsize=(3.2 * len(names), 6), squeeze=False)
    f17 = []
    for k, (ttl, nm) in enumerate(names):
        f = runs_dir / nm / "core_fig16.csv"
        if not f.is_file():
            continue
        a = np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)
        if a.shape[0] < 3:
            continue
        tc = ax[0, k].tricontourf(a[:, 0] / RC_PAPER, a[:, 1] / RC_PAPER, -a[:, 2], 20, cmap="viridis")
        ax[0, k].set_aspect("equal")
        ax[0, k].set_title(ttl, fontsize=8)
        r = np.hypot(a[:, 0], a[:, 1]) / RC_PAPER
        bins = np.linspace(0, 2.5, 11)
        ib = np.digitize(r, bins) - 1
        prof = [(-a[ib == i, 2]).mean() if np.any(ib == i) else np.nan for i in range(10)]
        rm = 0.5 * (bins[1:] + bins[:-1])
        ax[1, k].plot(rm, prof, "-")
        f17 += [[nm, float(q), float(v)] for q, v in zip(rm, prof)]
        d_s = nm.split("_d")[1].split("_")[0] if "_d" in nm else None
        for rr in rows:
            if d_s and rr["C"] == C0 and str(rr["d_um"]) == d_s and rr.get("rs_volumetric") is not None:
                ax[1, k].axvline(rr["rs_volumetric"], color="r")
                th = rr["theta_volumetric"]
                ax[0, k].plot(rr["rs_volumetric"] * np.cos(th), rr["rs_volumetric"] * np.sin(th), "wo")
        ax[1, k].set_xlabel("r / r_c")
    fig.suptitle(f"Figs 16-17 (Gamma_0 = {GAMMA_PAPER.get(round(C0, 1))} m^2/s, X_c = {cfg['x_fig16']} h_jet) {lab}",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fig16_17.png", dpi=100)
    plt.close(fig)
    _write_csv(out / "fig17_radial.csv", ["run", "r_over_rc", "minus_omega_z"], f17)


def _fig18(plt, cfg, runs_dir: Path, out: Path, summary: dict):
    """Fig 18: L_vx(t), one-way vs volumetric, largest bubbles, weakest vortex."""
    lab = cfg["label"]
    C0 = cfg["strengths"][0]
    # Fig 18: L_vx(t), one-way vs volumetric, largest bubbles, weakest vortex
    dmax = int(max(cfg["diameters_um"]))
    o1 = _load_run(runs_dir, f"{_ctag(C0)}_one-way")
    v1 = _load_run(runs_dir, f"{_ctag(C0)}_d{dmax}_volumetric")
    f18 = []
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for rr, lb in ((o1, "one-way"), (v1, f"volumetric {dmax} um")):
        if rr is None:
            continue
        tr = rr["_track"]
        ax.plot(tr["t"], tr["l_vx"], label=lb)
        f18 += [[lb, t, x, l] for t, x, l in zip(tr["t"], tr["xc"], tr["l_vx"])]
        m = (tr["xc"] >= cfg["x_window"][0] * H_JET) & (tr["xc"] <= cfg["x_window"][1] * H_JET)
        if m.sum() >= 2:
            from ufvm.diagnostics.series import fit_line

            s, i, _ = fit_line(tr["t"][m], tr["l_vx"][m])
            ax.plot(tr["t"][m], s * tr["t"][m] + i, "k--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("L_vx [kg m^2/s]")
    ax.legend(fontsize=7)
    ax.set_title(f"Fig 18 {lab}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fig18.png", dpi=110)
    plt.close(fig)
    _write_csv(out / "fig18.csv", ["run", "t", "xc", "l_vx"], f18)


def _fig21(plt, cfg, runs_dir: Path, out: Path, summary: dict):
    """Fig 21: E against R_rel with the fits, ours and the paper's."""
    lab = cfg["label"]
    rows = summary["cases"]
    # Fig 21
    fig, ax = plt.subplots(figsize=(5.5, 4))
    xr = np.array([r.get("R_rel") if r.get("R_rel") is not None else np.nan for r in rows], float)
    ye = np.array([r.get("E") if r.get("E") is not None else np.nan for r in rows], float)
    ax.plot(xr, ye, "o", label="ours")
    if "fig21_fit" in summary:
        f = summary["fig21_fit"]
        q = np.linspace(np.nanmin(xr), np.nanmax(xr), 10)
        ax.plot(q, f["slope"] * q + f["intercept"], "-", label=f"fit R^2 = {f['R2']:.3f}")
    xp = np.array([r.get("paper_R_rel") if r.get("paper_R_rel") is not None else np.nan for r in rows], float)
    yp = np.array([r.get("paper_E") if r.get("paper_E") is not None else np.nan for r in rows], float)
    ax.plot(xp, yp, "k+", label="paper Tables VI-VII")
    if "fig21_fit_paper" in summary:
        f = summary["fig21_fit_paper"]
        q = np.linspace(np.nanmin(xp), np.nanmax(xp), 10)
        ax.plot(q, f["slope"] * q + f["intercept"], "k:", label=f"paper fit R^2 = {f['R2']:.3f}")
    ax.set_xlabel(f"R_rel (eq 47 {cfg['rrel_variant']})")
    ax.set_ylabel("E [%]")
    ax.legend(fontsize=7)
    ax.set_title(f"Fig 21 {lab}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fig21.png", dpi=110)
    plt.close(fig)
