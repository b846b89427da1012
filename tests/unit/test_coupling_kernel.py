"""Gaussian kernel A.9-A.11 (ufvm.coupling.kernel): normalisation, displaced volume,
periodic images, wall truncation, symmetry error, errors."""

import math

import numpy as np
import pytest

from ufvm.coupling.kernel import GaussianKernel, KernelWidthError
from ufvm.coupling.verify import continuum_second_moment
from ufvm.mesh.generate import box

N = 10  # 10^3 hex cells on the unit box: h_hex = 0.1


@pytest.fixture(scope="module")
def meshes():
    out = {}
    for kind in ("hex", "prism", "tet"):
        out[kind, "z"] = box(N, N, N, periodic="z", kind=kind, jitter=0.2, seed=3)
        out[kind, "xyz"] = box(N, N, N, periodic="xyz", kind=kind, jitter=0.2, seed=4)
    out["uniform", "xyz"] = box(N, N, N, periodic="xyz", kind="hex")
    out["uniform", ""] = box(16, 16, 16, periodic="", kind="hex")
    return out


# interior, against the xmin wall, in the xmin/ymin corner, across the z period
POSITIONS = np.array([[0.52, 0.47, 0.51], [0.013, 0.55, 0.45], [0.02, 0.03, 0.6],
                      [0.43, 0.61, 0.985], [0.6, 0.35, 0.004]])


def _kinds():
    return [(k, p) for k in ("hex", "prism", "tet") for p in ("z", "xyz")]


@pytest.mark.parametrize("kind,per", _kinds())
def test_rows_sum_to_one_and_cells_unique(meshes, kind, per):
    m = meshes[kind, per]
    W = GaussianKernel(m).weights(POSITIONS)
    assert np.allclose(W.row_sums(), 1.0, rtol=0, atol=1e-14)
    for i in range(W.n_bubbles):
        c = W.cell[W.ptr[i]:W.ptr[i + 1]]
        assert np.all(np.diff(c) > 0)  # sorted, unique (images merged)
    assert np.all(W.w > 0)


@pytest.mark.parametrize("kind,per", _kinds())
def test_displaced_volume_exact(meshes, kind, per):
    """sum_c V_c (1 - Theta_l) = sum_b V_b (A.10/A.11) in the interior, at a wall, in a
    corner and across periodic boundaries."""
    m = meshes[kind, per]
    d = np.array([0.05, 0.04, 0.03, 0.06, 0.045])
    vb = np.pi * d**3 / 6
    W = GaussianKernel(m).weights(POSITIONS, d=d)
    theta = 1.0 - W.scatter(vb) / m.cell_volume
    disp = m.cell_volume @ (1.0 - theta)
    assert abs(disp - vb.sum()) <= 1e-12 * vb.sum()
    # each bubble alone too
    for i in range(len(d)):
        Wi = GaussianKernel(m).weights(POSITIONS[i:i + 1], d=d[i:i + 1])
        th = 1.0 - Wi.scatter(vb[i:i + 1]) / m.cell_volume
        assert abs(m.cell_volume @ (1 - th) - vb[i]) <= 1e-12 * vb[i]


def test_wall_truncation_renormalises(meshes):
    """At a wall half of the Gaussian is outside: the raw mass is ~1/2, the normalised
    weights still sum to 1 and the kernel centroid moves into the domain."""
    m = meshes["uniform", ""]
    K = GaussianKernel(m)
    W = K.weights(np.array([[1e-9, 0.5 + 0.01, 0.5 + 0.02], [0.5 + 0.01, 0.5, 0.5 + 0.02]]))
    assert 0.4 < W.mass[0] / W.mass[1] < 0.6  # half a Gaussian (cell-centred quadrature)
    # interior raw mass = the integral of the truncated, shifted kernel
    assert abs(W.mass[1] - 0.8909) < 0.01
    assert W.m1[0, 0] > 0.5 * W.sigma[0]  # pushed into the domain
    assert np.allclose(W.row_sums(), 1.0, atol=1e-14)


def test_periodic_image_equals_interior(meshes):
    """On a uniform periodic lattice a bubble across the period has the same weights as
    the same bubble translated to the interior (images measured to the image)."""
    m = meshes["uniform", "xyz"]
    K = GaussianKernel(m)
    a = np.array([[0.0123, 0.991, 0.5]])  # next to the x and y periods
    b = a + np.array([[0.5, -0.5, 0.0]])
    Wa, Wb = K.weights(a), K.weights(b)
    assert Wa.nnz == Wb.nnz
    assert np.allclose(np.sort(Wa.w), np.sort(Wb.w), rtol=0, atol=1e-15)
    assert np.allclose(Wa.m1, Wb.m1, atol=1e-15)
    # positions outside the box are wrapped into it
    Wc = K.weights(a + np.array([[1.0, -2.0, 3.0]]))
    assert np.array_equal(Wc.cell, Wa.cell) and np.allclose(Wc.w, Wa.w, atol=1e-15)


def test_period_shorter_than_cutoff_sums_images():
    """z period of 2 cells (< 2 R): cells reached through several images get the sum of
    the image Gaussians (the periodic kernel), computed here by brute force."""
    m = box(8, 8, 2, lo=(0, 0, 0), hi=(1, 1, 0.25), periodic="z", kind="hex")
    K = GaussianKernel(m, width=1.0, unit="cells", taper="none")
    x = np.array([[0.51, 0.47, 0.2]])
    W = K.weights(x)
    s = W.sigma[0]
    g = np.zeros(m.n_cells)
    for k in range(-4, 5):
        r2 = ((m.cell_centroid - (x[0] + [0, 0, 0.25 * k])) ** 2).sum(axis=1)
        g += np.where(r2 <= (3 * s) ** 2, np.exp(-0.5 * r2 / s**2), 0.0)
    g *= m.cell_volume
    g /= g.sum()
    dense = np.zeros(m.n_cells)
    dense[W.cell] = W.w
    assert np.allclose(dense, g, rtol=0, atol=1e-15)


def test_width_units(meshes):
    m = meshes["hex", "z"]
    x = POSITIONS[:2]
    d = np.array([0.05, 0.08])
    Wc = GaussianKernel(m, width=1.5, unit="cells", cell_size="cell").weights(x, d=d)
    assert np.allclose(Wc.sigma, 1.5 * Wc.h)
    Ws = GaussianKernel(m, width=1.5, unit="cells").weights(x, d=d)  # smoothed size
    assert np.all(np.abs(Ws.sigma / (1.5 * Ws.h) - 1) < 0.2)
    Wu = GaussianKernel(meshes["uniform", "xyz"], width=1.5).weights(x, d=d)
    assert np.allclose(Wu.sigma, 1.5 * 0.1, rtol=1e-12)  # = V^(1/3) on a uniform mesh
    Wm = GaussianKernel(m, width=0.12, unit="m").weights(x, d=d)
    assert np.allclose(Wm.sigma, 0.12)
    Wd = GaussianKernel(m, width=2.0, unit="diameters").weights(x, d=d)
    assert np.allclose(Wd.sigma, 2.0 * d)


# ------------------------------------------------------------------ symmetry / consistency
def _linear_error(m, x, width, rng):
    W = GaussianKernel(m, width=width).weights(x)
    a, b = 0.7, rng.normal(size=3)
    phi = a + m.cell_centroid @ b
    err = np.abs(W.gather(phi) - (a + x @ b)) / (np.linalg.norm(b) * W.h)
    # the error is exactly the kernel's first moment (symmetry error) projected on b
    assert np.allclose(W.gather(phi) - (a + x @ b), W.m1 @ b, atol=1e-13)
    return err


def test_linear_interpolation_uniform_exact_at_symmetry_points(meshes):
    m = meshes["uniform", ""]
    h = 1 / 16
    x = np.array([[8 * h, 8 * h, 8 * h], [7.5 * h, 8.5 * h, 6.5 * h], [8 * h, 7.5 * h, 8 * h]])
    err = _linear_error(m, x, 1.0, np.random.default_rng(0))
    assert err.max() < 1e-12


def test_linear_interpolation_symmetry_error_bounds(meshes):
    """Measured (docs/decisions.md "Coupling kernel"): |m1| / h at sigma = h, cutoff 3,
    shift taper: uniform hex <= 4.1e-3 (generic points); jittered (0.2) hex <= 5e-2,
    tet <= 0.12; the error falls with sigma / h."""
    rng = np.random.default_rng(1)
    x = 0.35 + 0.3 * rng.random((60, 3))
    m = meshes["uniform", ""]
    assert _linear_error(m, x, 1.0, rng).max() < 6e-3
    e07, e15 = _linear_error(m, x, 0.7, rng), _linear_error(m, x, 1.5, rng)
    assert e15.mean() < 0.5 * e07.mean()
    for kind, bound in (("hex", 0.06), ("prism", 0.08), ("tet", 0.15)):
        mj = box(14, 14, 14, periodic="", kind=kind, jitter=0.2, seed=5)
        xj = 0.45 + 0.1 * rng.random((30, 3))
        e1 = _linear_error(mj, xj, 1.0, rng)
        e2 = _linear_error(mj, xj, 1.5, rng)
        assert e1.max() < bound and e2.max() < bound


def test_second_moment_is_the_continuum_kernel(meshes):
    """Kernel interpolation of a quadratic |x - x_b|^2 gives the kernel's second moment,
    which is the continuum value of the truncated kernel to a few % at sigma = h (second
    order: the smoothing error of interpolation is (1/6) <r^2> lap(phi) = O(sigma^2))."""
    m = meshes["uniform", ""]
    rng = np.random.default_rng(2)
    x = 0.4 + 0.2 * rng.random((20, 3))
    for width, tol in ((1.0, 0.03), (1.5, 0.01)):
        W = GaussianKernel(m, width=width).weights(x)
        rows = W.row_of_entry()
        r2 = ((m.cell_centroid[W.cell] - x[rows]) ** 2).sum(axis=1)
        m2 = np.bincount(rows, weights=W.w * r2)
        ref = continuum_second_moment(W.sigma[0])
        assert np.all(np.abs(m2 / ref - 1) < tol)
    assert continuum_second_moment(1.0) < 3.0  # truncation shrinks the 3 sigma^2 moment


def test_continuity_of_shift_taper(meshes):
    """With the default "shift" taper a cell enters the cutoff ball with zero weight:
    the weights are continuous in the bubble position ("none" jumps)."""
    m = meshes["uniform", ""]
    h = 1 / 16
    x0 = np.array([8.3 * h, 8.2 * h, 8.1 * h])
    entry = {}
    for taper in ("shift", "none"):
        K = GaussianKernel(m, taper=taper)
        xs = x0 + np.linspace(0, h, 81)[:, None] * np.array([1.0, 0.0, 0.0])
        dense = np.zeros((len(xs), m.n_cells))
        for i, xi in enumerate(xs):
            W = K.weights(xi[None])
            dense[i, W.cell] = W.w
        enter = (dense[:-1] == 0) & (dense[1:] > 0)  # a cell enters the cutoff ball
        assert enter.any()
        entry[taper] = dense[1:][enter].max()  # its first weight (0 if continuous)
    assert entry["shift"] < 6e-5  # ~ slope x step (h/80): continuous
    assert entry["none"] > 10 * entry["shift"]  # the hard cut jumps by ~7e-4


# ------------------------------------------------------------------------------ errors
def test_too_narrow_kernel_names_bubble(meshes):
    m = meshes["hex", "z"]
    x = POSITIONS[:3]
    with pytest.raises(KernelWidthError) as ei:
        GaussianKernel(m, width=0.004, unit="m").weights(x, ids=np.array([11, 17, 23]))
    e = ei.value
    assert e.bubble_id in (11, 17, 23) and e.ratio < 0.5 and e.min_ratio == 0.5
    msg = str(e)
    assert f"bubble id {e.bubble_id}" in msg and "too narrow" in msg and "bubbles.kernel_width" in msg
    assert f"{e.ratio:.3g}" in msg
    assert e.exit_code == 3  # a CaseError
    with pytest.raises(KernelWidthError):
        GaussianKernel(m, width=0.3, unit="cells").weights(x)
    with pytest.raises(KernelWidthError, match="bubble id 5"):
        GaussianKernel(m, width=0.2, unit="diameters").weights(x[:1], d=[0.1], ids=[5])


def test_bad_options():
    from ufvm.errors import CaseError

    m = box(3, 3, 3, periodic="")
    with pytest.raises(CaseError, match="unit"):
        GaussianKernel(m, unit="furlongs")
    with pytest.raises(CaseError, match="> 0"):
        GaussianKernel(m, width=0.0)
    with pytest.raises(CaseError, match="taper"):
        GaussianKernel(m, taper="cosine")


def test_midpoint_across_period(meshes):
    K = GaussianKernel(meshes["uniform", "xyz"])
    xa = np.array([[0.5, 0.5, 0.98]])
    xb = np.array([[0.5, 0.5, 0.02]])  # wrapped during the interval
    assert np.allclose(K.midpoint(xa, xb), [[0.5, 0.5, 0.0]], atol=1e-15) or \
        np.allclose(K.midpoint(xa, xb), [[0.5, 0.5, 1.0]], atol=1e-15)
    assert math.isclose(K.midpoint(xa, xa + [[0, 0, 0.01]])[0, 2], 0.985)


def test_smooth_cell_size_is_continuous():
    """Unit "cells" on a jittered mesh: with the bubble's own V^(1/3) sigma jumps by ~15 %
    when the bubble crosses a face; the smoothed size (default) changes by < 2 % per step of
    0.1 h along the same path (continuous), which crosses the z period (z 0.1 -> 1.3)."""
    m = box(12, 12, 4, periodic="z", kind="hex", jitter=0.25, seed=2)
    xs = np.array([0.3, 0.42, 0.1]) + np.linspace(0, 0.4, 161)[:, None] * np.array([1.0, 0.37, 3.0])
    rel = {}
    for cs in ("cell", "smooth"):
        sig = GaussianKernel(m, cell_size=cs).weights(xs).sigma
        rel[cs] = np.abs(np.diff(sig) / sig[1:]).max()
    assert rel["cell"] > 0.05
    assert rel["smooth"] < 0.02


def test_non_finite_position_names_bubble(meshes):
    from ufvm.errors import NonFiniteError

    x = POSITIONS[:2].copy()
    x[1, 0] = np.nan
    with pytest.raises(NonFiniteError, match="bubble id 8"):
        GaussianKernel(meshes["hex", "z"]).weights(x, ids=[4, 8])


def test_mixed_cell_types_volume_and_continuity(tmp_path):
    """Mixed mesh (wedge | hex | pyramid | tet quarters, ufvm/mesh/library/mixed_box.py): displaced
    volume exact along a path through all four cell types; with unit "cells" the bubble's
    own V^(1/3) makes sigma jump by ~80 % at the type interfaces (hex -> 12 tets), the
    smoothed size by < 6 % per step of 0.03 h (measured 4.5 %)."""
    pytest.importorskip("gmsh")
    from ufvm.mesh import import_msh
    from ufvm.mesh.library import mixed_box

    m = import_msh(mixed_box.build("16x4", tmp_path / "mixed.msh"), periodic=[("zmin", "zmax")])
    xs = np.array([0.1, 0.43, 0.05]) + np.linspace(0, 0.8, 401)[:, None] * np.array([1.0, 0.1, 0.3])
    vb = 1e-5
    rel = {}
    for cs in ("cell", "smooth"):
        W = GaussianKernel(m, cell_size=cs).weights(xs)
        theta = 1.0 - W.scatter(np.full(len(xs), vb)) / m.cell_volume
        assert abs(m.cell_volume @ (1.0 - theta) - len(xs) * vb) <= 1e-12 * len(xs) * vb
        rel[cs] = np.abs(np.diff(W.sigma) / W.sigma[1:]).max()
    assert rel["cell"] > 0.5
    assert rel["smooth"] < 0.06


# ------------------------------------------------------------------ the fused pass (issue 18)
def _fused_and_csr(K, x, d, q):
    """scatter/mass/m1 through the fused pass (no CSR built) and through the CSR."""
    Wf = K.weights(x, d=d)
    out_f = Wf.scatter(q)
    assert Wf._ptr is None  # the fused pass built no CSR
    Wc = K.weights(x, d=d)
    Wc._build()
    return (out_f, Wf.mass, Wf.m1), (Wc.scatter(q), Wc.mass, Wc.m1)


@pytest.mark.parametrize("kw", [{}, {"taper": "none"}, {"width": 2.5},
                                {"width": 0.7, "unit": "diameters", "min_ratio": 0.0},
                                {"width": 0.02, "unit": "m", "min_ratio": 0.0, "cutoff": 1.0}])
@pytest.mark.parametrize("kind,per", [("hex", "z"), ("tet", "xyz"), ("prism", "z"), ("uniform", "")])
def test_fused_scatter_is_bitwise_the_csr_product(meshes, kind, per, kw):
    """The fused pass (query, weights, normalisation, images merged, scatter in one numba loop)
    gives bitwise the CSR's scatter, mass and m1: interior, walls, corners, across periods, hard
    and tapered cut, wide kernels (cells through two images) and kernels that reach no
    centroid (all of the bubble in its home cell)."""
    m = meshes[kind, per]
    rng = np.random.default_rng(11)
    lo, hi = np.asarray(m.bbox)
    x = np.concatenate([POSITIONS, lo + rng.uniform(0, 1, (60, 3)) * (hi - lo)])
    d = rng.uniform(0.01, 0.05, len(x))
    q = rng.normal(size=(len(x), 3))
    K = GaussianKernel(m, **kw)
    fused, csr = _fused_and_csr(K, x, d, q)
    for a, b in zip(fused, csr):
        assert a.shape == b.shape and np.array_equal(a, b)
    if kw.get("cutoff") == 1.0:
        assert np.any(K.weights(x, d=d).mass == 0.0)  # the home-cell rows were exercised
    # one column (theta) likewise, and the scratch array is left clean
    W = K.weights(x, d=d)
    assert np.array_equal(W.scatter(d), K.weights(x, d=d).scatter(d[:, None])[:, 0])
    assert np.all(K._slot == -1)


def test_fused_scatter_cells_through_two_images():
    """A z period of 2 cells (2 R > period): the fused pass merges a cell reached through
    several images exactly as the CSR does."""
    m = box(8, 8, 2, lo=(0, 0, 0), hi=(1, 1, 0.25), periodic="z", kind="hex", jitter=0.1, seed=5)
    K = GaussianKernel(m, width=1.5)
    x = np.array([[0.51, 0.47, 0.2], [0.1, 0.9, 0.01], [0.7, 0.3, 0.125]])
    from ufvm.coupling import kernel as kmod

    W = K.weights(x)
    R, shifts, _ = K._query(W.sigma)
    e0 = np.zeros(0, np.int64)
    entries = kmod._ball_query(W.x, R, shifts, *K.bbox, K.centroid, *K._grid, *K._bins, False, e0, e0, e0)
    assert entries > W.nnz + 10  # cells reached through two images, merged
    fused, csr = _fused_and_csr(K, x, None, np.arange(9.0).reshape(3, 3) - 4)
    for a, b in zip(fused, csr):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("kind,per", _kinds() + [("uniform", "xyz"), ("uniform", "")])
def test_home_cells_are_the_kd_tree_nearest(meshes, kind, per):
    """The cell-list nearest centroid equals the KD-tree's, for points inside and outside
    the box, on centroids and on the planes half way between uniform centroids (ties, left to
    the KD-tree)."""
    m = meshes[kind, per]
    K = GaussianKernel(m)
    rng = np.random.default_rng(3)
    lo, hi = np.asarray(m.bbox)
    x = lo + rng.uniform(-0.3, 1.3, (3000, 3)) * (hi - lo)
    x[:200] = m.cell_centroid[rng.integers(0, m.n_cells, 200)]
    x[200:400, 2] = 0.5
    x[400:600, :2] = 0.45
    _, ref = K.tree.query(x)
    assert np.array_equal(K.home_cells(x), ref)
    cells = np.where(rng.uniform(size=len(x)) < 0.5, ref, -1)
    cells[cells >= 0] = 0  # given cells are kept as given
    assert np.array_equal(K.home_cells(x, cells), np.where(cells >= 0, 0, ref))
