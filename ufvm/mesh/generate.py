"""Structured box meshes built directly in numpy (no gmsh), for tests and benchmarks.

``box(nx, ny, nz, lo, hi, periodic="z", kind="hex")`` gives hexahedra, or each hexahedron split
into 2 wedges (``kind="prism"``, diagonal in the x-y plane, alternating for a less biased
mesh when ``alternate=True``) or 6 tetrahedra (``kind="tet"``, Kuhn triangulation, conforming).
Patches: xmin, xmax, ymin, ymax, zmin, zmax; ``periodic`` names the axes whose two patches are
paired ("xyz", "z", "").  ``node_map`` (a function of the (P, 3) node coordinates, e.g.
``ufvm.mesh.node_map.make_map({"type": "sine", "a": 0.25})``: the case key ``mesh.node_map``)
moves the grid's nodes before the cells are made, so a box can be graded; it must keep every
node of a side of the box on that side.
"""

from __future__ import annotations

import numpy as np

from ufvm.mesh.build import build_mesh
from ufvm.mesh.mesh import Mesh


def _grid(nx, ny, nz, lo, hi, jitter=0.0, seed=0):
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    xs = [np.linspace(lo[d], hi[d], n + 1) for d, n in enumerate((nx, ny, nz))]
    X, Y, Z = np.meshgrid(*xs, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    if jitter:
        # move interior nodes in x-y only (keeps the box and periodic faces matched)
        rng = np.random.default_rng(seed)
        h = (hi - lo) / np.array([nx, ny, nz])
        I, J, K = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), np.arange(nz + 1), indexing="ij")
        inner = ((I > 0) & (I < nx) & (J > 0) & (J < ny)).ravel()
        d = rng.uniform(-jitter, jitter, size=(pts.shape[0], 2)) * h[:2]
        # same jitter for every z layer so that z-periodic faces still match
        d = d.reshape(nx + 1, ny + 1, nz + 1, 2)[:, :, :1, :].repeat(nz + 1, axis=2).reshape(-1, 2)
        pts[inner, :2] += d[inner]
    return pts


def _nid(i, j, k, ny, nz):
    return (i * (ny + 1) + j) * (nz + 1) + k


def box(nx, ny, nz, lo=(0, 0, 0), hi=(1, 1, 1), periodic="z", kind="hex", alternate=True, jitter=0.0, seed=0, name=None,
        node_map=None) -> Mesh:
    pts = _grid(nx, ny, nz, lo, hi, jitter, seed)
    if node_map is not None:
        pts = _mapped_grid(pts, node_map, lo, hi)
    I, J, K = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    I, J, K = I.ravel(), J.ravel(), K.ravel()
    n = lambda di, dj, dk: _nid(I + di, J + dj, K + dk, ny, nz)  # noqa: E731
    v = [n(0, 0, 0), n(1, 0, 0), n(1, 1, 0), n(0, 1, 0), n(0, 0, 1), n(1, 0, 1), n(1, 1, 1), n(0, 1, 1)]
    hexes = np.stack(v, axis=1)
    if kind == "hex":
        blocks = [("hexahedron", hexes)]
    elif kind == "prism":
        flip = ((I + J) % 2 == 1) if alternate else np.zeros(I.size, bool)
        # diagonal 0-2 (default) or 1-3 (flipped); VTK wedge: bottom triangle counter-clockwise
        # seen from the top one
        a = np.where(flip[:, None], hexes[:, [0, 1, 3, 4, 5, 7]], hexes[:, [0, 2, 3, 4, 6, 7]])
        b = np.where(flip[:, None], hexes[:, [1, 2, 3, 5, 6, 7]], hexes[:, [0, 1, 2, 4, 5, 6]])
        blocks = [("wedge", np.concatenate([a, b]))]
    elif kind == "tet":
        # Kuhn: the six paths from corner 0 to corner 6 along the axes
        corner = {(0, 0, 0): 0, (1, 0, 0): 1, (1, 1, 0): 2, (0, 1, 0): 3, (0, 0, 1): 4, (1, 0, 1): 5, (1, 1, 1): 6, (0, 1, 1): 7}
        tets = []
        for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
            p = [0, 0, 0]
            path = [corner[tuple(p)]]
            for ax in perm:
                p[ax] = 1
                path.append(corner[tuple(p)])
            t = hexes[:, path]
            # orient positively
            x = pts[t]
            vol = np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])
            t = np.where((vol < 0)[:, None], t[:, [0, 2, 1, 3]], t)
            tets.append(t)
        blocks = [("tetra", np.concatenate(tets))]
    else:
        raise ValueError(f"unknown box kind {kind!r} (hex, prism, tet)")

    # boundary faces: take every cell face on the box sides from the blocks themselves
    bnd = _boundary_from_blocks(pts, blocks, lo, hi)
    pairs = [(f"{a}min", f"{a}max") for a in "xyz" if a in periodic]
    return build_mesh(pts, blocks, bnd, periodic=pairs, name=name or f"box_{kind}_{nx}x{ny}x{nz}")


def _mapped_grid(pts, node_map, lo, hi):
    """``node_map(pts)``, refused (ValueError) unless it keeps the box: every node on a side
    stays on it (the sides' faces are found from the coordinates, the periodic ones paired)."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    new = np.array(node_map(np.array(pts, float)), float)
    if new.shape != pts.shape or not np.all(np.isfinite(new)):
        raise ValueError(f"node_map gave {new.shape} node coordinates (finite, {pts.shape} wanted)")
    tol = 1e-9 * np.max(hi - lo)
    for d, a in enumerate("xyz"):
        for s, val in (("min", lo[d]), ("max", hi[d])):
            on = np.abs(pts[:, d] - val) < tol
            off = np.abs(new[on, d] - val) >= tol
            if off.any():
                raise ValueError(f"node_map moves {int(off.sum())} node(s) off the box side {a}{s} "
                                 f"({a} = {val:g}); it must keep the box")
    return new


def _boundary_from_blocks(pts, blocks, lo, hi):
    from ufvm.mesh.build import LOCAL_FACES

    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    tol = 1e-9 * np.max(hi - lo)
    out = {f"{a}{s}": [] for a in "xyz" for s in ("min", "max")}
    for tname, conn in blocks:
        for loc in LOCAL_FACES[tname]:
            fn = conn[:, loc]
            x = pts[fn]  # (n, k, 3)
            for d, a in enumerate("xyz"):
                for s, val in (("min", lo[d]), ("max", hi[d])):
                    on = np.all(np.abs(x[:, :, d] - val) < tol, axis=1)
                    if on.any():
                        out[f"{a}{s}"].append(fn[on])
    return {k: v for k, v in out.items() if v}
