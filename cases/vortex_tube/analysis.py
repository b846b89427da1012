"""The vortex-tube study's tables and figures (Finn, Shams & Apte 2010, section IV-V: Tables
VI-VII, Figs 10-12, 15-18, 21), from the results of ``ufvm study cases/vortex_tube/study.toml``.

    python cases/vortex_tube/analysis.py RESULTS_DIR [--out DIR] [--rrel printed]

``ufvm study`` runs it after the runs (``[study] analysis``).  RESULTS_DIR is the study's
results folder: its ``summary.json`` names the run folders (``config.runs``), each with the
series the metrics wrote (``track.csv``, ``bubbles.csv``, ``core_*.csv``) and ``done.json``.
A results folder of the former vortex-tube engine (``summary.json`` with ``config.strengths``,
the runs' files copied to ``runs/<run>__<file>``, e.g. the committed ``results/vortex_tube``)
is read the same way.

Writes into DIR (default RESULTS_DIR): ``tables.md`` (precursors, Tables VI and VII beside the
paper's), ``table_VI.csv``, ``table_VII.csv``, ``tables.json`` (every number), the figures'
CSVs and PNGs, and ``runs/<run>__<file>`` (a copy of every run's series).

Cross-run numbers, here and nowhere else: W (eq 29, peak vorticity of a coupled run against
the one-way run of its strength over the X_c window) and E (eq 32, the change of the L_vx decay
rate), R_rel (eq 47) at our settling point.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from ufvm.study.metrics_vortex_tube import H_JET, RC_PAPER, write_csv as _write_csv

GAMMA_PAPER = {1.0: 0.0159, 1.3: 0.0207, 1.6: 0.0254}


def _ctag(C: float) -> str:
    return f"C{C:.1f}"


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
        return {k: c[k] for k in keys}, Runs(results / "runs", flat=True)
    ax = {a["name"]: a for a in c["sweep"]}
    st = next(a for a in c["sweep"] if "boundary.inlet.C" in a["keys"])
    bub = next(a for a in c["sweep"] if "bubbles.coupling" in a["keys"] and "bubbles.inject" in a["keys"])
    Cs = [float(lab[1:]) for lab in st["labels"]]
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
           "precursor_name": c["precursor"]["name"], "axes": list(ax)}
    return cfg, Runs(c["runs"], flat=False)


def _pre_name(cfg, C) -> str:
    return f"{cfg.get('precursor_name', 'pre')}_{_ctag(C)}"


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
    return settling((lo, hi), {"xc": tr["xc"][1:], "yc": tr["yc"][1:]}, B, diam, d_of_id)


def analyse(cfg: dict, runs: Runs, out: Path) -> dict:
    """Tables VI-VII, W, E, R_rel and the figures from the finished runs."""
    from ufvm.data import load_paper_tables
    from ufvm.diagnostics.reaction import relative_reaction
    from ufvm.diagnostics.series import decay_rate, fit_line, peak_vorticity_increase

    P = load_paper_tables()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs.copy_to(out / "runs", runs.names())
    summary: dict[str, Any] = {"precursors": {}, "cases": []}
    table_v = {(int(db), round(g, 4)): int(c) for c, db, g in P["table_V"]}
    case_rows = []
    for C in cfg["strengths"]:
        pre = _load_run(runs, _pre_name(cfg, C))
        if pre is None:
            continue
        pre.setdefault("C", C)
        pre.setdefault("gamma0_paper", GAMMA_PAPER.get(round(C, 1)))
        summary["precursors"][_ctag(C)] = {k: v for k, v in pre.items() if not k.startswith("_")}
        one = _load_run(runs, f"{_ctag(C)}_one-way")
        xw = tuple(v * H_JET for v in windows(cfg, pre)["x_window"])
        gp = GAMMA_PAPER.get(round(C, 1))
        for d in cfg["diameters_um"]:
            caseno = table_v.get((int(d), gp)) or (table_v.get((int(d), 0.0257)) if gp == 0.0254 else None)
            row = {"case": caseno, "C": C, "d_um": int(d), "gamma0_paper": gp,
                   "gamma0_eq26": pre["gamma0_eq26"], "gamma0_measured": pre.get("gamma_measured_at_inject"),
                   "param_gd3_8G2": 9.81 * (d * 1e-6) ** 3 / (8 * gp ** 2) if gp else None}
            rs = {"one-way": one, "two-way": _load_run(runs, f"{_ctag(C)}_d{int(d)}_two-way"),
                  "volumetric": _load_run(runs, f"{_ctag(C)}_d{int(d)}_volumetric")}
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
    _write_outputs(cfg, runs, out, summary)
    (out / "tables.json").write_text(json.dumps(summary, indent=1, sort_keys=True, default=_jsonable) + "\n")
    return summary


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
        _plots(cfg, runs, out, summary)
    except Exception as e:  # noqa: BLE001 - figures are best effort, the tables are written
        summary["plot_error"] = f"{type(e).__name__}: {e}"
        print(f"analysis: the figures failed: {traceback.format_exc()}", file=sys.stderr)


def _plots(cfg, runs: Runs, out: Path, summary: dict):
    """The study's figures, one function each (figures are best effort: _write_outputs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for fig in (_fig10, _fig11_12, _fig15, _fig16_17, _fig18, _fig21):
        fig(plt, cfg, runs, out, summary)


def _fig10(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 10: the core trajectories of the precursors (and fig10_trajectory.csv)."""
    lab = cfg["label"]
    # Fig 10: trajectories
    fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    traj = []
    for C in cfg["strengths"]:
        p = _load_run(runs, _pre_name(cfg, C))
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


def _fig11_12(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Figs 11-12: the core maps of the first precursor (formation, at injection)."""
    lab = cfg["label"]
    # Figs 11-12: core maps of the first precursor
    p = _load_run(runs, _pre_name(cfg, cfg["strengths"][0]))
    if p is not None:
        fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
        for k, (fn, ttl) in enumerate((("core_fig11ab.csv", "Fig 11a: formation"),
                                       ("core_fig11cd.csv", "Fig 11c: at injection"))):
            f = runs.file(p["_name"], fn)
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


def _fig15(plt, cfg, runs: Runs, out: Path, summary: dict):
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


def _fig16_17(plt, cfg, runs: Runs, out: Path, summary: dict):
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
        f = runs.file(nm, "core_fig16.csv")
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


def _fig18(plt, cfg, runs: Runs, out: Path, summary: dict):
    """Fig 18: L_vx(t), one-way vs volumetric, largest bubbles, weakest vortex."""
    lab = cfg["label"]
    C0 = cfg["strengths"][0]
    # Fig 18: L_vx(t), one-way vs volumetric, largest bubbles, weakest vortex
    dmax = int(max(cfg["diameters_um"]))
    o1 = _load_run(runs, f"{_ctag(C0)}_one-way")
    v1 = _load_run(runs, f"{_ctag(C0)}_d{dmax}_volumetric")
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


def _fig21(plt, cfg, runs: Runs, out: Path, summary: dict):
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


# ------------------------------------------------------------------------------ command
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="the study's results folder (its summary.json)")
    ap.add_argument("--out", default=None, help="where the tables and figures go (default: RESULTS)")
    ap.add_argument("--rrel", default=None, help="eq-47 variant of R_rel (default: the study's, 'printed')")
    a = ap.parse_args(argv)
    res = Path(a.results)
    cfg, runs = config(res)
    if a.rrel:
        cfg["rrel_variant"] = a.rrel
    summ = analyse(cfg, runs, Path(a.out) if a.out else res)
    n = sum(1 for r in summ["cases"] if r.get("rs_volumetric") is not None)
    print(f"analysis: {len(summ['precursors'])} precursors, {len(summ['cases'])} cases ({n} with a volumetric "
          f"settling point); tables and figures in {a.out or res}", flush=True)
    return 1 if "plot_error" in summ else 0


if __name__ == "__main__":
    sys.exit(main())
