"""2D Taylor-Green vortex (periodic): spatial and temporal order of the L2 velocity error,
kinetic-energy drift of the inviscid vortex, per-cell continuity after every projection,
bitwise restart and thread independence of a solver step."""

import logging

import numba
import numpy as np
import pytest

from ufvm.flow import FlowSolver
from ufvm.flow.verification import l2, observed_orders, run_tg, run_tg_advected, tg_delaunay_mesh, tg_mesh


@pytest.mark.parametrize("kind,Ns,min_orders", [("hex", (8, 16, 32), (1.9, 1.9)), ("prism", (12, 24, 48), (1.8, 1.8))])
def test_space_order(kind, Ns, min_orders):
    """Viscous TG, dt ~ h/10 (time error negligible).  Measured: hex 1.97, 1.99 (compact face
    velocity); box prisms 2.11, 2.19 (the increment face velocity that face_interp="auto" picks
    on skewed cells; with the compact one 2.04, 1.44: docs/decisions.md "face velocity on
    skewed cells")."""
    nu, T = 0.05, 0.25
    errs = [run_tg(tg_mesh(N, kind), nu, 0.1 / N, T) for N in Ns]
    orders = observed_orders([1 / N for N in Ns], errs)
    print(f"TG space {kind}: errors {errs}, orders {orders}")
    assert np.all(orders >= np.array(min_orders))


def test_time_order_hex():
    """Errors against a dt/16 reference on the same mesh (spatial error removed)."""
    m = tg_mesh(24, "hex")
    nu, T = 0.02, 1.0
    ref = run_tg(m, nu, T / 128, T, return_solver=True)[1].u
    errs = []
    for n in (8, 16, 32):
        _, s, infos = run_tg(m, nu, T / n, T, return_solver=True)
        errs.append(l2(s.u, ref, m.cell_volume))
    orders = observed_orders([1 / 8, 1 / 16, 1 / 32], errs)
    print(f"TG time hex: errors {errs}, orders {orders}")
    assert np.all(orders >= 1.9)


def test_inviscid_energy_drift_hex():
    m = tg_mesh(24, "hex")
    T = 1.0
    s0 = FlowSolver(m, 1.0, 0.0, {})
    s0.set_initial("taylor_green")
    E0 = s0.kinetic_energy()
    drift, cfl = [], []
    for n in (8, 16, 32):
        _, s, infos = run_tg(m, 0.0, T / n, T, return_solver=True)
        drift.append(abs(s.kinetic_energy() / E0 - 1.0))
        cfl.append(infos[-1].cfl)
    orders = observed_orders([1 / 8, 1 / 16, 1 / 32], drift)
    print(f"TG inviscid drift |E(T)/E0 - 1|: {drift} at CFL {cfl}, orders {orders}")
    assert np.all(orders >= 1.8)
    assert drift[0] < 1e-3  # CFL ~0.47


def test_inviscid_energy_delaunay_prisms(tmp_path):
    """Inviscid TG on Frontal-Delaunay prisms, default solver (relaxed face velocity).  The
    convective operator conserves energy exactly (test_fv_operators), but the Rhie-Chow offset
    of the face velocity dissipates: E(T)/E0 - 1 at T = 2 is a loss that falls at second order
    in h, and its part that depends on dt (the time splitting) falls at second order in dt.
    Measured: N = 32, dt = T/16, T/32, T/64 (CFL 1.28, 0.64, 0.32) against T/256: 1.79e-4,
    3.04e-5, 1.14e-6 (orders 2.56, 4.74) on a total of -1.40e-2; N = 16, 32, 64 at CFL ~0.5:
    -5.1e-2, -1.39e-2, -3.6e-3 (orders 1.89, 1.95)."""
    def energy_change(m, n, Tend=2.0):
        s0 = FlowSolver(m, 1.0, 0.0, {})
        s0.set_initial("taylor_green")
        _, s, infos = run_tg(m, 0.0, Tend / n, Tend, return_solver=True)
        assert s.face_interp == "relaxed"
        return s.kinetic_energy() / s0.kinetic_energy() - 1.0, max(i.cfl for i in infos)

    meshes = {N: tg_delaunay_mesh(N, tmp_path) for N in (16, 32, 64)}
    # the time-splitting part at fixed mesh
    dE = {n: energy_change(meshes[32], n) for n in (16, 32, 64, 256)}
    split = [abs(dE[n][0] - dE[256][0]) for n in (16, 32, 64)]
    o_dt = observed_orders([1, 0.5, 0.25], split)
    # the total at CFL ~0.5 under refinement
    tot = [energy_change(m, int(np.ceil(2.0 / (0.5 * 2 * np.pi / N))))[0] for N, m in meshes.items()]
    o_h = observed_orders([1, 0.5, 0.25], np.abs(tot))
    print(f"inviscid TG Delaunay prisms: E/E0-1 {[dE[n] for n in (16, 32, 64, 256)]}, split part {split} "
          f"(orders {o_dt}); at CFL 0.5 over N = 16, 32, 64: {tot} (orders {o_h})")
    assert all(e < 0.0 for e in tot)  # a loss, never a spurious gain
    assert np.all(o_dt >= 1.8) and np.all(o_h >= 1.8)
    assert split[1] < 1e-2 * abs(dE[256][0])  # at CFL 0.64 the splitting is ~0.2 % of the change


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_continuity_every_cell_every_step(kind, caplog):
    m = tg_mesh(10, kind)
    s = FlowSolver(m, 1.0, 0.01, {}, poisson_tol=1e-10)
    s.set_initial("taylor_green")
    with caplog.at_level(logging.DEBUG, logger="ufvm.flow"):
        for _ in range(5):
            info = s.step(0.05)
            # the per-cell continuity defect equals dt times the Poisson residual
            res_abs = info.poisson_residual * np.linalg.norm(s.poisson.A @ s.p) + 1e-300
            assert np.abs(s.last_continuity).max() <= 2.0 * 0.05 * max(res_abs, 1e-10 * np.abs(s.last_continuity).max()) + 1e-14
            assert info.continuity_residual < 1e-9
            assert info.poisson_residual <= 1e-10
    assert any("poisson solve" in r.message for r in caplog.records)


@pytest.mark.parametrize("kind,face_interp", [("prism", "increment"), ("tet", "relaxed")])
def test_checkpoint_restart_is_bitwise(kind, face_interp):
    m = tg_mesh(8, kind)
    a = FlowSolver(m, 1.0, 0.01, {})
    assert a.face_interp == face_interp
    a.set_initial("taylor_green")
    for _ in range(3):
        a.step(0.05)
    st = a.state()
    for _ in range(2):
        a.step(0.05)
    b = FlowSolver(m, 1.0, 0.01, {})
    b.set_state(st)
    for _ in range(2):
        b.step(0.05)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.p, b.p) and np.array_equal(a.uN, b.uN)
    assert a.t == b.t
    # a checkpoint from before p^{n-1} was stored restarts with p^{n-1} = p^n
    old = {k: v for k, v in st.items() if k != "p_prev"}
    c = FlowSolver(m, 1.0, 0.01, {})
    c.set_state(old)
    assert np.array_equal(c.p_prev, st["p"])
    c.step(0.05)
    assert np.isfinite(c.u).all()


def test_step_identical_on_one_and_two_threads():
    m = tg_mesh(12, "tet")
    nt = numba.get_num_threads()
    res = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            s = FlowSolver(m, 1.0, 0.01, {})
            s.set_initial("taylor_green")
            for _ in range(3):
                s.step(0.05)
            res.append((s.u.copy(), s.p.copy(), s.uN.copy()))
    finally:
        numba.set_num_threads(nt)
    for x, y in zip(*res):
        assert np.array_equal(x, y)


def test_space_order_delaunay_prisms(tmp_path):
    """Unstructured Frontal-Delaunay prisms (meshes/taylor_green_box.py, one layer), default
    solver (relaxed face velocity on these skewed, non-orthogonal cells): measured errors
    2.71e-2, 5.90e-3, 1.14e-3 for N = 16, 32, 64 (orders 2.12, 2.35); with increment 2.47e-2,
    5.40e-3, 1.08e-3 (2.11, 2.29), N = 8 -> 16 pre-asymptotic (1.24).  With the compact face
    velocity: 0.063, 0.030 for N = 16, 32 (1.03)."""
    from ufvm.case import shipped_meshes

    if "taylor_green_box" not in shipped_meshes():
        pytest.skip("meshes/taylor_green_box.py not committed")
    errs, hs = [], []
    for N in (16, 32, 64):
        m = tg_delaunay_mesh(N, tmp_path)
        errs.append(run_tg(m, 0.05, 0.1 / N, 0.25))
        hs.append(float(np.sqrt((2 * np.pi) ** 2 / m.n_cells)))
    orders = observed_orders(hs, errs)
    print(f"TG Delaunay prisms: errors {errs}, orders {orders}")
    assert np.all(orders >= 1.8)


def test_time_order_delaunay_prisms(tmp_path):
    """Frontal-Delaunay prisms (N = 32, 1020 cells), default solver (relaxed face velocity):
    second order in time, nu = 0.02, T = 1, errors against the dt = T/128 run of the same mesh:
    measured 2.41e-4, 6.47e-5, 1.77e-5 for dt = T/8, T/16, T/32 (orders 1.90, 1.87); the
    increment form 2.73e-3, 2.01e-3, 1.35e-3 (0.44, 0.58)."""
    m = tg_delaunay_mesh(32, tmp_path)
    nu, Tend = 0.02, 1.0
    ref = run_tg(m, nu, Tend / 128, Tend, return_solver=True)[1]
    assert ref.face_interp == "relaxed"
    errs = [l2(run_tg(m, nu, Tend / n, Tend, return_solver=True)[1].u, ref.u, m.cell_volume) for n in (8, 16, 32)]
    orders = observed_orders([1 / 8, 1 / 16, 1 / 32], errs)
    print(f"TG time Delaunay prisms: errors {errs}, orders {orders}")
    assert np.all(orders >= 1.8)


@pytest.mark.parametrize("kind,expected", [("hex", "compact"), ("prism", "increment"), ("tet", "relaxed")])
def test_face_interp_auto_by_geometry(kind, expected):
    """face_interp="auto" (the default and the case key solver.face_interp): compact on the
    orthogonal unskewed hex box, increment on the orthogonal skewed split-box prisms (their
    d-N angles, 1.5e-6 deg, are round-off), relaxed on the non-orthogonal tets; unknown names
    fail."""
    s = FlowSolver(tg_mesh(6, kind), 1.0, 0.01, {})
    assert s.face_interp == expected
    assert FlowSolver(tg_mesh(6, kind), 1.0, 0.01, {}, face_interp="paper").face_interp == "paper"
    with pytest.raises(ValueError, match="face_interp"):
        FlowSolver(tg_mesh(4, kind), 1.0, 0.01, {}, face_interp="linear")


def test_relaxed_face_velocity_time_order_prisms():
    """face_interp = "relaxed" (face memory relaxing over a fixed tau to a Rhie-Chow offset
    lambda = tau) is second order in time on box prisms, where the default increment is not
    (0.49, 0.79; docs/decisions.md "relaxed face velocity").  Measured (tau = 0.1): errors
    against the dt = T/128 run 1.57e-4, 3.31e-5, 8.05e-6 (orders 2.25, 2.04)."""
    m = tg_mesh(24, "prism")
    nu, T = 0.02, 1.0
    kw = dict(face_interp="relaxed", face_tau=0.1)
    ref = run_tg(m, nu, T / 128, T, return_solver=True, **kw)[1].u
    errs = [l2(run_tg(m, nu, T / n, T, return_solver=True, **kw)[1].u, ref, m.cell_volume) for n in (8, 16, 32)]
    orders = observed_orders([1 / 8, 1 / 16, 1 / 32], errs)
    print(f"TG time prisms, relaxed: errors {errs}, orders {orders}")
    assert np.all(orders >= 1.8)
    with pytest.raises(ValueError, match="face_tau_strain"):
        FlowSolver(m, 1.0, nu, {}, face_interp="relaxed", face_tau_strain=0.0)
    with pytest.raises(ValueError, match="fixed face_tau"):
        FlowSolver(m, 1.0, nu, {}, face_interp="relaxed", face_lambda=0.1)
    with pytest.raises(ValueError, match="2 face_tau"):
        FlowSolver(m, 1.0, nu, {}, face_interp="relaxed", face_tau=0.1, face_lambda=0.3)


def test_space_order_tets_default():
    """Periodic TG on tets (tg_mesh(N, "tet")), default solver: relaxed face velocity (strain-time
    memory) on these non-orthogonal cells.  Measured: errors 2.75e-2, 7.30e-3, 1.73e-3 for N = 12,
    24, 48 (orders 1.92, 2.08); the increment form gave 5.14e-2, 2.06e-2, 1.30e-2 for N = 8, 16, 32
    (1.32, 0.66; docs/decisions.md "relaxed face velocity on non-orthogonal cells")."""
    Ns = (12, 24, 48)
    errs = []
    for N in Ns:
        m = tg_mesh(N, "tet")
        err, s, _ = run_tg(m, 0.05, 0.1 / N, 0.25, return_solver=True)
        assert s.face_interp == "relaxed"
        errs.append(err)
    orders = observed_orders([1 / N for N in Ns], errs)
    print(f"TG tets default: errors {errs}, orders {orders}")
    assert np.all(orders >= 1.8)


def _advected_tg_error(N, kind, **kw):
    s = run_tg_advected(tg_mesh(N, kind), 0.05, 1.0, h=2 * np.pi / N, return_solver=True, **kw)
    return s[0], s[1].face_interp


def test_advected_taylor_green_tets_relaxed_beats_frozen_memory():
    """A moving vortex on tets: the increment form's face memory, frozen at the initial
    projection, stops converging (measured N = 16, 32, 64: 5.29e-2, 3.58e-2, 2.42e-2, orders
    0.56, 0.56); the default relaxed form converges (docs/experiments/advected_tg.py).  Here
    N = 12, 24: relaxed 5.70e-2, 1.99e-2 (order 1.52), increment 6.63e-2, 4.15e-2."""
    e_rel = [_advected_tg_error(N, "tet") for N in (12, 24)]
    e_inc = [_advected_tg_error(N, "tet", face_interp="increment")[0] for N in (12, 24)]
    assert all(fi == "relaxed" for _, fi in e_rel)
    e_rel = [e for e, _ in e_rel]
    print(f"advected TG tets: relaxed {e_rel}, increment {e_inc}")
    assert observed_orders([1 / 12, 1 / 24], e_rel)[0] >= 1.2
    assert e_rel[1] <= 0.6 * e_inc[1]
