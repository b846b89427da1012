"""Body-force-driven plane Poiseuille flow (hex channel, periodic in x): the steady discrete
solution converges to the exact parabola at second order.

Not here (see docs/decisions.md "Walls on skewed cells"): the same channel on box prisms and
the Hagen-Poiseuille tet pipe (meshes/tet_pipe.py), where the wall-adjacent pressure-velocity
coupling is unstable on the finer levels."""

import numpy as np
import pytest

from ufvm.flow import FlowSolver
from ufvm.flow.verification import observed_orders
from ufvm.mesh.generate import box



def _steady(s, dt, nsteps, G_vec):
    for _ in range(nsteps):
        info = s.step(dt, body_force=G_vec)
    return info


@pytest.mark.parametrize("kind", ["hex"])
def test_plane_poiseuille_second_order(kind):
    mu, G, H = 1.0, 8.0, 1.0  # u_max = G H^2 / (8 mu) = 1
    errs = []
    Ns = (6, 12, 24)
    for N in Ns:
        m = box(3, N, 1, (0, 0, 0), (1.0, H, 1.0 / N), periodic="xz", kind=kind)
        s = FlowSolver(m, 1.0, mu, {"ymin": "wall", "ymax": "wall"})
        s.set_initial("poiseuille", G=G, mu=mu, y0=0.0, y1=H)
        info = _steady(s, 0.02, 150, (G, 0.0, 0.0))
        y = m.cell_centroid[:, 1]
        ue = G / (2 * mu) * y * (H - y)
        errs.append(float(np.sqrt(np.sum((s.u[:, 0] - ue) ** 2 * m.cell_volume) / m.volume)))
        assert np.abs(s.u[:, 1:]).max() < 1e-8 * max(1.0, errs[-1] * 1e8)
    orders = observed_orders([1 / N for N in Ns], errs)
    print(f"plane Poiseuille {kind}: L2 errors {errs}, orders {orders}")
    assert np.all(orders >= 1.8)
