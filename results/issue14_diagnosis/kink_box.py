"""Issue #14: is the Rankine order the kink's or the mesh's?  A compact vortex with the Rankine
kink in a periodic box, on a uniform hex box (where the default is second order on smooth
flows), Frontal-Delaunay prisms (gmsh, the TG box) and split-box prisms, against the same
vortex made smooth at r_c.

u_theta(r) = r for r <= 1 (solid body, the Rankine core), s(r) / r for r > 1 with s = 1 -
S((r - 1) / 1.5), S the C^4 smoothstep: eq. 24's kink at r = 1 (slopes 1 and -1), C^4 to zero at
r = 2.5.  The smooth control: u_theta = r S'(...)-free profile r (1 - S(r / 2.5)) (C^4, no
kink).  Both are steady Euler solutions; box [0, 2 pi]^2 one cell thick, vortex at its centre,
u_max = 1, rho = 1, nu = 1e-6, T = 1 (0.16 core revolutions), CFL 0.5 on u_max; pressure
from dp/dr = u_theta^2 / r.  Error: volume-weighted L2 of the horizontal velocity at the
centroids (the Rankine study's).

    python results/issue14_diagnosis/kink_box.py [--kinds hex,prism,delaunay] [--N 32,64,128]
"""
import argparse
import json
import pathlib
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
C0 = np.pi


def S(x):
    x = np.clip(x, 0.0, 1.0)
    return x ** 5 * (126 - 420 * x + 540 * x ** 2 - 315 * x ** 3 + 70 * x ** 4)


def ut_kink(r):
    return np.where(r <= 1.0, r, (1.0 - S((r - 1.0) / 1.5)) / np.maximum(r, 1e-300))


def ut_smooth(r):
    return r * (1.0 - S(r / 2.5))


def make_flow(ut):
    rg = np.linspace(0.0, 4.0, 40001)
    f = ut(rg) ** 2 / np.maximum(rg, 1e-300)
    pg = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(rg))])

    def vel(x):
        dx, dy = x[:, 0] - C0, x[:, 1] - C0
        r = np.hypot(dx, dy)
        u = ut(r) / np.maximum(r, 1e-300)
        return np.stack([-u * dy, u * dx, 0 * r], 1)

    def init(x):
        r = np.hypot(x[:, 0] - C0, x[:, 1] - C0)
        return vel(x), np.interp(r, rg, pg)

    return vel, init


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--kinds", default="hex,prism,delaunay")
    ap.add_argument("--N", default="32,64,128")
    ap.add_argument("--schemes", default="default,faces")
    ap.add_argument("--out", default=str(ROOT / "results" / "issue14_diagnosis" / "kink_box.json"))
    a = ap.parse_args()
    import numba

    numba.set_num_threads(1)
    from ufvm.flow import FlowSolver
    from ufvm.flow.verification import observed_orders, tg_delaunay_mesh, tg_mesh

    work = tempfile.mkdtemp()
    rows = []
    Ns = [int(v) for v in a.N.split(",")]
    for kind in a.kinds.split(","):
        for N in Ns:
            m = tg_delaunay_mesh(N, work) if kind == "delaunay" else tg_mesh(N, kind)
            h = 2 * np.pi / N
            for prof, ut in (("kink", ut_kink), ("smooth", ut_smooth)):
                vel, init = make_flow(ut)
                for sc in a.schemes.split(","):
                    kw = {} if sc == "default" else {"cell_velocity": sc}
                    s = FlowSolver(m, 1.0, 1e-6, {}, **kw)
                    s.set_initial(init)
                    n = int(np.ceil(1.0 / (0.5 * h)))
                    for _ in range(n):
                        s.step(1.0 / n)
                    V = m.cell_volume
                    e = float(np.sqrt(np.sum((((s.u - vel(m.cell_centroid))[:, :2]) ** 2).sum(1) * V) / V.sum()))
                    rows.append(dict(kind=kind, N=N, h=h, profile=prof, scheme=f"{s.cell_velocity}/{s.face_interp}", error=e))
                    print(f"{kind:9s} N={N:4d} {prof:6s} {rows[-1]['scheme']:18s} error {e:.3e}", flush=True)
    print("orders:")
    keys = sorted({(r["kind"], r["profile"], r["scheme"]) for r in rows})
    for k in keys:
        rr = [r for r in rows if (r["kind"], r["profile"], r["scheme"]) == k]
        o = observed_orders([r["h"] for r in rr], [r["error"] for r in rr])
        print(f"  {k[0]:9s} {k[1]:6s} {k[2]:18s} " + ", ".join(f"{r['error']:.3e}" for r in rr) + "  (" + ", ".join(f"{v:.2f}" for v in o) + ")")
    pathlib.Path(a.out).write_text(json.dumps(dict(command="python " + " ".join(sys.argv), rows=rows), indent=1))


if __name__ == "__main__":
    main()
