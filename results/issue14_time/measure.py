"""Issue #14, the first-order-in-time terms of the face-velocity schemes: the Taylor-Green
matrix (space, time, moving, inviscid) for chosen face_interp schemes on the four shipped mesh
kinds, with the set-ups of cases/taylor_green/study*.toml, run with ufvm.flow.verification:

  space     standing TG, nu = 0.05, T = 0.25, dt = 0.1 / N; L2 error vs the exact decay
  time      nu = 0.02, T = 1 on the middle level, dt = T/8, T/16, T/32 vs the T/128 run
  moving    U0 = (1, 0.5), nu = 0.05, T = 3, CFL 0.25 on 2 pi / N with 1 + |U0|
  inviscid  nu = 0, T = 2, CFL 0.5 on 2 pi / N: L2 error vs the steady vortex, E(T)/E0 - 1

Levels: hex 8/16/32, split-box prisms and tets 12/24/48, Frontal-Delaunay prisms 16/32/64
(time: hex 16, prisms and tets 24, Delaunay 32); --kinds gdelaunay,gtet: the same Delaunay
prisms and tets with their nodes moved by x + 0.25 sin x in x and y (ufvm.flow.verification
graded: cell size ratio 1.67 across the box).  A run that fails (NaN, a solver breakdown) is
recorded with error NaN and its exception.  Each result is appended to --out (JSON lines)
as it finishes; a rerun skips what the file already holds.

  NUMBA_NUM_THREADS=1 python results/issue14_time/measure.py --schemes auto,relaxed2 \
      --out results/issue14_time/runs.jsonl
  python results/issue14_time/measure.py --table --out results/issue14_time/runs.jsonl
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

import numpy as np

from ufvm.flow.initial import taylor_green
from ufvm.flow.solver import FlowSolver
from ufvm.flow.verification import (l2, observed_orders, run_tg, run_tg_advected, tg_delaunay_mesh, tg_graded_delaunay_mesh,
                                    tg_graded_tet_mesh, tg_mesh)
from ufvm.stepper import FlowStepper, run_steps

LEVELS = {"hex": (8, 16, 32), "prism": (12, 24, 48), "delaunay": (16, 32, 64), "tet": (12, 24, 48),
          "gdelaunay": (16, 32, 64), "gtet": (12, 24, 48)}
TIME_N = {"hex": 16, "prism": 24, "delaunay": 32, "tet": 24, "gdelaunay": 32, "gtet": 24}
NAMES = {"hex": "hex", "prism": "split-box prisms", "delaunay": "Delaunay prisms", "tet": "tetrahedra",
         "gdelaunay": "graded Delaunay prisms", "gtet": "graded tetrahedra"}
TIME_K = (8, 16, 32, 128)
MESH_DIR = Path("/tmp/ufvm-issue14-time-meshes")


def mesh(kind, N):
    if kind in ("delaunay", "gdelaunay"):
        MESH_DIR.mkdir(parents=True, exist_ok=True)
        return tg_delaunay_mesh(N, MESH_DIR) if kind == "delaunay" else tg_graded_delaunay_mesh(N, MESH_DIR)
    if kind == "gtet":
        return tg_graded_tet_mesh(N)
    return tg_mesh(N, kind)


def run_inviscid(m, N, **kw):
    s = FlowSolver(m, 1.0, 0.0, {}, **kw)
    s.set_initial("taylor_green", U=1.0, nu=0.0)
    e0 = s.kinetic_energy()
    n = math.ceil(2 * N / math.pi)
    run_steps(FlowStepper(s), n, 2.0 / n)
    ue, _ = taylor_green(U=1.0, nu=0.0, t=s.t)(m.cell_centroid)
    return l2(s.u, ue, m.cell_volume), s.kinetic_energy() / e0 - 1.0, s


def measure(kind, test, scheme):
    kw = {"face_interp": scheme}
    out = {"kind": kind, "test": test, "scheme": scheme}
    if test == "time":
        N = TIME_N[kind]
        m = mesh(kind, N)
        us = {}
        for k in TIME_K:
            try:
                _, s, infos = run_tg(m, 0.02, 1.0 / k, 1.0, return_solver=True, **kw)
                us[k] = s.u.copy()
            except (ArithmeticError, FloatingPointError, RuntimeError, ValueError) as ex:
                us[k] = np.full((m.n_cells, 3), np.nan)
                out.setdefault("failed", []).append(f"dt = T/{k}: {type(ex).__name__}: {ex}")
        out["resolved"] = FlowSolver(m, 1.0, 0.01, {}, **kw).face_interp
        e = [l2(us[k], us[TIME_K[-1]], m.cell_volume) for k in TIME_K[:-1]]
        out.update(N=N, dt=[1.0 / k for k in TIME_K[:-1]], errors=e, orders=list(np.log2(np.array(e[:-1]) / np.array(e[1:]))))
        return out
    e, extra = [], []
    for N in LEVELS[kind]:
        m = mesh(kind, N)
        try:
            if test == "space":
                err, s, _ = run_tg(m, 0.05, 0.1 / N, 0.25, return_solver=True, **kw)
            elif test == "moving":
                err, s = run_tg_advected(m, 0.05, 3.0, cfl=0.25, h=2 * math.pi / N, return_solver=True, **kw)
            else:
                err, drift, s = run_inviscid(m, N, **kw)
                extra.append(drift)
        except (ArithmeticError, FloatingPointError, RuntimeError, ValueError) as ex:
            err = float("nan")
            out.setdefault("failed", []).append(f"N = {N}: {type(ex).__name__}: {ex}")
            if test == "inviscid":
                extra.append(float("nan"))
        e.append(err)
    out["resolved"] = FlowSolver(m, 1.0, 0.01, {}, **kw).face_interp
    h = [1.0 / N for N in LEVELS[kind]]
    out.update(N=list(LEVELS[kind]), errors=e, orders=list(observed_orders(h, e)))
    if extra:
        out["energy_drift"] = extra
    return out


def table(rows):
    lines = ["| mesh | test | scheme (resolved) | errors | orders | E(T)/E0 - 1 |", "|---|---|---|---|---|---|"]
    order = {k: i for i, k in enumerate(LEVELS)}
    tests = {"space": 0, "time": 1, "moving": 2, "inviscid": 3}
    for r in sorted(rows, key=lambda r: (order[r["kind"]], tests[r["test"]], r["scheme"] != "auto", r["scheme"])):
        drift = ", ".join(f"{x:.3g}" for x in r.get("energy_drift", []))
        lines.append(f"| {NAMES[r['kind']]} | {r['test']} | {r['scheme']} ({r['resolved']}) | "
                     f"{', '.join(f'{x:.3g}' for x in r['errors'])} | {', '.join(f'{x:.2f}' for x in r['orders'])} | {drift} |")
    return "\n".join(lines)


def write_csv(rows, path):
    """One row per run level: mesh, test, scheme, resolved, N, dt, error, order (from the
    previous level; empty on the first), energy drift (inviscid)."""
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["mesh", "test", "scheme", "resolved", "N", "dt", "error", "order", "energy_drift"])
        for r in rows:
            for i, e in enumerate(r["errors"]):
                N = r["N"] if r["test"] == "time" else r["N"][i]
                dt = r["dt"][i] if r["test"] == "time" else ""
                order = f"{r['orders'][i - 1]:.4f}" if i > 0 else ""
                drift = f"{r['energy_drift'][i]:.6e}" if "energy_drift" in r else ""
                w.writerow([r["kind"], r["test"], r["scheme"], r["resolved"], N, dt, f"{e:.6e}", order, drift])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--schemes", default="auto,relaxed2")
    ap.add_argument("--kinds", default="hex,prism,delaunay,tet")
    ap.add_argument("--tests", default="time,space,moving,inviscid")
    ap.add_argument("--out", default="results/issue14_time/runs.jsonl")
    ap.add_argument("--table", action="store_true", help="print the markdown table of --out and stop")
    ap.add_argument("--csv", default=None, help="write the results of --out as one CSV row per level and stop")
    a = ap.parse_args(argv)
    logging.disable(logging.INFO)
    path = Path(a.out)
    rows = [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []
    if a.table:
        print(table(rows))
        return
    if a.csv:
        write_csv(rows, a.csv)
        return
    done = {(r["kind"], r["test"], r["scheme"]) for r in rows}
    for test in a.tests.split(","):
        for kind in a.kinds.split(","):
            for scheme in a.schemes.split(","):
                if (kind, test, scheme) in done:
                    continue
                t0 = time.perf_counter()
                r = measure(kind, test, scheme)
                r["wall_s"] = time.perf_counter() - t0
                with path.open("a") as f:
                    f.write(json.dumps(r) + "\n")
                print(f"{kind} {test} {scheme} ({r['resolved']}): errors {['%.3g' % x for x in r['errors']]} "
                      f"orders {['%.2f' % x for x in r['orders']]} {r['wall_s']:.0f} s", flush=True)


if __name__ == "__main__":
    main()
