"""Issue #14: the order of the flow solver on irregular cells.

The cell velocity fitted to the face velocities (``Geometry.face_recon``) is exact for linear
(linear fit) and quadratic (quadratic fit) fields on every cell type and third-order accurate on
the Taylor-Green field; on the shipped cylinder meshes the default solver's face velocities
converge at second order where its A.8 cell velocity is first order, and
``cell_velocity = "faces"`` (the linear fit) makes the cell velocity second order (docs/decisions.md "cell
velocity from the face velocities").  Coarse levels: about 40 s together."""

import pathlib
import sys

import numba
import numpy as np
import pytest

from ufvm import constants as C
from ufvm.analytic.flows import LambOseenVortex
from ufvm.flow import FlowSolver
from ufvm.flow.initial import taylor_green
from ufvm.flow.verification import l2, observed_orders, tg_mesh
from ufvm.fv.fvc import Geometry
from ufvm.mesh.generate import box

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _normal_comp(m, g, field):
    return np.einsum("fi,fi->f", field(m.face_centroid), g.normal)


@pytest.mark.parametrize("kind,jitter,periodic", [("hex", 0.2, ""), ("prism", 0.2, ""), ("tet", 0.15, ""),
                                                  ("prism", 0.0, "z"), ("tet", 0.0, "z")])
def test_face_recon_exact_for_polynomials(kind, jitter, periodic):
    m = box(12, 10, 8, (0, 0, 0), (1.0, 1.2, 0.8), periodic=periodic, kind=kind, jitter=jitter, seed=2)
    g = Geometry(m)
    B = np.array([[0.4, -1.1, 0.3], [0.7, 0.2, -0.5], [0.1, 0.6, -0.6]])
    if "z" in periodic:
        B[:, 2] = 0.0  # periodic in z: no z-dependence

    def lin(x):
        return np.array([1.0, -2.0, 0.5]) + x @ B.T

    def quad(x):
        q = lin(x)
        q[:, 0] += 0.8 * x[:, 0] * x[:, 1] - 0.3 * x[:, 1] ** 2
        q[:, 1] += 0.5 * x[:, 0] ** 2 + 0.2 * x[:, 0] * x[:, 1]
        if "z" not in periodic:
            q[:, 2] += 0.7 * x[:, 2] * x[:, 0] - 0.4 * x[:, 2] ** 2
        return q

    assert np.abs(g.face_recon(_normal_comp(m, g, lin), quadratic=False) - lin(m.cell_centroid)).max() < 1e-10
    # the quadratic fit: round-off amplified on the worst-conditioned corner cells
    assert np.abs(g.face_recon(_normal_comp(m, g, lin)) - lin(m.cell_centroid)).max() < 1e-8
    err = np.abs(g.face_recon(_normal_comp(m, g, quad)) - quad(m.cell_centroid)).max(1)
    # exact for quadratic fields wherever two rings determine the fit: on every cell at least
    # 2.5 cells away from a wall (nearer, it falls back to the linear fit)
    x = m.cell_centroid
    lo, hi = np.array([0, 0, 0.0]), np.array([1.0, 1.2, 0.8])
    hcell = (hi - lo) / np.array([12, 10, 8])
    far = np.all((x - lo > 2.5 * hcell) & (hi - x > 2.5 * hcell) | (np.array(["xyz"[i] in periodic for i in range(3)])), axis=1)
    assert far.sum() > 0
    assert err[far].max() < 1e-8
    # A.6 is not exact for linear fields on irregular cells: the fit is what makes the difference
    if jitter > 0:
        assert np.abs(g.reconstruct(_normal_comp(m, g, lin)) - lin(m.cell_centroid)).max() > 1e-3


@pytest.mark.parametrize("kind,Ns", [("prism", (12, 24)), ("tet", (12, 24))])
def test_face_recon_third_order_on_taylor_green(kind, Ns):
    e, e6 = [], []
    for N in Ns:
        m = tg_mesh(N, kind)
        g = Geometry(m)
        f = taylor_green()
        uN = _normal_comp(m, g, lambda x: f(x)[0])
        uc = f(m.cell_centroid)[0]
        e.append(l2(g.face_recon(uN), uc, m.cell_volume))
        e6.append(l2(g.reconstruct(uN), uc, m.cell_volume))
    o = observed_orders([1 / N for N in Ns], e)[0]
    o6 = observed_orders([1 / N for N in Ns], e6)[0]
    print(f"{kind}: fit errors {e} (order {o:.2f}); A.6 {e6} (order {o6:.2f})")
    assert o > 2.7 and o6 < 1.2
    assert e[-1] < 0.05 * e6[-1]


def test_face_recon_identical_on_one_and_two_threads():
    m = box(7, 6, 5, (0, 0, 0), (1, 1, 1), periodic="z", kind="tet", jitter=0.2)
    g = Geometry(m)
    uN = np.random.default_rng(3).standard_normal(g.F)
    nt = numba.get_num_threads()
    out = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            g2 = Geometry(m)
            out.append((g2.face_recon(uN), g2.face_recon(uN, quadratic=False)))
    finally:
        numba.set_num_threads(nt)
    for a, b in zip(*out):
        assert np.array_equal(a, b)


def test_cell_velocity_faces_restart_is_bitwise():
    m = tg_mesh(8, "prism")
    a = FlowSolver(m, 1.0, 0.01, {}, cell_velocity="faces")
    assert (a.cell_velocity, a.face_interp, a.pressure_gradient, a.convection_face) == ("faces", "consistent", "fit", "centroid")
    assert FlowSolver(m, 1.0, 0.01, {}).cell_velocity == "a8"
    a.set_initial("taylor_green")
    for _ in range(3):
        a.step(0.05)
    st = a.state()
    for _ in range(2):
        a.step(0.05)
    b = FlowSolver(m, 1.0, 0.01, {}, cell_velocity="faces")
    b.set_state(st)
    for _ in range(2):
        b.step(0.05)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.uN, b.uN) and np.array_equal(a.p, b.p)
    with pytest.raises(ValueError, match="cell_velocity"):
        FlowSolver(m, 1.0, 0.01, {}, cell_velocity="a6")


def _cylinder_lamb_oseen(level, cell_velocity):
    from ufvm.mesh.library import rankine as R

    from ufvm.mesh import load

    m = load(ROOT / "meshes" / f"rankine-{level}.msh", periodic=R.PERIODIC)
    nz = len(np.unique(np.round(m.cell_centroid[:, 2] / R.LZ, 6)))
    h = float(np.sqrt(np.pi * R.R ** 2 / (m.n_cells / nz)))
    u_max = C.RANKINE_GAMMA / (2 * np.pi * C.RANKINE_RC)
    par = dict(gamma0=C.RANKINE_GAMMA, rc=C.RANKINE_RC, sense=-1.0, rho_l=C.RANKINE_RHO_L, mu_l=C.MU_WATER)
    fl = LambOseenVortex(**par)
    # slip wall: the exact decay has no wall layer (the Lamb-Oseen control of cases/rankine/study.toml)
    s = FlowSolver(m, C.RANKINE_RHO_L, C.MU_WATER, {"wall": "slip"}, cell_velocity=cell_velocity)
    s.set_initial("lamb_oseen", **par)
    T = 2.5e-4  # half the study's time: 12 / 23 steps at CFL 0.5
    n = int(np.ceil(T / (0.5 * h / u_max)))
    for _ in range(n):
        s.step(T / n)
    g = s.geom
    V = g.volume
    ue = fl.velocity(m.cell_centroid, s.t)
    uNe = np.einsum("fi,fi->f", fl.velocity(m.face_centroid, s.t), g.normal)

    def cells(u):
        return float(np.sqrt(np.sum(((u - ue)[:, :2] ** 2).sum(1) * V) / V.sum()) / u_max)

    face = float(np.sqrt(np.sum((s.uN - uNe)[: g.ni] ** 2 * g.area[: g.ni]) / g.area[: g.ni].sum()) / u_max)
    return h, cells(s.u), face, cells(g.face_recon(s.uN))


def test_lamb_oseen_cylinder_orders():
    """Smooth control of the Rankine study on the shipped tiny/small cylinder meshes (half its
    time): the default's A.8 cell velocity is first order (measured 0.99), its face velocities
    and the fit to them second order (1.88, 1.96); cell_velocity = "faces" (the consistent scheme)
    1.69e-3, 4.46e-4: second order (1.94; the increment form it replaced 1.98)."""
    a8 = [_cylinder_lamb_oseen(lv, "a8") for lv in ("tiny", "small")]
    fc = [_cylinder_lamb_oseen(lv, "faces") for lv in ("tiny", "small")]
    h = [r[0] for r in a8]
    o_cell_a8, o_face_a8, o_fit_a8 = (observed_orders(h, [r[i] for r in a8])[0] for i in (1, 2, 3))
    o_cell_fc = observed_orders(h, [r[1] for r in fc])[0]
    print(f"a8: cells {[r[1] for r in a8]} ({o_cell_a8:.2f}), faces {[r[2] for r in a8]} ({o_face_a8:.2f}), "
          f"fit {[r[3] for r in a8]} ({o_fit_a8:.2f}); faces: cells {[r[1] for r in fc]} ({o_cell_fc:.2f})")
    # the first-order term lives in the A.8 cell velocity only: the face velocities and the
    # cell velocity fitted to them are second order
    assert o_face_a8 > 1.8 and o_fit_a8 > 1.9
    assert o_cell_fc > 1.9
    assert fc[-1][1] < 0.1 * a8[-1][1]
