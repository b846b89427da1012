"""Rankine vortex: L2 velocity error against wall time (issue #7, Pareto chart 2), ufvm and icoFoam.

    python benchmarks/pareto_rankine.py [--quick] [--no-openfoam] [--out DIR]
    python benchmarks/run_all.py --only pareto_rankine [--quick]     (same, plus its REPORT.md section)

Case: paper section III B, Table III, Fig. 5; the set-up of cases/rankine/study.toml (its mesh
loader is imported): clockwise Rankine vortex (eq. 24, Gamma = 1.91511 m^2/s, r_c = 9.486 mm,
water) in a disc of radius 5 r_c with a no-slip wall, periodic in z, Delaunay prisms
(meshes/rankine.py levels tiny 59^2 x 2, small 118^2 x 3, medium 236^2 x 4), started from eq. 24
(velocity) and eq. 25 (pressure).  Error: sqrt(sum_c V_c |u_h - u_model|^2 / sum V) / u_max of the
horizontal velocity at t_end against the Rankine model (the definition of cases/rankine/study.toml's "error"), u_max =
Gamma / (2 pi r_c) = 32.1 m/s.

Sweep: every level (plus 168^2 x 3 between small and medium) x every Courant number (dt = CFL h / u_max, h = sqrt(disc area / triangles),
rounded so that t_end is a whole number of steps), CFL 2, 1, 0.5.  t_end = 2.5e-4 s (1/8 of a
core revolution, half of cases/rankine/study.toml's 5e-4 s) so that the full sweep with icoFoam fits ~15
minutes on the shared 2-core machine (medium: 1.5 s per ufvm step, ~4 s per icoFoam step there);
CFL 0.25 is left out for the same reason (CFL 1 -> 0.5 changes the error by < 1 %).

icoFoam (OpenFOAM v1912, benchmarks/openfoam/icofoam.py helpers): the same gmsh mesh through
gmshToFoam, z periodic (cyclic) through createPatch, wall noSlip, p zeroGradient; the initial
U and p (eq. 25 / rho) are written as nonuniform internalFields at the cell centres (no setFields
needed); Euler, PISO 2 correctors, 0 non-orthogonal correctors, linear schemes, p tol 1e-8 and U tol
1e-10 (normalised residuals, relTol 0): the Taylor-Green harness settings (section 1 of REPORT.md)
except two solvers: p by GAMG (Gauss-Seidel smoother) instead of PCG+DIC, which needed 430
iterations per step already on tiny and grows with the mesh (medium would not fit), and U by
PBiCGStab+DILU instead of smoothSolver/symGaussSeidel, which diverged (residual 1e80) on small at
CFL 1: with central convection at cell Peclet ~1e4 the momentum matrix is not diagonally dominant
above a Courant number of about 1.  The mesh is converted once per level and copied for every dt.  Wall time: ufvm = its steps (the driver loop, ufvm.stepper.run_steps: the sum of its per-step walls; setup in setup_s), icoFoam = the
icoFoam process (its ~0.1 s start-up and field I/O included); both run back to back per setting
on 1 core, under the same load.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if not __package__:  # run as a file (python benchmarks/X.py): the checkout's root importable, for the benchmarks package
    sys.path.insert(0, str(ROOT))
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
import ufvm  # noqa: E402,F401  (before numpy: pins BLAS to one thread)
import numpy as np  # noqa: E402

FULL = dict(levels=("tiny", "small", "168x3", "medium"), cfls=(2.0, 1.0, 0.5), t_end=2.5e-4)
QUICK = dict(levels=("tiny", "small"), cfls=(1.0, 0.5), t_end=2.5e-4)
LEVELS_CHEAPEST = (0.03, 0.02, 0.015, 0.01)
MESH_CACHE = os.environ.get("UFVM_RANKINE_MESH_CACHE", "/tmp/ufvm-rankine-meshes")
P_TOL, U_TOL = 1e-8, 1e-10
U_SOLVER = "solver PBiCGStab; preconditioner DILU;"
P_SOLVER = os.environ.get("UFVM_RANKINE_OF_PSOLVER", "GAMG")  # PCG+DIC: 430 its/step on tiny, grows with h^-1


# ----------------------------------------------------------------------------- helpers
def git_commit() -> str:
    from ufvm.provenance import git_commit as _gc

    return _gc(root=ROOT)


def load1() -> float:
    return float(os.getloadavg()[0])


def u_max() -> float:
    from ufvm import constants as C

    return C.RANKINE_GAMMA / (2 * math.pi * C.RANKINE_RC)


def l2_error(u, xyz, vol) -> float:
    """The cases/rankine/study.toml "error": volume-weighted L2 of the horizontal velocity vs eq. 24, / u_max."""
    from ufvm.analytic.flows import RankineVortex

    ue = RankineVortex(sense=-1.0).velocity(np.asarray(xyz), 0.0)
    d = (np.asarray(u)[:, :2] - ue[:, :2])
    return float(np.sqrt(np.sum((d * d).sum(1) * vol) / np.sum(vol)) / u_max())


def mesh_and_h(level: str):
    """(Mesh, h, path of the .msh) of a Rankine level: the shipped .msh, or the one built into
    MESH_CACHE (meshes/rankine.py)."""
    from ufvm.mesh.library import rankine as R

    from ufvm.mesh import load

    p = ROOT / "meshes" / f"rankine-{level}.msh"
    if not p.exists():
        p = Path(MESH_CACHE) / f"rankine-{level}.msh"
        if not p.exists():
            p.parent.mkdir(parents=True, exist_ok=True)
            R.build(level, p)
    m = load(p, periodic=R.PERIODIC)
    nz = R.parse_res(level)[1]
    h = float(np.sqrt(np.pi * R.R**2 / (m.n_cells / nz)))
    return m, h, p


def steps_for(cfl: float, h: float, t_end: float) -> tuple[int, float]:
    nst = int(math.ceil(t_end / (cfl * h / u_max()) - 1e-9))
    return nst, t_end / nst


# ----------------------------------------------------------------------------- ufvm
class Finite:
    """A driver-loop plugin: after each step, a non-finite Poisson residual or velocity (every
    ``stride``-th cell) ends the run with ``ok = False``."""

    def __init__(self, stride: int = 1):
        self.stride = stride
        self.ok = True

    def after_step(self, drv):
        info, u = drv.sim.last_info, drv.sim.solver.u
        if not (np.isfinite(info.poisson_residual) and np.all(np.isfinite(u[:: self.stride]))):
            self.ok = False
            drv.stop("non-finite Poisson residual or velocity")


def run_ufvm(mesh, dt: float, nst: int) -> dict:
    from ufvm import constants as C
    from ufvm.flow import FlowSolver
    from ufvm.stepper import FlowStepper, run_steps

    t0 = time.perf_counter()
    s = FlowSolver(mesh, C.RANKINE_RHO_L, C.MU_WATER, {"wall": "wall"})
    s.set_initial("rankine", sense=-1.0)
    setup = time.perf_counter() - t0
    finite = Finite(stride=max(1, mesh.n_cells // 1000))
    timer = run_steps(FlowStepper(s), nst, dt, [finite])  # the driver loop; wall and CPU time of its steps
    pits = [i.poisson_iterations for i in timer.infos]
    ok = finite.ok
    wall, cpu = timer.wall_s, timer.cpu_s
    err = l2_error(s.u, mesh.cell_centroid, mesh.cell_volume) if ok and np.all(np.isfinite(s.u)) else float("nan")
    return {"l2_error": err, "wall_s": wall, "loop_cpu_s": cpu, "setup_s": setup, "t_final": s.t,
            "cfl_measured": s.cfl(dt), "p_it_per_step": float(np.mean(pits)) if pits else None}


# ----------------------------------------------------------------------------- icoFoam
def _createpatch(lz: float) -> str:
    from benchmarks.openfoam import icofoam as F

    return F.HEADER.format(cls="dictionary", obj="createPatchDict") + f"""
matchTolerance 1e-4;
pointSync      false;
patches
(
    {{ name cyc_zmin; patchInfo {{ type cyclic; neighbourPatch cyc_zmax; transform translational; separationVector (0 0 {lz!r}); }} constructFrom patches; patches (zmin); }}
    {{ name cyc_zmax; patchInfo {{ type cyclic; neighbourPatch cyc_zmin; transform translational; separationVector (0 0 {-lz!r}); }} constructFrom patches; patches (zmax); }}
);
"""


BOUNDARY_U = '    wall     { type noSlip; }\n    "cyc_.*" { type cyclic; }\n'
BOUNDARY_P = '    wall     { type zeroGradient; }\n    "cyc_.*" { type cyclic; }\n'


def of_prepare(msh: Path, workdir: Path) -> dict:
    """Convert a Rankine gmsh mesh once: polyMesh + cell centres/volumes + initial U, p in ``workdir``."""
    from benchmarks.openfoam import icofoam as F
    from ufvm.mesh.library import rankine as R
    from ufvm import constants as C
    from ufvm.analytic.flows import RankineVortex

    workdir = Path(workdir).resolve()
    if workdir.exists():
        shutil.rmtree(workdir)
    for d in ("system", "constant", "0"):
        (workdir / d).mkdir(parents=True)
    t0 = time.perf_counter()
    msh22 = F._ensure_msh22(msh, workdir)
    nu = C.MU_WATER / C.RANKINE_RHO_L
    (workdir / "system" / "controlDict").write_text(F._controldict(1e-5, 1e-5, 1))
    (workdir / "system" / "fvSchemes").write_text(F._fvschemes("Euler"))
    # the harness's U smoother (symGaussSeidel) diverges here: central convection at cell Peclet ~1e4 makes the
    # momentum matrix lose diagonal dominance above max Courant ~1 (small, CFL 1: residual 1e80); PBiCGStab+DILU
    fvs = F._fvsolution(P_TOL, P_SOLVER, U_TOL, 2, 0).replace("solver smoothSolver; smoother symGaussSeidel;",
                                                                U_SOLVER)
    (workdir / "system" / "fvSolution").write_text(fvs)
    (workdir / "system" / "createPatchDict").write_text(_createpatch(R.LZ))
    (workdir / "constant" / "transportProperties").write_text(
        F.HEADER.format(cls="dictionary", obj="transportProperties") + f"\nnu              [0 2 -1 0 0 0 0] {nu!r};\n")
    F.run_foam(["gmshToFoam", str(msh22)], workdir, "gmshToFoam")
    F.run_foam(["createPatch", "-overwrite"], workdir, "createPatch")
    F.run_foam(["postProcess", "-funcs", "(writeCellCentres writeCellVolumes)", "-time", "0"], workdir, "postProcess")
    Cc = F.read_internal_field(workdir / "0" / "C")
    V = F.read_internal_field(workdir / "0" / "V")
    for f in ("C", "V"):
        shutil.move(workdir / "0" / f, workdir / "constant" / f"cell{f}")
    fl = RankineVortex(sense=-1.0)
    F.write_field(workdir / "0" / "U", "U", fl.velocity(Cc, 0.0), "[0 1 -1 0 0 0 0]", BOUNDARY_U)
    F.write_field(workdir / "0" / "p", "p", fl.pressure(Cc) / C.RANKINE_RHO_L, "[0 2 -2 0 0 0 0]", BOUNDARY_P)
    return {"dir": workdir, "C": Cc, "V": V, "cells": int(Cc.shape[0]), "convert_s": time.perf_counter() - t0}


def run_icofoam(base: dict, dt: float, nst: int, workdir: Path) -> dict:
    from benchmarks.openfoam import icofoam as F

    workdir = Path(workdir).resolve()
    if workdir.exists():
        shutil.rmtree(workdir)
    t0 = time.perf_counter()
    shutil.copytree(base["dir"], workdir, ignore=shutil.ignore_patterns("log.*", "*_v22.msh"))
    t_end = nst * dt
    (workdir / "system" / "controlDict").write_text(F._controldict(dt, t_end, nst))
    copy_s = time.perf_counter() - t0
    wall = F.run_foam(["icoFoam"], workdir, "icoFoam")
    stats = F.parse_log((workdir / "log.icoFoam").read_text(errors="replace"))
    t_fin, tdir = F._latest_time_dir(workdir)
    if abs(t_fin - t_end) > 0.5 * dt:
        raise F.FoamError(f"icoFoam stopped at t={t_fin}, expected {t_end}")
    U = F.read_internal_field(tdir / "U")
    err = l2_error(U, base["C"], base["V"])
    shutil.rmtree(workdir, ignore_errors=True)  # medium: ~100 MB of ASCII fields per case
    return {"l2_error": err, "wall_s": wall, "loop_cpu_s": stats.get("loop_cpu_s"), "setup_s": copy_s,
            "t_final": t_fin, "p_it_per_step": stats.get("p_iterations_per_step"), "log_steps": stats.get("log_steps")}


# ----------------------------------------------------------------------------- sweep
def sweep(levels, cfls, t_end, work: Path, with_openfoam=True, log=print) -> list[dict]:
    have_of = False
    if with_openfoam:
        try:
            from benchmarks.openfoam import icofoam

            have_of = icofoam.available()
        except Exception:  # noqa: BLE001
            have_of = False
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    warm = None
    for level in levels:
        m, h, msh = mesh_and_h(level)
        if warm is None:  # numba compilation out of the timings: one step on the first mesh
            warm = run_ufvm(m, 1e-6, 1)
        base = None
        if have_of:
            try:
                base = of_prepare(msh, work / f"rk_of_{level}_base")
            except Exception as e:  # noqa: BLE001
                rows.append({"code": "icoFoam", "level": level, "error": repr(e)[:300]})
        for cfl in cfls:
            nst, dt = steps_for(cfl, h, t_end)
            common = {"level": level, "cells": m.n_cells, "h_mm": h * 1e3, "cfl": cfl, "dt": dt, "steps": nst,
                      "t_end": t_end}
            r = run_ufvm(m, dt, nst)
            rows.append({"code": "ufvm", **common, **r, "us_per_cell_step": 1e6 * r["wall_s"] / (nst * m.n_cells),
                         "load": load1()})
            if base is not None:
                try:
                    o = run_icofoam(base, dt, nst, work / f"rk_of_{level}_{cfl}")
                    rows.append({"code": "icoFoam", **common, "cells": base["cells"], **o,
                                 "us_per_cell_step": 1e6 * o["wall_s"] / (nst * base["cells"]),
                                 "convert_s": base["convert_s"], "load": load1()})
                except Exception as e:  # noqa: BLE001
                    rows.append({"code": "icoFoam", **common, "error": repr(e)[:300]})
            log(f"  rankine {level} CFL={cfl} dt={dt:.3g} x {nst}: " + "; ".join(
                f"{q['code']} err {q.get('l2_error', float('nan')):.4g} wall {q.get('wall_s', float('nan')):.3g} s"
                for q in rows[-(2 if base is not None else 1):]), flush=True)
        if base is not None:
            shutil.rmtree(base["dir"], ignore_errors=True)
    return rows


def good(rows):
    return [r for r in rows if r.get("l2_error") is not None and np.isfinite(r["l2_error"])]


def front(rows):
    out, best = [], np.inf
    for r in sorted(rows, key=lambda r: r["wall_s"]):
        if r["l2_error"] < best:
            best = r["l2_error"]
            out.append(r)
    return out


def cheapest(rows, targets=LEVELS_CHEAPEST) -> list[dict]:
    g = good(rows)
    out = []
    for lev in targets:
        row = {"error_below": lev}
        for code in ("ufvm", "icoFoam"):
            cand = [r for r in g if r["code"] == code and r["l2_error"] <= lev]
            if cand:
                c = min(cand, key=lambda r: r["wall_s"])
                row[code] = f"{c['level']} CFL={c['cfl']:g} dt={c['dt']:.3g} ({c['wall_s']:.3g} s, err {c['l2_error']:.3g})"
                row[code + "_s"] = c["wall_s"]
            else:
                row[code] = "none"
        if "ufvm_s" in row and "icoFoam_s" in row:
            row["ufvm/icoFoam time"] = row["ufvm_s"] / row["icoFoam_s"]
        out.append(row)
    return out


def pairs(rows) -> list[dict]:
    g = good(rows)
    out = []
    for r in g:
        if r["code"] != "ufvm":
            continue
        o = [q for q in g if q["code"] == "icoFoam" and q["level"] == r["level"] and q["cfl"] == r["cfl"]]
        if o:
            o = o[0]
            out.append({"level": r["level"], "cells": r["cells"], "cfl": r["cfl"], "dt": r["dt"], "steps": r["steps"],
                        "ufvm_err": r["l2_error"], "of_err": o["l2_error"], "err_ratio": r["l2_error"] / o["l2_error"],
                        "ufvm_wall_s": r["wall_s"], "of_wall_s": o["wall_s"], "time_ratio_wall": r["wall_s"] / o["wall_s"],
                        "time_ratio_cpu": (r["loop_cpu_s"] / o["loop_cpu_s"]) if o.get("loop_cpu_s") else None})
    return out


def plot(rows, path: Path, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = good(rows)
    fig, ax = plt.subplots(figsize=(7.5, 5.5))
    marks = {"tiny": "^", "small": "s", "168x3": "D", "medium": "o"}
    cols = {"ufvm": "C0", "icoFoam": "C3"}
    for code in ("ufvm", "icoFoam"):
        for lev in dict.fromkeys(r["level"] for r in g):
            rr = sorted([r for r in g if r["code"] == code and r["level"] == lev], key=lambda r: r["wall_s"])
            if rr:
                ax.loglog([r["wall_s"] for r in rr], [r["l2_error"] for r in rr], marks.get(lev, "d"), color=cols[code],
                          mfc="none" if code == "icoFoam" else cols[code], label=f"{code} {lev} ({rr[0]['cells']} cells)")
                for r in rr:
                    ax.annotate(f"{r['cfl']:g}", (r["wall_s"], r["l2_error"]), fontsize=6, xytext=(3, 3),
                                textcoords="offset points", color=cols[code])
        fr = front([r for r in g if r["code"] == code])
        if fr:
            ax.loglog([r["wall_s"] for r in fr], [r["l2_error"] for r in fr], "-", color=cols[code], alpha=0.6)
    ax.set_xlabel("wall time of the time loop [s] (1 core; labels: CFL)")
    ax.set_ylabel(r"$L_2$ error of horizontal velocity / $u_{max}$ at $t_{end}$")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def md_table(rows, cols):
    def f(x):
        if x is None:
            return "-"
        if isinstance(x, float):
            return f"{x:.4g}" if math.isfinite(x) else str(x)
        return str(x)

    return "\n".join(["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
                     + ["| " + " | ".join(f(r.get(c)) for c in cols) + " |" for r in rows])


def write_csv(path: Path, rows: list[dict], meta: dict):
    """CSV with the provenance (command, commit, machine, load) as leading '#' comment lines."""
    import csv

    keys = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with path.open("w", newline="") as fh:
        for k in ("command", "commit", "machine", "started_utc", "load_start", "load_end"):
            fh.write(f"# {k}: {meta.get(k)}\n")
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV written by write_csv (comment lines skipped; numbers back to float/int)."""
    import csv

    lines = [ln for ln in Path(path).read_text().splitlines() if not ln.startswith("#")]
    rows = []
    for r in csv.DictReader(lines):
        q = {}
        for k, v in r.items():
            if v == "":
                continue
            try:
                q[k] = int(v) if v.lstrip("-").isdigit() else float(v)
            except ValueError:
                q[k] = v
        rows.append(q)
    return rows


def machine() -> str:
    try:
        cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
    except Exception:  # noqa: BLE001
        cpu = platform.processor() or platform.machine()
    return f"{cpu}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}"


# ----------------------------------------------------------------------------- entry points
META_KEYS = ("command", "commit", "machine", "numba_threads", "started_utc", "load_start", "load_end", "wall_s", "config")


def run(out: Path, quick=False, work: Path | None = None, command=None, with_openfoam=True, log=print,
        from_csv=False, **override):
    """Run the sweep, write pareto_rankine.{csv,png,json,md} into ``out``; return (markdown, summary).
    ``from_csv``: no runs; re-render the PNG, JSON and markdown from the pareto_rankine.csv/.json in ``out``."""
    import numba

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if from_csv:
        old = json.loads((out / "pareto_rankine.json").read_text())
        meta = {k: old[k] for k in META_KEYS if k in old}
        cfg = meta["config"]
        rows = read_csv(out / "pareto_rankine.csv")
    else:
        cfg = dict(QUICK if quick else FULL)
        cfg.update({k: v for k, v in override.items() if v is not None})
        work = Path(work or os.environ.get("UFVM_BENCH_WORK", "/tmp/ufvm_bench"))
        meta = {"command": command or "python benchmarks/pareto_rankine.py" + (" --quick" if quick else ""),
                "commit": git_commit(), "machine": machine(), "numba_threads": numba.get_num_threads(),
                "started_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
                "load_start": tuple(round(x, 2) for x in os.getloadavg()), "config": cfg}
        T0 = time.perf_counter()
        rows = sweep(cfg["levels"], cfg["cfls"], cfg["t_end"], work, with_openfoam=with_openfoam, log=log)
        meta["load_end"] = tuple(round(x, 2) for x in os.getloadavg())
        meta["wall_s"] = round(time.perf_counter() - T0, 1)
        write_csv(out / "pareto_rankine.csv", rows, meta)
    cheap, pr = cheapest(rows), pairs(rows)
    have_of = any(r["code"] == "icoFoam" and "l2_error" in r for r in rows)
    plot(rows, out / "pareto_rankine.png",
         f"Rankine vortex (Table III), t_end = {cfg['t_end']:g} s: error vs cost (lines: Pareto fronts)\n"
         f"commit {meta['commit']}, load {meta['load_start'][0]}-{meta['load_end'][0]}")
    summary = {**meta, "cheapest": cheap, "pairs": pr, "have_openfoam": have_of, "orders": orders(rows)}
    (out / "pareto_rankine.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    md = report_md(rows, cheap, pr, meta, cfg, have_of)
    (out / "pareto_rankine.md").write_text(md + "\n")
    return md, summary


def orders(rows) -> dict:
    """Observed order of the error in h between consecutive levels, per code and CFL."""
    g = good(rows)
    out = {}
    for code in ("ufvm", "icoFoam"):
        for cfl in sorted({r["cfl"] for r in g}, reverse=True):
            rr = sorted([r for r in g if r["code"] == code and r["cfl"] == cfl], key=lambda r: -r["h_mm"])
            if len(rr) > 1:
                out[f"{code} CFL {cfl:g}"] = [round(math.log(a["l2_error"] / b["l2_error"]) / math.log(a["h_mm"] / b["h_mm"]), 2)
                                              for a, b in zip(rr[:-1], rr[1:])]
    return out


def report_md(rows, cheap, pr, meta, cfg, have_of) -> str:
    u = [r for r in good(rows) if r["code"] == "ufvm"]
    txt = [f"`{meta['command']}`, commit `{meta['commit']}`, {meta['started_utc']} UTC, {meta['wall_s']} s; machine "
           f"{meta['machine']}; numba threads {meta['numba_threads']}; load average (1, 5, 15 min) at start "
           f"{meta['load_start']}, at end {meta['load_end']} (shared machine: compare within this chart only).", "",
           f"Paper section III B (Table III, Fig. 5): the clockwise Rankine vortex in the 5 r_c disc (no-slip wall, periodic "
           f"z) on the Delaunay-prism levels {', '.join(cfg['levels'])} (meshes/rankine.py), started from eqs 24-25 and run "
           f"to t_end = {cfg['t_end']:g} s at CFL {', '.join(f'{c:g}' for c in cfg['cfls'])} (dt = CFL h / u_max). Error: "
           f"volume-weighted L2 of the horizontal velocity against eq. 24 / u_max (the cases/rankine/study.toml "
           f"definition). icoFoam on the same gmsh meshes and dt: gmshToFoam, cyclic z, noSlip wall, the initial U and "
           f"p written as nonuniform fields; Euler, PISO 2, linear schemes, p tol 1e-8 and U tol 1e-10 as in section 1, "
           f"but p by {P_SOLVER} (PCG+DIC: 430 iterations per step on tiny, growing with the mesh) and U by PBiCGStab+DILU "
           f"(symGaussSeidel diverges above Courant ~1 here: central convection at cell Peclet ~1e4); its wall time is "
           f"the icoFoam process, ufvm's the time loop (setup_s in the CSV). Run back to back per setting, 1 core each; "
           f"labels in the chart: CFL.",
           "", "![pareto_rankine](pareto_rankine.png)", "",
           "Cheapest setting reaching each error level (pareto_rankine.csv has every point):", "",
           md_table(cheap, ["error_below", "ufvm", "icoFoam", "ufvm/icoFoam time"]), ""]
    od = orders(rows)
    if pr:
        tw = [p["time_ratio_wall"] for p in pr]
        er = [p["err_ratio"] for p in pr]
        txt += [f"Measured: ufvm / icoFoam wall time at the same mesh and dt {min(tw):.2f}-{max(tw):.2f} (median "
                f"{float(np.median(tw)):.2f}), error ratio {min(er):.2f}-{max(er):.2f} (median {float(np.median(er)):.2f}). "
                "The time step hardly matters at this t_end (the error is spatial: the kink of u_theta at r_c and the "
                "wall start-up layer), so the front runs along the largest CFL of each level.", ""]
    if od:
        txt += ["Observed order of the error in h between consecutive levels (" + cfg_levels(cfg) + "): " +
                "; ".join(f"{k}: {', '.join(f'{x:.2f}' for x in v)}" for k, v in od.items()) + ".", ""]
    if pr:
        txt += ["Same mesh, same dt (ratios ufvm / icoFoam; CPU = process time of ufvm's loop / icoFoam's log "
                "ExecutionTime of its loop):", "",
                md_table(pr, ["level", "cells", "cfl", "dt", "steps", "ufvm_err", "of_err", "err_ratio", "ufvm_wall_s",
                              "of_wall_s", "time_ratio_wall", "time_ratio_cpu"]), ""]
    else:
        txt += [md_table(u, ["level", "cells", "cfl", "dt", "steps", "l2_error", "wall_s", "setup_s", "load"]), ""]
    if not have_of:
        txt.append("**icoFoam not available (or failed; see the CSV's error column): ufvm only.**")
    return "\n".join(txt)


def cfg_levels(cfg) -> str:
    return " -> ".join(cfg["levels"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny + small, CFL 1 and 0.5 (about a minute)")
    ap.add_argument("--levels", default=None, help="comma list of meshes/rankine.py levels")
    ap.add_argument("--cfls", default=None, help="comma list of Courant numbers")
    ap.add_argument("--t-end", type=float, default=None, help="simulated time [s]")
    ap.add_argument("--no-openfoam", action="store_true", help="ufvm only")
    ap.add_argument("--replot", action="store_true", help="no runs: re-render PNG, JSON and markdown from the CSV/JSON in --out")
    ap.add_argument("--threads", type=int, default=1, help="numba threads (default 1)")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    a = ap.parse_args(argv)
    import numba

    numba.set_num_threads(min(a.threads, numba.config.NUMBA_NUM_THREADS))
    if a.replot:
        md, _ = run(a.out, from_csv=True)
        print(md)
        return 0
    cmd = "python benchmarks/pareto_rankine.py " + " ".join(sys.argv[1:] if argv is None else argv)
    md, _ = run(a.out, quick=a.quick, command=cmd.strip(), with_openfoam=not a.no_openfoam,
                levels=tuple(a.levels.split(",")) if a.levels else None,
                cfls=tuple(float(c) for c in a.cfls.split(",")) if a.cfls else None, t_end=a.t_end)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
