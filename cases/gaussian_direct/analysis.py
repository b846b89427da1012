"""Table I (section III.A, Fig. 3) from `ufvm study cases/gaussian_direct/study.toml`: the
direct-integration settling point of each case beside the eqs 19-23 point (sign corrected,
docs/decisions.md), written as settling.csv (and settling.png, the layout of Fig. 3) into
the study's results folder.

    ufvm study cases/gaussian_direct/study.toml          # the runs, then this script
    python cases/gaussian_direct/analysis.py             # again from results/gaussian_direct
"""

from __future__ import annotations

import csv
import json

import numpy as np

from ufvm import constants as C

COLUMNS = ("case", "d_b_um", "gamma0", "St_b", "r_s_theory", "theta_s_theory", "r_s_sim", "theta_s_sim",
           "dr_over_rc", "dtheta", "Re_b", "C_D", "C_L")


def rows_from_results(res) -> list[dict]:
    """One row per Table I case (its number from the run label caseNN)."""
    rows = []
    for run in res.runs:
        k = int(run["name"].removeprefix("case"))
        case = res.case(run)
        d = case["bubbles"]["inject"][0]["diameter"]
        g = case["flow"]["analytic"]["params"]["gamma"]
        s = run["metrics"]["settling"]
        rows.append(dict(case=k, d_b_um=d * 1e6, gamma0=g, St_b=C.TABLE_I[k][2],
                         r_s_theory=s["theory_r_s_over_rc"][0], theta_s_theory=s["theory_theta_s"][0],
                         r_s_sim=s["r_s_over_rc"][0], theta_s_sim=s["theta_s"][0],
                         dr_over_rc=s["dr_over_rc"][0], dtheta=s["dtheta"][0],
                         Re_b=s["Re_b"][0], C_D=s["C_D"][0], C_L=s["C_L"][0]))
    return sorted(rows, key=lambda r: r["case"])


def plot(rows, path, note=""):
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
    ax.set_title("Table I settling points, clockwise Gaussian vortex" + note, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv=None):
    from ufvm.study.analysis import parse_results

    a, res = parse_results(__doc__.splitlines()[0], study="cases/gaussian_direct/study.toml", name="gaussian_direct",
                           argv=argv)
    rows = rows_from_results(res)
    a.out.mkdir(parents=True, exist_ok=True)
    with (a.out / "settling.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        w.writeheader()
        w.writerows(rows)
    (a.out / "settling_provenance.json").write_text(
        json.dumps(res.provenance("cases/gaussian_direct/analysis.py", argv), indent=1) + "\n")
    print(f"{'case':>4} {'d_b':>6} {'Gamma0':>6} {'r_s/r_c th':>10} {'sim':>10} {'theta_s th':>10} {'sim':>10} "
          f"{'dr/r_c':>9} {'dtheta':>9}")
    for r in rows:
        print(f"{r['case']:4d} {r['d_b_um']:6.0f} {r['gamma0']:6.2f} {r['r_s_theory']:10.5f} {r['r_s_sim']:10.5f} "
              f"{r['theta_s_theory']:10.5f} {r['theta_s_sim']:10.5f} {r['dr_over_rc']:9.1e} {r['dtheta']:9.1e}")
    print(f"wrote {a.out / 'settling.csv'}, {plot(rows, a.out / 'settling.png')}")


if __name__ == "__main__":
    main()
