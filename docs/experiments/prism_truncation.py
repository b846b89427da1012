"""Experiment: truncation errors of the discrete operators on the periodic box prisms of the
Taylor-Green tests (tg_mesh(N, "prism")), evaluated on the exact TG fields, and the steady
residual du/dt of the full solver for the inviscid (steady) TG vortex.

    python docs/experiments/prism_truncation.py

Prints, for hex and prism meshes, N = 12, 24, 48, 96:
  conv   |C(u) - (u.grad)u|, C the skew-symmetric mean-face-value operator (the solver's), and
         C with the face value corrected to the face centroid (r_f . mean LSQ grad u);
  a6     |R(g_N) - grad p|, R = A.6 of two-point face gradients, and R with the second-order
         term removed by fixed-point passes G = R(g_N) - C2(G) (C2: Ninv sum A N (N . H r_cf),
         H the LSQ gradient of G, r_cf = x_mid - x_c);
  interp |mean(u).N - u(x_f).N| on internal faces;
  resid  |u^{n+1} - u^n|/dt of the default solver after 3 steps from the exact steady field.
Results and conclusions: docs/decisions.md "prism accuracy: where the first order comes from".
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from ufvm.flow import FlowSolver  # noqa: E402
from ufvm.flow.verification import tg_mesh  # noqa: E402
from ufvm.fv.fvc import Geometry  # noqa: E402


def tg(x):
    u = np.zeros((len(x), 3))
    u[:, 0] = np.sin(x[:, 0]) * np.cos(x[:, 1])
    u[:, 1] = -np.cos(x[:, 0]) * np.sin(x[:, 1])
    return u


def p_tg(x):
    return -0.25 * (np.cos(2 * x[:, 0]) + np.cos(2 * x[:, 1]))


def grad_p_tg(x):  # grad of p_tg; also (u.grad)u of the TG field
    return np.column_stack([0.5 * np.sin(2 * x[:, 0]), 0.5 * np.sin(2 * x[:, 1]), 0 * x[:, 0]])


def a6_second_order_term(g, m, G):
    cell = np.repeat(np.arange(g.n), np.diff(g.cfp))
    f = g.cfi
    r_own = 0.5 * g.d.copy()
    r_own[g.ni:] = (m.face_centroid - m.cell_centroid[g.owner])[g.ni:]
    r = np.where((g.cfs > 0)[:, None], r_own[f], r_own[f] - g.d[f])
    H = g.grad(G, G[g.owner[g.ni:]])
    q = np.einsum("ki,kij,kj->k", g.normal[f], H[cell], r)
    rhs = np.stack([np.bincount(cell, weights=g.area[f] * g.normal[f, i] * q, minlength=g.n) for i in range(3)], axis=1)
    return np.einsum("cij,cj->ci", g.full(g.Ninv), rhs)


def rms(e, vol=None):
    e2 = (np.atleast_2d(e.T).T ** 2).reshape(len(e), -1).sum(1)
    return float(np.sqrt(np.mean(e2) if vol is None else np.sum(e2 * vol) / vol.sum()))


def main():
    for kind in ("hex", "prism"):
        prev = None
        for N in (12, 24, 48, 96):
            m = tg_mesh(N, kind)
            g = Geometry(m)
            xc, xf, V = m.cell_centroid, m.face_centroid, m.cell_volume
            ub = np.zeros((g.F - g.ni, 3))
            F = np.einsum("fi,fi->f", tg(xf), g.normal) * g.area
            u = tg(xc)
            C0 = g.div(F[:, None] * g.face_mean(u, ub)) / V[:, None]
            C1 = g.div(F[:, None] * (g.face_mean(u, ub) + g.skew_corr(g.grad(u, ub)))) / V[:, None]
            pc = p_tg(xc)
            gN = np.zeros(g.F)
            gN[:g.ni] = (pc[g.neigh[:g.ni]] - pc[g.owner[:g.ni]]) / g.dn[:g.ni]
            G0 = g.reconstruct(gN)
            G = G0
            for _ in range(2):
                G = G0 - a6_second_order_term(g, m, G)
            uN = g.face_normal(u, ub)[:g.ni] - np.einsum("fi,fi->f", tg(xf), g.normal)[:g.ni]
            s = FlowSolver(m, 1.0, 0.0, {})
            s.set_initial("taylor_green")
            dt = 0.02 * 2 * np.pi / N
            for _ in range(3):
                s.step(dt)
            u1 = s.u.copy()
            s.step(dt)
            res = [rms(C0[:, :2] - grad_p_tg(xc)[:, :2], V), rms(C1[:, :2] - grad_p_tg(xc)[:, :2], V),
                   rms((G0 - grad_p_tg(xc))[:, :2]), rms((G - grad_p_tg(xc))[:, :2]), rms(uN), rms(s.u - u1, V) / dt]
            o = "" if prev is None else "  orders " + " ".join(f"{np.log(a / b) / np.log(2):5.2f}" for a, b in zip(prev, res))
            print(f"{kind:5s} N={N:3d} conv {res[0]:.2e} corrected {res[1]:.2e} | a6 {res[2]:.2e} corrected {res[3]:.2e} | "
                  f"interp {res[4]:.2e} | resid {res[5]:.2e}{o}", flush=True)
            prev = res


if __name__ == "__main__":
    main()
