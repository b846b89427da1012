"""ufvm benchmark suite (issue #7, and the icoFoam side-by-side of issue #3).

    python benchmarks/run_all.py [--quick] [--only tg,scaling,...] [--threads 1] [--out DIR]
    ufvm bench -- [--quick ...]               (the same script; "--" needed before options)

Writes ``results/benchmarks/``: one CSV per section, PNG charts and REPORT.md (machine, commit,
load average, every comparison as a ratio measured in the same run, interleaved A, B, A, B).
Sections (``--only``):

  tg         Taylor-Green error vs wall time (Pareto) over hex / prism / tet, N and dt, with
             icoFoam on the same gmsh meshes and dt; cheapest setting per error level
  scaling    cost per cell-step vs cell count, split momentum / Poisson / gradients / bubbles;
             Poisson iterations and convergence factor per V-cycle
  poisson    SA-AMG-CG, RS-AMG-CG and Jacobi-CG on the same A.5 matrices, setup and solve
  roofline   bytes moved per cell-step (array model) vs the measured triad bandwidth
  stability  largest stable fluid CFL (failures classified), bubble sub-step vs response time
             (fixed RK3, adaptive), volumetric-coupling failure map (KernelWidthError,
             VolumeFractionError)
  threads    1 vs 2 numba threads: speed-up and bitwise equality
  scene      Gaussian-vortex settling: analytic flow (direct) vs 2D and 3D one-way meshes
  pareto_rankine   Rankine vortex L2 error vs wall time over mesh levels and CFL, with icoFoam
                   (benchmarks/pareto_rankine.py, also runnable alone)
  best       issue 18: ufvm (1 and 2 threads) vs icoFoam GAMG and PCG per setting (2D TG hex /
             prism / tet, 3D hex boxes 1e4-1e6), wall and CPU ratios, Poisson share, bandwidth
             floor, peak memory per cell at 1e6, cold start, bubbles per bubble-step
             (benchmarks/bench_issue18.py)
  pareto_settling  Gaussian-vortex settling-location error vs wall time: analytic flow over
                   integrator / dt_b / T, one-way NS on 2D meshes with fixed or adaptive dt_b
                   (benchmarks/pareto_settling.py, also runnable alone)
With ``--only`` naming a subset, REPORT.md keeps the sections (and goals) of the sections not
run from the existing REPORT.md, and meta.json keeps their entries; the header says which
sections were re-run when.
Numba compilation is excluded everywhere (a warm-up run first).  Every section is guarded: a
failure is written into REPORT.md and the other sections still run.  Every time loop is the
driver loop (ufvm.driver.Driver): ``flow_steps`` steps a bare FlowSolver (ufvm.stepper
FlowStepper), ``bubble_run`` a bubble interval (BubbleStepper); a StepTimer plugin keeps the
per-step walls and the solver's StepInfos (the per-part timings as before).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if not __package__:  # run as a file (python benchmarks/X.py): the checkout's root importable, for the benchmarks package
    sys.path.insert(0, str(ROOT))

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # docs/decisions.md "BLAS threads"
    os.environ.setdefault(_v, "1")
import ufvm  # noqa: E402,F401  (before numpy: pins BLAS to one thread)
import numpy as np  # noqa: E402

SECTIONS = ("tg", "scaling", "poisson", "roofline", "stability", "threads", "scene", "pareto_rankine", "pareto_settling", "best")
PERIODIC = ["xmin:xmax", "ymin:ymax", "zmin:zmax"]


# ----------------------------------------------------------------------------- 10. issue 18
def sec_best(ctx):
    from benchmarks import bench_issue18 as B

    T0 = time.perf_counter()
    rows = B.icofoam_best(ctx.work, ctx.quick, reps=1 if ctx.quick else 2)
    write_csv(ctx.out / "best_runs.csv", rows)
    pr = B.pairs(rows)
    bw = {th: max(triad_bandwidth(th) for _ in range(2)) for th in (1, 2)}
    for r in pr:
        if r.get("bytes_per_cell_step"):
            r["floor_us_cs"] = 1e6 * r["bytes_per_cell_step"] / bw[1]
            r["x_floor"] = r["ufvm_us_cs"] / r["floor_us_cs"]
            r["x_floor_2th"] = (r["ufvm2_us_cs"] / (1e6 * r["bytes_per_cell_step"] / bw[2])) if r.get("ufvm2_us_cs") else None
    write_csv(ctx.out / "best_pairs.csv", pr)
    t_cmp = time.perf_counter() - T0
    bub = B.bubble_cost(1000 if ctx.quick else 10000)
    write_csv(ctx.out / "best_bubbles.csv", bub)
    mem = B.peak_memory(20 if ctx.quick else 100)
    big = [r for r in rows if r.get("code") == "mesh" and r.get("three_d") and r.get("msh22")]
    of_mem = {}
    try:
        if big:
            b = max(big, key=lambda r: r["cells"])
            of_mem = B.icofoam_memory(Path(b["msh22"]), ctx.work / "best_of_mem", b["dt"])
    except Exception as e:  # noqa: BLE001
        of_mem = {"icofoam_memory_error": repr(e)[:200]}
    mem.update(of_mem)
    cold = B.cold_start(ctx.work)
    (ctx.out / "best_meta.json").write_text(json.dumps({"memory": mem, "cold_start": cold, "triad_GBs": {k: v / 1e9 for k, v in bw.items()},
                                                        "bubbles": bub, "load_end": load()}, indent=2, default=str))
    ctx.summary["best"] = {"pairs": pr, "memory": mem, "cold": cold, "bubbles": bub, "bw": bw}
    fm = lambda x, p=3: "-" if x is None else (f"{x:.{p}g}" if isinstance(x, float) else str(x))
    tab = md_table(pr, ["setting", "cells", "steps", "ufvm_us_cs", "ufvm_us_cs_cpu", "ufvm2_us_cs", "speedup_2threads", "GAMG_us_cs",
                        "GAMG_us_cs_cpu", "PCG_us_cs", "wall_ratio_GAMG", "cpu_ratio_GAMG", "wall_ratio_GAMG_2th", "wall_ratio_PCG",
                        "cpu_ratio_PCG", "ufvm_err", "GAMG_err", "err_ratio_GAMG", "poisson_share", "poisson_its", "ufvm_matched_us_cs",
                        "wall_ratio_GAMG_matched", "ufvm_matched_err", "matched_poisson_its"])
    tab2 = md_table([r for r in pr if r.get("x_floor")], ["setting", "cells", "bytes_per_cell_step", "floor_us_cs", "ufvm_us_cs", "x_floor",
                                                          "ufvm2_us_cs", "x_floor_2th"])
    txt = [f"`python benchmarks/run_all.py --only best` ({t_cmp:.0f} s for the comparison; benchmarks/bench_issue18.py). "
           + B.__doc__.split("\n\n", 2)[2].replace("\n", " ").strip(), "",
           "Per setting the best of the repetitions of each code (every run in best_runs.csv with its load); ufvm2 = ufvm on 2 "
           "numba threads; ratios ufvm (1 thread unless _2th) / icoFoam (1 core); CPU = process time of ufvm's loop / "
           "icoFoam's loop ExecutionTime (10 ms resolution).", "", tab, "",
           f"Bandwidth floor: the bytes-per-cell-step model of section 4 (`bytes_model`: every array each kernel reads and "
           f"writes once per call, no cache misses, no temporaries; Poisson counted as ~5 SpMV x operator complexity per "
           f"Chebyshev cycle) divided by the numba STREAM triad of this run, {bw[1] / 1e9:.1f} GB/s on 1 thread, "
           f"{bw[2] / 1e9:.1f} GB/s on 2 (ratio {bw[2] / bw[1]:.2f}: the ceiling of any 2-thread speed-up of "
           f"bandwidth-bound kernels here).", "", tab2, "",
           f"Peak memory (fresh process, {mem.get('cells')} hex cells, FlowSolver + 3 steps, 1 thread; VmHWM): "
           f"**{fm(mem.get('peak_kB_per_cell'))} kB/cell** including the interpreter and libraries "
           f"({fm(mem.get('base_rss', 0) / 1e6)} MB), {fm(mem.get('peak_above_interpreter_kB_per_cell'))} kB/cell above them: "
           f"the mesh (ufvm.mesh.generate.box) holds {fm(mem.get('mesh_held_kB_per_cell'))} kB/cell "
           f"(peak {fm(mem.get('mesh_peak_kB_per_cell'))} while it builds), the solver set-up adds "
           f"{fm(mem.get('solver_held_kB_per_cell'))} kB/cell of which the Poisson solver holds "
           f"{fm(mem.get('poisson_kB_per_cell'))} (its fine matrix, the hierarchy and work vectors), the steps' temporaries "
           f"bring it to {fm(mem.get('steps_rss_kB_per_cell'))}. icoFoam on the same box (GNU time maximum RSS, 2 steps, GAMG): "
           f"{fm(mem.get('icofoam_peak_kB_per_cell'))} kB/cell.", "",
           "Cold start (fresh processes, `ufvm run cases/gaussian_vortex/case.toml --set time.end=0.008` = 20 steps, numba "
           f"cache in an empty NUMBA_CACHE_DIR): cold run {fm(cold.get('cold_run_s'))} s (the run said so on the cold cache: "
           f"{cold.get('cold_notice')}), warm run {fm(min(cold.get('warm_run_s', 0), cold.get('warm_run2_s', 0)))} s: "
           f"**compilation {fm(cold.get('compile_overhead_s'))} s** beyond a warm run. `ufvm warmup` (the documented one-time "
           f"step, {cold.get('warmup_lines')} progress lines) took {fm(cold.get('warmup_s'))} s into another empty cache; "
           f"the run after it {fm(cold.get('after_warmup_run_s'))} s ({fm(cold.get('after_warmup_overhead_s'))} s beyond warm).", "",
           "Bubbles: the coupled loop of the default Gaussian vortex case (64 x 64 x 4) with 1e4 bubbles (500-1300 um on r = r_c), "
           "adaptive RK3 sub-steps, local sampler levels, 1 thread; us per bubble-step = (bubble + coupling time) / (bubbles x "
           "fluid steps):", "", md_table(bub, ["coupling", "bubbles", "active", "cells", "step_s", "flow_s", "bubble_s",
                                                "us_per_bubble_step", "load"])]
    return "\n".join(txt)


# ----------------------------------------------------------------------------- helpers
def commit() -> str:
    from ufvm.provenance import git_commit

    return git_commit(root=ROOT)


def dirty() -> bool:
    from ufvm.provenance import git_dirty

    return bool(git_dirty(["ufvm"], root=ROOT, untracked=False))


def load() -> float:
    return float(os.getloadavg()[0])


def write_csv(path: Path, rows: list[dict]):
    if not rows:
        return
    keys = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def fmt(x, p=4):
    if x is None:
        return "-"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        return f"{x:.{p}g}"
    return str(x)


def md_table(rows, cols, heads=None):
    heads = heads or cols
    out = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(c)) for c in cols) + " |")
    return "\n".join(out)


def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as p

    return p


def rel_l2_uv(u, ue, vol):
    d = (u[:, :2] - ue[:, :2]) ** 2
    return float(np.sqrt(np.sum(d.sum(1) * vol) / np.sum((ue[:, :2] ** 2).sum(1) * vol)))


class StopUnless:
    """A driver-loop plugin: after each step ``check(drv) -> (class, detail)`` (None while the
    run is fine) ends the run and keeps the class, the detail and the steps taken before the
    failing one (``at``)."""

    def __init__(self, check):
        self.check = check
        self.result = None

    def after_step(self, drv):
        r = self.check(drv)
        if r is not None:
            self.result = (r[0], drv.n - 1, r[1])
            drv.stop(r[0])


class Hook:
    """A driver-loop plugin from two callables: ``before(drv)`` before each step, ``after(drv)``
    after it."""

    def __init__(self, before=None, after=None):
        self._before, self._after = before, after

    def before_step(self, drv):
        if self._before is not None:
            self._before(drv)

    def after_step(self, drv):
        if self._after is not None:
            self._after(drv)


def flow_steps(s, n, dt, plugins=(), timer=None):
    """``n`` steps of exactly ``dt`` of the bare solver ``s`` by the driver loop
    (ufvm.stepper.run_steps on a FlowStepper); the StepTimer (per-step walls, CPU times and
    StepInfos; ``timer``: one made by the caller)."""
    from ufvm.stepper import FlowStepper, run_steps

    return run_steps(FlowStepper(s), n, dt, plugins, timer=timer)


def bubble_run(cloud, flow, t_end, **kw):
    """The bubbles of ``cloud`` from 0 to ``t_end`` in one interval of the bubble integrator
    (``kw``: dt_b, cfl, scheme, ...), taken by the driver loop (ufvm.stepper.BubbleStepper);
    the StepTimer (``infos[0]``: the integrator's return, the sub-steps per bubble of
    ``advance_analytic``)."""
    from ufvm.stepper import BubbleStepper, run_steps

    return run_steps(BubbleStepper(cloud, flow, **kw), 1, t_end)


def tg_solver(mesh, nu, **kw):
    from ufvm.flow import FlowSolver

    s = FlowSolver(mesh, 1.0, nu, {}, **kw)
    s.set_initial("taylor_green", U=1.0, nu=nu)
    return s


def record_poisson(s):
    """Wrap the solver's Poisson solve (instance attribute only) to keep every PoissonInfo."""
    infos = []
    orig = s.poisson.solve

    def solve(b, x0=None):
        x, info = orig(b, x0=x0)
        infos.append(info)
        return x, info

    s.poisson.solve = solve
    return infos


def conv_factor(info):
    if info.iterations <= 0 or info.residual0 <= 0 or info.residual <= 0:
        return float("nan")
    return float((info.residual / info.residual0) ** (1.0 / info.iterations))


# ----------------------------------------------------------------------------- 1. TG Pareto
def _icofoam():
    """The icoFoam harness (benchmarks/openfoam/icofoam.py) if icoFoam runs here, else None."""
    try:
        from benchmarks.openfoam import icofoam

        return icofoam if icofoam.available() else None
    except Exception:
        return None


def tg_settings(quick):
    """(nu, t_end, {kind: N values}, dt values) of the Taylor-Green Pareto sweep."""
    nu, T = 0.01, (0.2 if quick else 0.5)
    grid = {"hex": (16, 32, 64) if quick else (16, 32, 64, 128),
            "prism": (16, 32) if quick else (16, 32, 64, 128),
            "tet": (8, 16) if quick else (8, 16, 32)}
    dts = (0.02, 0.01) if quick else (0.05, 0.02, 0.01, 0.005)  # t_end / dt integral (icoFoam)
    return nu, T, grid, dts


def tg_run_ufvm(mesh, kind, N, nu, T, dt):
    """One ufvm Taylor-Green run to ``T`` at ``dt`` by the driver loop: its CSV row (error,
    wall and CPU time of the steps, set-up apart)."""
    from ufvm.flow.initial import taylor_green
    from ufvm.stepper import StepTimer

    nst = int(round(T / dt))
    t0 = time.perf_counter()
    s = tg_solver(mesh, nu)
    setup = time.perf_counter() - t0
    finite = StopUnless(lambda d: None if np.isfinite(d.sim.last_info.poisson_residual)
                        else ("Poisson residual not finite", ""))
    timer = StepTimer()
    try:
        flow_steps(s, nst, dt, [finite], timer=timer)  # the driver loop
        ok = finite.result is None
    except Exception:
        ok = False
    loop, loop_cpu = timer.wall_s, timer.cpu_s  # the steps' wall and CPU time
    ue, _ = taylor_green(U=1.0, nu=nu, t=s.t)(mesh.cell_centroid)
    err = rel_l2_uv(s.u, ue, mesh.cell_volume) if ok else float("nan")
    return {"code": "ufvm", "kind": kind, "N": N, "cells": mesh.n_cells, "dt": dt, "steps": nst,
            "l2_error_u": err, "wall_s": loop, "setup_s": setup,
            "us_per_cell_step": 1e6 * loop / (nst * mesh.n_cells), "loop_cpu_s": loop_cpu,
            "us_per_cell_step_cpu": 1e6 * loop_cpu / (nst * mesh.n_cells), "cfl": s.cfl(dt), "load": load()}


def tg_run_icofoam(icofoam, ctx, b, kind, N, nu, T, dt):
    """The same run by icoFoam on the same gmsh mesh ``b``: its CSV row (or the error)."""
    try:
        r = icofoam.run_taylor_green(b["msh22"], dt=dt, t_end=T, nu=nu, p_tol=1e-8, n_threads=1,
                                     workdir=str(ctx.work / f"of_{kind}{N}_{dt}"))
        return {"code": "icoFoam", "kind": kind, "N": N, "cells": r["cells"], "dt": dt,
                "steps": r["steps"], "l2_error_u": r["l2_error_u"], "wall_s": r["wall_s"],
                "setup_s": r.get("setup_s"), "loop_cpu_s": r.get("loop_cpu_s"),
                "us_per_cell_step": 1e6 * r["wall_s"] / (r["steps"] * r["cells"]),
                "us_per_cell_step_cpu": 1e6 * r["time_per_cell_step_cpu"],
                "p_it_per_step": r.get("p_iterations_per_step"), "load": load()}
    except Exception as e:  # noqa: BLE001
        return {"code": "icoFoam", "kind": kind, "N": N, "dt": dt, "error": repr(e)[:200]}


def tg_measure(ctx, icofoam, nu, T, grid, dts):
    """Every (kind, N, dt): ufvm (A) then icoFoam (B, when ``icofoam``) back to back, so that
    they share the same load; the rows of both."""
    from benchmarks.openfoam.tg_mesh import build

    import ufvm.mesh

    mdir = ctx.work / "tg_meshes"
    rows = []
    for kind, Ns in grid.items():
        for N in Ns:
            b = build(N, kind, mdir / f"{kind}{N}")
            mesh = ufvm.mesh.load(b["msh41"], periodic=PERIODIC, cache=False)
            for dt in dts:
                rows.append(tg_run_ufvm(mesh, kind, N, nu, T, dt))
                if icofoam is not None:
                    rows.append(tg_run_icofoam(icofoam, ctx, b, kind, N, nu, T, dt))
                print(f"  tg {kind} N={N} dt={dt}: " + "; ".join(
                    f"{r['code']} err {fmt(r.get('l2_error_u'))} wall {fmt(r.get('wall_s'))}" for r in rows[-2:]), flush=True)
    return rows


def tg_plot(path, good, nu, T):
    """Error vs wall time of every run, per code and mesh kind, with each code's Pareto front."""
    p = plt()
    fig, ax = p.subplots(figsize=(7.5, 5.5))
    marks = {"hex": "s", "prism": "^", "tet": "o"}
    cols = {"ufvm": "C0", "icoFoam": "C3"}
    for code in ("ufvm", "icoFoam"):
        for kind in marks:
            rr = [r for r in good if r["code"] == code and r["kind"] == kind]
            if rr:
                ax.loglog([r["wall_s"] for r in rr], [r["l2_error_u"] for r in rr], marks[kind], color=cols[code],
                          mfc="none" if code == "icoFoam" else cols[code], label=f"{code} {kind}")
        rr = sorted([r for r in good if r["code"] == code], key=lambda r: r["wall_s"])
        front, best = [], np.inf
        for r in rr:
            if r["l2_error_u"] < best:
                best = r["l2_error_u"]
                front.append(r)
        if front:
            ax.loglog([r["wall_s"] for r in front], [r["l2_error_u"] for r in front], "-", color=cols[code], alpha=0.6)
    ax.set_xlabel("wall time of the time loop [s] (1 core)")
    ax.set_ylabel("relative L2 error of (u, v) at t_end")
    ax.set_title(f"Taylor-Green, nu={nu}, t_end={T}: error vs cost (lines: Pareto fronts)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    p.close(fig)


def tg_cheapest(good):
    """The cheapest setting of each code reaching each error level (all kinds, then per kind)."""
    levels = [1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4]
    cheap = []
    for kinds in ("all", "hex", "prism", "tet"):
        for lev in levels:
            row = {"meshes": kinds, "error_below": lev}
            for code in ("ufvm", "icoFoam"):
                cand = [r for r in good if r["code"] == code and r["l2_error_u"] <= lev and kinds in ("all", r["kind"])]
                if cand:
                    c = min(cand, key=lambda r: r["wall_s"])
                    row[code] = f"{c['kind']} N={c['N']} dt={c['dt']} ({c['wall_s']:.3g} s, err {c['l2_error_u']:.2g})"
                    row[code + "_s"] = c["wall_s"]
                else:
                    row[code] = "none"
            if "ufvm_s" in row and "icoFoam_s" in row:
                row["ufvm/icoFoam time"] = row["ufvm_s"] / row["icoFoam_s"]
            if row["ufvm"] != "none" or row["icoFoam"] != "none":
                cheap.append(row)
    return cheap


def tg_pairs(good):
    """Per setting run by both codes (same kind, N, dt): the ratios ufvm / icoFoam."""
    pairs = []
    for r in good:
        if r["code"] != "ufvm":
            continue
        o = [q for q in good if q["code"] == "icoFoam" and q["kind"] == r["kind"] and q["N"] == r["N"] and q["dt"] == r["dt"]]
        if o:
            o = o[0]
            pairs.append({"kind": r["kind"], "N": r["N"], "cells": r["cells"], "dt": r["dt"],
                          "ufvm_err": r["l2_error_u"], "of_err": o["l2_error_u"],
                          "err_ratio": r["l2_error_u"] / o["l2_error_u"],
                          "ufvm_us_cs": r["us_per_cell_step"], "ufvm_us_cs_cpu": r["us_per_cell_step_cpu"],
                          "of_us_cs_wall": o["us_per_cell_step"],
                          "of_us_cs_cpu": o.get("us_per_cell_step_cpu"),
                          "time_ratio_wall": r["us_per_cell_step"] / o["us_per_cell_step"],
                          "time_ratio_cpu": r["us_per_cell_step_cpu"] / o["us_per_cell_step_cpu"] if o.get("us_per_cell_step_cpu") else None})
    return pairs


def tg_text(ctx, nu, T, cheap, pairs, have_of):
    """Section 1 of REPORT.md."""
    txt = [f"Taylor-Green vortex, nu = {nu}, t_end = {T}, U0 = 1, periodic box [0, 2pi]^2 x dz; the same gmsh "
           f"meshes (benchmarks/openfoam/tg_mesh.py) for both codes; ufvm and icoFoam run back to back per setting "
           f"(1 core each; numba threads = {ctx.threads}). icoFoam: Euler, PISO 2 correctors, PCG+DIC p tol 1e-8 "
           f"(docs/openfoam.md); its wall time includes its ~0.1 s start-up, ufvm's loop excludes the solver setup "
           f"(column setup_s in the CSV). Error: relative volume-weighted L2 of (u, v), same definition for both.",
           "", "![tg](tg_pareto.png)", "", "Cheapest setting reaching each error level:", "",
           md_table(cheap, ["meshes", "error_below", "ufvm", "icoFoam", "ufvm/icoFoam time"]), "",
           "Same mesh, same dt (ratios ufvm / icoFoam). Time per cell-step [us] as wall time (both under the same load, back "
           "to back) and as CPU time of the time loop (ufvm: process_time of the loop; icoFoam: its log ExecutionTime, "
           "10 ms resolution, so unreliable below ~1 s runs). Under load the CPU ratio is the cleaner one:", "",
           md_table(pairs, ["kind", "N", "cells", "dt", "ufvm_err", "of_err", "err_ratio", "ufvm_us_cs", "ufvm_us_cs_cpu", "of_us_cs_wall",
                            "of_us_cs_cpu", "time_ratio_wall", "time_ratio_cpu"])]
    if not have_of:
        txt.append("\n**icoFoam not available: ufvm only.**")
    return "\n".join(txt)


def sec_tg(ctx):
    icofoam = _icofoam()
    nu, T, grid, dts = tg_settings(ctx.quick)
    rows = tg_measure(ctx, icofoam, nu, T, grid, dts)
    write_csv(ctx.out / "tg_pareto.csv", rows)
    good = [r for r in rows if r.get("l2_error_u") is not None and np.isfinite(r.get("l2_error_u", np.nan))]
    tg_plot(ctx.out / "tg_pareto.png", good, nu, T)
    cheap = tg_cheapest(good)
    write_csv(ctx.out / "tg_cheapest.csv", cheap)
    pairs = tg_pairs(good)
    write_csv(ctx.out / "tg_pairs.csv", pairs)
    ctx.summary["tg_pairs"] = pairs
    return tg_text(ctx, nu, T, cheap, pairs, icofoam is not None)


# ----------------------------------------------------------------------------- 2. scaling
def bubble_step_cost(mesh, s, n_bub=8, reps=2):
    """One fluid step of bubble work for n_bub bubbles, as the coupled loop does it: the two
    sampler levels (ufvm.bubbles.local_fields.LocalLevel, rows of the sampled cells computed on
    demand) + RK3 adaptive sub-steps with tracking.  Returns (levels_s, advance_s, dense_s):
    the level set-up, the advance (which fills the rows it samples) and, for reference, the
    dense interp_fields() pass over every cell that the loop used before the local levels."""
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.bubbles.interp import MeshFieldSampler
    from ufvm.bubbles.local_fields import LocalLevel
    from ufvm.stepper import BubbleStepper, run_steps

    sampler = MeshFieldSampler(mesh)
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(mesh.bbox)
    x = lo + (hi - lo) * rng.uniform(0.2, 0.8, (n_bub, 3))
    cloud = BubbleCloud.create(x, np.zeros((n_bub, 3)), d=900e-6, rho=1.2)
    sampler.tracker.seed(cloud)
    dt = 0.01
    times = []

    class Parts:
        """Driver-loop plugin: the levels of the interval (timed) before each bubble step; after
        it the advance's time and, for reference, a dense interp_fields() pass (timed)."""

        def before_step(self, drv):
            t, dt = drv.sim.t, drv.dt
            self.t0 = time.perf_counter()
            sampler.set_level("a", t, LocalLevel.from_solver(s))
            sampler.set_level("b", t + dt, LocalLevel.from_solver(s))
            self.t1 = time.perf_counter()

        def after_step(self, drv):
            t2 = time.perf_counter()
            s.interp_fields()
            t3 = time.perf_counter()
            if drv.sim.step_no > 1:  # first: compile
                times.append((self.t1 - self.t0, t2 - self.t1, t3 - t2))

    # the bubble intervals by the driver loop (RK3 adaptive sub-steps with tracking)
    run_steps(BubbleStepper(cloud, sampler, tracker=sampler.tracker), reps + 1, dt, [Parts()])
    a = np.array(times).mean(0)
    return float(a[0]), float(a[1]), float(a[2])


def profile_step(s, dt, top=15):
    import cProfile
    import pstats

    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    flow_steps(s, 1, dt)  # one step by the driver loop
    pr.disable()
    tot = time.perf_counter() - t0
    st = pstats.Stats(pr)
    rows = []
    for (fn, line, name), (cc, nc, tt, ct, _callers) in st.stats.items():
        rows.append({"function": f"{Path(fn).name}:{line}({name})", "calls": nc, "own_ms": 1e3 * tt, "cum_ms": 1e3 * ct})
    rows.sort(key=lambda r: -r["own_ms"])
    return {"cells": s.geom.n, "total_ms": 1e3 * tot, "rows": rows[:top]}


def scaling_dims(quick):
    """The hex boxes (nx, ny, nz) of the scaling section."""
    if quick:
        return [(100, 100, 1), (22, 22, 22), (46, 46, 46)]
    return [(100, 100, 1), (22, 22, 22), (32, 32, 32), (46, 46, 46), (68, 68, 68), (100, 100, 100)]


def scaling_size(mesh, dims, tmesh, nsteps):
    """First pass on one box: set-up, one warm-up step, ``nsteps`` timed steps by the driver
    loop (the parts from StepInfo.timings, the Poisson convergence factor of each step) and
    the bubble work of one fluid step; returns (row, solver, dt)."""
    n = mesh.n_cells
    nx = dims[0]
    t0 = time.perf_counter()
    s = tg_solver(mesh, 0.01)
    tsetup = time.perf_counter() - t0
    infos = record_poisson(s)
    dt = 0.25 * (2 * np.pi / nx)  # CFL ~0.25
    flow_steps(s, 1, dt)  # warm-up
    cfs = []
    poisson_factor = Hook(before=lambda d: infos.clear(), after=lambda d: cfs.append(conv_factor(infos[-1])))
    timer = flow_steps(s, nsteps, dt, [poisson_factor])  # the driver loop
    acc = timer.timings()
    pits = [i.poisson_iterations for i in timer.infos]
    mits = [sum(i.momentum_iterations) for i in timer.infos]
    fields_s, bub_s, dense_s = bubble_step_cost(mesh, s)
    cs = nsteps * n
    r = {"cells": n, "dims": "x".join(map(str, dims)), "mesh_s": tmesh, "setup_s": tsetup,
         "poisson_setup_s": s.poisson.setup_seconds,
         "amg_levels": len(s.poisson.ml.levels), "operator_complexity": float(s.poisson.ml.operator_complexity()),
         **{f"{k}_us_cs": 1e6 * v / cs for k, v in acc.items()},
         "other_us_cs": 1e6 * (acc["total"] - acc["momentum"] - acc["poisson"] - acc["gradients"]) / cs,
         "poisson_fraction": acc["poisson"] / acc["total"],
         "poisson_its": float(np.mean(pits)), "conv_factor": float(np.nanmean(cfs)),
         "momentum_its_3comp": float(np.mean(mits)),
         "bubble_fields_us_cs": 1e6 * fields_s / n, "bubble_advance8_us_cs": 1e6 * bub_s / n,
         "bubble_dense_fields_us_cs": 1e6 * dense_s / n,
         "bubble_fraction": (fields_s + bub_s) / (acc["total"] / nsteps + fields_s + bub_s),
         "bubble_advance_fraction": bub_s / (acc["total"] / nsteps + fields_s + bub_s), "load": load()}
    return r, s, dt


def scaling_measure(dims, nsteps, budget):
    """The first pass over the boxes, small to large, within ``budget`` seconds (the boxes
    after it are skipped rows); returns (rows, the profile of one step, [(solver, dt, row)])."""
    from ufvm.mesh.generate import box

    L = 2 * np.pi
    rows = []
    tsec = time.perf_counter()
    prof = None
    kept = []
    for nx, ny, nz in dims:
        if time.perf_counter() - tsec > budget:
            rows.append({"cells": nx * ny * nz, "dims": f"{nx}x{ny}x{nz}", "error": f"skipped: section budget {budget} s spent"})
            continue
        t0 = time.perf_counter()
        try:
            mesh = box(nx, ny, nz, (0, 0, 0), (L, L, L * nz / nx), periodic="xyz", kind="hex")
        except MemoryError as e:
            rows.append({"cells": nx * ny * nz, "error": repr(e)})
            break
        tmesh = time.perf_counter() - t0
        r, s, dt = scaling_size(mesh, (nx, ny, nz), tmesh, nsteps)
        rows.append(r)
        print(f"  scaling {r['dims']} n={r['cells']}: total {r['total_us_cs']:.3g} us/cell-step, poisson {r['poisson_fraction']:.2f}, "
              f"its {r['poisson_its']}, rho {r['conv_factor']:.3f}, bubbles {r['bubble_fraction']:.3f}", flush=True)
        if r["cells"] < 2e5 and nz > 1:
            prof = profile_step(s, dt)
        kept.append((s, dt, r))
        del s
    return rows, prof, kept


def scaling_second_pass(kept, nsteps):
    """Second pass, largest first (A, B, ..., B, A): the load changes while the sizes run one
    after the other; each size keeps the pass with the lower total (its row updated)."""
    for s, dt, r in reversed(kept):
        acc = flow_steps(s, nsteps, dt).timings()  # the driver loop
        cs = nsteps * s.geom.n
        r["total_us_cs_pass1"] = r["total_us_cs"]
        r["total_us_cs_pass2"] = 1e6 * acc["total"] / cs
        r["load_pass2"] = load()
        if r["total_us_cs_pass2"] < r["total_us_cs_pass1"]:
            fb = r["bubble_fields_us_cs"] + r["bubble_advance8_us_cs"]
            r.update({f"{k}_us_cs": 1e6 * v / cs for k, v in acc.items()})
            r["other_us_cs"] = 1e6 * (acc["total"] - acc["momentum"] - acc["poisson"] - acc["gradients"]) / cs
            r["poisson_fraction"] = acc["poisson"] / acc["total"]
            r["bubble_fraction"] = fb / (r["total_us_cs"] + fb)
            r["bubble_advance_fraction"] = r["bubble_advance8_us_cs"] / (r["total_us_cs"] + fb)


def scaling_plot(path, rows):
    """Stacked cost per cell-step by part per box; Poisson iterations and convergence factor."""
    p = plt()
    fig, (ax, ax2) = p.subplots(1, 2, figsize=(11, 4.5))
    nn = [r["cells"] for r in rows]
    bottom = np.zeros(len(rows))
    for k, lab in [("momentum_us_cs", "momentum"), ("poisson_us_cs", "Poisson"), ("gradients_us_cs", "gradients"),
                   ("other_us_cs", "other (numpy face/cell ops)"), ("bubble_fields_us_cs", "bubble levels (local)"),
                   ("bubble_advance8_us_cs", "8 bubbles (RK3 adaptive + tracking + sampled rows)")]:
        v = np.array([r[k] for r in rows])
        ax.bar(range(len(rows)), v, bottom=bottom, label=lab)
        bottom += v
    ax.set_xticks(range(len(rows)), [f"{r['dims']}\n{r['cells']:.0e}" for r in rows], fontsize=7)
    ax.set_ylabel("us per cell-step")
    ax.set_title("cost per cell-step (hex, TG, 1 fluid step)")
    ax.legend(fontsize=7)
    ax2.semilogx(nn, [r["poisson_its"] for r in rows], "o-", label="Poisson CG its/step")
    ax2.set_xlabel("cells")
    ax2.set_ylabel("iterations")
    ax3 = ax2.twinx()
    ax3.semilogx(nn, [r["conv_factor"] for r in rows], "s--", color="C3", label="conv. factor per V-cycle-CG it")
    ax3.set_ylabel("residual reduction per iteration")
    ax2.legend(loc="upper left", fontsize=7)
    ax3.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    p.close(fig)


def scaling_text(ctx, rows, skipped, nsteps, prof):
    """Section 2 of REPORT.md (``ctx.summary``'s flatness entries set before)."""
    nn = [r["cells"] for r in rows]
    prof_txt = ""
    if prof is not None:
        prof_txt = "\n".join(["", f"Profile of one step on the largest 3D mesh below 2e5 cells ({prof['cells']} cells, "
                              f"cProfile, {prof['total_ms']:.0f} ms total under profiling), top functions by own time:", "",
                              md_table(prof["rows"], ["function", "calls", "own_ms", "cum_ms"])])
    txt = [f"Hex boxes (ufvm.mesh.generate.box, periodic xyz), TG initial field, CFL ~0.25, {nsteps} timed steps after "
           f"one warm-up, every size timed twice (small to large, then large to small; the lower total kept, both "
           f"in the table); numba threads = {ctx.threads}. Bubbles: 8 bubbles (900 um) with the adaptive RK3 sub-step and "
           f"cell tracking over one fluid step on the loop's local sampler levels (the rows of the cells the bubbles sample, computed on demand: ufvm/bubbles/local_fields.py); bubble_dense_fields_us_cs is the dense interp_fields() pass over every cell that the loop made before, for reference.", "",
           "![scaling](scaling.png)", "",
           md_table(rows, ["dims", "cells", "total_us_cs", "momentum_us_cs", "poisson_us_cs", "gradients_us_cs", "other_us_cs",
                           "poisson_fraction", "poisson_its", "conv_factor", "momentum_its_3comp", "bubble_fields_us_cs",
                           "bubble_advance8_us_cs", "bubble_dense_fields_us_cs", "bubble_fraction", "bubble_advance_fraction", "total_us_cs_pass1",
                           "total_us_cs_pass2", "load", "load_pass2"]), "",
           f"Spread of the total cost per cell-step over {min(nn):.0e}-{max(nn):.0e} cells: max/min = {ctx.summary['flatness']:.2f}; 3D boxes only: {ctx.summary['flatness3d']:.2f} (the one-cell-thick 100x100x1 box has its own z-face pattern)."
           + ("".join(f" Not run: {r['dims']} ({r.get('error')})." for r in skipped)), prof_txt]
    return "\n".join(txt)


def sec_scaling(ctx):
    nsteps = 3
    rows, prof, kept = scaling_measure(scaling_dims(ctx.quick), nsteps, 240 if ctx.quick else 900)
    scaling_second_pass(kept, nsteps)
    del kept
    write_csv(ctx.out / "scaling.csv", rows)
    skipped = [r for r in rows if "total_us_cs" not in r]
    rows = [r for r in rows if "total_us_cs" in r]
    scaling_plot(ctx.out / "scaling.png", rows)
    ctx.summary["scaling"] = rows
    tot = [r["total_us_cs"] for r in rows]
    ctx.summary["flatness"] = max(tot) / min(tot) if tot else float("nan")
    t3 = [r["total_us_cs"] for r in rows if not r["dims"].endswith("x1")]
    ctx.summary["flatness3d"] = max(t3) / min(t3) if t3 else float("nan")
    if prof is not None:
        write_csv(ctx.out / "profile_step.csv", prof["rows"])
    return scaling_text(ctx, rows, skipped, nsteps, prof)


# ----------------------------------------------------------------------------- 3. poisson
#: the preconditioners of scipy CG compared on the A.5 matrices (section 3)
POISSON_METHODS = ("sa", "sa_csr", "rs", "jacobi")
#: ufvm's own PoissonSolver variants (section 3): (name, solver options, numba threads)
POISSON_VARIANTS = (("gauss_seidel", dict(smoother="gauss_seidel"), 1), ("chebyshev", {}, 1),
                    ("chebyshev_f32", dict(precision="float32"), 1), ("chebyshev", {}, 2),
                    ("gauss_seidel", dict(smoother="gauss_seidel"), 2))


def poisson_matrices(ctx):
    """(name, mesh) of the section's matrices: hex boxes and the prism / tet TG meshes."""
    from benchmarks.openfoam.tg_mesh import build

    import ufvm.mesh
    from ufvm.mesh.generate import box

    L = 2 * np.pi
    mats = []
    dims = [(100, 100, 1), (46, 46, 46)] if ctx.quick else [(100, 100, 1), (46, 46, 46), (68, 68, 68)]
    for nx, ny, nz in dims:
        m = box(nx, ny, nz, (0, 0, 0), (L, L, L * nz / nx), periodic="xyz", kind="hex")
        mats.append((f"hex {nx}x{ny}x{nz}", m))
    for kind, N in [("prism", 64), ("tet", 24)]:
        b = build(N, kind, ctx.work / "tg_meshes" / f"{kind}{N}p")
        mats.append((f"{kind} N={N}", ufvm.mesh.load(b["msh41"], periodic=PERIODIC, cache=False)))
    return mats


def poisson_preconditioner(A, method):
    """The preconditioner ``method`` (POISSON_METHODS) of ``A`` for scipy CG, numpy's global
    random state seeded 0 while pyamg builds it and restored after."""
    import pyamg
    import scipy.sparse.linalg as spla

    st = np.random.get_state()
    np.random.seed(0)
    if method in ("sa", "sa_csr"):
        ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_coarse=500)
        if method == "sa_csr":  # coarse levels as CSR: pyamg's BSR Gauss-Seidel is the slow kernel
            for lvl in ml.levels:
                for a in ("A", "P", "R"):
                    if hasattr(lvl, a):
                        setattr(lvl, a, getattr(lvl, a).tocsr())
        M = ml.aspreconditioner(cycle="V")
    elif method == "rs":
        ml = pyamg.ruge_stuben_solver(A, max_coarse=500)
        M = ml.aspreconditioner(cycle="V")
    else:
        dinv = 1.0 / A.diagonal()
        M = spla.LinearOperator(A.shape, matvec=lambda x, d=dinv: d * x, dtype=float)
    np.random.set_state(st)
    return M


def poisson_scipy(mats, tol):
    """scipy CG with each preconditioner on each matrix (random mean-free rhs), the methods
    interleaved twice (A, B, C, A, B, C); setup and solve timed apart; one row per solve."""
    import scipy.sparse.linalg as spla

    rows = []
    for name, m in mats:
        s = tg_solver(m, 0.01)
        A = s.poisson.A.tocsr()
        n = A.shape[0]
        rng = np.random.default_rng(1)
        b = rng.standard_normal(n)
        b -= b.mean()
        bn = np.linalg.norm(b)
        for rep in range(2):  # interleaved A, B, C, A, B, C
            for method in POISSON_METHODS:
                t0 = time.perf_counter()
                M = poisson_preconditioner(A, method)
                tsetup = time.perf_counter() - t0
                cnt = [0]

                def cb(xk, cnt=cnt):
                    cnt[0] += 1

                t0 = time.perf_counter()
                x, info = spla.cg(A, b, rtol=tol, atol=0.0, maxiter=20000, M=M, callback=cb)
                tsolve = time.perf_counter() - t0
                res = np.linalg.norm(b - A @ x) / bn
                rows.append({"matrix": name, "n": n, "nnz": A.nnz, "method": method, "rep": rep, "setup_s": tsetup,
                             "solve_s": tsolve, "iterations": cnt[0], "rel_residual": res,
                             "conv_factor": float(res ** (1.0 / max(cnt[0], 1))), "load": load()})
        print(f"  poisson {name}: " + ", ".join(f"{r['method']} {r['iterations']} its {r['solve_s']:.3g}s" for r in rows[-4:]), flush=True)
    return rows


def poisson_own(mats):
    """ufvm's own PoissonSolver (tol 1e-10 relative, as a step): the serial Gauss-Seidel cycle
    vs the parallel Chebyshev cycle (float64, float32 levels), 1 and 2 numba threads, best of 3
    interleaved repetitions; one row per (matrix, variant, threads)."""
    import numba

    from ufvm.flow.poisson import PoissonSolver

    own = []
    for name, m in mats:
        s = tg_solver(m, 0.01)
        A = s.poisson.A
        rng = np.random.default_rng(1)
        b = rng.standard_normal(A.shape[0])
        solvers = [(v, th, PoissonSolver(A.copy(), True, tol=1e-10, **kw)) for v, kw, th in POISSON_VARIANTS]
        for v, th, ps in solvers:
            ps.solve(b)
        acc = {}
        old_th = numba.get_num_threads()
        try:
            for rep in range(3):
                for v, th, ps in solvers:
                    numba.set_num_threads(min(th, numba.config.NUMBA_NUM_THREADS))
                    t0 = time.perf_counter()
                    x, inf = ps.solve(b)
                    acc.setdefault((v, th), []).append((time.perf_counter() - t0, inf.iterations, ps.setup_seconds))
        finally:
            numba.set_num_threads(old_th)
        base = min(t for t, _, _ in acc[("gauss_seidel", 1)])
        for (v, th), lst in acc.items():
            own.append({"matrix": name, "n": A.shape[0], "variant": v, "threads": th, "setup_s": lst[0][2],
                        "solve_s": min(t for t, _, _ in lst), "iterations": lst[0][1],
                        "vs_gauss_seidel_1th": min(t for t, _, _ in lst) / base, "load": load()})
        print("  poisson own " + name + ": " + ", ".join(f"{r['variant']}/{r['threads']} {r['iterations']} its {r['solve_s']:.3g}s"
                                                     for r in own[-len(acc):]), flush=True)
    return own


def poisson_aggregate(rows, mats):
    """Per matrix: the mean setup and solve of each method over the repetitions, ratios to SA."""
    agg = []
    for name, m in mats:
        rr = {mm: [r for r in rows if r["matrix"] == name and r["method"] == mm] for mm in POISSON_METHODS}
        row = {"matrix": name, "n": rr["sa"][0]["n"]}
        for mm, lst in rr.items():
            row[f"{mm}_setup"] = float(np.mean([r["setup_s"] for r in lst]))
            row[f"{mm}_solve"] = float(np.mean([r["solve_s"] for r in lst]))
            row[f"{mm}_its"] = lst[0]["iterations"]
        row["rs/sa solve"] = row["rs_solve"] / row["sa_solve"]
        row["sa_csr/sa solve"] = row["sa_csr_solve"] / row["sa_solve"]
        row["jacobi/sa solve"] = row["jacobi_solve"] / row["sa_solve"]
        row["rs/sa setup+solve"] = (row["rs_setup"] + row["rs_solve"]) / (row["sa_setup"] + row["sa_solve"])
        row["jacobi/sa setup+solve"] = (row["jacobi_setup"] + row["jacobi_solve"]) / (row["sa_setup"] + row["sa_solve"])
        agg.append(row)
    return agg


def poisson_plot(path, agg, tol):
    """Setup (hatched) and solve seconds per method and matrix, the CG iterations written on top."""
    p = plt()
    fig, ax = p.subplots(figsize=(9, 4.5))
    w = 0.2
    for j, mm in enumerate(POISSON_METHODS):
        xs = np.arange(len(agg)) + (j - 1.5) * w
        ax.bar(xs, [a[f"{mm}_setup"] for a in agg], w, color=f"C{j}", alpha=0.5, hatch="//")
        ax.bar(xs, [a[f"{mm}_solve"] for a in agg], w, bottom=[a[f"{mm}_setup"] for a in agg], color=f"C{j}",
               label=f"{mm.upper()}-CG (hatched: setup)")
        for xx, a in zip(xs, agg):
            ax.text(xx, a[f"{mm}_setup"] + a[f"{mm}_solve"], str(a[f"{mm}_its"]), ha="center", va="bottom", fontsize=7)
    ax.set_yscale("log")
    ax.set_xticks(range(len(agg)), [f"{a['matrix']}\n{a['n']}" for a in agg], fontsize=7)
    ax.set_ylabel("seconds (numbers: CG iterations)")
    ax.set_title(f"A.5 pressure matrix, random mean-free rhs, rel. tol {tol:g}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    p.close(fig)


def poisson_text(agg, own):
    """Section 3 of REPORT.md."""
    return "\n".join([
        "The A.5 matrices of FlowSolver (`solver.poisson.A`) on hex boxes and on the prism / tet TG meshes; rhs a random "
        "mean-free vector, x0 = 0, scipy CG to relative residual 1e-8 with: pyamg smoothed aggregation V-cycle, pyamg "
        "Ruge-Stuben V-cycle, Jacobi; and sa_csr = the same SA hierarchy with its coarse levels converted from BSR to CSR "
        "(pyamg keeps them as 1x1-block BSR; before 51a5294 ufvm used them so and bsr_gauss_seidel was the most "
        "expensive kernel of a step, see the profile in section 2). Setup and solve timed separately; methods interleaved "
        "twice, mean shown.", "",
        "![poisson](poisson.png)", "",
        md_table(agg, ["matrix", "n", "sa_setup", "sa_solve", "sa_its", "sa_csr_solve", "sa_csr/sa solve", "rs_setup", "rs_solve", "rs_its", "jacobi_solve",
                       "jacobi_its", "rs/sa solve", "jacobi/sa solve", "rs/sa setup+solve", "jacobi/sa setup+solve"]),
        "", "ufvm's PoissonSolver on the same matrices (CG + one SA V-cycle to 1e-10 relative, as in a step; random rhs): "
        "the serial symmetric Gauss-Seidel cycle (before issue 18) against the thread-parallel Chebyshev cycle "
        "(ufvm.linalg.kernels; float64, and float32 levels), on 1 and 2 numba threads; best of 3 interleaved "
        "repetitions; vs_gauss_seidel_1th = solve time / the Gauss-Seidel cycle's on 1 thread:", "",
        md_table(own, ["matrix", "n", "variant", "threads", "iterations", "setup_s", "solve_s", "vs_gauss_seidel_1th", "load"])])


def sec_poisson(ctx):
    tol = 1e-8
    mats = poisson_matrices(ctx)
    rows = poisson_scipy(mats, tol)
    write_csv(ctx.out / "poisson.csv", rows)
    own = poisson_own(mats)
    write_csv(ctx.out / "poisson_own.csv", own)
    ctx.summary["poisson_own"] = own
    agg = poisson_aggregate(rows, mats)
    poisson_plot(ctx.out / "poisson.png", agg, tol)
    ctx.summary["poisson"] = agg
    return poisson_text(agg, own)


# ----------------------------------------------------------------------------- 4. roofline
def triad_bandwidth(threads, n=20_000_000, reps=5):
    import numba

    @numba.njit(parallel=True, fastmath=False, cache=False)
    def triad(a, b, c, s):
        for i in numba.prange(a.size):
            a[i] = b[i] + s * c[i]

    a = np.zeros(n)
    b = np.ones(n)
    c = np.ones(n)
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        triad(a, b, c, 3.0)
        best = np.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            triad(a, b, c, 3.0)
            best = min(best, time.perf_counter() - t0)
    finally:
        numba.set_num_threads(old)
    return 24.0 * n / best  # bytes/s counting 2 reads + 1 write (no write-allocate)


def bytes_model(s, info, pinfo_its):
    """Bytes per cell-step from the arrays each kernel reads/writes (f8 values, i4 scipy
    indices, i8 mesh indices).  Each kernel's traffic is counted once per call, caches ignored."""
    g = s.geom
    n, F = g.n, g.F
    A = s.poisson.A
    nnzA = A.nnz
    spmv = lambda nnz, rows: 12 * nnz + 4 * (rows + 1) + 16 * rows  # data+col, ptr, x, y
    vec = 8 * n
    # momentum: BiCGSTAB per iteration 2 SpMV + 2 Jacobi (3 vec) + ~10 vector passes (axpy/dot: 2-3 vec)
    nnzM = nnzA + n
    mom_its = sum(info.momentum_iterations)
    mom = mom_its * (2 * spmv(nnzM, n) + 2 * 3 * vec + 10 * 2.5 * vec)
    # matrix assembly + rhs: ~ 8 face arrays of F and 20 cell x3 arrays
    mom += 8 * 8 * F + 20 * 3 * vec
    # Poisson: per CG iteration 1 SpMV + V-cycle + ~5 vector passes; Chebyshev(2) V-cycle per level: 3 products
    # with A (pre from zero: 1, post: 2) + residual + restriction and prolongation (~1 product of A together) +
    # ~4 vector passes: ~5 SpMV x operator complexity (the Gauss-Seidel cycle: ~7)
    oc = float(s.poisson.ml.operator_complexity())
    ncyc = 7 if getattr(s.poisson, "smoother", "gauss_seidel") == "gauss_seidel" else 5
    pois = pinfo_its * (spmv(nnzA, n) + ncyc * oc * spmv(nnzA, n) + 5 * 2.5 * vec)
    # gradients: LSQ gradient of u (reads u 3 vec, face index 2x8F, weights 3x8 per face-side, writes 9 vec) a few times
    grad_calls = 2 + (s.nonorth_iters - 1 if s.nonorth != "none" else 0)
    grad = grad_calls * (3 * vec + 16 * F + 2 * 24 * F + 9 * vec) + (3 * vec + 16 * F + 24 * F + 3 * vec)
    # everything else (face interpolation, divergences, updates): ~ 30 F-arrays and 40 n-arrays
    other = 30 * 8 * F + 40 * vec
    return {"momentum": mom / n, "poisson": pois / n, "gradients": grad / n, "other": other / n,
            "total": (mom + pois + grad + other) / n}


def sec_roofline(ctx):
    import numba

    bw = {}
    for rep in range(2):  # interleave 1, 2, 1, 2 threads
        for th in (1, 2):
            bw.setdefault(th, []).append(triad_bandwidth(th))
    bw1, bw2 = max(bw[1]), max(bw[2])
    ctx.summary["bandwidth"] = (bw1, bw2)
    from ufvm.mesh.generate import box

    rows = []
    dims = [(100, 100, 1), (46, 46, 46)] if ctx.quick else [(100, 100, 1), (46, 46, 46), (68, 68, 68)]
    for nx, ny, nz in dims:
        m = box(nx, ny, nz, (0, 0, 0), (2 * np.pi, 2 * np.pi, 2 * np.pi * nz / nx), periodic="xyz", kind="hex")
        s = tg_solver(m, 0.01)
        dt = 0.25 * 2 * np.pi / nx
        flow_steps(s, 1, dt)  # warm-up
        ns = 3
        timer = flow_steps(s, ns, dt)  # the driver loop
        acc = timer.timings()
        by = None
        for i in timer.infos:  # the model of each step (its Poisson iterations; the solver state after the run)
            b = bytes_model(s, i, i.poisson_iterations)
            by = b if by is None else {k: by[k] + b[k] for k in b}
        by = {k: v / ns for k, v in by.items()}
        acc["other"] = acc["total"] - acc["momentum"] - acc["poisson"] - acc["gradients"]
        bwt = bw2 if ctx.threads >= 2 else bw1
        for k in ("momentum", "poisson", "gradients", "other", "total"):
            t_cs = acc[k] / ns / m.n_cells
            t_bound = by[k] / bwt
            rows.append({"cells": m.n_cells, "part": k, "bytes_per_cell_step": by[k], "us_per_cell_step": 1e6 * t_cs,
                         "bound_us_per_cell_step": 1e6 * t_bound, "x_above_bound": t_cs / t_bound,
                         "achieved_GBs": by[k] / t_cs / 1e9})
    write_csv(ctx.out / "roofline.csv", rows)
    p = plt()
    fig, ax = p.subplots(figsize=(7, 5))
    for j, part in enumerate(("momentum", "poisson", "gradients", "other", "total")):
        rr = [r for r in rows if r["part"] == part]
        ax.loglog([r["bytes_per_cell_step"] for r in rr], [r["us_per_cell_step"] for r in rr], "os^vD"[j],
                  color=f"C{j}", label=part, ms=8 if part == "total" else 6)
    xb = np.logspace(2, 5, 10)
    bwt = bw2 if ctx.threads >= 2 else bw1
    ax.loglog(xb, 1e6 * xb / bwt, "k-", label=f"bandwidth bound {bwt / 1e9:.1f} GB/s ({ctx.threads} thr triad)")
    ax.loglog(xb, 3e6 * xb / bwt, "k--", label="3x the bound")
    ax.set_xlabel("bytes moved per cell-step (array model)")
    ax.set_ylabel("measured us per cell-step")
    ax.set_title("distance to the memory-bandwidth limit")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(ctx.out / "roofline.png", dpi=120)
    p.close(fig)
    ctx.summary["roofline"] = rows
    return "\n".join([
        f"Streaming bandwidth (numba triad a = b + s c, 3 x 160 MB, best of 5, interleaved 1/2 threads twice): "
        f"{bw1 / 1e9:.2f} GB/s on 1 thread, {bw2 / 1e9:.2f} GB/s on 2 threads (ratio {bw2 / bw1:.2f}). "
        f"Bound used: the {ctx.threads}-thread figure (the solver runs with numba threads = {ctx.threads}; scipy "
        f"sparse and pyamg are single-threaded).",
        "Bytes per cell-step: a model of the arrays each kernel reads and writes (`bytes_model` in run_all.py: SpMV "
        "12 nnz + 20 n bytes; BiCGSTAB 2 SpMV + ~13 vector passes per iteration, times the measured iterations; CG + "
        "V-cycle ~8 SpMV x operator complexity per iteration; LSQ gradients; ~30 face and ~40 cell arrays for the "
        "rest). It is a lower bound on traffic (no cache misses on gathers, no temporaries).", "",
        "![roofline](roofline.png)", "",
        md_table(rows, ["cells", "part", "bytes_per_cell_step", "us_per_cell_step", "bound_us_per_cell_step",
                        "x_above_bound", "achieved_GBs"])])


# ----------------------------------------------------------------------------- 5. stability
def classify_run(s, dt, nsteps, E0):
    """Run nsteps by the driver loop; return (class, step reached, detail): the first failure
    (a step's exception, or a check after it) ends the run."""
    import warnings

    def check(drv):
        i = drv.sim.last_info
        if not (np.all(np.isfinite(s.u)) and np.all(np.isfinite(s.p))):
            return "NaN/Inf in u or p", ""
        E = s.kinetic_energy()
        if E > 1.05 * E0:
            return "energy growth (>5 %)", f"E/E0 = {E / E0:.3g}"
        if i.momentum_residual > 1e-6:
            return "momentum solve not converged", f"res {i.momentum_residual:.2g}"
        if i.poisson_residual > 1e-6:
            return "Poisson not converged", f"res {i.poisson_residual:.2g}"
        return None

    from ufvm.driver import Driver
    from ufvm.stepper import FlowStepper, StepTimer

    stop, timer = StopUnless(check), StepTimer()  # timer.wall: the steps completed
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            Driver(FlowStepper(s), [timer, stop], n_steps=nsteps, dt=dt).run()
    except FloatingPointError as e:
        return "floating-point error", len(timer.wall), repr(e)[:80]
    except Exception as e:  # noqa: BLE001
        return f"exception {type(e).__name__}", len(timer.wall), repr(e)[:80]
    if stop.result is not None:
        return stop.result
    return "stable", nsteps, ""


#: failure classes of the fluid-CFL map and their colours in the chart (section 5)
STABILITY_COLORS = {"stable": "C2", "bounded but wrong (L2 error > 50 %)": "C0", "NaN/Inf in u or p": "k",
                    "energy growth (>5 %)": "C3", "Poisson not converged": "C1", "momentum solve not converged": "C4"}
#: the (mesh kind, nu) rows of the fluid-CFL map
STABILITY_KEYS = [(k, nu) for k in ("hex", "prism", "tet") for nu in (0.0, 0.01)]


def stability_fluid(ctx):
    """(a) fluid CFL, inviscid and viscous TG: one classified run per (kind, nu, CFL)."""
    from ufvm.flow.initial import taylor_green
    from ufvm.flow.verification import tg_mesh

    rows = []
    cfls = (0.5, 1, 2, 4, 8) if ctx.quick else (0.25, 0.5, 1, 1.5, 2, 3, 4, 6, 8, 16)
    for kind, N in [("hex", 24), ("prism", 24), ("tet", 12)]:
        m = tg_mesh(N, kind)
        for nu in (0.0, 0.01):
            for cfl in cfls:
                s = tg_solver(m, nu)
                dt = cfl / s.cfl(1.0)
                E0 = s.kinetic_energy()
                nst = 40 if ctx.quick else 80
                cls, k, det = classify_run(s, dt, nst, E0)
                err = float("nan")
                if cls == "stable":
                    ue, _ = taylor_green(U=1.0, nu=nu, t=s.t)(m.cell_centroid)
                    err = rel_l2_uv(s.u, ue, m.cell_volume)
                    if err > 0.5:
                        cls = "bounded but wrong (L2 error > 50 %)"
                rows.append({"test": "fluid_cfl", "kind": kind, "N": N, "nu": nu, "cfl": cfl, "dt": dt, "steps": nst,
                             "result": cls, "failed_at_step": k if cls != "stable" else None, "detail": det,
                             "l2_error_u": err})
        print(f"  stability fluid {kind}: " + " ".join(f"{r['cfl']}:{r['result'][:6]}" for r in rows if r.get("kind") == kind), flush=True)
    return rows


def bubble_substep_limits(d, phys):
    """(b) for one bubble diameter ``d``: its terminal rise in quiescent water (200 response
    times), then the largest stable fixed RK3 sub-step and the largest stable adaptive ``cfl``
    (bisection, 22 halvings each; stable: 400 sub-steps at 1.001 u_t end within 1e-3 u_t)."""
    from ufvm import constants as C
    from ufvm.analytic.flows import Quiescent
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.bubbles.forces import response_time

    def terminal(d):
        c = BubbleCloud.create([[0, 0, 0]], [0, 0, 0], d=d, rho=C.RHO_AIR)
        tau = response_time(d, C.RHO_AIR, phys)
        bubble_run(c, Quiescent(), 200 * tau)
        return c.u[0, 1]

    ut = terminal(d)
    tau_b = response_time(d, C.RHO_AIR, phys)

    def stable_fixed(ratio, ut=ut, tau_b=tau_b, d=d):
        c = BubbleCloud.create([[0, 0, 0]], [0, ut * 1.001, 0], d=d, rho=C.RHO_AIR)
        dt = ratio * tau_b
        with np.errstate(all="ignore"):
            bubble_run(c, Quiescent(), 400 * dt, dt_b=dt, scheme="rk3")
        return bool(np.isfinite(c.u).all() and abs(c.u[0, 1] - ut) < 1e-3 * ut)

    def stable_adaptive(cfl, ut=ut, tau_b=tau_b, d=d):
        c = BubbleCloud.create([[0, 0, 0]], [0, ut * 1.001, 0], d=d, rho=C.RHO_AIR)
        with np.errstate(all="ignore"):
            nsub = bubble_run(c, Quiescent(), 400 * tau_b, cfl=cfl, scheme="rk3").infos[0]
        return bool(np.isfinite(c.u).all() and abs(c.u[0, 1] - ut) < 1e-3 * ut), int(nsub[0])

    lo, hi = 0.01, 4.0
    for _ in range(22):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable_fixed(mid) else (lo, mid)
    lo2, hi2 = 0.05, 8.0
    for _ in range(22):
        mid = 0.5 * (lo2 + hi2)
        lo2, hi2 = (mid, hi2) if stable_adaptive(mid)[0] else (lo2, mid)
    ok_def, nsub = stable_adaptive(0.5)
    re = C.RHO_WATER * ut * d / C.MU_WATER
    tau_eff = tau_b / (1 + 0.15 * 1.687 * re ** 0.687)
    return {"d_um": d * 1e6, "u_t": ut, "Re_t": re, "tau_b": tau_b, "tau_eff": tau_eff,
            "rk3_fixed_max_dt_over_tau_b": lo, "rk3_fixed_max_dt_over_tau_eff": lo * tau_b / tau_eff,
            "adaptive_max_cfl": lo2, "adaptive_default_cfl": 0.5, "adaptive_default_stable": ok_def,
            "adaptive_safety_factor": lo2 / 0.5, "paper_dtb_over_tau_b": 2e-6 / tau_b}


def stability_bubble(ctx):
    """(b) the bubble sub-step limits over the diameters."""
    from ufvm.bubbles.forces import BubblePhysics

    phys = BubblePhysics()
    diams = (100e-6, 300e-6, 500e-6, 900e-6, 1300e-6) if ctx.quick else (50e-6, 100e-6, 200e-6, 300e-6, 500e-6, 700e-6, 900e-6, 1100e-6, 1300e-6, 2000e-6)
    return [bubble_substep_limits(d, phys) for d in diams]


def stability_coupling():
    """(c) volumetric coupling failure map: one bubble or 8 in one cell of a uniform periodic hex
    box (h = 1), per kernel width sigma/h and diameter d_b/h: theta() returns or raises."""
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.coupling import make_coupling
    from ufvm.coupling.kernel import KernelWidthError
    from ufvm.errors import VolumeFractionError
    from ufvm.mesh.generate import box

    h = 1.0
    mb = box(16, 16, 16, (0, 0, 0), (16 * h, 16 * h, 16 * h), periodic="xyz", kind="hex")
    cmap = []
    for width in (0.3, 0.4, 0.5, 0.75, 1.0, 1.5, 2.0):
        cp = make_coupling("volumetric", mb, width=width, unit="cells")
        for db in (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0):
            for nb_ in (1, 8):
                rng = np.random.default_rng(2)
                x = np.array([8.3, 8.4, 8.45]) * h + (rng.uniform(-0.5, 0.5, (nb_, 3)) * h if nb_ > 1 else 0.0)
                x = np.atleast_2d(x)
                cl = BubbleCloud.create(x, d=db * h, rho=1.2)
                try:
                    th = cp.theta(cl, x=cl.x)
                    res, tmin = "ok", float(th.min())
                except KernelWidthError:
                    res, tmin = "KernelWidthError", float("nan")
                except VolumeFractionError as e:
                    res, tmin = "VolumeFractionError", float(getattr(e, "value", float("nan")) or float("nan"))
                except Exception as e:  # noqa: BLE001
                    res, tmin = f"exception {type(e).__name__}", float("nan")
                cmap.append({"sigma_over_h": width, "d_over_h": db, "bubbles_in_one_cell": nb_, "result": res,
                             "theta_min": tmin, "bubble_fraction_one_cell": nb_ * np.pi / 6 * db ** 3})
    return cmap


def stability_plot(path, rows, bub, cmap):
    """The three maps side by side: fluid CFL classes, bubble sub-step limits, coupling outcomes."""
    p = plt()
    fig, axs = p.subplots(1, 3, figsize=(15, 4.5))
    ax = axs[0]
    colors = STABILITY_COLORS
    for j, (k, nu) in enumerate(STABILITY_KEYS):
        for r in [r for r in rows if r["kind"] == k and r["nu"] == nu]:
            ax.scatter(r["cfl"], j, color=colors.get(r["result"], "C5"), s=50)
    for lab, c in colors.items():
        ax.scatter([], [], color=c, label=lab)
    ax.set_xscale("log")
    ax.set_yticks(range(len(STABILITY_KEYS)), [f"{k} nu={nu}" for k, nu in STABILITY_KEYS])
    ax.set_xlabel("fluid CFL (solver's definition)")
    ax.set_title("TG: stable / failure class")
    ax.legend(fontsize=6)
    ax = axs[1]
    tb = [b["tau_b"] for b in bub]
    ax.loglog(tb, [b["rk3_fixed_max_dt_over_tau_b"] * b["tau_b"] for b in bub], "o-", label="RK3 fixed: largest stable dt_b")
    ax.loglog(tb, [b["adaptive_max_cfl"] * b["tau_eff"] for b in bub], "s--", label="adaptive: largest stable cfl x tau_eff")
    ax.loglog(tb, [0.5 * b["tau_eff"] for b in bub], "^:", label="adaptive default 0.5 tau_eff")
    ax.loglog(tb, [2e-6] * len(tb), "k-", lw=0.8, label="paper dt_b = 2e-6 s")
    ax.fill_between(tb, [b["rk3_fixed_max_dt_over_tau_b"] * b["tau_b"] for b in bub], [1] * len(tb), color="C3", alpha=0.1)
    ax.set_xlabel("bubble response time tau_b [s]")
    ax.set_ylabel("sub-step [s]")
    ax.set_title("bubble sub-step stability (quiescent, terminal rise)")
    ax.legend(fontsize=6)
    ax = axs[2]
    cc = {"ok": "C2", "KernelWidthError": "C1", "VolumeFractionError": "C3"}
    for r in cmap:
        off = -0.03 if r["bubbles_in_one_cell"] == 1 else 0.03
        ax.scatter(r["d_over_h"] + off, r["sigma_over_h"], color=cc.get(r["result"], "k"),
                   marker="o" if r["bubbles_in_one_cell"] == 1 else "x", s=40)
    for lab, c in cc.items():
        ax.scatter([], [], color=c, label=lab)
    ax.scatter([], [], color="gray", marker="o", label="1 bubble")
    ax.scatter([], [], color="gray", marker="x", label="8 bubbles within 1 cell")
    ax.set_xlabel("d_b / h")
    ax.set_ylabel("sigma / h")
    ax.set_title("volumetric coupling (theta_min 0.5, min sigma 0.5 h)")
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    p.close(fig)


def stability_limits(rows):
    """Per (kind, nu): the largest stable CFL and the first failure (its class and step)."""
    lim = []
    for k, nu in STABILITY_KEYS:
        rr = sorted([r for r in rows if r["kind"] == k and r["nu"] == nu], key=lambda r: r["cfl"])
        st = [r["cfl"] for r in rr if r["result"] == "stable"]
        first_fail = next((r for r in rr if r["result"] != "stable"), None)
        lim.append({"kind": k, "nu": nu, "largest_stable_cfl": max(st) if st else None,
                    "first_failure_cfl": first_fail["cfl"] if first_fail else None,
                    "failure": first_fail["result"] if first_fail else "none in range",
                    "at_step": first_fail["failed_at_step"] if first_fail else None})
    return lim


def stability_text(ctx, lim, bub, cmap):
    """Section 5 of REPORT.md."""
    cm = {}
    for r in cmap:
        cm.setdefault(r["result"], 0)
        cm[r["result"]] += 1
    return "\n".join([
        "(a) Taylor-Green (nu = 0: inviscid, nu = 0.01) at increasing CFL; "
        f"{40 if ctx.quick else 80} steps; a run is classified by the first of: exception, NaN/Inf, kinetic energy "
        "> 1.05 E0 (TG energy can only decay), momentum or Poisson residual > 1e-6.", "",
        md_table(lim, ["kind", "nu", "largest_stable_cfl", "first_failure_cfl", "failure", "at_step"]), "",
        "(b) Bubble sub-step: a bubble at 1.001 u_t in quiescent water, 400 sub-steps; bisection of the largest fixed "
        "RK3 dt_b and of the largest adaptive `cfl` (dt_b = cfl tau_eff, default 0.5).", "",
        md_table(bub, ["d_um", "Re_t", "tau_b", "rk3_fixed_max_dt_over_tau_b", "rk3_fixed_max_dt_over_tau_eff",
                       "adaptive_max_cfl", "adaptive_safety_factor", "adaptive_default_stable", "paper_dtb_over_tau_b"]), "",
        "(c) Volumetric coupling on a uniform periodic hex box (h = 1): one bubble, or 8 bubbles scattered within one "
        "cell, for sigma/h and d_b/h; `theta()` either returns or raises KernelWidthError (sigma < 0.5 h) or "
        f"VolumeFractionError (Theta_l < 0.5). Outcome counts: {cm}. Full map: stability_coupling.csv.", "",
        "![stability](stability.png)"])


def sec_stability(ctx):
    rows = stability_fluid(ctx)
    bub = stability_bubble(ctx)
    write_csv(ctx.out / "stability_bubble.csv", bub)
    cmap = stability_coupling()
    write_csv(ctx.out / "stability_fluid.csv", rows)
    write_csv(ctx.out / "stability_coupling.csv", cmap)
    stability_plot(ctx.out / "stability.png", rows, bub, cmap)
    lim = stability_limits(rows)
    ctx.summary["cfl_limits"] = lim
    ctx.summary["bubble_stab"] = bub
    return stability_text(ctx, lim, bub, cmap)


# ----------------------------------------------------------------------------- 6. threads
def sec_threads(ctx):
    import numba

    from ufvm.mesh.generate import box

    maxth = numba.config.NUMBA_NUM_THREADS
    rows = []
    dims = (46, 46, 46) if ctx.quick else (68, 68, 68)
    m = box(*dims, (0, 0, 0), (2 * np.pi,) * 3, periodic="xyz", kind="hex")
    dt = 0.25 * 2 * np.pi / dims[0]
    ns = 3
    old = numba.get_num_threads()
    res = {}
    try:
        for rep in range(2):
            for th in (1, min(2, maxth)):
                numba.set_num_threads(th)
                s = tg_solver(m, 0.01)
                flow_steps(s, 1, dt)  # warm-up (also compiles for this thread count)
                acc = flow_steps(s, ns, dt).timings()  # the driver loop
                res.setdefault(th, []).append((s.u.copy(), s.p.copy(), s.uN.copy()))
                rows.append({"threads": th, "rep": rep, "cells": m.n_cells,
                             **{f"{k}_s_per_step": v / ns for k, v in acc.items()}, "load": load()})
        # bubbles: 10k bubbles in numba analytic driver (parallel above 256)
        from ufvm.analytic.flows import GaussianVortex
        from ufvm.bubbles.cloud import BubbleCloud

        flow = GaussianVortex(gamma0=0.04)
        rng = np.random.default_rng(0)
        nb_ = 2000
        r = flow.rc * np.sqrt(rng.uniform(0.01, 4.0, nb_))
        tha = rng.uniform(0, 2 * np.pi, nb_)
        x0 = np.stack([flow.center[0] + r * np.cos(tha), flow.center[1] + r * np.sin(tha), np.zeros(nb_)], 1)
        bres = {}
        for rep in range(2):
            for th in (1, min(2, maxth)):
                numba.set_num_threads(th)
                c = BubbleCloud.create(x0, flow.velocity(x0), d=900e-6, rho=1.2)
                bubble_run(c, flow, 1e-4)  # warm-up
                c = BubbleCloud.create(x0, flow.velocity(x0), d=900e-6, rho=1.2)
                wall = bubble_run(c, flow, 0.02).wall_s  # one 0.02 s interval by the driver loop
                rows.append({"threads": th, "rep": rep, "bench": f"bubbles {nb_} analytic 0.02 s",
                             "total_s_per_step": wall, "load": load()})
                bres.setdefault(th, []).append(c.x.copy())
    finally:
        numba.set_num_threads(old)
    write_csv(ctx.out / "threads.csv", rows)
    flow_rows = [r for r in rows if "bench" not in r]
    t1 = np.mean([r["total_s_per_step"] for r in flow_rows if r["threads"] == 1])
    t2 = np.mean([r["total_s_per_step"] for r in flow_rows if r["threads"] == 2])
    parts = {k: np.mean([r[f"{k}_s_per_step"] for r in flow_rows if r["threads"] == 1]) /
             np.mean([r[f"{k}_s_per_step"] for r in flow_rows if r["threads"] == 2]) for k in ("momentum", "poisson", "gradients")}
    b1 = np.mean([r["total_s_per_step"] for r in rows if "bench" in r and r["threads"] == 1])
    b2 = np.mean([r["total_s_per_step"] for r in rows if "bench" in r and r["threads"] == 2])
    same = all(np.array_equal(a, b) for a, b in zip(res[1][0], res[2][0])) if 2 in res else None
    same_rep = all(np.array_equal(a, b) for a, b in zip(res[1][0], res[1][1]))
    bsame = bool(np.array_equal(bres[1][0], bres[2][0])) if 2 in bres else None
    ctx.summary["threads"] = {"flow_speedup": t1 / t2, "parts": parts, "bitwise": same, "bubble_speedup": b1 / b2,
                              "bubble_bitwise": bsame}
    return "\n".join([
        f"TG on a {dims[0]}^3 hex box ({m.n_cells} cells), {ns} steps after a warm-up, numba threads 1 and 2 "
        "interleaved (1, 2, 1, 2); and 2000 bubbles in the Gaussian vortex (all-numba analytic driver, parallel above "
        "256 bubbles), 0.02 s.",
        "",
        f"* flow step speed-up 2 threads / 1 thread: **{t1 / t2:.2f}x** (momentum {parts['momentum']:.2f}x, Poisson "
        f"{parts['poisson']:.2f}x, gradients {parts['gradients']:.2f}x); bitwise identical u, p, u_N after the steps: "
        f"**{same}** (1-thread run repeated: {same_rep})",
        f"* bubbles speed-up: **{b1 / b2:.2f}x**; bitwise identical positions: **{bsame}**",
        "",
        md_table(rows, ["threads", "rep", "bench", "total_s_per_step", "momentum_s_per_step", "poisson_s_per_step",
                        "gradients_s_per_step", "load"])])


# ----------------------------------------------------------------------------- 7. scene
#: the Table I case of the scene section (section 7)
SCENE_CASE = 10


def scene_direct(flow, d, t_end, window):
    """A bubble of diameter ``d`` released at r = r_c with the liquid velocity, integrated
    directly in the analytic ``flow`` to ``t_end`` (after a short compile run); (wall seconds,
    mean settling radius over [window, t_end] / r_c)."""
    from ufvm import constants as C
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.bubbles.direct import run_direct

    rc = C.GAUSS_RC
    x0 = np.asarray(flow.point(rc, 0.0))[None]
    run_direct(flow, BubbleCloud.create(x0, flow.velocity(x0), d=d, rho=C.RHO_AIR), t_end=0.01, dt_b=None, record_dt=0.01)
    cl = BubbleCloud.create(x0, flow.velocity(x0), d=d, rho=C.RHO_AIR)
    t0 = time.perf_counter()
    tr = run_direct(flow, cl, t_end=t_end, dt_b=None, record_dt=0.01)
    el = time.perf_counter() - t0
    sel = tr.t >= window - 1e-9
    xm = tr.x[sel, 0, :2].mean(0) - np.asarray(flow.center)[:2]
    return el, float(np.hypot(*xm) / rc)


def scene_stored(gdir, stems, case, gamma0):
    """The first stored Fig 3 run (results/gaussian_vortex/STEM.csv, .json) of ``case``:
    (its CSV row, its meta, the stem, its wall seconds then), or Nones."""
    for stem in stems:
        f = gdir / f"{stem}.csv"
        if f.exists():
            try:
                meta = json.loads((gdir / f"{stem}.json").read_text())
            except Exception:
                meta = {}
            with f.open() as fh:
                for r in csv.DictReader(fh):
                    if int(r["case"]) == case:
                        run = [x for x in meta.get("runs", []) if abs(float(x.get("gamma", -1)) - gamma0) < 1e-12]
                        return r, meta, stem, (run[0].get("wall_s") if run else None)
    return None, {}, None, None


def scene_mesh_row(ctx, nz, stems, gamma0, nsteps_full):
    """One-way coupling on the 64 x 64 x ``nz`` mesh: the cost per step now (by the driver
    loop) times the 1.9 s run's steps; the answer from the stored runs ``stems``."""
    from ufvm import constants as C
    from ufvm.flow import FlowSolver
    from ufvm.mesh.generate import box

    rc = C.GAUSS_RC
    L = 0.5 * C.GAUSS_DOMAIN[0] * rc
    m = box(64, 64, nz, (-L, -L, 0.0), (L, L, C.GAUSS_DOMAIN[2] * rc * nz / 4), periodic="xyz", kind="hex")
    s = FlowSolver(m, C.RHO_WATER, C.MU_WATER, {})
    s.set_initial("gaussian", gamma0=gamma0)
    flow_steps(s, 1, C.GAUSS_DT)  # warm-up
    ns = 3 if ctx.quick else 8
    per = flow_steps(s, ns, C.GAUSS_DT).wall_s / ns  # the driver loop
    r = {"model": f"one-way NS, 64x64x{nz} mesh, 1.9 s (flow cost; bubbles < 1 %)", "cells": m.n_cells,
         "s_per_step": per, "wall_s": per * nsteps_full, "steps": nsteps_full}
    got, meta, stem, wall_then = scene_stored(ROOT / "results" / "gaussian_vortex", stems, SCENE_CASE, gamma0)
    if got:
        r["rs_over_rc"] = float(got["rs_dem"])
        r["theory_rs_over_rc"] = float(got["rs_thmeas"])
        r["stored_run_wall_s"] = wall_then
        r["source"] = (f"cost: this run ({ns} steps x {nsteps_full}); answer: results/gaussian_vortex/{stem}.csv, run at "
                       f"commit {str(meta.get('run_commit', '?')).split(' ')[0]} (not this commit), its wall "
                       f"{fmt(wall_then)} s then; theory: eqs 19-23 in the fitted (spread) vortex")
    else:
        r["source"] = f"cost: this run ({ns} steps x {nsteps_full}); answer: no stored run"
    return r


def scene_text(rows, d, gamma0, nsteps_full):
    """Section 7 of REPORT.md."""
    from ufvm import constants as C

    return "\n".join([
        f"Table I case {SCENE_CASE} (d_b = {d * 1e6:.0f} um, Gamma_0 = {gamma0}), released at r = r_c with the liquid velocity; "
        "settling radius r_s / r_c. Mesh rows: FlowSolver one-way on the 64 x 64 x 1 and 64 x 64 x 4 boxes, dt = "
        f"{C.GAUSS_DT} s, 1.9 s = {nsteps_full} steps; their cost is this run's s/step x steps (the bubble tracking is "
        "< 1 % of a step, section 2), their answer the stored Fig 3 runs.", "",
        md_table(rows, ["model", "cells", "wall_s", "cost_vs_lamb_oseen_direct", "rs_over_rc", "theory_rs_over_rc", "source"]), "",
        "The steady analytic vortex answers the theory's question (r_s of eqs 19-23) exactly; the NS runs answer a "
        "different one (the vortex spreads viscously, r_c -> 1.035 r_c by 1.85 s, so the bubble settles further out). "
        "The spreading analytic vortex (Lamb-Oseen) integrated directly reproduces the NS answer at a cost thousands of "
        "times smaller; the 3D mesh adds nothing for this planar one-way flow but ~4x the cells."])


def sec_scene(ctx):
    from ufvm import constants as C
    from ufvm.analytic.flows import GaussianVortex, LambOseenVortex
    from ufvm.analytic.settling import settling_location

    d, gamma0, _ = C.TABLE_I[SCENE_CASE]
    rc = C.GAUSS_RC
    rows = []
    gv = GaussianVortex(gamma0=gamma0)
    # (1) steady analytic vortex (the paper's theory setting), (2) the viscously spreading Gaussian
    # (Lamb-Oseen, the NS vortex's analytic decay), both over the NS runs' window
    el, rs = scene_direct(gv, d, 3.0, 2.9)
    rows.append({"model": "analytic steady Gaussian (direct, adaptive RK3), 3 s, mean [2.9, 3] s", "cells": 0,
                 "wall_s": el, "rs_over_rc": rs, "theory_rs_over_rc": settling_location(gv, d).r_s / rc,
                 "source": "this run; theory: eqs 19-23, steady vortex"})
    lo = LambOseenVortex(gamma0=gamma0)  # water: nu = mu_l / rho_l
    el, rs = scene_direct(lo, d, 1.9, 1.8)
    rows.append({"model": "analytic spreading Gaussian (Lamb-Oseen, direct), 1.9 s, mean [1.8, 1.9] s", "cells": 0,
                 "wall_s": el, "rs_over_rc": rs, "source": "this run"})
    # (3, 4) one-way coupling on the meshes: cost per step now; answers from results/gaussian_vortex
    nsteps_full = int(round(1.9 / C.GAUSS_DT))
    for nz, stems in ((1, ("fig3", "fig3_adaptive_4ad7a57")), (4, ("fig3_64x4",))):
        rows.append(scene_mesh_row(ctx, nz, stems, gamma0, nsteps_full))
    write_csv(ctx.out / "scene.csv", rows)
    base = rows[1]["wall_s"]
    for r in rows:
        r["cost_vs_lamb_oseen_direct"] = r["wall_s"] / base
    ctx.summary["scene"] = rows
    return scene_text(rows, d, gamma0, nsteps_full)


# ----------------------------------------------------------------------------- 8, 9. Pareto
def sec_pareto_rankine(ctx):
    from benchmarks import pareto_rankine

    md, summ = pareto_rankine.run(ctx.out, quick=ctx.quick, work=ctx.work, command=getattr(ctx, "commands", {}).get("pareto_rankine"),
                                  from_csv=getattr(ctx, "from_csv", False))
    ctx.summary["pareto_rankine"] = summ
    return md


def sec_pareto_settling(ctx):
    from benchmarks import pareto_settling

    md, summ = pareto_settling.run(ctx.out, quick=ctx.quick, command=getattr(ctx, "commands", {}).get("pareto_settling"),
                                   from_csv=getattr(ctx, "from_csv", False))
    ctx.summary["pareto_settling"] = summ
    return md


# ----------------------------------------------------------------------------- main
class Ctx:
    pass


def parse_args(argv=None):
    """(the parser, the parsed options, the argument list after a leading "--")."""
    ap = argparse.ArgumentParser(description="ufvm benchmark suite")
    ap.add_argument("--quick", action="store_true", help="small sizes (a few minutes)")
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma list of " + ",".join(SECTIONS))
    ap.add_argument("--threads", type=int, default=1, help="numba threads for all but the thread section (default 1)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    ap.add_argument("--from-csv", action="store_true",
                    help="pareto_rankine / pareto_settling only: no runs, re-render their charts and REPORT sections "
                         "from the CSVs in --out (the measuring run's command, commit and load are kept)")
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--"]:  # `ufvm bench -- --quick` (the CLI's REMAINDER needs the "--" before options)
        argv = argv[1:]
    return ap, ap.parse_args(argv), argv


def make_ctx(args):
    """The run's context: options, numba threads (set here), output and work folders."""
    import numba

    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    ctx = Ctx()
    ctx.quick = args.quick
    ctx.from_csv = args.from_csv
    ctx.threads = numba.get_num_threads()
    ctx.out = args.out
    ctx.out.mkdir(parents=True, exist_ok=True)
    ctx.work = Path(os.environ.get("UFVM_BENCH_WORK", "/tmp/ufvm_bench"))
    ctx.work.mkdir(parents=True, exist_ok=True)
    ctx.summary = {}
    return ctx


def selected_sections(ap, args):
    """The sections of ``--only``, checked (an argparse error names the unknown ones)."""
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in only if s not in SECTIONS]
    if bad:
        ap.error(f"unknown section(s) {bad}; choose from {','.join(SECTIONS)}")
    if args.from_csv and not set(only) <= {"pareto_rankine", "pareto_settling"}:
        ap.error("--from-csv needs --only with pareto_rankine and/or pareto_settling")
    return only


def run_header(ctx, quick):
    """REPORT.md's and meta.json's header at the start: commit, machine, threads, load."""
    import numba

    head = {"commit": commit(), "ufvm_modified_vs_commit": dirty(), "machine": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(), "python": platform.python_version(), "numba_threads": ctx.threads,
            "numba_threads_max": numba.config.NUMBA_NUM_THREADS, "quick": quick, "load_start": os.getloadavg(),
            "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}
    try:
        cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
        head["cpu"] = cpu
    except Exception:
        pass
    return head


def run_sections(ctx, only):
    """Each section in turn, guarded (a failure becomes its text); (texts, (seconds, load
    before, load after) per section)."""
    parts = {}
    timing = {}
    for name in only:
        fn = globals()["sec_" + name]
        print(f"[{name}] load {load():.1f}", flush=True)
        t0 = time.perf_counter()
        la = load()
        try:
            parts[name] = fn(ctx)
        except Exception:  # noqa: BLE001
            parts[name] = "**FAILED**\n\n```\n" + traceback.format_exc()[-3000:] + "\n```"
            print(traceback.format_exc(), flush=True)
        timing[name] = (time.perf_counter() - t0, la, load())
        print(f"[{name}] {timing[name][0]:.1f} s", flush=True)
    return parts, timing


def write_outputs(ctx, head, parts, timing, only, from_csv):
    """REPORT.md and meta.json: written anew after a run of every section, else the sections
    run merged into the existing ones (meta.json's entries of the others kept)."""
    partial = set(only) != set(SECTIONS) and (ctx.out / "REPORT.md").exists()
    sections = {k: {"seconds": v[0], "load_before": v[1], "load_after": v[2]} for k, v in timing.items()}
    if partial and from_csv:
        merge_report(ctx, head, parts, timing, note=False)
    elif partial:
        merge_report(ctx, head, parts, timing)
        try:
            meta = json.loads((ctx.out / "meta.json").read_text())
        except Exception:  # noqa: BLE001
            meta = {}
        meta.setdefault("sections", {})
        for k, v in sections.items():
            meta["sections"][k] = {**v, "run": {x: head[x] for x in ("command", "commit", "started_utc", "finished_utc",
                                                                     "load_start", "load_end", "quick")}}
        (ctx.out / "meta.json").write_text(json.dumps(meta, indent=2, default=str))
    else:
        write_report(ctx, head, parts, timing)
        (ctx.out / "meta.json").write_text(json.dumps({**head, "sections": sections}, indent=2, default=str))


def main(argv=None):
    ap, args, argv = parse_args(argv)
    ctx = make_ctx(args)
    only = selected_sections(ap, args)
    cmd = "python benchmarks/run_all.py" + (" " + " ".join(argv) if argv else "")
    ctx.commands = {name: cmd for name in only}
    head = run_header(ctx, args.quick)
    parts, timing = run_sections(ctx, only)
    head["load_end"] = os.getloadavg()
    head["finished_utc"] = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    head["command"] = cmd
    write_outputs(ctx, head, parts, timing, only, args.from_csv)
    print(f"wrote {ctx.out / 'REPORT.md'}")
    return 0


TITLES = {"tg": "1. Taylor-Green: error vs wall time, ufvm and icoFoam", "scaling": "2. Cost per cell-step vs cell count",
          "poisson": "3. Pressure solve: AMG preconditioners vs Jacobi-CG", "roofline": "4. Distance to the bandwidth bound",
          "stability": "5. Stability maps", "threads": "6. Serial vs 2-thread numba",
          "scene": "7. Model no more than a scene needs: Gaussian-vortex settling",
          "pareto_rankine": "8. Rankine vortex: error vs wall time, ufvm and icoFoam",
          "pareto_settling": "9. Gaussian-vortex settling location: error vs wall time",
          "best": "10. Against icoFoam at its best, threads, memory, cold start, bubbles (issue 18)"}


def _goals_tg(S) -> list[str]:
    """Section 1's goal: time per cell-step against icoFoam's at equal error."""
    out = []
    if not S.get("tg_pairs"):
        return out
    pr = S["tg_pairs"]
    rat = [p["time_ratio_wall"] for p in pr]
    er = [p["err_ratio"] for p in pr]
    big = [p for p in pr if p["cells"] >= 4000] or pr
    out.append(f"* time per cell-step <= icoFoam's (same mesh, dt, 1 core) at equal or better error: ufvm/icoFoam "
               f"wall time per cell-step {min(rat):.2f}-{max(rat):.2f}x (median {np.median(rat):.2f}; >= 4k cells: "
               f"median {np.median([p['time_ratio_wall'] for p in big]):.2f}x; CPU time of the loops, >= 4k cells: "
               f"{min(p['time_ratio_cpu'] for p in big if p['time_ratio_cpu']):.2f}-{max(p['time_ratio_cpu'] for p in big if p['time_ratio_cpu']):.2f}x, median "
               f"{np.median([p['time_ratio_cpu'] for p in big if p['time_ratio_cpu']]):.2f}x); error ratio "
               f"{min(er):.2f}-{max(er):.2f} (median {np.median(er):.2f}). "
               f"Met (wall) on {sum(1 for p in pr if p['time_ratio_wall'] <= 1 and p['err_ratio'] <= 1)}/{len(pr)} settings, "
               f"(CPU, >= 4k cells) on {sum(1 for p in big if (p['time_ratio_cpu'] or 9) <= 1 and p['err_ratio'] <= 1)}/{len(big)}.")
    return out


def _goals_scaling(S) -> list[str]:
    """Section 2's goals: the Poisson share, the bubble share, the flatness of the cost."""
    out = []
    if "scaling" not in S:
        return out
    sc = S["scaling"]
    fr = [r["poisson_fraction"] for r in sc]
    bf = [r["bubble_fraction"] for r in sc]
    ba = [r["bubble_advance_fraction"] for r in sc]
    out.append(f"* Poisson <= 40 % of a step: {min(fr) * 100:.0f}-{max(fr) * 100:.0f} % over "
               f"{sc[0]['cells']:.0e}-{sc[-1]['cells']:.0e} cells ({'met' if max(fr) <= 0.4 else 'NOT met'}).")
    if all("bubble_dense_fields_us_cs" in r for r in sc):
        out.append(f"* bubble tracking <= 1 % of a step for 8 bubbles: local sampler levels + RK3 + tracking "
                   f"{min(bf) * 100:.2g}-{max(bf) * 100:.2g} % of a step over {sc[0]['cells']:.0e}-{sc[-1]['cells']:.0e} "
                   f"cells ({'met' if max(bf) <= 0.01 else 'NOT met'}; the advance alone {min(ba) * 100:.2g}-"
                   f"{max(ba) * 100:.2g} %).")
    else:  # a CSV written before the local levels (dense interp_fields() pass)
        out.append(f"* bubble tracking <= 1 % of a step for 8 bubbles: the RK3+tracking of 8 bubbles is "
                   f"{min(ba) * 100:.2g}-{max(ba) * 100:.2g} %; with the interp_fields() the coupled loop computed for "
                   f"them {min(bf) * 100:.2g}-{max(bf) * 100:.2g} % ({'met' if max(bf) <= 0.01 else 'NOT met'}).")
    out.append(f"* cost per cell-step flat within 1.5x: max/min = {S['flatness']:.2f} over "
               f"{sc[0]['cells']:.0e}-{sc[-1]['cells']:.0e} cells including the 2D 1e4 box, {S['flatness3d']:.2f} over "
               f"the 3D boxes ({'met' if S['flatness3d'] <= 1.5 else 'NOT met'} for 3D; "
               f"largest mesh run: {sc[-1]['cells']} cells).")
    return out


def _goals_roofline(S) -> list[str]:
    """Section 4's goal: the distance to the memory-bandwidth bound."""
    out = []
    if "roofline" not in S:
        return out
    tot = [r for r in S["roofline"] if r["part"] == "total"]
    xs = [r["x_above_bound"] for r in tot]
    out.append(f"* within 3x of the memory-bandwidth bound: the step takes {min(xs):.1f}-{max(xs):.1f}x the "
               f"modelled bound ({'met' if max(xs) <= 3 else 'NOT met'}); per part in roofline.csv.")
    return out


def _goals_best(S) -> list[str]:
    """Section 10's goals (issue 18): GAMG ratio, threads, Poisson share, bandwidth floor, memory, cold start, bubbles."""
    out = []
    if "best" not in S:
        return out
    B = S["best"]
    pr = B["pairs"]
    g = [p for p in pr if p.get("wall_ratio_GAMG")]
    if g:
        w = [p["wall_ratio_GAMG"] for p in g]
        c = [p["cpu_ratio_GAMG"] for p in g if p.get("cpu_ratio_GAMG")]
        w2 = [p["wall_ratio_GAMG_2th"] for p in g if p.get("wall_ratio_GAMG_2th")]
        ok = sum(1 for p in g if p["wall_ratio_GAMG"] <= 0.5 and p["err_ratio_GAMG"] <= 1)
        out.append(f"* wall per cell-step <= 0.5x icoFoam-GAMG at equal or lower error (issue 18): ufvm 1 thread / GAMG "
                   f"wall {min(w):.2f}-{max(w):.2f}x, CPU {min(c):.2f}-{max(c):.2f}x" + (f", ufvm 2 threads / GAMG wall {min(w2):.2f}-{max(w2):.2f}x" if w2 else "")
                   + f"; met on {ok}/{len(g)} settings (" + ", ".join(f"{p['setting']} {p['wall_ratio_GAMG']:.2f}" for p in g) + ").")
    big = max(pr, key=lambda p: p["cells"]) if pr else None
    if big and big.get("speedup_2threads"):
        out.append(f"* 2-thread speed-up >= 1.7x on the largest box ({big['cells']} cells): {big['speedup_2threads']:.2f}x "
                   f"({'met' if big['speedup_2threads'] >= 1.7 else 'NOT met'}; triad 2/1 threads {B['bw'][2] / B['bw'][1]:.2f}x).")
    if pr:
        sh = [p["poisson_share"] for p in pr]
        out.append(f"* Poisson <= 35 % of a step: {min(sh) * 100:.0f}-{max(sh) * 100:.0f} % over the settings of section 10 "
                   f"({'met' if max(sh) <= 0.35 else 'NOT met'}).")
        xf = [p["x_floor"] for p in pr if p.get("x_floor")]
        if xf:
            out.append(f"* <= 1.5x the bandwidth floor: {min(xf):.2f}-{max(xf):.2f}x on the 3D boxes, 1 thread "
                       f"({'met' if max(xf) <= 1.5 else 'NOT met'}; floor = bytes model / 1-thread triad).")
    m = B["memory"]
    if m.get("peak_kB_per_cell"):
        out.append(f"* peak memory <= 1.5 kB/cell at {m['cells']:.0e} cells: {m['peak_kB_per_cell']:.2f} kB/cell "
                   f"(above the interpreter {m['peak_above_interpreter_kB_per_cell']:.2f}; "
                   f"{'met' if m['peak_kB_per_cell'] <= 1.5 else 'NOT met'}; icoFoam {m.get('icofoam_peak_kB_per_cell', float('nan')):.2f}).")
    cs = B["cold"]
    if "compile_overhead_s" in cs:
        out.append(f"* cold first run: compilation {cs['compile_overhead_s']:.1f} s beyond a warm run; `ufvm warmup` "
                   f"(documented one-time step with progress) {cs['warmup_s']:.1f} s, the run after it "
                   f"{cs['after_warmup_overhead_s']:+.1f} s vs warm ({'met through the one-time step' if cs['after_warmup_overhead_s'] <= 3 else 'NOT met'}).")
    for r in B["bubbles"]:
        out.append(f"* bubbles <= 2 us per bubble-step at 1e4 ({r['coupling']}): {r['us_per_bubble_step']:.2f} us "
                   f"({'met' if r['us_per_bubble_step'] <= 2 else 'NOT met'}).")
    return out


def _goals_threads(S) -> list[str]:
    """Section 6's goal line: 2 threads against 1, bitwise equality."""
    out = []
    if "threads" not in S:
        return out
    t = S["threads"]
    out.append(f"* 2 threads vs 1: flow step {t['flow_speedup']:.2f}x, bubbles {t['bubble_speedup']:.2f}x; "
               f"bitwise identical: flow {t['bitwise']}, bubbles {t['bubble_bitwise']}.")
    return out


#: the goal lines of each section, in REPORT.md's order
GOALS = (_goals_tg, _goals_scaling, _goals_roofline, _goals_best, _goals_threads)


def goals(ctx):
    """The Goals section of REPORT.md: the lines of every section in ``ctx.summary``."""
    return "\n".join(line for g in GOALS for line in g(ctx.summary))


def split_report(text: str) -> tuple[list[str], dict[str, str]]:
    """(lines before the first section, {section name: its body}) of a REPORT.md; "Goals" is a
    section named "goals"; section names from TITLES (unknown headings are kept under their title)."""
    by_title = {v: k for k, v in TITLES.items()}
    head, secs, cur, buf = [], {}, None, []
    for line in text.splitlines():
        if line.startswith("## "):
            if cur is not None:
                secs[cur] = "\n".join(buf).strip("\n")
            t = line[3:].strip()
            cur = "goals" if t == "Goals" else by_title.get(t, t)
            buf = []
        elif cur is None:
            head.append(line)
        else:
            buf.append(line)
    if cur is not None:
        secs[cur] = "\n".join(buf).strip("\n")
    return head, secs


def merge_report(ctx, head, parts, timing, note=True):
    """REPORT.md with the sections in ``parts`` replaced (or added, in SECTIONS order) and every other
    section, the header and the goals kept from the existing REPORT.md; a line in the header records
    the partial run."""
    path = ctx.out / "REPORT.md"
    old_head, secs = split_report(path.read_text())
    g = goals(ctx)
    if g:  # goal lines of the sections that ran replace the old lines that start the same way
        old_g = secs.get("goals", "").splitlines()
        new_g = g.splitlines()
        keys = [ln.split(":")[0] for ln in new_g]
        secs["goals"] = "\n".join([ln for ln in old_g if ln.split(":")[0] not in keys and ln.strip()] + new_g)
    for k, v in parts.items():
        secs[k] = v
    line = (f"* re-run {head['started_utc']}-{head['finished_utc'][11:]} UTC: sections {', '.join(parts)} "
            f"(`{head['command']}`, commit `{head['commit']}`, load {tuple(round(x, 2) for x in head['load_start'])} -> "
            f"{tuple(round(x, 2) for x in head['load_end'])}, " +
            ", ".join(f"{k} {v[0]:.0f} s" for k, v in timing.items()) + "); the other sections are from the run above")

    def superseded(ln):  # an older re-run note of no more than the sections run now
        if not ln.startswith("* re-run ") or "sections " not in ln:
            return False
        return set(ln.split("sections ", 1)[1].split(" (`")[0].split(", ")) <= set(parts)

    hl = [ln for ln in old_head if not (note and superseded(ln))]
    while hl and not hl[-1].strip():
        hl.pop()
    L = hl + ([line, ""] if note else [""])
    order = ["goals"] + [k for k in SECTIONS if k in secs] + [k for k in secs if k not in SECTIONS and k != "goals"]
    for k in order:
        if k not in secs:
            continue
        title = "Goals" if k == "goals" else TITLES.get(k, k)
        L += [f"## {title}", "", secs[k], ""]
    path.write_text("\n".join(L))


def write_report(ctx, head, parts, timing):
    L = ["# ufvm benchmarks", "",
         f"`python benchmarks/run_all.py{' --quick' if head['quick'] else ''}` (also `ufvm bench{' -- --quick' if head['quick'] else ''}`), "
         f"started {head['started_utc']} UTC, finished {head['finished_utc']} UTC.", "",
         f"* commit `{head['commit']}`" + (" (ufvm/ had uncommitted changes by other engineers at run time)"
                                           if head["ufvm_modified_vs_commit"] else ""),
         f"* machine: {head.get('cpu', head['machine'])}, {head['cpu_count']} logical CPUs, Python {head['python']}",
         f"* numba threads: {head['numba_threads']} (of {head['numba_threads_max']}) for every section but 6; BLAS 1 thread",
         f"* load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in head['load_start'])}, at end "
         f"{tuple(round(x, 2) for x in head['load_end'])}: the machine is shared; absolute times are inflated, compare "
         f"the ratios (every comparison was measured in this run, interleaved).",
         "", "Per-section wall time and 1-min load before/after: " +
         ", ".join(f"{k} {v[0]:.0f} s ({v[1]:.1f}/{v[2]:.1f})" for k, v in timing.items()), "",
         "## Goals", "", goals(ctx) or "(no goal sections run)", ""]
    for name, txt in parts.items():
        L += [f"## {TITLES[name]}", "", txt, ""]
    (ctx.out / "REPORT.md").write_text("\n".join(L))


if __name__ == "__main__":
    sys.exit(main())
