"""``mpiexec -n N python tests/unit/mpi/flow_check.py KIND STEPS``: the Taylor-Green vortex on a
periodic box, serial (every rank) and over N ranks; one JSON line from rank 0
(tests/unit/test_mpi.py)."""

import json
import logging
import sys

import numpy as np
from mpi4py import MPI

from ufvm.flow.solver import FlowSolver
from ufvm.mesh.generate import box
from ufvm.parallel.dsolver import PartitionedFlowSolver
from ufvm.parallel.partition import partition_stats

logging.disable(logging.INFO)
kind, steps = sys.argv[1], int(sys.argv[2])
walls = len(sys.argv) > 3 and sys.argv[3] == "walls"  # slip walls on x and y (TG is slip-exact there)
comm = MPI.COMM_WORLD
n = {"hex": 24, "prism": 16, "tet": 10}[kind]
m = box(n, n, 1, lo=(0, 0, 0), hi=(2 * np.pi, 2 * np.pi, 2 * np.pi / n), periodic="z" if walls else "xyz", kind=kind)
bcs = {p: {"type": "slip"} for p in ("xmin", "xmax", "ymin", "ymax")} if walls else {}
nu, dt = 0.05, 0.02
opts = {"poisson_tol": 1e-13, "momentum_tol": 1e-14}
ser = FlowSolver(m, 1.0, nu, bcs, **opts)
ser.set_initial("taylor_green", U=1.0, nu=nu)
par = PartitionedFlowSolver(comm, m, 1.0, nu, bcs, method="rcb", **opts)
par.set_initial("taylor_green", U=1.0, nu=nu)
for _ in range(steps):
    ser.step(dt)
    par.step(dt)
u = par.gather("u")
p = par.gather("p")
du = float(np.abs(u - ser.u).max() / np.abs(ser.u).max())
dp = float(np.abs((p - p.mean()) - (ser.p - ser.p.mean())).max() / np.abs(ser.p).max())
if comm.rank == 0:
    print(json.dumps({"ranks": comm.size, "cells": m.n_cells, "steps": steps, "du": du, "dp": dp,
                      "scheme": {k: getattr(par, k) for k in ("face_interp", "cell_velocity", "pressure_gradient")},
                      "partition": partition_stats(m, par.part, "rcb").line()}))
