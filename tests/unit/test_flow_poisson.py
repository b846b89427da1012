"""PoissonSolver (ufvm/flow/poisson.py): CG + one AMG cycle on the A.5 matrices.

Matrices built as FlowSolver builds them (Geometry, Pattern, neg_laplacian with A_f/dn_f);
periodic boxes give the singular (pure Neumann) system, a "pressure" patch the regular one.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import scipy.sparse.linalg as spla

from ufvm.flow import FlowSolver
from ufvm.flow.poisson import PoissonInfo, PoissonSolver
from ufvm.fv.fvc import Geometry
from ufvm.fv.fvm import Pattern, neg_laplacian
from ufvm.mesh.generate import box

TOL = 1e-10


def a5_matrix(n, kind="hex", periodic="xyz", pressure_patch=None, jitter=0.0):
    """(-L, singular, mesh): the A.5 matrix of a [0, 2 pi]^3 box, Dirichlet on ``pressure_patch``."""
    L = 2 * np.pi
    m = box(n, n, n, (0, 0, 0), (L, L, L), periodic=periodic, kind=kind, jitter=jitter)
    g = Geometry(m)
    ni = g.ni
    coef = g.area / g.dn
    is_pres = np.zeros(g.F - ni, bool)
    if pressure_patch is not None:
        a, b = m.patch_slices[pressure_patch]
        is_pres[a - ni : b - ni] = True
    A = neg_laplacian(Pattern(g), g, coef[:ni], np.where(is_pres, coef[ni:], 0.0))
    return A.tocsr(), not is_pres.any(), m


def divergence_rhs(m, seed=0):
    """A realistic right side: the discrete divergence of a smooth field plus noise
    (its mean is not zero: the solver must remove it on singular systems)."""
    rng = np.random.default_rng(seed)
    x = m.cell_centroid
    return m.cell_volume * (np.sin(x[:, 0]) * np.cos(2 * x[:, 1]) + 0.3 * np.cos(x[:, 2]) + 0.05 * rng.standard_normal(len(x)) + 0.1)


@pytest.mark.parametrize("kind", ["hex", "prism"])
def test_singular_residual_at_tolerance_and_mean_free(kind):
    A, singular, m = a5_matrix(12, kind)
    assert singular
    b = divergence_rhs(m)
    s = PoissonSolver(A, singular, tol=TOL)
    x, info = s.solve(b)
    assert isinstance(info, PoissonInfo) and info.converged
    bb = b - b.mean()
    true = np.linalg.norm(bb - A @ x)
    assert true <= TOL * np.linalg.norm(bb) * 1.0000001
    assert info.residual == pytest.approx(true, rel=1e-6, abs=1e-300)
    assert info.rhs_norm == pytest.approx(np.linalg.norm(bb))
    assert abs(x.mean()) <= 1e-12 * np.abs(x).max()
    assert 0 < info.iterations <= 30 and info.seconds > 0
    # a constant shift of the right side changes nothing
    x2, _ = s.solve(b + 5.0)
    assert np.allclose(x2, x, rtol=0, atol=1e-8 * np.abs(x).max())


@pytest.mark.parametrize("kind,singular", [("hex", False), ("prism", False), ("hex", True), ("prism", True)])
def test_same_solution_as_direct_solve(kind, singular):
    if singular:
        A, sing, m = a5_matrix(10, kind)
    else:
        A, sing, m = a5_matrix(10, kind, periodic="", pressure_patch="xmax", jitter=0.15)
    assert sing == singular
    b = divergence_rhs(m, seed=1)
    x, info = PoissonSolver(A, sing, tol=TOL).solve(b)
    assert info.converged
    if singular:
        # pin one cell, solve directly, remove the mean
        bb = b - b.mean()
        Ad = A.tolil()
        Ad[0, :] = 0.0
        Ad[0, 0] = 1.0
        rhs = bb.copy()
        rhs[0] = 0.0
        xd = spla.spsolve(Ad.tocsc(), rhs)
        xd -= xd.mean()
    else:
        xd = spla.spsolve(A.tocsc(), b)
    # ||x - x_d|| <= cond(A) * tol ||x_d||; cond ~ 1e2-1e3 on these meshes
    assert np.linalg.norm(x - xd) <= 1e-6 * np.linalg.norm(xd)


def test_warm_start():
    A, singular, m = a5_matrix(12, "hex")
    b = divergence_rhs(m)
    s = PoissonSolver(A, singular, tol=TOL)
    x, info = s.solve(b)
    x_again, info2 = s.solve(b, x0=x)  # already converged: no iteration
    assert info2.iterations == 0 and info2.converged and np.allclose(x_again, x, rtol=0, atol=1e-14 * np.abs(x).max())
    b2 = b * (1 + 1e-4 * np.sin(np.arange(len(b))))
    cold = s.solve(b2)[1]
    warm = s.solve(b2, x0=x)[1]
    assert warm.residual0 < cold.residual0 and warm.iterations < cold.iterations


def test_regular_system_dirichlet_patch():
    A, singular, m = a5_matrix(12, "prism", periodic="z", pressure_patch="ymin")
    assert not singular
    b = divergence_rhs(m)
    x, info = PoissonSolver(A, singular, tol=TOL).solve(b)
    assert info.converged and np.linalg.norm(b - A @ x) <= TOL * np.linalg.norm(b) * 1.0000001


@pytest.mark.parametrize("kind,sizes,grow,cap", [("hex", (16, 32, 48), 3, 16), ("prism", (16, 32, 40), 6, 30)])
def test_iterations_bounded_independent_of_size(kind, sizes, grow, cap):
    """O(N): the iteration count of the chosen hierarchy (>= 3 levels on these meshes) must not
    grow like a one-level method's (x2 per doubling of n) over 8-27x the cells.  Measured
    (pyamg 5.4, this rhs, Chebyshev smoother): hex 4096/32768/110592 cells 11, 13, 13; prism
    8192/65536/128000 cells 19, 22, 23 - SA on these wedges creeps up by ~log N (symmetric
    Gauss-Seidel: 10, 12, 12 and 19, 23, 24)."""
    its = []
    for n in sizes:
        A, singular, m = a5_matrix(n, kind)
        s = PoissonSolver(A, singular, tol=TOL)
        assert len(s.ml.levels) >= 3 or n == sizes[0]
        x, info = s.solve(divergence_rhs(m))
        assert info.converged
        its.append(info.iterations)
    assert max(its) <= cap, its
    assert its[-1] <= its[0] + grow, its


def test_cycle_is_pyamg_v_cycle():
    """The own Gauss-Seidel cycle over CSR levels is pyamg's V-cycle (same arithmetic, no
    residual norms)."""
    A, singular, m = a5_matrix(16, "hex")
    s = PoissonSolver(A, singular, smoother="gauss_seidel")
    assert len(s.ml.levels) >= 2
    assert all(lvl.A.format == "csr" for lvl in s.ml.levels)
    r = divergence_rhs(m)
    r -= r.mean()
    z_ref = s.ml.aspreconditioner(cycle="V") @ r
    z = s.M @ r
    assert np.linalg.norm(z - z_ref) <= 1e-12 * np.linalg.norm(z_ref)


def test_reproducible_and_rng_untouched():
    A, singular, m = a5_matrix(12, "prism")
    b = divergence_rhs(m)
    np.random.seed(7)
    state = np.random.get_state()
    x1, i1 = PoissonSolver(A, singular).solve(b)
    after = np.random.get_state()
    assert all(np.array_equal(u, v) for u, v in zip(state[1:2], after[1:2])) and state[2] == after[2]
    x2, i2 = PoissonSolver(A, singular).solve(b)
    assert np.array_equal(x1, x2) and i1.iterations == i2.iterations


@pytest.mark.parametrize("amg,cycle", [("ruge_stuben", "V"), ("smoothed_aggregation", "W")])
def test_other_hierarchies(amg, cycle):
    A, singular, m = a5_matrix(12, "hex")
    b = divergence_rhs(m)
    x, info = PoissonSolver(A, singular, amg=amg, cycle=cycle).solve(b)
    bb = b - b.mean()
    assert info.converged and np.linalg.norm(bb - A @ x) <= TOL * np.linalg.norm(bb) * 1.0000001


def test_bad_options():
    A, singular, _ = a5_matrix(4, "hex")
    with pytest.raises(ValueError):
        PoissonSolver(A, singular, amg="nope")
    with pytest.raises(ValueError):
        PoissonSolver(A, singular, cycle="F")


def test_not_converged_is_reported(caplog):
    A, singular, m = a5_matrix(12, "hex")
    s = PoissonSolver(A, singular, maxiter=2)
    with caplog.at_level(logging.WARNING, logger="ufvm.flow"):
        x, info = s.solve(divergence_rhs(m))
    assert not info.converged and info.iterations == 2
    assert "not converged" in caplog.text


def test_single_level_hierarchy():
    """A matrix below max_coarse: the 'cycle' is the coarse (pseudo-inverse) solve."""
    A, singular, m = a5_matrix(5, "hex")
    s = PoissonSolver(A, singular)
    assert len(s.ml.levels) == 1
    b = divergence_rhs(m)
    x, info = s.solve(b)
    bb = b - b.mean()
    assert info.converged and np.linalg.norm(bb - A @ x) <= TOL * np.linalg.norm(bb) * 1.0000001
    assert abs(x.mean()) <= 1e-12 * np.abs(x).max()


def test_zero_rhs():
    A, singular, _ = a5_matrix(6, "hex")
    x, info = PoissonSolver(A, singular).solve(np.zeros(A.shape[0]))
    assert info.converged and info.iterations == 0 and not x.any()


@pytest.mark.parametrize("kind,N", [("hex", 48), ("prism", 32)])
def test_extrapolated_initial_guess_saves_iterations(kind, N):
    """The Poisson initial guess p^n + (dt/dt_old)(p^n - p^{n-1}) needs fewer V-cycle/CG
    iterations than p^n at the same tolerance, and the converged step is the same to it.
    Measured (TG, 60 steps at CFL 0.5): hex 64: 7.0 -> 4.0 per solve, prisms 48: 5.0 -> 3.3."""
    from ufvm.flow.verification import tg_mesh

    m = tg_mesh(N, kind)
    out = {}
    for guess in ("previous", "extrapolate"):
        s = FlowSolver(m, 1.0, 0.01, {}, poisson_tol=1e-8, poisson_guess=guess)
        s.set_initial("taylor_green")
        infos = [s.step(0.5 * 2 * np.pi / N) for _ in range(30)]
        out[guess] = (np.mean([i.poisson_iterations for i in infos[5:]]), s.u.copy())
    print(f"{kind} {N}: mean Poisson iterations {out['previous'][0]:.2f} -> {out['extrapolate'][0]:.2f}")
    assert out["extrapolate"][0] <= 0.85 * out["previous"][0]
    assert np.abs(out["extrapolate"][1] - out["previous"][1]).max() < 1e-6

