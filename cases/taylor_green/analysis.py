"""Taylor-Green verification matrix of the flow solver (issue #3; not a paper case): the
tables and the figure from the three study files' results (this script runs no flow).

  space     cases/taylor_green/study.toml: standing viscous TG, nu = 0.05, T = 0.25,
            dt = 0.1/N, error against the exact decay
  time      cases/taylor_green/study_time.toml: one mesh per kind, nu = 0.02, T = 1,
            dt = T/8, T/16, T/32 against the dt = T/128 run (the L2 norm of the difference
            of the final velocities, made here from the runs' final states)
  inviscid  cases/taylor_green/study_inviscid.toml: nu = 0, T = 2, CFL 0.5 on 2 pi/N:
            velocity error and E(T)/E0 - 1

Run the studies, then this script:

    ufvm study cases/taylor_green/study.toml
    ufvm study cases/taylor_green/study_time.toml
    ufvm study cases/taylor_green/study_inviscid.toml
    python cases/taylor_green/analysis.py [--out results/taylor_green]

Writes <out>/{verification.csv, verification.json, verification.png, README.md} (the tests
present are written; a study not run is left out).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ufvm.flow.verification import observed_orders

HERE = Path(__file__).resolve().parent
KINDS = ("hex", "split-box prisms", "Delaunay prisms", "tetrahedra")


def l2(a, b, vol) -> float:
    """Volume-weighted RMS norm of a - b over the cells ((n, 3) arrays)."""
    d = np.asarray(a) - np.asarray(b)
    return float(np.sqrt(np.sum((d * d).sum(1) * vol) / np.sum(vol)))


def orders(x, e) -> list[float]:
    return observed_orders(x, e).tolist()


def _rows_from_summary(summary: dict, test: str) -> list[dict]:
    """One row per mesh kind of a space or inviscid study: refinement 1/N, errors, orders."""
    by_mesh: dict[str, list[dict]] = {}
    for r in summary["runs"]:
        by_mesh.setdefault(r["values"]["param.mesh"], []).append(r)
    rows = []
    for mesh in KINDS:
        runs = sorted(by_mesh.get(mesh, []), key=lambda r: -r["values"]["param.refinement"])
        if not runs:
            continue
        x = [r["values"]["param.refinement"] for r in runs]
        e = [r["metrics"]["error"] for r in runs]
        row = dict(mesh=mesh, test=test, runs=[r["name"] for r in runs], refinement=x, errors=e, orders=orders(x, e),
                   seconds=sum(r["wall_loop_s"] for r in runs))
        if test == "inviscid":
            row["energy_change"] = [r["metrics"]["energy_change"] for r in runs]
        rows.append(row)
    return rows


def _time_rows(study: Path, runs_dir: Path | None) -> list[dict]:
    """The time test from the runs' final states: per mesh, |u(dt) - u(T/128)| for dt = T/8,
    T/16, T/32 (the study's dt axis, the smallest dt the reference)."""
    from ufvm.case.loader import load_case_mesh
    from ufvm.io import checkpoint
    from ufvm.study import sweep

    overrides = [f'study.runs="{runs_dir}"'] if runs_dir is not None else []
    cfg = sweep.load_study(study, overrides)
    by_mesh: dict[str, list[dict]] = {}
    for r in sweep.plan(cfg):
        by_mesh.setdefault(r["values"]["param.mesh"], []).append(r)
    rows = []
    for mesh in KINDS:
        runs = sorted(by_mesh.get(mesh, []), key=lambda r: -r["values"]["time.dt"])
        finals = [checkpoint.latest(Path(cfg["runs"]) / r["name"] / "final") for r in runs]
        if len(runs) < 2 or any(f is None for f in finals):
            continue
        m = load_case_mesh(sweep.make_case(cfg, runs[0]))
        u = [checkpoint.read(f)[0]["flow"]["u"] for f in finals]
        ref = u[-1]
        x = [r["values"]["time.dt"] / _t_end(cfg, r) for r in runs[:-1]]
        e = [l2(ui, ref, m.cell_volume) for ui in u[:-1]]
        rows.append(dict(mesh=mesh, test="time", runs=[r["name"] for r in runs], reference=runs[-1]["name"],
                         refinement=x, errors=e, orders=orders(x, e)))
    return rows


def _t_end(cfg, run) -> float:
    from ufvm.study import sweep

    return float(sweep.make_case(cfg, run)["time"]["end"])


def write(rows: list[dict], out: Path, sources: dict, command: str) -> None:
    from ufvm.provenance import git_commit
    from ufvm.study.analysis import provenance_line

    out.mkdir(parents=True, exist_ok=True)
    commit = git_commit(short=False)
    meta = dict(command=command, git_commit=commit, studies=sources, rows=rows)
    (out / "verification.json").write_text(json.dumps(meta, indent=2) + "\n")
    with open(out / "verification.csv", "w") as f:
        f.write("mesh,test,level,refinement,error,order_to_next,energy_change\n")
        for r in rows:
            for i, (x, e) in enumerate(zip(r["refinement"], r["errors"])):
                o = f"{r['orders'][i]:.4f}" if i < len(r["orders"]) else ""
                dE = f"{r['energy_change'][i]:.6g}" if "energy_change" in r else ""
                f.write(f"{r['mesh']},{r['test']},{i},{x:.6g},{e:.6g},{o},{dE}\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    tests = [t for t in ("space", "time", "inviscid") if any(r["test"] == t for r in rows)]
    fig, axes = plt.subplots(1, len(tests), figsize=(4.2 * len(tests), 3.8), squeeze=False)
    for ax, t in zip(axes[0], tests):
        for r in (r for r in rows if r["test"] == t):
            ax.loglog(r["refinement"], r["errors"], "o-", label=r["mesh"])
        xs = np.array(sorted({x for r in rows if r["test"] == t for x in r["refinement"]}))
        e0 = max(r["errors"][-1] for r in rows if r["test"] == t)
        ax.loglog(xs, e0 * (xs / xs[0]) ** 2, "k--", lw=0.8, label="slope 2")
        ax.loglog(xs, e0 * (xs / xs[0]) ** 1, "k:", lw=0.8, label="slope 1")
        ax.set_xlabel("dt / T" if t == "time" else "1 / N")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_ylabel("L2 velocity error")
        ax.set_title(t)
        ax.legend(fontsize=6)
    fig.suptitle(f"Taylor-Green verification ({commit[:7]})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "verification.png", dpi=120)
    plt.close(fig)
    lines = ["# Taylor-Green verification matrix of the flow solver", "",
             provenance_line(command, commit, list(sources.values()))
             + " (set-ups: the study files, cases/taylor_green/).", "",
             "![verification](verification.png)", "",
             "| mesh | test | errors | observed orders | E(T)/E0 - 1 |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['mesh']} | {r['test']} | " + ", ".join(f"{v:.3g}" for v in r["errors"]) + " | "
                     + ", ".join(f"{v:.2f}" for v in r["orders"]) + " | "
                     + (", ".join(f"{v:.3g}" for v in r["energy_change"]) if "energy_change" in r else "") + " |")
    (out / "README.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--space", default="results/taylor_green_space", help="the space study's results folder")
    ap.add_argument("--inviscid", default="results/taylor_green_inviscid", help="the inviscid study's results folder")
    ap.add_argument("--time-runs", default=None, help="the time study's run folders (default: its study.runs)")
    ap.add_argument("--out", default="results/taylor_green")
    a = ap.parse_args(argv)
    from ufvm.study.analysis import read_summary

    rows, sources = [], {}
    for test, folder in (("space", a.space), ("inviscid", a.inviscid)):
        summary = read_summary(folder)
        if summary is not None:
            rows += _rows_from_summary(summary, test)
            sources[test] = str(Path(folder) / "summary.json")
    t_rows = _time_rows(HERE / "study_time.toml", Path(a.time_runs) if a.time_runs else None)
    if t_rows:
        rows += t_rows
        sources["time"] = "cases/taylor_green/study_time.toml runs"
    order = {"space": 0, "time": 1, "inviscid": 2}
    rows.sort(key=lambda r: (KINDS.index(r["mesh"]), order[r["test"]]))
    if not rows:
        raise SystemExit("no study results found: run the studies first (see the docstring)")
    from ufvm.study.analysis import command_line

    write(rows, Path(a.out), sources, command_line("cases/taylor_green/analysis.py", argv))
    for r in rows:
        print(f"{r['mesh']:17s} {r['test']:8s} errors " + " ".join(f"{v:.3g}" for v in r["errors"])
              + "  orders " + " ".join(f"{v:.2f}" for v in r["orders"]))


if __name__ == "__main__":
    main()
