"""Interpolation to bubbles: second-order (cell value + gradient) is exact on linear fields
on hex/prism/tet meshes, linear in time between fluid levels, second order on a smooth
vortex; the Gaussian kernel (A.9-A.10) reproduces constants and converges."""

import numpy as np
import pytest

from ufvm.analytic.flows import GaussianVortex
from ufvm.bubbles.interp import FIELD_NAMES, MeshFieldSampler, interp_gaussian, interp_linear
from ufvm.bubbles.search import CellTracker
from ufvm.mesh.generate import box

LO, HI = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.8, 0.3])


def _pts(n, seed, lo=LO, hi=HI, margin=1e-6):
    rng = np.random.default_rng(seed)
    return lo + margin + rng.uniform(size=(n, 3)) * (hi - lo - 2 * margin)


def _linear(x, seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=12)
    B = rng.normal(size=(12, 3))
    return a + x @ B.T, np.broadcast_to(B, (x.shape[0], 12, 3))


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_linear_fields_exact(kind):
    mesh = box(6, 5, 3, lo=LO, hi=HI, periodic="", kind=kind, jitter=0.25, seed=1)
    tr = CellTracker(mesh)
    x = _pts(200, 2)
    cells, xm, ok = tr.locate(x)
    assert ok.all()
    vals, grads = _linear(mesh.cell_centroid, 3)
    got = interp_linear(vals, grads, mesh.cell_centroid, cells, xm)
    assert np.allclose(got, _linear(x, 3)[0], rtol=0, atol=1e-12)
    # scalar form
    g1 = interp_linear(vals[:, 0], grads[:, 0, :], mesh.cell_centroid, cells, xm)
    assert np.allclose(g1, got[:, 0], atol=1e-13)


def _levels(sampler, mesh, t, seed):
    vals, grads = _linear(mesh.cell_centroid, seed)
    f = {k: vals[:, 3 * i:3 * i + 3] for i, k in enumerate(FIELD_NAMES)}
    g = {k: grads[:, 3 * i:3 * i + 3, :] for i, k in enumerate(FIELD_NAMES)}
    sampler.set_level("a" if t == 0 else "b", t, f, g)


def test_sampler_linear_in_time_and_across_periodic_faces():
    mesh = box(6, 5, 3, lo=LO, hi=HI, periodic="z", kind="prism", jitter=0.2, seed=4)
    s = MeshFieldSampler(mesh)
    # fields linear in x, y, constant in z: consistent with z-periodicity
    rng = np.random.default_rng(5)
    out = []
    for t, seed in ((0.0, 6), (4e-4, 7)):
        a = rng.normal(size=12)
        B = rng.normal(size=(12, 3))
        B[:, 2] = 0.0
        out.append((a, B))
        vals = a + mesh.cell_centroid @ B.T
        f = {k: vals[:, 3 * i:3 * i + 3] for i, k in enumerate(FIELD_NAMES)}
        g = {k: np.broadcast_to(B[3 * i:3 * i + 3], (mesh.n_cells, 3, 3)) for i, k in enumerate(FIELD_NAMES)}
        s.set_level("a" if t == 0 else "b", t, f, g)
    x = _pts(100, 8)
    start = s.tracker.locate(x)[0]
    xq = x.copy()
    xq[:, 2] += 0.3 * np.where(np.arange(100) % 2, 1.0, -1.0) * rng.uniform(0.05, 0.5, 100)  # across z faces
    w = 0.3
    u, curl, dudt, gp = s(xq, w * 4e-4, cells=start)
    got = np.hstack([u, curl, dudt, gp])
    exact = (1 - w) * (out[0][0] + xq @ out[0][1].T) + w * (out[1][0] + xq @ out[1][1].T)
    assert np.allclose(got, exact, atol=1e-12)


def test_second_order_on_gaussian_vortex():
    """Cell values and exact cell gradients of eq. 16 -> interpolation error ~ h^2."""
    flow = GaussianVortex(gamma0=0.03, center=(0.0, 0.0))
    L = 2.5 * flow.rc
    lo, hi = np.array([-L, -L, 0.0]), np.array([L, L, 0.01])
    x = _pts(400, 9, lo, hi)
    errs, hs = [], []
    for n in (10, 20, 40):
        mesh = box(n, n, 1, lo=lo, hi=hi, periodic="z", kind="tet")
        tr = CellTracker(mesh)
        cells, xm, ok = tr.locate(x)
        c = mesh.cell_centroid
        u = flow.velocity(c)
        h = 1e-7
        J = np.zeros((mesh.n_cells, 3, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            J[:, :, j] = (flow.velocity(c + e) - flow.velocity(c - e)) / (2 * h)
        got = interp_linear(u, J, c, cells, xm)
        errs.append(np.abs(got - flow.velocity(x)).max() / flow.u_c)
        hs.append(2 * L / n)
    p = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 1.8 < p < 2.3, (errs, p)


def test_gaussian_kernel_A9():
    mesh = box(24, 20, 6, lo=LO, hi=HI, periodic="", kind="hex")
    h = 1.0 / 24
    x = _pts(30, 10, LO + 0.25, HI - np.array([0.25, 0.25, 0.12]))
    const = np.full(mesh.n_cells, 2.5)
    got = interp_gaussian(const, mesh.cell_centroid, mesh.cell_volume, x, sigma=h)
    assert np.allclose(got, 2.5, rtol=1e-13)
    # a smooth field: the error falls as the kernel (sigma = grid spacing) shrinks
    errs = []
    for n in (12, 24):
        m = box(n, int(0.8 * n), max(3, int(0.3 * n)), lo=LO, hi=HI, periodic="", kind="hex")
        phi = np.sin(2 * m.cell_centroid[:, 0]) * np.cos(m.cell_centroid[:, 1])
        got = interp_gaussian(phi, m.cell_centroid, m.cell_volume, x, sigma=1.0 / n)
        errs.append(np.abs(got - np.sin(2 * x[:, 0]) * np.cos(x[:, 1])).max())
    assert errs[1] < errs[0] / 3


def _sampled_vortex(flow, mesh):
    """Sampler holding the analytic fields and their (central-difference) gradients."""
    c = mesh.cell_centroid
    h = 1e-7
    f0 = flow.fields(c)
    J = [np.zeros((mesh.n_cells, 3, 3)) for _ in range(4)]
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fp, fm = flow.fields(c + e), flow.fields(c - e)
        for k in range(4):
            J[k][:, :, j] = (fp[k] - fm[k]) / (2 * h)
    s = MeshFieldSampler(mesh)
    s.set_level("a", 0.0, dict(zip(FIELD_NAMES, f0)), dict(zip(FIELD_NAMES, J)))
    return s


def test_mesh_trajectory_converges_to_direct_integration():
    """Table I case 10 bubble in the Gaussian vortex: tracked through a z-periodic hex mesh
    with second-order interpolation, its trajectory approaches the direct integration
    (analytic liquid at the bubble) at second order in the grid spacing (cf. Figs 6-7)."""
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.bubbles.integrate import advance, advance_analytic

    flow = GaussianVortex(gamma0=0.04)
    L = 3.5 * flow.rc
    lo, hi = np.array([-L, -L, 0.0]), np.array([L, L, 0.4 * flow.rc])
    x0 = flow.point(flow.rc, 0.0, z=0.1 * flow.rc)[None]
    ts = np.linspace(0.0, 0.15, 16)
    ref = BubbleCloud.create(x0, flow.velocity(x0), d=1100e-6)
    ref_x = []
    for k in range(15):
        advance_analytic(ref, flow, ts[k], ts[k + 1], dt_b=5e-4)
        ref_x.append(ref.x[0, :2].copy())
    errs, hs = [], []
    for n in (16, 32, 64):
        mesh = box(n, n, 2, lo=lo, hi=hi, periodic="z", kind="hex")
        s = _sampled_vortex(flow, mesh)
        c = BubbleCloud.create(x0, flow.velocity(x0), d=1100e-6)
        s.tracker.seed(c)
        e = 0.0
        for k in range(15):
            advance(c, s, ts[k], ts[k + 1], dt_b=5e-4, tracker=s.tracker)
            e = max(e, np.linalg.norm(c.x[0, :2] - ref_x[k]) / flow.rc)  # r_err-like, max in time
        assert c.status[0] == 0
        errs.append(e)
        hs.append(2 * L / n)
    p = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert errs[-1] < 3e-3 and p > 1.8, (errs, p)


def test_sampler_gaussian_method():
    mesh = box(12, 10, 4, lo=LO, hi=HI, periodic="", kind="hex")
    s = MeshFieldSampler(mesh, method="gaussian", sigma=0.05)
    vals = np.tile(np.arange(12.0), (mesh.n_cells, 1))
    s.set_level("a", 0.0, {k: vals[:, 3 * i:3 * i + 3] for i, k in enumerate(FIELD_NAMES)})
    x = _pts(10, 13, LO + 0.2, HI - np.array([0.2, 0.2, 0.1]))
    got = np.hstack(s(x, 0.0))
    assert np.allclose(got, np.arange(12.0), rtol=1e-13)
    with pytest.raises(KeyError, match="linear"):
        MeshFieldSampler(mesh, method="lineer")


class _StubLevel:
    """A LocalLevel's interface (vals, grads, slot_b, ensure): rows of cells 0..n-1, those of
    ``missing`` cells filled only when ensure() is asked for them."""

    kind = "local"

    def __init__(self, vals, grads, missing=()):
        self._v, self._g = vals, grads
        self.slot_b = np.arange(vals.shape[0], dtype=np.int64)
        self.slot_b[list(missing)] = -1
        self.vals, self.grads = vals.copy(), grads.copy()

    def ensure(self, cells):
        new = [c for c in np.unique(cells) if self.slot_b[c] < 0]
        self.slot_b[new] = np.asarray(new, dtype=np.int64)
        return len(new)


@pytest.mark.parametrize("n", [50, 25_000])  # the serial and the prange kernel
def test_blend_levels_is_the_two_level_path_bit_for_bit(n):
    """interp_blend_levels (the coupled loop's sampler, one pass) gives (1 - w) a + w b of the
    two levels' interp_linear_level bit for bit, also where rows are missing at first, and on
    1 and 2 threads alike."""
    import numba

    from ufvm.bubbles.interp import interp_blend_levels, interp_linear_level

    rng = np.random.default_rng(3)
    nc = 300
    cen = rng.normal(size=(nc, 3))
    cells = rng.integers(0, nc, n)
    x = cen[cells] + 0.1 * rng.normal(size=(n, 3))
    va, vb = rng.normal(size=(nc, 12)), rng.normal(size=(nc, 12))
    ga, gb = rng.normal(size=(nc, 12, 3)), rng.normal(size=(nc, 12, 3))
    w = 0.37
    ref = ((1 - w) * interp_linear_level(_StubLevel(va, ga), cen, cells, x)
           + w * interp_linear_level(_StubLevel(vb, gb), cen, cells, x))
    old = numba.get_num_threads()
    try:
        for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(threads)
            la, lb = _StubLevel(va, ga, missing=range(0, nc, 7)), _StubLevel(vb, gb, missing=range(3, nc, 11))
            got = interp_blend_levels(la, lb, w, cen, cells, x)
            np.testing.assert_array_equal(got, ref)
            assert (la.slot_b[cells] >= 0).all() and (lb.slot_b[cells] >= 0).all()
    finally:
        numba.set_num_threads(old)
