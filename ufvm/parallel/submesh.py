"""A rank's local mesh: its owned cells and their halo layers as a ``Mesh`` of their own, so
that every serial kernel runs on it unchanged.

Local cells: the plan's order (owned cells ascending, then the halo by owner and global id).
Local faces: the global faces between two local cells stay internal (orientation, periodic
shift and relative order kept), the global boundary faces of local cells stay in their patch
(order kept), and the faces between an outer halo cell and a cell beyond the halo become the
boundary patch ``HALO_PATCH``, oriented out of the local cell.  Each cell's faces keep their
global order, so a cell whose stencil lies inside the local mesh gets exactly (bitwise) the
serial result: with two layers, every owned cell for the two-hop stencils of a step (gradient,
then a face value that reads it).  What is computed on the halo cells is overwritten by the
next exchange.
"""

from __future__ import annotations

import numpy as np

from ufvm.mesh.build import _adjacency
from ufvm.mesh.mesh import Mesh

#: the boundary patch of the faces where the halo is cut off from the rest of the mesh
HALO_PATCH = "halo_cut"


def local_mesh(mesh: Mesh, plan) -> tuple[Mesh, np.ndarray]:
    """(local Mesh, (F_local,) global face id of every local face; -1 never: a cut face keeps
    its global id)."""
    gl = plan.local_ids
    lut = np.full(mesh.n_cells, -1, np.int64)
    lut[gl] = np.arange(gl.size)
    ni = mesh.n_internal
    own_l = lut[mesh.face_owner]
    nb_l = np.where(np.arange(mesh.n_faces) < ni, lut[np.maximum(mesh.face_neighbour, 0)], -1)
    nb_l[ni:] = -1
    internal = np.flatnonzero((own_l[:ni] >= 0) & (nb_l[:ni] >= 0))
    cut_o = np.flatnonzero((own_l[:ni] >= 0) & (nb_l[:ni] < 0))  # local owner, the neighbour beyond
    cut_n = np.flatnonzero((own_l[:ni] < 0) & (nb_l[:ni] >= 0))  # local neighbour, the owner beyond
    bnd = ni + np.flatnonzero(own_l[ni:] >= 0)

    # the global |S| and N themselves (the same numbers as |S|, S / |S| of the global S: the
    # mesh keeps no S, issue 18, memory)
    Ar = mesh.face_area
    N = mesh.face_normal
    C = mesh.face_centroid
    shift = mesh.face_shift
    # internal, then the global patches in their order, then the cut
    faces = [internal]
    owner = [own_l[internal]]
    neigh = [nb_l[internal]]
    Al = [Ar[internal]]
    Nl = [N[internal]]
    Cl = [C[internal]]
    sh = [shift[internal]]
    patch_ids = [np.full(internal.size, -1, np.int32)]
    patch_slices = {}
    names = []
    pos = internal.size
    def add_patch(name, gids, own, Av, Nv, Cv):
        nonlocal pos
        faces.append(gids)
        owner.append(own)
        neigh.append(np.full(gids.size, -1, np.int64))
        Al.append(Av)
        Nl.append(Nv)
        Cl.append(Cv)
        sh.append(np.zeros((gids.size, 3)))
        patch_ids.append(np.full(gids.size, len(names), np.int32))
        patch_slices[name] = (pos, pos + gids.size)
        names.append(name)
        pos += gids.size

    for name in mesh.patch_names:
        a, b = mesh.patch_slices[name]
        sel = bnd[(bnd >= a) & (bnd < b)]
        add_patch(name, sel, own_l[sel], Ar[sel], N[sel], C[sel])
    # cut faces, in the order of their local cell (then global face id)
    cut = np.concatenate([cut_o, cut_n])
    cut_cell = np.concatenate([own_l[cut_o], nb_l[cut_n]])
    cut_A = np.concatenate([Ar[cut_o], Ar[cut_n]])
    cut_N = np.concatenate([N[cut_o], -N[cut_n]])  # seen from the local cell
    # seen from a neighbour, the face lies at its image: centroid - shift
    cut_C = np.concatenate([C[cut_o], C[cut_n] - shift[cut_n]])
    o = np.lexsort((cut, cut_cell))
    add_patch(HALO_PATCH, cut[o], cut_cell[o], cut_A[o], cut_N[o], cut_C[o])

    gface = np.concatenate(faces)
    face_owner = np.concatenate(owner)
    face_neighbour = np.concatenate(neigh)
    face_C = np.concatenate(Cl)
    face_shift = np.concatenate(sh)
    face_patch = np.concatenate(patch_ids)
    face_A = np.concatenate(Al)
    face_n = np.concatenate(Nl)
    n_int = int(internal.size)
    nc = gl.size

    # periodic pairs: their faces among the local internal ones
    gpos = np.full(mesh.n_faces, -1, np.int64)
    gpos[gface[:n_int]] = np.arange(n_int)
    periodic = {}
    for pair, info in mesh.periodic.items():
        loc = gpos[np.asarray(info["faces"])]
        periodic[pair] = {"faces": np.sort(loc[loc >= 0]), "translation": np.asarray(info["translation"])}

    # nodes: the local cells' nodes only
    cnp, cni = mesh.cell_node_ptr, mesh.cell_node_idx
    counts = cnp[gl + 1] - cnp[gl]
    node_idx_g = np.concatenate([cni[cnp[c]:cnp[c + 1]] for c in gl]) if nc else np.array([], np.int64)
    nodes, node_idx = np.unique(node_idx_g, return_inverse=True)
    cell_node_ptr = np.zeros(nc + 1, np.int64)
    np.cumsum(counts, out=cell_node_ptr[1:])

    # CSR adjacency: the builder's own rule (a cell's faces in face order)
    cell_face_ptr, cell_face_idx, cell_face_sign, cell_cell_ptr, cell_cell_idx = _adjacency(
        face_owner.astype(np.int64), face_neighbour.astype(np.int64), n_int, nc)

    meta = {"parent": mesh.name, "rank": int(plan.rank), "n_parts": int(plan.n_parts), "n_owned": int(plan.n_owned)}
    local = Mesh(
        name=f"{mesh.name}.rank{plan.rank}",
        points=mesh.points[nodes],
        cell_type=mesh.cell_type[gl],
        cell_node_ptr=cell_node_ptr,
        cell_node_idx=node_idx.astype(np.int64),
        cell_centroid=mesh.cell_centroid[gl],
        cell_volume=mesh.cell_volume[gl],
        face_owner=face_owner.astype(np.int64),
        face_neighbour=face_neighbour.astype(np.int64),
        face_area=face_A,
        face_normal=face_n,
        face_centroid=face_C,
        face_shift=face_shift,
        face_patch=face_patch,
        n_internal=n_int,
        patch_names=tuple(names),
        patch_slices=patch_slices,
        periodic=periodic,
        cell_face_ptr=cell_face_ptr,
        cell_face_idx=cell_face_idx,
        cell_face_sign=cell_face_sign,
        cell_cell_ptr=cell_cell_ptr,
        cell_cell_idx=cell_cell_idx,
        meta=meta,
    )
    return local, gface
