"""``mpiexec -n 2 python results/issue14_time/mpi_check.py [periodic|walls] SCHEME``: the
Taylor-Green vortex on a tet box (10 x 10 x 1 columns, periodic, or slip walls on x and y),
10 steps serial (every rank) and over the ranks with face_interp SCHEME; one JSON line from
rank 0 with the largest relative differences of u and p (the set-up of
tests/unit/mpi/flow_check.py with the face scheme as an argument)."""

import json
import logging
import sys

import numpy as np
from mpi4py import MPI

from ufvm.flow.solver import FlowSolver
from ufvm.mesh.generate import box
from ufvm.parallel.dsolver import PartitionedFlowSolver

logging.disable(logging.INFO)
walls = sys.argv[1] == "walls"
scheme = sys.argv[2]
comm = MPI.COMM_WORLD
n = 10
m = box(n, n, 1, lo=(0, 0, 0), hi=(2 * np.pi, 2 * np.pi, 2 * np.pi / n), periodic="z" if walls else "xyz", kind="tet")
bcs = {p: {"type": "slip"} for p in ("xmin", "xmax", "ymin", "ymax")} if walls else {}
nu, dt = 0.05, 0.02
opts = {"poisson_tol": 1e-13, "momentum_tol": 1e-14, "face_interp": scheme}
ser = FlowSolver(m, 1.0, nu, bcs, **opts)
ser.set_initial("taylor_green", U=1.0, nu=nu)
par = PartitionedFlowSolver(comm, m, 1.0, nu, bcs, method="rcb", **opts)
par.set_initial("taylor_green", U=1.0, nu=nu)
for _ in range(10):
    ser.step(dt)
    par.step(dt)
u, p = par.gather("u"), par.gather("p")
if comm.rank == 0:
    print(json.dumps({"ranks": comm.size, "walls": walls, "scheme": par.face_interp,
                      "du": float(np.abs(u - ser.u).max() / np.abs(ser.u).max()),
                      "dp": float(np.abs((p - p.mean()) - (ser.p - ser.p.mean())).max() / np.abs(ser.p).max())}))
