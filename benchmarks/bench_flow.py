"""Flow-solver cost per cell and step, split into momentum (A.1 assembly + BiCGSTAB),
Poisson (A.5, CG + AMG V-cycle, iterations per step) and gradients (LSQ / A.6).

Case: Taylor-Green vortex (2D field, U = 1, nu = 0.01) in a periodic cube [0, 2 pi]^3 of
hexahedra (and prisms), n^3 cells for n^3 ~ 1e4, 1e5 (and 1e6 with --max-cells 1e6), at
CFL ~0.5; a warm-up step (numba compile/cache load) is not timed.  The steps are taken by the
driver loop (ufvm.driver.Driver through ufvm.stepper.run_steps on a FlowStepper); the parts
are the solver's own per-step timings (StepInfo.timings), as before.
Run:   python benchmarks/bench_flow.py [--max-cells 1e5] [--steps 5] [--threads 1]
Writes results/benchmarks/bench_flow.{json,csv}.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-cells", type=float, default=1e5)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--kinds", default="hex,prism")
    ap.add_argument("--out", default=str(ROOT / "results" / "benchmarks"))
    a = ap.parse_args(argv)
    import numba
    import numpy as np

    numba.set_num_threads(min(a.threads, numba.config.NUMBA_NUM_THREADS))
    from ufvm.flow import FlowSolver
    from ufvm.mesh.generate import box
    from ufvm.stepper import FlowStepper, run_steps

    L = 2 * np.pi
    rows = []
    for kind in a.kinds.split(","):
        for target in (1e4, 1e5, 1e6):
            if target > a.max_cells:
                continue
            per = 2 if kind == "prism" else 1
            n = int(round((target / per) ** (1 / 3)))
            t0 = time.perf_counter()
            m = box(n, n, n, (0, 0, 0), (L, L, L), periodic="xyz", kind=kind)
            t_mesh = time.perf_counter() - t0
            t0 = time.perf_counter()
            s = FlowSolver(m, 1.0, 0.01, {})
            s.set_initial("taylor_green", nu=0.01)
            t_setup = time.perf_counter() - t0
            dt = 0.5 * (L / n) / 1.0
            sim = FlowStepper(s)
            run_steps(sim, 1, dt)  # warm-up
            timer = run_steps(sim, a.steps, dt)  # the driver loop; the solver's own timings per step
            acc = timer.timings()
            its = [i.poisson_iterations for i in timer.infos]
            mits = [sum(i.momentum_iterations) for i in timer.infos]
            info = timer.infos[-1]
            nc = m.n_cells
            row = dict(kind=kind, cells=nc, steps=a.steps, mesh_s=t_mesh, setup_s=t_setup,
                       us_per_cell_step=1e6 * acc["total"] / (nc * a.steps),
                       momentum_us=1e6 * acc["momentum"] / (nc * a.steps), poisson_us=1e6 * acc["poisson"] / (nc * a.steps),
                       gradients_us=1e6 * acc["gradients"] / (nc * a.steps),
                       poisson_iterations_per_step=float(np.mean(its)), momentum_iterations_per_step=float(np.mean(mits)),
                       cfl=info.cfl, continuity_residual=info.continuity_residual)
            rows.append(row)
            print(f"{kind:6s} {nc:8d} cells: {row['us_per_cell_step']:.2f} us/cell-step (momentum {row['momentum_us']:.2f}, "
                  f"poisson {row['poisson_us']:.2f} [{row['poisson_iterations_per_step']:.1f} its], gradients {row['gradients_us']:.2f}); "
                  f"setup {t_setup:.1f} s", flush=True)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from ufvm.provenance import git_commit

    commit = git_commit(short=False, root=ROOT)
    load = open("/proc/loadavg").read().split()[:3] if pathlib.Path("/proc/loadavg").exists() else None
    meta = dict(command="python benchmarks/bench_flow.py " + " ".join(argv if argv is not None else __import__("sys").argv[1:]),
                git_commit=commit, machine=platform.node(), cpu_count=__import__("os").cpu_count(), load_average=load,
                numba_threads=numba.get_num_threads(), rows=rows,
                note="'other' time (total minus the three parts) is Python glue: face densities, BC evaluation, residuals")
    (out / "bench_flow.json").write_text(json.dumps(meta, indent=2))
    keys = list(rows[0]) if rows else []
    with open(out / "bench_flow.csv", "w") as f:
        f.write(",".join(keys) + "\n")
        for r in rows:
            f.write(",".join(str(r[k]) for k in keys) + "\n")
    return meta


if __name__ == "__main__":
    main()
