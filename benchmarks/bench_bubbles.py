"""Bubble-phase throughput (issue #4): bubble sub-steps per second for 8 and 1e4 bubbles,
and the cost of the cell search per bubble move.

Run:  python benchmarks/bench_bubbles.py [--fluid-steps 3] [--n 8 10000] [--step-steps 12]

* analytic  - RK3 in the stationary Gaussian vortex (case 10) entirely in numba
              (``advance_analytic``), the paper's dt_b = 2e-6 s inside dt = 4e-4 s fluid steps;
* mesh      - RK3 with the liquid interpolated from the paper's 64 x 64 x 4 hex mesh
              (``MeshFieldSampler``: walk + second-order interpolation at every stage) and
              the segment tracker after every sub-step (``advance(..., tracker=)``);
* search    - ``CellTracker.move`` for bubbles displaced by 0.3 cell sizes (one sub-step of a
              fast bubble), and ``CellTracker.locate`` from the KD-tree seed;
* step      - the share of a coupled time step (``Simulation.step``, the default Gaussian vortex
              case, 64 x 64 x 4, 8 bubbles) spent on everything bubble-related: the sampler
              levels (``bubble_levels="local"``: rows of the sampled cells on demand,
              ufvm/bubbles/local_fields.py; ``"dense"``: ``interp_fields()`` over every cell, the
              path before), the RK3 sub-steps with interpolation, tracking and search, and the
              coupling.  The two runs step interleaved in one process (dense, local, dense, ...)
              so that the background load hits both alike; numba threads ``--threads``.
Every part steps through the driver loop (ufvm.driver.Driver via ufvm.stepper.run_steps: a
BubbleStepper for the bubble intervals, a Lockstep of the two Simulations for the step share);
the times are the sums of its per-step walls (StepTimer; Lockstep.walls per mode).
Writes results/benchmarks/bubbles.{json,csv}.  Numba compilation is excluded (warm-up).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _commit() -> str:
    from ufvm.provenance import git_commit

    return git_commit(root=ROOT)


def _uptime() -> str:
    try:
        return subprocess.check_output(["uptime"], text=True).strip()
    except Exception:
        return ""


def _cloud(flow, n, d, rng):
    from ufvm.bubbles.cloud import BubbleCloud

    r = flow.rc * np.sqrt(rng.uniform(0.01, 4.0, n))
    th = rng.uniform(0, 2 * np.pi, n)
    x = np.stack([flow.center[0] + r * np.cos(th), flow.center[1] + r * np.sin(th),
                  rng.uniform(0.05, 0.35, n) * flow.rc], axis=1)
    return BubbleCloud.create(x, flow.velocity(x), d=d, rho=1.2)


def _step_case(coupling: str, n_bub: int, dt_b):
    """The default Gaussian vortex case (cases/gaussian_vortex/case.toml) with ``n_bub``
    bubbles (500-1300 um) released around r = r_c."""
    import tomllib

    from ufvm.case.loader import validate_dict

    raw = tomllib.loads((ROOT / "cases" / "gaussian_vortex" / "case.toml").read_text())
    rc = 0.01145
    th = np.linspace(0.0, 2 * np.pi, n_bub, endpoint=False)
    raw["bubbles"]["inject"] = [{"position": [rc * np.cos(a), rc * np.sin(a), 0.00229],
                                 "diameter": 500e-6 + 800e-6 * k / max(1, n_bub - 1)} for k, a in enumerate(th)]
    raw["bubbles"].update({"coupling": coupling, "kernel_width": 1.0})
    if dt_b is not None:
        raw["bubbles"].update({"adaptive": False, "dt": dt_b})
    raw["output"] = {"vtk": False}
    return validate_dict(raw, name="cases/gaussian_vortex/case.toml (bench_bubbles)")


def step_share(coupling="one-way", n_bub=8, dt_b=None, steps=8, warm=2) -> list[dict]:
    """Interleaved dense/local coupled steps; per mode the mean step wall and the part of it
    the loop books as bubble work (timings "bubbles" + "coupling")."""
    from ufvm.bubbles.local_fields import LocalLevel
    from ufvm.loop import Simulation
    from ufvm.stepper import Lockstep, run_steps

    case = _step_case(coupling, n_bub, dt_b)
    sims = {m: Simulation(case, bubble_levels=m) for m in ("dense", "local")}
    acc = {m: {"wall": [], "bub": [], "flow": [], "lev": []} for m in sims}
    lev = {m: 0.0 for m in sims}

    def timed(f, m):
        def g(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                lev[m] += time.perf_counter() - t
        return g

    # the part of the bubble time spent on the levels: making them (dense: interp_fields and
    # packing) and filling rows (local: LocalLevel.ensure, called from the sampler; only the
    # local run has LocalLevels)
    for m, sim in sims.items():
        sim._new_level = timed(sim._new_level, m)
    ensure = LocalLevel.ensure
    LocalLevel.ensure = timed(ensure, "local")

    class Share:
        """Driver-loop plugin: each mode's step wall (Lockstep.walls) and the part the loop books
        as bubble work, flow and levels."""

        def before_step(self, drv):
            self.b0 = {m: sim.stats["timings"]["bubbles"] + sim.stats["timings"]["coupling"] for m, sim in sims.items()}
            self.f0 = {m: sim.stats["timings"]["flow_total"] for m, sim in sims.items()}
            lev.update({m: 0.0 for m in sims})

        def after_step(self, drv):
            for (m, sim), wall in zip(sims.items(), drv.sim.walls):
                tm = sim.stats["timings"]
                acc[m]["wall"].append(wall)
                acc[m]["bub"].append(tm["bubbles"] + tm["coupling"] - self.b0[m])
                acc[m]["flow"].append(tm["flow_total"] - self.f0[m])
                acc[m]["lev"].append(lev[m])

    # the two modes stepped in turn (dense, local, dense, ...) by the driver loop
    lock = Lockstep(sims.values())
    try:
        if warm:
            run_steps(lock, warm, case["time"]["dt"])
        run_steps(lock, steps, case["time"]["dt"], [Share()])
    finally:
        LocalLevel.ensure = ensure
    same = bool(np.array_equal(sims["dense"].cloud.x, sims["local"].cloud.x))
    rows = []
    for m, a in acc.items():
        w, b, f, lv_s = (float(np.sum(a[q])) for q in ("wall", "bub", "flow", "lev"))
        lv = sims[m].sampler.levels["a"][1]
        rows.append({"bench": "step_share", "levels": m, "coupling": coupling, "bubbles": int(sims[m].cloud.n),
                     "dt_b": "adaptive" if dt_b is None else dt_b, "steps": steps, "step_s": w / steps,
                     "flow_s": f / steps, "bubble_s": b / steps, "bubble_share": b / w,
                     "levels_s": lv_s / steps, "levels_share": lv_s / w,
                     "bubble_share_min_step": float(np.min(np.array(a["bub"]) / np.array(a["wall"]))),
                     "cells_sampled_per_level": int(getattr(lv, "n_computed", sims[m].mesh.n_cells)),
                     "cells": int(sims[m].mesh.n_cells), "trajectories_bitwise_equal": same,
                     "load_average_1min": os.getloadavg()[0]})
    return rows


class LevelTimes:
    """Driver-loop plugin: before each step the sampler's two levels get the interval's times
    (the fields stay: the timing needs the interpolation, not a changing flow)."""

    def __init__(self, sampler):
        self.sampler = sampler

    def before_step(self, drv):
        lv = self.sampler.levels
        t = drv.sim.t
        lv["a"] = (t,) + lv["a"][1:]
        lv["b"] = (t + drv.dt,) + lv["b"][1:]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[8, 10000], help="bubble counts")
    ap.add_argument("--fluid-steps", type=int, default=3, help="fluid steps (4e-4 s) timed per run")
    ap.add_argument("--step-steps", type=int, default=12, help="coupled steps timed per mode (0: skip)")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (the step-share part)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    args = ap.parse_args(argv)
    uptime0 = _uptime()

    import numba

    from ufvm import constants as C
    from ufvm.analytic.flows import GaussianVortex
    from ufvm.bubbles.interp import FIELD_NAMES, MeshFieldSampler
    from ufvm.mesh.generate import box
    from ufvm.stepper import BubbleStepper, run_steps

    rng = np.random.default_rng(0)
    d, gamma0, _ = C.TABLE_I[10]
    flow = GaussianVortex(gamma0=gamma0)
    L = 3.5 * flow.rc
    nx, ny, nz = C.GAUSS_NGRID
    mesh = box(nx, ny, nz, lo=(-L, -L, 0.0), hi=(L, L, 0.4 * flow.rc), periodic="z", kind="hex")
    fl = flow.fields(mesh.cell_centroid)
    sampler = MeshFieldSampler(mesh)
    grads = {k: np.zeros((mesh.n_cells, 3, 3)) for k in FIELD_NAMES}  # values only matter for timing
    sampler.set_level("a", 0.0, dict(zip(FIELD_NAMES, fl)), grads)
    sampler.set_level("b", C.GAUSS_DT, dict(zip(FIELD_NAMES, fl)), grads)
    tracker = sampler.tracker
    dt, dtb = C.GAUSS_DT, C.GAUSS_DT_B
    rows = []

    # warm-up (compile): one 1e-5 s interval each
    w = _cloud(flow, 4, d, rng)
    run_steps(BubbleStepper(w, flow, dt_b=dtb), 1, 1e-5)
    tracker.seed(w)
    run_steps(BubbleStepper(w, sampler, dt_b=dtb, tracker=tracker), 1, 1e-5)

    for n in args.n:
        c = _cloud(flow, n, d, rng)
        el = run_steps(BubbleStepper(c, flow, dt_b=dtb), args.fluid_steps, dt).wall_s  # the driver loop
        sub = args.fluid_steps * round(dt / dtb)
        rows.append({"bench": "analytic_rk3", "bubbles": n, "substeps": sub, "seconds": el,
                     "bubble_substeps_per_s": n * sub / el, "substeps_per_s": sub / el})

        c = _cloud(flow, n, d, rng)
        tracker.seed(c)
        steps = max(1, args.fluid_steps if n <= 1000 else 1)
        el = run_steps(BubbleStepper(c, sampler, dt_b=dtb, tracker=tracker), steps, dt, [LevelTimes(sampler)]).wall_s
        sub = steps * round(dt / dtb)
        rows.append({"bench": "mesh_rk3_64x64x4", "bubbles": n, "substeps": sub, "seconds": el,
                     "bubble_substeps_per_s": n * sub / el, "substeps_per_s": sub / el,
                     "active_after": int((c.status == 0).sum())})

    # cell search per move
    h = np.cbrt(mesh.cell_volume.mean())
    for n in args.n:
        c = _cloud(flow, n, d, rng)
        tracker.seed(c)
        reps = 50 if n <= 1000 else 10
        idx = np.arange(n)
        t_move = 0.0
        for _ in range(reps):
            step = rng.normal(size=(n, 3)) * 0.3 * h / np.sqrt(3)
            xn = c.x + step
            t = time.perf_counter()
            c.x, c.u, alive = tracker.move(c, idx, c.x, xn, c.u)
            t_move += time.perf_counter() - t
        t = time.perf_counter()
        for _ in range(reps):
            tracker.locate(c.x, c.cell)
        t_loc = time.perf_counter() - t
        t = time.perf_counter()
        tracker.locate(c.x)
        t_seed = time.perf_counter() - t
        rows.append({"bench": "search", "bubbles": n, "move_us_per_bubble": t_move / reps / n * 1e6,
                     "locate_from_cell_us_per_bubble": t_loc / reps / n * 1e6,
                     "locate_from_kdtree_us_per_bubble": t_seed / n * 1e6})

    if args.step_steps:
        nt = numba.get_num_threads()
        numba.set_num_threads(max(1, min(args.threads, numba.config.NUMBA_NUM_THREADS)))
        try:
            for coupling, sub_dt in (("one-way", None), ("one-way", C.GAUSS_DT_B), ("volumetric", None)):
                rows += step_share(coupling, 8, sub_dt, steps=args.step_steps)
        finally:
            numba.set_num_threads(nt)

    meta = {"commit": _commit(),
            "command": " ".join(["python benchmarks/bench_bubbles.py", *(argv or __import__("sys").argv[1:])]),
            "uptime_start": uptime0, "uptime_end": _uptime(), "step_share_numba_threads": args.threads, "machine": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
            "load_average_1min": os.getloadavg()[0], "mesh": mesh.summary(), "dt": dt, "dt_b": dtb}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bubbles.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k != "bench", k != "bubbles", k))
    with (args.out / "bubbles.csv").open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=keys)
        wr.writeheader()
        wr.writerows(rows)
    for r in rows:
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()))
    print(f"wrote {args.out / 'bubbles.json'}")
    return {"meta": meta, "rows": rows}


if __name__ == "__main__":
    main()
