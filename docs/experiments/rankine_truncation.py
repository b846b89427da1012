"""Where the first order of the Rankine / Lamb-Oseen study comes from (issue #14).

On the shipped cylinder meshes (meshes/rankine.py: Frontal-Delaunay triangles extruded into
prisms, no-slip wall at R = 5 r_c, periodic z) with the exact steady inviscid vortex fields
(Lamb-Oseen profile of cases/rankine, p from dp/dr = rho u_theta^2 / r):

  part 1  truncation of each operator against the exact field (L2 over the cells or faces):
          mean face interpolation u_N, two-point face pressure gradient (A.4 + non-orthogonal
          correction), the convective operator sum_f m_f mean(u) / V, A.6 and the LSQ cell
          pressure gradients, and the cell residual C_h(u) + G_h(p)/rho that A.1-A.8 add to the
          cell velocity every step; the fit of the cell velocity to the exact face velocities
          (Geometry.face_recon, quadratic and linear);
  part 2  the study's run (t = 0.5 ms, CFL 0.5) with the default solver and with
          cell_velocity = "faces": error of the cell velocity, of the face velocities, and of
          the fit to the face velocities.

Errors are normalised by u_max = Gamma / (2 pi r_c) (velocities) and u_max^2 / r_c
(accelerations).  Run:  python docs/experiments/rankine_truncation.py [--levels tiny,small,medium]
[--part 1,2]   (part 1 about 1 min, part 2 about 6 min on the shared 2-core machine).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _mesh(level):
    sys.path.insert(0, str(ROOT / "meshes"))
    import rankine as R

    from ufvm.mesh import load

    p = ROOT / "meshes" / f"rankine-{level}.msh"
    if not p.exists():
        p = pathlib.Path("/tmp/ufvm-rankine-meshes") / f"rankine-{level}.msh"
        if not p.exists():
            p.parent.mkdir(parents=True, exist_ok=True)
            R.build(level, p)
    m = load(p, periodic=R.PERIODIC)
    nz = len(np.unique(np.round(m.cell_centroid[:, 2] / R.LZ, 6)))
    return m, float(np.sqrt(np.pi * R.R ** 2 / (m.n_cells / nz)))


def _l2(a, w):
    a2 = (a * a).sum(1) if a.ndim == 2 else a * a
    return float(np.sqrt(np.sum(a2 * w) / np.sum(w)))


def _orders(h, e):
    return " ".join(f"{np.log(e[i] / e[i + 1]) / np.log(h[i] / h[i + 1]):.2f}" for i in range(len(e) - 1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="tiny,small,medium")
    ap.add_argument("--part", default="1,2")
    a = ap.parse_args(argv)
    from ufvm import constants as C
    from ufvm.analytic.flows import LambOseenVortex
    from ufvm.flow import FlowSolver

    u_max = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
    acc_scale = u_max ** 2 / C.RANKINE_RC
    rho = C.RANKINE_RHO_L
    fl = LambOseenVortex(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=rho, mu_l=C.MU_WATER)
    init = dict(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=rho, mu_l=C.MU_WATER)
    levels = a.levels.split(",")
    parts = a.part.split(",")
    hs, rows = [], {}
    for level in levels:
        m, h = _mesh(level)
        hs.append(h)
        r = rows[level] = {}
        if "1" in parts:
            s = FlowSolver(m, rho, C.MU_WATER, {"wall": "wall"})
            s.set_initial("lamb_oseen", **init)
            g = s.geom
            ni, V, A = g.ni, g.volume, g.area
            x, xf = m.cell_centroid, m.face_centroid
            u, gp, dudt = fl.velocity(x), fl.pressure_gradient(x), fl.material_derivative(x)
            uNf = np.einsum("fi,fi->f", fl.velocity(xf), g.normal)
            ub = np.zeros((g.F - ni, 3))
            r["face interpolation mean(u).N"] = _l2((g.face_normal(u, ub) - uNf)[:ni], A[:ni]) / u_max
            gN = s._pressure_face_grad(s.p, g.grad_int(s.p))
            gNf = np.einsum("fi,fi->f", fl.pressure_gradient(xf), g.normal)
            r["two-point dp/dN at the face"] = _l2((gN - gNf)[:ni], A[:ni]) / (rho * acc_scale)
            Ch = g.div((uNf * A)[:, None] * g.face_mean(u, ub)) / V[:, None]
            r["convective operator C_h(u)"] = _l2((Ch - dudt)[:, :2], V) / acc_scale
            Gp = g.reconstruct(gN)
            r["A.6 cell grad p"] = _l2((Gp - gp)[:, :2], V) / (rho * acc_scale)
            r["LSQ cell grad p"] = _l2((g.grad_int(s.p) - gp)[:, :2], V) / (rho * acc_scale)
            r["cell residual C_h + G_h/rho"] = _l2((Ch + Gp / rho)[:, :2], V) / acc_scale
            r["A.6 of exact u_N (cell velocity)"] = _l2((g.reconstruct(uNf) - u)[:, :2], V) / u_max
            r["fit to exact u_N, linear"] = _l2((g.face_recon(uNf, quadratic=False) - u)[:, :2], V) / u_max
            r["fit to exact u_N, quadratic"] = _l2((g.face_recon(uNf) - u)[:, :2], V) / u_max
        if "2" in parts:
            for cv in ("a8", "faces"):
                s = FlowSolver(m, rho, C.MU_WATER, {"wall": "wall"}, cell_velocity=cv)
                s.set_initial("lamb_oseen", **init)
                nst = int(np.ceil(5e-4 / (0.5 * h / u_max)))
                for _ in range(nst):
                    s.step(5e-4 / nst)
                g = s.geom
                ue = fl.velocity(m.cell_centroid, s.t)
                uNf = np.einsum("fi,fi->f", fl.velocity(m.face_centroid, s.t), g.normal)
                tag = f"run {cv} ({s.face_interp})"
                r[f"{tag}: cell velocity"] = _l2((s.u - ue)[:, :2], g.volume) / u_max
                r[f"{tag}: face velocity u_N"] = _l2((s.uN - uNf)[: g.ni], g.area[: g.ni]) / u_max
                r[f"{tag}: fit to its u_N"] = _l2((g.face_recon(s.uN) - ue)[:, :2], g.volume) / u_max
        print(f"{level}: h = {h * 1e3:.3f} mm", flush=True)
    print(f"\n{'quantity':52s} " + " ".join(f"{lv:>10s}" for lv in levels) + "   orders")
    for k in rows[levels[0]]:
        e = [rows[lv][k] for lv in levels]
        print(f"{k:52s} " + " ".join(f"{v:10.3e}" for v in e) + "   " + _orders(hs, e))


if __name__ == "__main__":
    main()
