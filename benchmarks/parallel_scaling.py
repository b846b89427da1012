"""Domain decomposition: measured strong scaling at 1 and 2 ranks, iterations and halo volume vs
ranks, and a cost model calibrated on them that predicts 16-1024 ranks (issue 19).

    python benchmarks/parallel_scaling.py            # all parts (~10 min on a quiet 2-core machine)
    python benchmarks/parallel_scaling.py --quick    # smaller meshes, for a check

Writes results/parallel/{scaling.json, partitions.csv, model.csv, scaling.png, README.md}.

Parts:
1. *Measured*, one run, interleaved: the 3-D periodic Taylor-Green box stepped by the serial
   ``FlowSolver`` and by ``PartitionedFlowSolver`` under ``mpiexec -n 1`` and ``-n 2`` (one
   numba thread per rank), wall per step (the steps taken by the driver loop: ufvm.stepper
   run_steps on a FlowStepper; a plugin's barriers at its start and finish); a ping-pong and an
   allreduce on this machine.
2. *Emulated* (``ufvm.parallel.dpoisson.emulate_iterations``, the exact preconditioner on P
   parts in one process): Poisson CG iterations vs P, and the METIS partition statistics (halo
   cells, neighbours) vs P, on a large box.
3. *Model*: T(P) = t_c N/P (1 + k_h h(P)) + n_red(P) a_red log2 P + n_x(P) (a + b_x / B), with t_c the
   serial cost per cell-step, h(P) the measured halo fraction, n_red and n_x the reductions and
   exchanges per step counted in part 1 (scaled by the emulated iterations), a, B the latency and
   bandwidth of a network: this machine's (measured) and an assumed cluster interconnect
   (stated in the output; not measured here).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "parallel"
#: an assumed cluster interconnect (InfiniBand-class; not measured here): latency [s], bandwidth [B/s]
CLUSTER_LATENCY_S = 2e-6
CLUSTER_BANDWIDTH = 10e9

WORKER = r'''
import json, sys, time, logging
import numpy as np
from mpi4py import MPI
logging.disable(logging.INFO)
from ufvm.flow.solver import FlowSolver
from ufvm.mesh.generate import box
from ufvm.parallel.dsolver import PartitionedFlowSolver
from ufvm.stepper import FlowStepper, run_steps
n, steps, mode = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
comm = MPI.COMM_WORLD
L = 2 * np.pi
m = box(n, n, n, hi=(L, L, L), periodic="xyz", kind="hex")
nu = 0.05
dt = 0.25 * L / n
if mode == "serial":
    s = FlowSolver(m, 1.0, nu, {})
else:
    s = PartitionedFlowSolver(comm, m, 1.0, nu, {}, method="metis")
s.set_initial("taylor_green", U=1.0, nu=nu)
class Barriers:  # the loop's wall from a barrier before the first step to one after the last
    def start(self, drv):
        comm.Barrier()
        self.t0 = time.perf_counter()
    def finish(self, drv):
        comm.Barrier()
        self.wall = time.perf_counter() - self.t0
sim = FlowStepper(s)
run_steps(sim, 1, dt)  # compiled, warm
bar = Barriers()
timer = run_steps(sim, steps, dt, [bar])  # the driver loop
wall = bar.wall / steps
its = [i.poisson_iterations for i in timer.infos]
cc = s.comm_counts() if mode != "serial" else {}
out = {"mode": mode, "ranks": comm.size, "cells": m.n_cells, "wall_per_step": wall, "poisson_its": float(np.mean(its)),
       "counts_per_step": {k: v / (steps + 1) for k, v in cc.items()}}
if comm.rank == 0:
    print("RESULT " + json.dumps(out), flush=True)
'''

PINGPONG = r'''
import json, time
import numpy as np
from mpi4py import MPI
c = MPI.COMM_WORLD
res = {}
for nbytes in (8, 65536, 1048576):
    a = np.zeros(nbytes // 8); b = np.zeros_like(a)
    R = 200
    c.Barrier(); t = time.perf_counter()
    for _ in range(R):
        if c.rank == 0: c.Send(a, 1); c.Recv(b, 1)
        else: c.Recv(b, 0); c.Send(a, 0)
    res[nbytes] = (time.perf_counter() - t) / R / 2
c.Barrier(); t = time.perf_counter()
for _ in range(1000): c.allreduce(1.0)
ar = (time.perf_counter() - t) / 1000
if c.rank == 0:
    lat = res[8]
    bw = (1048576 - 8) / max(res[1048576] - res[8], 1e-9)
    print("RESULT " + json.dumps({"latency_s": lat, "bandwidth_Bps": bw, "allreduce_s": ar}), flush=True)
'''


def _mpiexec():
    exe = Path(sys.executable).with_name("mpiexec")
    return str(exe) if exe.exists() else "mpiexec"


def _run(code, args, ranks):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    cmd = [_mpiexec(), "-n", str(ranks), sys.executable, "-c", code, *map(str, args)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=3600)
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-2000:])
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[7:])


def measure(n, steps, reps):
    rows = []
    for rep in range(reps):  # interleaved
        for mode, ranks in (("serial", 1), ("partitioned", 1), ("partitioned", 2)):
            r = _run(WORKER, [n, steps, mode], ranks)
            r["rep"] = rep
            rows.append(r)
            print(f"  {mode:12s} ranks {ranks}: {r['wall_per_step']:.4f} s/step, Poisson {r['poisson_its']:.1f} its", flush=True)
    net = _run(PINGPONG, [], 2)
    return rows, net


def emulate(n_box, parts):
    import logging

    logging.disable(logging.INFO)
    from ufvm.flow.solver import FlowSolver
    from ufvm.mesh.generate import box
    from ufvm.parallel.dpoisson import emulate_iterations
    from ufvm.parallel.partition import partition_cells, partition_stats

    m = box(n_box, n_box, n_box, hi=(1, 1, 1), periodic="xyz", kind="hex")
    s = FlowSolver(m, 1.0, 0.01, {})
    b = np.random.default_rng(1).standard_normal(m.n_cells)
    rows = []
    for P in parts:
        t0 = time.perf_counter()
        part = partition_cells(m, P, "metis")
        st = partition_stats(m, part, "metis")
        it_amg, _ = emulate_iterations(s.lap, part, b, s.singular, tol=1e-10)
        it_bj = emulate_iterations(s.lap, part, b, s.singular, tol=1e-10, preconditioner="block_jacobi")[0] if P <= 64 else None
        rows.append({"cells": m.n_cells, "parts": P, "its_amg": it_amg, "its_block_jacobi": it_bj,
                     "halo1_max": int(st.halo1.max()), "cells_min": int(st.cells.min()), "halo_fraction": st.halo_fraction,
                     "neighbours_max": int(st.neighbours.max()), "edge_cut": st.edge_cut, "imbalance": st.imbalance})
        print(f"  P {P:5d}: AMG its {it_amg}, block Jacobi {it_bj}, halo {100 * st.halo_fraction:.1f} %, "
              f"neighbours {st.neighbours.max()}  ({time.perf_counter() - t0:.1f} s)", flush=True)
    return rows


def model(meas, net, emu, N_list=(1e6, 1e7), P_list=(1, 2, 4, 16, 64, 256, 1024)):
    ser = np.median([r["wall_per_step"] for r in meas if r["mode"] == "serial"])
    cells = meas[0]["cells"]
    t_c = ser / cells  # serial seconds per cell-step
    two = [r for r in meas if r["mode"] == "partitioned" and r["ranks"] == 2]
    cps = two[0]["counts_per_step"]
    its1 = np.median([r["poisson_its"] for r in meas if r["mode"] == "serial"])
    n_red0 = cps["reductions_poisson"] + cps["reductions_momentum"]
    n_x0 = cps["halo_exchanges"] + cps["amg_level_exchanges"]
    emu_its = {r["parts"]: r["its_amg"] for r in emu}
    ecells = emu[0]["cells"]
    halo = {r["parts"]: r["halo_fraction"] for r in emu}
    nbrs = {r["parts"]: r["neighbours_max"] for r in emu}
    out = []
    for N in N_list:
        for P in P_list:
            Pe = min(emu_its, key=lambda q: abs(np.log(q) - np.log(max(P * ecells / N, 1))))  # same cells per part
            h = halo.get(Pe, 0.0) if P > 1 else 0.0
            grow = emu_its[Pe] / emu_its[1]
            comp = t_c * N / P * (1 + h)
            for label, lat, bw, red in (("this machine", net["latency_s"], net["bandwidth_Bps"], net["allreduce_s"]),
                                        ("assumed cluster", CLUSTER_LATENCY_S, CLUSTER_BANDWIDTH, None)):
                red_s = (red if red is not None else CLUSTER_LATENCY_S) * max(np.log2(P), 1) if P > 1 else 0.0
                n_red = n_red0 * grow
                n_x = n_x0 * grow
                halo_bytes = 8 * 3 * h * N / P  # a vector field of the halo per exchange
                comm_s = n_red * red_s + (n_x * nbrs.get(Pe, 1) * (lat + halo_bytes / bw) if P > 1 else 0.0)
                t = comp + comm_s
                out.append({"N": N, "P": P, "network": label, "t_step": t, "t_compute": comp, "t_comm": comm_s,
                            "efficiency": (t_c * N) / (P * t), "its_growth": grow, "halo_fraction": h})
    return {"t_cell_step": t_c, "serial_its": its1, "reductions_per_step_2": n_red0, "exchanges_per_step_2": n_x0, "rows": out}


def chart(meas, emu, mod, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    P = [r["parts"] for r in emu]
    ax[0].semilogx(P, [r["its_amg"] for r in emu], "o-", label="distributed AMG (hybrid GS)")
    bj = [(r["parts"], r["its_block_jacobi"]) for r in emu if r["its_block_jacobi"] is not None]
    ax[0].semilogx(*zip(*bj), "s--", label="block Jacobi (one AMG cycle per part)")
    ax[0].set_xlabel("parts P")
    ax[0].set_ylabel("Poisson CG iterations to 1e-10")
    ax[0].set_title(f"emulated, {emu[0]['cells']} cells")
    ax[0].legend(fontsize=8)
    ax[1].loglog(P, [r["halo_fraction"] for r in emu], "o-")
    ax[1].set_xlabel("parts P")
    ax[1].set_ylabel("largest halo / owned cells")
    ax[1].set_title("METIS partitions")
    for N in sorted({r["N"] for r in mod["rows"]}):
        for net, st in (("this machine", "o-"), ("assumed cluster", "s--")):
            rr = [r for r in mod["rows"] if r["N"] == N and r["network"] == net]
            ax[2].semilogx([r["P"] for r in rr], [r["efficiency"] for r in rr], st, label=f"N = {N:.0e}, {net}")
    m2 = [r for r in meas if r["mode"] == "partitioned" and r["ranks"] == 2]
    ser = np.median([r["wall_per_step"] for r in meas if r["mode"] == "serial"])
    ax[2].plot([2], [ser / (2 * np.median([r["wall_per_step"] for r in m2]))], "k*", ms=12,
               label=f"measured, 2 ranks, {meas[0]['cells']:.2g} cells")
    ax[2].set_xlabel("ranks P")
    ax[2].set_ylabel("parallel efficiency")
    ax[2].set_ylim(0, 1.1)
    ax[2].set_title("model")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--replot", action="store_true", help="redraw scaling.png from scaling.json")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.replot:
        res = json.loads((out / "scaling.json").read_text())
        chart(res["measured"], res["emulated"], res["model"], out / "scaling.png")
        return 0
    n_meas, steps, reps = (24, 5, 1) if a.quick else (48, 10, 3)
    n_emu = 32 if a.quick else 64
    parts = (1, 2, 4, 16, 64) if a.quick else (1, 2, 4, 8, 16, 64, 256, 1024)
    load = os.getloadavg()
    print(f"measured: TG box {n_meas}^3, {steps} steps x {reps} (load {load[0]:.2f})", flush=True)
    meas, net = measure(n_meas, steps, reps)
    print(f"network: latency {net['latency_s'] * 1e6:.1f} us, bandwidth {net['bandwidth_Bps'] / 1e9:.2f} GB/s, "
          f"allreduce {net['allreduce_s'] * 1e6:.1f} us", flush=True)
    print(f"emulated: box {n_emu}^3", flush=True)
    emu = emulate(n_emu, parts)
    mod = model(meas, net, emu)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    res = {"command": "python benchmarks/parallel_scaling.py" + (" --quick" if a.quick else ""), "commit": commit,
           "load_average_at_start": load, "load_average_at_end": os.getloadavg(), "measured": meas, "network": net,
           "emulated": emu, "model": mod, "cluster_assumption": {"latency_s": CLUSTER_LATENCY_S, "bandwidth_Bps": CLUSTER_BANDWIDTH}}
    (out / "scaling.json").write_text(json.dumps(res, indent=1))
    import csv

    with open(out / "partitions.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(emu[0]))
        w.writeheader()
        w.writerows(emu)
    with open(out / "model.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(mod["rows"][0]))
        w.writeheader()
        w.writerows(mod["rows"])
    chart(meas, emu, mod, out / "scaling.png")
    ser = np.median([r["wall_per_step"] for r in meas if r["mode"] == "serial"])
    p1 = np.median([r["wall_per_step"] for r in meas if r["mode"] == "partitioned" and r["ranks"] == 1])
    p2 = np.median([r["wall_per_step"] for r in meas if r["mode"] == "partitioned" and r["ranks"] == 2])
    print(f"serial {ser:.4f} s/step; partitioned 1 rank {p1:.4f} ({ser / p1:.2f}x); 2 ranks {p2:.4f} "
          f"(speed-up {ser / p2:.2f}x, efficiency {ser / (2 * p2):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
