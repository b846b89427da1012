"""Experiment: is the prisms' second order in the Taylor-Green test a property of the scheme or of
the test?  The TG pattern stands still, so a face memory frozen at the initial projection (what
the increment face velocity keeps, docs/decisions.md "where the increment's accuracy ... comes
from") stays aligned with the flow.  Here the same vortex is carried by a uniform stream U0, u =
U0 + u_TG(x - U0 t, t), an exact solution on the periodic box, so the pattern moves across the
cells.  L2 velocity error at T against it, box prisms (tg_mesh(N, "prism")), tets, hex, hex graded by x + 0.4 sin x (kind "graded"), or
the Frontal-Delaunay prisms of meshes/taylor_green_box.py (kind "delaunay").

python docs/experiments/advected_tg.py [--T 1.0] [--variants increment compact] [--kinds prism hex]
"""
import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from ufvm.flow.verification import observed_orders, run_tg_advected, tg_delaunay_mesh, tg_mesh  # noqa: E402


def mesh(N, kind):
    if kind == "graded":
        # hex graded by x' = x + 0.4 sin x (and y): orthogonal, spacing ratio 2.3, faces off
        # the centroid midpoints like a stretched grid; periodic faces still match
        import ufvm.mesh.generate as G
        grid = G._grid

        def graded(*a, **k):
            pts = grid(*a, **k)
            pts[:, :2] += 0.4 * np.sin(pts[:, :2])
            return pts
        G._grid = graded
        try:
            return tg_mesh(N, "hex")
        finally:
            G._grid = grid
    if kind != "delaunay":
        return tg_mesh(N, kind)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        return tg_delaunay_mesh(N, d)


def run(N, kind, variant, nu, T, U0, extra):
    return run_tg_advected(mesh(N, kind), nu, T, U0, h=2 * np.pi / N, face_interp=variant, **extra)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--T", type=float, default=1.0)
    ap.add_argument("--nu", type=float, default=0.05)
    ap.add_argument("--U0", type=float, nargs=3, default=[1.0, 0.5, 0.0])
    ap.add_argument("--variants", nargs="+", default=["increment", "compact"])
    ap.add_argument("--kinds", nargs="+", default=["prism"])
    ap.add_argument("--N", type=int, nargs="+", default=[12, 24, 48])
    ap.add_argument("--extra", default="{}", help="more FlowSolver keywords, a dict literal")
    a = ap.parse_args()
    extra = eval(a.extra)
    for kind in a.kinds:
        for v in a.variants:
            e = [run(N, kind, v, a.nu, a.T, a.U0, extra) for N in a.N]
            print(f"{kind} {v} U0={a.U0} T={a.T}: errors " + " ".join(f"{x:.3g}" for x in e)
                  + "  orders " + " ".join(f"{o:.2f}" for o in observed_orders([1 / N for N in a.N], e)), flush=True)
