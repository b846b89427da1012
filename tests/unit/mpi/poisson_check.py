"""Run under ``mpiexec -n N python tests/unit/mpi/poisson_check.py KIND BCS METHOD``: partitions a box
mesh, checks the halo exchange, solves the A.5 Poisson equation serially (every rank, the full
matrix) and over the partition, and prints one JSON line from rank 0 (tests/unit/test_mpi.py)."""

import json
import sys

import numpy as np
from mpi4py import MPI

from ufvm.flow.poisson import PoissonSolver
from ufvm.flow.solver import FlowSolver
from ufvm.mesh.generate import box
from ufvm.parallel.dpoisson import DistributedPoisson
from ufvm.parallel.halo import build_plan
from ufvm.parallel.partition import partition_cells, partition_stats

kind, bcs_kind, method, pre = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
smoother = sys.argv[5] if len(sys.argv) > 5 else "auto"
comm = MPI.COMM_WORLD
rank, size = comm.rank, comm.size
n = {"hex": 24, "prism": 16, "tet": 10}[kind]
if bcs_kind == "periodic":
    m = box(n, n, 2, hi=(1, 1, 0.1), periodic="xyz", kind=kind)
    bcs = {}
else:
    m = box(n, n, 2, hi=(1, 1, 0.1), periodic="z", kind=kind)
    bcs = {p: {"type": "wall"} for p in ("xmin", "xmax", "ymin", "ymax")}
s = FlowSolver(m, 1.0, 0.01, bcs)
A, singular = s.lap, s.singular
part = partition_cells(m, size, method=method)
plan = build_plan(m, part, rank, layers=2)

# halo exchange: every local cell ends with its own global id
v = np.full(plan.n_local, -1.0)
v[:plan.n_owned] = plan.owned
plan.exchange(comm, v)
halo_ok = bool(np.array_equal(v, plan.local_ids.astype(float)))
# a vector field too (n, 3)
w = np.zeros((plan.n_local, 3))
w[:plan.n_owned] = m.cell_centroid[plan.owned]
plan.exchange(comm, w)
halo_ok &= bool(np.array_equal(w, m.cell_centroid[plan.local_ids]))
halo_ok = comm.allreduce(halo_ok, op=MPI.LAND)

rng = np.random.default_rng(3)
b = rng.standard_normal(m.n_cells) * m.cell_volume
x_ser, info_ser = PoissonSolver(A, singular, tol=1e-12, maxiter=500).solve(b)
dp = DistributedPoisson(comm, part, A, singular, tol=1e-12, maxiter=500, preconditioner=pre, smoother=smoother)
x_loc, info = dp.solve(b[plan.owned])
# the preconditioner alone: the distributed cycle against the serial one on the same vector
r_test = rng.standard_normal(m.n_cells)
if singular:
    r_test -= r_test.mean()
z_dist = dp.M.precondition(r_test[plan.owned]) if pre == "amg" else None
z_ser = dp.serial.precondition(r_test)[plan.owned] if pre == "amg" else None
pre_bitwise = comm.allreduce(bool(pre == "amg" and np.array_equal(z_dist, z_ser)), op=MPI.LAND)
pre_diff = comm.allreduce(float(np.abs(z_dist - z_ser).max() / np.abs(z_ser).max()) if pre == "amg" else 0.0, op=MPI.MAX)
x_all = np.zeros(m.n_cells)
x_all[plan.owned] = x_loc
x_all = comm.allreduce(x_all)
rel = float(np.linalg.norm(x_all - x_ser) / np.linalg.norm(x_ser))
res = float(np.linalg.norm(A @ x_all - (b - b.mean() if singular else b)) / np.linalg.norm(b - b.mean() if singular else b))
if rank == 0:
    st = partition_stats(m, part, method)
    print(json.dumps({"ranks": size, "cells": m.n_cells, "halo_ok": halo_ok, "rel_diff": rel, "residual": res,
                      "its_serial": info_ser.iterations, "its": info.iterations, "converged": info.converged,
                      "singular": bool(singular), "reductions": dp.reductions, "precond_bitwise": pre_bitwise, "precond_diff": pre_diff,
                      "smoother": getattr(dp.M, "smoother", None),
                      "partition": st.line()}))
