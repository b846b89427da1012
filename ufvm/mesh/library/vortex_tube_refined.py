"""Vortex-tube channel (Table IV, Fig. 8), unstructured, refined along the vortex path only.

Same half domain and patches as ``vortex_tube`` (X in [0, 1], Y in [-0.15, 0],
Z in [0, 0.005] m; inlet -0.05 < Y < 0 at X = 0 exact, a mesh node at Y = -0.05).
The vortex rolls up at the jet edge (Y = -h_jet/2) and then travels along
Y/h_jet = -0.27 (section IV A, Fig. 10) with a core of ~20 grid points per diameter
(r_core ~ 12.5 mm) and the bubbles injected below and in front of it, so the band
Y in [Y_BAND, 0] with Y_BAND = -0.065 m (path - 3 r_core) keeps the paper's spacing h_f;
below it the size grows linearly to COARSE * h_f at the no-slip bottom wall.
Quad-dominant (Blossom recombination) mesh in XY, extruded in Z -> hexahedra (plus a few
prisms where a triangle is left); suffix "-tri" for an all-triangle/prism variant.

Resolutions: full (h_f = 1.25 mm, 4 layers), full-2d (1.25 mm, 1), half (2.5 mm, 2), quarter (5 mm, 1),
tiny (20 mm, 1); suffix "-tri".
"""
from __future__ import annotations

import pathlib

import gmsh

try:
    from . import _gmsh_util as U
    from .vortex_tube import H_JET, LX, LZ, PATCHES, PERIODIC, WALLS, Y_BOTTOM, Y_JET, Y_PATH
except ImportError:
    import _gmsh_util as U
    from vortex_tube import H_JET, LX, LZ, PATCHES, PERIODIC, WALLS, Y_BOTTOM, Y_JET, Y_PATH

Y_BAND = -0.065          # m, lower edge of the refined band (path -0.027 minus ~3 r_core)
COARSE = 4.0             # h(bottom wall) / h_f
RESOLUTIONS = {"full": (1.25e-3, 4), "full-2d": (1.25e-3, 1), "half": (2.5e-3, 2), "quarter": (5e-3, 1),
               "tiny": (20e-3, 1)}
DEFAULT_RES = "full"


def parse_res(res) -> tuple[float, int, bool]:
    res = str(res).lower()
    tri = res.endswith("-tri")
    if tri:
        res = res[: -len("-tri")]
    if res not in RESOLUTIONS:
        raise ValueError(f"bad resolution {res!r}: expected one of {list(RESOLUTIONS)} "
                         "optionally with suffix -tri")
    h, nz = RESOLUTIONS[res]
    return h, nz, tri


def build(resolution=DEFAULT_RES, path="vortex_tube_refined.msh") -> pathlib.Path:
    h, nz, tri = parse_res(resolution)
    with U.session("vortex_tube_refined"):
        g = gmsh.model.geo
        p = [g.addPoint(0, Y_BOTTOM, 0), g.addPoint(LX, Y_BOTTOM, 0), g.addPoint(LX, 0, 0),
             g.addPoint(0, 0, 0), g.addPoint(0, Y_JET, 0)]
        c = [g.addLine(p[0], p[1]), g.addLine(p[1], p[2]), g.addLine(p[2], p[3]),
             g.addLine(p[3], p[4]), g.addLine(p[4], p[0])]
        s = g.addPlaneSurface([g.addCurveLoop(c)])
        if not tri:
            g.mesh.setRecombine(2, s)
        g.synchronize()
        fld = gmsh.model.mesh.field
        f = fld.add("MathEval")
        fld.setString(f, "F", f"{h}*(1+{COARSE - 1}*max(0,{Y_BAND}-y)/{Y_BAND - Y_BOTTOM})")
        fld.setAsBackgroundMesh(f)
        for opt, val in (("Mesh.MeshSizeFromPoints", 0), ("Mesh.MeshSizeFromCurvature", 0),
                         ("Mesh.MeshSizeExtendFromBoundary", 0),
                         ("Mesh.Algorithm", 6 if tri else 8),
                         ("Mesh.RecombinationAlgorithm", 1)):
            gmsh.option.setNumber(opt, val)
        out = g.extrude([(2, s)], 0, 0, LZ, numElements=[nz], recombine=True)
        g.synchronize()
        top, vol = out[0][1], out[1][1]
        sc = LX
        inlet = U.entities_in_box(2, (0, Y_JET, 0), (0, 0, LZ), sc)
        inlet_wall = U.entities_in_box(2, (0, Y_BOTTOM, 0), (0, Y_JET, LZ), sc)
        faces = U.box_faces((0, Y_BOTTOM, 0), (LX, 0, LZ))
        U.set_periodic(2, [top], [s], (0, 0, LZ))
        U.physical(3, [vol], "fluid")
        U.physical(2, inlet, "inlet")
        U.physical(2, inlet_wall, "inlet_wall")
        U.physical(2, faces["xmax"], "outlet")
        U.physical(2, faces["ymin"], "bottom")
        U.physical(2, faces["ymax"], "symmetry")
        U.physical(2, [s], "zmin")
        U.physical(2, [top], "zmax")
        gmsh.model.mesh.generate(3)
        U.snap_to_lattice([[0, LX], [Y_BOTTOM, Y_JET, 0], U.lattice(0, LZ, nz)])
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
