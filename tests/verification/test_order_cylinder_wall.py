"""Issue #14: the no-slip wall of the Rankine study's cylinder meshes (shipped tiny/small levels).

The consistent faces scheme (``cell_velocity = "faces"``) took the convective face value's
skewness correction from the cell gradient of u *with* the wall value: the unresolved wall
layer (sqrt(nu t) = 22 um against h = 0.7-1.4 mm) became a gradient u_c / (h/3) and an O(u)
error of the momentum flux through the wall cells' faces, the same with mu = 0.  The Lamb-Oseen
control with the no-slip wall was then 1.84e-3, 1.12e-3 at the study's 0.5 ms (order 0.71; wall
band r > 4.5 r_c 5.5e-4, 1.0e-3), now 1.75e-3, 4.64e-4 (1.93; exact wall 1.95); the gradient is now taken from the cells alone (``_grad_u_convective``):
results/issue14_diagnosis, docs/decisions.md "no-slip wall of the faces scheme"."""

from pathlib import Path

import numpy as np
import pytest

from ufvm import constants as C
from ufvm.analytic.flows import LambOseenVortex
from ufvm.flow import FlowSolver
from ufvm.flow.bc import BC
from ufvm.flow.verification import observed_orders

ROOT = Path(__file__).resolve().parents[2]
U_MAX = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
PAR = dict(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=C.RANKINE_RHO_L, mu_l=C.MU_WATER)


class ExactWall(BC):
    """Dirichlet wall moving with the exact tangential velocity of the flow (no wall layer)."""

    name = "exact_wall"

    def __init__(self, flow):
        self.flow = flow

    def velocity(self, t, solver, faces):
        u = self.flow.velocity(solver.mesh.face_centroid[faces], t)
        n = solver.geom.normal[faces]
        return u - np.einsum("fi,fi->f", u, n)[:, None] * n


def _mesh(level):
    from ufvm.mesh import load
    from ufvm.mesh.library import rankine as R

    p = ROOT / "meshes" / f"rankine-{level}.msh"
    if not p.exists():
        pytest.skip(f"{p} not present")
    m = load(p, periodic=R.PERIODIC)
    nz = len(np.unique(np.round(m.cell_centroid[:, 2] / R.LZ, 6)))
    return m, float(np.sqrt(np.pi * R.R ** 2 / (m.n_cells / nz)))


def _run(m, h, wall, mu=C.MU_WATER, T=2.5e-4, steps=None, flow="lamb_oseen"):
    s = FlowSolver(m, C.RANKINE_RHO_L, mu, {"wall": wall}, cell_velocity="faces")
    if flow == "rankine":
        s.set_initial("rankine", sense=-1.0)
    else:
        s.set_initial("lamb_oseen", **PAR)
    n = int(np.ceil(T / (0.5 * h / U_MAX))) if steps is None else steps
    for _ in range(n):
        s.step(T / n)
    return s


def _errors(s, fl, m, band=(4.5, 6.0)):
    V = m.cell_volume
    r = np.hypot(m.cell_centroid[:, 0], m.cell_centroid[:, 1]) / C.RANKINE_RC
    d2 = (((s.u - fl.velocity(m.cell_centroid, s.t))[:, :2]) ** 2).sum(1) * V
    k = (r > band[0]) & (r <= band[1])
    return float(np.sqrt(d2.sum() / V.sum()) / U_MAX), float(np.sqrt(d2[k].sum() / V.sum()) / U_MAX)


def test_faces_inviscid_no_slip_value_does_not_enter():
    """mu = 0: the wall's tangential value has no physical effect, so the no-slip wall and a
    wall moving with the flow give the same solution (8 steps on tiny: measured 4.4e-16; before
    the fix 2.4e-3 u_max)."""
    m, h = _mesh("tiny")
    fl = LambOseenVortex(**PAR)
    a = _run(m, h, "wall", mu=0.0, steps=8, T=8 * 0.5 * h / U_MAX)
    b = _run(m, h, ExactWall(fl), mu=0.0, steps=8, T=8 * 0.5 * h / U_MAX)
    d = float(np.abs(a.u - b.u).max() / U_MAX)
    print(f"max |u(no-slip) - u(exact wall)| / u_max = {d:.3e}")
    assert d < 1e-10


def test_faces_lamb_oseen_no_slip_cylinder_order():
    """The Rankine study's smooth control against the paper's no-slip wall (half the study's
    time, CFL 0.5): measured 1.69e-3, 4.48e-4 (order 1.93), wall band r > 4.5 r_c 4.3e-5,
    4.2e-5 (the physical, unresolved Stokes layer); before the fix 1.72e-3, 7.36e-4 (1.23), wall
    band 2.9e-4, 5.9e-4."""
    fl = LambOseenVortex(**PAR)
    rows = []
    for lv in ("tiny", "small"):
        m, h = _mesh(lv)
        rows.append((h, *_errors(_run(m, h, "wall"), fl, m)))
    o = observed_orders([r[0] for r in rows], [r[1] for r in rows])[0]
    print(f"Lamb-Oseen, no-slip wall, faces: {[r[1] for r in rows]} (order {o:.2f}); r > 4.5 r_c {[r[2] for r in rows]}")
    assert o >= 1.8
    # the wall band stays a small part of the error (before the fix 5.9e-4 of 7.4e-4 on small)
    assert rows[-1][2] < 0.25 * rows[-1][1]


def test_faces_rankine_no_slip_cylinder_orders():
    """The Rankine study itself (eq. 24, no-slip wall, half its time): away from the kink at
    r_c and from the wall layer (3 r_c < r <= 4.5 r_c) second order; over the disc the kink's
    floor (the linear fit of a kinked field, O(h^1.5) in L2: results/issue14_diagnosis/
    kink_floor.py, 4.48e-3, 1.53e-3 with no time step, orders 1.56, 1.44 to medium) bounds the
    order.  Measured: the whole disc 5.59e-3, 2.43e-3 (1.21), 3-4.5 r_c 1.09e-4, 2.71e-5 (2.02)."""
    from ufvm.analytic.flows import RankineVortex

    fl = RankineVortex(sense=-1.0)
    rows = []
    for lv in ("tiny", "small"):
        m, h = _mesh(lv)
        rows.append((h, *_errors(_run(m, h, "wall", flow="rankine"), fl, m, band=(3.0, 4.5))))
    h = [r[0] for r in rows]
    o_all, o_out = (observed_orders(h, [r[i] for r in rows])[0] for i in (1, 2))
    print(f"Rankine, no-slip wall, faces: {[r[1] for r in rows]} (order {o_all:.2f}); 3-4.5 r_c {[r[2] for r in rows]} "
          f"({o_out:.2f})")
    assert o_out >= 1.8
    assert o_all >= 1.1
