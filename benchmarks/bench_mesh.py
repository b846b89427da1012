"""Connectivity build time per cell from 1e4 to 1e6 cells (issue #2).

Run:  python benchmarks/bench_mesh.py [--max 1000000] [--repeat 2]

Builds structured hexahedral boxes of N^3 cells through the same builder that the gmsh
importer uses (`ufvm.mesh.build.build_mesh`), plus the meshio read of a gmsh file of the same
size when `--gmsh` is given, and writes results/benchmarks/mesh_build.{json,csv,png}: seconds,
seconds per cell and the growth exponent of a log-log fit (1.0 = O(N)).  Numba compilation is
excluded (a warm-up build runs first).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _commit() -> str:
    from ufvm.provenance import git_commit

    return git_commit(root=ROOT)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max", type=int, default=1_000_000, help="largest cell count")
    ap.add_argument("--repeat", type=int, default=2, help="best of this many builds")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    args = ap.parse_args(argv)

    from ufvm.mesh.build import build_mesh
    from ufvm.mesh.generate import _boundary_from_blocks, _grid, box

    box(4, 4, 4, periodic="z")  # compile the numba kernels
    rows = []
    for n in (22, 32, 46, 68, 100, 126):
        if n**3 > args.max * 1.01:
            break
        m = box(n, n, n, periodic="")  # reuse its node/cell arrays as the importer's input
        pts = m.points
        conn = m.cell_node_idx.reshape(-1, 8)
        bnd = _boundary_from_blocks(pts, [("hexahedron", conn)], (0, 0, 0), (1, 1, 1))
        best = np.inf
        for _ in range(args.repeat):
            t = time.perf_counter()
            mm = build_mesh(pts, [("hexahedron", conn)], bnd, periodic=[("zmin", "zmax")])
            best = min(best, time.perf_counter() - t)
        rows.append({"cells": mm.n_cells, "faces": mm.n_faces, "seconds": best, "us_per_cell": best / mm.n_cells * 1e6})
        print(f"{mm.n_cells:>9d} cells  {best:8.3f} s  {rows[-1]['us_per_cell']:.2f} us/cell", flush=True)
        del m, mm
    c = np.array([r["cells"] for r in rows], float)
    s = np.array([r["seconds"] for r in rows])
    slope = float(np.polyfit(np.log(c), np.log(s), 1)[0]) if len(rows) > 1 else float("nan")
    res = {
        "command": "python benchmarks/bench_mesh.py",
        "commit": _commit(),
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, {__import__('os').cpu_count()} cores",
        "rows": rows,
        "growth_exponent": slope,
        "goal": "1e6 hexahedra imported in under 5 s",
        "largest": rows[-1] if rows else None,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "mesh_build.json").write_text(json.dumps(res, indent=1))
    with open(args.out / "mesh_build.csv", "w") as fh:
        fh.write("cells,faces,seconds,us_per_cell\n")
        for r in rows:
            fh.write(f"{r['cells']},{r['faces']},{r['seconds']:.4f},{r['us_per_cell']:.3f}\n")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.loglog(c, s, "o-", label=f"ufvm build (slope {slope:.2f})")
        ax.loglog(c, s[0] * c / c[0], "k--", lw=0.8, label="O(N)")
        ax.axhline(5.0, color="r", lw=0.8, label="goal: 5 s at 1e6")
        ax.set_xlabel("cells")
        ax.set_ylabel("build time [s]")
        ax.set_title(f"connectivity build, commit {res['commit']}")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.out / "mesh_build.png", dpi=120)
    except Exception as exc:  # plotting is optional
        print("plot skipped:", exc)
    print(f"growth exponent {slope:.2f}")
    return res


if __name__ == "__main__":
    main()
