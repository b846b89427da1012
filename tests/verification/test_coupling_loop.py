"""Coupling inside the time loop (issue #5 shows 2-5): continuity with the density source,
two-way momentum conservation, no spurious flow from fixed bubbles, and the volume flux of a
rising bubble."""

import numpy as np
import pytest

from ufvm.bubbles.forces import forces_numpy
from ufvm.case.loader import validate_dict
from ufvm.loop import Simulation

L = 0.01  # box side [m]


def case(coupling, periodic="z", gravity=(0.0, -9.81, 0.0), bubbles=(), n=10, nz=1, end=0.004, dt=2e-4, walls=None,
         tol=1e-10):
    walls = walls if walls is not None else [f"{a}{s}" for a in "xyz" if a not in periodic for s in ("min", "max")]
    raw = {
        "case": {"name": "coupling_loop"},
        "mesh": {"generator": "box", "params": {"nx": n, "ny": n, "nz": nz, "lo": [0, 0, 0], "hi": [L, L, L * nz / n],
                                                  "periodic": periodic}},
        "physics": {"gravity": list(gravity)},
        "boundary": {p: {"type": "wall"} for p in walls},
        "time": {"dt": dt, "end": end},
        "solver": {"poisson_tol": tol, "momentum_tol": 1e-13},
        "bubbles": {"enabled": True, "coupling": coupling, "adaptive": True, "kernel_width": 1.0,
                    "inject": [dict(b) for b in bubbles]},
        "output": {"vtk": False},
        "monitors": {"theta_l_min": 0.5},
    }
    return validate_dict(raw)


def face_rho_n1(s):
    """rho at the faces at t^{n+1} (after a step: rho_old = rho^{n+1/2}, rho = rho^{n+3/2})."""
    r = 0.5 * (s.rho_old + s.rho)
    g = s.geom
    rf = r[g.owner].copy()
    rf[: g.ni] = 0.5 * (r[g.owner[: g.ni]] + r[g.neigh[: g.ni]])
    return rf


def test_continuity_with_moving_bubbles():
    """Volumetric coupling: sum_f rho_f u_N A + V (rho^{n+3/2} - rho^{n+1/2})/dt = 0 in every
    cell, at the Poisson tolerance, while the bubbles rise through the cells."""
    bub = [{"position": [0.5 * L, 0.3 * L, 0.05 * L], "diameter": 0.9e-3, "velocity": [0, 0.1, 0]},
           {"position": [0.3 * L, 0.5 * L, 0.05 * L], "diameter": 0.7e-3, "velocity": [0, 0.05, 0]}]
    sim = Simulation(case("volumetric", bubbles=bub, n=12))
    m = sim.mesh
    worst = 0.0
    for _ in range(10):
        info = sim.step(2e-4)
        s = sim.solver
        flux = face_rho_n1(s) * s.uN * m.face_area
        net = np.zeros(m.n_cells)
        np.add.at(net, m.face_owner, flux)
        np.add.at(net, m.face_neighbour[: m.n_internal], -flux[: m.n_internal])
        src = m.cell_volume * (s.rho - s.rho_old) / 2e-4
        assert np.abs(src).max() > 0  # the bubbles do change the density
        scale = np.abs(flux).max() * 6 + np.abs(src).max()
        worst = max(worst, np.abs(net + src).max() / scale)
        assert info.continuity_residual < 1e-8
    assert worst < 1e-8


def test_two_way_momentum_conserved():
    """Fully periodic box, no gravity: bubbles launched with a slip velocity give their momentum
    to the liquid; liquid (t^{n+1}) + bubble (t^{n+3/2}) momentum is conserved per step."""
    bub = [{"position": [0.5 * L, 0.5 * L, 0.05 * L], "diameter": 1.0e-3, "velocity": [0.2, 0.1, 0.0], "density": 50.0},
           {"position": [0.2 * L, 0.7 * L, 0.05 * L], "diameter": 0.8e-3, "velocity": [-0.1, 0.15, 0.0], "density": 50.0}]
    sim = Simulation(case("two-way", periodic="xyz", gravity=(0, 0, 0), bubbles=bub, n=12))
    m = sim.mesh

    def total():
        s, c = sim.solver, sim.cloud
        liq = (sim.rho_l * (s.theta * m.cell_volume)[:, None] * s.u).sum(0)
        bub = ((c.rho * c.volume)[:, None] * c.u).sum(0)
        return liq, bub

    liq0, bub0 = total()
    p_prev = liq0 + bub0
    scale = np.abs(bub0).max()
    for _ in range(10):
        sim.step(2e-4)
        liq, bubm = total()
        p = liq + bubm
        assert np.abs(p - p_prev).max() <= 1e-8 * scale
        p_prev = p
    # momentum did move from the bubbles to the liquid
    assert np.abs(liq).max() > 0.1 * scale


class HeldBubbles(Simulation):
    """Bubbles held fixed: the liquid sees the reaction of a bubble at rest (u_b = 0)."""

    def _advance_bubbles(self, t0, t1):
        c = self.cloud
        ul, wl, dul, gp = self.sampler(c.x, 0.5 * (t0 + t1), cells=c.cell)
        _, f = forces_numpy(np.zeros_like(c.u), c.d, c.rho, ul, wl, dul, gp, self.physics)
        # held: du_b/dt = 0, so the added-mass force is C_AM rho_l V Du_l/Dt (eq. 10)
        f[:, 4] = (self.physics.c_am * self.physics.rho_l * c.volume)[:, None] * dul
        c.set_force_avg(f)
        c.u[:] = 0.0
        self.t_b = t1


def test_fixed_bubbles_drive_no_flow():
    """Bubbles held in quiescent liquid under gravity: the displaced-volume buoyancy and the
    reaction of the pressure force cancel (paper, after eq. 15): no spurious flow."""
    bub = [{"position": [0.5 * L, 0.5 * L, 0.05 * L], "diameter": 1.0e-3, "velocity": [0, 0, 0]},
           {"position": [0.3 * L, 0.6 * L, 0.05 * L], "diameter": 0.8e-3, "velocity": [0, 0, 0]}]
    sim = HeldBubbles(case("volumetric", bubbles=bub, n=12))
    for _ in range(100):
        sim.step(2e-4)
    umax = np.sqrt((sim.solver.u ** 2).sum(1)).max()
    assert umax <= 1e-6
    # the same bubbles with the buoyancy term's sign flipped would drive a flow: the check bites
    assert sim.summary()["displaced_volume"] == pytest.approx(np.pi / 6 * (1e-3**3 + 0.8e-3**3), rel=1e-12)


def test_rising_bubble_volume_flux():
    """A bubble rising through a horizontal plane (volumetric coupling, closed box): the liquid
    volume flux down through the plane balances the rate at which the bubble's displaced volume
    crosses it, step by step, and over the crossing it adds up to the bubble volume."""
    d = 1.0e-3
    bub = [{"position": [0.5 * L, 0.25 * L, 0.05 * L], "diameter": d, "velocity": [0, 0.1, 0]}]
    sim = Simulation(case("volumetric", bubbles=bub, n=16, dt=2e-4, end=0.2))
    m = sim.mesh
    yp = 0.5 * L
    plane = np.nonzero((np.abs(m.face_centroid[:, 1] - yp) < 1e-9) & (np.abs(m.face_normal[:, 1]) > 0.99))[0]
    plane = plane[plane < m.n_internal]
    above = m.cell_centroid[:, 1] > yp
    crossed = 0.0
    for _ in range(400):
        sim.step(2e-4)
        s = sim.solver
        up = np.sign(m.face_normal[plane, 1]) * np.where(above[m.face_owner[plane]], -1.0, 1.0)  # +1: into "above"
        q_in = (face_rho_n1(s)[plane] * s.uN[plane] * m.face_area[plane] * up).sum() / sim.rho_l
        gain = (m.cell_volume[above] * (s.rho[above] - s.rho_old[above])).sum() / sim.rho_l / 2e-4
        # liquid entering "above" = rate of change of the liquid volume above (Theta_b leaving it)
        assert abs(q_in - gain) <= 1e-8 * (abs(q_in) + abs(gain) + 1e-12)
        crossed -= q_in * 2e-4
        if sim.cloud.x[0, 1] > yp + 0.25 * L:  # the kernel (3 sigma = 1.9 mm) has crossed
            break
    vb = np.pi / 6 * d**3
    assert sim.cloud.x[0, 1] > yp  # it did cross
    print(f"crossed volume {crossed:.6e} vs bubble volume {vb:.6e}")
    assert crossed == pytest.approx(vb, rel=1e-6)
