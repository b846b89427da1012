"""All 14 cases of Table I (section III.A, Fig. 3): direct integration of one air bubble in
the stationary Gaussian vortex (prescribed liquid, eqs 16-18) against the settling theory
(eqs 19-23, corrected sign, docs/decisions.md).

Released at r = r_c, theta = 0 with the local liquid velocity; RK3 with the adaptive
sub-step (min(0.5 tau_eff, 0.02/Omega), docs/decisions.md "Bubble time step"); (r, theta)
averaged over t = 2.9-3.0 s (the paper averages over 0.1 s, 1.8 s after injection).  Writes results/gaussian_direct/settling.csv.

    python cases/gaussian_direct/run.py            # ~5 s on 2 cores (numba compile included)
    python cases/gaussian_direct/run.py --dt 2e-6  # the paper's fixed bubble step (~20 s)
    python cases/gaussian_direct/run.py --plot     # also settling.png (Fig. 3 layout)
    python cases/gaussian_direct/run.py --gamma-factor 0.88  # the paper's theory curve (Gamma_0 - 12 %)
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from ufvm import constants as C
from ufvm.analytic.flows import GaussianVortex
from ufvm.analytic.settling import settling_location
from ufvm.bubbles.cloud import BubbleCloud
from ufvm.bubbles.direct import run_direct
from ufvm.bubbles.integrate import advance_analytic


def run_case(case: int, dt_b=None, t_end=3.0, gamma_factor=1.0):
    d, gamma0, st = C.TABLE_I[case]
    flow = GaussianVortex(gamma0=gamma0 * gamma_factor)
    s = settling_location(flow, d)
    x0 = flow.point(flow.rc, 0.0)[None]
    c = BubbleCloud.create(x0, flow.velocity(x0), d=d, rho=C.RHO_AIR)
    advance_analytic(c, flow, 0.0, t_end - 0.1, dt_b=dt_b)
    # the averaging window: ufvm's direct-integration run, recorded every 0.01 s
    rec = {"record_dt": 0.01} if dt_b is None else {"record_every": max(1, int(round(0.01 / dt_b)))}
    tr = run_direct(flow, c, t_end, dt_b=dt_b, t0=t_end - 0.1, **rec)
    r, th = flow.polar(tr.x[1:, 0, :])
    rs, ths = list(r), list(th)
    return dict(case=case, d_b_um=d * 1e6, gamma0=gamma0, St_b=st,
                r_s_theory=s.r_s / flow.rc, theta_s_theory=s.theta_s,
                r_s_sim=np.mean(rs) / flow.rc, theta_s_sim=np.mean(ths),
                dr_over_rc=(np.mean(rs) - s.r_s) / flow.rc, dtheta=np.mean(ths) - s.theta_s,
                Re_b=s.re_b, C_D=s.c_d, C_L=s.c_l)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=None, help="fixed bubble step (default adaptive)")
    ap.add_argument("--out", default="results/gaussian_direct/settling.csv")
    ap.add_argument("--gamma-factor", type=float, default=1.0, help="scale Gamma_0 (paper's theory: 0.88)")
    ap.add_argument("--plot", action="store_true", help="write settling.png beside the CSV")
    a = ap.parse_args(argv)
    rows = [run_case(k, dt_b=a.dt, gamma_factor=a.gamma_factor) for k in sorted(C.TABLE_I)]
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"{'case':>4} {'d_b':>6} {'Gamma0':>6} {'r_s/r_c th':>10} {'sim':>10} {'theta_s th':>10} {'sim':>10} {'dr/r_c':>9} {'dtheta':>9}")
    for r in rows:
        print(f"{r['case']:4d} {r['d_b_um']:6.0f} {r['gamma0']:6.2f} {r['r_s_theory']:10.5f} {r['r_s_sim']:10.5f} "
              f"{r['theta_s_theory']:10.5f} {r['theta_s_sim']:10.5f} {r['dr_over_rc']:9.1e} {r['dtheta']:9.1e}")
    print(f"wrote {out}")
    if a.plot:
        print(f"wrote {plot(rows, out.with_suffix('.png'))}")


def plot(rows, path):
    """Settling points in the core, x/r_c vs y/r_c (layout of Fig. 3): theory (filled) and
    direct integration (open)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4.5))
    for r in rows:
        xt, yt = r["r_s_theory"] * np.cos(r["theta_s_theory"]), r["r_s_theory"] * np.sin(r["theta_s_theory"])
        xs, ys = r["r_s_sim"] * np.cos(r["theta_s_sim"]), r["r_s_sim"] * np.sin(r["theta_s_sim"])
        ax.plot(xt, yt, "ko", ms=5)
        ax.plot(xs, ys, "o", mfc="none", mec="tab:red", ms=9)
        ax.annotate(str(r["case"]), (xt, yt), textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.plot([], [], "ko", label="theory, eqs 19-23 (sign corrected)")
    ax.plot([], [], "o", mfc="none", mec="tab:red", label="direct integration, RK3")
    ax.set_xlabel("x / r_c")
    ax.set_ylabel("y / r_c")
    ax.set_aspect("equal")
    ax.set_xlim(0, 0.3)
    ax.set_ylim(0, 0.3)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("Table I settling points, clockwise Gaussian vortex", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


if __name__ == "__main__":
    main()
