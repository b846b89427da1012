"""Figs 6-7: one bubble in the Navier-Stokes Rankine vortex against direct integration -- the
figures and tables from the results of the study file (the flow runs are the study's; this
script integrates only the reference bubble in the analytic vortex).

    ufvm study cases/rankine_bubble/study.toml            # tiny, small, medium to 4 ms, then this
                                                          # script: results/rankine_bubble/
    ufvm study cases/rankine_bubble/study.toml --quick    # tiny only, 0.5 ms: results/rankine_bubble_quick/quick_*
    python cases/rankine_bubble/analysis.py [RESULTS] [--quick] [--out DIR]   # again, from summary.json

The reference is direct integration of the same bubble equations in the analytic vortex
(eqs 24-25, ``run_direct``, RK3 with dt_b = dt/m ~ 2e-6 s, recorded at the flow steps),
compared at the NS bubble's own time level (t^{n+1/2} for the staggered couplings).  Error
(Fig. 7): r_err(t) = |r_comp - r_dirint| / r_c with r the distance to the vortex axis; its L2
norm over time E = sqrt((1/T) int_0^T r_err^2 dt), and the observed order log(E_h / E_{h/2}) /
log(N_xy ratio).  A level still running is compared over the common time window.

Writes <out>/{<stem>trajectories.csv, <stem>errors.json (L2 norms, orders, study command,
commit), <stem>fig6_trajectory.png, <stem>fig7_error.png}; default out: the results folder.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
LEVELS = ("tiny", "small", "medium")
N_XY = {"tiny": 59, "small": 118, "medium": 236, "large": 472}


def direct(times: np.ndarray, dt_b_target: float = 2e-6, bubble_lag: float = 0.0):
    """Direct integration in the analytic Rankine vortex, positions at ``times`` (uniform).
    ``bubble_lag``: the NS bubble's time level lags the flow by this (staggered couplings
    record the bubble at t_b = t + 0.5 dt), so the reference is sampled at times + lag."""
    from ufvm.analytic.flows import RankineVortex
    from ufvm.bubbles.direct import rankine_reference_cloud, run_direct

    flow = RankineVortex()
    dt = 0.5 * float(times[1] - times[0])  # records at half flow steps: t^n and t^{n+1/2} exactly
    m = max(1, int(round(dt / dt_b_target)))
    c = rankine_reference_cloud(flow)
    tr = run_direct(flow, c, float(times[-1]) + bubble_lag, dt_b=dt / m, record_every=m)
    return tr


def errors(run: dict, ref_t: np.ndarray, ref_x: np.ndarray, rc: float = 9.486e-3) -> dict:
    """r_err(t) = |r_comp - r_dirint| / r_c at the NS record times (reference interpolated
    linearly when the times differ), its L2 norm over time, the max, and the position error."""
    t = run["t_bubble"]
    xr = np.stack([np.interp(t, ref_t, ref_x[:, k]) for k in range(2)], axis=1)
    r_c = np.hypot(run["x"][:, 0], run["x"][:, 1])
    r_d = np.hypot(xr[:, 0], xr[:, 1])
    rerr = np.abs(r_c - r_d) / rc
    perr = np.hypot(run["x"][:, 0] - xr[:, 0], run["x"][:, 1] - xr[:, 1]) / rc
    T = t[-1] - t[0]
    l2 = float(np.sqrt(np.trapezoid(rerr ** 2, t) / T))
    l2p = float(np.sqrt(np.trapezoid(perr ** 2, t) / T))
    return dict(t=t, r_comp=r_c / rc, r_dir=r_d / rc, r_err=rerr, pos_err=perr, L2=l2, L2_pos=l2p,
                max=float(rerr.max()), r_end_comp=float(r_c[-1] / rc), r_end_dir=float(r_d[-1] / rc))


def assemble(out: Path, runs: dict, meta: dict, stem: str = ""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rc = 9.486e-3
    out.mkdir(parents=True, exist_ok=True)
    # a level still running (or stopped) is compared over the common time window
    t_reached = {lv: float(run["t"][-1]) for lv, run in runs.items()}
    complete = {lv: bool(run.get("complete", True)) for lv, run in runs.items()}
    t_common = min(t_reached.values())
    for lv, run in runs.items():
        k = int(np.searchsorted(run["t"], t_common + 1e-12))
        for key in ("t", "x", "u", "status"):
            run[key] = run[key][:k]
        run["t_b"] = run["t_b"][: max(0, k - 1)]
    drift = {}
    for lv, run in runs.items():
        if "centroid" in run and len(run["centroid"]):
            c = np.asarray(run["centroid"])
            drift[lv] = float(np.hypot(c[:, 0], c[:, 1]).max() / rc)
    res = {}
    refs = {}
    for lv, run in runs.items():
        lag = float(run["t_b"][-1] - run["t"][-1]) if len(run["t_b"]) else 0.0
        run["t_bubble"] = run["t"] + lag  # staggered couplings: the bubble lives at t^{n+1/2} ...
        run["t_bubble"][0] = run["t"][0]  # ... except the release record
        tr = direct(run["t"], bubble_lag=lag)
        refs[lv] = tr
        res[lv] = errors(run, tr.t, tr.x[:, 0, :2], rc)
    order = {}
    lv_sorted = [lv for lv in LEVELS + ("large",) if lv in res]
    for a, b in zip(lv_sorted, lv_sorted[1:]):
        hr = N_XY[b] / N_XY[a]
        order[f"{a}->{b}"] = dict(L2=float(np.log(res[a]["L2"] / res[b]["L2"]) / np.log(hr)),
                                  L2_pos=float(np.log(res[a]["L2_pos"] / res[b]["L2_pos"]) / np.log(hr)),
                                  max=float(np.log(res[a]["max"] / res[b]["max"]) / np.log(hr)))
    # trajectories.csv: per level, per record
    with (out / f"{stem}trajectories.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["level", "t_s", "x_over_rc", "y_over_rc", "r_over_rc", "x_dir_over_rc", "y_dir_over_rc",
                    "r_dir_over_rc", "r_err", "pos_err"])
        for lv, run in runs.items():
            e = res[lv]
            tr = refs[lv]
            xr = np.stack([np.interp(e["t"], tr.t, tr.x[:, 0, k]) for k in range(2)], axis=1) / rc
            for i in range(len(e["t"])):
                w.writerow([lv, f"{e['t'][i]:.7g}", f"{run['x'][i, 0] / rc:.7g}", f"{run['x'][i, 1] / rc:.7g}",
                            f"{e['r_comp'][i]:.7g}", f"{xr[i, 0]:.7g}", f"{xr[i, 1]:.7g}", f"{e['r_dir'][i]:.7g}",
                            f"{e['r_err'][i]:.4e}", f"{e['pos_err'][i]:.4e}"])
    meta = dict(meta, t_common=t_common, t_reached=t_reached, complete=complete,
                max_vortex_centroid_offset_over_rc=drift or "not recorded (runs made before centroid tracking)")
    summary = dict(meta, commit=git_commit(root=ROOT), order=order, levels={
        lv: dict(cells=int(run["cells"]), n_xy=int(run["n_xy"]), dt=float(run["dt"]), steps=int(run["steps"]),
                 cfl=float(run["cfl"]), coupling=str(run["coupling"]), wall_s=round(float(run["wall_s"]), 1),
                 L2_r_err=res[lv]["L2"], L2_pos_err=res[lv]["L2_pos"], max_r_err=res[lv]["max"],
                 r_end_over_rc=res[lv]["r_end_comp"], r_end_dirint_over_rc=res[lv]["r_end_dir"],
                 u_max_end=float(run["u_max_end"]), bubble_status_end=int(run["status"][-1]))
        for lv, run in runs.items()})
    (out / f"{stem}errors.json").write_text(json.dumps(summary, indent=2) + "\n")
    # Fig. 6: trajectories
    sty = {"tiny": ("C3", "-."), "small": ("C1", "--"), "medium": ("C2", "--"), "large": ("C0", "-")}
    fig, axs = plt.subplots(1, 2, figsize=(11, 5.2))
    lv0 = max(runs, key=lambda k: len(refs[k].t))
    for ax, lim in zip(axs, (1.05, 0.15)):
        tr = refs[lv0]
        ax.plot(tr.x[:, 0, 0] / rc, tr.x[:, 0, 1] / rc, "c-", lw=3, alpha=0.6, label="direct integration")
        for lv, run in runs.items():
            c, ls = sty.get(lv, ("k", ":"))
            ax.plot(run["x"][:, 0] / rc, run["x"][:, 1] / rc, color=c, ls=ls, lw=1.2,
                    label=f"{lv} ({int(run['n_xy'])}$^2$, {int(run['cells'])} cells)")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_xlabel("$x / r_c$")
        ax.set_ylabel("$y / r_c$")
    axs[0].set_title("(a) bubble trajectory, NS Rankine vortex vs direct integration")
    axs[1].set_title("(b) near the vortex centre")
    axs[0].legend(fontsize=8, loc="lower left")
    fig.suptitle(f"d_b = 100 um, r_0 = 0.95 r_c, T = {t_common * 1e3:.3g} ms; commit {summary['commit']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"{stem}fig6_trajectory.png", dpi=130)
    plt.close(fig)
    # Fig. 7: error in time and L2 norm vs h
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    for lv in lv_sorted:
        c, ls = sty.get(lv, ("k", ":"))
        e = res[lv]
        axs[0].semilogy(e["t"] * 1e3, np.maximum(e["r_err"], 1e-12), color=c, ls=ls, label=f"{lv}: L2 = {e['L2']:.2e}")
    axs[0].set_xlabel("t [ms]")
    axs[0].set_ylabel("$r_{err} = |r_{comp} - r_{dirint}| / r_c$")
    axs[0].legend(fontsize=8)
    axs[0].grid(alpha=0.3, which="both")
    h = np.array([1.0 / N_XY[lv] for lv in lv_sorted])
    e2 = np.array([res[lv]["L2"] for lv in lv_sorted])
    ep = np.array([res[lv]["L2_pos"] for lv in lv_sorted])
    axs[1].loglog(h * N_XY["tiny"], e2, "o-", label="L2 of $r_{err}$")
    axs[1].loglog(h * N_XY["tiny"], ep, "s--", label="L2 of |x - x_dirint|/$r_c$")
    axs[1].loglog(h * N_XY["tiny"], e2[0] * (h / h[0]) ** 2, "k:", label="slope 2")
    axs[1].loglog(h * N_XY["tiny"], e2[0] * (h / h[0]) ** 1, "k-.", lw=0.8, label="slope 1")
    axs[1].set_xlabel("h / h_tiny")
    axs[1].set_ylabel("L2 error over time")
    axs[1].legend(fontsize=8)
    axs[1].grid(alpha=0.3, which="both")
    axs[1].set_title("orders: " + ", ".join(f"{k} {v['L2']:.2f}" for k, v in order.items()), fontsize=9)
    fig.tight_layout()
    fig.savefig(out / f"{stem}fig7_error.png", dpi=130)
    plt.close(fig)
    print(f"{'level':>7} {'cells':>7} {'dt':>9} {'steps':>5} {'L2 r_err':>9} {'L2 pos':>9} {'max r_err':>9} {'r_end':>7} {'r_end dir':>9}")
    for lv in lv_sorted:
        s = summary["levels"][lv]
        print(f"{lv:>7} {s['cells']:7d} {s['dt']:9.3e} {s['steps']:5d} {s['L2_r_err']:9.3e} {s['L2_pos_err']:9.3e} "
              f"{s['max_r_err']:9.3e} {s['r_end_over_rc']:7.4f} {s['r_end_dirint_over_rc']:9.4f}")
    for k, v in order.items():
        print(f"order {k}: L2 {v['L2']:.2f}, L2 pos {v['L2_pos']:.2f}, max {v['max']:.2f}")
    print(f"wrote {out}/{stem}errors.json, trajectories.csv, fig6_trajectory.png, fig7_error.png")
    return summary


def git_commit(root=None) -> str:
    from ufvm.provenance import git_commit as _gc

    return _gc(root=root)


def runs_from_results(res) -> dict:
    """The study's runs by level, in the form :func:`assemble` takes (bubble 0's record;
    ``res``: a ufvm.study.analysis.StudyResults)."""
    runs = {}
    for r in res.runs:
        tr = r["metrics"]["track"]
        case = res.case(r)
        lv = str(case["mesh"]["resolution"])
        x, u = np.array(tr["x"])[:, 0, :], np.array(tr["u"])[:, 0, :]
        runs[lv] = dict(level=lv, n_xy=N_XY.get(lv, 0), cells=r["cells"], dt=case["time"]["dt"], steps=r["steps"],
                        cfl=tr["cfl0"], coupling=case["bubbles"]["coupling"], t=np.array(tr["t"]), x=x, u=u,
                        status=np.array(tr["status"])[:, 0], t_b=np.array(tr["t_b"]), u_max_end=tr["u_max_end"],
                        wall_s=r["wall_s"], t_end=case["time"]["end"], complete=True,
                        t_centroid=np.array(tr["t_centroid"]), centroid=np.array(tr["centroid"]))
    order = [lv for lv in LEVELS + ("large",) if lv in runs]
    return {lv: runs[lv] for lv in order}


def main(argv=None):
    from ufvm.study.analysis import parse_results

    a, res = parse_results(__doc__.splitlines()[0], study="cases/rankine_bubble/study.toml", name="rankine_bubble",
                           argv=argv, stem_help="prefix of the output names (default '', of a --quick study 'quick_')")
    runs = runs_from_results(res)
    stem = a.stem if a.stem is not None else ("quick_" if res.quick else "")
    meta = dict(res.provenance("cases/rankine_bubble/analysis.py", argv), t_end=max(r["t_end"] for r in runs.values()),
                levels_run=list(runs),
                note="large (472^2 x 8, 1.8M cells) not run: does not fit the time budget on 2 shared cores")
    assemble(a.out, runs, meta, stem)


if __name__ == "__main__":
    main()
