"""Small tetrahedral box, periodic in all three directions (verification mesh).

Unit box [0, 1]^3 meshed with unstructured (Delaunay) tetrahedra of edge size about 1/N,
the three pairs of opposite faces declared periodic to gmsh (node-for-node matched).
Patches xmin..zmax; pass only the pairs you want to ``ufvm.mesh.load`` - the others stay
ordinary boundary patches (e.g. ``periodic=[("zmin", "zmax")]`` for walls in x and y).

Resolution: "N" (edge size 1/N) or tiny 4 / small 8 / medium 16 / large 32; default 8.
"""
from __future__ import annotations

import pathlib

try:
    from . import _gmsh_util as U
except ImportError:
    import _gmsh_util as U

L = 1.0
PATCHES = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
PERIODIC = [("xmin", "xmax"), ("ymin", "ymax"), ("zmin", "zmax")]
WALLS: list[str] = []
DEFAULT_RES = "8"
RESOLUTIONS = {"tiny": "4", "small": "8", "medium": "16", "large": "32"}


def parse_res(res) -> int:
    """'small' -> 8, '12' -> 12 (the edge size is 1/N)."""
    n = int(RESOLUTIONS.get(str(res), str(res)))
    if n < 1:
        raise ValueError(f"bad resolution {res!r}: expected N >= 1 or one of {list(RESOLUTIONS)}")
    return n


def build(resolution=DEFAULT_RES, path="tet_box.msh") -> pathlib.Path:
    n = parse_res(resolution)
    with U.session("tet_box"):
        U.build_box((0, 0, 0), (L, L, L), n, n, n, kind="tet", periodic="xyz")
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
