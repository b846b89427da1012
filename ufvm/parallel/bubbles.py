"""Bubbles over a partition: each rank tracks the bubbles of its owned cells; a bubble whose
step ends in a halo cell migrates to the rank that owns that cell.

Within one flow step a bubble may wander into the halo (two layers: far more than the one-cell
CFL travel of a step); the interpolated fields there are current because ``exchange_fields``
refreshes every field the bubbles read over the whole halo.  ``migrate`` then hands each such
bubble, with all its arrays (position, velocity, diameter, density, status, id, the interval's
force averages), to the owner of its cell, in the receiver's local numbering; every rank keeps
its bubbles in ascending id, the serial order.  A bubble that left the local mesh altogether
(the walk met the halo cut) is an error that names it: the step moved it further than the
halo reaches.

The interphase coupling's cell sums (eqs. 11-15: the kernel-weighted volume and reaction of each
bubble) reach cells of other ranks: ``sum_to_owners`` adds every rank's contributions to a
whole-mesh array and hands each rank its local part (with the replicated mesh of this version,
one allreduce of the whole field).
"""

from __future__ import annotations

import numpy as np

from ufvm.bubbles.cloud import ACTIVE, BubbleCloud

_ROW_FIELDS = ("x", "u", "d", "rho", "cell", "status", "id")


def _take(cloud: BubbleCloud, rows) -> dict:
    d = {k: np.asarray(getattr(cloud, k))[rows] for k in _ROW_FIELDS}
    d["force_avg"] = {k: v[rows] for k, v in cloud.force_avg.items()}
    return d


def _cloud_from(parts: list[dict], counts: dict) -> BubbleCloud:
    parts = [p for p in parts if p["x"].shape[0]] or parts[:1]
    cat = {k: np.concatenate([p[k] for p in parts]) for k in _ROW_FIELDS}
    order = np.argsort(cat["id"], kind="stable")
    c = BubbleCloud(*(cat[k][order] for k in _ROW_FIELDS))
    keys = parts[0]["force_avg"].keys() if parts else ()
    c.force_avg = {k: np.concatenate([p["force_avg"][k] for p in parts])[order] for k in keys}
    c.counts = dict(counts)
    return c


def owned_cloud(cloud: BubbleCloud, global_cells: np.ndarray, plan, part) -> BubbleCloud:
    """The bubbles of ``cloud`` (the whole cloud, every rank alike) whose cell
    (``global_cells``: global ids) this rank owns, their cells in local numbering."""
    rows = np.flatnonzero(part[global_cells] == plan.rank)
    d = _take(cloud, rows)
    d["cell"] = plan.to_local(global_cells[rows])
    return _cloud_from([d], cloud.counts)


def migrate(comm, plan, part, cloud: BubbleCloud) -> tuple[BubbleCloud, int]:
    """Send every active bubble in a halo cell to the owner of that cell; returns (this
    rank's new cloud, bubbles sent)."""
    no = plan.n_owned
    cell = np.asarray(cloud.cell)
    act = np.asarray(cloud.status) == ACTIVE
    if (act & (cell < 0)).any():
        i = int(np.flatnonzero(act & (cell < 0))[0])
        raise RuntimeError(f"bubble id {int(cloud.id[i])} at {cloud.x[i].tolist()} has no cell on rank {plan.rank}: "
                           "it moved further than the halo reaches in one flow step (reduce dt)")
    leaving = act & (cell >= no)
    gl = plan.local_ids
    dest = np.full(cell.size, plan.rank)
    dest[leaving] = part[gl[cell[leaving]]]
    out = []
    for q in range(comm.size):
        rows = np.flatnonzero(leaving & (dest == q)) if q != plan.rank else np.array([], np.int64)
        d = _take(cloud, rows)
        d["cell"] = gl[d["cell"]]  # global ids in transit
        out.append(d)
    got = comm.alltoall(out)
    keep = _take(cloud, np.flatnonzero(~leaving))
    for d in got:
        d["cell"] = plan.to_local(d["cell"])
    return _cloud_from([keep] + [g for q, g in enumerate(got) if q != plan.rank], cloud.counts), int(leaving.sum())


def exchange_fields(comm, plan, fields: dict) -> dict:
    """Halo exchange of every (n_local, ...) array of ``fields`` (in place; returns it)."""
    for k, v in fields.items():
        if isinstance(v, np.ndarray) and v.shape[:1] == (plan.n_local,):
            a = np.ascontiguousarray(v) if not v.flags.c_contiguous or not v.flags.writeable else v
            if a is v and not v.flags.owndata:
                a = v.copy()
            plan.exchange(comm, a)
            fields[k] = a
    return fields


def sum_to_owners(comm, plan, n_global: int, contrib_global: np.ndarray) -> np.ndarray:
    """Every rank's (n_global, ...) contributions summed; this rank's local cells returned."""
    total = np.zeros_like(contrib_global)
    from mpi4py import MPI

    comm.Allreduce(np.ascontiguousarray(contrib_global), total, op=MPI.SUM)
    return total[plan.local_ids]


def gather_cloud(comm, plan, cloud: BubbleCloud) -> BubbleCloud:
    """The whole cloud (every rank), cells as global ids, in id order."""
    d = _take(cloud, np.arange(cloud.n))
    d["cell"] = np.where(d["cell"] >= 0, plan.local_ids[np.clip(d["cell"], 0, None)], -1)
    return _cloud_from(comm.allgather(d), cloud.counts)
