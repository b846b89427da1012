"""The vortex-tube study's tables and figures (Finn, Shams & Apte 2010, section IV-V: Tables
VI-VII, Figs 8-18, 20, 21), from the results of ``ufvm study cases/vortex_tube/study.toml``.

    python cases/vortex_tube/analysis.py RESULTS_DIR [--out DIR] [--rrel printed] [--fig8 CKPT ...]
        [--cell-model] [--core-time bubbles] [--lvx-disc R] [--lvx-report DIR]

(``--fig8``: Fig 8's vorticity fields from checkpoints of a precursor, written to
``fig8_vorticity.npz``; the runs keep only their newest two checkpoints, so copy them while the
precursor runs.  Without the file there is no Fig 8.)

``ufvm study`` runs it after the runs (``[study] analysis``).  RESULTS_DIR is the study's
results folder: its ``summary.json`` names the run folders (``config.runs``), each with the
series the metrics wrote (``track.csv``, ``bubbles.csv``, ``core_*.csv``) and ``done.json``.
A results folder of the former vortex-tube engine (``summary.json`` with ``config.strengths``,
the runs' files copied to ``runs/<run>__<file>``, e.g. the committed ``results/vortex_tube``)
is read the same way.

Writes into DIR (default RESULTS_DIR): ``tables.md`` (precursors, Tables VI and VII beside the
paper's), ``table_VI.csv``, ``table_VII.csv``, ``tables.json`` (every number), the figures'
CSVs and PNGs, and ``runs/<run>__<file>`` (a copy of every run's series).

``--cell-model``: E with eps fitted beside the cell-crossing oscillation of L_vx (a Fourier
series in the core's cell phase, ufvm.diagnostics.series.decay_fit) and W from omega_p with
that oscillation removed; ``--core-time bubbles``: Table VI with the bubbles measured from the
core at their own time level (half a step after the flow's in the two-way and volumetric
runs); ``--lvx-report DIR``: only the comparison of those estimators with today's (DIR:
``lvx.csv``, ``settling_time_level.csv``, ``lvx.json``, ``lvx.png``; docs/decisions.md
"Vortex-tube study: L_vx across the cells").  Without them, today's numbers.
``--lvx-disc R`` (default LVX_DISC = 1.25): E of Table VII with L_vx over r < R r_c, from each
run's ``lvx_radii.csv`` (the track metric's ``lvx_radii``), E over r < r_c beside it (``E_rc``);
a pair of runs without that column keeps r < r_c and says so (``E_disc`` of the row, a note in
tables.md); ``--lvx-disc 1`` gives the tables as eq. 30 reads literally, without those columns.

Cross-run numbers, here and nowhere else: W (eq 29, peak vorticity of a coupled run against
the one-way run of its strength over the X_c window) and E (eq 32, the change of the L_vx decay
rate), R_rel (eq 47) at our settling point.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from ufvm.study.metrics_vortex_tube import H_JET, RC_PAPER, T_JET, write_csv as _write_csv

GAMMA_PAPER = {1.0: 0.0159, 1.3: 0.0207, 1.6: 0.0254}
CELL_X = 1.0 / 800  # [m] the paper grid's spacing along X: 1 m over 800 cells (Table IV)
CELL_HARMONICS = 8  # harmonics of the cell-phase series of --cell-model
#: [r_c] the radius of eq. 30's "core cv's" for E (eq. 32): the paper gives none; 1.25 r_c was
#: chosen on cases 10 and 11 and tested on the other ten (docs/decisions.md "Vortex-tube study:
#: the L_vx disc of E"; results/vortex_tube/lvx_radii/).  E over r < r_c is kept beside it (E_rc).
LVX_DISC = 1.25


def table_v_case(P: dict, d_um: int, C: float) -> int | None:
    """The paper's Table V case of bubble size d_um and strength C (its Gamma_0, GAMMA_PAPER);
    Table V prints case 6's Gamma_0 as 0.0257 where its strength's others read 0.0254."""
    gp = GAMMA_PAPER.get(round(C, 1))
    table_v = {(int(db), round(g, 4)): int(c) for c, db, g in P["table_V"]}
    return table_v.get((int(d_um), gp)) or (table_v.get((int(d_um), 0.0257)) if gp == 0.0254 else None)


def _ctag(C: float) -> str:
    """The key of a strength in tables.json (``C1.3``)."""
    return f"C{C:.1f}"


def _tag(cfg: dict, C: float) -> str:
    """The run-name label of strength C (``C1.3``; a study whose values had no label of the
    file names its runs after the value itself, ``1.3``)."""
    return (cfg.get("tags") or {}).get(C, _ctag(C))


def _label_C(label: str) -> float:
    """C of a strength label: ``C1.3`` or ``1.3``."""
    m = re.search(r"[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?", label)
    if m is None:
        raise ValueError(f"strength label {label!r} names no C")
    return float(m.group(0))


# ------------------------------------------------------------------------------ the runs
class Runs:
    """The files of the study's runs: ``<folder>/<run>/<file>`` (a study's runs folder) or
    ``<folder>/<run>__<file>`` (flat: a results folder's copy)."""

    def __init__(self, folder, flat: bool):
        self.folder = Path(folder)
        self.flat = flat

    def file(self, name: str, fn: str) -> Path:
        return self.folder / (f"{name}__{fn}" if self.flat else f"{name}/{fn}")

    def names(self) -> list[str]:
        if self.flat:
            return sorted(p.name[: -len("__done.json")] for p in self.folder.glob("*__done.json"))
        return sorted(p.parent.name for p in self.folder.glob("*/done.json"))

    def copy_to(self, dest: Path, names) -> None:
        """Every run's CSVs and done.json into dest/<run>__<file> (a flat copy)."""
        if self.flat and self.folder.resolve() == dest.resolve():
            return
        dest.mkdir(parents=True, exist_ok=True)
        for n in names:
            files = ([p for p in self.folder.glob(f"{n}__*")] if self.flat else
                     [p for p in (self.folder / n).glob("*.csv")] + [self.folder / n / "done.json"])
            for f in files:
                if f.is_file():
                    shutil.copy2(f, dest / (f.name if self.flat else f"{n}__{f.name}"))


#: a precursor's numbers under the former engine's names (tables.md, tables.json)
_PRE_NAMES = {"X_c_end_over_hjet": "X_c_at_inject_over_hjet", "Y_c_end_over_hjet": "Y_c_at_inject_over_hjet",
              "gamma_end": "gamma_measured_at_inject", "r_core_end": "r_core_at_inject",
              "omega_peak_end": "omega_peak_at_inject", "l_vx_end": "l_vx_at_inject"}


def _load_run(runs: Runs, name: str):
    """A finished run's record (done.json; a study run's metrics flattened into it under the
    former engine's names) with its track (``_track``), or None."""
    f = runs.file(name, "done.json")
    if not f.is_file():
        return None
    res = json.loads(f.read_text())
    if isinstance(res.get("metrics"), dict):  # a study run: its metrics' values
        for v in res["metrics"].values():
            if isinstance(v, dict) and "last_row" in v:  # vortex_track
                res.update(v)
                res.update({new: v[old] for old, new in _PRE_NAMES.items() if old in v})
            elif isinstance(v, dict) and "settling" in v:  # tracked_settling
                res.update(v)
        if res.get("kind") == "precursor":
            res["t_inject"] = res["time"]
    tr = np.genfromtxt(runs.file(name, "track.csv"), delimiter=",", names=True)
    res["_track"] = {k: np.atleast_1d(tr[k]) for k in tr.dtype.names}
    res["_name"] = name
    return res


# ------------------------------------------------------------------------------ configuration
def config(results: Path) -> tuple[dict, Runs]:
    """What the analysis needs to know of the study (strengths, sizes, couplings, windows),
    from a study's summary.json or the former engine's, and where its runs' files are."""
    summ = json.loads((results / "summary.json").read_text())
    c = summ.get("config") or {}
    if "strengths" in c:  # the former engine's results folder
        keys = ("strengths", "diameters_um", "couplings", "n_bubbles", "x_settle", "x_window", "x_fig16",
                "x_inject", "windows_relative", "rrel_variant", "label", "mesh", "velocity_scale", "inject_offset")
        cfg = {k: c[k] for k in keys}
        cfg["scales"] = [C if cfg["velocity_scale"] == "C" else float(np.sqrt(C)) for C in cfg["strengths"]]
        return cfg, Runs(results / "runs", flat=True)
    ax = {a["name"]: a for a in c["sweep"]}
    st = next(a for a in c["sweep"] if "boundary.inlet.C" in a["keys"])
    bub = next(a for a in c["sweep"] if "bubbles.coupling" in a["keys"] and "bubbles.inject" in a["keys"])
    Cs = [_label_C(lab) for lab in st["labels"]]
    scales = [v if len(st["keys"]) == 1 else v[st["keys"].index("boundary.inlet.C")] for v in st["values"]]
    iC, iI = bub["keys"].index("bubbles.coupling"), bub["keys"].index("bubbles.inject")
    couplings = list(dict.fromkeys(v[iC] for v in bub["values"]))
    diam = sorted({int(round(t["diameter"] * 1e6)) for v in bub["values"] for t in v[iI]})
    n_b = bub["values"][0][iI][0]["count"]
    ms = {m["type"] + ":" + m.get("measured_on", "all"): m for m in c["metric"]}
    tr = ms.get("vortex_track:swept") or ms.get("vortex_track:all") or {}
    se = next((m for m in c["metric"] if m["type"] == "tracked_settling"), {})
    base = c.get("base") or {}
    cfg = {"strengths": Cs, "diameters_um": diam, "couplings": couplings, "n_bubbles": n_b,
           "x_settle": se.get("x_window"), "x_window": tr.get("decay_window"), "x_fig16": tr.get("snapshot_x"),
           "x_inject": tr.get("relative_to"), "windows_relative": tr.get("relative_to") is not None,
           "rrel_variant": "printed", "label": c["study"].get("label", ""),
           "mesh": (base.get("mesh") or {}).get("resolution", "(the case's)"),
           "velocity_scale": "sqrt" if all(abs(s * s - C) < 1e-9 for s, C in zip(scales, Cs)) else "C",
           "inject_offset": tr.get("release_offset"),
           "precursor_name": c["precursor"]["name"], "axes": list(ax),
           "tags": dict(zip(Cs, st["labels"])), "scales": [float(s) for s in scales],
           "jet_end": (ms.get("vortex_track:precursor") or tr).get("jet_end", T_JET),
           "field_file": (ms.get("vortex_track:precursor") or {}).get("field_file")}
    return cfg, Runs(c["runs"], flat=False)


def _pre_name(cfg, C) -> str:
    return f"{cfg.get('precursor_name', 'pre')}_{_tag(cfg, C)}"


def windows(cfg: dict, pre: dict | None) -> dict:
    """The X positions [h_jet] of one strength: as configured, or (windows_relative) shifted by
    where the precursor actually stopped (X_c at release - x_inject)."""
    w = {k: cfg[k] for k in ("x_settle", "x_window", "x_fig16")}
    if cfg.get("windows_relative") and pre is not None:
        sh = float(pre["X_c_at_inject_over_hjet"]) - float(cfg["x_inject"])
        w = {"x_settle": [v + sh for v in w["x_settle"]], "x_window": [v + sh for v in w["x_window"]],
             "x_fig16": w["x_fig16"] + sh}
    return w


# ------------------------------------------------------------------------------ Tables VI, VII
def _settling_from_csv(cfg, runs: Runs, rr, win) -> dict:
    """Table VI from a run's bubbles.csv and track.csv (ids in release order; every size is
    released at the same times, so id -> diameters[id % n_sizes])."""
    from ufvm.study.metrics_vortex_tube import settling

    f = runs.file(rr["_name"], "bubbles.csv")
    diam = list(rr["diameters_um"])
    tr = rr["_track"]
    if not f.is_file() or f.stat().st_size < 60:
        return {}
    b = np.atleast_1d(np.genfromtxt(f, delimiter=",", names=True))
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
    lo, hi = (v * H_JET for v in win["x_settle"])
    core = {"xc": tr["xc"][1:], "yc": tr["yc"][1:]}
    if cfg.get("core_time") == "bubbles":
        from ufvm.study.metrics_vortex_tube import bubble_time_core

        _, xb, yb = bubble_time_core(tr["t"], tr["xc"], tr["yc"], t_s, staggered=not rr["_name"].endswith("one-way"))
        # the window stays on the flow's X_c (the sample's), the centre moves to the bubbles' time
        return _settling_about(settling, (lo, hi), core, {"xc": xb, "yc": yb}, B, diam, d_of_id)
    return settling((lo, hi), core, B, diam, d_of_id)


def _settling_about(settling, win_m, core_window, core_centre, B, diam, d_of_id) -> dict:
    """Table VI with the samples chosen by core_window's X_c and the bubbles measured from
    core_centre (the same samples)."""
    m = (core_window["xc"] >= win_m[0]) & (core_window["xc"] <= win_m[1])
    Bm = B.copy()
    Bm[~m] = np.nan
    return settling((-np.inf, np.inf), core_centre, Bm, diam, d_of_id)


def analyse(cfg: dict, runs: Runs, out: Path) -> dict:
    """Tables VI-VII, W, E, R_rel and the figures from the finished runs."""
    from ufvm.data import load_paper_tables
    from ufvm.diagnostics.reaction import relative_reaction
    from ufvm.diagnostics.series import fit_line

    P = load_paper_tables()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs.copy_to(out / "runs", runs.names())
    summary: dict[str, Any] = {"precursors": {}, "cases": []}
    case_rows = []
    for C in cfg["strengths"]:
        pre = _load_run(runs, _pre_name(cfg, C))
        if pre is None:
            continue
        pre.setdefault("C", C)
        pre.setdefault("gamma0_paper", GAMMA_PAPER.get(round(C, 1)))
        summary["precursors"][_ctag(C)] = {k: v for k, v in pre.items() if not k.startswith("_")}
        one = _load_run(runs, f"{_tag(cfg, C)}_one-way")
        xw = tuple(v * H_JET for v in windows(cfg, pre)["x_window"])
        gp = GAMMA_PAPER.get(round(C, 1))
        for d in cfg["diameters_um"]:
            caseno = table_v_case(P, d, C)
            row = {"case": caseno, "C": C, "d_um": int(d), "gamma0_paper": gp,
                   "gamma0_eq26": pre["gamma0_eq26"], "gamma0_measured": pre.get("gamma_measured_at_inject"),
                   "param_gd3_8G2": 9.81 * (d * 1e-6) ** 3 / (8 * gp ** 2) if gp else None}
            rs = {"one-way": one, "two-way": _load_run(runs, f"{_tag(cfg, C)}_d{int(d)}_two-way"),
                  "volumetric": _load_run(runs, f"{_tag(cfg, C)}_d{int(d)}_volumetric")}
            for cp, rr in rs.items():
                if rr is None:
                    continue
                s = _settling_from_csv(cfg, runs, rr, windows(cfg, pre)).get(str(int(d)), {})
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
                    rr = rs[cp]
                    if rr is None:
                        continue
                    tv = rr["_track"]
                    tag = "" if cp == "volumetric" else "_twoway"
                    try:
                        row["W" + tag] = _w_of(cfg, to, tv, xw)
                    except ValueError as e:
                        row["W" + tag + "_error"] = str(e)
                    try:
                        e1 = _eps_of(cfg, to, xw)
                        e2 = _eps_of(cfg, tv, xw)
                        row["eps_oneway"] = e1
                        row["eps" + tag if tag else "eps_volumetric"] = e2
                        row["E" + tag] = (e2 - e1) / e1 * 100.0
                        R = cfg.get("lvx_disc", LVX_DISC)
                        if R != 1.0:  # E over the disc of LVX_DISC, where both runs recorded it
                            row["E" + tag + "_rc"] = row["E" + tag]
                            lo, lv = _lvx_disc(runs, one["_name"], R), _lvx_disc(runs, rr["_name"], R)
                            row["E" + tag + "_disc"] = 1.0 if lo is None or lv is None else R
                            if lo is not None and lv is not None:
                                d1, d2 = _eps_of(cfg, lo, xw), _eps_of(cfg, lv, xw)
                                row["eps_oneway_disc"] = d1
                                row[("eps" + tag if tag else "eps_volumetric") + "_disc"] = d2
                                row["E" + tag] = (d2 - d1) / d1 * 100.0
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
        if cfg.get("lvx_disc", LVX_DISC) != 1.0 and all(r.get("E_rc") is not None for r in ok):
            sl, ic, r2 = fit_line([r["R_rel"] for r in ok], [r["E_rc"] for r in ok])
            summary["fig21_fit_rc"] = {"slope": sl, "intercept": ic, "R2": r2, "n": len(ok)}
    pr = [r for r in case_rows if r.get("paper_R_rel") is not None]
    if len(pr) >= 2:
        sl, ic, r2 = fit_line([r["paper_R_rel"] for r in pr], [r["paper_E"] for r in pr])
        summary["fig21_fit_paper"] = {"slope": sl, "intercept": ic, "R2": r2, "n": len(pr)}
    _write_outputs(cfg, runs, out, summary)
    (out / "tables.json").write_text(json.dumps(summary, indent=1, sort_keys=True, default=_jsonable) + "\n")
    return summary


def _lvx_disc(runs: Runs, name: str, R: float) -> dict | None:
    """A run's L_vx over r < R r_c (its ``lvx_radii.csv``, column ``l_vx_<R>``) as a track
    (t, xc, l_vx), or None where the run has no such column."""
    f = runs.file(name, "lvx_radii.csv")
    if not f.is_file():
        return None
    with f.open() as fh:
        head = fh.readline().strip().split(",")
    if f"l_vx_{R:g}" not in head:
        return None
    a = np.atleast_2d(np.loadtxt(f, delimiter=",", skiprows=1))
    return {"t": a[:, head.index("t")], "xc": a[:, head.index("xc")], "l_vx": a[:, head.index(f"l_vx_{R:g}")]}


def _eps_of(cfg: dict, tr: dict, xw) -> float:
    """eps (eq. 31) of a track over the X window [m]: the least-squares line, or with
    --cell-model beside the cell-crossing oscillation."""
    from ufvm.diagnostics.series import decay_fit, decay_rate

    if not cfg.get("cell_model"):
        return decay_rate(tr["t"], tr["l_vx"], tr["xc"], xw)
    return decay_fit(tr["t"], tr["l_vx"], tr["xc"], xw, cell=cfg.get("cell_x", CELL_X),
                     harmonics=cfg.get("cell_harmonics", CELL_HARMONICS)).eps


def _clean_peak(cfg: dict, tr: dict, xw):
    """(X_c, omega_p) over the window widened by one cell each side, with --cell-model the
    cell-crossing oscillation removed (a quadratic in t beside the cell-phase series)."""
    from ufvm.diagnostics.series import remove_cell_oscillation

    h = cfg.get("cell_x", CELL_X)
    wide = (xw[0] - h, xw[1] + h)
    m, y = remove_cell_oscillation(tr["t"], np.abs(tr["omega_peak"]), tr["xc"], h,
                                   cfg.get("cell_harmonics", CELL_HARMONICS), x_window=wide)
    return tr["xc"][m], y


def _w_of(cfg: dict, to: dict, tv: dict, xw) -> float:
    """W (eq. 29) of a coupled run's track tv against the one-way track to."""
    from ufvm.diagnostics.series import peak_vorticity_increase

    if not cfg.get("cell_model"):
        return peak_vorticity_increase(to["xc"], to["omega_peak"], tv["xc"], tv["omega_peak"], x_window=xw)
    return peak_vorticity_increase(*_clean_peak(cfg, to, xw), *_clean_peak(cfg, tv, xw), x_window=xw)


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)


def _fmt(v, f="{:.3g}"):
    return "" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f.format(v)


def _write_outputs(cfg, runs: Runs, out: Path, summary: dict):
    rows = summary["cases"]
    lab = cfg["label"] or ""
    # Tables VI and VII, side by side with the paper
    h6 = ["case", "d_um", "C", "gamma0_paper", "rs_one-way", "theta_one-way", "rs_two-way", "theta_two-way",
          "rs_volumetric", "theta_volumetric", "paper_rs_oneway", "paper_theta_oneway", "paper_rs_volumetric",
          "paper_theta_volumetric", "param_gd3_8G2"]
    _write_csv(out / "table_VI.csv", h6, [[r.get(k) for k in h6] for r in rows])
    h7 = ["case", "d_um", "C", "W", "paper_W", "E", "paper_E", "W_twoway", "E_twoway", "eps_oneway",
          "eps_volumetric", "R_rel", "paper_R_rel"]
    disc = cfg.get("lvx_disc", LVX_DISC) != 1.0
    if disc:  # E over r < LVX_DISC r_c, and over r < r_c beside it
        h7 += ["E_disc", "E_rc", "eps_oneway_disc", "eps_volumetric_disc", "E_twoway_disc", "E_twoway_rc"]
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
    md += ["", "## Table VII: W and E [%] — ours | paper; R_rel (eq 47 " + cfg["rrel_variant"] + ")", ""]
    if not disc:
        md += ["| case | W | paper W | E | paper E | E two-way | R_rel | paper R_rel |", "|---|---|---|---|---|---|---|---|"]
    else:
        R = cfg.get("lvx_disc", LVX_DISC)
        md += [f"E with L_vx (eq. 30) over r < {R:g} r_c (the paper's \"core cv's\" have no radius: "
               "docs/decisions.md \"Vortex-tube study: the L_vx disc of E\"), E over r < r_c beside it.", ""]
        for k, what in (("E_disc", "E"), ("E_twoway_disc", "E two-way")):
            fell = [str(r["case"]) for r in rows if r.get(k) == 1.0]
            if fell:
                md += [f"{what} over r < r_c in {len(fell)} of {len(rows)} cases (their runs recorded no "
                       f"l_vx_{R:g} in lvx_radii.csv): case{'s' if len(fell) > 1 else ''} {', '.join(fell)}.", ""]
        md += ["| case | W | paper W | E | paper E | E, r < r_c | E two-way | R_rel | paper R_rel |",
               "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['case']} | {_fmt(r.get('W'), '{:.2f}')} | {_fmt(r.get('paper_W'), '{:.2f}')} | "
                  f"{_fmt(r.get('E'), '{:.2f}')} | {_fmt(r.get('paper_E'), '{:.2f}')} | "
                  + (f"{_fmt(r.get('E_rc'), '{:.2f}')} | " if disc else "")
                  + f"{_fmt(r.get('E_twoway'), '{:.2f}')} | {_fmt(r.get('R_rel'))} | {_fmt(r.get('paper_R_rel'))} |")
    if "fig21_fit" in summary:
        f = summary["fig21_fit"]
        md += ["", f"Fig 21 fit (ours): E = {f['slope']:.4g} R_rel + {f['intercept']:.4g}, R^2 = {f['R2']:.3f} "
                   f"(n = {f['n']})"]
    if "fig21_fit_rc" in summary:
        f = summary["fig21_fit_rc"]
        md += [f"Fig 21 fit (ours, E over r < r_c): E = {f['slope']:.4g} R_rel + {f['intercept']:.4g}, "
               f"R^2 = {f['R2']:.3f} (n = {f['n']})"]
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
        _plots(cfg, runs, out, summary)
    except Exception as e:  # noqa: BLE001 - figures are best effort, the tables are written
        summary["plot_error"] = f"{type(e).__name__}: {e}"
        print(f"analysis: the figures failed: {traceback.format_exc()}", file=sys.stderr)


def _plots(cfg, runs: Runs, out: Path, summary: dict):
    """The study's figures, one function each (figures are best effort: _write_outputs).
    Every figure carries the study (mesh, Gamma_0 reading) in a footnote; the paper's values
    are drawn beside ours wherever the paper gives them (black / grey, open markers)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for fig in (_fig08, _fig09, _fig10, _fig11, _fig12, _fig13, _fig14, _fig15, _fig16, _fig17, _fig18, _fig20,
                _fig21):
        fig(plt, cfg, runs, out, summary)


def _study_note(cfg) -> str:
    vs = {"sqrt": "inlet velocity x sqrt(C): Gamma_0 ~ C", "C": "inlet velocity x C: Gamma_0 ~ C^2"}
    return f"ours: {cfg['label']}; {vs.get(cfg.get('velocity_scale'), cfg.get('velocity_scale'))}"


def _save(fig, cfg, path: Path, dpi=110):
    fig.text(0.005, 0.004, _study_note(cfg), fontsize=6, color="0.35", ha="left", va="bottom")
    fig.savefig(path, dpi=dpi)
    import matplotlib.pyplot as plt

    plt.close(fig)


def _running_median(v: np.ndarray, n: int) -> np.ndarray:
    """Centred running median over n samples (shorter at the ends)."""
    v = np.asarray(v, float)
    h = max(n // 2, 0)
    return np.array([np.median(v[max(0, i - h):i + h + 1]) for i in range(v.size)])


def _running_mean(v: np.ndarray, n: int) -> np.ndarray:
    """Centred running mean over n samples (NaN where the window leaves the series)."""
    v = np.asarray(v, float)
    out = np.full(v.size, np.nan)
    if n < 1 or v.size < n:
        return out
    c = np.convolve(v, np.ones(n) / n, mode="valid")
    out[n // 2:n // 2 + c.size] = c
    return out


def _inlet_coefficients() -> list[float]:
    """Table IV's inlet polynomial (cases/vortex_tube/case.toml)."""
    import tomllib

    case = tomllib.loads(Path(__file__).with_name("case.toml").read_text())
    return list(case["boundary"]["inlet"]["coefficients"])


# ------------------------------------------------------------------------------ Fig 8
FIG8_FILE = "fig8_vorticity.npz"
FIG8_X_MAX = 0.65  # [m] Fig 8 shows the tube up to the release (X = 5 h_jet) and a little beyond


def fig8_snapshots(checkpoints, out: Path, mesh: str = "full-2d", source: str = "") -> Path:
    """Fig 8's data: omega_z (float16: a figure's precision) of the cells with X < FIG8_X_MAX at
    each checkpoint of a precursor, with the cell centres, t and the step, into
    out/fig8_vorticity.npz."""
    from ufvm.diagnostics.vortex import vorticity
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation
    from ufvm.study import sweep

    cfg = sweep.load_study(Path(__file__).with_name("study.toml"), [f'case.mesh.resolution="{mesh}"'])
    sim = Simulation(sweep.make_case(cfg, sweep.plan(cfg)[0]))  # the first precursor's case: its mesh
    keep = sim.mesh.cell_centroid[:, 0] < FIG8_X_MAX
    xy = sim.mesh.cell_centroid[keep, :2].astype(np.float32)
    oms, ts, steps = [], [], []
    source = source or "checkpoints " + ", ".join(Path(c).name for c in checkpoints)
    for ck in checkpoints:
        st, meta = checkpoint.read(checkpoint.resolve(Path(ck)))
        sim.set_state({k: st[k] for k in ("flow", "t", "step")})
        oms.append(vorticity(sim.solver)[keep, 2].astype(np.float16))
        ts.append(float(st["t"]))
        steps.append(int(meta.get("step", -1)))
    o = np.argsort(ts)
    f = Path(out) / FIG8_FILE
    np.savez_compressed(f, xy=xy, omega=np.array(oms)[o], t=np.array(ts)[o], step=np.array(steps)[o],
                        source=np.array(source))
    return f


def _fig08(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 8: omega_z during the roll-up and the travel (from fig8_vorticity.npz, if made)."""
    f = out / FIG8_FILE
    src = runs.file(_pre_name(cfg, cfg["strengths"][0]), cfg["field_file"]) if cfg.get("field_file") else None
    if src is not None and src.is_file():  # the precursor's field_x snapshots (vortex_track)
        d = np.load(src)
        keep = d["xy"][:, 0] < FIG8_X_MAX
        np.savez_compressed(f, xy=d["xy"][keep], omega=d["omega"][:, keep].astype(np.float16), t=d["t"],
                            step=d["step"], source=np.array(f"field_x snapshots of {src.parent.name}"))
    if not f.is_file():
        return
    d = np.load(f)
    xy, om, ts = d["xy"].astype(float), d["omega"].astype(float), d["t"]
    n = len(ts)
    H = 1.75 * n + 1.0
    fig, ax = plt.subplots(n, 1, figsize=(9.5, H), sharex=True, squeeze=False)
    fig.subplots_adjust(left=0.07, right=0.88, top=1 - 0.45 / H, bottom=0.62 / H, hspace=0.12)
    v = 10.0 * max(round(float(np.percentile(np.abs(om), 99.7)) / 10.0), 1)
    lev = np.linspace(-v, v, 42)  # an odd number of bands: the one about 0 is white
    for k in range(n):
        a = ax[k, 0]
        tc = a.tricontourf(xy[:, 0] / H_JET, xy[:, 1] / H_JET, np.clip(om[k], -v, v), lev, cmap="RdBu_r")
        a.set_aspect("equal")
        a.set_ylim(-1.5, 0)
        a.set_xlim(0, FIG8_X_MAX / H_JET)
        a.set_ylabel(r"$Y/h_{jet}$", fontsize=8)
        a.text(0.995, 0.06, f"t = {ts[k]:.2f} s", transform=a.transAxes, ha="right", fontsize=8)
        a.tick_params(labelsize=7)
    ax[-1, 0].set_xlabel(r"$X/h_{jet}$", fontsize=8)
    cax = fig.add_axes([0.9, 0.62 / H + 0.05, 0.012, 1 - (0.45 + 0.62) / H - 0.1])
    fig.colorbar(tc, cax=cax, label=r"$\omega_z$ [1/s] (clipped at $\pm$" + f"{v:.0f})",
                 ticks=np.linspace(-v, v, 5))
    ax[0, 0].set_title(f"Fig. 8: vorticity of the tube, C = {cfg['strengths'][0]} (the half domain below the "
                       "free-slip plane Y = 0; the paper shows both tubes)", fontsize=8.5)
    fig.text(0.005, 0.004, f"ours: {cfg['label']}; " + str(d["source"]) if "source" in d else _study_note(cfg),
             fontsize=6, color="0.35", ha="left", va="bottom")
    fig.savefig(out / "fig8.png", dpi=100)
    plt.close(fig)


# ------------------------------------------------------------------------------ Fig 9
def _fig09(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 9: the prescribed inlet velocity U_0(t) (Table IV polynomial x the study's factor)."""
    from ufvm.study.metrics_vortex_tube import gamma_eq26

    co = _inlet_coefficients()
    t = np.linspace(0.0, T_JET, 400)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for C, sc in zip(cfg["strengths"], cfg["scales"]):
        U = sc * np.polyval(co, t)
        ax.plot(t, U, label=rf"C = {C}: factor {sc:.3g}, $\Gamma_0$ (eq. 26) = {gamma_eq26(sc, co) * 1e4:.0f} "
                            r"cm$^2$/s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$U_0(t)$ [m/s]")
    ax.set_xlim(0, T_JET)
    ax.set_ylim(0, 1.6 * max(sc for sc in cfg["scales"]) * float(np.polyval(co, t).max()))
    ax.legend(fontsize=7, loc="upper left")
    ax.text(0.98, 0.81, "paper: 159 / 207 / 254 cm$^2$/s (eq. 26 as printed)\nS&K's measured pulse (dashed in the "
            "paper)\nis not given in numbers", transform=ax.transAxes, fontsize=6.5, color="0.3", ha="right",
            va="top")
    ax.set_title("Fig. 9: prescribed inlet velocity (Table IV)", fontsize=9)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "fig9.png")


# ------------------------------------------------------------------------------ Fig 10
def _fig10(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 10: the core trajectories of the precursors after the jet (and fig10_trajectory.csv
    with every sample, ``tracked`` = 0 for the jet-phase ones)."""
    je = float(cfg.get("jet_end", T_JET))
    fig, ax = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    traj = []
    for k, C in enumerate(cfg["strengths"]):
        p = _load_run(runs, _pre_name(cfg, C))
        if p is None:
            continue
        tr = p["_track"]
        # while the jet is on, eq. 28 sums over the whole domain: the shear layer, not a core yet
        # (the first samples lie anywhere, up to X = 9.5 h_jet); the tracked core starts after it
        ok = tr["t"] > je
        col = f"C{k}"
        X, Y, rc = tr["xc"][ok] / H_JET, tr["yc"][ok] / H_JET, tr["r_core"][ok] * 100
        uc = p.get("U_c_over_Umax")
        ax[0].plot(X, Y, color=col, lw=1.2, label=f"C = {C}" + (f": U_c = {100 * uc:.1f} % of U_max" if uc else ""))
        ax[1].plot(X, rc, color=col, lw=0.3, alpha=0.35)
        ax[1].plot(X, _running_median(rc, 101), color=col, lw=1.4, label=f"C = {C}")
        traj += [[C, t, x, y, g, r, int(t > je)] for t, x, y, g, r in
                 zip(tr["t"], tr["xc"], tr["yc"], tr["gamma"], tr["r_core"])]
    _write_csv(out / "fig10_trajectory.csv", ["C", "t", "xc", "yc", "gamma", "r_core", "tracked"], traj)
    ax[0].axhline(-0.27, color="k", ls=":", lw=1.0, label="paper: Y_c = -0.27 h_jet, U_c = 14 % of U_max")
    ax[0].axvline(2.0, color="0.5", ls="--", lw=0.7)
    ax[0].text(2.03, 0.93, "paper: Y oscillations settle after X = 2 h_jet", transform=ax[0].get_xaxis_transform(),
               fontsize=6.5, color="0.4", va="top")
    ax[0].set_ylabel(r"$Y_c/h_{jet}$")
    ax[0].legend(fontsize=6.5, loc="lower right")
    ax[1].axhline(RC_PAPER * 100, color="k", ls=":", lw=1.0, label="paper: r_c = 1.145 cm")
    ax[1].set_ylabel(r"$r_{core}$ [cm]")
    ax[1].set_xlabel(r"$X_c/h_{jet}$")
    ax[1].set_xlim(0, 5.05)
    ax[1].legend(fontsize=6.5, loc="lower right", ncol=2)
    ax[0].set_title(f"Fig. 10: vortex core trajectory (eq. 28 centroid), from the end of the jet (t > {je} s) to "
                    "the release", fontsize=8.5)
    ax[1].text(0.01, 0.95, "r_core: radius of max. azimuthal-mean u_theta; thin: every step, thick: running median "
               "of 101 steps", transform=ax[1].transAxes, fontsize=6.5, va="top", color="0.3")
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    _save(fig, cfg, out / "fig10_trajectory.png")


# ------------------------------------------------------------------------------ Figs 11-12
def _core_cells(runs: Runs, name: str, fn: str):
    f = runs.file(name, fn)
    if not f.is_file():
        return None
    a = np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)
    return a if a.shape[0] >= 3 else None


def _wnorm():
    """The colour scale of omega/omega_max: white at 0 (the liquid at rest), red the core."""
    from matplotlib.colors import TwoSlopeNorm

    return TwoSlopeNorm(vcenter=0.0, vmin=W_LEVELS[0], vmax=W_LEVELS[-1])


W_LEVELS = np.linspace(-0.225, 1.025, 26)  # bands of 0.05, the one about 0 white
W_TICKS = np.round(np.arange(-0.2, 1.01, 0.2), 1)
R_VIEW = 1.75  # [r_c] the half width of the core maps (inside the 2.5 r_c disc of the snapshots)


def _polar_maps(a: np.ndarray, r_max=RC_PAPER, n_theta=16, n_r=20, r_out=2.5 * RC_PAPER):
    """The core snapshot (dx, dy, omega_z) of a clockwise core mapped onto a cylindrical frame
    about the centroid: w = -omega_z / max(-omega_z); the azimuthal distribution (mean w of the
    cells with r < r_max in each of n_theta sectors) and the radial one (mean w over rings)."""
    from ufvm.diagnostics.vortex import azimuthal_distribution, radial_profile

    xyz = np.column_stack([a[:, 0], a[:, 1], np.zeros(a.shape[0])])
    w = -a[:, 2] / np.max(-a[:, 2])
    th, az = azimuthal_distribution(xyz, w, (0.0, 0.0), r_max, n_theta=n_theta)
    rr, rad = radial_profile(xyz, w, (0.0, 0.0), r_out, n_r=n_r)
    return w, np.asarray(th), np.asarray(az), np.asarray(rr), np.asarray(rad)


def _fig11(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 11: the core of the first strength mapped into the moving cylindrical frame, at X_c
    = 0.1 h_jet after the jet (formation) and at the release (X_c = 5 h_jet)."""
    p = _load_run(runs, _pre_name(cfg, cfg["strengths"][0]))
    if p is None:
        return
    tr = p["_track"]
    t_a = p.get("snapshot_t", p.get("fig11a_t"))  # the first sample after the jet with X_c >= snapshot_x
    x_a = float(np.interp(t_a, tr["t"], tr["xc"]) / H_JET) if t_a is not None else float("nan")
    x_d = float(tr["xc"][-1] / H_JET)
    snaps = [(fn, ttl) for fn, ttl in (("core_fig11ab.csv", f"formation: end of the jet, X_c = {x_a:.2f} h_jet"),
                                       ("core_fig11cd.csv", f"at the release, X_c = {x_d:.2f} h_jet"))
             if _core_cells(runs, p["_name"], fn) is not None]
    if not snaps:
        return
    fig, ax = plt.subplots(len(snaps), 2, figsize=(9.5, 3.9 * len(snaps)), squeeze=False)
    for k, (fn, ttl) in enumerate(snaps):
        a = _core_cells(runs, p["_name"], fn)
        w, th, az, rr, rad = _polar_maps(a)
        x, y = a[:, 0] / RC_PAPER, a[:, 1] / RC_PAPER
        tc = ax[k, 0].tricontourf(x, y, np.clip(w, W_LEVELS[0], W_LEVELS[-1]), W_LEVELS, cmap="RdBu_r", norm=_wnorm())
        fig.colorbar(tc, ax=ax[k, 0], label=r"$\omega/\omega_{max}$", shrink=0.85, ticks=W_TICKS)
        # the azimuthal distribution as a closed curve: radius r_c x (sector mean / mean over
        # the sectors); a circle of radius r_c for an axisymmetric core
        rho = az / np.nanmean(az)
        tt = np.r_[th, th[0] + 2 * np.pi]
        ax[k, 0].plot(np.r_[rho, rho[0]] * np.cos(tt), np.r_[rho, rho[0]] * np.sin(tt), "k-", lw=1.4,
                      label="azimuthal distribution (r < r_c)")
        ax[k, 0].plot(np.cos(tt), np.sin(tt), color="0.5", ls=":", lw=0.8, label="r = r_c")
        ax[k, 0].set_aspect("equal")
        ax[k, 0].set_xlim(-R_VIEW, R_VIEW)
        ax[k, 0].set_ylim(-R_VIEW, R_VIEW)
        ax[k, 0].set_xlabel(r"$(X - X_c)/r_c$")
        ax[k, 0].set_ylabel(r"$(Y - Y_c)/r_c$")
        ax[k, 0].legend(fontsize=6.5, loc="lower left")
        ax[k, 0].set_title(f"Fig. 11({'ac'[k]}): {ttl}", fontsize=9)
        r = np.hypot(a[:, 0], a[:, 1]) / RC_PAPER
        ax[k, 1].plot(r, w, ".", ms=1.5, color="0.7", label="cells")
        ax[k, 1].plot(rr / RC_PAPER, rad, "o-", ms=3, color="C0", label="azimuthal mean")
        q = np.linspace(0, 2.5, 100)
        ax[k, 1].plot(q, np.exp(-1.27 * q * q), "k--", lw=1, label=r"Gaussian, $r_c$ = 1.145 cm (eq. 18)")
        ax[k, 1].set_xlabel(r"$r/r_c$")
        ax[k, 1].set_ylabel(r"$\omega/\omega_{max}$")
        ax[k, 1].set_xlim(0, 2.5)
        lo = float(np.nanmin(rad))
        ax[k, 1].set_ylim(min(-0.1, lo - 0.05), 1.05)
        if np.min(w) < lo - 0.2:
            ax[k, 1].text(0.98, 0.55, f"cells down to {np.min(w):.2f} beyond the axis: the inlet wall's layer\n"
                          "(opposite sign) inside the 2.5 r_c disc", transform=ax[k, 1].transAxes, ha="right",
                          fontsize=6.5, color="0.3")
        ax[k, 1].legend(fontsize=6.5)
        ax[k, 1].set_title(f"Fig. 11({'bd'[k]}): radial distribution, {ttl.split(',')[0]}", fontsize=9)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    _save(fig, cfg, out / "fig11.png")


def _fig12(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 12: the travelling tube at the release against the stationary Gaussian vortex (eq.
    18 with the paper's r_c = 1.145 cm, and fitted to our profile): contours and radial
    distribution."""
    from ufvm.diagnostics.vortex import fit_gaussian_profile

    p = _load_run(runs, _pre_name(cfg, cfg["strengths"][0]))
    a = None if p is None else _core_cells(runs, p["_name"], "core_fig11cd.csv")
    if a is None:
        return
    w, th, az, rr, rad = _polar_maps(a)
    x, y = a[:, 0] / RC_PAPER, a[:, 1] / RC_PAPER
    r = np.hypot(x, y)
    _, rc_fit, res = fit_gaussian_profile(rr, rad)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    lev = np.linspace(0.1, 0.9, 9)
    tc = ax[0].tricontourf(x, y, np.clip(w, W_LEVELS[0], W_LEVELS[-1]), W_LEVELS, cmap="RdBu_r", norm=_wnorm())
    ax[0].tricontour(x, y, w, lev, colors="k", linewidths=0.8)
    tt = np.linspace(0, 2 * np.pi, 200)
    for lv in lev:  # the Gaussian's contour w = lv is the circle r/r_c = sqrt(-ln(lv) / eta_1)
        q = np.sqrt(-np.log(lv) / 1.27)
        ax[0].plot(q * np.cos(tt), q * np.sin(tt), color="C0", ls="--", lw=0.9)
    fig.colorbar(tc, ax=ax[0], label=r"$\omega/\omega_{max}$", shrink=0.85, ticks=W_TICKS)
    ax[0].set_aspect("equal")
    ax[0].set_xlim(-R_VIEW, R_VIEW)
    ax[0].set_ylim(-R_VIEW, R_VIEW)
    ax[0].set_xlabel(r"$(X - X_c)/r_c$")
    ax[0].set_ylabel(r"$(Y - Y_c)/r_c$")
    ax[0].set_title("Fig. 12(a): contours 0.1-0.9 of the travelling tube at the release (black)\nand of the "
                    "stationary Gaussian vortex, r_c = 1.145 cm (blue dashed)", fontsize=8.5)
    ax[1].plot(r, w, ".", ms=1.5, color="0.75", label="travelling tube, cells")
    ax[1].plot(rr / RC_PAPER, rad, "o-", ms=3, label="travelling tube, azimuthal mean")
    q = np.linspace(0, 2.5, 100)
    ax[1].plot(q, np.exp(-1.27 * q * q), "k--", lw=1.2, label="stationary Gaussian, r_c = 1.145 cm (paper)")
    ax[1].plot(q, np.exp(-1.27 * (q * RC_PAPER / rc_fit) ** 2), "C3:", lw=1.2,
               label=f"Gaussian fitted to ours, r_c = {rc_fit * 100:.3f} cm (rms {100 * res:.1f} %)")
    ax[1].set_xlim(0, 2.5)
    ax[1].set_xlabel(r"$r/r_c$")
    ax[1].set_ylabel(r"$\omega/\omega_{max}$")
    ax[1].legend(fontsize=6.5)
    ax[1].set_title("Fig. 12(b): radial distribution of vorticity", fontsize=9)
    summary["fig12_gaussian_fit"] = {"r_c_fit": rc_fit, "rms_relative": res}
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "fig12.png")


# ------------------------------------------------------------------------------ Figs 13-14
def _bubble_paths(runs: Runs, name: str):
    """A bubble run's bubbles.csv as {bubble id: rows (t, x, y, status, xc, yc)}."""
    f = runs.file(name, "bubbles.csv")
    if not f.is_file() or f.stat().st_size < 60:
        return {}
    b = np.atleast_1d(np.genfromtxt(f, delimiter=",", names=True))
    return {int(i): np.column_stack([b["t"], b["x"], b["y"], b["status"], b["xc"], b["yc"]])[b["bubble"] == i]
            for i in np.unique(b["bubble"])}


def _case_no(summary, C, d):
    return next((r["case"] for r in summary["cases"] if r["C"] == C and r["d_um"] == d), None)


def _fig13(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 13: the release points and trajectories of the 8 bubbles of the largest size in the
    weakest vortex (case 10), volumetric, (a) in the fixed frame, (b) in the frame moving with
    the core; (c) their distance from the core against X_c, with the Table VI window."""
    C0, dmax = cfg["strengths"][0], int(max(cfg["diameters_um"]))
    name = f"{_tag(cfg, C0)}_d{dmax}_volumetric"
    paths = _bubble_paths(runs, name)
    if not paths:
        return
    row = next((r for r in summary["cases"] if r["C"] == C0 and r["d_um"] == dmax), {})
    fig = plt.figure(figsize=(10, 7.2))
    gs = fig.add_gridspec(2, 2, height_ratios=[1, 1.6])
    ax = [fig.add_subplot(gs[0, :]), fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])]
    cmap = plt.get_cmap("viridis")
    for j, (i, a) in enumerate(sorted(paths.items())):
        c = cmap(j / max(len(paths) - 1, 1))
        ax[0].plot(a[:, 1] / H_JET, a[:, 2] / H_JET, "-", color=c, lw=0.8)
        ax[0].plot(a[0, 1] / H_JET, a[0, 2] / H_JET, "o", color=c, ms=4)
        ax[1].plot((a[:, 1] - a[:, 4]) / RC_PAPER, (a[:, 2] - a[:, 5]) / RC_PAPER, "-", color=c, lw=0.7)
        ax[1].plot((a[0, 1] - a[0, 4]) / RC_PAPER, (a[0, 2] - a[0, 5]) / RC_PAPER, "o", color=c, ms=4)
        ax[2].plot(a[:, 4] / H_JET, np.hypot(a[:, 1] - a[:, 4], a[:, 2] - a[:, 5]) / RC_PAPER, "-", color=c, lw=0.6)
    core = max(paths.values(), key=len)
    ax[0].plot(core[:, 4] / H_JET, core[:, 5] / H_JET, "k--", lw=1, label="core centre (eq. 28)")
    ax[0].set_aspect("equal")
    ax[0].set_xlabel(r"$X/h_{jet}$")
    ax[0].set_ylabel(r"$Y/h_{jet}$")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[0].set_title(f"Fig. 13(a): case {row.get('case', '')}, {dmax} um, volumetric: the 8 bubbles in the fixed "
                    "frame (o: release points, 10 ms apart)", fontsize=8.5)
    tt = np.linspace(0, 2 * np.pi, 100)
    ax[1].plot(np.cos(tt), np.sin(tt), color="0.6", ls=":", lw=0.8, label="r = r_c")
    for a_, key, mk, kw, lb in ((ax[1], "rs_volumetric", "*", {"color": "r", "ms": 11}, "settling point (ours)"),
                                (ax[1], "paper_rs_volumetric", "x", {"color": "k", "ms": 9, "mew": 2},
                                 "settling point (paper, Table VI)")):
        if row.get(key) is not None:
            th = row["theta_volumetric" if "paper" not in key else "paper_theta_volumetric"]
            a_.plot(row[key] * np.cos(th), row[key] * np.sin(th), mk, label=lb, ls="none", **kw)
    ax[1].set_aspect("equal")
    ax[1].set_xlim(-1.6, 1.6)
    ax[1].set_ylim(-1.6, 1.6)
    ax[1].set_xlabel(r"$(X - X_c)/r_c$")
    ax[1].set_ylabel(r"$(Y - Y_c)/r_c$")
    ax[1].legend(fontsize=6.5, loc="upper left")
    ax[1].set_title("Fig. 13(b): in the frame moving with the core", fontsize=8.5)
    xs = cfg["x_settle"]
    ax[2].axvspan(xs[0], xs[1], color="0.92", zorder=0, label=f"Table VI window, X_c = {xs[0]}-{xs[1]} h_jet")
    if row.get("rs_volumetric") is not None:
        ax[2].axhline(row["rs_volumetric"], color="r", lw=1.2, label=f"r_s (ours) = {row['rs_volumetric']:.3f}")
    if row.get("paper_rs_volumetric") is not None:
        ax[2].axhline(row["paper_rs_volumetric"], color="k", ls=":", lw=1.2,
                      label=f"r_s (paper) = {row['paper_rs_volumetric']:.2f}")
    ax[2].set_xlabel(r"$X_c/h_{jet}$")
    ax[2].set_ylabel(r"$r/r_c$ (bubble to core)")
    ax[2].set_ylim(0, 1.6)
    ax[2].legend(fontsize=6.5, loc="upper right")
    ax[2].set_title("(c) the bubbles' distance from the core", fontsize=8.5)
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    _save(fig, cfg, out / "fig13.png")


def _fig14(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 14: one entrainment trajectory (bubble 0, the first released) per size in the weakest
    vortex, volumetric, in the frame moving with the core, with the settling points."""
    C0 = cfg["strengths"][0]
    marks = {500: "s", 700: "D", 900: "^", 1100: "o"}
    fig, ax = plt.subplots(figsize=(5.6, 5.4))
    any_ = False
    for k, d in enumerate(cfg["diameters_um"]):
        paths = _bubble_paths(runs, f"{_tag(cfg, C0)}_d{int(d)}_volumetric")
        if not paths:
            continue
        any_ = True
        a = paths[min(paths)]
        rx, ry = (a[:, 1] - a[:, 4]) / RC_PAPER, (a[:, 2] - a[:, 5]) / RC_PAPER
        cno = _case_no(summary, C0, int(d))
        ax.plot(rx, ry, "-", color=f"C{k}", lw=0.8)
        ax.plot(rx[0], ry[0], marks.get(int(d), "o"), color=f"C{k}", mfc="none", ms=6)
        row = next((r for r in summary["cases"] if r["C"] == C0 and r["d_um"] == int(d)), {})
        if row.get("rs_volumetric") is not None:
            ax.plot(row["rs_volumetric"] * np.cos(row["theta_volumetric"]),
                    row["rs_volumetric"] * np.sin(row["theta_volumetric"]), marks.get(int(d), "o"), color=f"C{k}",
                    ms=7, label=f"{int(d)} um (case {cno}): ours r_s/r_c = {row['rs_volumetric']:.2f}")
        if row.get("paper_rs_volumetric") is not None:
            ax.plot(row["paper_rs_volumetric"] * np.cos(row["paper_theta_volumetric"]),
                    row["paper_rs_volumetric"] * np.sin(row["paper_theta_volumetric"]), marks.get(int(d), "o"),
                    color="k", mfc="none", ms=7, label=f"   paper {row['paper_rs_volumetric']:.2f}")
    if not any_:
        plt.close(fig)
        return
    tt = np.linspace(0, 2 * np.pi, 100)
    ax.plot(np.cos(tt), np.sin(tt), color="0.6", ls=":", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlim(-1.8, 1.8)
    ax.set_ylim(-1.8, 1.8)
    ax.set_xlabel(r"$(X - X_c)/r_c$")
    ax.set_ylabel(r"$(Y - Y_c)/r_c$")
    ax.legend(fontsize=6.5, loc="lower left")
    ax.set_title(f"Fig. 14: entrainment of one bubble per size, C = {C0}, volumetric\n(open: release point; filled: "
                 "settling point; black: paper's Table VI)", fontsize=8.5)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "fig14.png")


# ------------------------------------------------------------------------------ Fig 15
def _fig15(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 15: r_s / r_c against g d^3 / 8 Gamma_0^2 (Gamma_0 of Table V), ours and the paper's."""
    rows = summary["cases"]
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    x = np.array([r["param_gd3_8G2"] or np.nan for r in rows], float) * 1e6
    for key, mk, kw, lb in (
            ("rs_one-way", "o", {"color": "C2"}, "one-way (ours)"),
            ("rs_two-way", "s", {"color": "C0"}, "two-way (ours)"),
            ("rs_volumetric", "^", {"color": "C3"}, "volumetric (ours)"),
            ("paper_rs_oneway", "s", {"color": "k", "mfc": "none"}, "paper: one- & two-way"),
            ("paper_rs_volumetric", "^", {"color": "k", "mfc": "none"}, "paper: volumetric")):
        y = np.array([r.get(key) if r.get(key) is not None else np.nan for r in rows], float)
        ax.plot(x, y, mk, ms=6 if "paper" in key else 5, ls="none", label=lb, **kw)
    ax.set_xlabel(r"$g d_b^3 / 8 \Gamma_0^2$ ($\times 10^{6}$; $\Gamma_0$ of Table V)")
    ax.set_ylabel(r"$r_s / r_c$")
    ax.legend(fontsize=7)
    ax.text(0.99, 0.02, "S&K's experimental points: not given in numbers in the paper", transform=ax.transAxes,
            ha="right", fontsize=6.5, color="0.3")
    ax.set_title("Fig. 15: settling radius (Table VI)", fontsize=9)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "fig15.png")


# ------------------------------------------------------------------------------ Figs 16-17
def _fig16_names(cfg):
    C0 = cfg["strengths"][0]
    return [("no bubbles (one-way)", f"{_tag(cfg, C0)}_one-way", None)] + \
        [(f"{int(d)} um, volumetric", f"{_tag(cfg, C0)}_d{int(d)}_volumetric", int(d)) for d in cfg["diameters_um"]]


def _fig16(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 16: omega_z of the weakest vortex's core at x_fig16 (8 cm after the release), without
    bubbles and with each size (volumetric), the settling point of each."""
    C0 = cfg["strengths"][0]
    names = [(t, n, d) for t, n, d in _fig16_names(cfg) if _core_cells(runs, n, "core_fig16.csv") is not None]
    if not names:
        return
    cells = {n: _core_cells(runs, n, "core_fig16.csv") for _, n, _ in names}
    v = max(float(np.max(-a[:, 2])) for a in cells.values())
    lev = np.linspace(0, v, 21)
    fig, ax = plt.subplots(1, len(names), figsize=(2.9 * len(names) + 0.8, 3.6), squeeze=False)
    for k, (ttl, nm, d) in enumerate(names):
        a = cells[nm]
        tc = ax[0, k].tricontourf(a[:, 0] / RC_PAPER, a[:, 1] / RC_PAPER, np.clip(-a[:, 2], 0, v), lev,
                                  cmap="viridis")
        row = next((r for r in summary["cases"] if r["C"] == C0 and r["d_um"] == d), {}) if d else {}
        if row.get("rs_volumetric") is not None:
            ax[0, k].plot(row["rs_volumetric"] * np.cos(row["theta_volumetric"]),
                          row["rs_volumetric"] * np.sin(row["theta_volumetric"]), "wo", ms=5, mec="k")
        if row.get("paper_rs_volumetric") is not None:
            ax[0, k].plot(row["paper_rs_volumetric"] * np.cos(row["paper_theta_volumetric"]),
                          row["paper_rs_volumetric"] * np.sin(row["paper_theta_volumetric"]), "rx", ms=6, mew=1.5)
        ax[0, k].set_aspect("equal")
        ax[0, k].set_xlim(-R_VIEW, R_VIEW)
        ax[0, k].set_ylim(-R_VIEW, R_VIEW)
        ax[0, k].set_xlabel(r"$(X - X_c)/r_c$", fontsize=8)
        ax[0, k].tick_params(labelsize=7)
        ax[0, k].set_title(f"({'abcdefgh'[k]}) {ttl}" + (f", case {row.get('case')}" if row.get("case") else ""),
                           fontsize=8)
    ax[0, 0].set_ylabel(r"$(Y - Y_c)/r_c$", fontsize=8)
    fig.subplots_adjust(left=0.06, right=0.9, bottom=0.17, top=0.8, wspace=0.3)
    cax = fig.add_axes([0.915, 0.2, 0.012, 0.57])
    fig.colorbar(tc, cax=cax, label=r"$-\omega_z$ [1/s]", ticks=np.linspace(0, 10 * int(v // 10), int(v // 10) + 1))
    fig.suptitle(f"Fig. 16: core vorticity, C = {C0}, X_c = {cfg['x_fig16']} h_jet (8 cm after the release); "
                 "o: our settling point, x: the paper's (Table VI); motion left to right", fontsize=8.5)
    _save(fig, cfg, out / "fig16.png", dpi=100)


def _radial(a: np.ndarray, n: int = 20, r_max: float = 2.5):
    """Azimuthal mean of -omega_z in n rings out to r_max r_c: (ring centres [r_c], means)."""
    r = np.hypot(a[:, 0], a[:, 1]) / RC_PAPER
    bins = np.linspace(0, r_max, n + 1)
    ib = np.digitize(r, bins) - 1
    prof = np.array([(-a[ib == i, 2]).mean() if np.any(ib == i) else np.nan for i in range(n)])
    return 0.5 * (bins[1:] + bins[:-1]), prof


def _fig17(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 17: the azimuthal-mean radial vorticity of the Fig-16 cores: volumetric (solid) over
    the one-way run (dashed), our settling radius (red) and the paper's (red dotted); and
    fig17_radial.csv."""
    C0 = cfg["strengths"][0]
    names = [(t, n, d) for t, n, d in _fig16_names(cfg) if _core_cells(runs, n, "core_fig16.csv") is not None]
    if not names:
        return
    one = next((_core_cells(runs, n, "core_fig16.csv") for _, n, d in names if d is None), None)
    ro, po = _radial(one) if one is not None else (None, None)
    fig, ax = plt.subplots(1, len(names), figsize=(2.9 * len(names), 3.3), squeeze=False, sharey=True)
    f17 = []
    for k, (ttl, nm, d) in enumerate(names):
        rm, prof = _radial(_core_cells(runs, nm, "core_fig16.csv"))
        f17 += [[nm, float(q), float(v)] for q, v in zip(rm, prof)]
        ax[0, k].plot(rm, prof, "-", color="C0", lw=1.5, label="volumetric" if d else "one-way")
        if po is not None and d:
            ax[0, k].plot(ro, po, "--", color="k", lw=1, label="one-way")
        row = next((r for r in summary["cases"] if r["C"] == C0 and r["d_um"] == d), {}) if d else {}
        if row.get("rs_volumetric") is not None:
            ax[0, k].axvline(row["rs_volumetric"], color="r", lw=1.2, label="r_s (ours)")
        if row.get("paper_rs_volumetric") is not None:
            ax[0, k].axvline(row["paper_rs_volumetric"], color="r", ls=":", lw=1.2, label="r_s (paper)")
        ax[0, k].set_xlim(0, 2.5)
        ax[0, k].set_xlabel(r"$r/r_c$", fontsize=8)
        ax[0, k].tick_params(labelsize=7)
        ax[0, k].set_title(f"({'abcdefgh'[k]}) {ttl}" + (f", case {row.get('case')}" if row.get("case") else ""),
                           fontsize=8)
        ax[0, k].legend(fontsize=6, loc="upper right")
    ax[0, 0].set_ylabel(r"$-\omega_z$, azimuthal mean [1/s]", fontsize=8)
    fig.suptitle(f"Fig. 17: radial vorticity of the cores of Fig. 16 (rings of 0.125 r_c), C = {C0}", fontsize=8.5)
    fig.tight_layout(rect=(0, 0.03, 1, 0.94))
    _save(fig, cfg, out / "fig17.png", dpi=100)
    _write_csv(out / "fig17_radial.csv", ["run", "r_over_rc", "minus_omega_z"], f17)


# ------------------------------------------------------------------------------ Fig 18
def _fig18(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 18: L_vx(t), one-way vs volumetric, largest bubbles, weakest vortex, with the fits of
    eq. 31 over the W/E window (and fig18.csv).  L_vx oscillates step to step as the core moves
    across the cells (its r_c disc of eq. 30 gains and loses whole cells): a running mean over one
    cell-crossing time is drawn over the raw series; the fit uses the raw samples."""
    from ufvm.diagnostics.series import fit_line

    C0 = cfg["strengths"][0]
    dmax = int(max(cfg["diameters_um"]))
    o1 = _load_run(runs, f"{_tag(cfg, C0)}_one-way")
    v1 = _load_run(runs, f"{_tag(cfg, C0)}_d{dmax}_volumetric")
    row = next((r for r in summary["cases"] if r["C"] == C0 and r["d_um"] == dmax), {})
    R = row.get("E_disc", 1.0) or 1.0  # the disc of the row's E (LVX_DISC where both runs recorded it)
    f18 = []
    fig, ax = plt.subplots(figsize=(6, 4.3))
    for rr, lb, col in ((o1, "one-way (passive bubbles)", "C0"), (v1, f"volumetric {dmax} um", "C3")):
        if rr is None:
            continue
        tr = rr["_track"] if R == 1.0 else _lvx_disc(runs, rr["_name"], R)
        f18 += [[lb.split(" (")[0] if rr is o1 else lb, t, x, l] for t, x, l in zip(tr["t"], tr["xc"], tr["l_vx"])]
        ax.plot(tr["t"], tr["l_vx"] * 1e6, color=col, lw=0.3, alpha=0.35)
        dt = np.median(np.diff(tr["t"])) if tr["t"].size > 1 else 1.0
        uc = (tr["xc"][-1] - tr["xc"][0]) / max(tr["t"][-1] - tr["t"][0], 1e-12)
        n = max(int(round(1.25e-3 / max(uc, 1e-9) / dt)), 1)  # one cell (1.25 mm) crossing, in samples
        m = (tr["xc"] >= cfg["x_window"][0] * H_JET) & (tr["xc"] <= cfg["x_window"][1] * H_JET)
        if m.sum() >= 2:
            s, i, _ = fit_line(tr["t"][m], tr["l_vx"][m])
            ax.plot(tr["t"][m], (s * tr["t"][m] + i) * 1e6, "k--", lw=0.9)
            sym = r"$\epsilon$" if rr is o1 else r"$\hat{\epsilon}$"
            lb += f": {sym} = {s:.3g} kg m$^2$/s$^2$ (eq. 31)"
        ax.plot(tr["t"], _running_mean(tr["l_vx"], n) * 1e6, color=col, lw=1.4, label=lb)
    if not f18:
        plt.close(fig)
        return
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$L_{vx}$ [$10^{-6}$ kg m$^2$/s]" + ("" if R == 1.0 else f" over r < {R:g} r$_c$"))
    ax.legend(fontsize=7, loc="lower left")
    if row.get("E") is not None:
        ax.text(0.99, 0.97, f"case {row.get('case')}: E = {row['E']:.0f} % (paper {row.get('paper_E')} %)"
                + ("" if R == 1.0 else f"\nover r < r$_c$: E = {row['E_rc']:.0f} %"),
                transform=ax.transAxes, ha="right", va="top", fontsize=7.5)
    ax.set_title(f"Fig. 18: angular momentum of the core, C = {C0}; fits over X_c = {cfg['x_window'][0]}-"
                 f"{cfg['x_window'][1]} h_jet\n(thin: every step; thick: running mean over one cell crossing)",
                 fontsize=8.5)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "fig18.png")
    _write_csv(out / "fig18.csv", ["run", "t", "xc", "l_vx"], f18)


# ------------------------------------------------------------------------------ Fig 20
def _fig20(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 20: the local vortex force of eq. 47 (delta -> 0) against r_s in the Gaussian vortex
    of each Gamma_0, with the volumetric settling radii of the cases (ours and the paper's)."""
    from ufvm.diagnostics.reaction import vortex_force_local

    var = cfg["rrel_variant"]
    r = np.linspace(0.005, 1.5, 300)
    fig, ax = plt.subplots(figsize=(5.8, 4.2))
    styles = ("-", "--", "-.")
    rows = summary["cases"]
    for k, g in enumerate((0.0159, 0.0206, 0.0254)):  # the caption's Gamma_0 (Fig 20)
        F = vortex_force_local(r * RC_PAPER, g, variant=var)
        ax.plot(r, F * 1e3, styles[k], color="k", lw=1.1, label=rf"$\Gamma_0$ = {g} m$^2$/s")
        for rr in rows:
            gp = rr.get("gamma0_paper")
            if gp is None or abs(gp - g) > 6e-4:
                continue
            for key, mk, mfc in (("rs_volumetric", "o", None), ("paper_rs_volumetric", "^", "none")):
                if rr.get(key) is not None:
                    ax.plot(rr[key], vortex_force_local(rr[key] * RC_PAPER, g, variant=var) * 1e3, mk,
                            color=f"C{k}", mfc=mfc, ms=5)
    ax.plot([], [], "o", color="0.4", label="settling radii, volumetric (ours)")
    ax.plot([], [], "^", color="0.4", mfc="none", label="settling radii, volumetric (paper)")
    ax.set_xlabel(r"$r/r_c$")
    ax.set_ylabel(r"$F_{vx}^{local}$ [mN]")
    ax.set_xlim(0, 1.5)
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=7)
    ax.set_title(f"Fig. 20: local vortex force, eq. 47 ({var}), band width delta -> 0, dz = 5 mm", fontsize=8.5)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "fig20.png")


# ------------------------------------------------------------------------------ Fig 21
def _fig21(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 21: E against R_rel with the fits, ours and the paper's."""
    rows = summary["cases"]
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    xr = np.array([r.get("R_rel") if r.get("R_rel") is not None else np.nan for r in rows], float)
    ye = np.array([r.get("E") if r.get("E") is not None else np.nan for r in rows], float)
    R = cfg.get("lvx_disc", LVX_DISC)
    ax.plot(xr, ye, "o", color="C3", label="ours (volumetric)" + (f", L_vx over r < {R:g} r_c" if R != 1.0 else ""))
    if "fig21_fit" in summary:
        f = summary["fig21_fit"]
        q = np.linspace(np.nanmin(xr), np.nanmax(xr), 10)
        ax.plot(q, f["slope"] * q + f["intercept"], "-", color="C3",
                label=f"ours: E = {f['slope']:.1f} R_rel {f['intercept']:+.1f}, R^2 = {f['R2']:.3f}")
    xp = np.array([r.get("paper_R_rel") if r.get("paper_R_rel") is not None else np.nan for r in rows], float)
    yp = np.array([r.get("paper_E") if r.get("paper_E") is not None else np.nan for r in rows], float)
    ax.plot(xp, yp, "k^", mfc="none", label="paper (Tables VI-VII)")
    if "fig21_fit_rc" in summary:  # E over r < r_c (eq. 30 literally), beside the chosen disc's
        yr = np.array([r.get("E_rc") if r.get("E_rc") is not None else np.nan for r in rows], float)
        ax.plot(xr, yr, "o", color="0.6", mfc="none", ms=4, label="ours, L_vx over r < r_c")
        f = summary["fig21_fit_rc"]
        q = np.linspace(np.nanmin(xr), np.nanmax(xr), 10)
        ax.plot(q, f["slope"] * q + f["intercept"], "--", color="0.6", lw=1,
                label=f"r < r_c: E = {f['slope']:.1f} R_rel {f['intercept']:+.1f}, R^2 = {f['R2']:.3f}")
    if "fig21_fit_paper" in summary:
        f = summary["fig21_fit_paper"]
        q = np.linspace(np.nanmin(xp), np.nanmax(xp), 10)
        ax.plot(q, f["slope"] * q + f["intercept"], "k:",
                label=f"paper: E = {f['slope']:.1f} R_rel {f['intercept']:+.1f}, R^2 = {f['R2']:.3f}")
    ax.set_xlabel(f"$R_{{rel}}$ (eq. 47 {cfg['rrel_variant']}, at each case's settling point)")
    ax.set_ylabel("E [%]")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 21: E against R_rel, the 12 cases with volumetric coupling", fontsize=9)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "fig21.png")


# ------------------------------------------------------------------------------ --lvx-report
def _shift_spread(fn, xw, h, n=16):
    """fn(window) over the window's start moved by k/n of a cell (k = 0..n-1) and its end by 0
    or half a cell: (value at the window itself, std, peak-to-peak) - how much an estimate
    depends on where the window cuts the cell crossings."""
    v = np.array([fn((xw[0] + k * h / n, xw[1] + k * h / n + e)) for k in range(n) for e in (0.0, 0.5 * h)])
    return float(fn(xw)), float(v.std()), float(np.ptp(v))


def lvx_report(cfg: dict, runs: Runs, out: Path) -> Path:
    """The L_vx estimators side by side on the study's tracks (``--lvx-report``): per run the
    cell-crossing oscillation of L_vx about the eq-31 line and about the cell-phase model, eps
    with its errors (Newey-West; textbook; spread over window shifts); per case E and W both
    ways; Table VI's r_s / theta_s about the core at the flow's and at the bubbles' time level.
    Writes lvx.csv, settling_time_level.csv, lvx.json, lvx.png into out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ufvm.diagnostics.series import cell_phase, decay_fit, remove_cell_oscillation

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    h = float(cfg.get("cell_x", CELL_X))
    K = int(cfg.get("cell_harmonics", CELL_HARMONICS))
    cm = dict(cfg, cell_model=True, cell_x=h, cell_harmonics=K)
    lin = dict(cfg, cell_model=False)
    P = __import__("ufvm.data", fromlist=["load_paper_tables"]).load_paper_tables()
    runs_rep, cases, settle = {}, [], []

    def fit(tr, xw, k):
        return decay_fit(tr["t"], tr["l_vx"], tr["xc"], xw, cell=h if k else None, harmonics=k or 1,
                         lag=_lag(tr, xw))

    def _lag(tr, xw):
        m = (tr["xc"] >= xw[0]) & (tr["xc"] <= xw[1])
        return int(np.ceil(2.0 * m.sum() * h / max(np.ptp(tr["xc"][m]), 1e-300)))

    for C in cfg["strengths"]:
        pre = _load_run(runs, _pre_name(cfg, C))
        if pre is None:
            continue
        win = windows(cfg, pre)
        xw = tuple(v * H_JET for v in win["x_window"])
        one = _load_run(runs, f"{_tag(cfg, C)}_one-way")
        rr_all = {"one-way": one}
        for d in cfg["diameters_um"]:
            for cp in ("two-way", "volumetric"):
                rr_all[f"d{int(d)}_{cp}"] = _load_run(runs, f"{_tag(cfg, C)}_d{int(d)}_{cp}")
        for key, rr in rr_all.items():
            if rr is None:
                continue
            tr = rr["_track"]
            f0, f1 = fit(tr, xw, 0), fit(tr, xw, K)
            s0 = _shift_spread(lambda w: fit(tr, w, 0).eps, xw, h)
            s1 = _shift_spread(lambda w: fit(tr, w, K).eps, xw, h)
            runs_rep[rr["_name"]] = {
                "eps_linear": f0.eps, "eps_cell": f1.eps, "stderr_linear": f0.stderr, "stderr_cell": f1.stderr,
                "stderr_ols_linear": f0.stderr_ols, "stderr_ols_cell": f1.stderr_ols,
                "shift_std_linear": s0[1], "shift_std_cell": s1[1],
                "ptp_over_decay_linear": f0.residual_ptp / f0.decay, "rms_over_decay_linear": f0.residual_rms / f0.decay,
                "ptp_over_decay_cell": f1.residual_ptp / f1.decay, "rms_over_decay_cell": f1.residual_rms / f1.decay,
                "n": f0.n, "lag": f0.lag}
        gp = GAMMA_PAPER.get(round(C, 1))
        for d in cfg["diameters_um"]:
            caseno = table_v_case(P, d, C)
            vol = rr_all.get(f"d{int(d)}_volumetric")
            if one is None or vol is None:
                continue
            to, tv = one["_track"], vol["_track"]

            def e_of(w, c):
                a, b = _eps_of(c, to, w), _eps_of(c, tv, w)
                return (b - a) / a * 100.0

            row = {"case": caseno, "C": C, "d_um": int(d)}
            for tag, c in (("linear", lin), ("cell", cm)):
                v, sd, pp = _shift_spread(lambda w: e_of(w, c), xw, h)
                ro, rv = runs_rep[one["_name"]], runs_rep[vol["_name"]]
                e1, e2 = ro[f"eps_{tag}"], rv[f"eps_{tag}"]
                # Newey-West errors of the two slopes, taken as independent (conservative: the
                # two runs cross the cells on nearly the same schedule)
                se = 100.0 * abs(e2 / e1) * np.hypot(ro[f"stderr_{tag}"] / e1, rv[f"stderr_{tag}"] / e2)
                row.update({f"E_{tag}": v, f"E_{tag}_stderr": float(se), f"E_{tag}_shift_std": sd,
                            f"W_{tag}": _w_of(c, to, tv, xw),
                            f"W_{tag}_shift_std": _shift_spread(lambda w: _w_of(c, to, tv, w), xw, h)[1]})
            # paired: the slope of L_vol - L_one on the one-way run's samples (what the two runs
            # share, the flow and most of the cell crossings, drops out of the difference)
            dL = np.interp(to["t"], tv["t"], tv["l_vx"]) - to["l_vx"]
            fd = decay_fit(to["t"], dL, to["xc"], xw, cell=h, harmonics=K, lag=_lag(to, xw))
            f1 = fit(to, xw, K)
            row["E_paired"] = fd.eps / f1.eps * 100.0
            row["E_paired_stderr"] = float(100.0 * np.hypot(fd.stderr / f1.eps, fd.eps * f1.stderr / f1.eps ** 2))
            if caseno:
                row["paper_E"], row["paper_W"] = P["table_VII_E_percent"][caseno - 1], P["table_VII_W_percent"][caseno - 1]
            cases.append(row)
            srow = {"case": caseno, "C": C, "d_um": int(d)}
            for cp in ("one-way", "two-way", "volumetric"):
                rr = one if cp == "one-way" else rr_all.get(f"d{int(d)}_{cp}")
                if rr is None:
                    continue
                for ct in ("step", "bubbles"):
                    st = _settling_from_csv(dict(cfg, core_time=ct), runs, rr, win).get(str(int(d)), {})
                    srow[f"rs_{cp}_{ct}"] = st.get("r_s_over_rc")
                    srow[f"theta_{cp}_{ct}"] = st.get("theta_s")
            for ct in ("step", "bubbles"):
                a, b = srow.get(f"rs_one-way_{ct}"), srow.get(f"rs_two-way_{ct}")
                srow[f"twoway_minus_oneway_percent_{ct}"] = (b / a - 1.0) * 100.0 if a and b else None
            settle.append(srow)
    hr = ["run", "n", "lag", "eps_linear", "stderr_linear", "stderr_ols_linear", "shift_std_linear",
          "ptp_over_decay_linear", "rms_over_decay_linear", "eps_cell", "stderr_cell", "stderr_ols_cell",
          "shift_std_cell", "ptp_over_decay_cell", "rms_over_decay_cell"]
    _write_csv(out / "lvx_runs.csv", hr, [[n] + [runs_rep[n][k] for k in hr[1:]] for n in sorted(runs_rep)])
    hc = ["case", "C", "d_um", "E_linear", "E_linear_stderr", "E_linear_shift_std", "E_cell", "E_cell_stderr",
          "E_cell_shift_std", "E_paired", "E_paired_stderr", "paper_E", "W_linear", "W_linear_shift_std", "W_cell", "W_cell_shift_std", "paper_W"]
    _write_csv(out / "lvx.csv", hc, [[r.get(k) for k in hc] for r in cases])
    hs = ["case", "C", "d_um"] + [f"{q}_{cp}_{ct}" for cp in ("one-way", "two-way", "volumetric")
                                  for ct in ("step", "bubbles") for q in ("rs", "theta")] + \
        ["twoway_minus_oneway_percent_step", "twoway_minus_oneway_percent_bubbles"]
    _write_csv(out / "settling_time_level.csv", hs, [[r.get(k) for k in hs] for r in settle])
    summ = {"cell_x": h, "harmonics": K, "x_window": cfg["x_window"], "runs": runs_rep, "cases": cases,
            "settling": settle}
    (out / "lvx.json").write_text(json.dumps(summ, indent=1, sort_keys=True, default=_jsonable) + "\n")
    # the figure: the oscillation against the cell phase, the series, E both ways
    C0 = cfg["strengths"][0]
    o1 = _load_run(runs, f"{_tag(cfg, C0)}_one-way")
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    if o1 is not None:
        tr = o1["_track"]
        xw = tuple(v * H_JET for v in windows(cfg, _load_run(runs, _pre_name(cfg, C0)))["x_window"])
        m = (tr["xc"] >= xw[0]) & (tr["xc"] <= xw[1])
        t, L, X = tr["t"][m], tr["l_vx"][m], tr["xc"][m]
        sl, ic = np.polyfit(t, L, 1)
        ph = cell_phase(X, h)
        ax[0].plot(ph, (L - (sl * t + ic)) * 1e6, ".", ms=2.5, color="C0", label="L_vx - eq-31 line")
        _, Lc = remove_cell_oscillation(t, L, X, h, K, degree=1)
        ax[0].plot(ph, (L - Lc) * 1e6, ".", ms=1.5, color="k", label=f"cell-phase series ({K} harmonics)")
        ax[0].set_xlabel("cell phase of X_c (X_c / 1.25 mm mod 1)")
        ax[0].set_ylabel(r"$L_{vx}$ about the line [$10^{-6}$ kg m$^2$/s]")
        ax[0].legend(fontsize=7)
        ax[0].set_title(f"(a) C = {C0} one-way: L_vx across one cell", fontsize=9)
        ax[1].plot(t, L * 1e6, lw=0.5, color="C0", label="eq. 30 every step")
        ax[1].plot(t, Lc * 1e6, lw=1.0, color="C3", label="cell-phase part removed")
        f0, f1 = fit(tr, xw, 0), fit(tr, xw, K)
        ax[1].plot(t, (sl * t + ic) * 1e6, "k--", lw=0.9,
                   label=f"eps {f0.eps:.4g} +- {f0.stderr:.2g} (line), {f1.eps:.4g} +- {f1.stderr:.2g} (model)")
        ax[1].set_xlabel("t [s]")
        ax[1].legend(fontsize=6.5)
        ax[1].set_title(f"(b) the W/E window X_c = {cfg['x_window'][0]}-{cfg['x_window'][1]} h_jet", fontsize=9)
    ok = [r for r in cases if r.get("paper_E")]
    x = np.arange(len(ok))
    ax[2].errorbar(x - 0.1, [r["E_linear"] for r in ok], [r["E_linear_shift_std"] for r in ok], fmt="o", ms=4,
                   color="C0", label="E, eq-31 line (tables)")
    ax[2].errorbar(x + 0.1, [r["E_cell"] for r in ok], [r["E_cell_shift_std"] for r in ok], fmt="s", ms=4,
                   color="C3", label="E, cell-phase model")
    ax[2].plot(x, [r["paper_E"] for r in ok], "k^", mfc="none", label="paper (Table VII)")
    ax[2].set_yscale("log")
    ax[2].set_xticks(x, [str(r["case"]) for r in ok])
    ax[2].set_xlabel("case (bars: std over window shifts within a cell)")
    ax[2].set_ylabel("E [%]")
    ax[2].legend(fontsize=7)
    ax[2].set_title("(c) E both ways", fontsize=9)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    _save(fig, cfg, out / "lvx.png")
    return out


# ------------------------------------------------------------------------------ command
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="the study's results folder (its summary.json)")
    ap.add_argument("--out", default=None, help="where the tables and figures go (default: RESULTS)")
    ap.add_argument("--rrel", default=None, help="eq-47 variant of R_rel (default: the study's, 'printed')")
    ap.add_argument("--fig8", nargs="+", default=None, metavar="CKPT",
                    help="first write Fig 8's data (fig8_vorticity.npz) from these checkpoints of a precursor")
    ap.add_argument("--fig8-source", default="", help="where those checkpoints come from (Fig 8's footnote)")
    ap.add_argument("--cell-model", action="store_true",
                    help="E and W with the cell-crossing oscillation of L_vx and omega_p modelled (default: "
                         "the plain least-squares line and means, as the tables were made)")
    ap.add_argument("--cell-x", type=float, default=CELL_X, help=f"the cells' spacing along X [m] (default "
                    f"{CELL_X}, the paper grid)")
    ap.add_argument("--core-time", choices=("step", "bubbles"), default="step",
                    help="Table VI about the core at the flow's time ('step', default) or at the bubbles' "
                         "time level ('bubbles': half a step later in two-way and volumetric runs)")
    ap.add_argument("--lvx-disc", type=float, default=LVX_DISC, metavar="R",
                    help=f"E with L_vx over r < R r_c from the runs' lvx_radii.csv (default {LVX_DISC}; 1: eq. 30 "
                         "over r < r_c, the track's l_vx)")
    ap.add_argument("--lvx-report", default=None, metavar="DIR",
                    help="write only the comparison of the L_vx / settling estimators into DIR")
    a = ap.parse_args(argv)
    res = Path(a.results)
    if a.lvx_report:
        cfg, runs = config(res)
        cfg["cell_x"] = a.cell_x
        print(f"analysis: L_vx report in {lvx_report(cfg, runs, Path(a.lvx_report))}", flush=True)
        return 0
    if a.fig8:
        print(f"analysis: Fig 8 data in {fig8_snapshots(a.fig8, Path(a.out) if a.out else res, source=a.fig8_source)}",
              flush=True)
    cfg, runs = config(res)
    if a.rrel:
        cfg["rrel_variant"] = a.rrel
    cfg.update({"cell_model": a.cell_model, "cell_x": a.cell_x, "core_time": a.core_time, "lvx_disc": a.lvx_disc})
    summ = analyse(cfg, runs, Path(a.out) if a.out else res)
    n = sum(1 for r in summ["cases"] if r.get("rs_volumetric") is not None)
    print(f"analysis: {len(summ['precursors'])} precursors, {len(summ['cases'])} cases ({n} with a volumetric "
          f"settling point); tables and figures in {a.out or res}", flush=True)
    return 1 if "plot_error" in summ else 0


if __name__ == "__main__":
    sys.exit(main())
