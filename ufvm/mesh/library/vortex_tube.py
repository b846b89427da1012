"""Vortex-tube channel of Finn, Shams & Apte (2010), section IV A, Table IV and Fig. 8.

Half domain below the symmetry plane Y = 0: X in [0, 1] m (10 h_jet), Y in [-0.15, 0] m
(1.5 h_jet), Z in [0, 0.005] m (h_jet / 20), h_jet = 0.1 m.  Structured hexahedra
(transfinite quads in XY extruded in Z).  The Y direction is two blocks so that a node line
lies exactly on Y = -h_jet/2 = -0.05 m, the edge of the inlet jet:
    jet block    Y in [-0.05, 0]     ny_jet cells
    lower block  Y in [-0.15, -0.05] ny - ny_jet cells
Table IV's 800 x 121 x 4 ("full") is split 40 + 81 (docs/decisions.md "Vortex-tube grid"):
Delta = 1.25 mm (h_jet/Delta = 80, as the paper states) in X and in the jet block, 0.1/81 =
1.235 mm in the lower block.  "uniform" is 800 x 120 x 4 with Delta = 1.25 mm everywhere.

Patches: inlet (X = 0, -0.05 < Y < 0), inlet_wall (X = 0, Y < -0.05), outlet (X = 1),
bottom (Y = -0.15, no-slip), symmetry (Y = 0, free slip), zmin/zmax (periodic pair).

Resolutions: full 800x121x4, full-2d 800x121x1, uniform 800x120x4, half 400x61x2,
quarter 200x31x1, tiny 40x7x1; a scale factor s (e.g. "0.5": round(800 s) x
round(120 s)+1 x max(1, round(4 s))); or explicit "NXxNYxNZ" (ny_jet = round(ny/3)).
"""
from __future__ import annotations

import pathlib

import gmsh

try:
    from . import _gmsh_util as U
except ImportError:
    import _gmsh_util as U

H_JET = 0.1              # m, Table IV
LX = 10 * H_JET          # 1 m
Y_BOTTOM = -1.5 * H_JET  # -0.15 m (no-slip wall); the symmetry plane is Y = 0
Y_JET = -0.5 * H_JET     # -0.05 m, edge of the inlet jet
LZ = H_JET / 20          # 0.005 m
Y_PATH = -0.27 * H_JET   # vortex path Y/h_jet = -0.27 (section IV A)

PATCHES = ["inlet", "inlet_wall", "outlet", "bottom", "symmetry", "zmin", "zmax"]
PERIODIC = [("zmin", "zmax")]
WALLS = ["inlet_wall", "bottom"]
RESOLUTIONS = {"full": "800x121x4", "full-2d": "800x121x1", "uniform": "800x120x4",
               "half": "400x61x2", "quarter": "200x31x1", "tiny": "40x7x1"}
DEFAULT_RES = "full"


def parse_res(res) -> tuple[int, int, int, int]:
    """-> (nx, ny, nz, ny_jet)."""
    res = RESOLUTIONS.get(str(res), str(res))
    if "x" not in res:
        s = float(res)
        nx, ny, nz = round(800 * s), round(120 * s) + 1, max(1, round(4 * s))
        ny_jet = round(40 * s)
    else:
        nx, ny, nz = (int(p) for p in res.lower().split("x"))
        ny_jet = round(ny * (-Y_JET) / (-Y_BOTTOM))
    if not (0 < ny_jet < ny) or nx < 1 or nz < 1:
        raise ValueError(f"bad resolution {res!r}")
    return nx, ny, nz, ny_jet


def build(resolution=DEFAULT_RES, path="vortex_tube.msh") -> pathlib.Path:
    nx, ny, nz, ny_jet = parse_res(resolution)
    ny_low = ny - ny_jet
    with U.session("vortex_tube"):
        g = gmsh.model.geo
        p_bl, p_br = g.addPoint(0, Y_BOTTOM, 0), g.addPoint(LX, Y_BOTTOM, 0)
        p_jl, p_jr = g.addPoint(0, Y_JET, 0), g.addPoint(LX, Y_JET, 0)
        p_tl, p_tr = g.addPoint(0, 0, 0), g.addPoint(LX, 0, 0)
        c_bot = g.addLine(p_bl, p_br)
        c_rlo = g.addLine(p_br, p_jr)
        c_mid = g.addLine(p_jr, p_jl)
        c_llo = g.addLine(p_jl, p_bl)
        c_rup = g.addLine(p_jr, p_tr)
        c_top = g.addLine(p_tr, p_tl)
        c_lup = g.addLine(p_tl, p_jl)
        s_lo = g.addPlaneSurface([g.addCurveLoop([c_bot, c_rlo, c_mid, c_llo])])
        s_up = g.addPlaneSurface([g.addCurveLoop([-c_mid, c_rup, c_top, c_lup])])
        for c in (c_bot, c_mid, c_top):
            g.mesh.setTransfiniteCurve(c, nx + 1)
        for c in (c_rlo, c_llo):
            g.mesh.setTransfiniteCurve(c, ny_low + 1)
        for c in (c_rup, c_lup):
            g.mesh.setTransfiniteCurve(c, ny_jet + 1)
        for s in (s_lo, s_up):
            g.mesh.setTransfiniteSurface(s)
            g.mesh.setRecombine(2, s)
        out = g.extrude([(2, s_lo), (2, s_up)], 0, 0, LZ, numElements=[nz], recombine=True)
        g.synchronize()
        vols = [t for d, t in out if d == 3]
        lo, hi = (0, Y_BOTTOM, 0), (LX, 0, LZ)
        f = U.box_faces(lo, hi)
        inlet = U.entities_in_box(2, (0, Y_JET, 0), (0, 0, LZ), LX)
        inlet_wall = U.entities_in_box(2, (0, Y_BOTTOM, 0), (0, Y_JET, 0 + LZ), LX)
        zmin = sorted(f["zmin"])
        zmax = [U.entities_in_box(2, *_shifted_bbox(s, LZ), LX)[0] for s in zmin]
        U.set_periodic(2, zmax, zmin, (0, 0, LZ))
        U.physical(3, vols, "fluid")
        U.physical(2, inlet, "inlet")
        U.physical(2, inlet_wall, "inlet_wall")
        U.physical(2, f["xmax"], "outlet")
        U.physical(2, f["ymin"], "bottom")
        U.physical(2, f["ymax"], "symmetry")
        U.physical(2, zmin, "zmin")
        U.physical(2, zmax, "zmax")
        gmsh.model.mesh.generate(3)
        import numpy as np
        U.snap_to_lattice([U.lattice(0, LX, nx),
                           np.concatenate([U.lattice(Y_BOTTOM, Y_JET, ny_low),
                                           U.lattice(Y_JET, 0, ny_jet)]),
                           U.lattice(0, LZ, nz)])
        return U.write(path)


def _shifted_bbox(surface: int, dz: float):
    x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(2, surface)
    return (x0, y0, z0 + dz), (x1, y1, z1 + dz)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
