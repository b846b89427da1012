"""Settling theory (eqs 19-23, full angle range) against direct integration over a grid of
bubbles and Gaussian vortices (issue #16; not a paper table).

For every d_b in 300-1500 um (100 um steps), Gamma_0 in 0.01-0.06 m^2/s and r_c in 5-20 mm the
theory (``ufvm.analytic.settling.settling_location``) gives the settling point or says there is
none; the bubble equations of motion are integrated in the prescribed vortex (RK3, adaptive
sub-steps, ``advance_analytic``) from the paper's release point (r = r_c, theta = 0, liquid
velocity) in chunks of ``--chunk`` seconds until the bubble is at rest (speed and drift over a
chunk below the tolerances) or ``--t-max`` is reached; a bubble still moving then has found no
settling point.  Where the theory has a point the direct run did not reach from r_c (another
basin), a second run starts next to the theory's point.

    python cases/gaussian_direct/settling_sweep.py            # 312 cases, ~20 s on 2 cores
    python cases/gaussian_direct/settling_sweep.py --quick    # a 24-case sample

Writes results/gaussian_direct/settling_sweep.{csv,json,png}.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np

from ufvm import constants as C
from ufvm.analytic.flows import GaussianVortex
from ufvm.analytic.settling import NoSettlingPoint, settling_location
from ufvm.bubbles.direct import integrate_to_rest

D_B = np.arange(300, 1501, 100) * 1e-6  # [m]
GAMMA0 = (0.01, 0.02, 0.03, 0.04, 0.05, 0.06)  # [m^2/s]
R_C = (0.005, 0.010, 0.015, 0.020)  # [m]
TOL_R = 1e-6  # agreement required, in r_c
TOL_TH = 1e-5  # [rad]


def direct(flow, d, x0, u0, chunk=1.0, t_max=300.0):
    st = integrate_to_rest(flow, d, x0, u0, chunk=chunk, t_max=t_max)
    return st.r, st.theta, st.settled, st.t_settled


def run(quick=False, chunk=1.0, t_max=300.0):
    rows = []
    d_list = D_B[::4] if quick else D_B
    g_list = GAMMA0[::2] if quick else GAMMA0
    rc_list = R_C[::2] if quick else R_C
    for rc in rc_list:
        for g0 in g_list:
            flow = GaussianVortex(gamma0=g0, rc=rc)
            theory = []
            for d in d_list:
                try:
                    s = settling_location(flow, d)
                    theory.append((s.r_s, s.theta_s, len(s.roots)))
                except NoSettlingPoint:
                    theory.append((np.nan, np.nan, 0))
            x0 = np.repeat(flow.point(rc, 0.0)[None], len(d_list), axis=0)
            u0 = flow.velocity(x0)
            T = time.perf_counter()
            r, th, ok, t_at = direct(flow, d_list, x0, u0, chunk, t_max)
            # theory point not reached from r_c: start next to it (is it reachable at all?)
            miss = np.array([np.isfinite(tp[0]) for tp in theory]) & ~ok
            near = np.zeros(len(d_list), bool)
            if miss.any():
                idx = np.flatnonzero(miss)
                xs = np.array([flow.point(theory[i][0] * 1.01, theory[i][1]) for i in idx])
                r2, th2, ok2, t2 = direct(flow, d_list[idx], xs, np.zeros_like(xs), chunk, t_max)
                r[idx], th[idx], ok[idx], t_at[idx] = r2, th2, ok2, t2
                near[idx] = True
            wall = time.perf_counter() - T
            for k, d in enumerate(d_list):
                rs, ths, nroots = theory[k]
                has_t = bool(np.isfinite(rs))
                dr = abs(r[k] - rs) / rc if has_t and ok[k] else np.nan
                dth = abs(np.angle(np.exp(1j * (th[k] - ths)))) if has_t and ok[k] else np.nan
                agree = (has_t and ok[k] and dr <= TOL_R and dth <= TOL_TH) or (not has_t and not ok[k])
                rows.append(dict(d_b_um=round(d * 1e6), gamma0=g0, r_c_mm=rc * 1e3, theory_point=has_t,
                                 roots=nroots, r_s_theory=rs / rc, theta_s_theory=ths,
                                 direct_settled=bool(ok[k]), started_near_theory=bool(near[k]),
                                 r_s_direct=r[k] / rc if ok[k] else np.nan, theta_s_direct=th[k] if ok[k] else np.nan,
                                 t_settled_s=t_at[k], dr_over_rc=dr, dtheta=dth, agree=bool(agree)))
            print(f"r_c {rc * 1e3:4.0f} mm Gamma_0 {g0:.2f}: {sum(row['agree'] for row in rows[-len(d_list):])}"
                  f"/{len(d_list)} agree ({wall:.1f} s)", flush=True)
    return rows


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    ok = [r for r in rows if r["theory_point"] and r["direct_settled"]]
    for a, key, lab in ((ax[0], "dr_over_rc", "|r_s,direct - r_s,theory| / r_c"),
                        (ax[1], "dtheta", "|theta_s,direct - theta_s,theory| [rad]")):
        x = [r["theta_s_theory"] for r in ok]
        y = [max(r[key], 1e-16) for r in ok]
        a.semilogy(x, y, "o", ms=4)
        a.axhline(TOL_R if key == "dr_over_rc" else TOL_TH, color="r", lw=1, label="tolerance")
        a.set_xlabel("theta_s (theory) [rad]")
        a.set_ylabel(lab)
        a.legend()
    n_none = sum(1 for r in rows if not r["theory_point"] and not r["direct_settled"])
    fig.suptitle(f"settling theory vs direct integration: {sum(r['agree'] for r in rows)}/{len(rows)} agree "
                 f"({n_none} with no settling point in both)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 24-case sample")
    ap.add_argument("--chunk", type=float, default=1.0, help="seconds per convergence check")
    ap.add_argument("--t-max", type=float, default=300.0, help="longest direct integration [s]")
    ap.add_argument("--out", default="results/gaussian_direct/settling_sweep.csv")
    a = ap.parse_args(argv)
    from ufvm.provenance import git_commit, git_dirty

    T = time.perf_counter()
    rows = run(a.quick, a.chunk, a.t_max)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    n_agree = sum(r["agree"] for r in rows)
    summ = {"cases": len(rows), "agree": n_agree,
            "theory_and_direct_settle": sum(1 for r in rows if r["theory_point"] and r["direct_settled"]),
            "neither_settles": sum(1 for r in rows if not r["theory_point"] and not r["direct_settled"]),
            "theta_s_negative": sum(1 for r in rows if r["theory_point"] and r["theta_s_theory"] < 0),
            "max_dr_over_rc": float(np.nanmax([r["dr_over_rc"] for r in rows])),
            "max_dtheta": float(np.nanmax([r["dtheta"] for r in rows])),
            "disagree": [r for r in rows if not r["agree"]],
            "tolerances": {"r_over_rc": TOL_R, "theta_rad": TOL_TH},
            "wall_s": round(time.perf_counter() - T, 1),
            "command": "python cases/gaussian_direct/settling_sweep.py" + (" --quick" if a.quick else ""),
            "commit": git_commit(), "dirty": git_dirty()}
    out.with_suffix(".json").write_text(json.dumps(summ, indent=1, default=float) + "\n")
    print(f"{n_agree}/{len(rows)} agree; max |dr|/r_c {summ['max_dr_over_rc']:.2e}, max |dtheta| "
          f"{summ['max_dtheta']:.2e} rad; {summ['neither_settles']} cases with no settling point in both; "
          f"{summ['theta_s_negative']} with theta_s < 0")
    print(f"wrote {out}, {out.with_suffix('.json')}, {plot(rows, out.with_suffix('.png'))}")


if __name__ == "__main__":
    main()
