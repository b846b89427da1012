"""The flow solver over a partition: each rank runs the serial ``FlowSolver`` on its local mesh
(owned cells + two halo layers, ``ufvm.parallel.submesh``), with the two linear solves made
global and the halo refreshed after each step.

Why it equals the serial solver: every owned cell's step reads at most two face hops of data
(a gradient of a halo cell, then the face value that uses it), all of it current in a two-layer
halo; the momentum and Poisson systems are solved over the owned rows of the whole partition
(``DistributedPoisson``; a distributed Jacobi-BiCGSTAB here); their solutions are exchanged
before anything reads them.  What the halo cells compute is overwritten by the exchange that
ends each step (cell state, and the face state of faces that touch no owned cell, which the
rank of the face's owner cell sends).

Limits of this version (docs/parallel.md): the global mesh and the Poisson hierarchy are
replicated on every rank (set-up and memory do not fall with the ranks); the cell sums inside
a step (the "a6_conservative" gradient's uniform correction, the momentum-budget impulses, the
continuity and CFL diagnostics) are taken over the local mesh, so the pressure gradient is exact
only where "a6" applies (orthogonal all-hex meshes); bubbles and coupling do not run here yet.
"""

from __future__ import annotations

import logging

import numpy as np

from ufvm.flow.solver import FlowSolver
from ufvm.parallel.reduce import allmax, allsum
from ufvm.parallel.dpoisson import DistributedPoisson
from ufvm.parallel.halo import build_plan
from ufvm.parallel.partition import partition_cells, partition_stats
from ufvm.parallel.submesh import HALO_PATCH, local_mesh

log = logging.getLogger("ufvm.parallel")

#: FlowSolver attributes of the cell state (first axis = cells) refreshed after each step
CELL_STATE = ("u", "u_prev", "p", "p_prev", "grad_p", "grad_p_old", "grad_u_old", "theta", "rho", "rho_old", "body_force")
#: ... and of the face state (first axis = faces)
FACE_STATE = ("uN", "uN_old", "gN")
#: options resolved from the mesh ("auto") that the local mesh must not re-decide
RESOLVED = ("face_interp", "cell_velocity", "pressure_gradient", "nonorth", "convection_face", "face_fit")
#: ... and decided from the mesh as attributes (set on the local solver from the whole mesh's)
RESOLVED_ATTRS = ("_nonorth_extrapolate", "skew")


class _PoissonOverPartition:
    """The ``PoissonSolver.solve`` contract on the local vector: the owned rows solved over
    the partition, the halo filled by exchange."""

    def __init__(self, comm, plan, dp):
        self.comm, self.plan, self.dp = comm, plan, dp

    def solve(self, b, x0=None):
        no = self.plan.n_owned
        x, info = self.dp.solve(np.asarray(b)[:no], None if x0 is None else np.asarray(x0)[:no])
        out = np.empty(self.plan.n_local)
        out[:no] = x
        self.plan.exchange(self.comm, out)
        return out, info


class _FaceExchange:
    """The faces of the local mesh that touch no owned cell get their values from the rank
    that owns their (global) owner cell."""

    def __init__(self, comm, mesh, part, plan, lmesh, gface):
        rank = comm.rank
        ni = lmesh.n_internal
        no = plan.n_owned
        own, nb = lmesh.face_owner[:ni], lmesh.face_neighbour[:ni]
        need = np.flatnonzero((own >= no) & (nb >= no))
        src = part[mesh.face_owner[gface[need]]]
        self.recv = {}
        asks = [[] for _ in range(comm.size)]
        for q in np.unique(src):
            w = need[src == q]
            self.recv[int(q)] = w
            asks[int(q)] = gface[w].tolist()
        got = comm.alltoall(asks)  # what each rank asks of us, as global face ids
        lut = {int(g): i for i, g in enumerate(gface[:ni])}
        self.send = {q: np.array([lut[g] for g in ids], np.int64) for q, ids in enumerate(got) if ids and q != rank}

    def exchange(self, comm, arr):
        reqs, bufs = [], []
        recv_bufs = {}
        for q, idx in self.recv.items():
            buf = np.empty((idx.size,) + arr.shape[1:])
            recv_bufs[q] = buf
            reqs.append(comm.Irecv(buf, source=q, tag=79))
        for q, idx in self.send.items():
            buf = np.ascontiguousarray(arr[idx])
            bufs.append(buf)
            reqs.append(comm.Isend(buf, dest=q, tag=79))
        if reqs:
            from mpi4py import MPI

            MPI.Request.Waitall(reqs)
        for q, idx in self.recv.items():
            arr[idx] = recv_bufs[q]


def _bicgstab(comm, matvec, dinv, b, x, tol, maxiter, counts=None):
    """Jacobi-preconditioned BiCGSTAB on the owned rows, global dot products; stops on the
    true relative residual ||b - M x|| <= tol ||b||.  Returns (x, iterations, residual)."""
    counts = {} if counts is None else counts
    counts.setdefault("reductions", 0)

    def dot(a, c):
        counts["reductions"] += 1
        return allsum(comm, float(a @ c))
    bn = np.sqrt(dot(b, b))
    if bn == 0.0:
        return np.zeros_like(b), 0, 0.0
    r = b - matvec(x)
    res = np.sqrt(dot(r, r)) / bn
    rh = r.copy()
    rho = alpha = omega = 1.0
    v = np.zeros_like(b)
    p = np.zeros_like(b)
    it = 0
    while res > tol and it < maxiter:
        rho_new = dot(rh, r)
        if rho_new == 0.0:
            break
        beta = (rho_new / rho) * (alpha / omega)
        p = r + beta * (p - omega * v)
        ph = dinv * p
        v = matvec(ph)
        alpha = rho_new / dot(rh, v)
        s = r - alpha * v
        sh = dinv * s
        t = matvec(sh)
        tt = dot(t, t)
        omega = dot(t, s) / tt if tt > 0.0 else 0.0
        x = x + alpha * ph + omega * sh
        r = s - omega * t
        rho = rho_new
        it += 1
        res = np.sqrt(dot(r, r)) / bn
        if omega == 0.0:
            break
    r = b - matvec(x)
    return x, it, np.sqrt(dot(r, r)) / bn


class PartitionedFlowSolver(FlowSolver):
    """``PartitionedFlowSolver(comm, mesh, rho_l, mu_l, bcs, part=None, method="metis",
    halo_layers=2, **FlowSolver options)``: the rank's share of the flow; ``gather(name)``
    returns a cell field of the whole mesh (on every rank).  ``halo_layers``: 2 for the flow;
    3 where bubbles are tracked (a sub-cell move near an edge of a tet mesh can cross three
    face layers: tests/unit/mpi/bubbles_check.py)."""

    def __init__(self, comm, mesh, rho_l, mu_l, bcs=None, part=None, method="metis", halo_layers=2, **opts):
        self.comm = comm
        self.global_mesh = mesh
        if part is None:
            part = partition_cells(mesh, comm.size, method) if comm.rank == 0 else None
            part = comm.bcast(part, root=0)
        self.part = np.asarray(part)
        if comm.rank == 0:  # the partition's statistics, one ufvm.log line
            self.partition_stats = partition_stats(mesh, self.part, method)
            log.info("%s", self.partition_stats.line())
        if int(halo_layers) < 2:
            raise ValueError(f"halo_layers must be >= 2 (the step's two-hop stencils), not {halo_layers}")
        self.plan = build_plan(mesh, self.part, comm.rank, layers=int(halo_layers))
        lmesh, self.gface = local_mesh(mesh, self.plan)
        # the global operator and the "auto" choices: from the whole mesh (replicated set-up)
        ref = FlowSolver(mesh, rho_l, mu_l, bcs, **opts)
        resolved = {k: getattr(ref, k) for k in RESOLVED if hasattr(ref, k)}
        resolved_attrs = {k: getattr(ref, k) for k in RESOLVED_ATTRS if hasattr(ref, k)}
        bcs_l = dict(bcs or {})
        bcs_l[HALO_PATCH] = {"type": "slip"}  # what it does reaches only the outer halo layer
        super().__init__(lmesh, rho_l, mu_l, bcs_l, **{**opts, **resolved})
        for k, v in resolved_attrs.items():
            setattr(self, k, v)
        if self.singular != ref.singular:
            self.singular = ref.singular
        dp = DistributedPoisson(comm, self.part, ref.lap, ref.singular, tol=ref.poisson.tol, maxiter=ref.poisson.maxiter,
                                serial=ref.poisson)  # the whole mesh's hierarchy, smoother included
        self.poisson = _PoissonOverPartition(comm, self.plan, dp)
        self.faces_x = _FaceExchange(comm, mesh, self.part, self.plan, lmesh, self.gface)
        self.momentum_counts = {"reductions": 0}
        self._dp = dp
        del ref

    def comm_counts(self) -> dict:
        """Messages of this rank so far: halo exchanges (and bytes sent), global reductions
        (Poisson CG and its AMG cycle, momentum BiCGSTAB), AMG-level exchanges."""
        return {"halo_exchanges": self.plan.counts["exchanges"], "halo_bytes_sent": self.plan.counts["bytes_sent"],
                "reductions_poisson": self._dp.reductions, "reductions_momentum": self.momentum_counts["reductions"],
                "amg_level_exchanges": getattr(self._dp.M, "exchanges", 0)}

    def set_initial(self, init, project=True, **params):
        super().set_initial(init, project=project, **params)
        if self.singular:  # the serial solver removes the mean over every cell, here over the local ones
            from ufvm.flow.initial import INITIAL_CONDITIONS

            f = init if callable(init) else INITIAL_CONDITIONS.get(init)(**params)
            p0 = f(self.mesh.cell_centroid)[1]
            if p0 is not None:
                p0 = np.array(p0, float).reshape(self.mesh.n_cells)
                no = self.plan.n_owned
                mean = allsum(self.comm, float(np.sum(p0[:no]))) / self.global_mesh.n_cells
                self.p = p0 - mean
                self.p_prev = self.p.copy()
        self._refresh()

    # ---- the solver's sums and maxima, over the cells and faces each rank owns
    def _owned_face_mask(self):
        if not hasattr(self, "_ofm"):
            a, b = self.mesh.patch_slices[HALO_PATCH]
            m = self.mesh.face_owner < self.plan.n_owned
            m[a:b] = False
            self._ofm = m
        return self._ofm

    def _cell_sum(self, a):
        return allsum(self.comm, np.sum(np.asarray(a)[:self.plan.n_owned], axis=0))

    def _bnd_sum(self, a):
        m = self._owned_face_mask()[self.mesh.n_internal:]
        return allsum(self.comm, np.sum(np.asarray(a)[m], axis=0))

    def _face_sum(self, a, faces):
        m = self._owned_face_mask()[np.asarray(faces)]
        return allsum(self.comm, np.sum(np.asarray(a)[m], axis=0))

    def _cell_max(self, a):
        return self._allmax(np.max(np.asarray(a)[:self.plan.n_owned], initial=-np.inf))

    # ---- the solver's cell reductions, over the owned cells of every rank
    def _allmax(self, v: float) -> float:
        return allmax(self.comm, float(v))

    def cfl(self, dt, uN=None):
        uN = self.uN if uN is None else uN
        no = self.plan.n_owned
        s = self._abs_sum(np.abs(uN) * self.geom.area)[:no]
        return self._allmax(dt * np.max(s / (2.0 * self.geom.volume[:no]), initial=0.0))

    def kinetic_energy(self):
        no = self.plan.n_owned
        rho_n = 0.5 * (self.rho_old + self.rho)[:no]
        return float(allsum(self.comm, float(0.5 * np.sum(rho_n * self.geom.volume[:no] * np.einsum("ci,ci->c", self.u[:no], self.u[:no])))))

    def liquid_momentum(self):
        no = self.plan.n_owned
        rho = 0.5 * (self.rho_old + self.rho)[:no]
        return allsum(self.comm, ((self.geom.volume[:no] * rho)[:, None] * self.u[:no]).sum(0))

    def _relax_weights(self, dt, Gu):
        """The "relaxed" face velocity's strain rate max_c |grad u|_F over the whole mesh: the
        owned cell with the largest one, found over all ranks, handed to the serial formula."""
        if getattr(self, "face_tau", None) is not None:
            return super()._relax_weights(dt, Gu)
        no = self.plan.n_owned
        nrm = np.einsum("cij,cij->c", Gu[:no], Gu[:no])
        i = int(np.argmax(nrm)) if no else 0
        cands = self.comm.allgather((float(nrm[i]) if no else -1.0, np.array(Gu[i]) if no else np.zeros((3, 3))))
        best = max(cands, key=lambda c: c[0])[1]
        return super()._relax_weights(dt, best[None])

    def _solve3(self, M, rhs, x0, dinv):
        no = self.plan.n_owned
        Mo = M[:no]
        ext = np.zeros(self.plan.n_local)

        def matvec(v):
            ext[:no] = v
            self.plan.exchange(self.comm, ext)
            return Mo @ ext

        out = np.array(x0, float, copy=True)
        its, res = [], 0.0
        for i in range(3):
            xi, it, ri = _bicgstab(self.comm, matvec, dinv[:no], rhs[:no, i], out[:no, i].copy(), self.momentum_tol, 500,
                                   self.momentum_counts)
            out[:no, i] = xi
            its.append(it)
            res = max(res, ri)
        self.plan.exchange(self.comm, out)
        return out, its, float(res)

    def _refresh(self):
        for k in CELL_STATE:
            a = getattr(self, k)
            if isinstance(a, np.ndarray) and a.shape[:1] == (self.plan.n_local,):
                a = np.ascontiguousarray(a)
                self.plan.exchange(self.comm, a)
                setattr(self, k, a)
        for k in FACE_STATE:
            a = np.ascontiguousarray(getattr(self, k))
            self.faces_x.exchange(self.comm, a)
            setattr(self, k, a)

    def step(self, dt, t=None, theta_new=None, body_force=None):
        info = super().step(dt, t=t, theta_new=theta_new, body_force=body_force)
        self._refresh()
        return info

    # ---- checkpoints in the serial layout: restart on any number of ranks
    def _face_maps(self):
        """(faces of this rank's authority: local ids, their global ids), and the local faces
        that mirror a global one with the orientation flipped (cut faces of a neighbour)."""
        if not hasattr(self, "_fmaps"):
            gm, lm = self.global_mesh, self.mesh
            no = self.plan.n_owned
            gface = self.gface
            owner_l = lm.face_owner
            is_cut = np.zeros(lm.n_faces, bool)
            a, b = lm.patch_slices[HALO_PATCH]
            is_cut[a:b] = True
            # authority: the face's global owner cell is ours (cut faces never: their global
            # owner may be beyond the halo)
            gown = gm.face_owner[gface]
            mine = (~is_cut) & (self.part[gown] == self.comm.rank)
            flipped = is_cut & (gm.face_owner[gface] != self.plan.local_ids[np.clip(owner_l, 0, None)])
            self._fmaps = (np.flatnonzero(mine), gface[mine], is_cut, flipped)
        return self._fmaps

    def globalize(self, d: dict) -> dict:
        """Arrays of the local layout (cells, faces or boundary faces of the local mesh, by their
        first axis) in the whole mesh's layout, on every rank; 0-d arrays and scalars as they
        are (they are the same on every rank)."""
        gm = self.global_mesh
        gni = gm.n_internal
        mine_l, mine_g, _, _ = self._face_maps()
        no = self.plan.n_owned
        out = {}
        for k, v in d.items():
            if not isinstance(v, np.ndarray) or v.ndim == 0:
                out[k] = v
                continue
            if v.shape[:1] == (self.plan.n_local,):
                pieces = self.comm.allgather((self.plan.owned, v[:no]))
                full = np.zeros((gm.n_cells,) + v.shape[1:], v.dtype)
            elif v.shape[:1] == (self.mesh.n_faces,):
                pieces = self.comm.allgather((mine_g, v[mine_l]))
                full = np.zeros((gm.n_faces,) + v.shape[1:], v.dtype)
            elif v.shape[:1] == (self.mesh.n_faces - self.mesh.n_internal,):
                sel = mine_l[mine_l >= self.mesh.n_internal]
                pieces = self.comm.allgather((self.gface[sel] - gni, v[sel - self.mesh.n_internal]))
                full = np.zeros((gm.n_faces - gni,) + v.shape[1:], v.dtype)
            else:
                raise ValueError(f"state key {k!r} of shape {v.shape} has no global layout")
            for ids, vals in pieces:
                full[ids] = vals
            out[k] = full
        return out

    def localize(self, d: dict) -> dict:
        """This rank's part of whole-mesh arrays (``globalize``'s inverse; a face-normal array
        of a cut face seen from the other side changes sign only through ``set_global_state``,
        which knows which arrays are face-normal)."""
        return self._localize(d, flip=False)

    def _localize(self, d: dict, flip: bool) -> dict:
        gm, lm = self.global_mesh, self.mesh
        gni, lni = gm.n_internal, lm.n_internal
        _, _, is_cut, flipped = self._face_maps()
        gl = self.plan.local_ids
        loc = {}
        for k, v in d.items():
            if not isinstance(v, np.ndarray) or v.ndim == 0 or k.startswith("bc:"):
                loc[k] = v
                continue
            if v.shape[:1] == (gm.n_cells,):
                loc[k] = v[gl]
            elif v.shape[:1] == (gm.n_faces,):
                lv = v[self.gface].copy()
                if flip:
                    lv[flipped] = -lv[flipped]  # a face-normal quantity seen from the other side
                loc[k] = lv
            elif v.shape[:1] == (gm.n_faces - gni,):
                lb = np.zeros((lm.n_faces - lni,) + v.shape[1:], v.dtype)
                gb = self.gface[lni:]
                isg = ~is_cut[lni:]
                lb[isg] = v[gb[isg] - gni]
                loc[k] = lb
            else:
                raise ValueError(f"state key {k!r} of shape {v.shape} does not fit mesh {gm.name!r}")
        return loc

    def global_state(self, d: dict | None = None) -> dict:
        """The state of the whole mesh in ``FlowSolver.state()``'s layout (on every rank): a
        checkpoint of it restarts a serial run or a run on any number of ranks.  ``d``: a
        local state kept from before (``self.state()``), default the current one."""
        gm = self.global_mesh
        mine_l = self._face_maps()[0]
        d = self.state() if d is None else d
        out = self.globalize({k: (np.asarray(v) if k not in ("t", "nstep", "last_dt") else v)
                              for k, v in d.items() if not k.startswith("bc:")})
        for name, bc in self.bcs.items():
            key = f"bc:{name}:ub"
            if name == HALO_PATCH or key not in d:
                continue
            ub = np.asarray(d[key])
            a, b = self.mesh.patch_slices[name]
            ga, gb = gm.patch_slices[name]
            loc = np.arange(a, b)
            keep = np.isin(loc, mine_l)
            pieces = self.comm.allgather((self.gface[loc[keep]] - ga, ub[keep]))
            full = np.zeros((gb - ga,) + ub.shape[1:])
            for ids, vals in pieces:
                full[ids] = vals
            out[key] = full
        return out

    def set_global_state(self, d: dict):
        """Take this rank's part of a whole-mesh state (``global_state`` or a serial
        ``FlowSolver.state()``)."""
        lm, gm = self.mesh, self.global_mesh
        loc = self._localize({k: (np.asarray(v) if k not in ("t", "nstep", "last_dt") and not k.startswith("bc:")
                                  else v) for k, v in d.items()}, flip=True)
        for name in list(loc):
            if name.startswith("bc:"):
                pname = name.split(":")[1]
                a, b = lm.patch_slices[pname]
                ga, _ = gm.patch_slices[pname]
                loc[name] = np.asarray(d[name])[self.gface[a:b] - ga]
        self.set_state(loc)
        self._refresh()

    def gather(self, name: str) -> np.ndarray:
        """A cell field of the whole mesh, on every rank."""
        a = getattr(self, name)[:self.plan.n_owned]
        pieces = self.comm.allgather((self.plan.owned, a))
        out = np.zeros((self.global_mesh.n_cells,) + a.shape[1:])
        for ids, v in pieces:
            out[ids] = v
        return out
