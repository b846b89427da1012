"""Rankine vortex grid-convergence study (Finn, Shams & Apte 2010, section III B, Table III,
Fig. 5): single-phase flow only.

Physics: Rankine vortex (eq. 24; Gamma = 1.91511 m^2/s, r_c = 9.486 mm, rho = 1000 kg/m^3,
water mu = 1e-3 Pa s), clockwise, centred in a disc of radius R = 5 r_c with a no-slip wall,
periodic in z (meshes/rankine.py: Delaunay triangles extruded into prisms).  The solver starts
from eq. 24 (velocity) and eq. 25 (pressure) and runs at fixed CFL, so dt ~ h.

What the error measures: u_err = |u_comp - u_model| / u_max over the cells (volume-weighted L2,
horizontal components), u_max = Gamma / (2 pi r_c) = 32.1 m/s.  The Rankine vortex is a steady
solution of the Euler equations, not of Navier-Stokes: its vorticity jump at r_c diffuses, but
over the simulated time (about 0.5 ms, 1/4 of a core revolution) the diffusion length
sqrt(nu t) ~ 20 um is far below the cell size (0.4-1.6 mm), and the no-slip wall (u_theta(R) =
6.4 m/s) only adds a start-up layer a few cells thick.  The error is therefore the spatial and
temporal discretisation error of a steady inviscid state with a kink in u_theta at r_c, plus
the wall start-up; its slope over the levels is the observed order of the scheme for this
non-smooth flow.

Levels: tiny (59^2 x 2), small (118^2 x 3, Table III), medium (236^2 x 4, Table III).  The
large level (472^2 x 8, ~1.8 M cells) does not fit this 2-core machine (estimated ~6 h), so the
coarser "tiny" level stands in as the third level.

Cost on the shared 2-core machine (load ~12), one thread: tiny 4 s, small 4 min, medium 22 min.
Run:   python cases/rankine/run_study.py [--levels tiny,small,medium] [--t-end 5e-4]
Writes results/rankine/{rankine_errors.csv, rankine_study.json, rankine_fig5.png}.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _mesh(level, cache):
    sys.path.insert(0, str(ROOT / "meshes"))
    import rankine as R  # meshes/rankine.py

    from ufvm.mesh import load

    p = ROOT / "meshes" / f"rankine-{level}.msh"
    if not p.exists():
        p = pathlib.Path(cache) / f"rankine-{level}.msh"
        if not p.exists():
            t0 = time.perf_counter()
            R.build(level, p)
            print(f"  built {p} in {time.perf_counter() - t0:.1f} s", flush=True)
    return load(p, periodic=R.PERIODIC), R


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="tiny,small,medium")
    ap.add_argument("--t-end", type=float, default=5e-4, help="simulated time [s]")
    ap.add_argument("--cfl", type=float, default=0.5)
    ap.add_argument("--samples", type=int, default=10, help="error samples over time")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (1 on a loaded machine)")
    ap.add_argument("--out", default=str(ROOT / "results" / "rankine"))
    ap.add_argument("--mesh-cache", default="/tmp/ufvm-rankine-meshes")
    a = ap.parse_args(argv)

    import numba
    import numpy as np

    numba.set_num_threads(min(a.threads, numba.config.NUMBA_NUM_THREADS))
    from ufvm import constants as C
    from ufvm.analytic.flows import RankineVortex
    from ufvm.flow import FlowSolver

    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    fl = RankineVortex(sense=-1.0)
    u_max = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
    rows, summary = [], {}
    for level in a.levels.split(","):
        T0 = time.perf_counter()
        m, Rmod = _mesh(level, a.mesh_cache)
        h = float(np.sqrt(np.pi * Rmod.R**2 / (m.n_cells / max(1, len(np.unique(np.round(m.cell_centroid[:, 2] / Rmod.LZ, 6)))))))
        s = FlowSolver(m, C.RANKINE_RHO_L, C.MU_WATER, {"wall": "wall"})
        s.set_initial("rankine", sense=-1.0)
        ue = fl.velocity(m.cell_centroid, 0.0)
        V = m.cell_volume

        def err():
            d = (s.u - ue)[:, :2]
            return float(np.sqrt(np.sum((d * d).sum(1) * V) / V.sum()) / u_max)

        dt = a.cfl * h / u_max  # fixed CFL based on the peak velocity
        nst = int(np.ceil(a.t_end / dt))
        dt = a.t_end / nst
        every = max(1, nst // a.samples)
        rows.append((level, m.n_cells, 0.0, err()))
        t_mom = t_poi = t_grad = 0.0
        pits = []
        for k in range(1, nst + 1):
            info = s.step(dt)
            t_mom += info.timings["momentum"]
            t_poi += info.timings["poisson"]
            t_grad += info.timings["gradients"]
            pits.append(info.poisson_iterations)
            if k % every == 0 or k == nst:
                rows.append((level, m.n_cells, s.t, err()))
        wall = time.perf_counter() - T0
        summary[level] = dict(cells=m.n_cells, h=h, dt=dt, steps=nst, cfl=s.cfl(dt), error_final=rows[-1][3],
                              seconds=wall, momentum_s=t_mom, poisson_s=t_poi, gradients_s=t_grad,
                              poisson_iterations_mean=float(np.mean(pits)), continuity_residual=info.continuity_residual)
        print(f"{level}: {m.n_cells} cells, h={h * 1e3:.3f} mm, dt={dt:.3e} s x {nst}, "
              f"L2 error at t={s.t:.2e}: {rows[-1][3]:.4e}  ({wall:.1f} s)", flush=True)
    levels = list(summary)
    hs = np.array([summary[k]["h"] for k in levels])
    es = np.array([summary[k]["error_final"] for k in levels])
    orders = (np.log(es[:-1] / es[1:]) / np.log(hs[:-1] / hs[1:])).tolist() if len(levels) > 1 else []
    # order over time (pairs of levels at matching sample times)
    from ufvm.provenance import git_commit, git_dirty

    commit = git_commit(short=False, root=ROOT)
    dirty = git_dirty(["ufvm", "cases"], root=ROOT)
    meta = dict(command="python " + " ".join([os.path.relpath(__file__, ROOT)] + (argv if argv is not None else sys.argv[1:])),
                git_commit=commit, working_tree_dirty=dirty, machine=platform.node(), python=platform.python_version(),
                numba_threads=numba.get_num_threads(), t_end=a.t_end, cfl=a.cfl, u_max=u_max,
                error_definition="sqrt(sum_c V_c |u_h,c - u_model(x_c)|^2 / sum V) / u_max, horizontal components",
                levels=summary, observed_orders_final=orders)
    (out / "rankine_study.json").write_text(json.dumps(meta, indent=2))
    with open(out / "rankine_errors.csv", "w") as f:
        f.write("level,cells,t,L2_error\n")
        for r in rows:
            f.write(f"{r[0]},{r[1]},{r[2]:.6e},{r[3]:.6e}\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for level in levels:
        t = [r[2] for r in rows if r[0] == level]
        e = [r[3] for r in rows if r[0] == level]
        ax.semilogy(np.array(t) * 1e3, e, "o-", ms=3, label=f"{level} ({summary[level]['cells']} cells)")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel(r"$L_2$ error of horizontal velocity / $u_{max}$")
    ax.set_title("Rankine vortex (cf. Fig. 5)" + (f"; order {orders[-1]:.2f}" if orders else ""))
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "rankine_fig5.png", dpi=120)
    print("observed orders (final time):", orders)
    return meta


if __name__ == "__main__":
    main()
