"""Reaction-force error of the volumetric coupling on the three Rankine meshes (section III.B,
issue #5 show 6).

The section III.B bubble (d_b = 100 um, rho_b = 1 kg/m^3, r_0 = 0.95 r_c) sits in the analytic
Rankine vortex (Table III) with a slip velocity; its forces (eqs 5-10) are evaluated with the
exact liquid fields, and the volumetric coupling distributes the reaction (eq. 13) and the
displaced volume (A.11) on each cylindrical mesh.  Reported per mesh: the error of the total
reaction against the analytic one (conservation: round-off), of its torque about the vortex axis,
the kernel-centroid error and the L2 error of the force density against the continuous Gaussian.

    python cases/rankine_reaction/run.py [--levels tiny,small,medium] [--width 1.0]

Writes results/rankine_reaction/reaction.{csv,json}.  Cost: dominated by the mesh imports
(seconds for tiny/small, about a minute for medium).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", default="tiny,small,medium")
    ap.add_argument("--width", type=float, default=1.0, help="kernel width in local cell sizes")
    ap.add_argument("--slip", type=float, default=0.05, help="slip velocity [m/s] along x")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "rankine_reaction")
    a = ap.parse_args(argv)
    from ufvm.case.loader import build_shipped_mesh, read_mesh
    from ufvm.coupling.verify import rankine_reaction_check

    rows = []
    work = ROOT / "meshes" / "cache"
    work.mkdir(parents=True, exist_ok=True)
    for lvl in a.levels.split(","):
        t0 = time.perf_counter()
        msh = build_shipped_mesh("rankine", lvl, work / f"rankine-{lvl}.msh")
        mesh = read_mesh(msh, ["zmin:zmax"])
        for mode in ("two-way", "volumetric"):
            r = rankine_reaction_check(mesh, slip=(a.slip, 0.0, 0.0), width=a.width, unit="cells", mode=mode)
            row = {"level": lvl, "cells": mesh.n_cells, "mode": mode, "sigma_m": r["sigma"], "h_m": r["h"],
                   "total_error": r["total_error"], "torque_error": r["torque_error"],
                   "centroid_error": r["centroid_error"], "l2_error": r["l2_error"],
                   "reaction_N": np.asarray(r["reaction"]).tolist(), "kernel_cells": r["cells"],
                   "seconds": round(time.perf_counter() - t0, 2)}
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k != "reaction_N"}), flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    keys = [k for k in rows[0] if k != "reaction_N"]
    with open(a.out / "reaction.csv", "w") as fh:
        fh.write(",".join(keys) + "\n")
        for r in rows:
            fh.write(",".join(str(r[k]) for k in keys) + "\n")
    from ufvm.provenance import git_commit

    commit = git_commit(root=ROOT)
    (a.out / "reaction.json").write_text(json.dumps({"command": "python " + " ".join(["cases/rankine_reaction/run.py", *sys.argv[1:]]),
                                                       "commit": commit, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
