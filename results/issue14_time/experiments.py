"""Issue #14, time order: face-velocity variants measured beside "relaxed2" and not kept in the
registry (docs/decisions.md "second order in time on every mesh").  Importing this module
registers them in ufvm.flow.face_velocity.FACE_VELOCITY for the process:

  rate         u^_N = u_N^n + mean(u^ - u^n).N (u^ = u* + dt/rho grad p^n, A.2): the face memory
               integrates the Rhie-Chow residual, d delta/dt = -(g_N - mean(grad p).N), and A.5
               does not read p^n; A.5's correction as relaxed2
  rd2          relaxed2 with D from a second-order cell gradient of p (least squares corrected
               for its quadratic term, two passes; periodic meshes only) and the memory relaxed
               towards the skewness correction (x_f - x_mid) . grad u . N of the same gradient
  consistent2  "consistent" (cell_velocity "faces") with relaxed2's A.5 correction on tets

  NUMBA_NUM_THREADS=1 python results/issue14_time/experiments.py --schemes rate --out results/issue14_time/runs_rate.jsonl
      (the arguments of measure.py; the schemes above become valid names)
  NUMBA_NUM_THREADS=1 python results/issue14_time/experiments.py --consistent2   # tets N = 24, time
  NUMBA_NUM_THREADS=1 python results/issue14_time/experiments.py --tau-scan      # split-box space, relaxed
  NUMBA_NUM_THREADS=1 python results/issue14_time/experiments.py --kolmogorov    # tets N = 16, 500 steps
  NUMBA_NUM_THREADS=1 python results/issue14_time/experiments.py --jitter        # randomly jittered hex, prisms
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ufvm.flow import face_velocity as FV


def rate(solver, s):
    inc = solver._interp_uN(s.uhat - solver.u, s.ub_n1 - s.ub_n)
    return np.where(solver._free_faces(), solver.uN + inc, solver._interp_uN(s.ustar, s.ub_n1))


def lsq2(g, p, passes=2):
    """Least-squares gradient of p (internal faces only) corrected for its quadratic term:
    G = M^-1 sum w d (dp - d^T H d / 2), H the symmetrised least-squares gradient of G."""
    ni = g.ni
    o, nb, d, w = g.owner[:ni], g.neigh[:ni], g.d[:ni], g.w[:ni]
    G = g.grad_int(p)
    for _ in range(passes):
        H = g.grad_int(G)
        H = 0.5 * (H + np.swapaxes(H, 1, 2))
        dp = p[nb] - p[o]
        rhs = np.zeros((g.n, 3))
        np.add.at(rhs, o, (w * (dp - 0.5 * np.einsum("fi,fij,fj->f", d, H[o], d)))[:, None] * d)
        np.add.at(rhs, nb, (w * (dp + 0.5 * np.einsum("fi,fij,fj->f", d, H[nb], d)))[:, None] * d)
        G = np.einsum("cij,cj->ci", g.full(g.Minv_int), rhs)
    return G


def rd2(solver, s):
    g = solver.geom
    ni = g.ni
    inc = solver._interp_uN(s.ustar - solver.u, s.ub_n1 - s.ub_n)
    delta = solver.uN - solver._interp_uN(solver.u, s.ub_n)
    Gu2 = np.stack([lsq2(g, solver.u[:, i]) for i in range(3)], axis=1)
    target = np.einsum("fi,fi->f", g.skew_corr(Gu2), g.normal)
    G2 = lsq2(g, solver.p)
    D = solver.gN - solver._interp_uN(G2, G2[g.owner[ni:]])
    w, wl = solver._relax_weights(s.dt, s.Gu)
    return np.where(solver._free_faces(), solver.uN + inc + s.dt / s.rf_n1 * solver.gN - w * (delta - target) - wl / s.rf_n1 * D,
                    solver._interp_uN(s.ustar, s.ub_n1))


def register():
    if "rate" in FV.FACE_VELOCITY:
        return
    FV.FACE_VELOCITY.register("rate")(FV.FaceVelocityScheme("rate", rate, "u^_N = u_N^n + mean(u^ - u^n).N", nonorth_picard=True))
    FV.FACE_VELOCITY.register("rd2")(FV.FaceVelocityScheme("rd2", rd2, "u^_N relaxed to (x_f - x_mid).G2(u).N - lambda D2", nonorth_picard=True))
    c = FV.FACE_VELOCITY.get("consistent")
    FV.FACE_VELOCITY.register("consistent2")(FV.FaceVelocityScheme(
        "consistent2", c.predict, c.equation, requires=c.requires, predictor=c.predictor, extrapolate_nonorth=True, nonorth_picard=True))


register()


def consistent2():
    import logging

    from ufvm.flow.verification import l2, run_tg, tg_mesh

    logging.disable(logging.INFO)
    m = tg_mesh(24, "tet")
    for scheme in ("consistent", "consistent2"):
        u = {k: run_tg(m, 0.02, 1.0 / k, 1.0, return_solver=True, face_interp=scheme, cell_velocity="faces")[1].u for k in (8, 16, 32, 128)}
        e = np.array([l2(u[k], u[128], m.cell_volume) for k in (8, 16, 32)])
        print(f"tets N = 24, cell_velocity faces, {scheme}: time errors {e}, orders {np.log2(e[:-1] / e[1:])}", flush=True)


def tau_scan():
    """The standing TG (space set-up) on split-box prisms N = 12, 24, 48 with "relaxed" at fixed
    times in units of h = 2 pi / N: face_tau = c h, face_lambda = c_l h (None: = face_tau)."""
    import logging
    import math

    from ufvm.flow.verification import observed_orders, run_tg, tg_mesh

    logging.disable(logging.INFO)
    for c, cl in ((0.5, None), (2.0, None), (0.5, 0.01), (20.0, 0.01)):
        e = [run_tg(tg_mesh(N, "prism"), 0.05, 0.1 / N, 0.25, face_interp="relaxed", face_tau=c * 2 * math.pi / N,
                    face_lambda=None if cl is None else cl * 2 * math.pi / N) for N in (12, 24, 48)]
        print(f"split-box prisms, relaxed, tau = {c} h, lambda = {cl if cl is not None else c} h: errors {e}, "
              f"orders {observed_orders([1 / 12, 1 / 24, 1 / 48], e)}", flush=True)


def kolmogorov():
    """Body-forced Kolmogorov flow on periodic tets N = 16 (nu = 0.05, f = nu sin y e_x, steady
    u = sin y e_x), started from u = (sin y, 0.3 sin x, 0), dt = 0.1, 500 steps: the distance to
    the steady flow every 100 steps, "rate" and "relaxed2"."""
    import logging

    from ufvm.flow import FlowSolver
    from ufvm.flow.verification import tg_mesh

    logging.disable(logging.INFO)
    m = tg_mesh(16, "tet")
    x = m.cell_centroid
    nu = 0.05
    f = np.column_stack([nu * np.sin(x[:, 1]), 0 * x[:, 0], 0 * x[:, 0]])
    ue = np.column_stack([np.sin(x[:, 1]), 0 * x[:, 0], 0 * x[:, 0]])
    for scheme in ("rate", "relaxed2"):
        s = FlowSolver(m, 1.0, nu, {}, face_interp=scheme)
        s.set_initial(lambda X: (np.column_stack([np.sin(X[:, 1]), 0.3 * np.sin(X[:, 0]), 0 * X[:, 0]]), None))
        d = []
        for i in range(500):
            s.step(0.1, body_force=f)
            if (i + 1) % 100 == 0:
                d.append(float(np.sqrt(np.mean((s.u - ue) ** 2))))
        print(f"Kolmogorov tets N = 16, {scheme}: RMS |u - steady| every 100 steps {['%.3g' % v for v in d]}", flush=True)


def jitter():
    """Boxes with their nodes jittered by 0.2 h (``tg_mesh(N, kind, jitter=0.2, seed=0)``,
    non-orthogonal: "auto" is relaxed): the space set-up on N = 8, 16, 32 and the time set-up
    on N = 16, relaxed and relaxed2."""
    import logging

    from ufvm.flow.verification import l2, observed_orders, run_tg, tg_mesh

    logging.disable(logging.INFO)
    for kind in ("hex", "prism"):
        for scheme in ("relaxed", "relaxed2"):
            e = [run_tg(tg_mesh(N, kind, jitter=0.2, seed=0), 0.05, 0.1 / N, 0.25, face_interp=scheme) for N in (8, 16, 32)]
            m = tg_mesh(16, kind, jitter=0.2, seed=0)
            u = {k: run_tg(m, 0.02, 1.0 / k, 1.0, return_solver=True, face_interp=scheme)[1].u for k in (8, 16, 32, 128)}
            et = [l2(u[k], u[128], m.cell_volume) for k in (8, 16, 32)]
            print(f"jitter 0.2 {kind} {scheme}: space {['%.3g' % x for x in e]} orders {observed_orders([1, .5, .25], e)}; "
                  f"time (N = 16) {['%.3g' % x for x in et]} orders {observed_orders([1, .5, .25], et)}", flush=True)


if __name__ == "__main__":
    if "--consistent2" in sys.argv:
        consistent2()
    elif "--tau-scan" in sys.argv:
        tau_scan()
    elif "--kolmogorov" in sys.argv:
        kolmogorov()
    elif "--jitter" in sys.argv:
        jitter()
    else:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import measure

        measure.main(sys.argv[1:])
