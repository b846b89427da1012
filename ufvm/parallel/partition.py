"""Split a mesh's cells into parts: METIS (pymetis) on the cell graph, or recursive coordinate
bisection (RCB) where pymetis is not installed; halo layers and partition statistics.

The cell graph is the face-neighbour graph ``Mesh.cell_cell_ptr/idx`` (periodic faces are
internal faces, so a periodic neighbour is a neighbour): the A.5 Laplacian and the two-point
fluxes couple exactly these cells.  One halo layer is what the Poisson operator and the
face fluxes read; the least-squares gradient of a halo cell reads the second layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ufvm.errors import FeatureUnavailable

METHODS = ("metis", "rcb")


def _graph(mesh):
    return np.asarray(mesh.cell_cell_ptr, np.int64), np.asarray(mesh.cell_cell_idx, np.int64)


def partition_cells(mesh, n_parts: int, method: str = "metis", seed: int = 0) -> np.ndarray:
    """(n_cells,) int32 part of each cell, every part non-empty.  ``method``: "metis"
    (pymetis; FeatureUnavailable where it is not installed) or "rcb" (recursive coordinate
    bisection of the centroids, deterministic, no dependency)."""
    n = mesh.n_cells
    n_parts = int(n_parts)
    if n_parts < 1:
        raise ValueError(f"n_parts must be >= 1, not {n_parts}")
    if n_parts > n:
        raise ValueError(f"cannot split {n} cells into {n_parts} parts")
    if n_parts == 1:
        return np.zeros(n, np.int32)
    if method == "metis":
        try:
            import pymetis
        except ImportError:
            raise FeatureUnavailable("partition method 'metis' needs pymetis (pip install pymetis, or "
                                     "pip install -e .[mpi]); method 'rcb' needs nothing") from None
        xadj, adj = _graph(mesh)
        opts = pymetis.Options(seed=seed) if hasattr(pymetis, "Options") else None
        kw = {"options": opts} if opts is not None else {}
        adjacency = pymetis.CSRAdjacency(xadj, adj) if hasattr(pymetis, "CSRAdjacency") else None
        if adjacency is not None:
            _, memb = pymetis.part_graph(n_parts, adjacency, **kw)
        else:
            _, memb = pymetis.part_graph(n_parts, xadj=xadj, adjncy=adj, **kw)
        part = np.asarray(memb, np.int32)
    elif method == "rcb":
        part = np.empty(n, np.int32)
        _rcb(np.asarray(mesh.cell_centroid), np.arange(n), 0, n_parts, part)
    else:
        raise ValueError(f"unknown partition method {method!r} (one of {', '.join(METHODS)})")
    counts = np.bincount(part, minlength=n_parts)
    if (counts == 0).any():
        raise ValueError(f"partition left part(s) {np.flatnonzero(counts == 0).tolist()} empty")
    return part


def _rcb(x, ids, first, n_parts, out):
    if n_parts == 1:
        out[ids] = first
        return
    left = n_parts // 2
    ext = x[ids].max(axis=0) - x[ids].min(axis=0)
    axis = int(np.argmax(ext))
    order = ids[np.lexsort((ids, x[ids, axis]))]  # ties broken by cell id: deterministic
    k = int(round(len(ids) * left / n_parts))
    _rcb(x, order[:k], first, left, out)
    _rcb(x, order[k:], first + left, n_parts - left, out)


def halo_layers(mesh, part: np.ndarray, rank: int, layers: int = 2) -> list[np.ndarray]:
    """Cells of the halo of part ``rank``: [layer 1, layer 2, ...] (sorted global ids), layer
    k = the face neighbours of layer k-1 (layer 0 = the owned cells) not in an earlier layer."""
    ptr, idx = _graph(mesh)
    rows = np.repeat(np.arange(ptr.size - 1), np.diff(ptr))  # the row of every graph entry
    seen = np.asarray(part) == rank
    front = seen.copy()
    out = []
    for _ in range(int(layers)):
        nb = np.unique(idx[front[rows]])
        new = nb[~seen[nb]]
        seen[new] = True
        out.append(new)
        front = np.zeros_like(seen)
        front[new] = True
    return out


@dataclass
class PartitionStats:
    n_parts: int
    method: str
    cells: np.ndarray  # (P,) owned cells per part
    halo1: np.ndarray  # (P,) first-layer halo cells per part
    halo2: np.ndarray  # (P,) second-layer halo cells per part
    edge_cut: int  # internal faces whose two cells lie in different parts
    n_faces_internal: int
    neighbours: np.ndarray  # (P,) number of parts each part exchanges with

    @property
    def imbalance(self) -> float:
        return float(self.cells.max() / self.cells.mean())

    @property
    def halo_fraction(self) -> float:
        """Largest part's first-layer halo over its owned cells."""
        return float(np.max(self.halo1 / self.cells))

    def line(self) -> str:
        return (f"partition: {self.n_parts} parts ({self.method}), cells {int(self.cells.min())}-{int(self.cells.max())} "
                f"(imbalance {self.imbalance:.3f}), edge cut {self.edge_cut} of {self.n_faces_internal} internal faces "
                f"({100 * self.edge_cut / max(self.n_faces_internal, 1):.2f} %), halo 1st layer up to "
                f"{100 * self.halo_fraction:.1f} % of a part, neighbours up to {int(self.neighbours.max())}")

    def as_dict(self) -> dict:
        return {"n_parts": self.n_parts, "method": self.method, "cells": self.cells.tolist(),
                "halo1": self.halo1.tolist(), "halo2": self.halo2.tolist(), "edge_cut": self.edge_cut,
                "n_faces_internal": self.n_faces_internal, "imbalance": self.imbalance,
                "halo_fraction": self.halo_fraction, "neighbours": self.neighbours.tolist()}


def partition_stats(mesh, part: np.ndarray, method: str = "") -> PartitionStats:
    P = int(part.max()) + 1
    ni = mesh.n_internal
    o = part[mesh.face_owner[:ni]]
    nb = part[mesh.face_neighbour[:ni]]
    cut = o != nb
    h1 = np.zeros(P, np.int64)
    h2 = np.zeros(P, np.int64)
    for r in range(P):
        l1, l2 = halo_layers(mesh, part, r, 2)
        h1[r], h2[r] = l1.size, l2.size
    pairs = np.unique(np.stack([np.minimum(o[cut], nb[cut]), np.maximum(o[cut], nb[cut])], axis=1), axis=0) \
        if cut.any() else np.zeros((0, 2), np.int64)
    nbrs = np.bincount(pairs.ravel(), minlength=P) if pairs.size else np.zeros(P, np.int64)
    return PartitionStats(P, method, np.bincount(part, minlength=P), h1, h2, int(cut.sum()), int(ni), nbrs)
