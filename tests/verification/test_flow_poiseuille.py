"""Body-force-driven plane Poiseuille flow (channel periodic in x) on hex and box prisms, and
Hagen-Poiseuille flow in a tet-meshed pipe periodic along its axis: the steady discrete
solutions converge to the exact profiles at second order (docs/decisions.md "face velocity
on skewed cells", "non-orthogonal correction at walls")."""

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
    """Box prisms (each square of an N x N grid split in two), u_max = 1.  The wall faces make
    these cells non-orthogonal (the owner centroid is off the wall normal), so the default face
    velocity is "relaxed" (strain-time memory): errors 1.63e-2, 4.07e-3, 1.02e-3 (orders 2.00,
    2.00), spurious wall-normal velocity 1.1e-3, 1.7e-4, 3.4e-5.  Measured with increment: 1.01e-2,
    2.01e-3, 4.65e-4 (2.33, 2.11), wall-normal 5.5e-3, 7.9e-4, 1.1e-4.  With the compact face
    velocity the steady state has no pressure stabilisation: errors 0.24, 0.25, 0.19."""
    mu, G, H = 1.0, 8.0, 1.0
    errs, uy = [], []
    Ns = (6, 12, 24)
    for N in Ns:
        m = box(N, N, 1, (0, 0, 0), (1.0, H, 1.0 / N), periodic="xz", kind="prism")
        s = FlowSolver(m, 1.0, mu, {"ymin": "wall", "ymax": "wall"})
        assert s.face_interp == "relaxed"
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


def test_plane_poiseuille_prisms_relaxed_face_velocity():
    """The relaxed face velocity keeps a dt-independent Rhie-Chow offset at steady state (the
    compact one has none): box-prism channel second order.  Measured (tau = 0.1): 1.26e-2,
    3.10e-3, 7.81e-4 (orders 2.03, 1.99)."""
    mu, G, H = 1.0, 8.0, 1.0
    errs = []
    Ns = (6, 12, 24)
    for N in Ns:
        m = box(N, N, 1, (0, 0, 0), (1.0, H, 1.0 / N), periodic="xz", kind="prism")
        s = FlowSolver(m, 1.0, mu, {"ymin": "wall", "ymax": "wall"}, face_interp="relaxed", face_tau=0.1)
        s.set_initial("poiseuille", G=G, mu=mu, y0=0.0, y1=H)
        _steady(s, 0.02, 200, (G, 0.0, 0.0))
        y = m.cell_centroid[:, 1]
        ue = G / (2 * mu) * y * (H - y)
        errs.append(float(np.sqrt(np.sum((s.u[:, 0] - ue) ** 2 * m.cell_volume) / m.volume)))
    orders = observed_orders([1 / N for N in Ns], errs)
    print(f"plane Poiseuille box prisms, relaxed: L2 errors {errs}, orders {orders}")
    assert np.all(orders >= 1.8)


def test_hagen_poiseuille_tet_pipe_second_order(tmp_path):
    """Hagen-Poiseuille flow in the tet-meshed pipe (meshes/tet_pipe.py: R = 0.5, L = 1,
    Delaunay tetrahedra, periodic along the axis, driven by a body force; u_max = 1) with the
    default solver (nonorth = "corrected", relaxed face velocity).  Measured: L2 errors
    2.53e-2, 9.93e-3, 4.93e-3 for N = 4, 6, 8 cells across the diameter (orders 3.19, 3.03 in
    h = (V/n)^(1/3); with increment 3.60e-2, 1.84e-2, 1.00e-2, orders 2.30, 2.63), steady after
    4 viscous times.  With nonorth = "reconstruct" every level
    blows up at dt = 0.01 (docs/decisions.md "non-orthogonal correction at walls")."""
    from ufvm.mesh import load
    from ufvm.mesh.library import tet_pipe as TP

    mu, R = 1.0, TP.R
    G = 4 * mu / R**2
    errs, hs, drift = [], [], []
    for N in (4, 6, 8):
        m = load(TP.build(str(N), tmp_path / f"pipe{N}.msh"), periodic=TP.PERIODIC, cache=False)
        s = FlowSolver(m, 1.0, mu, {"wall": "wall"})
        assert s.nonorth == "corrected" and s.face_interp == "relaxed"
        ue = G / (4 * mu) * (R**2 - m.cell_centroid[:, 1] ** 2 - m.cell_centroid[:, 2] ** 2)
        s.set_initial(lambda x: (np.column_stack([G / (4 * mu) * (R**2 - x[:, 1] ** 2 - x[:, 2] ** 2),
                                                  0 * x[:, 0], 0 * x[:, 0]]), None))
        _steady(s, 0.01, 75, (G, 0.0, 0.0))
        u75 = s.u.copy()
        _steady(s, 0.01, 25, (G, 0.0, 0.0))
        drift.append(float(np.abs(s.u - u75).max()))
        errs.append(float(np.sqrt(np.sum((s.u[:, 0] - ue) ** 2 * m.cell_volume) / m.volume)))
        hs.append(float((m.volume / m.n_cells) ** (1 / 3)))
    orders = observed_orders(hs, errs)
    print(f"Hagen-Poiseuille tet pipe: L2 errors {errs}, orders {orders}, change over the last 25 steps {drift}")
    assert np.all(orders >= 1.8)
    assert max(drift) < 1e-3 * 1.0  # steady (u_max = 1)
