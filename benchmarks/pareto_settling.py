"""Gaussian-vortex settling location: error against wall time (issue #7, Pareto chart 3).

    python benchmarks/pareto_settling.py [--quick] [--out DIR]
    python benchmarks/run_all.py --only pareto_settling [--quick]     (same, plus its REPORT.md section)

Case: paper section III A, Table I, Fig. 3: the five air bubbles of Gamma_0 = 0.04 m^2/s (Table I
cases 2, 5, 7, 10, 13: d_b = 500-1300 um) released at r = r_c, theta = 0 with the liquid velocity
in the clockwise Gaussian vortex (eq. 16, r_c = 11.45 mm); their settling point (r_s, theta_s),
averaged over the last 0.1 s of the run, against the settling theory (eqs 19-23,
ufvm.analytic.settling) for the vortex the run actually has.  Error of a setting: the largest
over the five bubbles of |r_s - r_theory| / r_c and of |theta_s - theta_theory| [rad].

Two families of settings, one chart:

* analytic: the prescribed steady Gaussian vortex (a ``flow.mode = "analytic"`` case run by
  ufvm.bubbles.direct.run_case, no mesh) over bubble integrator (euler, rk2, rk3, rk4), bubble
  step (adaptive, or fixed) and simulated time T; theory: eqs 19-23 in that same vortex.  The
  settled bubble is at rest at a fixed point of the equations of motion, which every RK scheme
  keeps exactly, so dt_b and the scheme only decide how fast the transient decays (and whether
  the step is stable); T decides how much of it is left.
* NS one-way: the Gamma_0 = 0.04 run of cases/gaussian_vortex/study_fig3.toml (the study engine) on
  one-cell-thick gaussian_box meshes (N x N x 1 hexahedra), flow dt = 4e-4 s, 1.9 s, averaged over
  [1.8, 1.9] s as in the paper, bubble sub-step adaptive or fixed; theory: eqs 19-23 in the
  Gaussian vortex fitted to the solver's own vorticity over the same window (cases/gaussian_vortex/analysis.py's
  assemble_rows, "measured" columns): the NS vortex spreads viscously (r_c -> 1.035 r_c by 1.85 s).
  Wall time: the whole fluid_run (Simulation set-up, the flow and bubble steps, and its
  vorticity-centroid / fit samples).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if not __package__:  # run as a file (python benchmarks/X.py): the checkout's root importable, for the benchmarks package
    sys.path.insert(0, str(ROOT))
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
import ufvm  # noqa: E402,F401  (before numpy: pins BLAS to one thread)
import numpy as np  # noqa: E402

from benchmarks import pareto_rankine as PR  # noqa: E402  (shared report/CSV helpers)

GAMMA = 0.04
DIRECT_CASE = ROOT / "cases" / "gaussian_direct" / "case.toml"
ADAPTIVE = None  # dt_b value meaning "adaptive sub-step"

# analytic settings: (integrator, dt_b, T)
_AN_FULL = ([(s, b, 1.9) for s in ("euler", "rk2", "rk3", "rk4") for b in (ADAPTIVE, 2e-3, 5e-4, 1e-4, 2e-5, 2e-6)]
            + [("rk3", b, T) for b in (ADAPTIVE, 5e-4) for T in (0.3, 0.6, 1.0, 3.0)])
# NS one-way settings: (mesh, dt_b)
_NS_FULL = [("32x1", ADAPTIVE), ("48x1", ADAPTIVE), ("64x1", ADAPTIVE), ("96x1", ADAPTIVE), ("128x1", ADAPTIVE),
            ("64x1", 2e-6), ("64x1", 2e-5)]
FULL = dict(analytic=_AN_FULL, ns=_NS_FULL, ns_t_end=1.9, ns_t_avg=(1.8, 1.9))
QUICK = dict(analytic=[("rk3", ADAPTIVE, 0.5), ("rk3", ADAPTIVE, 1.0), ("rk3", 1e-4, 1.0), ("euler", ADAPTIVE, 1.0),
                       ("rk4", 5e-4, 1.0)],
             ns=[("32x1", ADAPTIVE), ("48x1", ADAPTIVE)], ns_t_end=0.6, ns_t_avg=(0.5, 0.6))
TARGETS_R = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 1e-6, 1e-8)
TARGETS_TH = (3e-2, 1e-2, 3e-3, 1e-3, 1e-4, 1e-6)


def fig3():
    """cases/gaussian_vortex/analysis.py (the Fig. 3 measurement and theory)."""
    import importlib.util

    if "fig3_analysis" not in sys.modules:
        spec = importlib.util.spec_from_file_location("fig3_analysis", ROOT / "cases" / "gaussian_vortex" / "analysis.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules["fig3_analysis"] = mod
        spec.loader.exec_module(mod)
    return sys.modules["fig3_analysis"]


def fluid_run(mesh: str, t_end: float, t_avg, dt_b=None) -> dict:
    """The Gamma_0 = GAMMA run of the Fig. 3 study (cases/gaussian_vortex/study_fig3.toml) on
    ``mesh`` to ``t_end`` with the averaging window ``t_avg``, through the study engine (the
    driver loop), in a temporary run folder; its record (analysis.py ``run_record``)."""
    import tempfile

    from ufvm.study import sweep

    F = fig3()
    sets = [f'case.mesh.resolution="{mesh}"', f"case.time.end={t_end!r}",
            f"metric.track.window=[{float(t_avg[0])!r}, {float(t_avg[1])!r}]"]
    if dt_b is not None:
        sets += ["case.bubbles.adaptive=false", f"case.bubbles.dt={float(dt_b)!r}"]
    with tempfile.TemporaryDirectory(prefix="ufvm-pareto-") as tmp:
        cfg = sweep.load_study(F.STUDY, sets + [f'study.runs="{tmp}"'])
        run = next(r for r in sweep.plan(cfg) if r["name"] == f"G{GAMMA:.2f}")
        return F.run_record(sweep.make_case(cfg, run), sweep.run_one(cfg, run))


def bubbles():
    """[(Table I case, d_b)] of Gamma_0 = GAMMA."""
    return fig3().table_cases(GAMMA)


def dtb_label(dt_b) -> str:
    return "adaptive" if dt_b is None else f"{dt_b:g}"


# ----------------------------------------------------------------------------- analytic flow
def analytic_case(integrator: str, dt_b, t_end: float) -> dict:
    """cases/gaussian_direct/case.toml (flow.mode = "analytic") with the Gamma_0 = 0.04 bubbles."""
    from ufvm.case.loader import validate_dict

    raw = tomllib.loads(DIRECT_CASE.read_text())
    rc = fig3().RC
    raw["flow"]["analytic"]["params"]["gamma"] = GAMMA
    raw["time"]["end"] = float(t_end)
    raw["time"]["dt"] = min(raw["time"].get("dt", 4e-4), float(t_end))
    raw["bubbles"]["integrator"] = integrator
    raw["bubbles"].pop("dt", None)
    if dt_b is None:
        raw["bubbles"]["adaptive"] = True
    else:
        raw["bubbles"]["adaptive"] = False
        raw["bubbles"]["dt"] = float(dt_b)
    raw["bubbles"]["inject"] = [{"position": [rc, 0.0, 0.0], "velocity": "fluid", "diameter": d, "density": 1.2}
                                for _, d in bubbles()]
    raw.pop("output", None)
    return validate_dict(raw, name=f"pareto_settling_{integrator}_{dtb_label(dt_b)}_{t_end:g}")


def run_analytic(integrator: str, dt_b, t_end: float, record_dt: float = 0.01, min_wall: float = 0.5) -> dict:
    """One analytic setting: errors vs the steady-vortex theory, wall time (best of 3 below min_wall s)."""
    from ufvm.bubbles.direct import run_case

    F = fig3()
    case = analytic_case(integrator, dt_b, t_end)
    walls, tr = [], None
    while True:
        t0 = time.perf_counter()
        tr = run_case(case, record_dt=record_dt)
        walls.append(time.perf_counter() - t0)
        if walls[0] >= min_wall or len(walls) >= 3:
            break
    row = {"family": "analytic", "setting": f"{integrator} dt_b={dtb_label(dt_b)} T={t_end:g}", "integrator": integrator,
           "dt_b": dtb_label(dt_b), "t_end": t_end, "mesh": "-", "cells": 0, "wall_s": min(walls), "reps": len(walls)}
    ok = bool(np.all(tr.status[-1] == 0)) and bool(np.all(np.isfinite(tr.x[-1])))
    if not ok:
        return {**row, "err_r": float("nan"), "err_theta": float("nan"), "err_dist": float("nan"),
                "failure": "bubble lost or non-finite (unstable step)"}
    r, th, _, _, n = F.settling_average(tr.t, tr.x[:, :, :2], np.zeros((tr.t.size, 2)), t_end - 0.1, t_end)
    dr, dth, dist = [], [], []
    for j, (_, d) in enumerate(bubbles()):
        rt, tt = F.theory(GAMMA, float(d))
        rs = r[j] / F.RC
        dr.append(rs - rt / F.RC)
        dth.append(th[j] - tt)
        dist.append(math.hypot(rs * math.cos(th[j]) - rt / F.RC * math.cos(tt), rs * math.sin(th[j]) - rt / F.RC * math.sin(tt)))
    return {**row, **_errs(dr, dth, dist), "n_samples": n}


def _errs(dr, dth, dist) -> dict:
    dr, dth, dist = np.abs(dr), np.abs(dth), np.asarray(dist)
    return {"err_r": float(np.max(dr)), "err_theta": float(np.max(dth)), "err_dist": float(np.max(dist)),
            "err_r_mean": float(np.mean(dr)), "err_theta_mean": float(np.mean(dth)),
            "err_r_case10": float(dr[3]) if dr.size > 3 else None}


# ----------------------------------------------------------------------------- NS one-way
def run_ns(mesh: str, dt_b, t_end: float, t_avg, log=print) -> dict:
    F = fig3()
    run = fluid_run(mesh, t_end, tuple(t_avg), dt_b=dt_b)
    rows = F.assemble_rows(run)
    dr = [r["drs_thmeas"] for r in rows]
    dth = [r["dtheta_thmeas"] for r in rows]
    dist = [r["dist_thmeas"] for r in rows]
    ok = all(r["status"] == 0 for r in rows) and np.all(np.isfinite(dr))
    out = {"family": "NS one-way", "setting": f"NS {mesh} dt_b={dtb_label(dt_b)} T={t_end:g}", "integrator": "rk3",
           "dt_b": dtb_label(dt_b), "t_end": t_end, "mesh": mesh, "cells": int(run["n_cells"]), "wall_s": float(run["wall_s"]),
           "reps": 1, "flow_dt": float(run["dt"]), "steps": int(run["steps"]),
           "s_per_step": float(run["wall_s"]) / int(run["steps"]), "rc_fit_over_rc": rows[0]["rc_fit_over_rc"],
           "Gamma_fit": rows[0]["Gamma_fit"], "n_samples": rows[0]["n_samples"]}
    if not ok:
        out["failure"] = "bubble lost or non-finite"
    return {**out, **_errs(dr, dth, dist)}


# ----------------------------------------------------------------------------- sweep
def sweep(cfg: dict, log=print) -> list[dict]:
    rows = []
    # numba compilation out of the timings: a short analytic run and a short NS run first
    run_analytic("rk3", ADAPTIVE, 0.12, min_wall=0.0)
    for integ, dt_b, T in cfg["analytic"]:
        r = run_analytic(integ, dt_b, T)
        r["load"] = PR.load1()
        rows.append(r)
        log(f"  settling {r['setting']}: err_r {r['err_r']:.3g} err_theta {r['err_theta']:.3g} wall {r['wall_s']:.3g} s",
            flush=True)
    if cfg["ns"]:
        run_ns(cfg["ns"][0][0], ADAPTIVE, 0.012, (0.008, 0.012), log=None)
    for mesh, dt_b in cfg["ns"]:
        r = run_ns(mesh, dt_b, cfg["ns_t_end"], cfg["ns_t_avg"], log=None)
        r["load"] = PR.load1()
        rows.append(r)
        log(f"  settling {r['setting']}: err_r {r['err_r']:.3g} err_theta {r['err_theta']:.3g} wall {r['wall_s']:.3g} s",
            flush=True)
    return rows


def good(rows, key="err_r"):
    return [r for r in rows if r.get(key) is not None and np.isfinite(r[key])]


def cheapest(rows) -> list[dict]:
    out = []
    for key, targets, unit in (("err_r", TARGETS_R, "|dr_s|/r_c"), ("err_theta", TARGETS_TH, "|dtheta_s| [rad]")):
        g = good(rows, key)
        for lev in targets:
            row = {"metric": unit, "error_below": lev}
            for fam in ("analytic", "NS one-way"):
                cand = [r for r in g if r["family"] == fam and r[key] <= lev]
                if cand:
                    c = min(cand, key=lambda r: r["wall_s"])
                    row[fam] = (f"{c['setting']} ({c['wall_s']:.3g} s, dr {c['err_r']:.2g}, dtheta {c['err_theta']:.2g})")
                else:
                    row[fam] = "none"
            out.append(row)
    return out


def plot(rows, path: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(12, 5.2))
    an_marks = {"euler": "v", "rk2": "<", "rk3": "o", "rk4": "s"}
    for ax, key, lab in ((axs[0], "err_r", r"max $|r_s - r_{theory}| / r_c$"),
                         (axs[1], "err_theta", r"max $|\theta_s - \theta_{theory}|$ [rad]")):
        g = good(rows, key)
        floor = 1e-16  # T >= 1.9 s reaches round-off (~3e-15)
        for integ, mk in an_marks.items():
            rr = [r for r in g if r["family"] == "analytic" and r["integrator"] == integ]
            for T in sorted({r["t_end"] for r in rr}):
                q = [r for r in rr if r["t_end"] == T]
                ax.loglog([r["wall_s"] for r in q], [max(r[key], floor) for r in q], mk,
                          color=f"C{[0.3, 0.6, 1.0, 1.9, 3.0].index(T) if T in (0.3, 0.6, 1.0, 1.9, 3.0) else 5}",
                          mfc="none", label=f"analytic {integ}, T={T:g} s")
                for r in q:
                    ax.annotate(r["dt_b"].replace("adaptive", "ad"), (r["wall_s"], max(r[key], floor)), fontsize=5,
                                xytext=(2, 2), textcoords="offset points")
        ns = [r for r in g if r["family"] == "NS one-way"]
        for fixed, mk, col in ((False, "D", "C3"), (True, "P", "C4")):
            q = [r for r in ns if (r["dt_b"] != "adaptive") == fixed]
            if q:
                ax.loglog([r["wall_s"] for r in q], [max(r[key], floor) for r in q], mk, color=col, ms=8,
                          label=f"NS one-way, dt_b {'fixed' if fixed else 'adaptive'}")
                for r in q:
                    ax.annotate(r["mesh"] + ("" if not fixed else f" {r['dt_b']}"), (r["wall_s"], max(r[key], floor)),
                                fontsize=6, xytext=(4, -8), textcoords="offset points", color=col)
        for fam, col in (("analytic", "C0"), ("NS one-way", "C3")):
            fr = PR.front([dict(r, l2_error=r[key]) for r in g if r["family"] == fam])
            if fr:
                ax.loglog([r["wall_s"] for r in fr], [max(r[key], floor) for r in fr], "-", color=col, alpha=0.5)
        ax.set_xlabel("wall time [s] (1 core; labels: dt_b, NS: mesh)")
        ax.set_ylabel(lab)
        ax.grid(True, which="both", alpha=0.3)
    axs[0].legend(fontsize=6, ncol=2)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def load_rows(out: Path) -> list[dict]:
    return [dict(r, dt_b=r["dt_b"] if isinstance(r["dt_b"], str) else f"{r['dt_b']:g}",
                 mesh=str(r["mesh"]), integrator=str(r["integrator"]))
            for r in PR.read_csv(Path(out) / "pareto_settling.csv")]


def run(out: Path, quick=False, command=None, log=print, cfg: dict | None = None, from_csv=False):
    """Run the sweep, write pareto_settling.{csv,png,json,md} into ``out``; return (markdown, summary).
    ``from_csv``: no runs; re-render the PNG, JSON and markdown from the pareto_settling.csv/.json in ``out``."""
    import numba

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if from_csv:
        old = json.loads((out / "pareto_settling.json").read_text())
        meta = {k: old[k] for k in PR.META_KEYS if k in old}
        cfg = meta["config"]
        rows = load_rows(out)
    else:
        cfg = dict(cfg or (QUICK if quick else FULL))
        meta = {"command": command or "python benchmarks/pareto_settling.py" + (" --quick" if quick else ""),
                "commit": PR.git_commit(), "machine": PR.machine(), "numba_threads": numba.get_num_threads(),
                "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
                "load_start": tuple(round(x, 2) for x in os.getloadavg()),
                "config": {k: [[a if a is not None else "adaptive" for a in s] for s in v] if isinstance(v, list) else v
                           for k, v in cfg.items()}}
        T0 = time.perf_counter()
        rows = sweep(cfg, log=log)
        meta["load_end"] = tuple(round(x, 2) for x in os.getloadavg())
        meta["wall_s"] = round(time.perf_counter() - T0, 1)
        PR.write_csv(out / "pareto_settling.csv", rows, meta)
    cheap = cheapest(rows)
    plot(rows, out / "pareto_settling.png",
         f"Gaussian-vortex settling location, Gamma_0 = {GAMMA} (Table I cases 2, 5, 7, 10, 13): error vs cost "
         f"(lines: Pareto fronts); commit {meta['commit']}, load {meta['load_start'][0]}-{meta['load_end'][0]}")
    summary = {**meta, "cheapest": cheap}
    (out / "pareto_settling.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    md = report_md(rows, cheap, meta, cfg)
    (out / "pareto_settling.md").write_text(md + "\n")
    return md, summary


def findings(rows) -> str:
    """The measured statements of the report, from the rows."""
    out = []
    an = good([r for r in rows if r["family"] == "analytic"])
    if an:
        byT = {}
        for r in an:
            byT.setdefault(r["t_end"], []).append(r["err_r"])
        out.append("Analytic flow: max |dr_s|/r_c by simulated time T (spread over integrators and dt_b): " + "; ".join(
            f"T = {T:g} s: {min(v):.2g}-{max(v):.2g}" for T, v in sorted(byT.items())) + ". In the steady vortex the "
            "settled bubble is a fixed point of the equations of motion, which every Runge-Kutta scheme keeps exactly: "
            "the scheme and dt_b change only how fast the release transient dies out (and whether the step is stable), "
            "so the error is set by T (it reaches round-off by T = 1.9 s; dt_b = 2e-6 s accumulates a little more "
            "round-off) and the cost by T / dt_b.")
        lost = [r["setting"] for r in rows if r["family"] == "analytic" and not np.isfinite(r.get("err_r", np.nan))]
        if lost:
            out.append("Unstable (bubble lost / non-finite): " + ", ".join(lost) + ".")
    ns = good([r for r in rows if r["family"] == "NS one-way"])
    ad = sorted([r for r in ns if r["dt_b"] == "adaptive"], key=lambda r: r["cells"])
    if len(ad) > 1:
        n = [math.sqrt(r["cells"]) for r in ad]
        o = [math.log(a["err_r"] / b["err_r"]) / math.log(nb / na) for a, b, na, nb in zip(ad[:-1], ad[1:], n[:-1], n[1:])]
        out.append("NS one-way, adaptive dt_b: max |dr_s|/r_c " + ", ".join(f"{r['mesh']} {r['err_r']:.2g}" for r in ad)
                   + " (observed order in h " + ", ".join(f"{x:.1f}" for x in o) + "); max |dtheta_s| " +
                   ", ".join(f"{r['err_theta']:.2g}" for r in ad) + " rad (not monotone in h: theta_s still moves by "
                   "~0.005 rad within the averaging window, cf. the 64x1 runs in results/gaussian_vortex/runs). The error is the solver's vortex near its centre as the "
                   "bubbles see it (r_s = 0.08-0.19 r_c is inside the first cell of the 32 x 32 grid, h = 0.22 r_c).")
    for mesh in sorted({r["mesh"] for r in ns if r["dt_b"] != "adaptive"}):
        q = sorted([r for r in ns if r["mesh"] == mesh], key=lambda r: r["wall_s"])
        a = [r for r in q if r["dt_b"] == "adaptive"]
        if a:
            out.append(f"Bubble step on {mesh}: " + ", ".join(f"dt_b {r['dt_b']} {r['wall_s']:.3g} s ({r['wall_s'] / a[0]['wall_s']:.2f}x), "
                                                             f"|dr_s| {r['err_r']:.4g}" for r in q)
                       + ": the same answer to the digits shown, the fixed paper step at several times the cost.")
    return "\n\n".join(out)


def report_md(rows, cheap, meta, cfg) -> str:
    ns = [r for r in rows if r["family"] == "NS one-way"]
    t0, t1 = cfg["ns_t_avg"]
    return "\n".join([
        f"`{meta['command']}`, commit `{meta['commit']}`, {meta['started_utc']} UTC, {meta['wall_s']} s; machine "
        f"{meta['machine']}; numba threads {meta['numba_threads']}; load average (1, 5, 15 min) at start "
        f"{meta['load_start']}, at end {meta['load_end']} (shared machine: compare within this chart only).", "",
        f"Paper section III A (Table I, Fig. 3): the five Gamma_0 = {GAMMA} air bubbles (cases 2, 5, 7, 10, 13, d_b = "
        f"500-1300 um) released at r = r_c, theta = 0; settling point = mean over the last 0.1 s. Error = the largest over "
        f"the five of |r_s - r_theory| / r_c and |theta_s - theta_theory|. **analytic**: the prescribed steady Gaussian "
        f"vortex (flow.mode = \"analytic\", ufvm.bubbles.direct.run_case) over integrator, bubble step dt_b and simulated "
        f"time T; theory = eqs 19-23 in that vortex; wall time the best of 3 when under 0.5 s. **NS one-way**: "
        f"the Gamma_0 = 0.04 run of cases/gaussian_vortex/study_fig3.toml on N x N x 1 gaussian_box hexahedra, flow dt = 4e-4 s, "
        f"T = {cfg['ns_t_end']:g} s, averaged over [{t0:g}, {t1:g}] s; theory = eqs 19-23 in the Gaussian vortex fitted "
        f"to the solver's vorticity over the window (cases/gaussian_vortex/analysis.py's \"measured\" theory); wall time = the whole fluid_run.",
        "", "![pareto_settling](pareto_settling.png)", "",
        "Cheapest setting reaching each error level (pareto_settling.csv has every point):", "",
        PR.md_table(cheap, ["metric", "error_below", "analytic", "NS one-way"]), "",
        "NS one-way runs:", "",
        PR.md_table(ns, ["mesh", "cells", "dt_b", "steps", "wall_s", "s_per_step", "err_r", "err_theta", "err_dist",
                         "err_r_mean", "rc_fit_over_rc", "load"]), "",
        findings(rows)])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a reduced sweep (about a minute)")
    ap.add_argument("--replot", action="store_true", help="no runs: re-render PNG, JSON and markdown from the CSV/JSON in --out")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (default 1)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    a = ap.parse_args(argv)
    import numba

    numba.set_num_threads(min(a.threads, numba.config.NUMBA_NUM_THREADS))
    if a.replot:
        md, _ = run(a.out, from_csv=True)
        print(md)
        return 0
    cmd = "python benchmarks/pareto_settling.py " + " ".join(sys.argv[1:] if argv is None else argv)
    md, _ = run(a.out, quick=a.quick, command=cmd.strip())
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
