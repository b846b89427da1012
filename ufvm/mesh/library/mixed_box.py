"""Mixed-element box with every cell type: wedges | hexahedra | pyramids | tetrahedra.

Verification mesh (not from the paper) so that every cell type of the Mesh contract
(VTK 13 wedge, 12 hex, 14 pyramid, 10 tet) and every face type (tri, quad) meets every
kind of neighbour.  [0, 1] x [0, 1] x [0, L_z] with N x N x n_z structured cells
(L_z = n_z / N, cubic cells), split by x-quarters:
    x in [0, 1/4]    each hex cut along its 0-2 diagonal plane into 2 wedges
    x in [1/4, 1/2]  hexahedra
    x in [1/2, 3/4]  each hex cut into 6 pyramids around a centre node (a face shared
                     with the tetrahedral quarter is cut into 2 tetrahedra instead)
    x in [3/4, 1]    each hex cut into 12 tetrahedra around a centre node (each quad face
                     split through its lexicographically smallest (i, j, k) node, which
                     is translation invariant, so the periodic z faces still match)
Patches xmin, xmax, ymin, ymax, zmin, zmax; zmin/zmax declared periodic to gmsh.

Why not gmsh's own hex-tet transition (transfinite hex volume + Delaunay tets, gmsh adds
pyramids on the shared quads)?  With gmsh 4.15 that produced folded (overlapping)
tetrahedra for N >= 6 (cell volumes summed to 1.0003x the box, caught by the volume
check), so the cells are built here in numpy and written through the gmsh API as a
discrete model (still a regular MSH 4.1 file with physical groups and $Periodic).

Resolution: "N" or "NxNZ" (N a multiple of 4), default "8x2".
"""
from __future__ import annotations

import pathlib

import gmsh
import numpy as np

try:
    from . import _gmsh_util as U
except ImportError:
    import _gmsh_util as U

PATCHES = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"]
PERIODIC = [("zmin", "zmax")]
WALLS = ["xmin", "xmax", "ymin", "ymax"]
DEFAULT_RES = "8x2"
GMSH_TYPE = {"tri": 2, "quad": 3, "tet": 4, "hex": 5, "wedge": 6, "pyramid": 7}
# outward node cycles of a hex's faces (VTK order) and the neighbour offset across each
HEX_FACES = [((0, 3, 2, 1), (0, 0, -1)), ((4, 5, 6, 7), (0, 0, 1)),
             ((0, 1, 5, 4), (0, -1, 0)), ((1, 2, 6, 5), (1, 0, 0)),
             ((2, 3, 7, 6), (0, 1, 0)), ((3, 0, 4, 7), (-1, 0, 0))]
FACE_PATCH = {(0, 0, -1): "zmin", (0, 0, 1): "zmax", (0, -1, 0): "ymin",
              (1, 0, 0): "xmax", (0, 1, 0): "ymax", (-1, 0, 0): "xmin"}
WEDGE, HEX, PYR, TET = 0, 1, 2, 3


def parse_res(res) -> tuple[int, int]:
    parts = [int(p) for p in str(res).lower().split("x")]
    n, nz = (parts[0], 2) if len(parts) == 1 else parts
    if n % 4 or n < 4 or nz < 1:
        raise ValueError(f"bad resolution {res!r}: N must be a multiple of 4")
    return n, nz


def cells(n: int, nz: int):
    """-> points (P, 3), volume cells {kind: (m, k)}, boundary faces {patch: {tri|quad: ..}}."""
    h = 1.0 / n
    ijk = np.array([(i, j, k) for k in range(nz + 1) for j in range(n + 1)
                    for i in range(n + 1)], dtype=np.int64)
    pts = [ijk * h]
    key = {tuple(r): q for q, r in enumerate(ijk)}  # node -> integer coordinates (i, j, k)
    nid = lambda i, j, k: i + (n + 1) * (j + (n + 1) * k)  # noqa: E731
    region = lambda i: (4 * i) // n  # noqa: E731
    vol = {"wedge": [], "hex": [], "pyramid": [], "tet": []}
    bnd = {p: {"tri": [], "quad": []} for p in PATCHES}
    inv = {q: r for r, q in key.items()}
    n_pts = len(ijk)
    centres = []

    def split(cyc):
        """Two triangles of an (outward) quad cycle through its smallest (i, j, k) node."""
        s = min(range(4), key=lambda a: inv[cyc[a]])
        c = cyc[s:] + cyc[:s]
        return [(c[0], c[1], c[2]), (c[0], c[2], c[3])]

    for k in range(nz):
        for j in range(n):
            for i in range(n):
                v = [nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k), nid(i, j + 1, k),
                     nid(i, j, k + 1), nid(i + 1, j, k + 1), nid(i + 1, j + 1, k + 1),
                     nid(i, j + 1, k + 1)]
                r = region(i)
                if r == HEX:
                    vol["hex"].append(v)
                elif r == WEDGE:
                    vol["wedge"].append([v[0], v[1], v[2], v[4], v[5], v[6]])
                    vol["wedge"].append([v[0], v[2], v[3], v[4], v[6], v[7]])
                else:
                    c = n_pts + len(centres)
                    centres.append(((i + 0.5) * h, (j + 0.5) * h, (k + 0.5) * h))
                for loc, off in HEX_FACES:
                    cyc = [v[a] for a in loc]
                    ii, jj, kk = i + off[0], j + off[1], k + off[2]
                    inside = 0 <= ii < n and 0 <= jj < n and 0 <= kk < nz
                    nb_tet = inside and region(ii) == TET
                    tri = r == TET or nb_tet
                    if r in (PYR, TET):
                        if tri:
                            for a, b, d in split(cyc):
                                vol["tet"].append([a, d, b, c])
                        else:
                            vol["pyramid"].append([cyc[0], cyc[3], cyc[2], cyc[1], c])
                    if not inside:
                        patch = FACE_PATCH[off]
                        if r == WEDGE and off[2] != 0:  # wedge z faces: the 0-2 diagonal
                            a, b, cc, d = cyc
                            # cycle starts at v0 (zmin: 0,3,2,1) or v4 (zmax: 4,5,6,7)
                            bnd[patch]["tri"] += [(a, b, cc), (a, cc, d)]
                        elif r == TET:
                            bnd[patch]["tri"] += split(cyc)
                        else:
                            bnd[patch]["quad"].append(cyc)
    if centres:
        pts.append(np.array(centres))
    points = np.vstack(pts)
    vol = {t: np.array(c, dtype=np.int64).reshape(-1, {"wedge": 6, "hex": 8, "pyramid": 5,
                                                         "tet": 4}[t]) for t, c in vol.items()}
    bnd = {p: {t: np.array(f, dtype=np.int64).reshape(-1, 3 if t == "tri" else 4)
               for t, f in d.items()} for p, d in bnd.items()}
    return points, vol, bnd


def build(resolution=DEFAULT_RES, path="mixed_box.msh") -> pathlib.Path:
    n, nz = parse_res(resolution)
    lz = nz / n
    points, vol, bnd = cells(n, nz)
    with U.session("mixed_box"):
        m = gmsh.model
        stags = {p: m.addDiscreteEntity(2) for p in PATCHES}
        vtag = m.addDiscreteEntity(3, -1, list(stags.values()))
        m.mesh.addNodes(3, vtag, list(range(1, len(points) + 1)), points.ravel().tolist())
        etag = 1
        for t, conn in vol.items():
            if len(conn):
                # gmsh numbers a prism's first triangle with its normal into the cell, as built
                m.mesh.addElementsByType(vtag, GMSH_TYPE[t],
                                         list(range(etag, etag + len(conn))),
                                         (conn.ravel() + 1).tolist())
                etag += len(conn)
        for p, d in bnd.items():
            for t, conn in d.items():
                if len(conn):
                    m.mesh.addElementsByType(stags[p], GMSH_TYPE[t],
                                             list(range(etag, etag + len(conn))),
                                             (conn.ravel() + 1).tolist())
                    etag += len(conn)
        U.set_periodic(2, [stags["zmax"]], [stags["zmin"]], (0, 0, lz))
        U.physical(3, [vtag], "fluid")
        for p in PATCHES:
            U.physical(2, [stags[p]], p)
        return U.write(path)


if __name__ == "__main__":
    U.cli(build, __doc__.splitlines()[0], DEFAULT_RES)
