"""Weak scaling of ``ufvm run`` over MPI ranks (issue 19): the same cells per rank on 1 and 2
ranks, up to the largest periodic Taylor-Green box that fits in this machine's memory.

    python benchmarks/weak_scaling.py                 # 2.6e5 cells per rank, then the largest box
    python benchmarks/weak_scaling.py --quick         # 3.3e4 cells per rank, no largest box
    python benchmarks/weak_scaling.py --largest 0     # skip the largest box

Each point is a real ``mpiexec -n P ufvm run CASE`` (the case below, 3-D periodic Taylor-Green on
a hex box, one numba thread per rank), timed by the run itself (summary.json: ``wall_loop_s``,
``steps``, the peak resident memory of every rank).  Weak-scaling efficiency
E = (wall per step on 1 rank with N cells) / (wall per step on 2 ranks with 2N cells).

The set-up is replicated in this version (every rank holds the whole mesh and the Poisson
hierarchy, docs/parallel.md), so a rank's memory grows with the whole mesh, not with its share:
the largest box is sized from the measured bytes per cell of the 2-rank point.

Writes results/parallel/weak_scaling.{json,csv,md} with the command and commit.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "parallel"
MEMORY_BYTES = 24 * 2**30  # this machine (docs: 24 GiB); the largest box keeps 25 % of it free

CASE = """
[case]
name = "weak_{n}"
[mesh]
generator = "box"
params = {{nx = {n}, ny = {n}, nz = {nz}, hi = [6.283185307179586, 6.283185307179586, {lz}], periodic = "xyz"}}
[fluid]
rho = 1.0
mu = 0.05
[initial]
type = "taylor_green"
params = {{U = 1.0, L = 6.283185307179586}}
[time]
dt = {dt}
end = {end}
[solver]
poisson_tol = 1e-8
momentum_tol = 1e-8
poisson_smoother = "gauss_seidel"
[checkpoint]
every_steps = 100000
[output]
vtk = false
"""


def _point(n: int, nz: int, ranks: int, steps: int, work: Path) -> dict:
    import math

    from ufvm.parallel import mpiexec

    h = 2 * math.pi / n
    dt = 0.25 * h
    text = CASE.format(n=n, nz=nz, lz=nz * h, dt=dt, end=steps * dt)
    f = work / f"weak_{n}_{nz}.toml"
    f.write_text(text)
    out = work / f"run_{n}_{nz}_np{ranks}"
    args = ["run", str(f), "--out", str(out), "-q", "--overwrite"]
    if ranks > 1:  # the parallel summary has every rank's peak memory
        cmd = [mpiexec(), "-n", str(ranks), sys.executable, "-m", "ufvm", *args]
    else:  # the serial command, and its peak memory
        cmd = [sys.executable, "-c", "import resource, sys; from ufvm.cli import main; rc = main(sys.argv[1:]); "
               "print('MAXRSS_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)", *args]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "UFVM_QUIET": "1"}
    T = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - T
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: exit {p.returncode}\n{p.stderr[-3000:]}")
    s = json.loads((out / "summary.json").read_text())
    mem = s.get("peak_memory_mb") or [int(ln.split()[1]) / 1024 for ln in p.stdout.splitlines() if ln.startswith("MAXRSS_KB")]
    return {"ranks": ranks, "cells": s["cells"], "cells_per_rank": s["cells"] / ranks, "steps": s["steps"],
            "wall_per_step_s": s["wall_loop_s"] / s["steps"], "wall_total_s": wall,
            "setup_s": wall - s["wall_loop_s"], "poisson_iterations_mean": s["poisson_iterations_mean"],
            "peak_memory_mb": mem, "bytes_per_cell_per_rank": max(mem) * 2**20 / s["cells"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--largest", type=int, default=1, help="1: also the largest box that fits (2 ranks)")
    ap.add_argument("--memory-gib", type=float, default=MEMORY_BYTES / 2**30,
                    help="the memory the largest box is sized for (default this machine's 24 GiB; less when "
                         "other jobs share it)")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args(argv)
    n1 = 32 if a.quick else 64  # 1 rank: n^3 cells; 2 ranks: n^2 x 2n
    rows = []
    with tempfile.TemporaryDirectory(prefix="ufvm_weak_") as td:
        work = Path(td)
        rows.append(_point(n1, n1, 1, a.steps, work))
        print(rows[-1], flush=True)
        rows.append(_point(n1, 2 * n1, 2, a.steps, work))
        print(rows[-1], flush=True)
        if a.largest and not a.quick:
            bpc = rows[-1]["bytes_per_cell_per_rank"]
            mem = a.memory_gib * 2**30
            n_max = int(0.75 * mem / (2 * bpc))  # 2 ranks, each holding the whole mesh
            n = int(round((n_max / 2) ** (1 / 3)))
            rows.append(_point(n, 2 * n, 2, max(3, a.steps // 3), work))
            rows[-1]["sized_for"] = (f"0.75 x {a.memory_gib:g} GiB / (2 ranks x {bpc:.0f} B per cell per rank) = "
                                     f"{n_max:.3g} cells")
            full = int(0.75 * MEMORY_BYTES / (2 * bpc))
            rows[-1]["largest_in_24_GiB"] = full
            print(rows[-1], flush=True)
    eff = rows[0]["wall_per_step_s"] / rows[1]["wall_per_step_s"]
    from ufvm.provenance import git_commit, git_dirty

    res = {"command": "python benchmarks/weak_scaling.py" + (" --quick" if a.quick else "") +
           (f" --memory-gib {a.memory_gib:g}" if a.memory_gib != MEMORY_BYTES / 2**30 else ""),
           "provenance": {"commit": git_commit(), "dirty": git_dirty(("ufvm",))}, "points": rows, "weak_efficiency_1_to_2": eff,
           "note": "one numba thread per rank; the machine has 2 cores (other work on it lowers the 2-rank point)"}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "weak_scaling.json").write_text(json.dumps(res, indent=1, default=str) + "\n")
    keys = ["ranks", "cells", "cells_per_rank", "steps", "wall_per_step_s", "setup_s", "poisson_iterations_mean",
            "bytes_per_cell_per_rank"]
    with open(out / "weak_scaling.csv", "w") as fh:
        fh.write(",".join(keys + ["peak_memory_mb"]) + "\n")
        for r in rows:
            fh.write(",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys)
                     + "," + " ".join(f"{m:.0f}" for m in r["peak_memory_mb"]) + "\n")
    lines = ["# Weak scaling of `ufvm run` over MPI ranks", "",
             f"`{res['command']}` at commit {res['provenance'].get('commit', '?')}"
             f"{' (dirty tree)' if res['provenance'].get('dirty') else ''}; one numba thread per rank.", "",
             "| ranks | cells | cells / rank | wall / step [s] | set-up [s] | Poisson its | peak memory per rank [MB] |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['ranks']} | {r['cells']} | {r['cells_per_rank']:.3g} | {r['wall_per_step_s']:.3f} | "
                     f"{r['setup_s']:.1f} | {r['poisson_iterations_mean']:.1f} | "
                     f"{', '.join(f'{m:.0f}' for m in r['peak_memory_mb'])} |")
    lines += ["", f"Weak-scaling efficiency 1 -> 2 ranks (same cells per rank): {eff:.2f}.", ""]
    for r in rows:
        if "sized_for" in r:
            lines += [f"Largest box: sized for {r['sized_for']}; at 24 GiB the same model gives "
                      f"{r['largest_in_24_GiB']:.3g} cells on 2 ranks (the set-up is replicated: each rank holds the "
                      "whole mesh).", ""]
    (out / "weak_scaling.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
