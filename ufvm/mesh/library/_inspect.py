"""meshio-level inspection of the generated .msh files (independent of ufvm.mesh).

Used by tests/unit/test_meshes.py and to measure the cell counts in meshes/README.md:

    python meshes/_inspect.py FILE.msh [FILE.msh ...]

Everything here works on the raw meshio data: cell counts per type, physical groups,
per-cell closedness and volume (divergence theorem over consistently oriented faces),
boundary area per physical group, "every boundary face is in exactly one group",
and node-for-node periodic pairing of two groups.
"""
from __future__ import annotations

import sys

import meshio
import numpy as np

# faces of each volume cell in the node order meshio returns for gmsh files (gmsh's order,
# which for these linear cells is VTK's), each listed so that its right-hand normal points
# out of a positively oriented cell
CELL_FACES = {
    "tetra": [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)],
    "pyramid": [(0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)],
    "wedge": [(0, 2, 1), (3, 4, 5), (0, 1, 4, 3), (1, 2, 5, 4), (2, 0, 3, 5)],
    "hexahedron": [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5),
                   (2, 3, 7, 6), (3, 0, 4, 7)],
}
FACE_TYPES = ("triangle", "quad")


def vector_area(pts: np.ndarray) -> np.ndarray:
    """Vector area of polygons pts (n, k, 3): 1/2 sum p_i x p_{i+1} (exact, any polygon)."""
    return 0.5 * np.cross(pts, np.roll(pts, -1, axis=1)).sum(axis=1)


class MeshInfo:
    def __init__(self, path):
        self.path = str(path)
        m = meshio.read(self.path, file_format="gmsh")  # (".msh" would try ansys first)
        self.m = m
        self.points = m.points
        names = {int(v[0]): k for k, v in m.field_data.items()}
        self.dim_of = {k: int(v[1]) for k, v in m.field_data.items()}
        phys = m.cell_data.get("gmsh:physical")
        self.volume_blocks = []   # (type, conn)
        self.groups = {}          # name -> list of (type, conn)
        for i, blk in enumerate(m.cells):
            name = names.get(int(phys[i][0])) if phys is not None and len(phys[i]) else None
            if blk.type in CELL_FACES:
                self.volume_blocks.append((blk.type, blk.data))
            if name is not None:
                self.groups.setdefault(name, []).append((blk.type, blk.data))
        self.periodic = m.gmsh_periodic or []

    # ---------------------------------------------------------------- counts
    def cell_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for t, c in self.volume_blocks:
            out[t] = out.get(t, 0) + len(c)
        return out

    def n_cells(self) -> int:
        return sum(self.cell_counts().values())

    def group_face_counts(self) -> dict[str, int]:
        return {k: sum(len(c) for t, c in v if t in FACE_TYPES)
                for k, v in self.groups.items() if self.dim_of.get(k) == 2}

    # ---------------------------------------------------------------- cells
    def cell_geometry(self):
        """-> (signed volume, |sum S_f| / sum |S_f|, sum |S_f|, centroid-ish) for all cells."""
        vols, clos, areas = [], [], []
        for t, conn in self.volume_blocks:
            P = self.points[conn]                                   # (n, k, 3)
            ref = P.mean(axis=1)
            ssum = np.zeros((len(conn), 3))
            asum = np.zeros(len(conn))
            v = np.zeros(len(conn))
            for f in CELL_FACES[t]:
                F = P[:, list(f), :]
                S = vector_area(F)
                xf = F.mean(axis=1) - ref
                ssum += S
                asum += np.linalg.norm(S, axis=1)
                v += np.einsum("ij,ij->i", xf, S) / 3.0
            vols.append(v)
            clos.append(np.linalg.norm(ssum, axis=1) / asum)
            areas.append(asum)
        return np.concatenate(vols), np.concatenate(clos), np.concatenate(areas)

    def total_volume(self) -> float:
        return float(np.abs(self.cell_geometry()[0]).sum())

    # ---------------------------------------------------------------- boundary
    def group_area(self, name: str) -> float:
        a = 0.0
        for t, c in self.groups[name]:
            if t in FACE_TYPES:
                a += np.linalg.norm(vector_area(self.points[c]), axis=1).sum()
        return float(a)

    def group_faces(self, name: str) -> list[np.ndarray]:
        return [c for t, c in self.groups[name] if t in FACE_TYPES]

    @staticmethod
    def _keys(faces: list[np.ndarray]) -> np.ndarray:
        rows = []
        for c in faces:
            k = np.sort(c, axis=1)
            if k.shape[1] == 3:
                k = np.hstack([np.full((len(k), 1), -1, dtype=k.dtype), k])
            rows.append(k.astype(np.int64))
        return np.vstack(rows) if rows else np.zeros((0, 4), np.int64)

    def exterior_faces(self) -> np.ndarray:
        """Sorted-node keys (n, 4) of the faces that belong to exactly one volume cell."""
        faces = []
        for t, conn in self.volume_blocks:
            for f in CELL_FACES[t]:
                faces.append(conn[:, list(f)])
        keys = self._keys(faces)
        u, cnt = np.unique(keys, axis=0, return_counts=True)
        if cnt.max() > 2:
            raise AssertionError(f"{self.path}: a face is shared by {cnt.max()} cells")
        return u[cnt == 1]

    def boundary_coverage(self) -> tuple[int, int, int]:
        """-> (exterior faces not in any group, faces in >1 group, group faces not exterior)."""
        ext = self.exterior_faces()
        patch_keys = [self._keys(self.group_faces(n))
                      for n, d in self.dim_of.items() if d == 2 and n in self.groups]
        allp = np.vstack(patch_keys)
        u, cnt = np.unique(allp, axis=0, return_counts=True)
        multi = int((cnt > 1).sum())
        ext_set = {tuple(r) for r in ext}
        pat_set = {tuple(r) for r in u}
        return len(ext_set - pat_set), multi, len(pat_set - ext_set)

    def periodic_mismatch(self, a: str, b: str) -> tuple[int, np.ndarray]:
        """Pair faces of group a with faces of group b by a single translation.

        -> (number of faces of a without a partner in b, translation b - a).
        """
        from scipy.spatial import cKDTree
        ca = np.vstack([self.points[c].mean(axis=1) for c in self.group_faces(a)])
        cb = np.vstack([self.points[c].mean(axis=1) for c in self.group_faces(b)])
        shift = cb.mean(axis=0) - ca.mean(axis=0)
        scale = float(np.ptp(self.points, axis=0).max())
        d, _ = cKDTree(cb).query(ca + shift)
        unmatched = int((d > 1e-9 * scale).sum()) + abs(len(ca) - len(cb))
        # node-for-node: the node sets must map onto each other too
        na = np.unique(np.concatenate([c.ravel() for c in self.group_faces(a)]))
        nb = np.unique(np.concatenate([c.ravel() for c in self.group_faces(b)]))
        dn, _ = cKDTree(self.points[nb]).query(self.points[na] + shift)
        unmatched += int((dn > 1e-9 * scale).sum()) + abs(len(na) - len(nb))
        return unmatched, shift


def summary(path) -> str:
    mi = MeshInfo(path)
    v, clos, _ = mi.cell_geometry()
    lines = [f"{path}: {mi.n_cells()} cells {mi.cell_counts()}",
             f"  points {len(mi.points)}, volume {np.abs(v).sum():.9g}, "
             f"min |V| {np.abs(v).min():.3g}, max closure {clos.max():.2g}, "
             f"signs {sorted(set(np.sign(v).astype(int)))}",
             f"  groups {mi.group_face_counts()}",
             f"  periodic entity pairs declared: {len(mi.periodic)}"]
    for n, f in mi.group_face_counts().items():
        lines.append(f"    {n}: {f} faces, area {mi.group_area(n):.9g}")
    return "\n".join(lines)


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(summary(p))
