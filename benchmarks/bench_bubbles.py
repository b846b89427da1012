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
* coupling   - (``--coupling N [N ...]``) the two-way and volumetric coupling per bubble-step in
              the coupled loop of the step case with N bubbles (volumetric: diameters x 0.1, so
              that Theta_l stays above its bound), and its parts on the loop's last state, each
              timed ``--coupling-reps`` times (best, median; wall and CPU of this thread): the
              mode's ``evaluate`` as the loop calls it, the mid positions, the kernel's
              preparation (``weights()``: wrap, home cells, widths, checks), the home-cell
              search, the deposit (fused pass: ball query / A.9 weights and A.10 mass /
              normalisation, m1 and images merged / scatter into the cells; or, with the CSR
              code before it, ball query count and fill / weights / mass / normalisation / m1 /
              CSR assembly / CSR scatter), Theta_l and f as the mode makes them, and the cell
              list's build (once per mesh).  Runs whichever ufvm is imported (PYTHONPATH=<a
              checkout> for another commit; the meta names it).  Writes bubbles_coupling.json.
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


def _step_case(coupling: str, n_bub: int, dt_b, d_scale: float = 1.0):
    """The default Gaussian vortex case (cases/gaussian_vortex/case.toml) with ``n_bub``
    bubbles (500-1300 um, times ``d_scale``) released around r = r_c."""
    import tomllib

    from ufvm.case.loader import validate_dict

    raw = tomllib.loads((ROOT / "cases" / "gaussian_vortex" / "case.toml").read_text())
    rc = 0.01145
    th = np.linspace(0.0, 2 * np.pi, n_bub, endpoint=False)
    raw["bubbles"]["inject"] = [{"position": [rc * np.cos(a), rc * np.sin(a), 0.00229],
                                 "diameter": d_scale * (500e-6 + 800e-6 * k / max(1, n_bub - 1))}
                                for k, a in enumerate(th)]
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


def _timed(f, reps):
    """(best, median) wall and CPU (this thread) seconds of ``reps`` calls of f, and its result."""
    wall, cpu = [], []
    for _ in range(reps):
        t, c = time.perf_counter(), time.thread_time()
        r = f()
        cpu.append(time.thread_time() - c)
        wall.append(time.perf_counter() - t)
    return (min(wall), float(np.median(wall)), min(cpu), float(np.median(cpu))), r


def _coupling_part_fns(mode, cloud, start):
    """name -> callable for every timed part of one coupling evaluation (the implementation
    imported: the fused pass, or the CSR code before it)."""
    import math

    from ufvm.coupling import kernel as K

    kern = mode.kernel
    fused = hasattr(kern, "_deposit")
    frows = np.flatnonzero(mode._force_rows(cloud))
    trows = np.flatnonzero(mode.occupies(cloud))
    xf = mode.mid_positions(cloud, start)
    R3 = np.ascontiguousarray(cloud.reaction()[frows])
    fns = {"evaluate": lambda: mode.evaluate(cloud, start=start),
           "mid_positions": lambda: mode.mid_positions(cloud, start)}
    sets = [("force", frows, xf, None, R3)]
    if mode.volumetric:
        sets.append(("theta", trows, cloud.x, cloud.cell, np.ascontiguousarray(cloud.volume[trows])))
    for tag, rows, xx, cells, q in sets:
        args = dict(d=cloud.d[rows], cells=None if cells is None else cells[rows], ids=cloud.id[rows], rows=rows)
        xr = np.ascontiguousarray(xx[rows])
        W = kern.weights(xr, **args)
        fns[f"{tag}: weights()"] = lambda xr=xr, args=args: kern.weights(xr, **args)
        fns[f"{tag}: home cells"] = lambda W=W, c=args["cells"]: kern.home_cells(W.x, c)
        q2 = np.ascontiguousarray(q[:, None] if q.ndim == 1 else q)
        if fused:
            for up, name in ((1, "ball query"), (2, "A.9 weights + A.10 mass"), (3, "normalise, m1, images merged"),
                             (4, "scatter into cells")):
                fns[f"{tag}: fused to {name}"] = (lambda W=W, q2=q2, up=up:
                                                  kern._deposit(W.x, W.sigma, W.home, q2, up))
        else:
            R = np.ascontiguousarray(kern.cutoff * W.sigma)
            shifts = kern._shifts(float(R.max()))
            lo, hi = kern.bbox
            glo, gsize, nbin = kern._grid
            bptr, bcells = kern._bins
            e0 = np.zeros(0, np.int64)
            nb_ = W.n_bubbles
            tot = K._ball_query(W.x, R, shifts, lo, hi, kern.centroid, glo, gsize, nbin, bptr, bcells, False, e0, e0, e0)
            qb, qc, qs = (np.empty(tot, np.int64) for _ in range(3))
            K._ball_query(W.x, R, shifts, lo, hi, kern.centroid, glo, gsize, nbin, bptr, bcells, True, qb, qc, qs)
            g, r = np.empty(tot), np.empty((tot, 3))
            gcut = math.exp(-0.5 * kern.cutoff**2) if kern.taper == "shift" else 0.0
            K._raw_weights(qb, qc, qs, W.x, shifts, W.sigma, kern.centroid, kern.volume, gcut, g, r)
            mass = np.bincount(qb, weights=g, minlength=nb_)

            def normalise(g=g, mass=mass, qb=qb, qc=qc, r=r):
                wn = g / np.where(mass > 0, mass, 1.0)[qb]
                keep = wn > 0.0
                return qb[keep], qc[keep], wn[keep], r[keep]

            qb2, qc2, wn2, r2 = normalise()
            fns[f"{tag}: CSR ball query count"] = lambda: K._ball_query(W.x, R, shifts, lo, hi, kern.centroid, glo, gsize,
                                                                        nbin, bptr, bcells, False, e0, e0, e0)
            fns[f"{tag}: CSR ball query fill"] = lambda: K._ball_query(W.x, R, shifts, lo, hi, kern.centroid, glo, gsize,
                                                                       nbin, bptr, bcells, True, qb, qc, qs)
            fns[f"{tag}: CSR A.9 weights"] = lambda: K._raw_weights(qb, qc, qs, W.x, shifts, W.sigma, kern.centroid,
                                                                    kern.volume, gcut, g, r)
            fns[f"{tag}: CSR A.10 mass"] = lambda: np.bincount(qb, weights=g, minlength=nb_)
            fns[f"{tag}: CSR normalise"] = normalise
            fns[f"{tag}: CSR m1"] = lambda: np.stack([np.bincount(qb2, weights=wn2 * r2[:, k], minlength=nb_)
                                                      for k in range(3)], axis=1)
            fns[f"{tag}: CSR assembly"] = lambda: K._assemble(qb2, qc2, wn2, nb_, kern.mesh.n_cells)
            fns[f"{tag}: CSR scatter"] = lambda W=W, q2=q2: W.scatter(q2)
        fns[f"{tag}: weights() + scatter"] = (lambda xr=xr, args=args, q2=q2:
                                                               kern.weights(xr, **args).scatter(q2))
    if mode.volumetric:
        Wt = kern.weights(cloud.x[trows], d=cloud.d[trows], cells=cloud.cell[trows], ids=cloud.id[trows], rows=trows)
        fns["Theta_l: weights() + theta_from"] = lambda: mode.theta_from(kern.weights(
            Wt.x, d=cloud.d[trows], cells=Wt.home, ids=cloud.id[trows], rows=trows), cloud)
    Wf = kern.weights(xf[frows], d=cloud.d[frows], ids=cloud.id[frows], rows=frows)
    fns["f: weights() + force_from"] = lambda: mode.force_from(kern.weights(
        Wf.x, d=cloud.d[frows], cells=Wf.home, ids=cloud.id[frows], rows=frows), cloud)
    fns["cell list build (GaussianKernel(mesh), once per mesh)"] = lambda: type(kern)(
        kern.mesh, width=kern.width, unit=kern.unit, cutoff=kern.cutoff, min_ratio=kern.min_ratio, taper=kern.taper,
        cell_size=kern.cell_size)
    return fns


def coupling_cost(n_bub: int, coupling: str, steps: int = 4, reps: int = 7, warm: int = 2) -> list[dict]:
    """The coupling per bubble-step in the coupled loop (the step case, 1 thread: what the
    loop books as "coupling" and as "bubbles"), then every part of one evaluation on the
    loop's last state (``_coupling_part_fns``), in us per bubble."""
    import numba

    import ufvm
    from ufvm.loop import Simulation
    from ufvm.stepper import run_steps

    case = _step_case(coupling, n_bub, None, d_scale=0.1 if coupling == "volumetric" else 1.0)
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    rows = []
    try:
        sim = Simulation(case, bubble_levels="local")
        dt = case["time"]["dt"]
        run_steps(sim, warm, dt)
        tm = sim.stats["timings"]
        b0, c0 = tm["bubbles"], tm["coupling"]
        cpu0 = time.process_time()
        w = run_steps(sim, steps, dt).wall_s
        cpu = time.process_time() - cpu0
        nb_ = int(sim.cloud.n)
        per = 1e6 / (steps * nb_)
        common = {"bench": "coupling", "coupling": coupling, "bubbles": nb_, "ufvm": str(Path(ufvm.__file__).parents[1]),
                  "fused": hasattr(sim.coupling.kernel, "_deposit")}
        rows.append({**common, "part": "loop", "steps": steps, "step_s": w / steps, "process_cpu_s": cpu / steps,
                     "coupling_us_per_bubble_step": per * (tm["coupling"] - c0),
                     "bubbles_us_per_bubble_step": per * (tm["bubbles"] - b0),
                     "load_average_1min": os.getloadavg()[0]})
        cloud = sim.cloud
        start = (cloud.id.copy(), cloud.x - cloud.u * dt)  # the interval's start, for the mid positions
        for name, f in _coupling_part_fns(sim.coupling, cloud, start).items():
            f()  # compiled and warm
            (wb, wm, cb, cm), _ = _timed(f, reps)
            rows.append({**common, "part": name, "reps": reps, "wall_best_us_per_bubble": 1e6 * wb / nb_,
                         "wall_median_us_per_bubble": 1e6 * wm / nb_, "cpu_best_us_per_bubble": 1e6 * cb / nb_,
                         "cpu_median_us_per_bubble": 1e6 * cm / nb_, "load_average_1min": os.getloadavg()[0]})
    finally:
        numba.set_num_threads(old)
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
    ap.add_argument("--coupling", type=int, nargs="*", default=None,
                    help="bubble counts for the two-way/volumetric coupling parts; alone: only those")
    ap.add_argument("--coupling-reps", type=int, default=7, help="repetitions of every coupling part")
    ap.add_argument("--coupling-modes", nargs="+", default=["two-way", "volumetric"])
    ap.add_argument("--label", default="", help="recorded in the coupling meta (e.g. which checkout)")
    ap.add_argument("--coupling-summary", type=Path, nargs="+", default=None, metavar="JSON",
                    help="print the A/B table of bubbles_coupling.json files (label 'before ...' / 'after ...')")
    args = ap.parse_args(argv)
    uptime0 = _uptime()
    if args.coupling_summary:
        print(coupling_summary(args.coupling_summary))
        return {}
    if args.coupling:
        return coupling_main(args, argv, uptime0)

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


def coupling_summary(paths) -> str:
    """Markdown A/B table of interleaved --coupling runs: per (mode, bubbles, part) the best of
    the runs' best and the median of the runs' medians, wall and CPU, for the runs labelled
    "before ..." and "after ..."; the loop rows likewise (best and median over the runs)."""
    runs = [json.loads(Path(p).read_text()) for p in paths]
    acc = {}
    for run in runs:
        side = run["meta"]["label"].split()[0]
        for r in run["rows"]:
            key = (r["coupling"], r["bubbles"], r["part"])
            acc.setdefault(key, {}).setdefault(side, []).append(r)
    lines = ["| coupling | bubbles | part | before wall best / median | after wall best / median | "
             "before CPU best / median | after CPU best / median | before/after (wall best) |",
             "|---|---|---|---|---|---|---|---|"]
    loop = ["| coupling | bubbles | before: coupling us/bubble-step best / median | after | before: bubbles "
            "us/bubble-step best / median | after | loads (1-min) before / after |", "|---|---|---|---|---|---|---|"]

    def bm(rows, k, km=None):
        return min(r[k] for r in rows), float(np.median([r[km or k] for r in rows]))

    for (mode, n, part), sides in acc.items():
        b, a = sides.get("before", []), sides.get("after", [])
        if part == "loop":
            f = [bm(x, "coupling_us_per_bubble_step") if x else (np.nan, np.nan) for x in (b, a)]
            g = [bm(x, "bubbles_us_per_bubble_step") if x else (np.nan, np.nan) for x in (b, a)]
            ld = [", ".join(f"{r['load_average_1min']:.1f}" for r in x) for x in (b, a)]
            loop.append(f"| {mode} | {n} | {f[0][0]:.2f} / {f[0][1]:.2f} | {f[1][0]:.2f} / {f[1][1]:.2f} | "
                        f"{g[0][0]:.2f} / {g[0][1]:.2f} | {g[1][0]:.2f} / {g[1][1]:.2f} | {ld[0]} / {ld[1]} |")
            continue
        cells = []
        for x in (b, a):
            cells.append(bm(x, "wall_best_us_per_bubble", "wall_median_us_per_bubble") if x else None)
        cpus = [bm(x, "cpu_best_us_per_bubble", "cpu_median_us_per_bubble") if x else None for x in (b, a)]
        fmt = [f"{c[0]:.3f} / {c[1]:.3f}" if c else "" for c in cells + cpus]
        ratio = f"{cells[0][0] / cells[1][0]:.2f}x" if cells[0] and cells[1] else ""
        lines.append(f"| {mode} | {n} | {part} | {fmt[0]} | {fmt[1]} | {fmt[2]} | {fmt[3]} | {ratio} |")
    return "\n".join(loop + [""] + lines)


def coupling_main(args, argv, uptime0) -> dict:
    """--coupling: the coupling parts only, into bubbles_coupling.json."""
    import numba

    import ufvm

    rows = []
    for n in args.coupling:
        for mode in args.coupling_modes:
            rows += coupling_cost(n, mode, reps=args.coupling_reps)
    meta = {"commit": _commit(), "ufvm": str(Path(ufvm.__file__).parents[1]), "label": args.label,
            "command": " ".join(["python benchmarks/bench_bubbles.py", *(argv if argv is not None else __import__("sys").argv[1:])]),
            "uptime_start": uptime0, "uptime_end": _uptime(), "machine": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "numba_threads": 1, "load_average_1min": os.getloadavg()[0]}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bubbles_coupling.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    for r in rows:
        v = r.get("wall_best_us_per_bubble")
        if v is None:
            print(f"{r['coupling']:10s} n={r['bubbles']:6d} loop: coupling {r['coupling_us_per_bubble_step']:.2f}, "
                  f"bubbles {r['bubbles_us_per_bubble_step']:.2f} us per bubble-step, step {r['step_s']:.3f} s, "
                  f"load {r['load_average_1min']:.2f}")
        else:
            print(f"{r['coupling']:10s} n={r['bubbles']:6d} {r['part']:55s} wall {v:8.3f} / {r['wall_median_us_per_bubble']:8.3f}"
                  f"  cpu {r['cpu_best_us_per_bubble']:8.3f} / {r['cpu_median_us_per_bubble']:8.3f} us per bubble")
    print(f"wrote {args.out / 'bubbles_coupling.json'}")
    return {"meta": meta, "rows": rows}


if __name__ == "__main__":
    main()
