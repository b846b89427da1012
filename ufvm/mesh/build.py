"""Face/cell connectivity from a cell-node description (vectorised numpy, no per-cell loops).

Input: points, volume cell blocks [(meshio type name, (n, k) node array)], named boundary
face blocks {patch name: [(n, 3 or 4) node arrays]}, periodic patch pairs.  Output: a checked
``Mesh``.  Node orderings are VTK's, which for linear cells are also gmsh's and meshio's.
"""

from __future__ import annotations

import time

import numba
import numpy as np
from scipy.spatial import cKDTree

from ufvm.errors import MeshError
from ufvm.mesh.mesh import VTK_HEXAHEDRON, VTK_PYRAMID, VTK_TETRA, VTK_WEDGE, Mesh, index_dtype

# Local faces of each cell type, VTK node ordering, each listed counter-clockwise when seen
# from outside (right-hand normal points out of the cell).
LOCAL_FACES = {
    "tetra": [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)],
    "pyramid": [(0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)],
    "wedge": [(0, 2, 1), (3, 4, 5), (0, 1, 4, 3), (1, 2, 5, 4), (2, 0, 3, 5)],
    "hexahedron": [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)],
}
VTK_IDS = {"tetra": VTK_TETRA, "pyramid": VTK_PYRAMID, "wedge": VTK_WEDGE, "hexahedron": VTK_HEXAHEDRON}
NODES_PER_CELL = {"tetra": 4, "pyramid": 5, "wedge": 6, "hexahedron": 8}

#: node reorderings from gmsh (as meshio passes it) to VTK.  None are needed for linear cells:
#: VTK's wedge has its first triangle (0, 1, 2) turning counter-clockwise seen from the second
#: (3, 4, 5), as gmsh's prism does (checked against VTK's own cell volume in
#: tests/unit/test_mesh_build.py, whatever vtkWedge's documentation says).
GMSH_TO_VTK: dict = {}

#: closedness tolerance: |sum_f S_f| <= CLOSED_RTOL * sum_f |S_f| per cell (round-off)
CLOSED_RTOL = 1e-10
#: a cell whose volume is below this fraction of the median cell volume is degenerate
DEGENERATE_VOLUME_RTOL = 1e-9
#: periodic faces match when centroids agree to this fraction of the face size
PERIODIC_RTOL = 1e-5


@numba.njit(cache=True)
def _local_face_geometry(points, lf_nodes, lf_k):  # pragma: no cover - numba
    """Area vector S and area centroid C of each local face.  A quad is split into four
    triangles around its vertex mean c: S = sum_i (p_i - c) x (p_i+1 - c) / 2, and C is the
    area-weighted mean of the triangle centroids, so warped quads are handled exactly."""
    L = lf_nodes.shape[0]
    S = np.empty((L, 3))
    C = np.empty((L, 3))
    for f in range(L):
        k = lf_k[f]
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        for i in range(k):
            p = lf_nodes[f, i]
            c0 += points[p, 0]
            c1 += points[p, 1]
            c2 += points[p, 2]
        c0 /= k
        c1 /= k
        c2 /= k
        if k == 3:
            a = lf_nodes[f, 0]
            b = lf_nodes[f, 1]
            d = lf_nodes[f, 2]
            u0 = points[b, 0] - points[a, 0]
            u1 = points[b, 1] - points[a, 1]
            u2 = points[b, 2] - points[a, 2]
            v0 = points[d, 0] - points[a, 0]
            v1 = points[d, 1] - points[a, 1]
            v2 = points[d, 2] - points[a, 2]
            S[f, 0] = 0.5 * (u1 * v2 - u2 * v1)
            S[f, 1] = 0.5 * (u2 * v0 - u0 * v2)
            S[f, 2] = 0.5 * (u0 * v1 - u1 * v0)
            C[f, 0] = c0
            C[f, 1] = c1
            C[f, 2] = c2
            continue
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        ts = np.empty((4, 3))
        tc = np.empty((4, 3))
        for i in range(4):
            a = lf_nodes[f, i]
            b = lf_nodes[f, (i + 1) % 4]
            u0 = points[a, 0] - c0
            u1 = points[a, 1] - c1
            u2 = points[a, 2] - c2
            v0 = points[b, 0] - c0
            v1 = points[b, 1] - c1
            v2 = points[b, 2] - c2
            ts[i, 0] = 0.5 * (u1 * v2 - u2 * v1)
            ts[i, 1] = 0.5 * (u2 * v0 - u0 * v2)
            ts[i, 2] = 0.5 * (u0 * v1 - u1 * v0)
            tc[i, 0] = (points[a, 0] + points[b, 0] + c0) / 3.0
            tc[i, 1] = (points[a, 1] + points[b, 1] + c1) / 3.0
            tc[i, 2] = (points[a, 2] + points[b, 2] + c2) / 3.0
            s0 += ts[i, 0]
            s1 += ts[i, 1]
            s2 += ts[i, 2]
        S[f, 0] = s0
        S[f, 1] = s1
        S[f, 2] = s2
        nrm = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        if nrm == 0.0:
            nrm = 1.0
        w_tot = 0.0
        x0 = 0.0
        x1 = 0.0
        x2 = 0.0
        for i in range(4):
            w = (ts[i, 0] * s0 + ts[i, 1] * s1 + ts[i, 2] * s2) / nrm
            w_tot += w
            x0 += w * tc[i, 0]
            x1 += w * tc[i, 1]
            x2 += w * tc[i, 2]
        if w_tot == 0.0:
            C[f, 0] = c0
            C[f, 1] = c1
            C[f, 2] = c2
        else:
            C[f, 0] = x0 / w_tot
            C[f, 1] = x1 / w_tot
            C[f, 2] = x2 / w_tot
    return S, C


@numba.njit(cache=True)
def _cell_volumes(points, cell_node_ptr, cell_node_idx, lf_cell, lS, lC, nc):  # pragma: no cover
    """Volume, centroid, closure vector sum_f S_f and area scale sum_f |S_f| of each cell,
    by pyramids from the cell's node mean x0 to each face: V_f = S_f.(x_f - x0)/3, centroid
    of a pyramid at x0 + 3/4 (x_f - x0)."""
    x0 = np.zeros((nc, 3))
    for c in range(nc):
        a = cell_node_ptr[c]
        b = cell_node_ptr[c + 1]
        for j in range(a, b):
            for d in range(3):
                x0[c, d] += points[cell_node_idx[j], d]
        for d in range(3):
            x0[c, d] /= b - a
    vol = np.zeros(nc)
    cen = np.zeros((nc, 3))
    clo = np.zeros((nc, 3))
    scale = np.zeros(nc)
    for f in range(lf_cell.shape[0]):
        c = lf_cell[f]
        r0 = lC[f, 0] - x0[c, 0]
        r1 = lC[f, 1] - x0[c, 1]
        r2 = lC[f, 2] - x0[c, 2]
        v = (lS[f, 0] * r0 + lS[f, 1] * r1 + lS[f, 2] * r2) / 3.0
        vol[c] += v
        cen[c, 0] += v * (x0[c, 0] + 0.75 * r0)
        cen[c, 1] += v * (x0[c, 1] + 0.75 * r1)
        cen[c, 2] += v * (x0[c, 2] + 0.75 * r2)
        for d in range(3):
            clo[c, d] += lS[f, d]
        scale[c] += np.sqrt(lS[f, 0] ** 2 + lS[f, 1] ** 2 + lS[f, 2] ** 2)
    for c in range(nc):
        if vol[c] != 0.0:
            for d in range(3):
                cen[c, d] /= vol[c]
    return vol, cen, clo, scale, x0


@numba.njit(cache=True)
def _keys_kernel(fn, n):  # pragma: no cover - numba
    """Key from the three largest node ids (they identify a face of a conforming mesh) and
    the smallest id (-1 for a triangle), compared after grouping."""
    L = fn.shape[0]
    key = np.empty(L, np.int64)
    low = np.empty(L, np.int64)
    s = np.empty(4, np.int64)
    for f in range(L):
        for i in range(4):
            s[i] = fn[f, i]
        # insertion sort of 4
        for i in range(1, 4):
            v = s[i]
            j = i - 1
            while j >= 0 and s[j] > v:
                s[j + 1] = s[j]
                j -= 1
            s[j + 1] = v
        key[f] = (s[1] * n + s[2]) * n + s[3]
        low[f] = s[0]
    return key, low


#: meshes with more points than this key their faces by two integers (below: one)
ONE_INT_KEY_POINTS = int(2.0 ** (62 / 3)) - 2

#: the two-integer face key: (second smallest node id, third * n + largest), ordered as the
#: one-integer key ((s1 n + s2) n + s3) would be if it did not overflow
PAIR_KEY = np.dtype([("hi", np.int64), ("lo", np.int64)])


def _face_keys(fn: np.ndarray, n_points: int, pair: bool | None = None):
    """A key per face (triangles padded with -1) and each face's lowest node id: one int64
    below ONE_INT_KEY_POINTS points, else a PAIR_KEY record (sorted, compared and searched by
    numpy as lexicographic pairs, the same order), so that meshes of any size up to 2^31
    points build."""
    n = n_points + 1
    if pair is None:
        pair = n_points > ONE_INT_KEY_POINTS
    if not pair:
        return _keys_kernel(np.ascontiguousarray(fn), np.int64(n))
    if float(n) ** 2 >= 2.0**62:
        raise MeshError(f"mesh too large for its face keys ({n_points} points, at most 2^31)")
    sn = np.sort(np.asarray(fn, np.int64), axis=1)
    key = np.empty(sn.shape[0], PAIR_KEY)
    key["hi"] = sn[:, 1]
    key["lo"] = sn[:, 2] * n + sn[:, 3]
    return key, np.ascontiguousarray(sn[:, 0])


def build_mesh(points, cell_blocks, boundary_blocks, periodic=(), name="mesh", meta=None) -> Mesh:
    """Build a checked ``Mesh``.

    points: (P, 3); cell_blocks: list of (type name, (n, k) int array, VTK order);
    boundary_blocks: dict patch name -> list of (m, 3|4) node arrays;
    periodic: iterable of (patch_a, patch_b) pairs, merged into internal faces.
    """
    t0 = time.perf_counter()
    points = _check_points(points, boundary_blocks, periodic, name)
    P = points.shape[0]
    cell_type, cell_node_ptr, cell_node_idx, lf_nodes, lf_cell, lf_k, nc = _cells(points, cell_blocks, name)
    lS, lC, lA, vol, cen = _cell_geometry(points, cell_type, cell_node_ptr, cell_node_idx, lf_nodes, lf_cell,
                                          lf_k, nc, name)
    key, own_lf, nb_lf, bnd_lf = _unique_faces(lf_nodes, lf_cell, lC, P, name)
    patch_names, face_pid = _boundary_patches(boundary_blocks, key, bnd_lf, lf_cell, lC, P, name)
    per_pairs, used_patches = _periodic_pairs(periodic, patch_names, face_pid, bnd_lf, lC, lA, name)
    (face_owner, face_neighbour, face_A, face_n, face_C, face_shift, face_patch, n_internal, remaining,
     patch_slices, periodic_info) = _assemble_faces(own_lf, nb_lf, bnd_lf, lf_cell, lS, lC, per_pairs, used_patches,
                                                    patch_names, face_pid)
    cell_face_ptr, cell_face_idx, cell_face_sign, cell_cell_ptr, cell_cell_idx = _adjacency(
        face_owner, face_neighbour, n_internal, nc)
    dom_vol = _check_domain_volume(lS, lC, bnd_lf, vol, name)

    meta = dict(meta or {})
    meta.setdefault("build_seconds", time.perf_counter() - t0)
    meta["domain_volume"] = float(dom_vol)
    return Mesh(
        name=name,
        points=points,
        cell_type=cell_type,
        cell_node_ptr=cell_node_ptr,
        cell_node_idx=cell_node_idx,
        cell_centroid=cen,
        cell_volume=vol,
        face_owner=face_owner,
        face_neighbour=face_neighbour,
        face_area=face_A,
        face_normal=face_n,
        face_centroid=face_C,
        face_shift=face_shift,
        face_patch=face_patch,
        n_internal=int(n_internal),
        patch_names=tuple(remaining),
        patch_slices=patch_slices,
        periodic=periodic_info,
        cell_face_ptr=cell_face_ptr,
        cell_face_idx=cell_face_idx,
        cell_face_sign=cell_face_sign,
        cell_cell_ptr=cell_cell_ptr,
        cell_cell_idx=cell_cell_idx,
        meta=meta,
    )


def _check_points(points, boundary_blocks, periodic, name):
    """Phase 0: the points as (P, 3) float64; every periodic group exists."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise MeshError(f"{name}: points must be (n, 3), got {points.shape}")
    for pair in periodic:
        for p in pair:
            if p not in boundary_blocks:
                raise MeshError(
                    f"{name}: periodic pair {pair[0]}:{pair[1]} names a missing boundary group {p!r} "
                    f"(groups: {', '.join(boundary_blocks)})"
                )
    return points


def _cells(points, cell_blocks, name):
    """Phase 1: cell types and CSR nodes; every local face (its nodes, cell, node count)."""
    P = points.shape[0]
    # ---- cells ------------------------------------------------------------
    ctype, cnodes_list, lf_nodes, lf_cell, lf_k = [], [], [], [], []
    offset = 0
    total = sum(int(np.shape(c)[0]) * max(int(np.shape(c)[1]) if np.ndim(c) == 2 else 0, 6) for _, c in cell_blocks)
    it = index_dtype(P, total)
    for tname, conn in cell_blocks:
        if tname not in LOCAL_FACES:
            raise MeshError(f"{name}: unsupported cell type {tname!r} (supported: {', '.join(LOCAL_FACES)})")
        conn = np.asarray(conn)
        if conn.dtype.kind not in "iu":
            conn = conn.astype(np.int64)
        if conn.size == 0:
            continue
        if conn.ndim != 2 or conn.shape[1] != NODES_PER_CELL[tname]:
            raise MeshError(f"{name}: {tname} block must have {NODES_PER_CELL[tname]} nodes per cell")
        if conn.min() < 0 or conn.max() >= P:
            raise MeshError(f"{name}: {tname} block references a node outside 0..{P - 1}")
        n = conn.shape[0]
        ctype.append(np.full(n, VTK_IDS[tname], np.int8))
        cnodes_list.append(conn.astype(it, copy=False))
        cells = np.arange(offset, offset + n, dtype=it)
        for loc in LOCAL_FACES[tname]:
            fn = np.full((n, 4), -1, it)
            fn[:, : len(loc)] = conn[:, loc]
            lf_nodes.append(fn)
            lf_cell.append(cells)
            lf_k.append(np.full(n, len(loc), np.int8))
        offset += n
    nc = offset
    if nc == 0:
        raise MeshError(f"{name}: no volume cells (hexahedron, wedge, tetra, pyramid) found")
    cell_type = np.concatenate(ctype)
    counts = np.concatenate([np.full(c.shape[0], c.shape[1], it) for c in cnodes_list])
    cell_node_ptr = np.zeros(nc + 1, it)
    np.cumsum(counts, out=cell_node_ptr[1:])
    cell_node_idx = np.concatenate([c.ravel() for c in cnodes_list])
    lf_nodes = np.concatenate(lf_nodes)
    lf_cell = np.concatenate(lf_cell)
    lf_k = np.concatenate(lf_k)
    return cell_type, cell_node_ptr, cell_node_idx, lf_nodes, lf_cell, lf_k, nc


def _cell_geometry(points, cell_type, cell_node_ptr, cell_node_idx, lf_nodes, lf_cell, lf_k, nc, name):
    """Phase 2: local-face area vectors and centroids, cell volumes and centroids; closed,
    positive, non-degenerate cells and faces of non-zero area (MeshError otherwise)."""
    # ---- local-face geometry and cell volumes --------------------------------
    lS, lC = _local_face_geometry(points, lf_nodes, lf_k)
    lA = np.sqrt(np.einsum("ij,ij->i", lS, lS))
    vol, cen, closure, scale, x0 = _cell_volumes(points, cell_node_ptr, cell_node_idx, lf_cell, lS, lC, nc)

    # closedness (round-off) and positivity
    bad = np.nonzero(np.linalg.norm(closure, axis=1) > CLOSED_RTOL * scale)[0]
    if bad.size:
        c = bad[0]
        raise MeshError(
            f"{name}: cell {c} at {np.round(x0[c], 9).tolist()} is not closed "
            f"(|sum S_f| = {np.linalg.norm(closure[c]):.3e} vs area scale {scale[c]:.3e}); {bad.size} such cells"
        )
    med = np.median(np.abs(vol))
    bad = np.nonzero(vol <= 0)[0]
    if bad.size:
        c = bad[0]
        raise MeshError(
            f"{name}: cell {c} ({_tname(cell_type[c])}) at {np.round(x0[c], 9).tolist()} is inverted "
            f"(volume {vol[c]:.3e}); {bad.size} inverted cells"
        )
    bad = np.nonzero(vol < DEGENERATE_VOLUME_RTOL * med)[0]
    if bad.size:
        c = bad[0]
        raise MeshError(
            f"{name}: cell {c} at {np.round(x0[c], 9).tolist()} is degenerate (volume {vol[c]:.3e}, "
            f"median {med:.3e}); {bad.size} such cells"
        )
    bad = np.nonzero(lA <= 1e-12 * np.cbrt(med) ** 2)[0]
    if bad.size:
        f = bad[0]
        raise MeshError(
            f"{name}: a face of cell {lf_cell[f]} at {np.round(lC[f], 9).tolist()} has zero area; {bad.size} such faces"
        )
    return lS, lC, lA, vol, cen


def _unique_faces(lf_nodes, lf_cell, lC, P, name):
    """Phase 3: local faces paired into internal faces (owner the smaller cell, ordered by
    owner then neighbour) and the boundary local faces; manifold and conforming."""
    # ---- unique faces ---------------------------------------------------------
    key, snodes = _face_keys(lf_nodes, P)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    start = np.r_[True, ks[1:] != ks[:-1]]
    gid = np.cumsum(start) - 1  # group id per sorted local face
    ng = int(gid[-1]) + 1
    gsize = np.bincount(gid, minlength=ng)
    if gsize.max() > 2:
        g = int(np.nonzero(gsize > 2)[0][0])
        lfs = order[gid == g]
        raise MeshError(
            f"{name}: non-manifold face at {np.round(lC[lfs[0]], 9).tolist()} shared by cells "
            f"{sorted(lf_cell[lfs].tolist())}"
        )
    first = order[start]  # local face that represents each group
    second = np.full(ng, -1, np.int64)
    pair_mask = ~start
    second[gid[pair_mask]] = order[pair_mask]
    internal = second >= 0
    # verify that paired local faces have identical node sets (full comparison) and opposite S
    if internal.any():
        a, b = first[internal], second[internal]
        # the key holds the three largest node ids; compare the remaining (smallest) one
        if not np.array_equal(snodes[a], snodes[b]):
            bad = np.nonzero(snodes[a] != snodes[b])[0][0]
            raise MeshError(f"{name}: non-conforming faces at {np.round(lC[a[bad]], 9).tolist()}")
    # owner = smaller cell id (OpenFOAM convention)
    fa, fb = first[internal], second[internal]
    swap = lf_cell[fa] > lf_cell[fb]
    own_lf = np.where(swap, fb, fa)
    nb_lf = np.where(swap, fa, fb)
    # order internal faces by owner, then neighbour, for memory locality
    io = np.lexsort((lf_cell[nb_lf], lf_cell[own_lf]))
    own_lf, nb_lf = own_lf[io], nb_lf[io]
    bnd_lf = first[~internal]
    return key, own_lf, nb_lf, bnd_lf


def _boundary_patches(boundary_blocks, key, bnd_lf, lf_cell, lC, P, name):
    """Phase 4: the patch id of every boundary face from the named boundary groups."""
    # ---- boundary faces -> patches -----------------------------------------------
    patch_names = list(boundary_blocks.keys())
    bkeys, bpid = [], []
    for pid, pname in enumerate(patch_names):
        for arr in boundary_blocks[pname]:
            arr = np.asarray(arr, dtype=np.int64)
            if arr.size == 0:
                continue
            fn = np.full((arr.shape[0], 4), -1, np.int64)
            fn[:, : arr.shape[1]] = arr
            k, _ = _face_keys(fn, P)
            bkeys.append(k)
            bpid.append(np.full(arr.shape[0], pid, np.int32))
    bkeys = np.concatenate(bkeys) if bkeys else np.zeros(0, key.dtype)
    bpid = np.concatenate(bpid) if bpid else np.zeros(0, np.int32)
    # a boundary element listed twice in the same group is harmless; in two groups is an error
    uk, inv = np.unique(bkeys, return_inverse=True)
    pid_of_uk = np.full(uk.shape[0], -1, np.int32)
    pid_of_uk[inv] = bpid
    conflict = np.zeros(uk.shape[0], bool)
    np.logical_or.at(conflict, inv, pid_of_uk[inv] != bpid)
    if conflict.any():
        kbad = np.nonzero(conflict)[0][0]
        names = sorted({patch_names[p] for p in bpid[inv == kbad]})
        raise MeshError(f"{name}: a boundary face is in more than one group: {', '.join(names)}")
    fkey = key[bnd_lf]
    pos = np.searchsorted(uk, fkey)
    pos_c = np.minimum(pos, max(uk.shape[0] - 1, 0))
    found = (uk.shape[0] > 0) & (uk[pos_c] == fkey) if uk.shape[0] else np.zeros(fkey.shape[0], bool)
    if not np.all(found):
        i = int(np.nonzero(~found)[0][0])
        raise MeshError(
            f"{name}: boundary face at {np.round(lC[bnd_lf[i]], 9).tolist()} (cell {lf_cell[bnd_lf[i]]}) "
            f"is in no named boundary group; {int((~found).sum())} such faces "
            f"(groups: {', '.join(patch_names) or 'none'})"
        )
    face_pid = pid_of_uk[pos_c]
    # boundary elements that are not boundary faces of any cell
    used = np.zeros(uk.shape[0], bool)
    used[pos_c] = True
    if (~used).any():
        j = int(np.nonzero(~used)[0][0])
        pname = patch_names[pid_of_uk[j]]
        raise MeshError(f"{name}: group {pname!r} has {int((~used).sum())} faces that are not on the boundary of the mesh")
    return patch_names, face_pid


def _periodic_pairs(periodic, patch_names, face_pid, bnd_lf, lC, lA, name):
    """Phase 5: each periodic pair's faces matched one-to-one by translation."""
    # ---- periodic pairing -----------------------------------------------------------
    per_pairs = []
    used_patches = set()
    for pa, pb in periodic:
        for p in (pa, pb):
            if p not in patch_names:
                raise MeshError(
                    f"{name}: periodic pair {pa}:{pb} names a missing boundary group {p!r} "
                    f"(groups: {', '.join(patch_names)})"
                )
            if p in used_patches:
                raise MeshError(f"{name}: boundary group {p!r} is in two periodic pairs")
            used_patches.add(p)
        ia = np.nonzero(face_pid == patch_names.index(pa))[0]
        ib = np.nonzero(face_pid == patch_names.index(pb))[0]
        if ia.size != ib.size:
            raise MeshError(f"{name}: periodic groups {pa!r} ({ia.size} faces) and {pb!r} ({ib.size} faces) differ in size")
        ca, cb = lC[bnd_lf[ia]], lC[bnd_lf[ib]]
        wa, wb = lA[bnd_lf[ia]], lA[bnd_lf[ib]]
        t = (cb * wb[:, None]).sum(0) / wb.sum() - (ca * wa[:, None]).sum(0) / wa.sum()
        dist, j = cKDTree(cb).query(ca + t)
        h = np.sqrt(wa)
        miss = dist > PERIODIC_RTOL * h
        if miss.any():
            i = int(np.nonzero(miss)[0][0])
            raise MeshError(
                f"{name}: periodic face of {pa!r} at {np.round(ca[i], 9).tolist()} has no partner on {pb!r} "
                f"(translation {np.round(t, 9).tolist()}); {int(miss.sum())} unpaired faces"
            )
        if np.unique(j).size != j.size:
            raise MeshError(f"{name}: periodic pairing {pa}:{pb} is not one-to-one")
        per_pairs.append((pa, pb, ia, ib[j], t))
    return per_pairs, used_patches


def _assemble_faces(own_lf, nb_lf, bnd_lf, lf_cell, lS, lC, per_pairs, used_patches, patch_names, face_pid):
    """Phase 6: the face arrays: internal faces, then periodic ones (as internal), then the
    remaining patches, each a contiguous slice."""
    # ---- assemble faces: internal, then periodic (as internal), then patches ------------
    own_list = [lf_cell[own_lf]]
    nb_list = [lf_cell[nb_lf]]
    S_list = [lS[own_lf]]
    C_list = [lC[own_lf]]
    shift_rows = []  # (start, stop, translation) of the periodic faces: the only non-zero shifts
    periodic_info = {}
    nint = own_lf.size
    per_bnd = np.zeros(bnd_lf.size, bool)
    for pa, pb, ia, ib, t in per_pairs:
        la, lb = bnd_lf[ia], bnd_lf[ib]
        own_list.append(lf_cell[la])
        nb_list.append(lf_cell[lb])
        S_list.append(lS[la])
        C_list.append(lC[la])
        shift_rows.append((nint, nint + la.size, -t))
        periodic_info[f"{pa}:{pb}"] = {"faces": np.arange(nint, nint + la.size), "translation": t}
        nint += la.size
        per_bnd[ia] = True
        per_bnd[ib] = True
    n_internal = nint
    remaining = [p for p in patch_names if p not in used_patches]
    patch_slices = {}
    fp_list = [np.full(n_internal, -1, np.int32)]
    pos_f = n_internal
    for new_id, p in enumerate(remaining):
        sel = np.nonzero((face_pid == patch_names.index(p)) & ~per_bnd)[0]
        sel = sel[np.argsort(lf_cell[bnd_lf[sel]], kind="stable")]
        lfs = bnd_lf[sel]
        own_list.append(lf_cell[lfs])
        nb_list.append(np.full(lfs.size, -1, lf_cell.dtype))
        S_list.append(lS[lfs])
        C_list.append(lC[lfs])
        fp_list.append(np.full(lfs.size, new_id, np.int32))
        patch_slices[p] = (pos_f, pos_f + lfs.size)
        pos_f += lfs.size
    face_owner = np.concatenate(own_list)
    face_neighbour = np.concatenate(nb_list)
    face_S = np.concatenate(S_list)
    del S_list
    face_C = np.concatenate(C_list)
    # zeros where no periodic pair is: np.zeros' pages that are never written are never backed
    # by memory (issue 18, memory: 72 B per cell on a periodic box, all but its periodic faces)
    face_shift = np.zeros((face_owner.size, 3))
    for a, b, t in shift_rows:
        face_shift[a:b] = t
    face_patch = np.concatenate(fp_list)
    F = face_owner.size
    face_A = np.linalg.norm(face_S, axis=1)
    # the mesh keeps |S| and N = S / |S|, not S (Mesh.face_area_vec derives it; issue 18, memory)
    face_n = face_S / face_A[:, None]
    del face_S
    return (face_owner, face_neighbour, face_A, face_n, face_C, face_shift, face_patch, n_internal,
            remaining, patch_slices, periodic_info)


def _adjacency(face_owner, face_neighbour, n_internal, nc):
    """Phase 7: cell -> faces (with the owner sign) and cell -> neighbour cells, CSR."""
    F = face_owner.size
    it = index_dtype(nc, F, 2 * F)
    face_owner = np.asarray(face_owner, it)
    face_neighbour = np.asarray(face_neighbour, it)
    # ---- CSR adjacency ----------------------------------------------------------------------
    fi = np.arange(F, dtype=it)
    cells_cf = np.concatenate([face_owner, face_neighbour[:n_internal]])
    faces_cf = np.concatenate([fi, fi[:n_internal]])
    # int8 (+1 / -1): 1 B per entry instead of float64's 8 (issue 18, memory; the kernels'
    # products s * x convert it exactly)
    sign_cf = np.concatenate([np.ones(F, np.int8), -np.ones(n_internal, np.int8)])
    o = np.argsort(cells_cf, kind="stable")
    cell_face_idx = faces_cf[o]
    cell_face_sign = sign_cf[o]
    del o, faces_cf, sign_cf, fi
    cell_face_ptr = np.zeros(nc + 1, it)
    np.cumsum(np.bincount(cells_cf, minlength=nc), out=cell_face_ptr[1:])
    del cells_cf
    cc_a = np.concatenate([face_owner[:n_internal], face_neighbour[:n_internal]])
    cc_b = np.concatenate([face_neighbour[:n_internal], face_owner[:n_internal]])
    o = np.argsort(cc_a, kind="stable")
    cell_cell_idx = cc_b[o]
    del o, cc_b
    cell_cell_ptr = np.zeros(nc + 1, it)
    np.cumsum(np.bincount(cc_a, minlength=nc), out=cell_cell_ptr[1:])
    return cell_face_ptr, cell_face_idx, cell_face_sign, cell_cell_ptr, cell_cell_idx


def _check_domain_volume(lS, lC, bnd_lf, vol, name):
    """Phase 8: the cell volumes add up to the volume the boundary encloses."""
    # domain volume from the boundary (divergence theorem, periodic patches included)
    xb = lC[bnd_lf]
    dom_vol = np.einsum("ij,ij->i", lS[bnd_lf], xb - xb.mean(axis=0)).sum() / 3.0
    vol_sum = vol.sum()
    if abs(dom_vol - vol_sum) > 1e-9 * abs(vol_sum):
        raise MeshError(f"{name}: cell volumes sum to {vol_sum:.12e} but the boundary encloses {dom_vol:.12e}")
    return dom_vol


def _tname(t) -> str:
    from ufvm.mesh.mesh import CELL_TYPE_NAMES

    return CELL_TYPE_NAMES.get(int(t), str(t))


def from_meshio(m, periodic=(), name="mesh", meta=None) -> Mesh:
    """Build a Mesh from a ``meshio.Mesh`` read from gmsh: 3D cells become cells; 2D
    elements carrying a physical group (``gmsh:physical`` + ``field_data``) become named
    boundary patches."""
    tag_names = {}
    for gname, (tag, dim) in getattr(m, "field_data", {}).items():
        if int(dim) == 2:
            tag_names[int(tag)] = gname
    phys = m.cell_data.get("gmsh:physical")
    cell_blocks, boundary = [], {}
    unnamed = 0
    for bi, block in enumerate(m.cells):
        t, data = block.type, np.asarray(block.data)
        if t in LOCAL_FACES:
            if t in GMSH_TO_VTK:
                data = data[:, GMSH_TO_VTK[t]]
            cell_blocks.append((t, data))
        elif t in ("triangle", "quad"):
            tags = np.asarray(phys[bi]) if phys is not None else np.zeros(len(data), int)
            for tag in np.unique(tags):
                gname = tag_names.get(int(tag))
                if gname is None:
                    unnamed += int((tags == tag).sum())
                    continue
                boundary.setdefault(gname, []).append(data[tags == tag])
        elif t in ("line", "vertex", "line3", "point"):
            continue
        else:
            raise MeshError(f"{name}: unsupported element type {t!r} in the mesh file")
    if unnamed and not boundary:
        raise MeshError(f"{name}: the mesh file has boundary faces but no named (physical) groups for them")
    return build_mesh(m.points, cell_blocks, boundary, periodic=periodic, name=name, meta=meta)
