"""The thread-parallel Poisson cycle (issue 18): ufvm.linalg.kernels and PoissonSolver's
Chebyshev cycle.

* every kernel gives the same bits in its serial and parallel variant and on 1 and 2 threads
  (the reductions are summed over fixed blocks in a fixed order);
* the Chebyshev V-cycle is a symmetric positive definite preconditioner (CG needs one);
* the parallel solve reaches the tolerance, and is bitwise identical on 1 and 2 threads with
  the parallel kernels forced down to small meshes;
* the float32 cycle still gives the float64 tolerance (CG and its stopping test stay double).
"""

from __future__ import annotations

import numba
import numpy as np
import pytest
import scipy.sparse as sp

from ufvm.flow.poisson import PoissonSolver
from ufvm.linalg import kernels as K

from test_flow_poisson import a5_matrix, divergence_rhs

TOL = 1e-10


def _threads():
    return (1, min(2, numba.config.NUMBA_NUM_THREADS))


def _laplace(n):
    e = np.ones(n)
    A = sp.diags([-e[:-1], 2.5 * e, -e[:-1]], [-1, 0, 1], format="csr")
    A.sort_indices()
    return A


def test_kernels_serial_parallel_and_threads_bitwise():
    n = 3 * K.BLOCK + 17  # several blocks, a partial last one
    A = _laplace(n)
    rng = np.random.default_rng(1)
    x, b, w = rng.standard_normal((3, n))
    nt = numba.get_num_threads()
    out = []
    try:
        for th in _threads():
            numba.set_num_threads(th)
            for o in (K.PAR, K.SER):
                r = np.empty(n)
                q = np.empty(n)
                res = (o.residual(A.indptr, A.indices, A.data, x, b, r), o.spmv_dot(A.indptr, A.indices, A.data, x, q, w),
                       o.spmv_dot2(A.indptr, A.indices, A.data, x, q, w), o.dot(x, w), o.total(x))
                out.append((res, r.copy(), q.copy()))
    finally:
        numba.set_num_threads(nt)
    for o in out[1:]:
        assert o[0] == out[0][0]
        assert np.array_equal(o[1], out[0][1]) and np.array_equal(o[2], out[0][2])
    # and they compute what they say
    r = b - A @ x
    assert np.allclose(out[0][1], r, rtol=0, atol=1e-13) and out[0][0][0] == pytest.approx(r @ r, rel=1e-12)
    assert out[0][0][1] == pytest.approx((A @ x) @ w, rel=1e-12)


@pytest.mark.parametrize("kind", ["hex", "prism"])
def test_chebyshev_cycle_is_symmetric_positive(kind):
    A, singular, m = a5_matrix(14, kind)
    s = PoissonSolver(A, singular)
    assert len(s.ml.levels) >= 2
    rng = np.random.default_rng(2)
    u, v = rng.standard_normal((2, A.shape[0]))
    u -= u.mean()
    v -= v.mean()
    Mu = s.precondition(u).copy()
    Mv = s.precondition(v).copy()
    assert abs(u @ Mv - v @ Mu) <= 1e-12 * np.sqrt((u @ Mu) * (v @ Mv))
    assert u @ Mu > 0 and v @ Mv > 0


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_parallel_solve_bitwise_on_1_and_2_threads(kind, monkeypatch):
    monkeypatch.setattr(K, "PAR_MIN", 64)  # the parallel kernels on every level of this small mesh
    A, singular, m = a5_matrix(12, kind)
    b = divergence_rhs(m)
    nt = numba.get_num_threads()
    res = []
    try:
        for th in _threads():
            numba.set_num_threads(th)
            s = PoissonSolver(A, singular, tol=TOL)
            assert s._ops is K.PAR
            x, info = s.solve(b)
            res.append((x, info.iterations))
    finally:
        numba.set_num_threads(nt)
    assert res[0][1] == res[1][1] and np.array_equal(res[0][0], res[1][0])
    bb = b - b.mean()
    assert np.linalg.norm(bb - A @ res[0][0]) <= TOL * np.linalg.norm(bb) * 1.0000001
    # the serial kernels give the same bits
    monkeypatch.setattr(K, "PAR_MIN", 10**9)
    x, info = PoissonSolver(A, singular, tol=TOL).solve(b)
    assert np.array_equal(x, res[0][0])


def test_float32_cycle_reaches_the_double_tolerance():
    A, singular, m = a5_matrix(16, "hex")
    b = divergence_rhs(m)
    x64, i64 = PoissonSolver(A, singular, tol=TOL).solve(b)
    x32, i32 = PoissonSolver(A, singular, tol=TOL, precision="float32").solve(b)
    bb = b - b.mean()
    assert i32.converged and np.linalg.norm(bb - A @ x32) <= TOL * np.linalg.norm(bb) * 1.0000001
    assert i32.iterations <= i64.iterations + 2


def test_bad_smoother_options():
    A, singular, _ = a5_matrix(4, "hex")
    for kw in (dict(smoother="sor"), dict(precision="half"), dict(degree=0)):
        with pytest.raises(ValueError):
            PoissonSolver(A, singular, **kw)
