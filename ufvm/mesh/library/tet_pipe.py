"""Circular pipe periodic along its axis, for a Hagen-Poiseuille test (verification mesh).

Pipe of radius R = 0.5 m and length L = 1 m along x (x in [0, L], axis y = z = 0),
unstructured Delaunay tetrahedra of edge size h = 2 R / N ("N cells across the diameter").
Patches: ``wall`` (r = R) and ``inlet`` (x = 0) / ``outlet`` (x = L), declared periodic to
gmsh (node-for-node matched).  Suffix "-prism": Frontal-Delaunay triangles of size h
in the cross-section extruded along x in round(L / h) layers (wedges) instead.
The polygonal wall makes the mesh volume slightly less than pi R^2 L (relative deficit
about (2 pi / n_wall)^2 / 6 for n_wall segments on the circle).

Resolution: "N[-prism]" (default 8), tiny 4 / small 8 / medium 16 / large 32.
"""
from __future__ import annotations

import math
import pathlib

import gmsh

try:
    from . import _gmsh_util as U
except ImportError:
    import _gmsh_util as U

R = 0.5
L = 1.0
PATCHES = ["wall", "inlet", "outlet"]
PERIODIC = [("inlet", "outlet")]
WALLS = ["wall"]
DEFAULT_RES = "8"
RESOLUTIONS = {"tiny": "4", "small": "8", "medium": "16", "large": "32"}


def parse_res(res) -> tuple[int, str]:
    res = str(res).lower()
    kind = "tet"
    if res.endswith("-prism"):
        kind, res = "prism", res[: -len("-prism")]
    return int(RESOLUTIONS.get(res, res)), kind


def build(resolution=DEFAULT_RES, path="tet_pipe.msh") -> pathlib.Path:
    n, kind = parse_res(resolution)
    h = 2 * R / n
    with U.session("tet_pipe"):
        occ = gmsh.model.occ
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        if kind == "tet":
            vol = occ.addCylinder(0, 0, 0, L, 0, 0, R)
            occ.synchronize()
            gmsh.option.setNumber("Mesh.Algorithm3D", 1)
            gmsh.option.setNumber("Mesh.OptimizeNetgen", 1)  # better face orthogonality
            sc = 2 * R
            inlet = U.entities_in_box(2, (0, -R, -R), (0, R, R), sc)
            outlet = U.entities_in_box(2, (L, -R, -R), (L, R, R), sc)
            wall = [t for _, t in gmsh.model.getEntities(2) if t not in inlet + outlet]
        else:
            disk = occ.addDisk(0, 0, 0, R, R)
            occ.rotate([(2, disk)], 0, 0, 0, 0, 1, 0, math.pi / 2)  # normal along x
            occ.synchronize()
            out = occ.extrude([(2, disk)], L, 0, 0, numElements=[max(1, round(L / h))],
                              recombine=True)
            occ.synchronize()
            inlet, outlet = [disk], [out[0][1]]
            vol = out[1][1]
            wall = [t for d, t in out[2:] if d == 2]
        U.set_periodic(2, outlet, inlet, (L, 0, 0))
        U.physical(3, [vol], "fluid")
        U.physical(2, wall, "wall")
        U.physical(2, inlet, "inlet")
        U.physical(2, outlet, "outlet")
        gmsh.model.mesh.generate(3)
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
