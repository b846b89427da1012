"""Body-force-driven plane Poiseuille flow (channel periodic in x): the steady discrete
solution converges to the exact parabola at second order, on hex and on box prisms.

Not here (see docs/decisions.md "Walls on skewed cells" and "face velocity on skewed cells"):
prisms stretched along the wall (aspect 8: blow-up at N = 24) and the Hagen-Poiseuille tet
pipe (meshes/tet_pipe.py), unstable at dt = 0.01 and inconsistent at smaller dt."""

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


def test_plane_poiseuille_prisms_second_order():
    """Box prisms (each square of an N x N grid split in two), u_max = 1.  Measured with the
    default face velocity on these skewed cells (increment): errors 1.01e-2, 2.01e-3, 4.65e-4
    (orders 2.33, 2.11), spurious wall-normal velocity 5.5e-3, 7.9e-4, 1.1e-4.  With the compact
    face velocity the steady state has no pressure stabilisation: errors 0.24, 0.25, 0.19."""
    mu, G, H = 1.0, 8.0, 1.0
    errs, uy = [], []
    Ns = (6, 12, 24)
    for N in Ns:
        m = box(N, N, 1, (0, 0, 0), (1.0, H, 1.0 / N), periodic="xz", kind="prism")
        s = FlowSolver(m, 1.0, mu, {"ymin": "wall", "ymax": "wall"})
        assert s.face_interp == "increment"
        s.set_initial("poiseuille", G=G, mu=mu, y0=0.0, y1=H)
        _steady(s, 0.02, 200, (G, 0.0, 0.0))
        y = m.cell_centroid[:, 1]
        ue = G / (2 * mu) * y * (H - y)
        errs.append(float(np.sqrt(np.sum((s.u[:, 0] - ue) ** 2 * m.cell_volume) / m.volume)))
        uy.append(float(np.abs(s.u[:, 1:]).max()))
    orders = observed_orders([1 / N for N in Ns], errs)
    print(f"plane Poiseuille box prisms: L2 errors {errs}, orders {orders}, max |u_y,z| {uy}")
    assert np.all(orders >= 1.8)
    assert np.all(np.diff(uy) < 0) and uy[-1] < 1e-3
