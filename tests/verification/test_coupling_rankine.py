"""Reaction force of a bubble in the analytic Rankine vortex (section III.B) distributed by
the kernel: conservation to round-off and convergence with sigma / h
(ufvm.coupling.verify)."""

import numpy as np

from ufvm import constants as C
from ufvm.analytic.flows import RankineVortex
from ufvm.bubbles.forces import BubblePhysics, forces_numpy
from ufvm.coupling.verify import local_box, rankine_reaction_check, rankine_reaction_study
from ufvm.mesh.generate import box


def test_rankine_reaction_converges_with_resolution():
    rows = rankine_reaction_study(sigma=2 * C.RANKINE_D_B, cells_per_sigma=(1.0, 2.0), kind="hex")
    for r in rows:
        assert r["total_error"] < 1e-13  # sum V f = -F_b: momentum conservation
        assert r["torque_error"] < 1e-4
        assert r["l2_error"] < 1e-2
    # measured: |m1|/sigma 3.1e-3 at sigma = h, 5.0e-4 at sigma = 2h (uniform hex)
    assert rows[0]["centroid_error"] < 5e-3
    assert rows[1]["centroid_error"] < rows[0]["centroid_error"] / 3
    # the analytic reaction is -(F_P + F_D + F_L + F_AM) at the exact fields
    flow = RankineVortex()
    x = rows[0]["x_b"][None]
    ul, wl, dul, gp = flow.fields(x)
    _, f = forces_numpy(ul, C.RANKINE_D_B, C.RANKINE_RHO_B, ul, wl, dul, gp, BubblePhysics())
    assert np.allclose(rows[0]["reaction"], -f[0, 1:].sum(axis=0), rtol=1e-12)
    assert np.isclose(np.hypot(*rows[0]["x_b"][:2]), 0.95 * C.RANKINE_RC)


def test_rankine_reaction_jittered_tet_and_slip():
    sigma = 2 * C.RANKINE_D_B
    flow = RankineVortex()
    x_b = flow.point(0.95 * flow.rc, 0.0, 0.0)
    m = local_box(x_b, sigma, 0.75, kind="tet", jitter=0.2)
    r0 = rankine_reaction_check(m, flow=flow, x_b=x_b, width=sigma, unit="m")
    r1 = rankine_reaction_check(m, flow=flow, x_b=x_b, width=sigma, unit="m", slip=(0.0, 0.05, 0.0))
    for r in (r0, r1):
        assert r["total_error"] < 1e-13
        assert r["centroid_error"] < 0.03 and r["torque_error"] < 1e-3
    assert np.abs(r1["forces"][2]).max() > 0  # slip: drag present
    # kernel width in cells on a fixed mesh: wider kernels have a smaller symmetry error
    rw = [rankine_reaction_check(m, flow=flow, x_b=x_b, width=w, unit="cells") for w in (0.75, 2.0)]
    assert rw[1]["centroid_error"] < rw[0]["centroid_error"]


def test_rankine_torque_image_aware_on_periodic_mesh():
    """z-periodic mesh: the image-aware torque (via the kernel first moment) equals the
    direct cell sum (z images do not change the x-y arms)."""
    flow = RankineVortex()
    x_b = flow.point(0.95 * flow.rc, 0.0, 0.0)
    h = 1e-4
    m = box(12, 12, 4, lo=(x_b[0] - 6.3 * h, -5.8 * h, -2 * h), hi=(x_b[0] + 5.7 * h, 6.2 * h, 2 * h),
            periodic="z", kind="hex")
    r = rankine_reaction_check(m, flow=flow, x_b=x_b + [0, 0, 1.9 * h], width=1.2, unit="cells")
    assert r["total_error"] < 1e-13
    assert m.periodic
    # direct sum on the periodic mesh
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.coupling import make_coupling

    cloud = BubbleCloud.create(r["x_b"][None], d=C.RANKINE_D_B, rho=C.RANKINE_RHO_B)
    cloud.set_force_avg(r["forces"][None])
    out = make_coupling("two-way", m, width=1.2, unit="cells").evaluate(cloud)
    rel = m.cell_centroid - [flow.center[0], flow.center[1], 0.0]
    rel[:, 2] = 0
    direct = (m.cell_volume[:, None] * np.cross(rel, out.f)).sum(axis=0)
    assert np.allclose(direct[2], r["torque_mesh"][2], rtol=1e-10, atol=1e-30)


def test_rankine_reaction_on_the_rankine_disc_mesh():
    """The shipped rankine-tiny mesh (prisms, 59^2 x 2, periodic z shorter than the kernel):
    conservation to round-off; the symmetry (centroid) and L2 errors fall with sigma / h."""
    from pathlib import Path

    import pytest

    from ufvm.mesh import import_msh

    path = Path(__file__).resolve().parents[2] / "meshes" / "rankine-tiny.msh"
    if not path.exists():
        pytest.skip("meshes/rankine-tiny.msh not present")
    m = import_msh(path, periodic=[("zmin", "zmax")])
    r1 = rankine_reaction_check(m, width=1.0, unit="cells", mode="volumetric")
    r2 = rankine_reaction_check(m, width=2.0, unit="cells", mode="volumetric")
    for r in (r1, r2):
        assert r["total_error"] < 1e-13
        assert r["torque_error"] < 1e-4
    # measured: centroid 8.5e-3 -> 7.0e-4, L2 9.6e-4 -> 6.3e-5
    assert r1["centroid_error"] < 1.5e-2 and r2["centroid_error"] < r1["centroid_error"] / 4
    assert r1["l2_error"] < 3e-3 and r2["l2_error"] < r1["l2_error"] / 4
