"""Lamb-Oseen vortex decaying in a square box with slip walls, against the exact viscous
solution (r_c(t)^2 = r_c^2 + 4 eta_1 nu t, eq. 16 shape): velocity in the core and the decay
of the peak vorticity.  The slip walls (box half-width 6 r_c) perturb the core by about 1 %."""

import numpy as np

from ufvm.analytic.flows import LambOseenVortex
from ufvm.flow import FlowSolver
from ufvm.mesh.generate import box

WALLS = {p: "slip" for p in ("xmin", "xmax", "ymin", "ymax")}


def _run(N, nu=0.02, T=2.0, dt=0.1):
    Lh = 6.0
    m = box(N, N, 1, (-Lh, -Lh, 0), (Lh, Lh, 2 * Lh / N), periodic="z", kind="hex")
    fl = LambOseenVortex(gamma0=1.0, rc=1.0, rho_l=1.0, mu_l=nu)
    s = FlowSolver(m, 1.0, nu, WALLS)
    s.set_initial("lamb_oseen", gamma0=1.0, rc=1.0, rho_l=1.0, mu_l=nu)
    w0 = np.abs(s.interp_fields()["curl_u"][:, 2]).max()
    for _ in range(int(round(T / dt))):
        s.step(dt)
    x = m.cell_centroid
    ue = fl.velocity(x, s.t)
    rc_t = np.sqrt(1.0 + 4 * fl.eta1 * nu * s.t / 1.0)
    core = np.hypot(x[:, 0], x[:, 1]) < 2 * rc_t
    err = np.sqrt(np.sum(((s.u - ue)[core] ** 2).sum(1))) / np.sqrt(np.sum((ue[core] ** 2).sum(1)))
    w1 = np.abs(s.interp_fields()["curl_u"][:, 2]).max()
    return err, w1 / w0, 1.0 / rc_t**2


def test_lamb_oseen_decay():
    e24, r24, exact = _run(24)
    e48, r48, _ = _run(48)
    print(f"Lamb-Oseen core velocity error: N=24 {e24:.3e}, N=48 {e48:.3e}; "
          f"peak vorticity ratio {r24:.4f} / {r48:.4f}, exact {exact:.4f}")
    assert e48 < 0.03 and e48 < e24
    assert abs(r48 - exact) < 0.03 * exact
