"""Gaussian-vortex box of Table II meshed with prisms (unstructured variant).

Same domain as ``gaussian_box`` (7 r_c x 7 r_c x 0.4 r_c, r_c = 11.45 mm, centred on the
origin in x, y, z in [0, 0.4 r_c]): Frontal-Delaunay triangles in the xy plane with the mesh
size calibrated so that the number of triangles is about N^2 (as many prisms per layer as
the hex variant has hexahedra), extruded in nz layers into wedges.
Patches xmin, xmax, ymin, ymax (walls), zmin/zmax periodic.

Resolution: "N" (about N^2 triangles, 4 layers), "NxNZ" (e.g. "64x4", "64x1").
"""
from __future__ import annotations

import pathlib

try:
    from . import _gmsh_util as U
    from .gaussian_box import LO, HI, PATCHES, PERIODIC, WALLS, parse_res
except ImportError:
    import _gmsh_util as U
    from gaussian_box import LO, HI, PATCHES, PERIODIC, WALLS, parse_res

DEFAULT_RES = "64x4"


def build(resolution=DEFAULT_RES, path="gaussian_box_prism.msh") -> pathlib.Path:
    nx, ny, nz = parse_res(resolution)
    with U.session("gaussian_box_prism"):
        U.build_box(LO, HI, nx, ny, nz, kind="prism", periodic="z", n_tri=nx * ny)
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
