"""Taylor-Green box meshes for the icoFoam / ufvm side-by-side comparison.

[0, 2 pi] x [0, 2 pi] x [0, dz], N cells per side in x and y, ``nz`` layers in z
(dz = nz * 2 pi / N, i.e. cubic cells for hex), periodic declared in x, y and z
(node-for-node matched faces via gmsh setPeriodic).  Physical groups: ``fluid`` (3D) and
``xmin, xmax, ymin, ymax, zmin, zmax`` (2D).  Kinds: ``hex`` (transfinite quads
extruded), ``prism`` (about N^2 Frontal-Delaunay triangles extruded), ``tet``.

The box itself is built by ``meshes/_gmsh_util.build_box`` (the same builder that
``meshes/taylor_green_box.py`` uses), and *one* gmsh model is written twice:

* MSH 2.2 ASCII  -> input of OpenFOAM's ``gmshToFoam``
* MSH 4.1 binary -> input of ufvm (meshio)

so both codes see exactly the same nodes and cells.

    python benchmarks/openfoam/tg_mesh.py --n 32 --kind hex --out /tmp/tg32hex
    # -> /tmp/tg32hex.msh2 (2.2 ASCII) and /tmp/tg32hex.msh (4.1)
"""
from __future__ import annotations

import argparse
import math
import pathlib

import gmsh

from ufvm.mesh.library import _gmsh_util as U

L = 2 * math.pi
KINDS = ("hex", "prism", "tet")


def build(n: int, kind: str = "hex", out="tg", nz: int | None = None) -> dict:
    """Mesh the TG box and write ``<out>.msh2`` (MSH 2.2 ASCII) and ``<out>.msh`` (4.1).

    Returns {"msh22": Path, "msh41": Path, "n": n, "nz": nz, "kind": kind, "dz": dz,
    "cells": number of 3D elements}.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    if nz is None:
        nz = 2 if kind == "tet" else 1
    dz = nz * L / n
    out = pathlib.Path(out)
    if out.suffix in (".msh", ".msh2"):
        out = out.with_suffix("")
    out.parent.mkdir(parents=True, exist_ok=True)
    p22 = out.with_suffix(".msh2")
    p41 = out.with_suffix(".msh")
    with U.session(f"tg_{kind}_{n}"):
        U.build_box((0, 0, 0), (L, L, dz), n, n, nz, kind=kind, periodic="xyz")
        cells = U.count_elements(3)
        # 4.1 binary for ufvm (meshio)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 1)
        gmsh.write(str(p41))
        # 2.2 ASCII for gmshToFoam (same model, same nodes/elements)
        gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.write(str(p22))
    # gmsh appends nothing to explicit names, but be defensive about ".msh2" handling
    return {"msh22": p22, "msh41": p41, "n": n, "nz": nz, "kind": kind, "dz": dz,
            "cells": cells}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=32, help="cells per side in x and y")
    ap.add_argument("--kind", default="hex", choices=KINDS)
    ap.add_argument("--nz", type=int, default=None, help="layers in z (default 1; 2 for tet)")
    ap.add_argument("--out", required=True, help="output stem (writes STEM.msh2 and STEM.msh)")
    a = ap.parse_args(argv)
    r = build(a.n, a.kind, a.out, a.nz)
    print(f"{r['msh22']}  {r['msh41']}  cells={r['cells']}")


if __name__ == "__main__":
    main()
