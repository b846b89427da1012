"""Figs 6-7: one bubble in the Navier-Stokes Rankine vortex against direct integration.

The section III.B bubble (d_b = 100 um, rho_b = 1 kg/m^3, released at r_0/r_c = 0.95,
theta = 0 with the local liquid velocity) is tracked in the Navier-Stokes Rankine flow
(cases/rankine_bubble/case.toml: Gamma = 1.91511 m^2/s, r_c = 9.486 mm, R = 5 r_c, no-slip
wall, periodic z, volumetric coupling) on the meshes tiny / small / medium (59^2 x 2,
118^2 x 3, 236^2 x 4 prisms: the in-plane spacing halves at each level; the paper's large
472^2 x 8 = 1.8M cells does not fit in this study's budget), and by direct integration of
the same bubble equations in the analytic vortex (eqs 24-25, ``run_direct``, RK3 with
dt_b = dt/m ~ 2e-6 s, recorded at the flow steps).

The flow step is chosen per mesh from the solver's Courant number at t = 0 (``--cfl``,
default 0.5; u_max = 32 m/s), rounded so that the run ends exactly at ``--t-end`` (default
5 ms: the bubble reaches r ~ 0.05 r_c).  Error (Fig. 7): r_err(t) = |r_comp - r_dirint| / r_c
with r the distance to the vortex axis; its L2 norm over time,
E = sqrt((1/T) int_0^T r_err^2 dt), and the observed order log2(E_h / E_{h/2}).

    python cases/rankine_bubble/run.py              # tiny, small, medium (separate processes)
    python cases/rankine_bubble/run.py --quick      # tiny only, 0.5 ms: pipeline check
    python cases/rankine_bubble/run.py --levels tiny small --t-end 3e-3
    python cases/rankine_bubble/run.py --assemble-only

Writes results/rankine_bubble/: trajectories.csv, errors.json (L2 norms, orders, command,
commit), fig6_trajectory.png, fig7_error.png, runs/<level>.npz (+ .log).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CASE = Path(__file__).resolve().parent / "case.toml"
LEVELS = ("tiny", "small", "medium")
N_XY = {"tiny": 59, "small": 118, "medium": 236, "large": 472}


def build_case(level: str, t_end: float, dt: float = 1e-5, coupling: str | None = None) -> dict:
    from ufvm.case.loader import validate_dict

    raw = tomllib.loads(CASE.read_text())
    raw["mesh"]["resolution"] = level
    raw["time"]["end"] = t_end
    raw["time"]["dt"] = dt
    if coupling:
        raw["bubbles"]["coupling"] = coupling
    raw.pop("output", None)
    raw.pop("checkpoint", None)
    return validate_dict(raw, name=f"rankine_bubble_{level}")


def choose_dt(dt_cfl: float, t_end: float) -> tuple[float, int]:
    """Largest dt <= dt_cfl that divides t_end (n steps)."""
    n = int(np.ceil(t_end / dt_cfl - 1e-9))
    return t_end / n, n


def ns_run(level: str, t_end: float, cfl: float = 0.5, coupling: str | None = None, log=print, save=None,
           save_every: int = 10, centroid_every: int = 5) -> dict:
    """Navier-Stokes run on one mesh; the bubble recorded at every flow step.  ``save(d)`` is
    called with the partial record every ``save_every`` steps (d["complete"] = False)."""
    from ufvm.driver import Driver
    from ufvm.loop import Simulation
    from ufvm.plugins import Probe, vortex_centre

    T0 = time.perf_counter()
    case = build_case(level, t_end, coupling=coupling)
    # the flow step from the solver's Courant number of the initial field
    sim = Simulation(case)
    dt, n = choose_dt(sim.solver.dt_for_cfl(cfl), t_end)
    cfl0 = sim.solver.cfl(dt)
    t_setup = time.perf_counter() - T0
    T, X, U, S = [sim.t], [sim.cloud.x[0].copy()], [sim.cloud.u[0].copy()], [int(sim.cloud.status[0])]
    tb = []
    TC, CEN = [], []  # vorticity centroid (eq. 28, clockwise vorticity, 2 r_c window)

    def record(drv):
        T.append(sim.t)
        X.append(sim.cloud.x[0].copy())
        U.append(sim.cloud.u[0].copy())
        S.append(int(sim.cloud.status[0]))
        tb.append(sim.t_b)

    def centroid(drv=None):
        c = vortex_centre(sim, seed=CEN[-1] if CEN else (0.0, 0.0), radius=2 * 9.486e-3, sign=-1)
        TC.append(sim.t)
        CEN.append(c)

    def partial(drv):
        save(dict(level=level, n_xy=N_XY.get(level, 0), cells=sim.mesh.n_cells, dt=dt, steps=n, cfl=cfl0,
                  coupling=case["bubbles"]["coupling"], t=np.array(T), x=np.array(X), u=np.array(U),
                  status=np.array(S), t_b=np.array(tb), u_max_end=np.nan, wall_s=time.perf_counter() - T0,
                  setup_s=t_setup, t_end=t_end, complete=False, t_centroid=np.array(TC),
                  centroid=np.array(CEN)))

    def report(drv):
        r = np.hypot(*X[-1][:2]) / 9.486e-3
        log(f"{level}: step {drv.n}/{n} t={sim.t * 1e3:.3f} ms r/r_c={r:.4f} wall={time.perf_counter() - T0:.0f}s",
            flush=True)

    plugins = [Probe(record), Probe(centroid, when=lambda d: d.n % centroid_every == 0 or d.n == n, at_start=True),
               Probe(report, when=lambda d: d.n % max(1, n // 10) == 0 or d.n == n)]
    if save is not None:
        plugins.insert(2, Probe(partial, when=lambda d: d.n % save_every == 0 and d.n < n))
    Driver(sim, plugins, n_steps=n, dt=dt).run()
    s = sim.solver
    umax = float(np.sqrt((s.u ** 2).sum(1)).max())
    return dict(level=level, n_xy=N_XY.get(level, 0), cells=sim.mesh.n_cells, dt=dt, steps=n, cfl=cfl0,
                coupling=case["bubbles"]["coupling"], t=np.array(T), x=np.array(X), u=np.array(U),
                status=np.array(S), t_b=np.array(tb), u_max_end=umax, wall_s=time.perf_counter() - T0,
                setup_s=t_setup, t_end=t_end, complete=True, t_centroid=np.array(TC), centroid=np.array(CEN))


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


def load_run(path: Path) -> dict:
    z = np.load(path, allow_pickle=False)
    return {k: (z[k].item() if z[k].ndim == 0 else z[k]) for k in z.files}


def git_commit() -> str:
    from ufvm.provenance import git_commit as _gc

    return _gc(root=ROOT)


def assemble(out: Path, levels: list[str], meta: dict, stem: str = ""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rc = 9.486e-3
    runs = {}
    for lv in levels:
        p = out / "runs" / f"{lv}.npz"
        if p.exists():
            runs[lv] = load_run(p)
    if not runs:
        raise SystemExit(f"no runs under {out / 'runs'}")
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
    summary = dict(meta, commit=git_commit(), order=order, levels={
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny mesh only, 0.5 ms")
    ap.add_argument("--levels", nargs="+", default=None, help="meshes (default tiny small medium)")
    ap.add_argument("--t-end", type=float, default=None, help="simulated time [s] (default 5e-3)")
    ap.add_argument("--cfl", type=float, default=0.5, help="Courant number of the flow step at t = 0")
    ap.add_argument("--coupling", default=None, help="override the case's coupling (default volumetric)")
    ap.add_argument("--jobs", type=int, default=3, help="levels at a time (separate processes)")
    ap.add_argument("--serial", action="store_true")
    ap.add_argument("--out", default=None, help="default results/rankine_bubble")
    ap.add_argument("--assemble-only", action="store_true")
    ap.add_argument("--run-command", action="append", default=None,
                    help="with --assemble-only: the command(s) that ran the levels, recorded in errors.json")
    ap.add_argument("--stem", default=None, help="prefix of the output names (default '', quick: 'quick_')")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    levels = a.levels or (["tiny"] if a.quick else list(LEVELS))
    t_end = a.t_end or (5e-4 if a.quick else 5e-3)
    out = Path(a.out) if a.out else ROOT / "results" / "rankine_bubble"
    stem = a.stem if a.stem is not None else ("quick_" if a.quick else "")
    rundir = out / "runs"
    rundir.mkdir(parents=True, exist_ok=True)

    def save(res):
        p = rundir / f"{res['level']}.npz"
        tmp = rundir / f".{res['level']}.tmp.npz"
        np.savez(tmp, **res)
        os.replace(tmp, p)

    def one(lv):
        res = ns_run(lv, t_end, a.cfl, a.coupling, save=save)
        save(res)
        print(f"{lv}: {res['steps']} steps of {res['dt']:.3e} s on {res['cells']} cells in {res['wall_s']:.0f} s", flush=True)

    if a.worker:
        one(a.worker)
        return
    T0 = time.time()
    if not a.assemble_only:
        if a.serial or len(levels) == 1:
            for lv in levels:
                one(lv)
        else:
            env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
            base = [sys.executable, str(Path(__file__).resolve()), "--t-end", str(t_end), "--cfl", str(a.cfl),
                    "--out", str(out)] + (["--coupling", a.coupling] if a.coupling else [])
            todo, procs = list(levels), []
            while todo or procs:
                while todo and len(procs) < max(1, a.jobs):
                    lv = todo.pop(0)
                    logf = (rundir / f"{lv}.log").open("w")
                    procs.append((lv, subprocess.Popen(base + ["--worker", lv], env=env, stdout=logf,
                                                       stderr=subprocess.STDOUT, cwd=ROOT)))
                time.sleep(1.0)
                for lv, p in list(procs):
                    if p.poll() is not None:
                        procs.remove((lv, p))
                        if p.returncode:
                            raise SystemExit(f"level {lv} failed (rc {p.returncode}); see {rundir / (lv + '.log')}")
                        print(f"{lv} done ({time.time() - T0:.0f} s)", flush=True)
    cmd = "python cases/rankine_bubble/run.py " + " ".join(sys.argv[1:] if argv is None else argv)
    meta = dict(command=cmd.strip(), t_end=t_end, cfl_target=a.cfl, levels_requested=levels,
                wall_s_total=round(time.time() - T0, 1), run_commands=a.run_command or [cmd.strip()],
                note="large (472^2 x 8, 1.8M cells) not run: does not fit the time budget on 2 shared cores")
    assemble(out, levels, meta, stem)


if __name__ == "__main__":
    main()
