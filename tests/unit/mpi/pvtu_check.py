"""``mpiexec -n N python tests/unit/mpi/pvtu_check.py OUTDIR``: each rank writes its piece of a
Taylor-Green field, rank 0 the .pvtu and a PVD series; rank 0 reads them back with pyvista and
prints one JSON line (tests/unit/test_mpi.py)."""

import json
import logging
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

from ufvm.io.vtk import PVDWriter
from ufvm.mesh.generate import box
from ufvm.parallel.dsolver import PartitionedFlowSolver
from ufvm.parallel.pvtu import owned_view, write_pvtu

logging.disable(logging.INFO)
out = Path(sys.argv[1])
comm = MPI.COMM_WORLD
m = box(12, 12, 2, hi=(2 * np.pi, 2 * np.pi, np.pi / 3), periodic="xyz", kind="prism")
s = PartitionedFlowSolver(comm, m, 1.0, 0.05, {}, method="rcb")
s.set_initial("taylor_green", U=1.0, nu=0.05)
no = s.plan.n_owned
view = owned_view(s.mesh, no)
pvd = PVDWriter(out / "fields.pvd") if comm.rank == 0 else None
for k in range(2):
    if k:
        s.step(0.05)
    f = write_pvtu(comm, out / f"fields_{k:04d}.pvtu", view, {"u": s.u[:no], "p": s.p[:no]}, s.plan.owned, time=s.t)
    if pvd is not None:
        pvd.add(s.t, f)
u = s.gather("u")
if comm.rank == 0:
    import pyvista as pv

    g = pv.read(out / "fields_0001.pvtu")
    ids = np.asarray(g.cell_data["global_cell_id"])
    series = pv.get_reader(str(out / "fields.pvd"))
    print(json.dumps({"n_cells": int(g.n_cells), "mesh_cells": m.n_cells, "ids_ok": bool(np.array_equal(np.sort(ids), np.arange(m.n_cells))),
                      "u_diff": float(np.abs(np.asarray(g.cell_data["u"]) - u[ids]).max()),
                      "times": [float(t) for t in series.time_values]}))
