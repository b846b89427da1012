"""Coupling modes (ufvm.coupling.modes): one-way / two-way / volumetric, momentum
conservation of the reaction force, body force, Theta_l bound."""

import numpy as np
import pytest

from ufvm.bubbles.cloud import LOST, REMOVED_OUTLET, STUCK_WALL, BubbleCloud
from ufvm.bubbles.forces import FORCE_NAMES
from ufvm.coupling import COUPLING, THETA_MIN, GaussianKernel, body_force, make_coupling
from ufvm.errors import VolumeFractionError
from ufvm.mesh.generate import box


@pytest.fixture(scope="module")
def meshes():
    return {k: box(10, 10, 10, periodic="z", kind=k, jitter=0.2, seed=7) for k in ("hex", "prism", "tet")}


def _cloud(n=6, seed=0, d=0.04):
    rng = np.random.default_rng(seed)
    x = rng.random((n, 3))
    x[0] = (0.01, 0.5, 0.5)  # on the wall
    x[1] = (0.5, 0.5, 0.995)  # across the z period
    c = BubbleCloud.create(x, d=d * (1 + 0.3 * rng.random(n)), ids=np.arange(100, 100 + n))
    c.set_force_avg(rng.normal(size=(n, 5, 3)) * 1e-6)
    return c


def test_registry():
    assert COUPLING.names() == ["one-way", "two-way", "volumetric"]
    with pytest.raises(KeyError, match="did you mean 'two-way'"):
        COUPLING.get("two_way")


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_modes_fields(meshes, kind):
    m = meshes[kind]
    cloud = _cloud()
    K = GaussianKernel(m)
    one = make_coupling("one-way", m, kernel=K).evaluate(cloud)
    assert np.all(one.theta == 1.0) and np.all(one.f == 0.0)
    two = make_coupling("two-way", m, kernel=K).evaluate(cloud)
    assert np.all(two.theta == 1.0)
    vol = make_coupling("volumetric", m, kernel=K).evaluate(cloud)
    assert np.array_equal(vol.f, two.f)
    # displaced volume (A.11) and momentum conservation of eq. 13
    assert abs(vol.displaced_volume - cloud.volume.sum()) <= 1e-12 * cloud.volume.sum()
    R = cloud.reaction().sum(axis=0)
    assert np.allclose(m.cell_volume @ vol.f, R, rtol=0, atol=1e-13 * np.abs(R).max())
    assert np.allclose(vol.total_force, R, rtol=0, atol=1e-13 * np.abs(R).max())
    # the reaction is -(F_P + F_D + F_L + F_AM): gravity does not act on the liquid
    fa = cloud.force_avg_array()
    assert np.allclose(R, -fa[:, 1:, :].sum(axis=(0, 1)))
    # the one-call theta()/force_density() agree with evaluate()
    mode = make_coupling("volumetric", m, kernel=K)
    assert np.allclose(mode.theta(cloud), vol.theta, atol=1e-15)
    assert np.allclose(mode.force_density(cloud), vol.f, atol=1e-20)
    assert 0.9 < vol.theta_min < 1.0


def test_removed_bubble_returns_its_force_but_no_volume(meshes):
    m = meshes["hex"]
    cloud = _cloud()
    cloud.status[2] = REMOVED_OUTLET  # left during the last advance: force_avg still set
    out = make_coupling("volumetric", m).evaluate(cloud)
    act = cloud.active
    assert abs(out.displaced_volume - cloud.volume[act].sum()) <= 1e-12 * cloud.volume.sum()
    R = cloud.reaction().sum(axis=0)
    assert np.allclose(out.total_force, R, rtol=0, atol=1e-13 * np.abs(R).max())
    # a bubble gone before the last advance has a zero average and is not used
    cloud.force_avg = {k: np.where((np.arange(cloud.n) == 2)[:, None], 0.0, v) for k, v in cloud.force_avg.items()}
    out2 = make_coupling("two-way", m).evaluate(cloud)
    assert 2 not in out2.weights_force.rows


def test_separate_positions_for_theta_and_force(meshes):
    m = meshes["tet"]
    cloud = _cloud()
    mode = make_coupling("volumetric", m)
    xa = cloud.x.copy()
    xb = xa + 0.02
    xb[1, 2] = 0.01  # wrapped through z
    xm = mode.kernel.midpoint(xa, xb)
    out = mode.evaluate(cloud, x_theta=xb, x_force=xm)
    R = cloud.reaction().sum(axis=0)
    assert np.allclose(out.total_force, R, rtol=0, atol=1e-13 * np.abs(R).max())
    assert abs(out.displaced_volume - cloud.volume.sum()) <= 1e-12 * cloud.volume.sum()
    assert np.allclose(out.weights_force.x[1], [xa[1, 0] + 0.01, xa[1, 1] + 0.01, 0.0025], atol=1e-12)
    ref = make_coupling("volumetric", m).evaluate(cloud)
    assert not np.allclose(out.theta, ref.theta)


def test_body_force(meshes):
    m = meshes["hex"]
    cloud = _cloud()
    g = np.array([0.0, -9.81, 0.0])
    out = make_coupling("volumetric", m).evaluate(cloud)
    b = body_force(m, out.theta, out.f, 1000.0, g)
    # -(1 - Theta) rho_l g + f; integrated: buoyancy of the bubbles + total reaction
    tot = m.cell_volume @ b
    assert np.allclose(tot, -1000.0 * cloud.volume.sum() * g + out.total_force, rtol=1e-12)
    assert np.allclose(body_force(m, np.ones(m.n_cells), np.zeros((m.n_cells, 3)), 1000.0, g), 0.0)
    with pytest.raises(ValueError):
        body_force(m, out.theta[:-1], out.f, 1000.0, g)


def test_terminal_bubble_in_quiescent_liquid(meshes):
    """Bubble at terminal velocity (F_G + F_P + F_D = 0) in liquid at rest (grad p = 0):
    two-way gives f = -(F_P + F_D) = F_G (only the gas weight); volumetric adds the
    displaced-liquid buoyancy -Theta_b rho_l g (the mixture is lighter)."""
    m = meshes["prism"]
    g = np.array([0.0, -9.81, 0.0])
    d, rho_b, rho_l = 0.05, 1.2, 1000.0
    vb = np.pi * d**3 / 6
    cloud = BubbleCloud.create([[0.5, 0.5, 0.5]], d=d, rho=rho_b)
    fa = np.zeros((1, 5, 3))
    fa[0, 0] = rho_b * vb * g  # gravity
    fa[0, 1] = -vb * rho_l * g  # pressure (hydrostatic part)
    fa[0, 2] = -(fa[0, 0] + fa[0, 1])  # drag balances
    cloud.set_force_avg(fa)
    for name, expect in (("two-way", rho_b * vb * g), ("volumetric", (rho_b - rho_l) * vb * g)):
        out = make_coupling(name, m).evaluate(cloud)
        b = body_force(m, out.theta, out.f, rho_l, g)
        assert np.allclose(m.cell_volume @ b, expect, rtol=1e-12)


def test_theta_below_bound_names_bubble(meshes):
    m = meshes["hex"]
    cloud = BubbleCloud.create([[0.5, 0.5, 0.5], [0.2, 0.3, 0.4]], d=[0.3, 0.01], ids=[42, 7])
    mode = make_coupling("volumetric", m)
    assert mode.theta_min == THETA_MIN == 0.5
    with pytest.raises(VolumeFractionError) as ei:
        mode.evaluate(cloud, step=12, time=0.5)
    e = ei.value
    msg = str(e)
    assert "bubble id 42" in msg and "bubble id 7" not in msg and "theta_min = 0.5" in msg
    assert e.bubble_ids == [42] and e.quantity == "theta_l" and e.value < 0.5 and e.step == 12
    assert e.exit_code == 5
    # the bound is configurable; 0 disables it, a clip is applied after the check
    th = make_coupling("volumetric", m, theta_min=0.0).theta(cloud)
    assert th.min() < 0.5
    thc = make_coupling("volumetric", m, theta_min=0.0, theta_clip=0.6).theta(cloud)
    assert thc.min() == 0.6
    # two-way ignores the bubble volume
    assert np.all(make_coupling("two-way", m).theta(cloud) == 1.0)


def test_empty_cloud(meshes):
    m = meshes["hex"]
    cloud = BubbleCloud.create(np.zeros((0, 3)))
    out = make_coupling("volumetric", m).evaluate(cloud)
    assert np.all(out.theta == 1.0) and np.all(out.f == 0.0)
    assert set(FORCE_NAMES) == set(cloud.force_avg)


def test_snapshot_midpoint_matched_by_id(meshes):
    m = meshes["hex"]
    cloud = _cloud()
    mode = make_coupling("two-way", m)
    snap = mode.snapshot(cloud)
    cloud.x[:] += 0.01
    cloud.x[1, 2] = 0.004  # wrapped through z (was 0.995)
    # an injected bubble appended after the snapshot keeps its own position
    new = BubbleCloud.create([[0.3, 0.3, 0.3]], d=0.04, ids=[999])
    for k in ("x", "u", "d", "rho", "cell", "status", "id"):
        setattr(cloud, k, np.concatenate([getattr(cloud, k), getattr(new, k)]))
    cloud.force_avg = {k: np.concatenate([v, np.ones((1, 3)) * 1e-6]) for k, v in cloud.force_avg.items()}
    xm = mode.mid_positions(cloud, snap)
    assert np.allclose(xm[0], snap[1][0] + 0.005)
    assert np.allclose(xm[1], [snap[1][1, 0] + 0.005, snap[1][1, 1] + 0.005, 0.9995])
    assert np.allclose(xm[-1], [0.3, 0.3, 0.3])
    out = mode.evaluate(cloud, start=snap)
    assert np.allclose(out.weights_force.x, xm[out.weights_force.rows])
    R = cloud.reaction().sum(axis=0)
    assert np.allclose(out.total_force, R, rtol=0, atol=1e-13 * np.abs(R).max())


@pytest.mark.parametrize("kind", ["hex", "tet"])
def test_a5_source_integrates_to_zero(meshes, kind):
    """The A.5 source V (rho^{n+3/2} - rho^{n+1/2}) / dt sums to zero over the domain when
    the bubbles move (near walls, across the period): the Poisson problem with walls and
    periodic faces only stays solvable."""
    m = meshes[kind]
    cloud = _cloud()
    mode = make_coupling("volumetric", m)
    th_old = mode.theta(cloud)
    cloud.x[:] += np.array([-0.03, 0.02, 0.04])  # bubble 0 pushed against the wall, 1 wraps
    th_new = mode.theta(cloud)
    src = m.cell_volume * 1000.0 * (th_new - th_old)
    assert np.abs(src).max() > 1e-4 * 1000 * cloud.volume.max()
    assert abs(src.sum()) < 1e-12 * 1000.0 * cloud.volume.sum()


def test_stuck_bubbles_keep_their_volume_lost_ones_do_not(meshes):
    m = meshes["hex"]
    cloud = _cloud()
    cloud.status[0] = STUCK_WALL  # on the wall: still displaces liquid
    cloud.status[3] = LOST
    out = make_coupling("volumetric", m).evaluate(cloud)
    keep = np.ones(cloud.n, bool)
    keep[3] = False
    assert abs(out.displaced_volume - cloud.volume[keep].sum()) <= 1e-12 * cloud.volume.sum()
