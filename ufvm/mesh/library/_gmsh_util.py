"""Shared helpers for the gmsh mesh scripts in ``meshes/``.

Every script ``meshes/<name>.py`` exposes ``build(resolution, path) -> pathlib.Path``,
``PATCHES`` and ``PERIODIC`` and is runnable as ``python meshes/<name>.py --res X --out FILE``.
This module holds what they share: quiet gmsh start/stop, writing a meshio-readable
MSH 4.1 file, periodic declarations, box builders (hex / prism / tet) and the CLI.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import pathlib
from typing import Iterable, Sequence

import gmsh

TOL = 1e-9  # relative tolerance used when picking entities by bounding box


# --------------------------------------------------------------------------------------
# session
# --------------------------------------------------------------------------------------
@contextlib.contextmanager
def session(name: str, binary: bool = True):
    """Quiet single-threaded gmsh session; always finalizes."""
    if gmsh.isInitialized():  # pragma: no cover - defensive
        gmsh.finalize()
    gmsh.initialize(["", "-nt", "1"], readConfigFiles=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 1)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 1 if binary else 0)
        gmsh.option.setNumber("Mesh.SaveAll", 0)  # only elements of physical groups
        gmsh.option.setNumber("Mesh.RandomSeed", 1)
        gmsh.model.add(name)
        yield gmsh.model
    finally:
        gmsh.finalize()


def write(path) -> pathlib.Path:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    gmsh.write(str(path))
    return path


def translation(dx: float, dy: float, dz: float) -> list[float]:
    """Row-major 4x4 affine matrix of a translation (gmsh setPeriodic format)."""
    return [1, 0, 0, dx, 0, 1, 0, dy, 0, 0, 1, dz, 0, 0, 0, 1]


def set_periodic(dim: int, slave: Sequence[int], master: Sequence[int], shift) -> None:
    """Declare ``slave = master + shift`` (gmsh copies the master mesh onto the slave)."""
    gmsh.model.mesh.setPeriodic(dim, list(slave), list(master), translation(*shift))


def entities_in_box(dim: int, lo, hi, scale: float) -> list[int]:
    """Tags of entities of ``dim`` entirely inside the (slightly inflated) box lo..hi."""
    e = TOL * scale + 1e-6 * scale + 2e-7  # OCC inflates bounding boxes by ~1e-7
    return [t for _, t in gmsh.model.getEntitiesInBoundingBox(
        lo[0] - e, lo[1] - e, lo[2] - e, hi[0] + e, hi[1] + e, hi[2] + e, dim)]


def box_faces(lo, hi) -> dict[str, list[int]]:
    """Surface tags on each of the six planes of the box lo..hi (after synchronize)."""
    scale = max(h - l for l, h in zip(lo, hi))
    out = {}
    for ax, (a_name) in enumerate("xyz"):
        for side, val in (("min", lo[ax]), ("max", hi[ax])):
            l2 = list(lo)
            h2 = list(hi)
            l2[ax] = h2[ax] = val
            out[f"{a_name}{side}"] = entities_in_box(2, l2, h2, scale)
    return out


def physical(dim: int, tags: Iterable[int], name: str) -> int:
    tags = list(tags)
    if not tags:
        raise RuntimeError(f"physical group {name!r} would be empty")
    return gmsh.model.addPhysicalGroup(dim, tags, name=name)


# --------------------------------------------------------------------------------------
# boxes
# --------------------------------------------------------------------------------------
def triangle_size_for_count(area: float, n_target: float) -> float:
    """Mesh size h of a Delaunay mesh with about ``n_target`` triangles in ``area``.

    A near-equilateral triangle of side h has area sqrt(3)/4 h^2.
    """
    return math.sqrt(4.0 * area / (math.sqrt(3.0) * n_target))


def count_elements(dim: int, tag: int = -1) -> int:
    types, tags, _ = gmsh.model.mesh.getElements(dim, tag)
    return int(sum(len(t) for t in tags))


def build_box(lo, hi, nx: int, ny: int, nz: int, kind: str = "hex",
              periodic: str = "z", n_tri: float | None = None) -> None:
    """Mesh the box lo..hi in the current model and add physical groups.

    kind: "hex"   transfinite quads in xy (nx x ny), extruded in nz layers -> hexahedra
          "prism" Frontal-Delaunay triangles in xy (about ``n_tri`` triangles, default
                  nx*ny, i.e. as many prisms as the hex variant has hexahedra), extruded
                  in nz layers -> wedges
          "tet"   unstructured tetrahedra of size about the x spacing
    periodic: subset of "xyz": the axes declared periodic (node-for-node matched faces).
    Physical groups: "fluid" (3D) and xmin, xmax, ymin, ymax, zmin, zmax (2D).
    """
    lo = [float(v) for v in lo]
    hi = [float(v) for v in hi]
    L = [h - l for l, h in zip(lo, hi)]
    g = gmsh.model.geo
    if kind in ("hex", "prism"):
        if kind == "prism":
            area = L[0] * L[1]
            n_tri = float(n_tri if n_tri is not None else nx * ny)
            h = triangle_size_for_count(area, n_tri)
            # boundary segments consistent with h (at least the requested counts' scale)
            sx = max(1, round(L[0] / h))
            sy = max(1, round(L[1] / h))
        else:
            sx, sy = nx, ny
            h = min(L[0] / nx, L[1] / ny)
        p = [g.addPoint(lo[0], lo[1], lo[2], h), g.addPoint(hi[0], lo[1], lo[2], h),
             g.addPoint(hi[0], hi[1], lo[2], h), g.addPoint(lo[0], hi[1], lo[2], h)]
        c = [g.addLine(p[0], p[1]), g.addLine(p[1], p[2]),
             g.addLine(p[2], p[3]), g.addLine(p[3], p[0])]
        s = g.addPlaneSurface([g.addCurveLoop(c)])
        if kind == "hex":
            for ci, n in zip(c, (sx, sy, sx, sy)):
                g.mesh.setTransfiniteCurve(ci, n + 1)
            g.mesh.setTransfiniteSurface(s)
            g.mesh.setRecombine(2, s)
        out = g.extrude([(2, s)], 0, 0, L[2], numElements=[nz], recombine=True)
        g.synchronize()
        vol = [out[1][1]]
        if kind == "prism":
            gmsh.option.setNumber("Mesh.Algorithm", 6)  # Frontal-Delaunay
            # periodic in x / y: the triangle mesh's boundary must match; the curves are
            # transfinite with equal counts, so declare the curve periodicity explicitly
            if "x" in periodic:
                set_periodic(1, [c[1]], [c[3]], (L[0], 0, 0))
            if "y" in periodic:
                set_periodic(1, [c[2]], [c[0]], (0, L[1], 0))
    elif kind == "tet":
        gmsh.model.occ.addBox(lo[0], lo[1], lo[2], L[0], L[1], L[2])
        gmsh.model.occ.synchronize()
        vol = [t for _, t in gmsh.model.getEntities(3)]
        h = L[0] / nx
        gmsh.option.setNumber("Mesh.MeshSizeMin", h)
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.option.setNumber("Mesh.Algorithm3D", 1)  # Delaunay
        # Netgen optimisation: max non-orthogonality 70 -> 52 deg on the 16^3 unit box
        gmsh.option.setNumber("Mesh.OptimizeNetgen", 1)
    else:
        raise ValueError(f"unknown box kind {kind!r}; expected hex, prism or tet")

    faces = box_faces(lo, hi)
    for ax in periodic:
        i = "xyz".index(ax)
        shift = [0.0, 0.0, 0.0]
        shift[i] = L[i]
        set_periodic(2, faces[f"{ax}max"], faces[f"{ax}min"], shift)
    physical(3, vol, "fluid")
    for name in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax"):
        physical(2, faces[name], name)
    if kind == "prism":
        calibrate_triangles([s], n_tri)
    gmsh.model.mesh.generate(3)
    if kind == "hex":
        snap_to_lattice([lattice(lo[0], hi[0], nx), lattice(lo[1], hi[1], ny),
                         lattice(lo[2], hi[2], nz)])
    elif kind == "prism":
        snap_to_lattice([[lo[0], hi[0]], [lo[1], hi[1]], lattice(lo[2], hi[2], nz)])
    else:
        snap_to_lattice([[lo[0], hi[0]], [lo[1], hi[1]], [lo[2], hi[2]]])


def snap_to_lattice(lattices, rtol: float = 1e-9) -> int:
    """Move mesh nodes onto exact lattice coordinates (after ``generate``).

    gmsh places transfinite / extruded nodes by numerical integration along the curves,
    with round-off scatter of ~1e-12 relative; a periodic face pair then differs from the
    internal faces next to it at that level, which shows up as a per-cell closure error
    once the importer merges the pair.  ``lattices`` is one sorted array of admissible
    values per axis (or None); each coordinate within rtol * extent of a lattice value
    is replaced by it.  Returns the number of nodes moved.
    """
    import numpy as np

    tags, xyz, _ = gmsh.model.mesh.getNodes()
    xyz = xyz.reshape(-1, 3)
    new = xyz.copy()
    for ax, lat in enumerate(lattices):
        if lat is None or len(lat) == 0:
            continue
        lat = np.asarray(sorted(lat), dtype=float)
        ext = max(lat[-1] - lat[0], abs(lat[-1]), 1e-300)
        i = np.clip(np.searchsorted(lat, xyz[:, ax]), 1, len(lat) - 1) if len(lat) > 1 \
            else np.zeros(len(xyz), int)
        if len(lat) > 1:
            lo, hi = lat[i - 1], lat[i]
            near = np.where(np.abs(xyz[:, ax] - lo) <= np.abs(xyz[:, ax] - hi), lo, hi)
        else:
            near = np.full(len(xyz), lat[0])
        ok = np.abs(xyz[:, ax] - near) <= rtol * ext
        new[ok, ax] = near[ok]
    moved = np.nonzero(np.any(new != xyz, axis=1))[0]
    for q in moved:
        gmsh.model.mesh.setNode(int(tags[q]), new[q].tolist(), [])
    return len(moved)


def lattice(lo: float, hi: float, n: int):
    import numpy as np

    return lo + (hi - lo) * np.arange(n + 1) / n


def calibrate_triangles(surfaces, n_target: float, tol: float = 0.02, iters: int = 6) -> int:
    """Scale Mesh.MeshSizeFactor until the 2D mesh of ``surfaces`` has ~n_target triangles."""
    fac = gmsh.option.getNumber("Mesh.MeshSizeFactor")
    n = 0
    for _ in range(iters):
        gmsh.model.mesh.clear()
        gmsh.option.setNumber("Mesh.MeshSizeFactor", fac)
        gmsh.model.mesh.generate(2)
        n = sum(count_elements(2, s) for s in surfaces)
        if abs(n / n_target - 1.0) <= tol:
            break
        fac *= math.sqrt(n / n_target)
    gmsh.model.mesh.clear()
    return n


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------
def cli(build, description: str, default_res: str, argv=None) -> None:
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--res", default=default_res, help=f"resolution (default {default_res})")
    ap.add_argument("--out", required=True, help="output .msh file")
    a = ap.parse_args(argv)
    path = build(a.res, a.out)
    print(path)
