"""``mpiexec -n N python tests/unit/mpi/restart_check.py KIND``: Taylor-Green on a periodic box;
the N-rank run's whole-mesh state after 5 steps continues serially, and a serial state after
5 steps continues on N ranks; both compared with 10 serial steps (tests/unit/test_mpi.py)."""

import json
import logging
import sys

import numpy as np
from mpi4py import MPI

from ufvm.flow.solver import FlowSolver
from ufvm.mesh.generate import box
from ufvm.parallel.dsolver import PartitionedFlowSolver

logging.disable(logging.INFO)
kind = sys.argv[1]
comm = MPI.COMM_WORLD
n = {"hex": 24, "prism": 16}[kind]
m = box(n, n, 1, hi=(2 * np.pi, 2 * np.pi, 2 * np.pi / n), periodic="xyz", kind=kind)
nu, dt = 0.05, 0.02
opts = {"poisson_tol": 1e-13, "momentum_tol": 1e-14}


def serial():
    s = FlowSolver(m, 1.0, nu, {}, **opts)
    s.set_initial("taylor_green", U=1.0, nu=nu)
    return s


ref = serial()
for _ in range(10):
    ref.step(dt)
# N ranks -> serial
par = PartitionedFlowSolver(comm, m, 1.0, nu, {}, method="rcb", **opts)
par.set_initial("taylor_green", U=1.0, nu=nu)
for _ in range(5):
    par.step(dt)
st = par.global_state()
a = FlowSolver(m, 1.0, nu, {}, **opts)
a.set_state(st)
for _ in range(5):
    a.step(dt)
# serial -> N ranks
b0 = serial()
for _ in range(5):
    b0.step(dt)
b = PartitionedFlowSolver(comm, m, 1.0, nu, {}, method="rcb", **opts)
b.set_global_state(b0.state())
for _ in range(5):
    b.step(dt)
ub = b.gather("u")
scale = np.abs(ref.u).max()
if comm.rank == 0:
    print(json.dumps({"ranks": comm.size, "to_serial": float(np.abs(a.u - ref.u).max() / scale),
                      "from_serial": float(np.abs(ub - ref.u).max() / scale), "t": [a.t, b.t, ref.t]}))
