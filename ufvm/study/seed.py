"""Seed a run from a precursor computed on a thinner extrusion of the same mesh.

A two-dimensional precursor (no bubbles, no dependence on Z) needs one cell in Z; the bubble
runs that follow it may need several (a bubble's Gaussian kernel, A.9-A.11, concentrates its
force in Z only when the span has more than one cell: issue 20, the paper's 800 x 121 x 4
grid, Table IV).  ``extrude_state`` copies the precursor's flow state onto a mesh that
extrudes the precursor's mesh ``k`` times in Z (same cells in X-Y, ``k`` layers where it had
one): every cell of the thick mesh takes the values of the thin cell with its (X, Y)
centroid; every face the face value of the thin face with its (X, Y) centroid and orientation
(a face-normal value changes sign where the two faces' normals point opposite ways);
boundary-face values likewise.  A Z-independent field stays Z-independent and
divergence-free: a thick cell's X-Y faces carry 1/k of the thin cell's flux through 1/k of
its volume, and its two Z faces carry the same value (the thin cell's periodic Z face), so
their fluxes cancel as the periodic face's did.

The match is exact (the shipped meshes snap nodes to a lattice); a thick mesh that is not an
extrusion of the thin one is refused, naming the first cell or face without a partner.
"""
from __future__ import annotations

import numpy as np

#: centroid coordinates are matched after rounding to this many decimals of a metre
#: (1 nm: far below any cell of a shipped mesh, far above the round-off of the centroids)
MATCH_DECIMALS = 9

#: a face is a Z face when |n_z| exceeds this (the X-Y faces of an extrusion have n_z = 0)
Z_FACE = 0.5


class SeedError(ValueError):
    """The thick mesh is not an extrusion of the precursor's mesh."""


def _keys(xy: np.ndarray, zface: np.ndarray | None = None) -> list[tuple]:
    q = np.round(np.asarray(xy, float), MATCH_DECIMALS)
    if zface is None:
        return [tuple(r) for r in q.tolist()]
    return [(*r, bool(z)) for r, z in zip(q.tolist(), zface.tolist())]


def _match(keys_to: list[tuple], keys_from: list[tuple], what: str) -> np.ndarray:
    index: dict[tuple, int] = {}
    for i, k in enumerate(keys_from):
        if k in index:
            raise SeedError(f"the precursor's mesh has two {what}s at X-Y {k[:2]}: it is not one cell thick")
        index[k] = i
    out = np.empty(len(keys_to), dtype=np.int64)
    for i, k in enumerate(keys_to):
        j = index.get(k)
        if j is None:
            raise SeedError(f"{what} {i} of this run's mesh (X-Y {k[:2]}) has no partner in the precursor's "
                            "mesh: the run's mesh must extrude the precursor's in Z")
        out[i] = j
    return out


def extrusion_maps(thin, thick) -> dict:
    """The cell, face and boundary-face maps thick -> thin, and the face signs."""
    if thick.n_cells % thin.n_cells:
        raise SeedError(f"this run's mesh has {thick.n_cells} cells, the precursor's {thin.n_cells}: "
                        "not a whole number of layers")
    cells = _match(_keys(thick.cell_centroid[:, :2]), _keys(thin.cell_centroid[:, :2]), "cell")
    zt, zf = np.abs(thick.face_normal[:, 2]) > Z_FACE, np.abs(thin.face_normal[:, 2]) > Z_FACE
    faces = _match(_keys(thick.face_centroid[:, :2], zt), _keys(thin.face_centroid[:, :2], zf), "face")
    sign = np.where(np.einsum("ij,ij->i", thick.face_normal, thin.face_normal[faces]) < 0.0, -1.0, 1.0)
    if np.any((faces >= thin.n_internal) != (np.arange(thick.n_faces) >= thick.n_internal)):
        raise SeedError("a boundary face of one mesh matches an internal face of the other")
    patches = {}
    for name, (a, b) in thick.patch_slices.items():
        if name not in thin.patch_slices:
            raise SeedError(f"the precursor's mesh has no patch {name!r}")
        a0 = thin.patch_slices[name][0]
        local = faces[a:b] - a0
        if np.any(local < 0) or np.any(local >= thin.patch_slices[name][1] - a0):
            raise SeedError(f"patch {name!r}: a face matches a face of another patch")
        patches[name] = local
    return {"cells": cells, "faces": faces, "sign": sign, "boundary": faces[thick.n_internal:] - thin.n_internal,
            "patches": patches}


def extrude_state(flow: dict, thin, thick) -> dict:
    """The FlowSolver state ``flow`` (its ``state()`` dict) of the mesh ``thin`` on ``thick``."""
    mp = extrusion_maps(thin, thick)
    nb_thin = thin.n_faces - thin.n_internal
    out = {}
    for k, v in flow.items():
        a = np.asarray(v)
        if k.startswith("bc:"):  # bc:<patch>:<name>: per face of the patch
            patch = k.split(":")[1]
            out[k] = a[mp["patches"][patch]]
        elif a.ndim == 0:
            out[k] = a.copy()
        elif a.shape[0] == thin.n_cells and a.shape[0] not in (thin.n_faces, nb_thin):
            out[k] = a[mp["cells"]]
        elif a.shape[0] == thin.n_faces and a.shape[0] != nb_thin:
            if a.ndim != 1:
                raise SeedError(f"state array {k!r}: a face array with shape {a.shape} (only face-normal scalars are mapped)")
            out[k] = a[mp["faces"]] * mp["sign"]
        elif a.shape[0] == nb_thin:
            out[k] = a[mp["boundary"]]
        else:
            raise SeedError(f"state array {k!r} with shape {a.shape}: neither cells ({thin.n_cells}), faces "
                            f"({thin.n_faces}) nor boundary faces ({nb_thin}) of the precursor's mesh")
    return out
