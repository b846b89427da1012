"""Cell search and tracking on hex / prism / tet meshes: walk == brute force, periodic
wrap, outlet removal, wall actions, consistency over long random tracks."""

import numpy as np
import pytest

from ufvm.analytic.flows import Quiescent
from ufvm.bubbles.cloud import ACTIVE, LOST, REMOVED_OUTLET, STUCK_WALL, BubbleCloud
from ufvm.bubbles.integrate import advance
from ufvm.bubbles.search import CellTracker, brute_force_all
from ufvm.mesh.generate import box

LO, HI = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.8, 0.3])
KINDS = ["hex", "prism", "tet"]


@pytest.fixture(scope="module", params=KINDS)
def mesh(request):
    return box(7, 6, 3, lo=LO, hi=HI, periodic="z", kind=request.param, jitter=0.25, seed=3)


def _inside_pts(n, seed, margin=1e-3):
    rng = np.random.default_rng(seed)
    return LO + margin + rng.uniform(size=(n, 3)) * (HI - LO - 2 * margin)


def test_locate_matches_brute_force(mesh):
    tr = CellTracker(mesh)
    x = _inside_pts(300, 1)
    ref = brute_force_all(mesh, x)
    assert (ref >= 0).all()
    # from the KD-tree seed and from random, far-away start cells
    c1, _, ok1 = tr.locate(x)
    start = np.random.default_rng(2).integers(0, mesh.n_cells, x.shape[0])
    c2, _, ok2 = tr.locate(x, start)
    assert ok1.all() and ok2.all()
    assert np.array_equal(c1, ref)  # random points: never on a face, the cell is unique
    assert np.array_equal(c2, ref)
    assert np.array_equal(tr.brute_force(x), ref)


def tr_contains(mesh, x, c, tol=1e-9):
    """A point on a shared face may belong to either cell: accept any containing cell."""
    f = mesh.cell_face_idx[mesh.cell_face_ptr[c]:mesh.cell_face_ptr[c + 1]]
    s = mesh.cell_face_sign[mesh.cell_face_ptr[c]:mesh.cell_face_ptr[c + 1]]
    xf = mesh.face_centroid[f] - np.where(s[:, None] < 0, mesh.face_shift[f], 0.0)
    d = np.einsum("ij,ij->i", x - xf, mesh.face_normal[f] * s[:, None])
    return d.max() <= tol * np.cbrt(mesh.cell_volume[c])


def test_periodic_wrap_on_locate(mesh):
    tr = CellTracker(mesh)
    x = _inside_pts(50, 4)
    lz = HI[2] - LO[2]
    xo = x.copy()
    xo[:, 2] += lz * np.where(np.arange(50) % 2 == 0, 1.0, -1.0)  # one period up or down
    start = tr.locate(x)[0]
    c, xm, ok = tr.locate(xo, start)
    assert ok.all()
    assert np.allclose(xm, x, atol=1e-12)
    assert np.array_equal(c, brute_force_all(mesh, x))


def test_track_wraps_and_counts(mesh):
    tr = CellTracker(mesh)
    x0 = _inside_pts(40, 5)
    cloud = BubbleCloud.create(x0)
    tr.seed(cloud)
    dz = np.full(40, 0.45)  # more than one period (0.3) in +z
    x1 = x0 + np.stack([np.zeros(40), np.zeros(40), dz], axis=1)
    xn, u, alive = tr.move(cloud, np.arange(40), x0, x1, np.zeros((40, 3)))
    assert alive.all()
    expect = x0.copy()
    expect[:, 2] = LO[2] + np.mod(x1[:, 2] - LO[2], HI[2] - LO[2])
    assert np.allclose(xn, expect, atol=1e-12)
    assert np.array_equal(cloud.cell, brute_force_all(mesh, xn))
    n_wraps = np.floor((x1[:, 2] - LO[2]) / (HI[2] - LO[2])).sum()
    assert cloud.counts["wrapped"] == n_wraps


def test_outlet_removal_and_wall_actions(mesh):
    tr = CellTracker(mesh, actions={"xmax": "outlet", "ymin": "stick", "ymax": "reflect"})
    rng = np.random.default_rng(6)
    n = 30
    kind = np.arange(n) % 3
    x0 = _inside_pts(n, 7, margin=0.05)
    x0[kind == 2, 1] = rng.uniform(0.65, 0.75, (kind == 2).sum())
    cloud = BubbleCloud.create(x0)
    tr.seed(cloud)
    step = np.zeros((n, 3))
    step[kind == 0, 0] = 1.2  # through xmax: outlet
    step[kind == 1, 1] = -1.0  # through ymin: stick
    step[kind == 2, 1] = 0.3  # through ymax: reflect (once)
    step[:, 2] = rng.uniform(-0.05, 0.05, n)
    u = step / 0.1
    xn, un, alive = tr.move(cloud, np.arange(n), x0, x0 + step, u.copy())
    assert (cloud.status[kind == 0] == REMOVED_OUTLET).all()
    assert np.allclose(xn[kind == 0, 0], HI[0])
    assert cloud.counts["removed_outlet"] == (kind == 0).sum()
    assert (cloud.status[kind == 1] == STUCK_WALL).all() and np.allclose(xn[kind == 1, 1], LO[1])
    assert np.all(un[kind == 1] == 0) and cloud.counts["stuck_wall"] == (kind == 1).sum()
    r = kind == 2
    assert (cloud.status[r] == ACTIVE).all() and cloud.counts["reflected"] == r.sum()
    assert np.allclose(xn[r, 1], 2 * HI[1] - (x0[r, 1] + step[r, 1]))  # mirrored
    assert np.allclose(un[r, 1], -u[r, 1])
    assert np.array_equal(alive, cloud.status == ACTIVE)


def test_outside_point_is_lost(mesh):
    tr = CellTracker(mesh)
    cloud = BubbleCloud.create([[2.0, 0.4, 0.1], [0.5, 0.4, 0.1]])
    assert not tr.seed(cloud)
    assert cloud.status.tolist() == [LOST, ACTIVE] and cloud.counts["lost"] == 1


def test_random_tracks_stay_consistent(mesh):
    """200 random sub-steps of 0.3 cell sizes with reflecting walls: after every step the
    tracked cell contains the bubble (agrees with the brute force)."""
    tr = CellTracker(mesh, default="reflect")
    rng = np.random.default_rng(8)
    n = 40
    cloud = BubbleCloud.create(_inside_pts(n, 9))
    tr.seed(cloud)
    h = 0.3 * np.cbrt(mesh.cell_volume.mean())
    for _ in range(200):
        idx = np.arange(n)
        xn = cloud.x + rng.normal(size=(n, 3)) * h
        cloud.x, cloud.u, alive = tr.move(cloud, idx, cloud.x, xn, np.zeros((n, 3)))
        assert alive.all()
    assert all(tr_contains(mesh, cloud.x[i], cloud.cell[i], tol=1e-7) for i in range(n))
    assert np.all((cloud.x >= LO - 1e-12) & (cloud.x <= HI + 1e-12))


def test_integrator_with_tracker_rising_bubbles():
    """Bubbles rise in quiescent liquid through a z-periodic box and leave through the top
    (outlet): all removed, each counted once; positions on the outlet plane."""
    mesh = box(4, 6, 2, lo=LO, hi=(1.0, 0.05, 0.3), periodic="z", kind="prism")
    tr = CellTracker(mesh, actions={"ymax": "outlet"})
    x0 = np.array([[0.2, 0.01, 0.1], [0.7, 0.02, 0.29995], [0.5, 0.03, 0.05]])
    cloud = BubbleCloud.create(x0, [0, 0, 0.05], d=1e-3)
    tr.seed(cloud)
    flow = Quiescent()
    for k in range(20):
        advance(cloud, flow, 0.05 * k, 0.05 * (k + 1), dt_b=2e-3, tracker=tr)
    assert (cloud.status == REMOVED_OUTLET).all() and cloud.counts["removed_outlet"] == 3
    assert np.allclose(cloud.x[:, 1], 0.05)
    assert cloud.counts["wrapped"] >= 1  # bubble 2 drifts ~0.35 mm in z (0.05 m/s, damped) across z = 0.3


def test_parallel_kernels_match_serial(monkeypatch):
    """The prange kernels (used above PARALLEL_MIN bubbles) give the serial results."""
    import ufvm.bubbles.integrate as I
    import ufvm.bubbles.interp as P
    import ufvm.bubbles.search as S
    from ufvm.analytic.flows import GaussianVortex
    from ufvm.bubbles.interp import FIELD_NAMES, MeshFieldSampler

    flow = GaussianVortex(gamma0=0.04, center=(0.5, 0.4))
    mesh = box(8, 8, 2, lo=LO, hi=HI, periodic="z", kind="prism")
    s = MeshFieldSampler(mesh, CellTracker(mesh, default="reflect"))
    s.set_level("a", 0.0, dict(zip(FIELD_NAMES, flow.fields(mesh.cell_centroid))))
    x0 = _inside_pts(64, 11, margin=0.05)
    out = []
    for pmin in (10**9, 1):
        for mod in (I, P, S):
            monkeypatch.setattr(mod, "PARALLEL_MIN", pmin)
        c = BubbleCloud.create(x0, flow.velocity(x0), d=1e-3)
        s.tracker.seed(c)
        advance(c, s, 0.0, 2e-3, dt_b=5e-4, tracker=s.tracker)
        out.append((c.x.copy(), c.u.copy(), c.cell.copy(), c.force_avg_array()))
    for a, b in zip(*out):
        assert np.array_equal(a, b)
    ca = BubbleCloud.create(np.repeat(x0[:1], 300, axis=0), flow.velocity(x0[:1]), d=1e-3)
    cb = ca.copy()
    I.advance_analytic(ca, flow, 0.0, 1e-3, dt_b=1e-4)  # 300 >= 256: parallel driver
    I._advance_analytic_ser(cb.x, cb.u, cb.d, cb.rho, cb.status, I.BubblePhysics().array(), flow.flow_id,
                            flow.params, *(lambda t: (t.a, t.b, t.c))(I.INTEGRATORS.get("rk3")), 0.0, 1e-3, 1e-4,
                            0.5, np.inf, np.zeros((300, 5, 3)), np.zeros(300, np.int64), 0.02)
    assert np.array_equal(ca.x, cb.x)


@pytest.fixture(scope="module")
def rankine_mesh():
    from pathlib import Path

    import ufvm.mesh

    path = Path(__file__).parents[2] / "meshes" / "rankine-tiny.msh"
    if not path.exists():
        pytest.skip("meshes/rankine-tiny.msh not present")
    return ufvm.mesh.load(path, periodic=[("zmin", "zmax")], cache=False)


def test_gmsh_rankine_disc_search(rankine_mesh):
    """Unstructured gmsh wedges (Fig. 4 disc, polygonal wall): walk == brute force for
    random points, z-periodic wrap, bubbles driven into the curved wall stick on it."""
    m = rankine_mesh
    R = m.bbox[1, 0]
    lz = m.bbox[1, 2]
    rng = np.random.default_rng(12)
    n = 300
    r = 0.97 * R * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * np.pi, n)
    x = np.stack([r * np.cos(th), r * np.sin(th), rng.uniform(0, lz, n)], axis=1)
    tr = CellTracker(m)
    ref = brute_force_all(m, x)
    keep = ref >= 0  # the polygonal wall cuts off slivers of the circle
    assert keep.mean() > 0.99
    c, _, ok = tr.locate(x[keep])
    assert ok.all() and np.array_equal(c, ref[keep])
    cloud = BubbleCloud.create(x[keep])
    tr.seed(cloud)
    k = cloud.n
    step = np.zeros((k, 3))
    step[:, 2] = 2.3 * lz  # wraps twice in z
    step[: k // 2, :2] = 2.5 * R * np.stack([np.cos(th[keep][: k // 2]), np.sin(th[keep][: k // 2])], axis=1)
    xn, u, alive = tr.move(cloud, np.arange(k), cloud.x.copy(), cloud.x + step, np.ones((k, 3)))
    assert (cloud.status[: k // 2] == STUCK_WALL).all() and (cloud.status[k // 2:] == ACTIVE).all()
    rw = np.hypot(xn[: k // 2, 0], xn[: k // 2, 1])
    assert np.all(rw > 0.99 * R) and np.all(rw <= R * (1 + 1e-12))
    assert np.all(u[: k // 2] == 0)
    assert np.all((xn[:, 2] >= -1e-12) & (xn[:, 2] <= lz + 1e-12))
    assert all(tr_contains(m, p, ci, tol=1e-7) for p, ci in zip(xn, cloud.cell))
