"""Issue 18's measurements: ufvm against icoFoam at its best (GAMG) and with PCG, 1 and 2
numba threads, Poisson share, bandwidth floor, peak memory per cell, cold start, bubbles.

    python benchmarks/run_all.py --only best       (section 10 of REPORT.md)
    python benchmarks/bench_issue18.py [--quick]   (the same, printed; CSVs in --out)

Every setting runs its codes back to back per repetition, interleaved: ufvm 1 thread, icoFoam
GAMG, ufvm 2 threads, icoFoam PCG, then the next repetition.  Same meshes for both codes where
icoFoam reads gmsh (2D: benchmarks/openfoam/tg_mesh.py; 3D: the same gmsh box for icoFoam,
ufvm's own generator for ufvm: the same hexahedra, numbered differently), same dt, same
number of steps, icoFoam writing only the end.  ufvm's time is the sum of its steps' wall and
CPU times, taken by the driver loop (ufvm.driver.Driver through ufvm.stepper.run_steps on a
FlowStepper, or on the Simulation for the bubbles; the mesh and the solver set-up are outside
it, reported apart); icoFoam's wall is its process (mesh reading
included: ~0.1 s on 16k cells, seconds on 1e6) and its CPU time the loop's ExecutionTime.
Tolerances: icoFoam p 1e-8 absolute (relTol 0) with GAMG (GaussSeidel smoother) or PCG+DIC, U
1e-10; ufvm Poisson 1e-10 relative, momentum 1e-12 relative (its defaults: ufvm1, ufvm2), and
tolerance-matched (ufvm1m: Poisson 1e-8, momentum 1e-10, 1 thread).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if not __package__:  # run as a file (python benchmarks/X.py): the checkout's root importable, for the benchmarks package
    sys.path.insert(0, str(ROOT))

PERIODIC = ["xmin:xmax", "ymin:ymax", "zmin:zmax"]


def _load():
    return os.getloadavg()[0]


def settings(quick: bool):
    """(label, kind, N, nz, dt, steps): 2D TG at dt 0.01 to t = 0.5, 3D boxes at CFL 0.25."""
    L = 2 * np.pi
    two_d = [("2D TG hex 128^2", "hex", 128, None, 0.01, 50), ("2D TG prisms N=128", "prism", 128, None, 0.01, 50),
             ("2D TG tets N=32", "tet", 32, None, 0.01, 50)]
    three_d = [("3D hex box 22^3", "hex", 22, 22, 0.25 * L / 22, 20), ("3D hex box 46^3", "hex", 46, 46, 0.25 * L / 46, 10),
               ("3D hex box 100^3", "hex", 100, 100, 0.25 * L / 100, 5)]
    if quick:
        return [("2D TG hex 32^2", "hex", 32, None, 0.01, 20), ("3D hex box 16^3", "hex", 16, 16, 0.25 * L / 16, 5)]
    return two_d + three_d


def _ufvm_run(mesh, dt, steps, threads, nu=0.01, **kw):
    import numba

    from ufvm.flow import FlowSolver
    from ufvm.flow.initial import taylor_green
    from ufvm.stepper import FlowStepper, run_steps

    old = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        t0 = time.perf_counter()
        s = FlowSolver(mesh, 1.0, nu, {}, **kw)
        s.set_initial("taylor_green", U=1.0, nu=nu)
        setup = time.perf_counter() - t0
        timer = run_steps(FlowStepper(s), steps, dt)  # the driver loop; wall and CPU time of each step
    finally:
        numba.set_num_threads(old)
    wall, cpu = timer.wall_s, timer.cpu_s
    acc = timer.timings(("momentum", "poisson", "gradients"))
    its = [i.poisson_iterations for i in timer.infos]
    ue, _ = taylor_green(U=1.0, nu=nu, t=s.t)(mesh.cell_centroid)
    d = (s.u[:, :2] - ue[:, :2]) ** 2
    err = float(np.sqrt(np.sum(d.sum(1) * mesh.cell_volume) / np.sum((ue[:, :2] ** 2).sum(1) * mesh.cell_volume)))
    n = mesh.n_cells
    return {"wall_s": wall, "cpu_s": cpu, "setup_s": setup, "us_cs": 1e6 * wall / (n * steps),
            "us_cs_cpu": 1e6 * cpu / (n * steps), "l2_error_u": err, "poisson_share": acc["poisson"] / wall,
            "momentum_share": acc["momentum"] / wall, "poisson_its": float(np.mean(its)), "solver": s, "info": timer.infos[-1]}


def icofoam_best(work: Path, quick: bool = False, reps: int = 2, log=print) -> list[dict]:
    from benchmarks.openfoam import icofoam
    from benchmarks.openfoam.tg_mesh import build

    import ufvm.mesh
    from ufvm.mesh.generate import box

    have_of = icofoam.available()
    rows = []
    for label, kind, N, nz, dt, steps in settings(quick):
        L = 2 * np.pi
        t0 = time.perf_counter()
        b = build(N, kind, work / f"best_{kind}{N}_{nz}", nz=nz) if have_of or nz is None else None
        if nz is None:
            mesh = ufvm.mesh.load(b["msh41"], periodic=PERIODIC, cache=False)
        else:
            mesh = box(N, N, nz, (0, 0, 0), (L, L, L * nz / N), periodic="xyz", kind=kind)
        t_mesh = time.perf_counter() - t0
        nrep = 1 if mesh.n_cells > 5e5 else reps
        for rep in range(nrep):
            for code in ("ufvm1", "GAMG", "ufvm2", "PCG", "ufvm1m"):
                row = {"setting": label, "kind": kind, "cells": mesh.n_cells, "dt": dt, "steps": steps, "rep": rep,
                       "code": code, "load": _load()}
                if code.startswith("ufvm"):
                    # ufvm1m: tolerances matched to icoFoam's (p 1e-8, U 1e-10; ufvm's are relative 2-norms,
                    # OpenFOAM's normalised L1 residuals), the defaults 1e-10 / 1e-12 otherwise
                    kw = dict(poisson_tol=1e-8, momentum_tol=1e-10) if code == "ufvm1m" else {}
                    r = _ufvm_run(mesh, dt, steps, 2 if code == "ufvm2" else 1, **kw)
                    s, info = r.pop("solver"), r.pop("info")
                    row.update(r)
                    if code == "ufvm1" and rep == 0 and nz is not None:
                        from benchmarks.run_all import bytes_model

                        row["bytes_per_cell_step"] = bytes_model(s, info, r["poisson_its"])["total"]
                    del s
                elif have_of:
                    try:
                        o = icofoam.run_taylor_green(b["msh22"], dt=dt, t_end=dt * steps, nu=0.01, p_tol=1e-8, n_threads=1,
                                                     workdir=str(work / f"best_of_{kind}{N}_{nz}_{code}"),
                                                     p_solver=code, z_bc="cyclic" if nz is not None else "auto")
                        row.update({"wall_s": o["wall_s"], "cpu_s": o["loop_cpu_s"],
                                    "us_cs": 1e6 * o["wall_s"] / (o["cells"] * o["steps"]),
                                    "us_cs_cpu": 1e6 * o["time_per_cell_step_cpu"], "l2_error_u": o["l2_error_u"],
                                    "p_its_per_step": o["p_iterations_per_step"], "of_cells": o["cells"]})
                    except Exception as e:  # noqa: BLE001
                        row["error"] = repr(e)[:300]
                else:
                    row["error"] = "icoFoam not available"
                rows.append(row)
                log(f"  best {label} rep {rep} {code}: " + (f"{row['us_cs']:.3f} us/cell-step (cpu {row['us_cs_cpu']:.3f}), "
                                                           f"err {row['l2_error_u']:.3g}" if "us_cs" in row else row.get("error", "")),
                    flush=True)
        rows.append({"setting": label, "code": "mesh", "cells": mesh.n_cells, "wall_s": t_mesh, "dt": dt,
                     "msh22": str(b["msh22"]) if b else None, "three_d": nz is not None})
    return rows


def pairs(rows: list[dict]) -> list[dict]:
    """Per setting: best (min over repetitions) of each code, ratios to GAMG and PCG."""
    out = []
    for label in dict.fromkeys(r["setting"] for r in rows):
        rr = [r for r in rows if r["setting"] == label and "us_cs" in r]
        best = {}
        for code in ("ufvm1", "ufvm2", "GAMG", "PCG", "ufvm1m"):
            c = [r for r in rr if r["code"] == code]
            if c:
                best[code] = min(c, key=lambda r: r["us_cs"])
        if "ufvm1" not in best:
            continue
        u, u2 = best["ufvm1"], best.get("ufvm2")
        row = {"setting": label, "cells": u["cells"], "steps": u["steps"], "ufvm_us_cs": u["us_cs"],
               "ufvm_us_cs_cpu": u["us_cs_cpu"], "ufvm_err": u["l2_error_u"], "poisson_share": u["poisson_share"],
               "poisson_its": u["poisson_its"], "ufvm2_us_cs": u2["us_cs"] if u2 else None,
               "speedup_2threads": u["us_cs"] / u2["us_cs"] if u2 else None}
        um = best.get("ufvm1m")
        if um:
            row.update(ufvm_matched_us_cs=um["us_cs"], ufvm_matched_err=um["l2_error_u"], matched_poisson_its=um["poisson_its"])
        for code in ("GAMG", "PCG"):
            o = best.get(code)
            if o:
                row[f"{code}_us_cs"] = o["us_cs"]
                row[f"{code}_us_cs_cpu"] = o["us_cs_cpu"]
                row[f"{code}_err"] = o["l2_error_u"]
                row[f"wall_ratio_{code}"] = u["us_cs"] / o["us_cs"]
                row[f"cpu_ratio_{code}"] = u["us_cs_cpu"] / o["us_cs_cpu"] if o["us_cs_cpu"] else None
                row[f"wall_ratio_{code}_2th"] = u2["us_cs"] / o["us_cs"] if u2 else None
                row[f"err_ratio_{code}"] = u["l2_error_u"] / o["l2_error_u"]
                if um:
                    row[f"wall_ratio_{code}_matched"] = um["us_cs"] / o["us_cs"]
        bm = [r.get("bytes_per_cell_step") for r in rr if r.get("bytes_per_cell_step")]
        if bm:
            row["bytes_per_cell_step"] = bm[0]
        out.append(row)
    return out


# ------------------------------------------------------------------------ peak memory
_MEM = r'''
import sys, json, dataclasses, numpy as np
def st(k):
    return int(open("/proc/self/status").read().split(k + ":")[1].split()[0]) * 1024
def reset_hwm():
    try:
        open("/proc/self/clear_refs", "w").write("5")  # VmHWM := VmRSS (Linux)
        return True
    except OSError:
        return False
n = int(sys.argv[1]); kind = sys.argv[2] if len(sys.argv) > 2 else "hex"; nz = int(sys.argv[3]) if len(sys.argv) > 3 else n
from ufvm.flow import FlowSolver
from ufvm.mesh.generate import box
from ufvm.stepper import FlowStepper, run_steps
import threadpoolctl  # what the driver loop imports, loaded before the resident-memory marks
L = 2 * np.pi
r0 = st("VmRSS")
m = box(n, n, nz, (0, 0, 0), (L, L, L * nz / n), periodic="xyz", kind=kind)
nc = m.n_cells
out = {"cells": nc, "kind": kind, "base_rss": r0, "after_mesh_rss": st("VmRSS"), "after_mesh_hwm": st("VmHWM")}
s = FlowSolver(m, 1.0, 0.01, {})
s.set_initial("taylor_green", nu=0.01)
out.update(after_setup_rss=st("VmRSS"), after_setup_hwm=st("VmHWM"), poisson_bytes=s.poisson.memory_bytes())
# the arrays each part holds (numpy nbytes, every buffer counted once, in this order)
seen = set()
def held(objs):
    tot = 0
    for v in objs:
        if isinstance(v, np.ndarray):
            b = v
            while isinstance(b.base, np.ndarray):
                b = b.base
            if id(b) not in seen:
                seen.add(id(b))
                tot += b.nbytes
    return tot
parts = {"mesh": held(getattr(m, f.name) for f in dataclasses.fields(m)), "geometry": held(vars(s.geom).values()),
         "matrix_pattern": held(vars(s.pattern).values()), "poisson_matrix": held((s.lap.data, s.lap.indices, s.lap.indptr))}
# the rest of what the Poisson solver holds (its fine matrix's indices are the pattern's)
parts["poisson_hierarchy"] = s.poisson.memory_bytes() - sum(a.nbytes for a in (s.lap.data, s.lap.indices, s.lap.indptr))
P = s.poisson
for lvl in P.ml.levels:
    for k in ("A", "P", "R"):
        M = getattr(lvl, k, None)
        if M is not None:
            held((M.data, M.indices, M.indptr))
for L_ in P._lv:
    held((L_.dinv, L_.b, L_.x, L_.r, L_.d, L_.dn, L_.res))
held((P._z, P._q, P._dcg, P._r))
parts["solver_state"] = held(vars(s).values())
out["held_bytes"] = parts
hwm = st("VmHWM")
can = reset_hwm()
r_before = st("VmRSS")
run_steps(FlowStepper(s), 3, 0.25 * L / n)  # the driver loop
out["step_peak_over_held"] = st("VmHWM") - r_before if can else None
out.update(after_steps_rss=st("VmRSS"), peak_hwm=max(st("VmHWM"), hwm))
print(json.dumps(out))
'''


def peak_memory(n: int = 100, kind: str = "hex", nz: int | None = None) -> dict:
    """Peak resident memory of a fresh process: an n^3 (n x n x nz) periodic box of ``kind``
    cells (1e6 hexahedra at n = 100), FlowSolver, 3 steps; the arrays each part holds (numpy
    nbytes) and the steps' peak above them (VmHWM reset before the steps)."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    args = [str(n), kind] + ([str(nz)] if nz else [])
    r = subprocess.run([sys.executable, "-c", _MEM] + args, capture_output=True, text=True, env=env, cwd=ROOT)
    if r.returncode:
        return {"error": r.stderr[-500:]}
    d = json.loads(r.stdout.strip().splitlines()[-1])
    nc = d["cells"]
    d["peak_kB_per_cell"] = d["peak_hwm"] / nc / 1e3
    d["peak_above_interpreter_kB_per_cell"] = (d["peak_hwm"] - d["base_rss"]) / nc / 1e3
    d["mesh_held_kB_per_cell"] = (d["after_mesh_rss"] - d["base_rss"]) / nc / 1e3
    d["mesh_peak_kB_per_cell"] = (d["after_mesh_hwm"] - d["base_rss"]) / nc / 1e3
    d["solver_held_kB_per_cell"] = (d["after_setup_rss"] - d["after_mesh_rss"]) / nc / 1e3
    d["steps_rss_kB_per_cell"] = (d["after_steps_rss"] - d["base_rss"]) / nc / 1e3
    d["poisson_kB_per_cell"] = d["poisson_bytes"] / nc / 1e3
    d["held_B_per_cell"] = {k: v / nc for k, v in d["held_bytes"].items()}
    if d.get("step_peak_over_held") is not None:
        d["step_peak_over_held_B_per_cell"] = d["step_peak_over_held"] / nc
    return d


def icofoam_memory(msh22: Path, work: Path, dt: float) -> dict:
    """Peak resident memory of icoFoam on the same 1e6 box (GNU time's maximum RSS)."""
    from benchmarks.openfoam import icofoam

    if not icofoam.available() or not Path("/usr/bin/time").exists():
        return {}
    case = icofoam.setup_case(msh22, work, dt, 2 * dt, 0.01, 1e-8, z_bc="cyclic", p_solver="GAMG")
    env = icofoam.foam_env()
    r = subprocess.run(["/usr/bin/time", "-v", "icoFoam"], cwd=case["workdir"], capture_output=True, text=True, env=env)
    for ln in r.stderr.splitlines():
        if "Maximum resident set size" in ln:
            kb = int(ln.split(":")[1])
            return {"icofoam_peak_kB_per_cell": kb * 1024 / case["cells"] / 1e3, "cells": case["cells"]}
    return {}


# ------------------------------------------------------------------------ cold start
def cold_start(work: Path) -> dict:
    """The default case (cases/gaussian_vortex/case.toml, README, shortened to 20 steps) in fresh processes:
    an empty numba cache (cold), ``ufvm warmup`` into another empty cache then the run, and a
    warm run (the cache filled)."""
    import shutil

    case = ROOT / "cases" / "gaussian_vortex" / "case.toml"
    out = {}

    def run(cmd, cache):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), NUMBA_NUM_THREADS="1")
        t = time.perf_counter()
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
        return time.perf_counter() - t, r

    short = ["--set", "time.end=0.008", "--overwrite", "-q"]
    c1, c2 = work / "numba_cold", work / "numba_warmup"
    for c in (c1, c2):
        shutil.rmtree(c, ignore_errors=True)
        c.mkdir(parents=True)
    ufvm = [sys.executable, "-m", "ufvm"]
    out["cold_run_s"], r = run(ufvm + ["run", str(case), "--out", str(work / "cold_run")] + short, c1)
    out["cold_rc"] = r.returncode
    out["cold_notice"] = "warmup" in (r.stderr + r.stdout)
    out["warm_run_s"], r = run(ufvm + ["run", str(case), "--out", str(work / "warm_run")] + short, c1)
    out["warmup_s"], r = run(ufvm + ["warmup"], c2)
    out["warmup_lines"] = sum(1 for ln in r.stderr.splitlines() if "ufvm warmup [" in ln)
    out["after_warmup_run_s"], r = run(ufvm + ["run", str(case), "--out", str(work / "after_warmup_run")] + short, c2)
    out["warm_run2_s"], r = run(ufvm + ["run", str(case), "--out", str(work / "warm_run2")] + short, c1)
    w = min(out["warm_run_s"], out["warm_run2_s"])
    out["compile_overhead_s"] = out["cold_run_s"] - w
    out["after_warmup_overhead_s"] = out["after_warmup_run_s"] - w
    return out


# ------------------------------------------------------------------------ bubbles
def bubble_cost(n_bub: int = 10000, steps: int = 6) -> list[dict]:
    """us per bubble-step (a bubble advanced over one fluid step, coupling included) in the
    coupled loop of the default Gaussian vortex case (64 x 64 x 4), 1 thread."""
    import numba

    from benchmarks import bench_bubbles as BB
    from ufvm.driver import Driver
    from ufvm.loop import Simulation
    from ufvm.stepper import run_steps

    rows = []
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        for coupling in ("one-way", "two-way"):
            case = BB._step_case(coupling, n_bub, None)
            sim = Simulation(case, bubble_levels="local")
            dt = case["time"]["dt"]
            Driver(sim, [], n_steps=2, dt=dt).run()  # warm-up, by the driver loop
            tm = sim.stats["timings"]
            b0, f0 = tm["bubbles"] + tm["coupling"], tm["flow_total"]
            w = run_steps(sim, steps, dt).wall_s  # the driver loop; the sum of its step walls
            b = tm["bubbles"] + tm["coupling"] - b0
            rows.append({"coupling": coupling, "bubbles": n_bub, "active": int((sim.cloud.status == 0).sum()),
                         "cells": sim.mesh.n_cells, "step_s": w / steps, "bubble_s": b / steps,
                         "flow_s": (tm["flow_total"] - f0) / steps, "us_per_bubble_step": 1e6 * b / steps / n_bub,
                         "load": _load()})
    finally:
        numba.set_num_threads(old)
    return rows


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("/tmp/ufvm_issue18"))
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    rows = icofoam_best(a.out, a.quick, reps=1 if a.quick else 2)
    for p in pairs(rows):
        print(p)
    print(bubble_cost(1000 if a.quick else 10000))
    print(peak_memory(20 if a.quick else 100))
    print(cold_start(a.out))


if __name__ == "__main__":
    main()
