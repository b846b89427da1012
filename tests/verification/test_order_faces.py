"""Issue #14: orders of the consistent face-velocity scheme (``cell_velocity = "faces"``: the
cell velocity fitted to the face velocities, face_interp "consistent", pressure_gradient
"fit", convection_face "centroid"; docs/decisions.md "consistent face-velocity scheme") on the
irregular meshes where the A.8 default is first order in time or in the moving / inviscid
vortex.  Coarse levels; each assertion is an observed order that fails if it drops."""

import numba
import numpy as np
import pytest

from ufvm.flow import FlowSolver
from ufvm.flow.verification import (l2, observed_orders, run_tg, run_tg_advected, tg_delaunay_mesh, tg_graded_delaunay_mesh,
                                    tg_mesh)

FACES = {"cell_velocity": "faces"}


def _time_errors(m, ns=(8, 16, 32), nref=128, **kw):
    """TG (nu = 0.02, T = 1) at dt = T/n against the dt = T/nref run of the same scheme."""
    ref = run_tg(m, 0.02, 1.0 / nref, 1.0, return_solver=True, **kw)[1].u
    return [l2(run_tg(m, 0.02, 1.0 / n, 1.0, return_solver=True, **kw)[1].u, ref, m.cell_volume) for n in ns]


def test_faces_scheme_auto_choices():
    m = tg_mesh(6, "prism")
    s = FlowSolver(m, 1.0, 0.01, {}, **FACES)
    assert (s.face_interp, s.pressure_gradient, s.convection_face, s.face_fit) == ("consistent", "fit", "centroid", "linear")
    d = FlowSolver(m, 1.0, 0.01, {})
    assert (d.cell_velocity, d.convection_face) == ("a8", "mean")  # the default keeps the skew-symmetric A.8 scheme
    with pytest.raises(ValueError, match="consistent"):
        FlowSolver(m, 1.0, 0.01, {}, face_interp="consistent")
    with pytest.raises(ValueError, match="convection_face"):
        FlowSolver(m, 1.0, 0.01, {}, convection_face="upwind")


def test_faces_time_order_split_box_prisms():
    """Measured: 3.54e-4, 1.00e-4, 2.58e-5 (orders 1.82, 1.96); the increment form of the same
    cell velocity (the option before this scheme) 5.8e-3, 2.6e-3, 1.0e-3 (1.15, 1.33); the A.8
    default 1.55e-2, 1.10e-2, 6.36e-3 (0.49, 0.79)."""
    m = tg_mesh(24, "prism")
    e = _time_errors(m, **FACES)
    o = observed_orders([1, 0.5, 0.25], e)
    print(f"faces time order, split-box prisms N = 24: {e} ({o})")
    assert np.all(o >= 1.8)
    assert e[-1] < 5e-5


def test_faces_time_order_delaunay_prisms(tmp_path):
    """Measured: 2.59e-4, 6.57e-5, 1.58e-5 (orders 1.98, 2.05); increment form 1.26e-3, 7.42e-4,
    3.85e-4 (0.76, 0.95); the A.8 default (relaxed) 2.41e-4, 6.47e-5, 1.77e-5 (1.90, 1.87)."""
    m = tg_delaunay_mesh(32, tmp_path)
    e = _time_errors(m, **FACES)
    o = observed_orders([1, 0.5, 0.25], e)
    print(f"faces time order, Delaunay prisms N = 32: {e} ({o})")
    assert np.all(o >= 1.9)


def test_faces_time_order_graded_delaunay_prisms(tmp_path):
    """Delaunay prisms graded by x + 0.25 sin x (cell size ratio 1.67), N = 32: measured 2.68e-4,
    6.80e-5, 1.64e-5 (orders 1.98, 2.05); with the lagged non-orthogonal correction of A.5 and
    the correction of the viscous flux at u* (the scheme before): 1.47, 1.38; the A.8 default
    1.58, 1.45."""
    m = tg_graded_delaunay_mesh(32, tmp_path)
    v = m.cell_volume
    assert v.max() / v.min() > 1.5 ** 2  # the size ratio >= 1.5 (areas: its square)
    e = _time_errors(m, **FACES)
    o = observed_orders([1, 0.5, 0.25], e)
    print(f"faces time order, graded Delaunay prisms N = 32: {e} ({o})")
    assert np.all(o >= 1.9)


def test_faces_moving_vortex_split_box_prisms():
    """The TG vortex carried by U0 = (1, 0.5) to T = 3: measured 0.176, 4.75e-2 (1.89; N = 48:
    1.27e-2, 1.90); the A.8 default (increment) 6.02e-2, 4.15e-2, 3.30e-2 (0.54, 0.33)."""
    Ns = (12, 24)
    e = [run_tg_advected(tg_mesh(N, "prism"), 0.05, 3.0, h=2 * np.pi / N, **FACES) for N in Ns]
    o = observed_orders([1 / N for N in Ns], e)
    print(f"faces moving vortex, split-box prisms: {e} ({o})")
    assert np.all(o >= 1.8)


def test_faces_inviscid_split_box_prisms():
    """Inviscid TG to T = 2 at CFL 0.5: measured 3.69e-2, 9.53e-3 (1.95; N = 48: 2.40e-3, 1.99);
    the A.8 default 0.193, 8.1e-2, 3.65e-2 (1.25, 1.15)."""
    Ns = (12, 24)
    e = []
    for N in Ns:
        n = int(np.ceil(2.0 / (0.5 * 2 * np.pi / N)))
        e.append(run_tg(tg_mesh(N, "prism"), 0.0, 2.0 / n, 2.0, **FACES))
    o = observed_orders([1 / N for N in Ns], e)
    print(f"faces inviscid, split-box prisms: {e} ({o})")
    assert np.all(o >= 1.9)


def test_faces_step_identical_on_one_and_two_threads_and_restart():
    m = tg_mesh(8, "prism")
    nt = numba.get_num_threads()
    res = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            s = FlowSolver(m, 1.0, 0.01, {}, **FACES)
            s.set_initial("taylor_green")
            for _ in range(3):
                s.step(0.05)
            st = s.state()
            for _ in range(2):
                s.step(0.05)
            b = FlowSolver(m, 1.0, 0.01, {}, **FACES)
            b.set_state(st)
            for _ in range(2):
                b.step(0.05)
            assert np.array_equal(s.u, b.u) and np.array_equal(s.uN, b.uN) and np.array_equal(s.p, b.p)
            res.append((s.u.copy(), s.uN.copy(), s.p.copy()))
    finally:
        numba.set_num_threads(nt)
    for a, b in zip(*res):
        assert np.array_equal(a, b)


def test_faces_plane_poiseuille_prisms_walls():
    """Walls: body-force channel on box prisms (non-orthogonal at the wall faces), mu = 1, dt =
    0.02 (viscous number up to ~10: the limited consistent pass), 200 steps.  Measured 1.47e-2,
    2.96e-3, 6.78e-4 (orders 2.31, 2.13), wall-normal velocity 7.9e-3, 1.8e-3, 4.3e-4 (the A.8
    default: 1.63e-2, 4.07e-3, 1.02e-3; 1.1e-3, 1.7e-4, 3.4e-5); unlimited, the pass blows up."""
    from ufvm.mesh.generate import box

    mu, G, H = 1.0, 8.0, 1.0
    errs, uy = [], []
    Ns = (6, 12, 24)
    for N in Ns:
        m = box(N, N, 1, (0, 0, 0), (1.0, H, 1.0 / N), periodic="xz", kind="prism")
        s = FlowSolver(m, 1.0, mu, {"ymin": "wall", "ymax": "wall"}, **FACES)
        s.set_initial("poiseuille", G=G, mu=mu, y0=0.0, y1=H)
        for _ in range(200):
            s.step(0.02, body_force=(G, 0.0, 0.0))
        y = m.cell_centroid[:, 1]
        ue = G / (2 * mu) * y * (H - y)
        errs.append(float(np.sqrt(np.sum((s.u[:, 0] - ue) ** 2 * m.cell_volume) / m.volume)))
        uy.append(float(np.abs(s.u[:, 1:]).max()))
    o = observed_orders([1 / N for N in Ns], errs)
    print(f"faces plane Poiseuille, box prisms: {errs} ({o}), max |u_y,z| {uy}")
    assert np.all(o >= 1.9)
    assert np.all(np.diff(uy) < 0) and uy[-1] < 1e-3


def test_faces_graded_tets_bounded():
    """Tets graded by x + 0.25 sin x (max d-N angle 46.7 deg): the faces scheme's standing TG
    error falls (measured 2.90e-2, 1.00e-2; N = 48 5.22e-3: first order, not the issue's 1.9),
    where the A.8 default blows up on this mesh (3.03e-2, 0.701; N = 48 NaN)."""
    from ufvm.flow.verification import tg_graded_tet_mesh

    e = [run_tg(tg_graded_tet_mesh(N), 0.05, 0.1 / N, 0.25, **FACES) for N in (12, 24)]
    print(f"faces graded tets: {e}")
    assert e[1] < 0.5 * e[0] and e[1] < 1.2e-2
