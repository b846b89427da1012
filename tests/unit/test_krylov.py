"""The compiled Jacobi-BiCGSTAB of the momentum system (ufvm.fv.krylov)."""
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ufvm.fv.krylov import bicgstab3


def _system(n=400, seed=3):
    # non-symmetric, diagonally dominant like the A.1 matrix (rho V/dt + CN convection + viscous)
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=6.0 / n, random_state=rng, format="csr")
    A = A - A.T * 0.5 + sp.diags(2.0 + np.abs(A).sum(axis=1).A1)
    A = A.tocsr()
    A.sort_indices()
    return A, rng


def test_bicgstab3_matches_a_direct_solve():
    A, rng = _system()
    B = rng.standard_normal((A.shape[0], 3))
    B[:, 2] = 0.0  # a zero component (2D flow) is returned as zero with no iteration
    X, its, res = bicgstab3(A.indptr, A.indices, A.data, 1.0 / A.diagonal(), B, np.zeros_like(B), 1e-12, 500)
    Xd = spla.spsolve(A.tocsc(), B[:, :2])
    assert np.all(res[:2] <= 1e-12) and res[2] == 0.0
    assert its[2] == 0 and np.all(its[:2] > 0)
    assert np.max(np.abs(X[:, :2] - Xd)) <= 1e-10 * np.max(np.abs(Xd))
    assert np.all(X[:, 2] == 0.0)
    # the residual it reports is the true one
    for j in range(2):
        assert abs(np.linalg.norm(B[:, j] - A @ X[:, j]) / np.linalg.norm(B[:, j]) - res[j]) <= 1e-15


def test_bicgstab3_converged_guess_takes_no_iteration():
    A, rng = _system(seed=5)
    Xe = rng.standard_normal((A.shape[0], 3))
    B = np.column_stack([A @ Xe[:, j] for j in range(3)])
    X, its, res = bicgstab3(A.indptr, A.indices, A.data, 1.0 / A.diagonal(), B, Xe, 1e-12, 500)
    assert np.all(its == 0) and np.all(res <= 1e-12)
