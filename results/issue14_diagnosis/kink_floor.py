"""Issue #14: the static floor of the Rankine error with cell_velocity "faces".

No time stepping: the cell velocity is the linear fit (Geometry.face_recon) to the *exact*
face-normal velocities of eq. 24 (and, as the smooth control, of the Lamb-Oseen vortex), and
the error is the paper's (volume-weighted L2 of the horizontal components at the centroids /
u_max), split over radial bins.  u_theta of eq. 24 has a kink at r_c: a linear fit over a
stencil that straddles it errs by O(h |jump of du/dr|) in a band of O(h) cells, i.e. O(h^1.5)
in L2, whatever the time integration does.

    python results/issue14_diagnosis/kink_floor.py [--levels tiny,small,medium]
(medium: the mesh cached by cases/rankine/run_study.py in /tmp/ufvm-rankine-meshes)
"""
import argparse
import json
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
BINS = [0.0, 0.8, 1.2, 3.0, 4.5, 5.01]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--levels", default="tiny,small,medium")
    ap.add_argument("--mesh-cache", default="/tmp/ufvm-rankine-meshes")
    ap.add_argument("--out", default=str(ROOT / "results" / "issue14_diagnosis" / "kink_floor.json"))
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT / "meshes"))
    import rankine as R

    from ufvm import constants as C
    from ufvm.analytic.flows import LambOseenVortex, RankineVortex
    from ufvm.fv.fvc import Geometry
    from ufvm.mesh import load

    u_max = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
    flows = {"rankine": RankineVortex(sense=-1.0),
             "lamb_oseen": LambOseenVortex(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=C.RANKINE_RHO_L,
                                           mu_l=C.MU_WATER)}
    rows = []
    for lv in a.levels.split(","):
        p = ROOT / "meshes" / f"rankine-{lv}.msh"
        if not p.exists():
            p = pathlib.Path(a.mesh_cache) / f"rankine-{lv}.msh"
        m = load(p, periodic=R.PERIODIC)
        nz = len(np.unique(np.round(m.cell_centroid[:, 2] / R.LZ, 6)))
        h = float(np.sqrt(np.pi * R.R ** 2 / (m.n_cells / nz)))
        g = Geometry(m)
        V = m.cell_volume
        r = np.hypot(m.cell_centroid[:, 0], m.cell_centroid[:, 1]) / C.RANKINE_RC
        for name, fl in flows.items():
            uN = np.einsum("fi,fi->f", fl.velocity(m.face_centroid, 0.0), g.normal)
            uN[g.ni:] = 0.0  # the wall's u_N (eq. 24 is tangential there)
            u = g.face_recon(uN, quadratic=False)
            d2 = (((u - fl.velocity(m.cell_centroid, 0.0))[:, :2]) ** 2).sum(1) * V
            bins = [float(np.sqrt(d2[(r >= lo) & (r < hi)].sum() / V.sum()) / u_max) for lo, hi in zip(BINS[:-1], BINS[1:])]
            row = dict(level=lv, flow=name, h=h, error=float(np.sqrt(d2.sum() / V.sum()) / u_max), bins=bins)
            rows.append(row)
            print(f"{lv:6s} {name:10s} h {h:.3e}  fit error {row['error']:.3e}  bins " + " ".join(f"{b:.2e}" for b in bins),
                  flush=True)
    for name in flows:
        rr = [x for x in rows if x["flow"] == name]
        o = [float(np.log(x["error"] / y["error"]) / np.log(x["h"] / y["h"])) for x, y in zip(rr[:-1], rr[1:])]
        print(f"{name}: orders " + ", ".join(f"{v:.2f}" for v in o))
    pathlib.Path(a.out).write_text(json.dumps(dict(command="python " + " ".join(sys.argv), bins_r_over_rc=BINS, rows=rows),
                                              indent=1))


if __name__ == "__main__":
    main()
