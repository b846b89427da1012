"""Issue #14, the first-order-in-time terms of the face-velocity schemes (docs/decisions.md
"second order in time on every mesh"): the time order of face_interp "relaxed2" on a coarse
split-box prism box and a coarse tet box, Taylor-Green nu = 0.02 to T = 1 (the set-up of
cases/taylor_green/study_time.toml on N = 12), errors at dt = T/8, T/16, T/32 against the
dt = T/128 run of the same scheme on the same mesh.

Measured (N = 12): relaxed2 prisms 5.62e-4, 1.49e-4, 3.63e-5 (orders 1.92, 2.04), tets 9.54e-4,
2.38e-4, 5.73e-5 (2.00, 2.05); the schemes "auto" picks there, increment on the split-box prisms
(0.71, 0.96: its face memory u_N - mean(u).N drifts by dt (I - I R)(g^0 - g^n)) and relaxed on
tets (1.16, 1.24: the A.5 non-orthogonal correction from the lagged grad p^n), fail the same
bound.
"""

import logging

import numpy as np
import pytest

from ufvm.flow.verification import l2, run_tg, tg_mesh

NU, T = 0.02, 1.0
STEPS = (8, 16, 32)
REF = 128
MIN_ORDER = 1.8


@pytest.fixture(autouse=True)
def _quiet():
    logging.disable(logging.INFO)
    yield
    logging.disable(logging.NOTSET)


def time_orders(kind, face_interp, N=12):
    """Errors of the final velocity at dt = T/k (k in STEPS) against the dt = T/REF run, and
    the observed orders in dt."""
    m = tg_mesh(N, kind)
    u = {}
    for k in (*STEPS, REF):
        _, s, _ = run_tg(m, NU, T / k, T, return_solver=True, face_interp=face_interp)
        assert s.face_interp == face_interp
        u[k] = s.u
    e = np.array([l2(u[k], u[REF], m.cell_volume) for k in STEPS])
    return e, np.log2(e[:-1] / e[1:])


@pytest.mark.parametrize("kind,old", [("prism", "increment"), ("tet", "relaxed")])
def test_relaxed2_second_order_in_time(kind, old):
    e, orders = time_orders(kind, "relaxed2")
    print(f"{kind} relaxed2: errors {e}, orders {orders}")
    assert np.all(orders >= MIN_ORDER), (kind, e, orders)
    # the scheme "auto" picks on this mesh is first order in dt: the bound tells them apart
    e_old, orders_old = time_orders(kind, old)
    print(f"{kind} {old}: errors {e_old}, orders {orders_old}")
    assert np.any(orders_old < MIN_ORDER), (kind, old, e_old, orders_old)
    assert e[-1] < 0.5 * e_old[-1]


def _steps(m, n, **kw):
    from ufvm.flow.solver import FlowSolver

    s = FlowSolver(m, 1.0, 0.01, {}, face_interp="relaxed2", **kw)
    s.set_initial("taylor_green")
    for _ in range(n):
        s.step(0.05)
    return s


def test_relaxed2_restart_and_threads_bitwise():
    """The extrapolated correction reads p^{n-1} (part of the checkpoint): a restart from
    ``state()`` continues bit for bit, and a step on 1 and 2 numba threads is bitwise equal
    (every added loop, the least-squares gradient and the second A.5 solve, is a per-cell or
    per-face gather)."""
    import numba

    from ufvm.flow.solver import FlowSolver

    m = tg_mesh(8, "tet")
    a = _steps(m, 3)
    st = a.state()
    for _ in range(2):
        a.step(0.05)
    b = FlowSolver(m, 1.0, 0.01, {}, face_interp="relaxed2")
    b.set_state(st)
    for _ in range(2):
        b.step(0.05)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.p, b.p) and np.array_equal(a.uN, b.uN)
    nt = numba.get_num_threads()
    res = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            s = _steps(m, 3)
            res.append((s.u.copy(), s.p.copy(), s.uN.copy()))
    finally:
        numba.set_num_threads(nt)
    for x, y in zip(*res):
        assert np.array_equal(x, y)


def test_relaxed2_graded_tets_stable_and_second_order_in_space():
    """Graded tets (``tg_graded_tet_mesh``, cell size ratio 1.67): the lagged correction from
    the A.6 gradient, whose input holds the correction itself, is unstable there (its map has
    spectral radius 1.12 on N = 6; results/issue14_time/nonorth_map.py): "relaxed" gives 3.03e-2,
    0.701 on N = 12, 24 and NaN on 48.  "relaxed2" (least-squares gradient, radius 0.39): 3.07e-2,
    8.11e-3, 1.86e-3 (orders 1.92, 2.12).  Standing TG, nu = 0.05, T = 0.25, dt = 0.1 / N."""
    from ufvm.flow.verification import tg_graded_tet_mesh

    e = []
    for N in (12, 24):
        e.append(run_tg(tg_graded_tet_mesh(N), 0.05, 0.1 / N, 0.25, face_interp="relaxed2"))
    order = np.log2(e[0] / e[1])
    print(f"graded tets relaxed2: errors {e}, order {order}")
    assert order >= MIN_ORDER
    with np.errstate(all="ignore"):
        try:
            e_old = run_tg(tg_graded_tet_mesh(24), 0.05, 0.1 / 24, 0.25, face_interp="relaxed")
        except ArithmeticError:
            e_old = float("nan")
    print(f"graded tets relaxed N = 24: error {e_old}")
    assert not e_old < 10 * e[1]
