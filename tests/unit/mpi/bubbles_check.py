"""``mpiexec -n N python tests/unit/mpi/bubbles_check.py``: 400 bubbles in a periodic tet box,
tracked serially and over N ranks through 6 moves of up to 0.4 hex-cell widths per axis (periodic faces
crossed), migrating between ranks; one JSON line from rank 0 (tests/unit/test_mpi.py)."""

import json
import sys

import numpy as np
from mpi4py import MPI

from ufvm.bubbles.cloud import BubbleCloud
from ufvm.bubbles.search import CellTracker
from ufvm.mesh.generate import box
from ufvm.parallel.bubbles import gather_cloud, migrate, owned_cloud
from ufvm.parallel.halo import build_plan
from ufvm.parallel.partition import partition_cells
from ufvm.parallel.submesh import local_mesh

comm = MPI.COMM_WORLD
m = box(10, 10, 4, hi=(1, 1, 0.4), periodic="xyz", kind="tet")
part = partition_cells(m, comm.size, "rcb")
plan = build_plan(m, part, comm.rank, int(sys.argv[1]) if len(sys.argv) > 1 else 3)
lm, _ = local_mesh(m, plan)
rng = np.random.default_rng(5)
nb = 400
x0 = rng.uniform([0, 0, 0], [1, 1, 0.4], (nb, 3))
ser = BubbleCloud.create(x0, d=1e-3)
T = CellTracker(m)
T.seed(ser)
loc = owned_cloud(ser, ser.cell.copy(), plan, part)
TL = CellTracker(lm)
moved = 0
for k in range(6):
    disp = rng.uniform(-0.04, 0.04, (nb, 3)) * [1, 1, 0.4]  # the same for both: by bubble id (under a cell)
    xs = ser.x + disp[ser.id]
    xn, un, _ = T.move(ser, np.arange(ser.n), ser.x.copy(), xs, ser.u.copy())
    ser.x[:] = xn
    xl = loc.x + disp[loc.id]
    xn, un, _ = TL.move(loc, np.arange(loc.n), loc.x.copy(), xl, loc.u.copy())
    loc.x[:] = xn
    loc, sent = migrate(comm, plan, part, loc)
    moved += comm.allreduce(sent)
    own_ok = bool((loc.cell < plan.n_owned).all())
allc = gather_cloud(comm, plan, loc)
if comm.rank == 0:
    print(json.dumps({"ranks": comm.size, "n": int(allc.n), "ids_ok": bool(np.array_equal(allc.id, ser.id)),
                      "cells_ok": bool(np.array_equal(allc.cell, ser.cell)), "x_diff": float(np.abs(allc.x - ser.x).max()),
                      "migrated": int(moved), "wrapped": int(ser.counts.get("wrapped", 0)), "owned_ok": own_ok}))
