"""The finite-volume mesh: a frozen dataclass of plain numpy arrays.

Kernels take these arrays, never the object.  See docs/architecture.md for the contract.
Face ordering: internal faces (periodic faces included) first, then boundary faces grouped
by patch, each patch a contiguous slice.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# VTK cell type ids of the supported cells
VTK_TETRA = 10
VTK_HEXAHEDRON = 12
VTK_WEDGE = 13
VTK_PYRAMID = 14

CELL_TYPE_NAMES = {VTK_TETRA: "tetra", VTK_HEXAHEDRON: "hexahedron", VTK_WEDGE: "wedge", VTK_PYRAMID: "pyramid"}

#: the connectivity arrays, stored in one integer type: ``index_dtype`` of the mesh's sizes
INDEX_FIELDS = ("cell_node_ptr", "cell_node_idx", "face_owner", "face_neighbour", "cell_face_ptr", "cell_face_idx",
                "cell_cell_ptr", "cell_cell_idx")


def index_dtype(*sizes):
    """The integer type of a mesh's index arrays: int32 while every count and CSR length is below
    2^31 (half the bytes of int64: issue 18, memory), int64 beyond."""
    return np.int32 if max((int(x) for x in sizes), default=0) < 2**31 - 1 else np.int64


@dataclass(frozen=True, eq=False)
class Mesh:
    """Unstructured polyhedral mesh with face/cell connectivity.

    Every array is documented with its shape; n = n_cells, F = n_faces.
    """

    name: str
    points: np.ndarray  # (n_points, 3) node coordinates [m]
    cell_type: np.ndarray  # (n,) int8 VTK cell type (10 tet, 12 hex, 13 wedge, 14 pyramid)
    cell_node_ptr: np.ndarray  # (n+1,) CSR pointer into cell_node_idx (index arrays: int32, int64 beyond 2^31)
    cell_node_idx: np.ndarray  # (sum nodes,) node ids per cell, VTK ordering
    cell_centroid: np.ndarray  # (n, 3) volume centroid [m]
    cell_volume: np.ndarray  # (n,) volume [m^3], > 0
    face_owner: np.ndarray  # (F,) owner cell
    face_neighbour: np.ndarray  # (F,) neighbour cell, -1 on boundary faces
    face_area: np.ndarray  # (F,) |S_f| [m^2]
    face_normal: np.ndarray  # (F, 3) unit normal S_f / |S_f| out of the owner (face_area_vec: derived)
    face_centroid: np.ndarray  # (F, 3) area centroid [m]
    face_shift: np.ndarray  # (F, 3) neighbour image = cell_centroid[nb] + face_shift (periodic)
    face_patch: np.ndarray  # (F,) int32 boundary patch id, -1 on internal faces
    n_internal: int  # number of internal faces (they come first)
    patch_names: tuple  # boundary patch names in id order
    patch_slices: dict  # name -> (start, stop) face range of the patch
    periodic: dict  # pair name "a:b" -> {"faces": internal face ids, "translation": (3,)}
    cell_face_ptr: np.ndarray  # (n+1,) CSR pointer: faces of each cell
    cell_face_idx: np.ndarray  # face ids
    cell_face_sign: np.ndarray  # int8: +1 if the cell owns the face, -1 otherwise
    cell_cell_ptr: np.ndarray  # (n+1,) CSR pointer: face neighbours of each cell
    cell_cell_idx: np.ndarray  # neighbour cell ids (through internal faces)
    meta: dict = field(default_factory=dict)  # provenance: source file, hash, build time

    def __post_init__(self):
        # one index type for every connectivity array (int32 below 2^31 entries), whoever built
        # the mesh (the builder, a native file written with int64, a rank's local mesh)
        sizes = [self.points.shape[0]] + [np.shape(getattr(self, k))[0] for k in INDEX_FIELDS]
        it = index_dtype(*sizes)
        for k in INDEX_FIELDS:
            a = getattr(self, k)
            if not (isinstance(a, np.ndarray) and a.dtype == it and a.flags.c_contiguous):
                object.__setattr__(self, k, np.ascontiguousarray(a, dtype=it))
        # the face signs as int8 (+1 / -1, exact in any type: a float64 sign from an older
        # native file converts without change of value; issue 18, memory)
        s = self.cell_face_sign
        if not (isinstance(s, np.ndarray) and s.dtype == np.int8 and s.flags.c_contiguous):
            object.__setattr__(self, "cell_face_sign", np.ascontiguousarray(s, dtype=np.int8))

    # ---- derived arrays ------------------------------------------------
    @property
    def face_area_vec(self) -> np.ndarray:
        """(F, 3) area vector S_f = |S_f| N_f out of the owner [m^2], computed on each use
        (not stored: 72 B per cell of a hex mesh, issue 18, memory; no solver reads it).  It
        equals the builder's S_f to round-off (N_f = S_f / |S_f| was rounded once)."""
        return self.face_area[:, None] * self.face_normal

    # ---- derived sizes -------------------------------------------------
    @property
    def n_cells(self) -> int:
        return int(self.cell_volume.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.face_owner.shape[0])

    @property
    def n_boundary(self) -> int:
        return self.n_faces - self.n_internal

    @property
    def bbox(self) -> np.ndarray:
        """(2, 3) lower and upper corner of the node cloud."""
        return np.array([self.points.min(axis=0), self.points.max(axis=0)])

    @property
    def volume(self) -> float:
        return float(self.cell_volume.sum())

    def patch(self, name: str) -> np.ndarray:
        """Face ids of boundary patch ``name`` (MeshError naming the patch if absent)."""
        if name not in self.patch_slices:
            from ufvm.errors import MeshError

            raise MeshError(
                f"mesh {self.name!r} has no boundary group {name!r} (groups: {', '.join(self.patch_names) or 'none'})"
            )
        a, b = self.patch_slices[name]
        return np.arange(a, b)

    def face_delta(self) -> np.ndarray:
        """(F, 3) vector from the owner centroid to the neighbour image (internal faces)
        or to the face centroid (boundary faces)."""
        d = self.face_centroid - self.cell_centroid[self.face_owner]
        ni = self.n_internal
        d[:ni] = self.cell_centroid[self.face_neighbour[:ni]] + self.face_shift[:ni] - self.cell_centroid[self.face_owner[:ni]]
        return d

    def cell_size(self) -> np.ndarray:
        """(n,) characteristic cell size V^(1/3) [m]."""
        return np.cbrt(self.cell_volume)

    def summary(self) -> str:
        types, counts = np.unique(self.cell_type, return_counts=True)
        kinds = ", ".join(f"{c} {CELL_TYPE_NAMES.get(int(t), t)}" for t, c in zip(types, counts))
        return (
            f"mesh {self.name}: {self.n_cells} cells ({kinds}), {self.n_faces} faces "
            f"({self.n_internal} internal), patches: "
            + ", ".join(f"{p}[{b - a}]" for p, (a, b) in self.patch_slices.items())
            + (f"; periodic: {', '.join(self.periodic)}" if self.periodic else "")
        )
