"""L_vx of eq. 30 (cells whole) against the area-weighted sum (rim cells by their share of the
disc, ufvm.study.metrics_vortex_tube.angular_momentum_area) on one flow field of the C = 1.0
tube, with the disc's centre moved across one cell (-h/2 .. h/2 in X and in Y about the eq-28
centroid): the cell-crossing part of each is what is left about a quadratic in the shift (the
quadratic is the physical change of L as the disc leaves the vortex centre).  Also where the
centres of the core lie against the eq-28 centroid (the first moment of omega, the omega peak
of a quadratic fit, the stagnation point of the flow moving with the core).

    python results/vortex_tube/lvx/release_field_check.py CKPT [CKPT ...] [--out FILE]

CKPT: checkpoints of the C = 1.0 precursor / one-way run of cases/vortex_tube/study.toml (the
full-2d grid).  Costs ~1 min (the mesh and one vorticity per checkpoint).  Wrote
release_field_check.json from the x C study's pre_C1.0 final state (X_c = 5.00 h_jet, the
release; the C = 1.0 runs are the same under both Gamma_0 readings) and its C1.0_one-way
checkpoint of step 7000 (X_c = 5.89 h_jet), copied while it ran.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ufvm.diagnostics.vortex import angular_momentum, vorticity, vorticity_centroid, window_mask
from ufvm.io import checkpoint
from ufvm.loop import Simulation
from ufvm.study import sweep
from ufvm.study.metrics_vortex_tube import RC_PAPER, angular_momentum_area, cell_size_x

ROOT = Path(__file__).resolve().parents[3]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--out", default=str(Path(__file__).with_name("release_field_check.json")))
    a = ap.parse_args(argv)
    cfg = sweep.load_study(ROOT / "cases/vortex_tube/study.toml", [])
    sim = Simulation(sweep.make_case(cfg, sweep.plan(cfg)[0]))
    m = sim.mesh
    X, V = m.cell_centroid, m.cell_volume
    h = cell_size_x(m)
    bb = m.bbox
    walls = ((0, float(bb[0, 0])), (1, float(bb[0, 1])))
    base = window_mask(X, walls=walls, wall_margin=0.01)
    out = {"cell_x": h, "r_c": RC_PAPER, "fields": {}}
    for ck in a.checkpoints:
        st, meta = checkpoint.read(ck)
        sim.set_state({k: st[k] for k in ("flow", "t", "step")})
        u, om = sim.solver.u, vorticity(sim.solver)[:, 2]
        seed = X[int(np.argmin(np.where(X[:, 0] > 0.3, om, 0.0))), :2]
        xc, yc = vorticity_centroid(X, om, V, seed, 4 * RC_PAPER, walls, 0.01, None, -1)
        r = np.hypot(X[:, 0] - xc, X[:, 1] - yc)
        w = np.where((r < 4 * RC_PAPER) & (om < 0), -om, 0.0) * V
        c1 = ((X[:, 0] * w).sum() / w.sum() - xc, (X[:, 1] * w).sum() / w.sum() - yc)
        k = r < 0.35 * RC_PAPER
        dx, dy = X[k, 0] - xc, X[k, 1] - yc
        q = np.linalg.lstsq(np.column_stack([np.ones(k.sum()), dx, dy, dx * dx, dx * dy, dy * dy]), om[k],
                            rcond=None)[0]
        pk = np.linalg.solve([[2 * q[3], q[4]], [q[4], 2 * q[5]]], -q[1:3])
        # the flow in the frame of the core (U_c of the track over the last 0.1 s is not in the
        # checkpoint: the velocity at the centroid, fitted linearly, is taken as the frame's)
        A = np.column_stack([np.ones(k.sum()), dx, dy])
        cu = np.linalg.lstsq(A, u[k, 0], rcond=None)[0]
        cv = np.linalg.lstsq(A, u[k, 1], rcond=None)[0]
        G = np.array([[cu[1], cu[2]], [cv[1], cv[2]]])
        S = 0.5 * (G + G.T)
        rec = {"t": float(st["t"]), "step": int(meta.get("step", -1)), "X_c_over_hjet": xc / 0.1,
               "Y_c_over_hjet": yc / 0.1, "U_at_centroid": [float(cu[0]), float(cv[0])],
               "omega_first_moment_minus_eq28_over_rc": [c1[0] / RC_PAPER, c1[1] / RC_PAPER],
               "omega_peak_minus_eq28_over_rc": [float(pk[0] / RC_PAPER), float(pk[1] / RC_PAPER)],
               "strain_eigenvalues": [float(v) for v in np.linalg.eigvalsh(S)],
               "strain_axis_deg": float(np.degrees(0.5 * np.arctan2(2 * S[0, 1], S[0, 0] - S[1, 1]))),
               "rotation_rate": float(0.5 * (G[1, 0] - G[0, 1]))}
        s = np.linspace(-0.5 * h, 0.5 * h, 41)
        for ax in (0, 1):
            hard, area = [], []
            for d in s:
                c = (xc + d * (ax == 0), yc + d * (ax == 1))
                hard.append(angular_momentum(X, u, V, c, RC_PAPER, sim.rho_l, -1, mask=base))
                area.append(angular_momentum_area(X, u, V, c, RC_PAPER, h, sim.rho_l, -1, mask=base))
            for name, L in (("hard", np.array(hard)), ("area", np.array(area))):
                res = L - np.polyval(np.polyfit(s, L, 2), s)
                rec[f"shift_{'xy'[ax]}_{name}"] = {"L_mean": float(L.mean()), "ptp_over_mean": float(np.ptp(L) / L.mean()),
                                                   "crossing_ptp_over_mean": float(np.ptp(res) / L.mean()),
                                                   "L": L.tolist()}
        out["fields"][Path(ck).name] = rec
        print(Path(ck).name, {kk: (v if not isinstance(v, dict) else
                                   (round(v["ptp_over_mean"], 5), round(v["crossing_ptp_over_mean"], 5)))
                              for kk, v in rec.items()}, flush=True)
    out["shift"] = s.tolist()
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
