"""Fig. 3: the 14 Table I cases, one-way bubbles in the Navier-Stokes Gaussian vortex -- the
figure and the tables from the results of the study file (this script runs no flow).

    ufvm study cases/gaussian_vortex/study_fig3.toml          # the four Gamma_0 runs (64x64x1), then
                                                              # this script: results/fig3/fig3.*
    ufvm study cases/gaussian_vortex/study_fig3.toml --quick  # 16x16x2, 0.02 s: results/fig3_quick/fig3_quick.*
    python cases/gaussian_vortex/analysis.py [RESULTS] [--quick] [--out DIR]   # again, from summary.json

Each run's ``track`` metric (ufvm.study.metrics "vortex_record") holds the bubble positions and
the vortex (eq-28 centroid, eq. 18 fit, circulation within 2 r_c) every 5 flow steps in the
averaging window and every 0.05 s outside it.  The settling point of a bubble is its position
relative to the per-sample vorticity centroid, converted to (r, theta) and averaged over the
window.  Theory (eqs 19-23, corrected sign, ``settling_location``): (a) Gamma_0 lowered by 12 %
as in the paper; (b) the decay the solver actually shows: eq. 18 fitted (Gamma_0 and r_c) to
the azimuthally averaged vorticity about the centroid, averaged over the same window (the fit's
binning bias removed by the t = 0 sample, the exact eq. 16 field); (c) the initial vortex.

Writes <out>/<stem>.csv (per case), <stem>.png (Fig. 3), <stem>.json (command, commit, runs,
summary); default out: the results folder, stem fig3 (fig3_quick for a --quick study).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
STUDY = Path(__file__).resolve().parent / "study_fig3.toml"
RC = 11.45e-3
ETA1 = 1.27
REDUCTION = 0.12  # the paper's Gamma_0 reduction in the theory (constants.GAUSS_GAMMA_DECAY)


def table_cases(gamma: float) -> list[tuple[int, float]]:
    from ufvm import constants as C

    return [(k, d) for k, (d, g, _) in sorted(C.TABLE_I.items()) if abs(g - gamma) < 1e-12]


def relative_polar(xb, centre):
    """(r, theta) of bubble positions (n, >=2) about the vortex centre; theta from +x,
    counter-clockwise (= the paper's theta_s for the clockwise vortex)."""
    xb = np.atleast_2d(xb)
    dx = xb[:, 0] - centre[0]
    dy = xb[:, 1] - centre[1]
    return np.hypot(dx, dy), np.arctan2(dy, dx)


def settling_average(t, xb, centres, t0, t1):
    """Mean (r, theta) over samples with t0 <= t <= t1 of bubble positions xb (m, n, 2+)
    measured relative to the per-sample vortex centres (m, 2).  Returns (r (n,), theta (n,),
    std r, std theta, number of samples)."""
    t = np.asarray(t)
    sel = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    rs, ths = [], []
    for k in np.flatnonzero(sel):
        r, th = relative_polar(xb[k], centres[k])
        rs.append(r)
        ths.append(th)
    rs, ths = np.array(rs), np.array(ths)
    return rs.mean(0), ths.mean(0), rs.std(0), ths.std(0), int(sel.sum())


# ------------------------------------------------------------------------ assembly
def theory(gamma0: float, d_b: float, rc: float = RC):
    """Settling point of the theory (eqs 19-23 over the full angle range).  A case with no
    settling point is said on stderr and gives NaN in the CSV, with the reason."""
    import sys

    from ufvm.analytic.flows import GaussianVortex
    from ufvm.analytic.settling import NoSettlingPoint, settling_location

    try:
        s = settling_location(GaussianVortex(gamma0=gamma0, rc=rc), d_b)
        return s.r_s, s.theta_s
    except NoSettlingPoint as e:
        print(f"warning: theory for d_b = {d_b * 1e6:.0f} um, Gamma_0 = {gamma0:g} m^2/s, r_c = {rc:g} m: {e}; "
              "written as NaN", file=sys.stderr)
        return np.nan, np.nan


COLUMNS = ["case", "d_b_um", "Gamma_0", "mesh", "n_samples", "rs_dem", "theta_dem", "rs_dem_std", "theta_dem_std",
           "status", "rs_th0", "theta_th0", "rs_th12", "theta_th12", "rs_thmeas", "theta_thmeas", "Gamma_fit", "rc_fit_over_rc",
           "Gamma_decay_pct", "uc_decay_pct", "drs_th12", "dtheta_th12", "drs_thmeas", "dtheta_thmeas",
           "dist_th12", "dist_thmeas", "centre_x_over_rc", "centre_y_over_rc"]


def assemble_rows(run: dict) -> list[dict]:
    """Rows of fig3.csv for one run (r_s in units of the nominal r_c, theta in rad)."""
    t0, t1 = run["t_avg"]
    r, th, sr, sth, n = settling_average(run["t"], run["xb"], run["centre"], t0, t1)
    sel = (run["t"] >= t0 - 1e-9) & (run["t"] <= t1 + 1e-9)
    # eq. 18 fitted to the binned profile is biased by the binning (~0.5 % in r_c on the
    # 64 grid); the t = 0 sample is the exact eq. 16 field, so it calibrates the fit
    g_fit = float(run["gamma"]) * float(np.mean(run["gamma_fit"][sel])) / float(run["gamma_fit"][0])
    rc_fit = RC * float(np.mean(run["rc_fit"][sel])) / float(run["rc_fit"][0])
    uc_decay = 100 * (1 - g_fit / float(run["gamma"]) * RC / rc_fit)
    cen = run["centre"][sel].mean(0)
    rows = []
    for j, (case, d) in enumerate(zip(run["case_ids"], run["d_b"])):
        r0, t0_ = theory(float(run["gamma"]), float(d))
        r12, t12 = theory((1 - REDUCTION) * float(run["gamma"]), float(d))
        rme, tme = theory(g_fit, float(d), rc_fit)
        rs, ths = r[j] / RC, th[j]
        row = dict(case=int(case), d_b_um=round(float(d) * 1e6), Gamma_0=float(run["gamma"]), mesh=str(run["mesh"]),
                   n_samples=n, rs_dem=rs, theta_dem=ths, rs_dem_std=sr[j] / RC, theta_dem_std=sth[j],
                   status=int(run["status"][-1][j]), rs_th0=r0 / RC, theta_th0=t0_, rs_th12=r12 / RC, theta_th12=t12,
                   rs_thmeas=rme / RC, theta_thmeas=tme, Gamma_fit=g_fit, rc_fit_over_rc=rc_fit / RC,
                   Gamma_decay_pct=100 * (1 - g_fit / float(run["gamma"])), uc_decay_pct=uc_decay,
                   drs_th12=rs - r12 / RC, dtheta_th12=ths - t12, drs_thmeas=rs - rme / RC, dtheta_thmeas=ths - tme,
                   centre_x_over_rc=cen[0] / RC, centre_y_over_rc=cen[1] / RC)
        # distance between the DEM and theory points in the plane, in r_c
        for tag, (rt, tt) in (("th12", (r12 / RC, t12)), ("thmeas", (rme / RC, tme))):
            row[f"dist_{tag}"] = float(np.hypot(rs * np.cos(ths) - rt * np.cos(tt), rs * np.sin(ths) - rt * np.sin(tt)))
        rows.append(row)
    return rows


def plot(rows: list[dict], path: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(12, 6))
    ax = axs[0]
    cols = {0.02: "C0", 0.03: "C1", 0.04: "C2", 0.05: "C3"}
    for g in sorted({r["Gamma_0"] for r in rows}):
        rr = [r for r in rows if r["Gamma_0"] == g]
        c = cols.get(round(g, 2), "k")
        xy = lambda a, b: (np.array([x[a] * np.cos(x[b]) for x in rr]), np.array([x[a] * np.sin(x[b]) for x in rr]))
        ax.plot(*xy("rs_th12", "theta_th12"), "o", color=c, ms=7, label=f"theory, 0.88 $\\Gamma_0$ ($\\Gamma_0$={g})")
        ax.plot(*xy("rs_thmeas", "theta_thmeas"), "x", color=c, ms=7)
        ax.plot(*xy("rs_th0", "theta_th0"), ".", color=c, ms=4, alpha=0.6)
        ax.plot(*xy("rs_dem", "theta_dem"), "o", mfc="none", color=c, ms=11)
        for x in rr:
            ax.annotate(str(x["case"]), (x["rs_dem"] * np.cos(x["theta_dem"]), x["rs_dem"] * np.sin(x["theta_dem"])),
                        fontsize=7, xytext=(5, 3), textcoords="offset points")
    ax.plot([], [], "ko", mfc="none", ms=11, label="DEM (one-way, NS vortex)")
    ax.plot([], [], "kx", label="theory, measured $\\Gamma_0$, $r_c$ (fit)")
    ax.plot([], [], "k.", alpha=0.6, label="theory, initial $\\Gamma_0$ (no decay)")
    ax.plot(0, 0, "k+", ms=12)
    ax.set_aspect("equal")
    ax.set_xlabel("$x_s / r_c$ (from the vorticity centroid)")
    ax.set_ylabel("$y_s / r_c$")
    ax.set_title("settling locations (Fig. 3)")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=2)
    ax.grid(alpha=0.3)
    ax = axs[1]
    case = [r["case"] for r in rows]
    ax.plot(case, [r["dist_th12"] for r in rows], "o", mfc="none", label="|DEM - theory(0.88 $\\Gamma_0$)|")
    ax.plot(case, [r["dist_thmeas"] for r in rows], "x", label="|DEM - theory(measured)|")
    ax.set_xlabel("Table I case")
    ax.set_ylabel("distance / $r_c$")
    ax.set_xticks(range(1, 15))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def run_record(case: dict, result: dict) -> dict:
    """The record of one Gamma_0 run of the study (``case``: its validated case, ``result``: its
    done.json) in the form :func:`assemble_rows` takes: the arrays of its ``track`` metric and
    the Table I case ids of its Gamma_0 (the bubble ids are the release order = the injection
    order of the study file)."""
    tr = result["metrics"]["track"]
    gamma = float(case["initial"]["params"]["gamma"])
    b = case["bubbles"]
    return dict(gamma=gamma, mesh=str(case["mesh"]["resolution"]), n_cells=result["cells"],
                case_ids=np.array([k for k, _ in table_cases(gamma)]),
                d_b=np.array([inj["diameter"] for inj in b["inject"]]), t=np.array(tr["t"]),
                xb=np.array(tr["xb"]), status=np.array(tr["status"]), centre=np.array(tr["centre"]),
                gamma_fit=np.array(tr["gamma_fit"]), rc_fit=np.array(tr["rc_fit"]),
                circ2rc=np.array(tr["circ2rc"]), t_avg=np.array(tr["window"]), dt=case["time"]["dt"],
                dt_b=-1.0 if b["adaptive"] else float(b["dt"]), wall_s=result["wall_s"], steps=result["steps"],
                name=result["name"])


def runs_from_results(res) -> list[dict]:
    """The records of the study's finished runs (:func:`run_record`), by Gamma_0 (``res``: a
    ufvm.study.analysis.StudyResults, the study as its summary says it ran)."""
    return sorted((run_record(res.case(r), r) for r in res.runs), key=lambda run: run["gamma"])


def assemble(out: Path, runs: list[dict], meta: dict):
    rows = []
    info = []
    for run in runs:
        rows += assemble_rows(run)
        info.append(dict(run=run["name"], gamma=run["gamma"], mesh=run["mesh"], cells=int(run["n_cells"]),
                         steps=int(run["steps"]), dt=run["dt"],
                         dt_b="adaptive" if run["dt_b"] < 0 else run["dt_b"], wall_s=round(float(run["wall_s"]), 1)))
    rows.sort(key=lambda r: r["case"])
    stem = meta["stem"]
    out.mkdir(parents=True, exist_ok=True)
    with (out / f"{stem}.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    d12 = np.array([r["dist_th12"] for r in rows])
    dme = np.array([r["dist_thmeas"] for r in rows])
    from ufvm.provenance import git_commit

    summary = dict(meta, commit=git_commit(root=ROOT), runs=info, n_cases=len(rows),
                   dist_th12_mean=float(np.nanmean(d12)), dist_th12_max=float(np.nanmax(d12)),
                   dist_thmeas_mean=float(np.nanmean(dme)), dist_thmeas_max=float(np.nanmax(dme)),
                   gamma_decay_pct={str(r["Gamma_0"]): r["Gamma_decay_pct"] for r in rows},
                   rc_fit_over_rc={str(r["Gamma_0"]): r["rc_fit_over_rc"] for r in rows},
                   uc_decay_pct={str(r["Gamma_0"]): r["uc_decay_pct"] for r in rows})
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=2) + "\n")
    mesh = runs[0]["mesh"] if runs else "?"
    plot(rows, out / f"{stem}.png", f"{mesh} mesh, dt = {meta['dt']} s, averaged over "
         f"t = {meta['t_avg'][0]}-{meta['t_avg'][1]} s; commit {summary['commit']}")
    print(f"{'case':>4} {'d_b':>5} {'G0':>5} {'rs DEM':>7} {'th DEM':>7} {'rs th12':>7} {'th th12':>7} "
          f"{'rs meas':>7} {'th meas':>7} {'d12':>6} {'dmeas':>6}")
    for r in rows:
        print(f"{r['case']:4d} {r['d_b_um']:5d} {r['Gamma_0']:5.2f} {r['rs_dem']:7.4f} {r['theta_dem']:7.4f} "
              f"{r['rs_th12']:7.4f} {r['theta_th12']:7.4f} {r['rs_thmeas']:7.4f} {r['theta_thmeas']:7.4f} "
              f"{r['dist_th12']:6.4f} {r['dist_thmeas']:6.4f}")
    print(f"wrote {out / (stem + '.csv')}, .png, .json")
    return rows, summary


def main(argv=None):
    from ufvm.study.analysis import parse_results

    a, res = parse_results(__doc__.splitlines()[0], study=str(STUDY.relative_to(ROOT)), name="fig3", argv=argv,
                           stem_help="output name stem (default fig3, of a --quick study fig3_quick)")
    runs = runs_from_results(res)
    t_avg = [float(x) for x in runs[0]["t_avg"]]
    dt_b = runs[0]["dt_b"]
    meta = dict(res.provenance("cases/gaussian_vortex/analysis.py", argv), mesh=runs[0]["mesh"], t_avg=t_avg,
                dt=runs[0]["dt"], dt_b="adaptive (0.5 tau_eff)" if dt_b < 0 else dt_b, gamma_reduction=REDUCTION,
                stem=a.stem or ("fig3_quick" if res.quick else "fig3"))
    assemble(a.out, runs, meta)


if __name__ == "__main__":
    main()
