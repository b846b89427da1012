"""Issue #14 diagnosis: where the Rankine / Lamb-Oseen error lives on the cylinder meshes.

Runs flow x wall x scheme on the shipped cylinder levels (t = 0.5 ms, CFL 0.5 on u_max, as
cases/rankine/study.toml) and splits the volume-weighted L2 error (paper's definition,
horizontal components / u_max) over radial bins.  Bin values are normalised by the whole
disc's volume, so they add in quadrature to the total.

wall: "wall" (no-slip), "slip", "exact" (Dirichlet with the exact tangential velocity of the
flow at the face centroid at time t: no Stokes layer, the wall treatment itself is tested).

    python results/issue14_diagnosis/wall_isolation.py --levels tiny,small --flows lamb_oseen,rankine \
        --walls wall,slip,exact --schemes faces
"""
import argparse
import json
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
BINS = [0.0, 0.8, 1.2, 3.0, 4.5, 5.01]


def make_exact_wall(flow):
    from ufvm.flow.bc import BC

    class ExactWall(BC):
        name = "exact_wall"

        def velocity(self, t, solver, faces):
            xf = solver.mesh.face_centroid[faces]
            u = flow.velocity(xf, t)
            n = solver.geom.normal[faces]
            return u - np.einsum("fi,fi->f", u, n)[:, None] * n

    return ExactWall()


def run(level, flow_name, wall, scheme, t_end=5e-4, cfl=0.5, quiet=False, mu=None, **solver_kw):
    from ufvm import constants as C
    from ufvm.analytic.flows import LambOseenVortex, RankineVortex
    from ufvm.flow import FlowSolver
    from ufvm.mesh import load

    sys.path.insert(0, str(ROOT / "meshes"))
    import rankine as R

    p = ROOT / "meshes" / f"rankine-{level}.msh"
    if not p.exists():  # medium: the mesh cases/rankine/run_study.py builds and caches
        p = pathlib.Path("/tmp/ufvm-rankine-meshes") / f"rankine-{level}.msh"
    m = load(p, periodic=R.PERIODIC)
    nz = len(np.unique(np.round(m.cell_centroid[:, 2] / R.LZ, 6)))
    h = float(np.sqrt(np.pi * R.R ** 2 / (m.n_cells / nz)))
    u_max = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
    if flow_name == "rankine":
        fl = RankineVortex(sense=-1.0)
        init = ("rankine", dict(sense=-1.0))
    else:
        par = dict(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=C.RANKINE_RHO_L, mu_l=C.MU_WATER)
        fl = LambOseenVortex(**par)
        init = ("lamb_oseen", par)
    bc = make_exact_wall(fl) if wall == "exact" else wall
    kw = {} if scheme == "default" else {"cell_velocity": scheme}
    kw.update(solver_kw)
    s = FlowSolver(m, C.RANKINE_RHO_L, C.MU_WATER if mu is None else mu, {"wall": bc}, **kw)
    s.set_initial(init[0], **init[1])
    dt = cfl * h / u_max
    nst = int(np.ceil(t_end / dt))
    dt = t_end / nst
    t0 = time.perf_counter()
    for _ in range(nst):
        s.step(dt)
    el = time.perf_counter() - t0
    V = m.cell_volume
    r = np.hypot(m.cell_centroid[:, 0], m.cell_centroid[:, 1]) / C.RANKINE_RC
    d2 = (((s.u - fl.velocity(m.cell_centroid, s.t))[:, :2]) ** 2).sum(1) * V
    tot = float(np.sqrt(d2.sum() / V.sum()) / u_max)
    bins = []
    for a, b in zip(BINS[:-1], BINS[1:]):
        k = (r >= a) & (r < b)
        bins.append(float(np.sqrt(d2[k].sum() / V.sum()) / u_max))
    g = s.geom
    ni = g.ni
    uNe = np.einsum("fi,fi->f", fl.velocity(m.face_centroid, s.t), g.normal)
    ef = float(np.sqrt(np.sum((s.uN - uNe)[:ni] ** 2 * g.area[:ni]) / g.area[:ni].sum()) / u_max)
    row = dict(level=level, flow=flow_name, wall=wall, scheme=f"{s.cell_velocity}/{s.face_interp}", h=h, steps=nst,
               error=tot, bins=bins, error_face=ef, seconds=el)
    if not quiet:
        print(f"{flow_name:10s} {wall:5s} {row['scheme']:18s} {level:6s} err {tot:.3e} face {ef:.3e} bins "
              + " ".join(f"{v:.2e}" for v in bins) + f"  ({el:.0f} s)", flush=True)
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", default="tiny,small")
    ap.add_argument("--flows", default="lamb_oseen,rankine")
    ap.add_argument("--walls", default="wall,slip,exact")
    ap.add_argument("--schemes", default="faces")
    ap.add_argument("--out", default="")
    ap.add_argument("--set", action="append", default=[], help="solver keyword=value (strings)")
    ap.add_argument("--mu", type=float, default=None, help="solver viscosity (default water; the reference keeps water)")
    a = ap.parse_args()
    import numba

    numba.set_num_threads(1)
    print("bins (r/r_c):", BINS)
    rows = []
    for fl in a.flows.split(","):
        for w in a.walls.split(","):
            for sc in a.schemes.split(","):
                skw = dict(kv.split("=", 1) for kv in a.set)
                rr = [run(lv, fl, w, sc, mu=a.mu, **skw) for lv in a.levels.split(",")]
                rows += rr
                for x, y in zip(rr[:-1], rr[1:]):
                    o = lambda e0, e1: np.log(e0 / e1) / np.log(x["h"] / y["h"])  # noqa: E731
                    print(f"   order {x['level']}->{y['level']}: total {o(x['error'], y['error']):.2f}, bins "
                          + " ".join(f"{o(p, q):.2f}" for p, q in zip(x["bins"], y["bins"])))
    if a.out:
        pathlib.Path(a.out).write_text(json.dumps(dict(command=" ".join(sys.argv), bins=BINS, rows=rows), indent=1))


if __name__ == "__main__":
    main()
