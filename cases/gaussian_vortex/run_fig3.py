"""Fig. 3: the 14 Table I cases, one-way bubbles in the Navier-Stokes Gaussian vortex.

One fluid run per Gamma_0 (0.02, 0.03, 0.04, 0.05 m^2/s) carries all the one-way bubbles of
that Gamma_0 (they cannot change the flow).  Each run starts from eq. 16 (clockwise,
r_c = 11.45 mm) in the 7 r_c x 7 r_c x 0.4 r_c box (no-slip in x and y, periodic in z),
dt = 4e-4 s, bubbles released at the first step at r = r_c, theta = 0 with the local liquid
velocity, RK3 with the adaptive bubble step (docs/decisions.md "Bubble time step"; the fixed
2e-6 s step is ``--dt-b 2e-6``).  Every ``--sample-every`` flow steps in the averaging window
[1.8, 1.9] s after injection the bubble position is measured relative to the vorticity
centroid (eq. 28, clockwise vorticity only, window 2 r_c following the vortex) and averaged.

Theory (eqs 19-23, corrected sign, ``settling_location``): (a) Gamma_0 lowered by 12 % as in
the paper; (b) the decay the solver actually shows: eq. 18 fitted (Gamma_0 and r_c) to the
azimuthally averaged vorticity about the centroid, averaged over the same window.

    python cases/gaussian_vortex/run_fig3.py                   # 64x64x4 (Table II), 4 runs
    python cases/gaussian_vortex/run_fig3.py --mesh 64x1       # one-cell-thick 2D variant
    python cases/gaussian_vortex/run_fig3.py --quick           # 16x16x2, 0.02 s: pipeline check
    python cases/gaussian_vortex/run_fig3.py --assemble-only   # re-make csv/png/json from runs/

Each Gamma_0 run is a separate process (``--jobs`` at a time, numba single-threaded) writing
``<out>/runs/<mesh>_G<gamma>.npz``; then fig3.csv, fig3.png, fig3.json are assembled.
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
GAMMAS = (0.02, 0.03, 0.04, 0.05)
RC = 11.45e-3
ETA1 = 1.27
REDUCTION = 0.12  # the paper's Gamma_0 reduction in the theory (constants.GAUSS_GAMMA_DECAY)


def table_cases(gamma: float) -> list[tuple[int, float]]:
    from ufvm import constants as C

    return [(k, d) for k, (d, g, _) in sorted(C.TABLE_I.items()) if abs(g - gamma) < 1e-12]


def build_case(gamma: float, mesh: str, t_end: float, dt: float = 4e-4, dt_b: float | None = None) -> dict:
    """The validated case dict of one Gamma_0 run: cases/gaussian_vortex/case.toml with the
    Table I bubbles of that Gamma_0 (the mesh's z mid-plane)."""
    from ufvm.case.loader import validate_dict

    raw = tomllib.loads(CASE.read_text())
    raw["mesh"]["resolution"] = mesh
    raw["initial"]["params"]["gamma"] = float(gamma)
    raw["time"]["dt"] = dt
    raw["time"]["end"] = t_end
    raw["bubbles"].pop("dt", None)
    if dt_b is None:
        raw["bubbles"]["adaptive"] = True
    else:
        raw["bubbles"]["dt"] = float(dt_b)
        raw["bubbles"]["adaptive"] = False
    zmid = 0.2 * RC  # box z in [0, 0.4 r_c]
    raw["bubbles"]["inject"] = [{"position": [RC, 0.0, zmid], "diameter": d, "velocity": "fluid", "density": 1.2}
                                for _, d in table_cases(gamma)]
    raw.pop("output", None)
    raw.pop("checkpoint", None)
    return validate_dict(raw, name=f"fig3_G{gamma}")


# ------------------------------------------------------------------------ measurement
def vortex_state(mesh, solver, seed, rc=RC):
    """(centre (2,), fitted Gamma_0, fitted r_c, circulation within 2 r_c) of the clockwise
    vortex: eq. 28 centroid of omega_z < 0 in a 2 r_c window, eq. 18 fitted to the radial
    vorticity profile about it (r < 2.5 r_c)."""
    from ufvm.diagnostics.vortex import (circulation, fit_gaussian_profile, radial_profile, vorticity,
                                         vorticity_centroid)

    om = vorticity(solver)[:, 2]
    X = mesh.cell_centroid
    V = mesh.cell_volume
    c = np.array(vorticity_centroid(X, om, V, seed=seed, radius=2 * rc, sign=-1))
    r, w = radial_profile(X, om, c, 2.5 * rc, n_r=40, volume=V)
    g_fit, rc_fit, _ = fit_gaussian_profile(r, w, ETA1, rc_guess=rc)
    lz = float(mesh.bbox[1, 2] - mesh.bbox[0, 2])
    circ = -circulation(X, om, V, c, 2 * rc, lz)
    return c, g_fit, rc_fit, circ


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


def fluid_run(gamma: float, mesh: str, t_end: float, t_avg: tuple[float, float], sample_every: int = 5,
              dt_b: float | None = None, record_dt: float = 0.05, log=print) -> dict:
    """One Navier-Stokes Gaussian-vortex run with the Table I bubbles of ``gamma``; returns the
    samples (time series) as arrays."""
    from ufvm.driver import Driver
    from ufvm.loop import Simulation
    from ufvm.plugins import Probe

    case = build_case(gamma, mesh, t_end, dt_b=dt_b)
    T0 = time.perf_counter()
    sim = Simulation(case)
    dt = case["time"]["dt"]
    n_steps = int(round(t_end / dt))
    ids = [k for k, _ in table_cases(gamma)]
    seed = np.zeros(2)
    rec_every = max(1, int(round(record_dt / dt)))
    T, XB, CEN, GF, RF, CIRC, ST = [], [], [], [], [], [], []

    def sample(drv=None):
        nonlocal seed
        c, gf, rf, ci = vortex_state(sim.mesh, sim.solver, seed)
        seed = c
        order = np.argsort(sim.cloud.id)
        T.append(sim.t)
        XB.append(sim.cloud.x[order, :2].copy())
        ST.append(sim.cloud.status[order].copy())
        CEN.append(c)
        GF.append(gf)
        RF.append(rf)
        CIRC.append(ci)

    def due(drv):  # in the averaging window every sample_every steps, else every record_dt
        n = drv.n
        in_avg = t_avg[0] - 1e-9 <= sim.t <= t_avg[1] + 1e-9
        return (in_avg and n % sample_every == 0) or n % rec_every == 0 or n == n_steps

    def report(drv):
        log(f"G={gamma} {mesh}: step {drv.n}/{n_steps} t={sim.t:.4f} wall={time.perf_counter() - T0:.0f}s "
            f"centre=({CEN[-1][0] * 1e3:.3f},{CEN[-1][1] * 1e3:.3f}) mm Gfit={GF[-1]:.5f} rcfit={RF[-1] * 1e3:.3f} mm",
            flush=True)

    plugins = [Probe(sample, when=due, at_start=True), Probe(report, every=max(1, n_steps // 20))]
    Driver(sim, plugins, n_steps=n_steps, dt=dt).run()
    return dict(gamma=gamma, mesh=mesh, n_cells=sim.mesh.n_cells, case_ids=np.array(ids),
                d_b=np.array([d for _, d in table_cases(gamma)]), t=np.array(T), xb=np.array(XB),
                status=np.array(ST), centre=np.array(CEN), gamma_fit=np.array(GF), rc_fit=np.array(RF),
                circ2rc=np.array(CIRC), t_avg=np.array(t_avg), dt=dt, dt_b=-1.0 if dt_b is None else dt_b,
                wall_s=time.perf_counter() - T0, steps=n_steps)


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


def load_run(path: Path) -> dict:
    z = np.load(path, allow_pickle=False)
    return {k: (z[k].item() if z[k].ndim == 0 else z[k]) for k in z.files}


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


def git_commit() -> str:
    from ufvm.provenance import git_commit as _gc

    return _gc(root=ROOT)


def assemble(out: Path, mesh: str, runs: list[Path], meta: dict):
    rows = []
    info = []
    for p in runs:
        run = load_run(p)
        rows += assemble_rows(run)
        info.append(dict(file=str(p.relative_to(out) if p.is_relative_to(out) else p), gamma=run["gamma"],
                         mesh=run["mesh"], cells=int(run["n_cells"]), steps=int(run["steps"]), dt=run["dt"],
                         dt_b="adaptive" if run["dt_b"] < 0 else run["dt_b"], wall_s=round(float(run["wall_s"]), 1)))
    rows.sort(key=lambda r: r["case"])
    stem = meta.get("stem", "fig3")
    with (out / f"{stem}.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    d12 = np.array([r["dist_th12"] for r in rows])
    dme = np.array([r["dist_thmeas"] for r in rows])
    prev = out / f"{stem}.json"
    if "--assemble-only" in meta["command"] and prev.exists():  # keep the command that ran the flows
        old = json.loads(prev.read_text())
        meta = dict(meta, run_command=old.get("run_command", old.get("command")),
                    run_commit=old.get("run_commit", old.get("commit")))
    summary = dict(meta, commit=git_commit(), runs=info, n_cases=len(rows),
                   dist_th12_mean=float(np.nanmean(d12)), dist_th12_max=float(np.nanmax(d12)),
                   dist_thmeas_mean=float(np.nanmean(dme)), dist_thmeas_max=float(np.nanmax(dme)),
                   gamma_decay_pct={str(r["Gamma_0"]): r["Gamma_decay_pct"] for r in rows},
                   rc_fit_over_rc={str(r["Gamma_0"]): r["rc_fit_over_rc"] for r in rows},
                   uc_decay_pct={str(r["Gamma_0"]): r["uc_decay_pct"] for r in rows})
    (out / f"{stem}.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot(rows, out / f"{stem}.png", f"{mesh} mesh, dt = {meta.get('dt', 4e-4)} s, averaged over "
         f"t = {meta['t_avg'][0]}-{meta['t_avg'][1]} s; commit {summary['commit']}")
    print(f"{'case':>4} {'d_b':>5} {'G0':>5} {'rs DEM':>7} {'th DEM':>7} {'rs th12':>7} {'th th12':>7} "
          f"{'rs meas':>7} {'th meas':>7} {'d12':>6} {'dmeas':>6}")
    for r in rows:
        print(f"{r['case']:4d} {r['d_b_um']:5d} {r['Gamma_0']:5.2f} {r['rs_dem']:7.4f} {r['theta_dem']:7.4f} "
              f"{r['rs_th12']:7.4f} {r['theta_th12']:7.4f} {r['rs_thmeas']:7.4f} {r['theta_thmeas']:7.4f} "
              f"{r['dist_th12']:6.4f} {r['dist_thmeas']:6.4f}")
    print(f"wrote {out / (stem + '.csv')}, .png, .json")
    return rows, summary


# ------------------------------------------------------------------------ driver
def run_name(mesh: str, gamma: float, dt_b: float | None) -> str:
    return f"{mesh}_G{gamma:.2f}" + ("" if dt_b is None else f"_dtb{dt_b:g}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="16x16x2 mesh, 0.02 s (averaged over 0.01-0.02 s)")
    ap.add_argument("--mesh", default=None, help="gaussian_box resolution (default 64x4 = Table II)")
    ap.add_argument("--gammas", type=float, nargs="+", default=list(GAMMAS))
    ap.add_argument("--t-end", type=float, default=None, help="end time [s] (default 1.9)")
    ap.add_argument("--t-avg", type=float, nargs=2, default=None, help="averaging window [s] (default 1.8 1.9)")
    ap.add_argument("--sample-every", type=int, default=5, help="flow steps between samples in the window")
    ap.add_argument("--dt-b", type=float, default=None, help="fixed bubble step (default adaptive)")
    ap.add_argument("--jobs", type=int, default=2, help="Gamma_0 runs at a time (separate processes)")
    ap.add_argument("--serial", action="store_true", help="run in this process, one after another")
    ap.add_argument("--out", default=None, help="output folder (default results/gaussian_vortex)")
    ap.add_argument("--stem", default=None, help="output name stem (default fig3, quick: fig3_quick)")
    ap.add_argument("--assemble-only", action="store_true", help="only rebuild csv/png/json from existing runs")
    ap.add_argument("--worker", type=float, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    mesh = a.mesh or ("16x2" if a.quick else "64x4")
    t_end = a.t_end or (0.02 if a.quick else 1.9)
    t_avg = tuple(a.t_avg) if a.t_avg else ((0.01, 0.02) if a.quick else (1.8, 1.9))
    out = Path(a.out) if a.out else ROOT / "results" / "gaussian_vortex"
    stem = a.stem or ("fig3_quick" if a.quick else "fig3")
    rundir = out / "runs"
    rundir.mkdir(parents=True, exist_ok=True)

    def one(gamma):
        res = fluid_run(gamma, mesh, t_end, t_avg, a.sample_every, a.dt_b)
        path = rundir / (run_name(mesh, gamma, a.dt_b) + ".npz")
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, **res)
        os.replace(tmp, path)
        print(f"G={gamma}: {res['steps']} steps on {res['n_cells']} cells in {res['wall_s']:.0f} s -> {path}", flush=True)
        return path

    if a.worker is not None:
        one(a.worker)
        return
    paths = [rundir / (run_name(mesh, g, a.dt_b) + ".npz") for g in a.gammas]
    T0 = time.time()
    if not a.assemble_only:
        if a.serial or a.jobs <= 1 and len(a.gammas) == 1:
            for g in a.gammas:
                one(g)
        else:
            env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
            base = [sys.executable, str(Path(__file__).resolve()), "--mesh", mesh, "--t-end", str(t_end),
                    "--t-avg", str(t_avg[0]), str(t_avg[1]), "--sample-every", str(a.sample_every),
                    "--out", str(out)] + ([] if a.dt_b is None else ["--dt-b", str(a.dt_b)])
            todo, procs = list(a.gammas), []
            while todo or procs:
                while todo and len(procs) < max(1, a.jobs):
                    g = todo.pop(0)
                    logf = (rundir / (run_name(mesh, g, a.dt_b) + ".log")).open("w")
                    procs.append((g, subprocess.Popen(base + ["--worker", str(g)], env=env, stdout=logf,
                                                      stderr=subprocess.STDOUT, cwd=ROOT)))
                time.sleep(1.0)
                for g, p in list(procs):
                    if p.poll() is not None:
                        procs.remove((g, p))
                        if p.returncode:
                            raise SystemExit(f"Gamma_0 = {g} run failed (rc {p.returncode}); see {rundir}")
                        print(f"G={g} done ({time.time() - T0:.0f} s)", flush=True)
    cmd = "python cases/gaussian_vortex/run_fig3.py " + " ".join(sys.argv[1:] if argv is None else argv)
    meta = dict(command=cmd.strip(), mesh=mesh, t_end=t_end, t_avg=list(t_avg), dt=4e-4,
                dt_b="adaptive (0.5 tau_eff)" if a.dt_b is None else a.dt_b, sample_every=a.sample_every,
                gamma_reduction=REDUCTION, wall_s_total=round(time.time() - T0, 1), stem=stem)
    assemble(out, mesh, [p for p in paths if p.exists()], meta)


if __name__ == "__main__":
    main()
