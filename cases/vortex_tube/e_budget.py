"""Where E (eq. 32, Table VII) comes from: the change of the L_vx decay rate that volumetric
coupling makes, against the torque of the settled bubbles' buoyancy about the core, and the
one-way decay rate it is divided by, against the paper's (this script runs no flow).

    python cases/vortex_tube/e_budget.py [RESULTS] [--out DIR]

RESULTS (default results/vortex_tube) is the x C study's results folder: its tables.json
(analysis.py's eps, E, r_s, theta_s) and the runs' bubbles.csv in RESULTS/runs (flat copy).

The reasoning, measured here.  With volumetric coupling the fluid's weight is rho_l theta_l g
(eqs. 11-15): where a bubble displaces fluid, the hydrostatic pressure pushes the fluid up by
rho_l g V_b.  A settled bubble sits at a fixed point of the core, x_b - x_c in front of it, so
the core feels the torque T_b = sum_b rho_l |g| V_b (x_b - x_c) every step; pressure exerts no
torque on a disc about its own centre, so T_b goes into L_vx (eq. 30) in full and
eps_volumetric - eps_one-way = -T_b (sense: L_vx > 0 for the paper's clockwise vortex).  Then
E = -T_b / eps_one-way x 100.  The paper's settling points give its T_b (Table VI), and its E
then gives the one-way eps that it divided by: eps_paper = -T_b(paper) / (E_paper / 100).

Per case: d_eps = eps_vol - eps_one (the tables'), T_b from the bubbles over the decay window
(the mean over the samples of the volumetric run with X_c in the window), their ratio; the same
for two-way (whose reaction is the bubble's own inertia, ~0: no buoyancy term); T_b of the
paper's (r_s, theta_s) and the eps_paper it implies, beside our eps_one-way.

Writes DIR/e_budget.csv, e_budget.json (rows, per-strength summary, command, commit) and
e_budget.png; default DIR: RESULTS/e_budget.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
COLUMNS = ["case", "C", "d_um", "eps_oneway", "d_eps_volumetric", "torque_volumetric", "ratio_volumetric",
           "d_eps_two_way", "torque_two_way", "torque_paper", "paper_E", "E", "E_viscous", "eps_paper_implied",
           "eps_paper_over_ours"]


def fluid_constants(case_file: Path = ROOT / "cases/vortex_tube/case.toml") -> tuple[float, float, float]:
    """(rho_l [kg/m^3], |g| [m/s^2], mu [Pa s]) of the vortex-tube case file."""
    c = tomllib.loads(case_file.read_text())
    return (float(c["fluid"]["rho"]), float(np.linalg.norm(c["physics"]["gravity"])), float(c["fluid"]["mu"]))


def buoyancy_torque(b: dict, x_window, rho: float, g: float) -> float:
    """Mean over the samples with the core's X_c in ``x_window`` [m] of sum over the bubbles
    of rho g V_b (x_b - x_c) [N m] (positive: counter-clockwise, the sense that slows the
    paper's clockwise vortex).  ``b``: the columns of a bubbles.csv (t, d_um, x, xc)."""
    t, x, xc, d = (np.atleast_1d(b[k]) for k in ("t", "x", "xc", "d_um"))
    m = (xc >= x_window[0]) & (xc <= x_window[1])
    if not m.any():
        raise ValueError(f"no bubble sample with X_c in {x_window}")
    v = rho * g * np.pi / 6.0 * (d[m] * 1e-6) ** 3 * (x[m] - xc[m])
    tt = t[m]
    times = np.unique(tt)
    per_t = np.bincount(np.searchsorted(times, tt), weights=v, minlength=times.size)
    return float(per_t.mean())


def viscous_torque(cells: dict, rc: float, mu: float, lz: float, area: float, ring: float) -> float:
    """The viscous torque on the disc r < rc about the core [N m], 2 pi rc^2 L_z mu (omega -
    2 u_theta / r) at r = rc (the sense of L_vx: negative slows the clockwise vortex), from a
    core snapshot (dx, dy, omega_z of the cells near the core): u_theta(rc) from the circulation
    of the cells inside, omega the mean over the cells within ``ring`` of r = rc."""
    r = np.hypot(cells["dx"], cells["dy"])
    w = -np.asarray(cells["omega_z"])  # the clockwise vortex's vorticity as positive
    gam = float((w[r < rc] * area).sum())
    om = float(w[np.abs(r - rc) < ring].mean())
    return 2.0 * np.pi * rc**2 * lz * mu * (om - gam / (np.pi * rc**2))


def paper_torque(rs_over_rc: float, theta: float, d_um: float, n: int, rc: float, rho: float, g: float) -> float:
    """T_b of n bubbles at the paper's settling point (r_s / r_c, theta_s from the horizontal)."""
    return n * rho * g * np.pi / 6.0 * (d_um * 1e-6) ** 3 * rs_over_rc * rc * np.cos(theta)


def budget(results: Path) -> dict:
    from ufvm.data import load_paper_tables
    from ufvm.study.metrics_vortex_tube import H_JET, RC_PAPER

    P = load_paper_tables()
    T = json.loads((results / "tables.json").read_text())
    summ = json.loads((results / "summary.json").read_text())
    tr = next(m for m in summ["config"]["metric"] if m["name"] == "track")
    n_b = next(a for a in summ["config"]["sweep"] if a["name"] == "bubbles")
    from ufvm.mesh.library import vortex_tube as vt

    rho, g, mu = fluid_constants()
    nx, ny, _, _ = vt.parse_res("full-2d")
    dx, dy = vt.LX / nx, -vt.Y_BOTTOM / ny  # the study grid's cells (800 x 121, uniform)
    rows = []
    for r in T["cases"]:
        C, d = r["C"], r["d_um"]
        pre = T["precursors"][f"C{C:.1f}"]
        # the window as analysis.windows takes it: shifted only under relative_to (--quick)
        shift = (float(pre["X_c_at_inject_over_hjet"]) - float(tr["relative_to"])
                 if tr.get("relative_to") is not None else 0.0)
        xw = [(v + shift) * H_JET for v in tr["decay_window"]]
        # the r_c disc throughout (eps_oneway and E_rc of tables.json: Table VII's E takes
        # analysis.LVX_DISC; lvx_radii.py compares the discs)
        row = {"case": r["case"], "C": C, "d_um": d, "eps_oneway": r["eps_oneway"], "E": r.get("E_rc", r["E"]),
               "paper_E": r["paper_E"]}
        for cp, key, col in (("volumetric", "eps_volumetric", "volumetric"), ("two-way", "eps_twoway", "two_way")):
            f = results / "runs" / f"C{C:.1f}_d{d}_{cp}__bubbles.csv"
            b = np.genfromtxt(f, delimiter=",", names=True)
            row[f"torque_{col}"] = buoyancy_torque(b, xw, rho, g)
            row[f"d_eps_{col}"] = r[key] - r["eps_oneway"]
        row["ratio_volumetric"] = -row["d_eps_volumetric"] / row["torque_volumetric"]
        k = r["case"] - 1
        rs, th = P["table_VI_volumetric_rs_theta"][k]
        count = n_b["values"][0][n_b["keys"].index("bubbles.inject")][0]["count"]
        row["torque_paper"] = paper_torque(rs, th, d, count, RC_PAPER, rho, g)
        row["eps_paper_implied"] = -row["torque_paper"] / (r["paper_E"] / 100.0)
        row["eps_paper_over_ours"] = row["eps_paper_implied"] / r["eps_oneway"]
        rows.append(row)
    per_C = {}
    for C in sorted({r["C"] for r in rows}):
        rs = [r for r in rows if r["C"] == C]
        big = [r for r in rs if r["d_um"] >= 900]
        per_C[f"C{C:.1f}"] = {
            "eps_oneway": rs[0]["eps_oneway"],
            "eps_paper_implied_range": [min(r["eps_paper_implied"] for r in rs), max(r["eps_paper_implied"] for r in rs)],
            "eps_paper_over_ours_range": [min(r["eps_paper_over_ours"] for r in rs),
                                          max(r["eps_paper_over_ours"] for r in rs)],
            "ratio_volumetric_d900_1100": [r["ratio_volumetric"] for r in big]}
        # the one-way core's viscous torque at r_c: at the release (the precursor's end
        # snapshot) and at X_c = 5.8 h_jet (the one-way run's Fig 16 snapshot)
        vis = []
        for f in (f"pre_C{C:.1f}__core_fig11cd.csv", f"C{C:.1f}_one-way__core_fig16.csv"):
            cells = np.genfromtxt(results / "runs" / f, delimiter=",", names=True)
            vis.append(viscous_torque(cells, RC_PAPER, mu, vt.LZ, dx * dy, ring=0.5 * max(dx, dy)))
        per_C[f"C{C:.1f}"].update(viscous_torque_release=vis[0], viscous_torque_x58=vis[1],
                                  eps_oneway_over_viscous=rs[0]["eps_oneway"] / np.mean(vis),
                                  eps_paper_over_viscous=float(np.mean([r["eps_paper_implied"] for r in big]) / np.mean(vis)))
    # E with the one-way decay replaced by its viscous part (a diagnostic, not eq. 32): does the
    # spread of Fig 21 come from the per-strength denominators?
    from ufvm.diagnostics.series import fit_line

    rrel = {r["case"]: r["R_rel"] for r in T["cases"]}
    fits = {}
    for key, den in (("E", lambda r: r["eps_oneway"]),
                     ("E_viscous", lambda r: np.mean([per_C[f"C{r['C']:.1f}"]["viscous_torque_release"],
                                                      per_C[f"C{r['C']:.1f}"]["viscous_torque_x58"]]))):
        for r in rows:
            r[key] = -r["torque_volumetric"] / den(r) * 100.0 if key != "E" else r["E"]
        sl, ic, r2 = fit_line([rrel[r["case"]] for r in rows], [r[key] for r in rows])
        fits[key] = {"slope": sl, "intercept": ic, "R2": r2}
    return {"rows": rows, "per_strength": per_C, "fig21_fits": fits, "rho_l": rho, "g": g, "mu": mu}


def plot(res: dict, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = res["rows"]
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    cols = {1.0: "tab:blue", 1.3: "tab:orange", 1.6: "tab:green"}
    ax = axs[0]
    for r in rows:
        ax.loglog(r["torque_volumetric"], -r["d_eps_volumetric"], "o", color=cols[r["C"]])
        ax.loglog(r["torque_two_way"], max(abs(r["d_eps_two_way"]), 1e-11), "x", color=cols[r["C"]])
    lim = [3e-9, 5e-7]
    ax.plot(lim, lim, "k--", lw=1, label="d eps = -T_b")
    for C, c in cols.items():
        ax.plot([], [], "o", color=c, label=f"C = {C} volumetric")
    ax.plot([], [], "kx", label="two-way (|d eps|)")
    ax.set_xlabel("buoyancy torque of the settled bubbles T_b [N m]")
    ax.set_ylabel("-(eps_coupled - eps_one-way) [N m]")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    ax = axs[1]
    for C, c in cols.items():
        rs = [r for r in rows if r["C"] == C]
        ax.plot([r["d_um"] for r in rs], [-r["eps_paper_implied"] for r in rs], "^--", color=c,
                label=f"C = {C}: the paper's, from its T_b / E")
        ax.axhline(-rs[0]["eps_oneway"], color=c, lw=1.5, label=f"C = {C}: ours (one-way run)")
    ax.set_xlabel("d_b [um]")
    ax.set_ylabel("-eps one-way (L_vx decay rate) [N m]")
    ax.set_ylim(0, None)
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    from ufvm.provenance import git_commit
    from ufvm.study.analysis import command_line
    from ufvm.study.metrics_vortex_tube import write_csv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", default="results/vortex_tube")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    results = Path(a.results)
    out = Path(a.out) if a.out else results / "e_budget"
    out.mkdir(parents=True, exist_ok=True)
    res = budget(results)
    res.update(command=command_line("cases/vortex_tube/e_budget.py", argv), commit=git_commit())
    write_csv(out / "e_budget.csv", COLUMNS, [[r[k] for k in COLUMNS] for r in res["rows"]])
    (out / "e_budget.json").write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")
    plot(res, out / "e_budget.png", "vortex tube x C study: E's numerator against the bubbles' buoyancy torque, "
         "its denominator against the paper's")
    for r in res["rows"]:
        print(f"case {r['case']:2d}: d_eps/-T_b {r['ratio_volumetric']:.2f}  eps_paper/ours {r['eps_paper_over_ours']:.2f}")
    print(json.dumps(res["per_strength"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
