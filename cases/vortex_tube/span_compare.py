"""One cell against four cells in Z: the vortex-tube study's volumetric runs of C = 1.0 on the
one-cell grid (800 x 121 x 1, cases/vortex_tube/study.toml) beside the same runs on the paper's
800 x 121 x 4 grid (cases/vortex_tube/study_span4.toml); this script runs no flow.

    ufvm study cases/vortex_tube/study_span4.toml --out results/vortex_tube/span4   # the runs, then this
    python cases/vortex_tube/span_compare.py [SPAN_RESULTS] [--main results/vortex_tube] [--out DIR]

Per bubble size: Table VI's r_s / r_c and theta_s, Table VII's W (eq. 29) and E (eq. 32) and
the run's cost, on both grids, beside the paper's values of its Table V case.  Every number is
cases/vortex_tube/analysis.py's definition (its functions, the same windows): W and E of both
grids against the one-cell one-way run of the main study (its flow does not feel its bubbles,
and the four-cell flow without bubbles is the one-cell flow extruded: ufvm/study/seed.py).

SPAN_RESULTS (default results/vortex_tube/span4) is the four-cell study's results folder (its
summary.json); its runs' series are read from SPAN_RESULTS/runs/<run>__<file> (a flat copy, as
the committed results) or else from the study's run folder, which are then copied there.  The
one-cell runs are read from MAIN's flat copy (results/vortex_tube/runs).

Writes into DIR (default SPAN_RESULTS): span_compare.csv (one row per size and grid),
span_compare.json (the rows, the command, the commit), span_compare.md (the table) and
span_compare.png.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SPAN_STUDY = "cases/vortex_tube/study_span4.toml"
#: the Table V cases of C = 1.0 (Gamma_0 = 0.0159 m^2/s) by bubble diameter [um]
COLUMNS = ["grid", "run", "case", "d_um", "rs", "theta", "W", "E", "eps", "eps_oneway", "cells", "steps",
           "wall_s", "paper_rs", "paper_theta", "paper_W", "paper_E"]


def _analysis():
    spec = importlib.util.spec_from_file_location("vt_analysis", Path(__file__).with_name("analysis.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _span_runs(A, span: Path):
    """The four-cell study's configuration and its runs (the flat copy if there is one)."""
    cfg, runs = A.config(span)
    flat = span / "runs"
    if flat.is_dir() and any(flat.glob("*__done.json")):
        return cfg, A.Runs(flat, flat=True)
    return cfg, runs


def row_of(A, cfg, runs, name: str, one: dict, pre: dict, grid: str, d: int, paper: dict) -> dict | None:
    """One grid's numbers of one size (None when the run has not finished)."""
    rr = A._load_run(runs, name)
    if rr is None:
        return None
    win = A.windows(cfg, pre)
    xw = tuple(v * A.H_JET for v in win["x_window"])
    s = A._settling_from_csv(cfg, runs, rr, win).get(str(d), {})
    e1 = A._eps_of(cfg, one["_track"], xw)
    e2 = A._eps_of(cfg, rr["_track"], xw)
    row = {"grid": grid, "run": name, "d_um": d, "rs": s.get("r_s_over_rc"), "theta": s.get("theta_s"),
           "W": A._w_of(cfg, one["_track"], rr["_track"], xw), "E": (e2 - e1) / e1 * 100.0, "eps": e2,
           "eps_oneway": e1, "cells": rr.get("cells"),
           # steps count on from the precursor's (the run starts from its final state)
           "steps": int(rr["steps"]) - int(pre["steps"]) if "steps" in rr else None,
           "wall_s": rr.get("wall_loop_s")}
    row.update(paper)
    return row


def compare(span: Path, main: Path) -> tuple[list[dict], dict]:
    """The rows (one-cell and four-cell per size, sorted by size) and the configurations."""
    from ufvm.data import load_paper_tables

    A = _analysis()
    P = load_paper_tables()
    cfg4, runs4 = _span_runs(A, span)
    cfg1, _ = A.config(main)
    runs1 = A.Runs(main / "runs", flat=True)
    (C,) = cfg4["strengths"]
    pre = A._load_run(runs1, A._pre_name(cfg1, C))
    one = A._load_run(runs1, f"{A._tag(cfg1, C)}_one-way")
    if pre is None or one is None:
        raise SystemExit(f"{main / 'runs'}: the one-cell precursor and one-way run of C = {C} are needed")
    tag4 = A._tag(cfg4, C)
    # the span study's run names: <strength>_<bubbles label> (study_span4.toml)
    names4 = {int(d): n for n in runs4.names() for d in cfg4["diameters_um"] if n == f"{tag4}_z4_d{int(d)}_volumetric"}
    rows = []
    for d in cfg4["diameters_um"]:
        caseno = A.table_v_case(P, d, C)
        paper = {"case": caseno}
        if caseno:
            k = caseno - 1
            paper.update(paper_rs=P["table_VI_volumetric_rs_theta"][k][0],
                         paper_theta=P["table_VI_volumetric_rs_theta"][k][1],
                         paper_W=P["table_VII_W_percent"][k], paper_E=P["table_VII_E_percent"][k])
        r1 = row_of(A, cfg1, runs1, f"{A._tag(cfg1, C)}_d{int(d)}_volumetric", one, pre, "1 cell", int(d), paper)
        r4 = (row_of(A, cfg4, runs4, names4[int(d)], one, pre, "4 cells", int(d), paper)
              if int(d) in names4 else None)
        rows += [r for r in (r1, r4) if r is not None]
    return rows, {"span": cfg4, "main": cfg1, "runs4": runs4, "names4": list(names4.values()), "C": C}


def counts(rows: list[dict]) -> dict:
    """Per grid: sizes, W >= 0 (the paper's sign), theta_s within 0.1 rad and r_s within 0.05
    r_c of the paper, E within a factor 1.5 of the paper's."""
    out = {}
    for g in ("1 cell", "4 cells"):
        rs = [r for r in rows if r["grid"] == g]
        out[g] = {"n": len(rs), "W_paper_sign": sum(r["W"] >= 0 for r in rs),
                  "theta_within_0.1": sum(abs(r["theta"] - r["paper_theta"]) <= 0.1 for r in rs),
                  "rs_within_0.05": sum(abs(r["rs"] - r["paper_rs"]) <= 0.05 for r in rs),
                  "E_within_1.5x": sum(1 / 1.5 <= r["E"] / r["paper_E"] <= 1.5 for r in rs)}
    return out


def table_md(rows: list[dict]) -> str:
    f = lambda v, s: "" if v is None else s.format(v)  # noqa: E731
    lines = ["| case | d_b [um] | grid | r_s/r_c | paper | theta_s [rad] | paper | W [%] | paper | E [%] | paper "
             "| cells | steps | wall [s] |", "|" + "---|" * 14]
    for r in rows:
        lines.append(f"| {r['case']} | {r['d_um']} | {r['grid']} | {f(r['rs'], '{:.3f}')} | {f(r.get('paper_rs'), '{:.2f}')} "
                     f"| {f(r['theta'], '{:.3f}')} | {f(r.get('paper_theta'), '{:.2f}')} | {r['W']:.2f} "
                     f"| {f(r.get('paper_W'), '{:.2f}')} | {r['E']:.1f} | {f(r.get('paper_E'), '{:.1f}')} "
                     f"| {r['cells']} | {r['steps']} | {f(r['wall_s'], '{:.0f}')} |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path, title: str, tracks: dict | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 4, figsize=(14, 3.4))
    sty = {"1 cell": dict(marker="o", color="tab:blue"), "4 cells": dict(marker="s", color="tab:red")}
    for ax, key, lab in ((axs[0], "rs", "r_s / r_c"), (axs[1], "theta", "theta_s [rad]"),
                         (axs[2], "W", "W [%] (eq. 29)"), (axs[3], "E", "E [%] (eq. 32)")):
        for g in ("1 cell", "4 cells"):
            rs = [r for r in rows if r["grid"] == g]
            if rs:
                ax.plot([r["d_um"] for r in rs], [r[key] for r in rs], ls="-", label=f"ours, {g} in Z", **sty[g])
        pr = [r for r in rows if r["grid"] == "1 cell" and r.get("paper_" + key) is not None]
        ax.plot([r["d_um"] for r in pr], [r["paper_" + key] for r in pr], "k^--", label="paper (800x121x4)")
        if key == "W":
            ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_xlabel("d_b [um]")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    from ufvm.provenance import git_commit
    from ufvm.study.analysis import command_line
    from ufvm.study.metrics_vortex_tube import write_csv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="?", default="results/vortex_tube/span4",
                    help="the four-cell study's results folder (its summary.json)")
    ap.add_argument("--main", default="results/vortex_tube", help="the one-cell study's results (flat runs/)")
    ap.add_argument("--out", default=None, help="where the files go (default: RESULTS)")
    a = ap.parse_args(argv)
    span, main_dir = Path(a.results), Path(a.main)
    rows, ctx = compare(span, main_dir)
    if not any(r["grid"] == "4 cells" for r in rows):
        raise SystemExit(f"{span}: no four-cell run has finished")
    out = Path(a.out) if a.out else span
    out.mkdir(parents=True, exist_ok=True)
    ctx["runs4"].copy_to(out / "runs", ctx["names4"])
    write_csv(out / "span_compare.csv", COLUMNS, [["" if r.get(k) is None else r[k] for k in COLUMNS] for r in rows])
    summ = json.loads((span / "summary.json").read_text())
    meta = {"command": command_line("cases/vortex_tube/span_compare.py", argv), "commit": git_commit(),
            "span_study": {k: summ.get(k) for k in ("command", "commit", "study_file")},
            "rows": rows, "counts": counts(rows)}
    (out / "span_compare.json").write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    md = table_md(rows)
    (out / "span_compare.md").write_text(md)
    plot(rows, out / "span_compare.png",
         f"vortex tube, C = {ctx['C']}, volumetric: one cell vs four cells in Z (study commit "
         f"{str(summ.get('commit', '?'))[:7]})")
    print(md, end="")
    print(json.dumps(meta["counts"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
