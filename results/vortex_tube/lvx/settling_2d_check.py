"""theta_s of the settling balance (eqs 19-21, the solver's force laws) in the measured
two-dimensional flow moving with the C = 1.0 core, beside the same balance in that flow's
axisymmetric part (cases/vortex_tube/settling_theory.py's profile) and the one-way run.

The flow of a checkpoint is taken steady in the frame of the core (velocity u' = u - U_c, U_c
from the committed one-way track about the checkpoint's time): a bubble at rest in that frame
has slip -u'(x), the liquid's acceleration is (u'.grad) u', the dynamic pressure gradient
-rho_l (u'.grad) u' (section III.A's assumptions, without the axisymmetry).  u and v of the
800x121 grid are interpolated by bicubic splines; the rest state (acceleration 0,
ufvm.bubbles.forces.forces_numpy) is solved from the axisymmetric balance's point.  The
one-way run's bubbles over +-0.05 s about the checkpoint are given beside it (at the release
they are not entrained yet).  The
difference to the axisymmetric balance is what the non-axisymmetric part of the core (its
strain, ~0.1 of the rotation) does to (r_s, theta_s).

    python results/vortex_tube/lvx/settling_2d_check.py CKPT [CKPT ...] [--out FILE]

~1 min per checkpoint.  Wrote settling_2d_check.json from the x C study's pre_C1.0 final state
(X_c = 5.00 h_jet) and its C1.0_one-way checkpoint of step 7000 (X_c = 5.89 h_jet).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

import numpy as np
from scipy.interpolate import RectBivariateSpline
from scipy.optimize import root

from ufvm import constants as K
from ufvm.analytic.settling import TabulatedVortex
from ufvm.bubbles.forces import BubblePhysics, forces_numpy
from ufvm.diagnostics.vortex import vorticity, vorticity_centroid
from ufvm.io import checkpoint
from ufvm.loop import Simulation
from ufvm.study import sweep
from ufvm.study.metrics_vortex_tube import RC_PAPER

ROOT = Path(__file__).resolve().parents[3]
RUNS = ROOT / "results/vortex_tube/velocity_sqrtC/runs"
DIAMETERS_UM = (500, 700, 900, 1100)
RHO_B = 1.2  # [kg/m^3] the study's bubbles (cases/vortex_tube/study.toml)


def _settling_theory():
    spec = importlib.util.spec_from_file_location("settling_theory", ROOT / "cases/vortex_tube/settling_theory.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _one_way_settling(t0, d_um, half=0.05):
    """(r_s/r_c, theta_s) of the committed one-way run's d_um bubbles over t0 +- half [s]."""
    b = np.genfromtxt(RUNS / "C1.0_one-way__bubbles.csv", delimiter=",", names=True)
    b = b[(b["d_um"] == d_um) & (b["status"] == 0) & (np.abs(b["t"] - t0) <= half)]
    dx, dy = b["x"] - b["xc"], b["y"] - b["yc"]
    th = np.arctan2(dy, dx)
    return float(np.hypot(dx, dy).mean() / RC_PAPER), float(np.arctan2(np.sin(th).mean(), np.cos(th).mean()))


def _core_velocity(t0, half=0.05):
    tr = np.genfromtxt(RUNS / "C1.0_one-way__track.csv", delimiter=",", names=True)
    pre = np.genfromtxt(RUNS / "pre_C1.0__track.csv", delimiter=",", names=True)
    t = np.r_[pre["t"], tr["t"][1:]]
    x, y = np.r_[pre["xc"], tr["xc"][1:]], np.r_[pre["yc"], tr["yc"][1:]]
    m = np.abs(t - t0) <= half
    return float(np.polyfit(t[m], x[m], 1)[0]), float(np.polyfit(t[m], y[m], 1)[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--out", default=str(Path(__file__).with_name("settling_2d_check.json")))
    a = ap.parse_args(argv)
    st_mod = _settling_theory()
    S = st_mod.Study(ROOT / "cases/vortex_tube/study.toml")
    case = S.case(1.0, "one-way")
    bub, fluid = case["bubbles"], case["fluid"]
    cfg = sweep.load_study(ROOT / "cases/vortex_tube/study.toml", [])
    sim = Simulation(sweep.make_case(cfg, sweep.plan(cfg)[0]))
    X, V = sim.mesh.cell_centroid, sim.mesh.cell_volume
    bb = sim.mesh.bbox
    walls = ((0, float(bb[0, 0])), (1, float(bb[0, 1])))
    # the structured grid of the cell centres
    xs, ys = np.unique(np.round(X[:, 0], 9)), np.unique(np.round(X[:, 1], 9))
    ix = np.searchsorted(xs, np.round(X[:, 0], 9))
    iy = np.searchsorted(ys, np.round(X[:, 1], 9))
    phys = BubblePhysics(rho_l=fluid["rho"], mu_l=fluid["mu"], g=(0.0, -K.G, 0.0), c_am=bub["C_AM"],
                         drag=bub["drag"], lift=bub["lift"], c_l=bub["C_L"])
    out = {"rho_b": RHO_B, "fields": {}}
    for ck in a.checkpoints:
        state, meta = checkpoint.read(ck)
        sim.set_state({k: state[k] for k in ("flow", "t", "step")})
        t0 = float(state["t"])
        om = vorticity(sim.solver)[:, 2]
        seed = X[int(np.argmin(np.where(X[:, 0] > 0.3, om, 0.0))), :2]
        xc, yc = vorticity_centroid(X, om, V, seed, 4 * RC_PAPER, walls, 0.01, None, -1)
        Uc = _core_velocity(t0)
        grid = {}
        for k, f in (("u", sim.solver.u[:, 0] - Uc[0]), ("v", sim.solver.u[:, 1] - Uc[1])):
            G = np.full((xs.size, ys.size), np.nan)
            G[ix, iy] = f
            sel = (np.abs(xs - xc) < 5 * RC_PAPER)
            grid[k] = RectBivariateSpline(xs[sel], ys, G[sel], kx=3, ky=3)

        def fields(p):
            px, py = np.atleast_1d(p[0]), np.atleast_1d(p[1])
            u, v = grid["u"].ev(px, py), grid["v"].ev(px, py)
            ux, uy = grid["u"].ev(px, py, dx=1), grid["u"].ev(px, py, dy=1)
            vx, vy = grid["v"].ev(px, py, dx=1), grid["v"].ev(px, py, dy=1)
            z = np.zeros_like(u)
            dud = np.stack([u * ux + v * uy, u * vx + v * vy, z], axis=1)  # (u'.grad) u'
            return (np.stack([u + Uc[0], v + Uc[1], z], axis=1), np.stack([z, z, vx - uy], axis=1), dud,
                    -fluid["rho"] * dud)

        ub = np.array([[Uc[0], Uc[1], 0.0]])
        r, ut, omm = st_mod.measured_profile(cfg, sim, {k: state[k] for k in ("flow", "t", "step")}, (xc, yc))
        vort = TabulatedVortex(r, ut, omm, RC_PAPER)
        rec = {"t": t0, "step": int(meta.get("step", -1)), "X_c_over_hjet": xc / 0.1, "U_c": list(Uc), "sizes": {}}
        for d in DIAMETERS_UM:
            rs_run, th_run = _one_way_settling(t0, d)

            def acc(p):
                ul, wl, dul, gp = fields(p)
                return forces_numpy(ub, d * 1e-6, RHO_B, ul, wl, dul, gp, phys)[0][0, :2]

            rs_ax, th_ax = st_mod.theory_rs(vort, d, bub, fluid, RC_PAPER, rho_b=RHO_B)
            # from the axisymmetric balance's point (the run's bubbles may not have settled yet)
            p0 = np.array([xc + rs_ax * RC_PAPER * np.cos(th_ax), yc + rs_ax * RC_PAPER * np.sin(th_ax)])
            sol = root(acc, p0, method="hybr", options={"xtol": 1e-12})
            dx, dy = sol.x[0] - xc, sol.x[1] - yc
            rec["sizes"][str(d)] = {"two_d": {"r_s_over_rc": float(np.hypot(dx, dy) / RC_PAPER),
                                              "theta_s": float(np.arctan2(dy, dx)), "converged": bool(sol.success),
                                              "residual": float(np.linalg.norm(acc(sol.x)))},
                                    "axisymmetric": {"r_s_over_rc": float(rs_ax), "theta_s": float(th_ax)},
                                    "one_way_run_pm_0.05s": {"r_s_over_rc": rs_run, "theta_s": th_run}}
        out["fields"][Path(ck).name] = rec
        print(Path(ck).name, json.dumps(rec, default=float), flush=True)
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
