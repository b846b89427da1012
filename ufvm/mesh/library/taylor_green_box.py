"""Periodic (x, y, z) box for Taylor-Green-vortex convergence studies (verification mesh).

[0, 2 pi] x [0, 2 pi] x [0, L_z] with N cells per side in x, y and L_z = n_z * 2 pi / N
(cubic cells for hex), periodic in x, y and z (three node-for-node matched pairs).
Cell kinds (suffix): "-hex" (default; transfinite quads extruded), "-prism" (about N^2
Frontal-Delaunay triangles extruded in n_z layers), "-tet" (Delaunay tetrahedra of edge
2 pi / N; n_z defaults to 2 for tets so that the slab is two cells thick).

Resolution: "N[-kind]" or "NxNZ[-kind]", e.g. "32", "64-prism", "16x2-tet".  A 3-level
refinement study: 16, 32, 64 (all kinds build in well under a few seconds).
"""
from __future__ import annotations

import math
import pathlib

try:
    from . import _gmsh_util as U
except ImportError:
    import _gmsh_util as U

L = 2 * math.pi
PATCHES = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
PERIODIC = [("xmin", "xmax"), ("ymin", "ymax"), ("zmin", "zmax")]
WALLS: list[str] = []
KINDS = ("hex", "prism", "tet")
DEFAULT_RES = "32"


def parse_res(res) -> tuple[int, int, str]:
    res = str(res).lower()
    kind = "hex"
    for k in KINDS:
        if res.endswith("-" + k):
            kind, res = k, res[: -len(k) - 1]
    parts = [int(p) for p in res.split("x")]
    if len(parts) == 1:
        n, nz = parts[0], (2 if kind == "tet" else 1)
    elif len(parts) == 2:
        n, nz = parts
    else:
        raise ValueError(f"bad resolution {res!r}: expected N[-kind] or NxNZ[-kind]")
    return n, nz, kind


def build(resolution=DEFAULT_RES, path="taylor_green_box.msh") -> pathlib.Path:
    n, nz, kind = parse_res(resolution)
    lz = nz * L / n
    with U.session("taylor_green_box"):
        U.build_box((0, 0, 0), (L, L, lz), n, n, nz, kind=kind, periodic="xyz")
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
