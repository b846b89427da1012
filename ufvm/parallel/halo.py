"""A rank's local numbering and the exchange of cell values with its neighbours.

Local numbering of rank r: its owned cells first (ascending global id), then its halo cells
ordered by (owning rank, global id), so that what arrives from one rank fills one contiguous
slice.  The plan of every rank follows from the global part array alone, so each rank builds
its own and the send order of rank q to r is, by construction, r's receive order from q.

``HaloPlan.start(values)`` posts the non-blocking sends and receives of the halo values
(``values``: (n_local, ...) with the owned part current); ``finish()`` waits and writes the
halo part: work on the owned cells can run in between (overlap).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ufvm.parallel.partition import halo_layers

_TAG = 77


@dataclass
class HaloPlan:
    rank: int
    n_parts: int
    owned: np.ndarray  # (n_owned,) global ids of the owned cells, ascending
    halo: np.ndarray  # (n_halo,) global ids of the halo cells, in local order
    halo_layer: np.ndarray  # (n_halo,) 1 or 2
    recv_from: dict  # rank q -> (start, stop) slice of the halo (local index - n_owned)
    send_to: dict  # rank q -> local indices (into owned) of the values q receives, in q's order
    n_global: int  # cells of the whole mesh
    g2l: dict = field(default_factory=dict, repr=False)
    counts: dict = field(default_factory=lambda: {"exchanges": 0, "bytes_sent": 0}, repr=False)

    @property
    def n_owned(self) -> int:
        return int(self.owned.size)

    @property
    def n_local(self) -> int:
        return int(self.owned.size + self.halo.size)

    @property
    def local_ids(self) -> np.ndarray:
        """(n_local,) global id of every local cell."""
        return np.concatenate([self.owned, self.halo])

    def to_local(self, gids) -> np.ndarray:
        """Local index of global cells (-1 where not local)."""
        lut = self._lut()
        g = np.asarray(gids, np.int64)
        return lut[g]

    def _lut(self):
        if "lut" not in self.g2l:
            lut = np.full(self.n_global, -1, np.int64)
            lut[self.local_ids] = np.arange(self.n_local)
            self.g2l["lut"] = lut
        return self.g2l["lut"]

    # ---- exchange ---------------------------------------------------------------------
    def start(self, comm, values: np.ndarray):
        """Post the halo exchange of ``values`` (n_local, ...) in place; returns a handle for
        ``finish``.  ``comm``: an mpi4py communicator."""
        reqs = []
        bufs = []
        no = self.n_owned
        for q, (a, b) in self.recv_from.items():
            reqs.append(comm.Irecv(values[no + a:no + b], source=q, tag=_TAG))
        for q, idx in self.send_to.items():
            buf = np.ascontiguousarray(values[idx])
            bufs.append(buf)
            reqs.append(comm.Isend(buf, dest=q, tag=_TAG))
        return reqs, bufs

    @staticmethod
    def finish(handle):
        from mpi4py import MPI

        reqs, _bufs = handle
        MPI.Request.Waitall(reqs)

    def exchange(self, comm, values: np.ndarray) -> np.ndarray:
        """Blocking exchange: the halo part of ``values`` takes its owners' values."""
        if not values.flags.c_contiguous:
            raise ValueError("halo exchange needs a C-contiguous array")
        self.finish(self.start(comm, values))
        self.counts["exchanges"] += 1
        self.counts["bytes_sent"] += sum(idx.size for idx in self.send_to.values()) * values[:1].nbytes
        return values


def build_plan(mesh, part: np.ndarray, rank: int, layers: int = 2) -> HaloPlan:
    """The plan of rank ``rank`` for ``layers`` halo layers (1 or 2)."""
    part = np.asarray(part)
    P = int(part.max()) + 1
    owned = np.flatnonzero(part == rank)
    lay = halo_layers(mesh, part, rank, layers)
    halo = np.concatenate(lay) if lay else np.array([], np.int64)
    layer = np.concatenate([np.full(a.size, k + 1, np.int8) for k, a in enumerate(lay)]) if lay else np.array([], np.int8)
    order = np.lexsort((halo, part[halo]))  # by owner rank, then global id
    halo, layer = halo[order], layer[order]
    recv_from = {}
    owners = part[halo]
    for q in np.unique(owners):
        w = np.flatnonzero(owners == q)
        recv_from[int(q)] = (int(w[0]), int(w[-1]) + 1)
    # what rank q receives from us: q's halo cells that we own, in q's order (global id)
    lut = np.full(part.size, -1, np.int64)
    lut[owned] = np.arange(owned.size)
    send_to = {}
    # the halo relation is symmetric within `layers` face steps: only the ranks we receive
    # from can receive from us
    for q in sorted(recv_from):
        qh = np.concatenate(halo_layers(mesh, part, q, layers))
        mine = np.sort(qh[part[qh] == rank])
        if mine.size:
            send_to[q] = lut[mine]
    return HaloPlan(int(rank), P, owned, halo, layer, recv_from, send_to, int(part.size))
