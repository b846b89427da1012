"""Issue #14: the convective operator's truncation at the no-slip wall of the cylinder meshes.

On the exact (steady) Lamb-Oseen field of the Rankine study, no time stepping: the cell
convective operator (1/V) sum_f m_f u_f with the exact face fluxes m_f = u(x_f).N A and the
face value u_f of convection_face "centroid", mean(u) + (x_f - x_mid) . G, where G is
  full   the LSQ gradient with the boundary rows (the no-slip wall's u_b = 0): before the fix
  int    the LSQ gradient of the cells alone (``FlowSolver._grad_u_convective``): after the fix
  exact  the exact gradient of the flow
plus "mean" (no correction).  Reported: the L2 over the cells (volume-weighted, / (u_max^2 /
r_c)) of the difference to the exact operator -u_theta^2 / r e_r, over the whole disc and over
the wall band r > 4.5 r_c (normalised by the disc's volume), and the face-value error
|u_f - u(x_f)| / u_max on the internal faces of the wall cells (area-weighted L2).

    python results/issue14_diagnosis/wall_truncation.py [--levels tiny,small,medium]
"""
import argparse
import json
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", default="tiny,small,medium")
    ap.add_argument("--out", default=str(ROOT / "results" / "issue14_diagnosis" / "wall_truncation.json"))
    a = ap.parse_args()
    from ufvm import constants as C
    from ufvm.analytic.flows import LambOseenVortex
    from ufvm.fv.fvc import Geometry
    from ufvm.mesh import load
    from ufvm.mesh.library import rankine as R

    u_max = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
    fl = LambOseenVortex(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=C.RANKINE_RHO_L, mu_l=C.MU_WATER)
    rows = []
    for lv in a.levels.split(","):
        p = ROOT / "meshes" / f"rankine-{lv}.msh"
        if not p.exists():
            p = pathlib.Path("/tmp/ufvm-rankine-meshes") / f"rankine-{lv}.msh"
        m = load(p, periodic=R.PERIODIC)
        nz = len(np.unique(np.round(m.cell_centroid[:, 2] / R.LZ, 6)))
        h = float(np.sqrt(np.pi * R.R ** 2 / (m.n_cells / nz)))
        g = Geometry(m)
        ni = g.ni
        x = m.cell_centroid
        u = fl.velocity(x, 0.0)
        uf_ex = fl.velocity(m.face_centroid, 0.0)
        mflux = np.einsum("fi,fi->f", uf_ex, g.normal) * g.area
        mflux[ni:] = 0.0
        ub = np.zeros((g.F - ni, 3))  # no-slip
        r = np.hypot(x[:, 0], x[:, 1])
        # exact operator div(u u) = (u . grad) u = -u_theta^2 / r e_r for the steady vortex
        ut2 = (u[:, :2] ** 2).sum(1)
        exact = np.zeros_like(u)
        exact[:, 0] = -ut2 / r * x[:, 0] / r
        exact[:, 1] = -ut2 / r * x[:, 1] / r
        # exact velocity gradient by central differences of the analytic field (dz: zero)
        eps = 1e-7
        Gex = np.zeros((g.n, 3, 3))
        for j in range(2):
            dx = np.zeros(3)
            dx[j] = eps
            Gex[:, :, j] = (fl.velocity(x + dx, 0.0) - fl.velocity(x - dx, 0.0)) / (2 * eps)
        grads = {"full": g.grad(u, ub), "int": g.grad_int(u), "exact": Gex}
        wall_cells = np.zeros(g.n, bool)
        wall_cells[g.owner[ni:]] = True
        fw = np.zeros(g.F, bool)
        fw[:ni] = wall_cells[g.owner[:ni]] | wall_cells[g.neigh[:ni]]
        V = g.volume
        band = r / C.RANKINE_RC > 4.5
        sc = u_max ** 2 / C.RANKINE_RC
        out = dict(level=lv, h=h)
        for name in ("mean", "full", "int", "exact"):
            uf = g.face_mean(u, ub)
            if name != "mean":
                uf = uf + g.skew_corr(grads[name])
            Ch = g.div(mflux[:, None] * uf) / V[:, None]
            d2 = (((Ch - exact)[:, :2]) ** 2).sum(1) * V
            fe = ((uf - uf_ex)[:ni][fw[:ni]][:, :2] ** 2).sum(1) * g.area[:ni][fw[:ni]]
            out[name] = dict(op_all=float(np.sqrt(d2.sum() / V.sum()) / sc), op_wall=float(np.sqrt(d2[band].sum() / V.sum()) / sc),
                             face_wall=float(np.sqrt(fe.sum() / g.area[:ni][fw[:ni]].sum()) / u_max))
        rows.append(out)
        print(f"{lv:6s} h {h:.3e}  " + "  ".join(f"{k}: op {out[k]['op_all']:.3e} (wall band {out[k]['op_wall']:.3e}), "
                                                 f"wall-cell faces {out[k]['face_wall']:.3e}" for k in ("mean", "full", "int", "exact")),
              flush=True)
    pathlib.Path(a.out).write_text(json.dumps(dict(command="python " + " ".join(sys.argv), rows=rows), indent=1))


if __name__ == "__main__":
    main()
