"""Rankine vortex grid-convergence study (Finn, Shams & Apte 2010, section III B, Table III,
Fig. 5): single-phase flow only.

Physics: Rankine vortex (eq. 24; Gamma = 1.91511 m^2/s, r_c = 9.486 mm, rho = 1000 kg/m^3,
water mu = 1e-3 Pa s), clockwise, centred in a disc of radius R = 5 r_c with a no-slip wall,
periodic in z (meshes/rankine.py: Delaunay triangles extruded into prisms).  The solver starts
from eq. 24 (velocity) and eq. 25 (pressure) and runs at fixed CFL, so dt ~ h.  ``--flows``
adds the smooth control: a Lamb-Oseen vortex of the same circulation and core radius (eq. 16
shape) against its exact viscous decay, with a slip wall (``--control-wall``): the exact decay
has no wall layer, and against a no-slip wall (u_theta(R) = 6.4 m/s) the Stokes layer that the
finer levels start to resolve is a model error of the reference that grows as h falls (measured
on medium: 98 % of the control's squared error within 0.1 r_c of the wall).

What the error measures (the paper's u_err = |u_comp - u_model| / u_max, u_max = Gamma /
(2 pi r_c) = 32.1 m/s, volume-weighted L2 over the cells, horizontal components), two ways:
  centroid   u_model at the cell centroids (the committed study before issue #14);
  average    u_model averaged over each cell (a finite-volume value is a cell average; for the
             Rankine vortex the two differ by O(h) in the cells cut by r_c, where u_theta has a
             kink, i.e. by O(h^1.5) in L2);
  r <= 3 r_c the centroid error over the cells within 3 r_c (away from the wall);
plus the error of the face velocities u_N (area-weighted over the internal faces).
The Rankine vortex is a steady solution of the Euler equations, not of Navier-Stokes, but
over the simulated time (0.5 ms, 1/4 of a core revolution) the diffusion length sqrt(nu t) ~
20 um is far below the cell size (0.4-1.6 mm); the no-slip wall (u_theta(R) = 6.4 m/s) adds a
start-up layer a few cells thick.

Schemes (``--cell-velocity``, comma-separated): "a8" the default (the paper's A.8 cell
velocity, u^ - dt/rho grad p), "faces" (the consistent face-velocity scheme: the cell velocity
fitted to the face velocities, face_interp "consistent", pressure_gradient "fit",
convection_face "centroid"; docs/decisions.md "cell velocity from the face velocities" and
"consistent face-velocity scheme").

Levels: tiny (59^2 x 2), small (118^2 x 3, Table III), medium (236^2 x 4, Table III); large
(472^2 x 8, about 1.8 M prisms, Table III) is a documented level (``--levels
tiny,small,medium,large``), estimated at about 2 h per scheme on this 2-core machine; the
meshes not shipped are built with gmsh into ``--mesh-cache``.

Run:   python cases/rankine/run_study.py            (tiny, small, medium; both flows; both
       schemes: about 15 min on the shared 2-core machine)
Writes results/rankine/{rankine_study.json, rankine_errors.csv, rankine_fig5.png,
rankine_orders.png}.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def core_graded(x, radius, a):
    """The ``-core`` variant's node map: radius r -> R f(r/R), f(s) = s + a s (s - 1), so cells are
    (1 - a)/(1 + a) times the uniform size at the centre and grow to the wall (f(1) = 1: the
    wall circle stays); z unchanged."""
    x = np.array(x, float)
    r = np.hypot(x[:, 0], x[:, 1])
    s = r / radius
    scale = np.where(s > 0, 1.0 + a * (s - 1.0), 1.0)
    x[:, :2] *= scale[:, None]
    return x


def _mesh(level, cache, core=0.0):
    sys.path.insert(0, str(ROOT / "meshes"))
    import rankine as R  # meshes/rankine.py

    from ufvm.mesh import load

    p = ROOT / "meshes" / f"rankine-{level}.msh"
    if not p.exists():
        p = pathlib.Path(cache) / f"rankine-{level}.msh"
        if not p.exists():
            p.parent.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            R.build(level, p)
            print(f"  built {p} in {time.perf_counter() - t0:.1f} s", flush=True)
    if core:
        import gmsh

        q = pathlib.Path(cache) / f"rankine-{level}-core{core:g}.msh"
        if not q.exists():
            q.parent.mkdir(parents=True, exist_ok=True)
            gmsh.initialize()
            try:
                gmsh.option.setNumber("General.Terminal", 0)
                gmsh.open(str(p))
                tags, xyz, _ = gmsh.model.mesh.getNodes()
                for t, x in zip(tags, core_graded(xyz.reshape(-1, 3), R.R, core)):
                    gmsh.model.mesh.setNode(int(t), list(x), [])
                gmsh.write(str(q))
            finally:
                gmsh.finalize()
        p = q
    return load(p, periodic=R.PERIODIC, **({"cache": False} if core else {})), R


def cell_average(mesh, f, nsub=4):
    """Volume average over each prism of a planar field f(x (k,3)) -> (k,3): the bottom
    triangle split into 4^nsub similar triangles, each sampled at its centroid."""
    ct = np.asarray(mesh.cell_type)
    if not np.all(ct == 13):
        raise ValueError("cell_average expects wedges (extruded triangles)")
    nodes = np.asarray(mesh.cell_node_idx).reshape(-1, 6)[:, :3]
    P = mesh.points[nodes]  # (n, 3 vertices, 3)
    z = mesh.cell_centroid[:, 2]
    # barycentric centroids of the 4^nsub sub-triangles
    tri = [np.eye(3)]
    for _ in range(nsub):
        nxt = []
        for t in tri:
            m01, m12, m20 = (t[0] + t[1]) / 2, (t[1] + t[2]) / 2, (t[2] + t[0]) / 2
            nxt += [np.array([t[0], m01, m20]), np.array([m01, t[1], m12]), np.array([m20, m12, t[2]]), np.array([m01, m12, m20])]
        tri = nxt
    bary = np.array([t.mean(0) for t in tri])  # (k, 3)
    out = np.zeros((mesh.n_cells, 3))
    for b in bary:
        x = np.einsum("j,cjd->cd", b, P)
        x[:, 2] = z
        out += f(x)
    return out / len(bary)


def run_level(level, flow_name, cell_velocity, a):
    import numba  # noqa: F401

    from ufvm import constants as C
    from ufvm.analytic.flows import LambOseenVortex, RankineVortex
    from ufvm.flow import FlowSolver

    u_max = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
    T0 = time.perf_counter()
    m, Rmod = _mesh(level, a.mesh_cache, a.core)
    nz = len(np.unique(np.round(m.cell_centroid[:, 2] / Rmod.LZ, 6)))
    h = float(np.sqrt(np.pi * Rmod.R ** 2 / (m.n_cells / nz)))
    kw = {} if cell_velocity == "default" else {"cell_velocity": cell_velocity}
    wall = "wall" if flow_name == "rankine" else a.control_wall
    s = FlowSolver(m, C.RANKINE_RHO_L, C.MU_WATER, {"wall": wall}, **kw)
    if flow_name == "rankine":
        fl = RankineVortex(sense=-1.0)
        s.set_initial("rankine", sense=-1.0)
    else:
        par = dict(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=C.RANKINE_RHO_L, mu_l=C.MU_WATER)
        fl = LambOseenVortex(**par)
        s.set_initial("lamb_oseen", **par)
    t_setup = time.perf_counter() - T0
    V = m.cell_volume
    g = s.geom

    core = np.hypot(m.cell_centroid[:, 0], m.cell_centroid[:, 1]) <= 3.0 * C.RANKINE_RC

    def errs(t, average=False, mask=None):
        ue = cell_average(m, lambda x: fl.velocity(x, t)) if average else fl.velocity(m.cell_centroid, t)
        d2 = ((s.u - ue)[:, :2] ** 2).sum(1) * V
        if mask is not None:
            return float(np.sqrt(np.sum(d2[mask]) / V[mask].sum()) / u_max)
        return float(np.sqrt(np.sum(d2) / V.sum()) / u_max)

    dt = a.cfl * h / u_max  # fixed CFL based on the peak velocity
    nst = int(np.ceil(a.t_end / dt))
    dt = a.t_end / nst
    every = max(1, nst // a.samples)
    series = [(0.0, errs(0.0))]
    T1 = time.perf_counter()
    for k in range(1, nst + 1):
        s.step(dt)
        if k % every == 0 or k == nst:
            series.append((s.t, errs(s.t)))
    t_run = time.perf_counter() - T1
    uNe = np.einsum("fi,fi->f", fl.velocity(m.face_centroid, s.t), g.normal)
    ni = g.ni
    e_face = float(np.sqrt(np.sum((s.uN - uNe)[:ni] ** 2 * g.area[:ni]) / g.area[:ni].sum()) / u_max)
    row = dict(level=level, flow=flow_name, wall=wall, scheme=f"{s.cell_velocity}/{s.face_interp}", cells=m.n_cells, h=h, dt=dt,
               steps=nst, cfl=s.cfl(dt), error_centroid=series[-1][1], error_average=errs(s.t, average=True),
               error_core=errs(s.t, mask=core),
               error_face=e_face, seconds_run=t_run, seconds_setup=t_setup,
               us_per_cell_step=1e6 * t_run / (m.n_cells * nst), series=series)
    print(f"{flow_name:10s} {row['scheme']:16s} {level:7s} {m.n_cells:8d} cells, dt={dt:.3e} s x {nst}: "
          f"error centroid {row['error_centroid']:.4e}, average {row['error_average']:.4e}, r <= 3 r_c {row['error_core']:.4e}, "
          f"faces {e_face:.4e}  "
          f"({t_run:.0f} s + setup {t_setup:.0f} s)", flush=True)
    return row


def orders(rows, key):
    h = np.array([r["h"] for r in rows])
    e = np.array([r[key] for r in rows])
    return (np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])).tolist()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="tiny,small,medium")
    ap.add_argument("--flows", default="rankine,lamb_oseen")
    ap.add_argument("--cell-velocity", default="a8,faces", help="schemes, comma-separated (a8, faces, default)")
    ap.add_argument("--control-wall", default="slip", choices=["slip", "wall"],
                    help="wall condition of the Lamb-Oseen control (the exact decay has no wall layer)")
    ap.add_argument("--t-end", type=float, default=5e-4, help="simulated time [s]")
    ap.add_argument("--cfl", type=float, default=0.5)
    ap.add_argument("--core", type=float, default=0.0,
                    help="the -core graded variant: nodes moved r -> R f(r/R), f(s) = s + a s (s - 1) "
                         "(a = 0.4: centre cells 0.6x, wall cells 1.4x the uniform size)")
    ap.add_argument("--samples", type=int, default=10, help="error samples over time")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (1 on a loaded machine)")
    ap.add_argument("--out", default=str(ROOT / "results" / "rankine"))
    ap.add_argument("--mesh-cache", default="/tmp/ufvm-rankine-meshes")
    argv = sys.argv[1:] if argv is None else argv
    a = ap.parse_args(argv)

    import numba

    numba.set_num_threads(min(a.threads, numba.config.NUMBA_NUM_THREADS))
    from ufvm.provenance import git_commit, git_dirty

    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    commit, dirty = git_commit(short=False, root=ROOT), git_dirty(["ufvm", "cases"], root=ROOT)  # at the start
    groups = {}
    for flow_name in a.flows.split(","):
        for cv in a.cell_velocity.split(","):
            rows = [run_level(lv, flow_name, cv, a) for lv in a.levels.split(",")]
            groups[f"{flow_name}/{rows[0]['scheme']}"] = dict(
                flow=flow_name, scheme=rows[0]["scheme"], levels=rows,
                orders_centroid=orders(rows, "error_centroid"), orders_average=orders(rows, "error_average"),
                orders_core=orders(rows, "error_core"), orders_face=orders(rows, "error_face"))
            gr = groups[f"{flow_name}/{rows[0]['scheme']}"]
            print(f"  orders: centroid {gr['orders_centroid']}, average {gr['orders_average']}, r <= 3 r_c {gr['orders_core']}, "
                  f"faces {gr['orders_face']}", flush=True)
    meta = dict(command="python " + " ".join([os.path.relpath(__file__, ROOT)] + list(argv)),
                git_commit=commit, working_tree_dirty=dirty,
                machine=platform.node(), python=platform.python_version(), numba_threads=numba.get_num_threads(),
                t_end=a.t_end, cfl=a.cfl,
                error_definition="sqrt(sum_c V_c |u_h,c - u_model,c|^2 / sum V) / u_max, horizontal components; "
                                 "u_model,c at the centroid ('centroid') or averaged over the cell ('average'); "
                                 "faces: area-weighted L2 of u_N - u_model(x_f).N over internal faces / u_max",
                groups=groups)
    (out / "rankine_study.json").write_text(json.dumps(meta, indent=2))
    with open(out / "rankine_errors.csv", "w") as f:
        f.write("flow,scheme,level,cells,t,L2_error_centroid\n")
        for gr in groups.values():
            for r in gr["levels"]:
                for t, e in r["series"]:
                    f.write(f"{gr['flow']},{gr['scheme']},{r['level']},{r['cells']},{t:.6e},{e:.6e}\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ls = {"rankine": "-", "lamb_oseen": "--"}
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for gr in groups.values():
        for r in gr["levels"]:
            t = np.array([v[0] for v in r["series"]]) * 1e3
            ax.semilogy(t, [v[1] for v in r["series"]], ls[gr["flow"]], marker="o", ms=2, lw=1,
                        label=f"{gr['flow']} {gr['scheme']} {r['level']}")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel(r"$L_2$ error of horizontal velocity / $u_{max}$")
    ax.set_title("Rankine vortex and Lamb-Oseen control (cf. Fig. 5)", fontsize=9)
    ax.legend(fontsize=5, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "rankine_fig5.png", dpi=130)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for gr in groups.values():
        h = np.array([r["h"] for r in gr["levels"]]) * 1e3
        e = [r["error_average" if gr["flow"] == "rankine" else "error_centroid"] for r in gr["levels"]]
        o = orders(gr["levels"], "error_average" if gr["flow"] == "rankine" else "error_centroid")
        axes[0].loglog(h, e, ls[gr["flow"]], marker="o", label=f"{gr['flow']} {gr['scheme']} (orders " + ", ".join(f"{v:.2f}" for v in o) + ")")
        cost = [r["seconds_run"] for r in gr["levels"]]
        axes[1].loglog(cost, e, ls[gr["flow"]], marker="o", label=f"{gr['flow']} {gr['scheme']}")
    hs = np.array(sorted({r["h"] * 1e3 for gr in groups.values() for r in gr["levels"]}))
    e0 = min(r["error_centroid"] for gr in groups.values() for r in gr["levels"])
    axes[0].loglog(hs, e0 * (hs / hs[0]) ** 2, "k:", lw=0.8, label="slope 2")
    axes[0].loglog(hs, e0 * (hs / hs[0]) ** 1, "k-.", lw=0.8, label="slope 1")
    axes[0].set_xlabel("h [mm]")
    axes[0].set_ylabel("L2 error / u_max at t_end (Rankine: vs cell averages)")
    axes[1].set_xlabel("wall time of the run [s] (1 thread)")
    axes[1].set_ylabel("L2 error / u_max")
    for ax in axes:
        ax.legend(fontsize=6)
    fig.suptitle(f"Rankine study at {meta['git_commit'][:7]}: error vs h, error vs cost", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "rankine_orders.png", dpi=130)
    write_readme(meta, out, a.core)
    return meta


def write_readme(meta, out, core=0.0):
    """results README from the study's JSON: the error and cost per level, the observed orders."""
    cmd = meta["command"]
    lines = ["# Rankine vortex grid-convergence study (paper section III.B, Fig. 5) and its Lamb-Oseen control", "",
             f"Made by `{cmd}` at commit `{meta['git_commit'][:7]}` (working tree of ufvm/cases modified: "
             f"{meta['working_tree_dirty']}), {meta['numba_threads']} numba thread on the shared 2-core machine, "
             f"t_end = {meta['t_end']:g} s, CFL {meta['cfl']:g}."
             + (f"  Meshes: the `-core` graded variant, r -> R f(r/R), f(s) = s + {core:g} s (s - 1)." if core else "")
             + "  This README is written from `rankine_study.json`.", "",
             f"Error: {meta['error_definition']}.", "",
             "Schemes: `a8/...` is the default solver (the paper's A.8 cell velocity); `faces/consistent` is "
             "`cell_velocity = \"faces\"` (the consistent face-velocity scheme: docs/decisions.md \"consistent "
             "face-velocity scheme\").  The Rankine runs have the paper's no-slip wall; the Lamb-Oseen control a "
             "slip wall (its exact decay has no wall layer).", "",
             "![error vs h and vs cost](rankine_orders.png)", "", "![error vs time](rankine_fig5.png)", "",
             "| flow | scheme | level | cells | steps | error (centroid) | error (cell average) | error r <= 3 r_c | "
             "face velocities | run [s] | setup [s] | us per cell-step |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for gr in meta["groups"].values():
        for r in gr["levels"]:
            lines.append(f"| {gr['flow']} | {gr['scheme']} | {r['level']} | {r['cells']} | {r['steps']} | {r['error_centroid']:.3e} | "
                         f"{r['error_average']:.3e} | {r['error_core']:.3e} | {r['error_face']:.3e} | {r['seconds_run']:.0f} | "
                         f"{r['seconds_setup']:.0f} | {r['us_per_cell_step']:.1f} |")
    lines += ["", "Observed orders (between successive levels):", "",
              "| flow | scheme | centroid | cell average | r <= 3 r_c | face velocities |", "|---|---|---|---|---|---|"]
    for gr in meta["groups"].values():
        f = lambda k: ", ".join(f"{v:.2f}" for v in gr[k])  # noqa: E731
        lines.append(f"| {gr['flow']} | {gr['scheme']} | {f('orders_centroid')} | {f('orders_average')} | {f('orders_core')} | "
                     f"{f('orders_face')} |")
    lines += ["", "The paper's large level (472^2 x 8, about 1.8 M prisms) is a documented level "
              "(`--levels tiny,small,medium,large`); not run here (estimated about 2 h per scheme and flow on this machine)."]
    (out / "README.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
