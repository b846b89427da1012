"""Experiment (not part of the solver): the cell<->face transfer pair on prism meshes.

Reproduces the measurements of docs/decisions.md "Flow solver: the cell-face transfer pair
on prisms (experiment)".  It swaps two operators of a FlowSolver from outside:

- "paper" (the solver's default): A.6 area-weighted least-squares reconstruction R of the cell
  gradient from face-normal gradients, and the arithmetic-mean face interpolation I(u) = mean(u).N;
- "adjoint": the pair R_a(g)_c = 1/V_c sum_f A_f g_f (x_f - x_c) sigma_cf (Gauss identity
  sum_f A_f (x_f - x_c) N_f^T = V I: exact for linear p) and its adjoint under the face weights
  A_f dn_f, I_a(u)_f = [(x_f - x_o).u_o - (x_f - x_n).u_n] / dn_f  (minus the tangential part
  (d/dn - N).mean(u) on non-orthogonal faces, so that I_a is exact for constant u).
  R_a = V^-1 I_a^T (A dn), the relation under which the collocated projection only removes
  kinetic energy when |R_a| <= sqrt(2) (Trias et al., J. Comput. Phys. 258 (2014)).

    python docs/experiments/prism_transfer.py energy  prism 24 paper|adjoint   # inviscid TG, CFL 0.5, T = 8
    python docs/experiments/prism_transfer.py order   prism paper|adjoint      # viscous TG, N = 12, 24, 48
    python docs/experiments/prism_transfer.py channel prism paper|adjoint N NX mu
"""
from __future__ import annotations

import sys

import numpy as np

from ufvm.flow import FlowSolver
from ufvm.flow.initial import taylor_green
from ufvm.flow.verification import l2, observed_orders, tg_mesh
from ufvm.mesh.generate import box


def install_adjoint(s: FlowSolver) -> FlowSolver:
    g, m = s.geom, s.mesh
    ni, n, own, nb = g.ni, g.n, g.owner, g.neigh
    xc, xf = m.cell_centroid, m.face_centroid
    a_o = xf - xc[own]
    a_n = np.zeros_like(xf)
    a_n[:ni] = xf[:ni] - xc[nb[:ni]] - m.face_shift[:ni]
    tdn = np.zeros_like(xf)
    tdn[:ni] = (a_o[:ni] - a_n[:ni]) / g.dn[:ni, None] - g.normal[:ni]

    def r1(gn):
        w = g.area * gn
        out = np.empty((n, 3))
        for i in range(3):
            out[:, i] = (np.bincount(own, weights=w * a_o[:, i], minlength=n)
                         - np.bincount(nb[:ni], weights=w[:ni] * a_n[:ni, i], minlength=n))
        return out / g.volume[:, None]

    def recon(gn):
        gn = np.asarray(gn)
        return np.stack([r1(gn[:, k]) for k in range(gn.shape[1])], axis=1) if gn.ndim == 2 else r1(gn)

    base = s._interp_uN

    def interp(u, ub, Gu=None):
        uN = base(u, ub, None)
        uN[:ni] = (np.einsum("fi,fi->f", a_o[:ni], u[own[:ni]]) - np.einsum("fi,fi->f", a_n[:ni], u[nb[:ni]])) / g.dn[:ni]
        uN[:ni] -= np.einsum("fi,fi->f", tdn[:ni], 0.5 * (u[own[:ni]] + u[nb[:ni]]))
        return uN

    g.reconstruct = recon
    s._interp_uN = interp
    return s


def energy(kind, N, pair, cfl=0.5, T=8.0):
    m = tg_mesh(N, kind)
    s = FlowSolver(m, 1.0, 0.0, {})
    if pair == "adjoint":
        install_adjoint(s)
    s.set_initial("taylor_green", U=1.0, nu=0.0)
    E0 = s.kinetic_energy()
    dt = cfl * 2 * np.pi / N
    nst = int(round(T / dt))
    out = []
    for k in range(1, nst + 1):
        s.step(dt)
        if k % max(1, nst // 8) == 0:
            out.append(f"t={s.t:.2f}: {s.kinetic_energy() / E0 - 1:+.2e}")
    print(f"inviscid TG {kind} N={N} CFL={cfl} {pair}: E/E0 - 1  " + ", ".join(out))


def order(kind, pair, Ns=(12, 24, 48), nu=0.05, T=0.25):
    errs = []
    for N in Ns:
        m = tg_mesh(N, kind)
        s = FlowSolver(m, 1.0, nu, {})
        if pair == "adjoint":
            install_adjoint(s)
        s.set_initial("taylor_green", U=1.0, nu=nu)
        dt = 0.1 / N
        for _ in range(int(round(T / dt))):
            s.step(dt)
        ue, _ = taylor_green(U=1.0, nu=nu, t=s.t)(m.cell_centroid)
        errs.append(l2(s.u, ue, m.cell_volume))
    print(f"viscous TG {kind} {pair}: N {list(Ns)} errors {['%.3e' % e for e in errs]} "
          f"orders {observed_orders([1 / N for N in Ns], errs)}")


def channel(kind, pair, N, NX, mu, nsteps=200, dt=0.02):
    """Body-force Poiseuille between walls y = 0, 1 (u_max = 1), NX x N columns."""
    G = 8.0 * mu
    m = box(NX, N, 1, (0, 0, 0), (1.0, 1.0, 1.0 / N), periodic="xz", kind=kind)
    s = FlowSolver(m, 1.0, mu, {"ymin": "wall", "ymax": "wall"})
    if pair == "adjoint":
        install_adjoint(s)
    s.set_initial("poiseuille", G=G, mu=mu, y0=0.0, y1=1.0)
    tr = []
    with np.errstate(all="ignore"):
        for k in range(nsteps):
            s.step(dt, body_force=(G, 0.0, 0.0))
            if (k + 1) % 50 == 0:
                tr.append(f"{np.abs(s.u[:, 1:]).max():.1e}/{np.abs(s.u[:, 0]).max():.2f}")
    print(f"channel {kind} {NX}x{N} mu={mu} {pair}: max|u_y,z| / max u_x every 50 steps: {tr}")


if __name__ == "__main__":
    what, kind, *rest = sys.argv[1:]
    if what == "energy":
        energy(kind, int(rest[0]), rest[1])
    elif what == "order":
        order(kind, rest[0])
    elif what == "channel":
        channel(kind, rest[0], int(rest[1]), int(rest[2]), float(rest[3]))
    else:
        raise SystemExit(__doc__)
