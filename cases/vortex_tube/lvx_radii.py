"""E (eq. 32) with L_vx (eq. 30) summed over discs of other radii than r_c: the one-way and
volumetric runs of the x C study again, with the track metric's ``lvx_radii`` (this script
runs no flow; it reads what those runs wrote).

    cp -r runs/vortex_tube/pre_C1.0 runs/vortex_tube/pre_C1.3 runs/vortex_tube/pre_C1.6 runs/vt_lvx/
    ufvm study cases/vortex_tube/study.toml --out /tmp/lvx/out --set study.runs=runs/vt_lvx \
        --set "sweep.bubbles={labels = [\"one-way\", \"d500_volumetric\", ...], values = [...]}" \
        --set 'metric.track.lvx_radii=[1.0, 1.25, 1.5, 2.0, 2.5, 3.0]' --set study.workers=2
    python cases/vortex_tube/lvx_radii.py runs/vt_lvx --study-runs runs/vortex_tube [--out DIR]

(the bubbles values: the study file's one-way and volumetric entries, the two-way ones left
out; with the precursors copied only the bubble runs run again.  ``--set 'sweep.strength=...'``
restricts the strengths, as the first four runs were made: C = 1.3 and 1.0, one-way and 1100
um.  They are the study's cases, hence the same steps: each track.csv is compared byte for
byte with the study's when --study-runs names its folder.)

Per volumetric run and disc radius R [r_c]: eps of the one-way run and of the volumetric run (the
line through L_vx(R) over X_c = 5.2-5.8 h_jet, eq. 31), E(R), beside the paper's E of the case
and the one-way eps the paper's E implies (cases/vortex_tube/e_budget.py).  Writes
DIR/lvx_radii.csv, lvx_radii.json and lvx_radii.png (default DIR: results/vortex_tube/lvx_radii).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
COLUMNS = ["C", "case", "d_um", "R_over_rc", "eps_oneway", "eps_volumetric", "E", "paper_E", "E_over_paper",
           "eps_paper_implied", "eps_oneway_over_paper"]


def _analysis():
    """cases/vortex_tube/analysis.py (its Table V case lookup)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("vt_analysis", Path(__file__).with_name("analysis.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rows_of(runs: Path, budget: dict) -> list[dict]:
    """One row per volumetric run with its one-way run (both with eps_radii) and disc radius."""
    from ufvm.data import load_paper_tables

    P = load_paper_tables()
    rows = []
    for one in sorted(runs.glob("C*_one-way/done.json")):
        tag = one.parent.name.split("_")[0]
        C = float(tag.lstrip("C"))
        e1 = json.loads(one.read_text())["metrics"]["track"].get("eps_radii")
        if not e1:
            continue
        vols = sorted(runs.glob(f"{tag}_d*_volumetric/done.json"), key=lambda f: int(f.parent.name.split("_")[1][1:]))
        for vol in vols:
            d = int(vol.parent.name.split("_")[1][1:])
            e2 = json.loads(vol.read_text())["metrics"]["track"].get("eps_radii")
            case = _analysis().table_v_case(P, d, C)
            if not e2 or case is None:
                continue
            pe = P["table_VII_E_percent"][case - 1]
            implied = next(r["eps_paper_implied"] for r in budget["rows"] if r["case"] == case)
            for R in sorted(e1, key=float):
                E = (e2[R] - e1[R]) / e1[R] * 100.0
                rows.append({"C": C, "case": case, "d_um": d, "R_over_rc": float(R), "eps_oneway": e1[R],
                             "eps_volumetric": e2[R], "E": E, "paper_E": pe, "E_over_paper": E / pe,
                             "eps_paper_implied": implied, "eps_oneway_over_paper": e1[R] / implied})
    return rows


def plot(rows: list[dict], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.8))
    cols = {1.0: "tab:blue", 1.3: "tab:orange", 1.6: "tab:green"}
    marks = {500: "v", 700: "s", 900: "D", 1100: "o"}
    for C in sorted({r["C"] for r in rows}):
        first = min(r["case"] for r in rows if r["C"] == C)
        rs = [r for r in rows if r["case"] == first]
        R = [r["R_over_rc"] for r in rs]
        axs[0].plot(R, [-r["eps_oneway"] for r in rs], "o-", color=cols[C], label=f"C = {C}: one-way eps, ours")
        axs[0].axhline(-rs[0]["eps_paper_implied"], color=cols[C], ls="--", lw=1,
                       label=f"C = {C}: the paper's, implied by its E (e_budget)")
        for case in sorted({r["case"] for r in rows if r["C"] == C}):
            rc_ = [r for r in rows if r["case"] == case]
            axs[1].plot([r["R_over_rc"] for r in rc_], [r["E_over_paper"] for r in rc_], "-",
                        marker=marks.get(rc_[0]["d_um"], "o"), color=cols[C],
                        label=f"case {case} (C = {C}, {rc_[0]['d_um']} um)")
    axs[1].axhspan(1 / 1.5, 1.5, color="0.9", label="within 1.5x")
    axs[1].set_yscale("log")
    axs[0].set_xlabel("L_vx disc radius R / r_c")
    axs[0].set_ylabel("-eps one-way [N m]")
    axs[1].set_xlabel("L_vx disc radius R / r_c")
    axs[1].set_ylabel("E / E paper (eq. 32)")
    for ax in axs:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.suptitle("vortex tube x C: eps and E with L_vx over discs of radius R (eq. 30 takes R = r_c)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    from ufvm.provenance import git_commit
    from ufvm.study.analysis import command_line
    from ufvm.study.metrics_vortex_tube import write_csv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", help="the run folder of the lvx_radii runs")
    ap.add_argument("--study-runs", default=None, help="the x C study's run folder: compare the tracks byte for byte")
    ap.add_argument("--budget", default=str(ROOT / "results/vortex_tube/e_budget/e_budget.json"))
    ap.add_argument("--out", default=str(ROOT / "results/vortex_tube/lvx_radii"))
    a = ap.parse_args(argv)
    runs, out = Path(a.runs), Path(a.out)
    rows = rows_of(runs, json.loads(Path(a.budget).read_text()))
    if not rows:
        raise SystemExit(f"{runs}: no one-way and d1100 volumetric pair with eps_radii")
    out.mkdir(parents=True, exist_ok=True)
    meta = {"command": command_line("cases/vortex_tube/lvx_radii.py", argv), "commit": git_commit(), "rows": rows,
            "runs": {}}
    for d in sorted(p.parent for p in runs.glob("C*/done.json")):
        dj = json.loads((d / "done.json").read_text())
        info = {"case_hash": dj.get("case_hash"), "steps": dj.get("steps"), "wall_loop_s": dj.get("wall_loop_s")}
        if a.study_runs:
            ref = Path(a.study_runs) / d.name / "track.csv"
            info["track_equal_to_study"] = ref.is_file() and ref.read_bytes() == (d / "track.csv").read_bytes()
        meta["runs"][d.name] = info
        for f in ("track.csv", "lvx_radii.csv"):
            if (d / f).is_file():
                (out / f"{d.name}__{f}").write_bytes((d / f).read_bytes())
    write_csv(out / "lvx_radii.csv", COLUMNS, [[r[k] for k in COLUMNS] for r in rows])
    (out / "lvx_radii.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    plot(rows, out / "lvx_radii.png")
    for r in rows:
        print(f"C {r['C']} R {r['R_over_rc']:g} r_c: eps_one {r['eps_oneway']:.3e} ({r['eps_oneway_over_paper']:.2f} of "
              f"the paper's) E {r['E']:.1f} % (paper {r['paper_E']:.1f}, ratio {r['E_over_paper']:.2f})")
    print(json.dumps(meta["runs"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
