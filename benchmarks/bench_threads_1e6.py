"""2-thread speed-up of the flow step on the 1e6-cell periodic hex box (issue 18), with the
numba triad bandwidth on 1 and 2 threads, bitwise comparison of the results, and the bubble
cost per bubble-step at 1e4 bubbles (benchmarks/bench_issue18.bubble_cost).

    python benchmarks/bench_threads_1e6.py [--n 100] [--steps 4] [--out results/benchmarks]

Interleaved 1, 2, 1, 2 threads on one mesh (ufvm.mesh.generate.box), TG initial field, CFL
0.25, one warm-up step per run, the steps taken by the driver loop (ufvm.stepper.run_steps on a
FlowStepper; the parts from StepInfo.timings, the CPU time summed over the steps); writes
threads_1e6.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if not __package__:  # run as a file (python benchmarks/X.py): the checkout's root importable, for the benchmarks package
    sys.path.insert(0, str(ROOT))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    ap.add_argument("--bubbles", type=int, default=10000)
    a = ap.parse_args(argv)
    import numba

    from benchmarks.run_all import triad_bandwidth
    from ufvm.flow import FlowSolver
    from ufvm.mesh.generate import box
    from ufvm.provenance import git_commit
    from ufvm.stepper import FlowStepper, run_steps

    L = 2 * np.pi
    load0 = os.getloadavg()
    m = box(a.n, a.n, a.n, (0, 0, 0), (L, L, L), periodic="xyz", kind="hex")
    dt = 0.25 * L / a.n
    rows, res = [], {}
    for rep in range(2):
        for th in (1, 2):
            numba.set_num_threads(min(th, numba.config.NUMBA_NUM_THREADS))
            s = FlowSolver(m, 1.0, 0.01, {})
            s.set_initial("taylor_green", nu=0.01)
            sim = FlowStepper(s)
            run_steps(sim, 1, dt)  # warm-up
            timer = run_steps(sim, a.steps, dt)  # the driver loop
            acc = timer.timings()
            cpu = timer.cpu_s
            info = timer.infos[-1]
            res.setdefault(th, []).append((s.u.copy(), s.p.copy(), s.uN.copy()))
            rows.append({"threads": th, "rep": rep, **{f"{k}_us_cs": 1e6 * v / (a.steps * m.n_cells) for k, v in acc.items()},
                         "cpu_us_cs": 1e6 * cpu / (a.steps * m.n_cells), "poisson_share": acc["poisson"] / acc["total"],
                         "poisson_its": info.poisson_iterations, "load": os.getloadavg()[0]})
            print(rows[-1], flush=True)
            del s
    numba.set_num_threads(1)
    bw = {th: max(triad_bandwidth(th) for _ in range(2)) / 1e9 for th in (1, 2)}
    best = {th: min(r["total_us_cs"] for r in rows if r["threads"] == th) for th in (1, 2)}
    part = {k: min(r[f"{k}_us_cs"] for r in rows if r["threads"] == 1) / min(r[f"{k}_us_cs"] for r in rows if r["threads"] == 2)
            for k in ("momentum", "poisson", "gradients")}
    same = all(np.array_equal(x, y) for x, y in zip(res[1][0], res[2][0]))
    bub = []
    if a.bubbles:
        from benchmarks import bench_issue18 as B

        bub = B.bubble_cost(a.bubbles)
    out = {"command": "python benchmarks/bench_threads_1e6.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "commit": git_commit(root=ROOT), "cells": m.n_cells, "steps": a.steps, "load_start": load0, "load_end": os.getloadavg(),
           "rows": rows, "speedup_2threads": best[1] / best[2], "parts_speedup": part, "bitwise_1_vs_2_threads": same,
           "triad_GBs": bw, "triad_ratio": bw[2] / bw[1], "bubbles": bub}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "threads_1e6.json").write_text(json.dumps(out, indent=2, default=str))
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1, default=str))


if __name__ == "__main__":
    main()
