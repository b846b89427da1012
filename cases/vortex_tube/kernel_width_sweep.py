"""Kernel-width sensitivity of the volumetric coupling in the vortex-tube study: the table and
the figure from the results of cases/vortex_tube/study_kernel_width.toml (this script runs no
flow).

    ufvm study cases/vortex_tube/study_kernel_width.toml           # the runs, then this script
    ufvm study cases/vortex_tube/study_kernel_width.toml --quick   # tiny mesh (~1 min)
    python cases/vortex_tube/kernel_width_sweep.py [RESULTS] [--quick] [--out DIR]   # again

Per volumetric run: its kernel sigma (bubbles.kernel_width), r_s / r_c of its bubbles (the
run's ``settling`` metric: about the core over the study's X_c window), W (eq. 29: the peak
vorticity against the one-way run of its strength over the decay window) and E (eq. 32: the
change of the L_vx decay rate over that window), from the runs' track.csv, beside the paper's
values of its Table V case (Tables VI-VII).  W and E are the definitions of
cases/vortex_tube/analysis.py (ufvm.diagnostics.series).

Writes <out>/kernel_width.csv (one row per width), kernel_width.json (the rows, the command,
the study's command and commit) and kernel_width.png; default out: the results folder.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ufvm.study.metrics_vortex_tube import H_JET, write_csv

STUDY = "cases/vortex_tube/study_kernel_width.toml"
#: Gamma_0 [m^2/s] of the paper's strengths C (Table V), by C
GAMMA_PAPER = {1.0: 0.0159, 1.3: 0.0207, 1.6: 0.0254}
COLUMNS = ["run", "case", "C", "d_um", "sigma", "sigma_unit", "sigma_mm", "rs_volumetric", "rs_one_way", "W", "E",
           "paper_rs_volumetric", "paper_W", "paper_E"]


def _track(runs_dir: Path, name: str) -> dict:
    a = np.genfromtxt(runs_dir / name / "track.csv", delimiter=",", names=True)
    return {k: np.atleast_1d(a[k]) for k in a.dtype.names}


def _strength(res, run) -> float:
    """The paper's C of a run: its strength label (C1.0, C1.3, C1.6)."""
    ax = next(a for a in res.cfg["sweep"] if a["name"] == "strength")
    v = res.plan(run)["point"]["strength"]
    return float(ax["labels"][ax["values"].index(v)].lstrip("C"))


def decay_window(res, pre: dict) -> tuple[float, float]:
    """The W and E window [m] of the ``track`` metric, shifted (``relative_to``, --quick) by
    where the precursor actually stopped."""
    tr = next(m for m in res.cfg["metric"] if m["name"] == "track")
    shift = 0.0
    if tr.get("relative_to") is not None:
        shift = float(pre["metrics"]["pre_track"]["X_c_end_over_hjet"]) - float(tr["relative_to"])
    lo, hi = tr["decay_window"]
    return (lo + shift) * H_JET, (hi + shift) * H_JET


def rows_from_results(res) -> list[dict]:
    """One row per volumetric run, sorted by sigma, against the one-way run of its strength."""
    from ufvm.data import load_paper_tables
    from ufvm.diagnostics.series import decay_rate, peak_vorticity_increase

    P = load_paper_tables()
    table_v = {(int(db), round(g, 4)): int(c) for c, db, g in P["table_V"]}
    runs_dir = Path(res.cfg["runs"])
    by_kind: dict[str, list] = {}
    for r in res.runs:
        case = res.case(r)
        kind = "precursor" if r["kind"] == "precursor" else case["bubbles"]["coupling"]
        by_kind.setdefault(kind, []).append((r, case))
    pre = {_strength(res, r): r for r, _ in by_kind.get("precursor", [])}
    one = {_strength(res, r): r for r, _ in by_kind.get("one-way", [])}
    rows = []
    for r, case in by_kind.get("volumetric", []):
        C = _strength(res, r)
        if C not in one or C not in pre:
            continue
        (d,) = {int(round(inj["diameter"] * 1e6)) for inj in case["bubbles"]["inject"]}
        xw = decay_window(res, pre[C])
        to, tv = _track(runs_dir, one[C]["name"]), _track(runs_dir, r["name"])
        e1 = decay_rate(to["t"], to["l_vx"], to["xc"], xw)
        e2 = decay_rate(tv["t"], tv["l_vx"], tv["xc"], xw)
        b = case["bubbles"]
        caseno = table_v.get((d, GAMMA_PAPER.get(round(C, 1))))
        row = {"run": r["name"], "case": caseno, "C": C, "d_um": d, "sigma": b["kernel_width"],
               "sigma_unit": b["kernel_width_unit"],
               "sigma_mm": b["kernel_width"] * 1e3 if b["kernel_width_unit"] == "m" else None,
               "rs_volumetric": r["metrics"]["settling"]["settling"][str(d)]["r_s_over_rc"],
               "rs_one_way": one[C]["metrics"]["settling"]["settling"][str(d)]["r_s_over_rc"],
               "W": peak_vorticity_increase(to["xc"], to["omega_peak"], tv["xc"], tv["omega_peak"], x_window=xw),
               "E": (e2 - e1) / e1 * 100.0}
        if caseno:
            row.update(paper_rs_volumetric=P["table_VI_volumetric_rs_theta"][caseno - 1][0],
                       paper_W=P["table_VII_W_percent"][caseno - 1], paper_E=P["table_VII_E_percent"][caseno - 1])
        rows.append(row)
    return sorted(rows, key=lambda row: (row["C"], row["d_um"], row["sigma"]))


def plot(rows: list[dict], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(11, 3.4))
    unit = "mm" if all(r["sigma_unit"] == "m" for r in rows) else "cells"
    x = [r["sigma_mm"] if unit == "mm" else r["sigma"] for r in rows]
    for ax, key, lab in ((axs[0], "rs_volumetric", "r_s / r_c"), (axs[1], "W", "W [%] (eq. 29)"),
                         (axs[2], "E", "E [%] (eq. 32)")):
        ax.plot(x, [r[key] for r in rows], "o-", label="volumetric")
        paper = rows[0].get("paper_" + key)
        if paper is not None:
            ax.axhline(paper, color="k", ls="--", lw=1, label=f"paper (case {rows[0]['case']})")
        if key == "rs_volumetric":
            ax.axhline(rows[0]["rs_one_way"], color="tab:green", ls=":", label="one-way")
        ax.set_xlabel(f"kernel sigma [{unit}]")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    from ufvm.provenance import git_commit
    from ufvm.study.analysis import parse_results

    a, res = parse_results(__doc__.splitlines()[0], study=STUDY, name="vortex_tube_kernel_width", argv=argv)
    rows = rows_from_results(res)
    if not rows:
        raise SystemExit(f"{res.summary_file}: no volumetric run with its one-way run and precursor finished")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "kernel_width.csv", COLUMNS, [["" if r.get(k) is None else r[k] for k in COLUMNS] for r in rows])
    meta = dict(res.provenance("cases/vortex_tube/kernel_width_sweep.py", argv), commit=git_commit(), rows=rows)
    (out / "kernel_width.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    plot(rows, out / "kernel_width.png", f"{res.cfg['study']['label']} (study commit {res.summary.get('commit', '?')[:7]})")
    print("| sigma | r_s/r_c volumetric | W [%] | E [%] |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['sigma']:g} {r['sigma_unit']} | {r['rs_volumetric']:.3f} | {r['W']:.2f} | {r['E']:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
