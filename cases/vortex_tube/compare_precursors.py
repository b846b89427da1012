"""Compare vortex-tube precursors (mesh, precursor kind): trajectory, circulation, core radius.

    python cases/vortex_tube/compare_precursors.py --out results/vortex_tube/precursors \
        "quarter jet=runs/vortex_tube_jet_quarter/pre_C1.0" \
        "400x61x1 jet=runs/vt_m400/pre_C1.0" \
        "quarter gaussian=runs/vortex_tube/pre_C1.0"

Each LABEL=RUN_DIR is a precursor run folder of ``ufvm study``: its ``track.csv`` when the run
finished, otherwise the track stored in its newest checkpoint (a run still going or stopped).
Writes precursors.csv (every sample), precursors_summary.csv/.md (travel-phase statistics) and
precursors.png.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ufvm.study.metrics_vortex_tube import H_JET as H
from ufvm.study.metrics_vortex_tube import RC_PAPER as RC
from ufvm.study.metrics_vortex_tube import T_JET

UMAX = 0.5157  # m/s, peak of the Table IV inlet polynomial, C = 1


def load_track(d: Path):
    f = d / "track.csv"
    if f.is_file():
        a = np.genfromtxt(f, delimiter=",", names=True)
        return np.column_stack([a[k] for k in ("t", "xc", "yc", "omega_peak", "l_vx", "gamma", "r_core")]), True
    from ufvm.io import checkpoint

    st, _ = checkpoint.read(checkpoint.resolve(d / "checkpoints"))
    # the vortex_track sampler's rows ("<metric>__rows"; "track__rows" in the former engine's runs)
    rows = next(v for k, v in st["study"].items() if k.endswith("__rows"))
    return np.asarray(rows, float), False


def stats(a, t0):
    t, X, Y, wp, L, G, rc = a.T
    m = (t > t0) & (X > 1.0 * H)
    out = {"t_end": t[-1], "X_end/h": X[-1] / H, "samples": int(m.sum())}
    if m.sum() >= 5:
        out.update({"U_c [m/s]": np.polyfit(t[m], X[m], 1)[0], "Y_c/h mean": Y[m].mean() / H,
                    "Y_c/h std": Y[m].std() / H, "Gamma [cm^2/s] mean": 1e4 * np.nanmean(G[m]),
                    "r_core [cm] median": 100 * np.nanmedian(rc[m]),
                    "r_core [cm] IQR": 100 * float(np.subtract(*np.nanpercentile(rc[m], [75, 25])))})
        out["U_c/U_max"] = out["U_c [m/s]"] / UMAX
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR")
    ap.add_argument("--out", default="results/vortex_tube/precursors")
    ap.add_argument("--t0", type=float, default=T_JET, help="travel phase starts after this time [s] (the jet pulse)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    rows, summ = [], []
    for spec in a.runs:
        lab, _, path = spec.partition("=")
        tr, finished = load_track(Path(path))
        tr = tr[np.abs(tr[:, 5]) > 1e-6]  # before the jet has shed vorticity the centroid is meaningless
        t0 = 0.0 if "gauss" in lab else a.t0
        s = stats(tr, t0)
        s = {"run": lab, "finished": finished, **s}
        summ.append(s)
        rows += [[lab, *r] for r in tr]
        ax[0].plot(tr[:, 1] / H, tr[:, 2] / H, label=lab)
        ax[1].plot(tr[:, 1] / H, tr[:, 5] * 1e4, label=lab)
        ax[2].plot(tr[:, 1] / H, tr[:, 6] * 100, ".", ms=2, label=lab)
    ax[0].axhline(-0.27, color="k", ls=":")
    ax[0].set_ylabel("Y_c/h_jet")
    ax[1].axhline(159, color="k", ls=":")
    ax[1].set_ylabel("Gamma (window) [cm^2/s]")
    ax[2].axhline(100 * RC, color="k", ls=":")
    ax[2].set_ylabel("r_core [cm]")
    ax[2].set_xlabel("X_c/h_jet")
    ax[2].set_ylim(0, 4)
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "precursors.png", dpi=110)
    with open(out / "precursors.csv", "w") as fh:
        fh.write("run,t,xc,yc,omega_peak,l_vx,gamma,r_core\n")
        for r in rows:
            fh.write(",".join([r[0]] + [f"{v:.8g}" for v in r[1:]]) + "\n")
    keys = sorted({k for s in summ for k in s}, key=lambda k: (k != "run", k))
    with open(out / "precursors_summary.csv", "w") as fh:
        fh.write(",".join(keys) + "\n")
        for s in summ:
            fh.write(",".join(f"{s.get(k, ''):.4g}" if isinstance(s.get(k), float) else str(s.get(k, ""))
                              for k in keys) + "\n")
    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for s in summ:
        md.append("| " + " | ".join(f"{s.get(k, ''):.4g}" if isinstance(s.get(k), float) else str(s.get(k, ""))
                                    for k in keys) + " |")
    (out / "precursors_summary.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
