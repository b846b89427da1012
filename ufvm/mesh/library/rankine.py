"""Cylindrical Rankine-vortex domain of Finn, Shams & Apte (2010), section III B / Table III.

Disc of radius R = 5 r_c (r_c = 9.486 mm, Table III; R = 47.43 mm, see docs/decisions.md
"Rankine domain": the paper does not give R) centred on the origin, extruded along z over
L_z = 0.2 r_c (1.897 mm; the flow is planar, the paper gives no L_z) in N_z layers.
Frontal-Delaunay triangles in the plane, calibrated so that the number of triangles in the
disc is about N_xy^2 (the paper's "N_xy^2 x N_z" grid sizes), extruded into prisms.
Patches: ``wall`` (no-slip, r = R) and the periodic pair zmin/zmax.

Resolutions (N_xy^2 x N_z):  tiny 59^2 x 2 (tests), small 118^2 x 3, medium 236^2 x 4,
large 472^2 x 8 (Table III; generated on demand).  Also "NxNZ" (e.g. "100x2").
Suffix "-core" (e.g. "small-core"): same number of triangles, but the size field is
graded so that cells inside r < 1.5 r_c are CORE_RATIO times smaller than at the wall.
"""
from __future__ import annotations

import math
import pathlib

import gmsh

try:
    from . import _gmsh_util as U
except ImportError:
    import _gmsh_util as U

R_C = 9.486e-3          # m, Table III
R = 5.0 * R_C           # m, outer (no-slip wall) radius; docs/decisions.md
LZ = 0.2 * R_C          # m, periodic length in z; docs/decisions.md
CORE_RATIO = 2.0        # "-core" variants: h(wall) / h(core)

PATCHES = ["wall", "zmin", "zmax"]
PERIODIC = [("zmin", "zmax")]
WALLS = ["wall"]
RESOLUTIONS = {"tiny": (59, 2), "small": (118, 3), "medium": (236, 4), "large": (472, 8)}
DEFAULT_RES = "small"


def parse_res(res) -> tuple[int, int, bool]:
    res = str(res).lower()
    core = res.endswith("-core")
    if core:
        res = res[: -len("-core")]
    if res in RESOLUTIONS:
        n, nz = RESOLUTIONS[res]
    else:
        parts = [int(p) for p in res.split("x")]
        if len(parts) != 2:
            raise ValueError(f"bad resolution {res!r}: expected one of {list(RESOLUTIONS)} "
                             "or NxNZ, optionally with suffix -core")
        n, nz = parts
    return n, nz, core


def build(resolution=DEFAULT_RES, path="rankine.msh") -> pathlib.Path:
    n, nz, core = parse_res(resolution)
    n_target = n * n
    with U.session("rankine"):
        occ = gmsh.model.occ
        disk = occ.addDisk(0, 0, 0, R, R)
        occ.synchronize()
        h = U.triangle_size_for_count(math.pi * R * R, n_target)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        if core:
            # h(r) = h_c for r < 1.5 r_c, linear up to CORE_RATIO h_c at r = R
            # integral of 1/h^2 over the disc for h = 1 in the core -> core size h_c
            rs = 1.5 * R_C
            nr = 2000
            acc = math.pi * rs * rs
            for i in range(nr):
                r = rs + (R - rs) * (i + 0.5) / nr
                hr = 1 + (CORE_RATIO - 1) * (r - rs) / (R - rs)
                acc += 2 * math.pi * r * (R - rs) / nr / hr ** 2
            h_c = U.triangle_size_for_count(acc, n_target)
            fld = gmsh.model.mesh.field
            f_d = fld.add("Distance")  # distance to the wall circle, d = R - r
            fld.setNumbers(f_d, "CurvesList",
                           [t for _, t in gmsh.model.getBoundary([(2, disk)])])
            fld.setNumber(f_d, "Sampling", 400)
            f_t = fld.add("Threshold")
            fld.setNumber(f_t, "InField", f_d)
            fld.setNumber(f_t, "SizeMin", CORE_RATIO * h_c)   # at the wall (d <= 0)
            fld.setNumber(f_t, "SizeMax", h_c)                # in the core (r <= 1.5 r_c)
            fld.setNumber(f_t, "DistMin", 0.0)
            fld.setNumber(f_t, "DistMax", R - rs)
            fld.setAsBackgroundMesh(f_t)
        else:
            gmsh.option.setNumber("Mesh.MeshSizeMin", h)
            gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        U.calibrate_triangles([disk], n_target)
        out = occ.extrude([(2, disk)], 0, 0, LZ, numElements=[nz], recombine=True)
        occ.synchronize()
        top = out[0][1]
        vol = out[1][1]
        side = [t for d, t in out[2:] if d == 2]
        U.set_periodic(2, [top], [disk], (0, 0, LZ))
        U.physical(3, [vol], "fluid")
        U.physical(2, side, "wall")
        U.physical(2, [disk], "zmin")
        U.physical(2, [top], "zmax")
        gmsh.model.mesh.generate(3)
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
