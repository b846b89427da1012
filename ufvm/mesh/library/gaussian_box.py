"""Gaussian-vortex box of Finn, Shams & Apte (2010), section III A / Table II.

Domain 7 r_c x 7 r_c x 0.4 r_c with r_c = 11.45 mm (80.15 x 80.15 x 4.58 mm), centred on the
origin in x, y (the vortex sits at the origin), z in [0, 0.4 r_c].  Table II gives
Delta = 1.25 mm and 64 x 64 x 4 grid points; 7 r_c / 64 = 1.252 mm, so we keep the domain
7 r_c and 64 cells per side (the 0.2 % difference in Delta is immaterial).

Structured hexahedra: transfinite + recombined quads in xy, extruded in nz layers.
Patches xmin, xmax, ymin, ymax (no-slip walls in the case) and zmin/zmax (periodic pair).

Resolution: "N" (N x N x 4), "NxNZ" (e.g. "64x4", or "64x1" for a one-cell-thick 2D
variant) or "NXxNYxNZ".  Default "64x4" = Table II.
"""
from __future__ import annotations

import pathlib

try:
    from . import _gmsh_util as U
except ImportError:  # run as a script: meshes/ is sys.path[0]
    import _gmsh_util as U

R_C = 11.45e-3                     # m, Table II
LX = LY = 7.0 * R_C                # 80.15 mm
LZ = 0.4 * R_C                     # 4.58 mm
LO = (-LX / 2, -LY / 2, 0.0)
HI = (LX / 2, LY / 2, LZ)

PATCHES = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
PERIODIC = [("zmin", "zmax")]
WALLS = ["xmin", "xmax", "ymin", "ymax"]
DEFAULT_RES = "64x4"
RESOLUTIONS = {"paper": "64x4", "2d": "64x1", "coarse": "32x2", "tiny": "16x2"}


def parse_res(res) -> tuple[int, int, int]:
    """'64' -> (64, 64, 4); '64x1' -> (64, 64, 1); '64x32x2' -> (64, 32, 2)."""
    res = RESOLUTIONS.get(str(res), str(res))
    parts = [int(p) for p in res.lower().split("x")]
    if len(parts) == 1:
        return parts[0], parts[0], 4
    if len(parts) == 2:
        return parts[0], parts[0], parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise ValueError(f"bad resolution {res!r}: expected N, NxNZ or NXxNYxNZ")


def build(resolution=DEFAULT_RES, path="gaussian_box.msh") -> pathlib.Path:
    nx, ny, nz = parse_res(resolution)
    with U.session("gaussian_box"):
        U.build_box(LO, HI, nx, ny, nz, kind="hex", periodic="z")
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
