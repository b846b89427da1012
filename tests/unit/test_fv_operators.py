"""fv operators: least-squares gradients and the A.6 reconstruction are exact on linear fields
on every cell type (boundary cells included); the Mahesh convective operator conserves
kinetic energy for a discretely divergence-free flux; kernels give bitwise-identical results
on 1 and 2 threads."""

import numba
import numpy as np
import pytest

from ufvm.flow.poisson import PoissonSolver
from ufvm.fv.fvc import Geometry
from ufvm.fv.fvm import Pattern, neg_laplacian
from ufvm.mesh.generate import box

GRAD = np.array([0.3, -1.1, 0.7])

MESHES = [
    ("hex", 0.0, ""), ("hex", 0.25, ""), ("prism", 0.0, ""), ("prism", 0.25, "z"),
    ("tet", 0.0, ""), ("tet", 0.2, "z"),
]


def _mesh(kind, jitter, periodic):
    return box(5, 4, 3, (0, 0, 0), (1.0, 1.2, 0.8), periodic=periodic, kind=kind, jitter=jitter, seed=3)


@pytest.mark.parametrize("kind,jitter,periodic", MESHES)
def test_lsq_gradient_exact_on_linear_fields(kind, jitter, periodic):
    m = _mesh(kind, jitter, periodic)
    g = Geometry(m)
    a = GRAD.copy()
    if "z" in periodic:
        a[2] = 0.0  # a linear field is periodic only if constant along the periodic axis
    phi = m.cell_centroid @ a + 2.0
    phib = m.face_centroid[g.ni :] @ a + 2.0
    G = g.grad(phi, phib)
    assert np.abs(G - a).max() < 1e-11
    # vector field, (n, 3) -> (n, 3, 3)
    A = np.array([[1.0, 2, 0], [0, -1, 3], [0.5, 0, 1]])
    if "z" in periodic:
        A[:, 2] = 0.0
    u = m.cell_centroid @ A.T
    ub = m.face_centroid[g.ni :] @ A.T
    assert np.abs(g.grad(u, ub) - A).max() < 1e-11


@pytest.mark.parametrize("kind,jitter,periodic", MESHES)
def test_normal_gradient_reconstruction_A6_exact(kind, jitter, periodic):
    """A.6 from the face-normal gradients: exact for linear p; the two-point A.4 gradient plus
    the deferred non-orthogonal correction k.grad p is exact for linear p on skewed cells."""
    m = _mesh(kind, jitter, periodic)
    g = Geometry(m)
    a = GRAD.copy()
    if "z" in periodic:
        a[2] = 0.0
    p = m.cell_centroid @ a
    pb = m.face_centroid[g.ni :] @ a
    exact_n = m.face_normal @ a
    gN = g.snGrad(p, pb, gcell=np.tile(a, (g.n, 1)))
    assert np.abs(gN - exact_n).max() < 1e-11
    assert np.abs(g.reconstruct(exact_n) - a).max() < 1e-11
    if not g.orthogonal:
        plain = g.snGrad(p, pb)  # A.4 without correction is not exact on skewed faces
        assert np.abs(plain - exact_n).max() > 1e-3


def _div_free_flux(m, g, rng):
    """Random face flux made discretely divergence free by one Poisson projection."""
    F0 = rng.standard_normal(g.F)
    F0[g.ni :] = 0.0  # walls
    pat = Pattern(g)
    coef = g.area / g.dn
    Lm = neg_laplacian(pat, g, coef[: g.ni])
    ps = PoissonSolver(Lm, singular=True, tol=1e-14, maxiter=500)
    phi, info = ps.solve(g.div(F0))  # -L phi = div F0
    F = F0.copy()
    F[: g.ni] += coef[: g.ni] * (phi[g.neigh[: g.ni]] - phi[g.owner[: g.ni]])
    return F


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_convective_operator_conserves_energy(kind):
    """sum_c u_c . C(u)_c V_c = 0 to round-off for a discretely divergence-free flux
    (arithmetic-mean face velocity, Mahesh et al. 2004)."""
    m = box(6, 5, 4, (0, 0, 0), (1, 1, 1), periodic="x", kind=kind, jitter=0.2, seed=1)
    g = Geometry(m)
    rng = np.random.default_rng(0)
    F = _div_free_flux(m, g, rng)
    div = g.div(F)
    assert np.abs(div).max() < 1e-10 * np.abs(F).max()
    u = rng.standard_normal((g.n, 3))
    ub = np.zeros((g.F - g.ni, 3))
    C = g.div(F[:, None] * g.face_mean(u, ub))  # sum_f s F_f u_f (already times V)
    ke_rate = float(np.sum(u * C))
    scale = float(np.sum(np.abs(F[:, None] * g.face_mean(np.abs(u), ub)) * np.abs(g.face_mean(u, ub))))
    print(f"{kind}: sum u.C(u)V = {ke_rate:.3e}, scale {scale:.3e}, ratio {abs(ke_rate) / scale:.2e}")
    assert abs(ke_rate) < 1e-12 * scale


def test_kernels_identical_on_one_and_two_threads():
    m = box(8, 7, 6, (0, 0, 0), (1, 1, 1), periodic="z", kind="tet", jitter=0.2)
    g = Geometry(m)
    rng = np.random.default_rng(1)
    u = rng.standard_normal((g.n, 3))
    ub = rng.standard_normal((g.F - g.ni, 3))
    f = rng.standard_normal(g.F)
    nt = numba.get_num_threads()
    out = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            G = g.grad(u, ub)
            out.append((G, g.grad_int(u), g.reconstruct(f), g.div(f), g.face_mean(u, ub), g.face_normal(u, ub), g.corr(G)))
    finally:
        numba.set_num_threads(nt)
    for a, b in zip(*out):
        assert np.array_equal(a, b)  # bitwise: every parallel loop is a per-cell/per-face gather
