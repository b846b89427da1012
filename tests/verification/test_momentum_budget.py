"""Momentum conservation of the coupled liquid + bubbles (issue #16): the budget of
ufvm.diagnostics.momentum in summary.json closes to round-off in a periodic box for two-way and
volumetric coupling on hex and tet meshes, with and without gravity, bubbles crossing the
periodic faces; the viscous transpose flux telescopes and stays second order."""

import numpy as np
import pytest

from ufvm.case.loader import validate_dict
from ufvm.loop import Simulation

L = 0.01  # box side [m]

BUBBLES = [
    # one starts next to the x = L face moving out of it: it crosses the periodic faces
    {"position": [0.93 * L, 0.5 * L, 0.5], "diameter": 1.0e-3, "velocity": [0.4, 0.1, 0.0], "density": 50.0},
    {"position": [0.2 * L, 0.9 * L, 0.5], "diameter": 0.8e-3, "velocity": [-0.1, 0.35, 0.0], "density": 50.0},
    {"position": [0.6 * L, 0.2 * L, 0.5], "diameter": 0.9e-3, "velocity": [0.05, -0.3, 0.0], "density": 50.0},
]


def box_case(coupling, kind="hex", gravity=(0.0, 0.0, 0.0), n=10, walls=(), **solver):
    nz = 1 if kind == "hex" else 3
    hz = L * nz / n
    bub = [dict(b, position=[b["position"][0], b["position"][1], 0.5 * hz]) for b in BUBBLES]
    periodic = "".join(a for a in "xyz" if not any(w.startswith(a) for w in walls))
    raw = {
        "case": {"name": "momentum_budget"},
        "mesh": {"generator": "box", "params": {"nx": n, "ny": n, "nz": nz, "lo": [0, 0, 0], "hi": [L, L, hz],
                                                  "periodic": periodic, "kind": kind}},
        "physics": {"gravity": list(gravity)},
        "boundary": {w: {"type": "wall"} for w in walls},
        "time": {"dt": 2e-4, "end": 1.0},
        "solver": {"poisson_tol": 1e-12, "momentum_tol": 1e-13, **solver},
        "bubbles": {"enabled": True, "coupling": coupling, "adaptive": True, "kernel_width": 1.0,
                    "inject": bub},
        "output": {"vtk": False},
        "monitors": {"theta_l_min": 0.3},
    }
    return validate_dict(raw)


def run(case, steps):
    sim = Simulation(case)
    p0 = np.abs(sim.budget.bubbles()).max()
    for _ in range(steps):
        sim.step(2e-4)
    return sim, sim.summary(), p0


@pytest.mark.parametrize("kind", ["hex", "tet"])
@pytest.mark.parametrize("coupling", ["two-way", "volumetric"])
def test_periodic_box_conserves_momentum(coupling, kind):
    """g = 0, no wall: liquid (t^{n+1}) + bubble (t^{n+3/2}) momentum constant to 1e-10 of the
    initial bubble momentum over 200 steps (measured 4e-15 - 1e-12), a bubble wrapped through
    the periodic faces, and momentum did move to the liquid."""
    sim, summ, p0 = run(box_case(coupling, kind), 200)
    b = summ["momentum_budget"]
    assert sim.cloud.counts["wrapped"] >= 1
    drift = np.abs(np.array(b["total"]) - np.array(b["initial_total"])).max()
    assert drift <= 1e-10 * p0
    assert b["relative_residual"] <= 1e-10
    assert np.abs(b["liquid"]).max() > 0.1 * p0  # the bubbles gave the liquid their momentum
    # summary.json's liquid momentum is the solver's own conserved one (t^{n+1} density)
    assert summ["liquid_momentum"] == b["liquid"]
    assert np.allclose(summ["liquid_momentum"], sim.solver.liquid_momentum(), rtol=0, atol=0)


@pytest.mark.parametrize("kind", ["hex", "tet"])
@pytest.mark.parametrize("coupling", ["two-way", "volumetric"])
def test_periodic_box_with_gravity_budget_closes(coupling, kind):
    """With gravity the total changes by the external impulse (the bubbles' weight; for
    volumetric also the displaced-volume buoyancy of the liquid): residual <= 1e-10 of it."""
    sim, summ, p0 = run(box_case(coupling, kind, gravity=(0.0, -9.81, 0.0)), 200)
    b = summ["momentum_budget"]
    imp = b["impulses"]
    ext = np.sum([np.array(v) for v in imp.values()], axis=0)
    assert abs(imp["gravity_bubbles"][1]) > 0
    assert (abs(imp["buoyancy_liquid"][1]) > 0) == (coupling == "volumetric")
    assert np.abs(ext).max() > p0  # the external impulse is not negligible
    res = np.array(b["residual"])
    assert np.abs(res).max() <= 1e-10 * np.abs(ext).max()


def test_a6_imbalance_on_tets_is_what_the_budget_reports():
    """The paper's A.6 gradient does not telescope on tets: the budget's residual is then its
    interior pressure imbalance (pressure_interior), which a6_conservative removes."""
    _, summ, p0 = run(box_case("two-way", "tet", pressure_gradient="a6"), 60)
    b = summ["momentum_budget"]
    res, pint = np.array(b["residual"]), np.array(b["pressure_interior"])
    assert np.abs(res).max() > 1e-6 * p0  # not conserved
    assert np.abs(res - pint).max() <= 1e-10 * p0  # and the budget names the cause


def test_one_way_budget_lists_the_reaction_it_keeps():
    """One-way coupling hands no reaction back: the budget books it as reaction_not_returned
    and closes to round-off."""
    _, summ, p0 = run(box_case("one-way", "hex", gravity=(0.0, -9.81, 0.0)), 50)
    b = summ["momentum_budget"]
    assert np.abs(b["impulses"]["reaction_not_returned"]).max() > 0.5 * p0
    assert b["relative_residual"] <= 1e-12


@pytest.mark.parametrize("kind", ["hex", "tet"])
def test_walls_budget_closes_with_wall_impulses(kind):
    """Walls at y = 0, L, gravity, a bubble reaching a wall sticks: the budget includes the wall
    pressure and shear impulses (as the solver applies them) and the stopped bubble's momentum,
    and closes to round-off (measured 1.3e-13 hex, 9.8e-14 tets)."""
    _, summ, p0 = run(box_case("two-way", kind, gravity=(0.0, -9.81, 0.0), walls=("ymin", "ymax")), 100)
    b = summ["momentum_budget"]
    imp = b["impulses"]
    assert np.abs(imp["boundary_pressure"]).max() > 0 and np.abs(imp["boundary_viscous"]).max() > 0
    assert np.abs(imp["bubbles_stopped"]).max() > 0
    assert b["relative_residual"] <= 1e-10


def _tg_like(X, Y, k):
    """u = (sin kx cos ky, cos kx sin ky / 2, 0) and its gradient Gu[:, i, j] = du_i/dx_j."""
    u = np.stack([np.sin(k * X) * np.cos(k * Y), 0.5 * np.cos(k * X) * np.sin(k * Y), 0 * X], axis=1)
    G = np.zeros((X.size, 3, 3))
    G[:, 0, 0], G[:, 0, 1] = k * np.cos(k * X) * np.cos(k * Y), -k * np.sin(k * X) * np.sin(k * Y)
    G[:, 1, 0], G[:, 1, 1] = -0.5 * k * np.sin(k * X) * np.sin(k * Y), 0.5 * k * np.cos(k * X) * np.cos(k * Y)
    return u, G


@pytest.mark.parametrize("kind,jitter", [("hex", 0.0), ("hex", 0.15), ("prism", 0.0)])
def test_transpose_flux_telescopes_and_converges(kind, jitter):
    """The transpose face flux c_f A (grad u)_f^T N for smooth c(x), u(x) on refined periodic
    boxes: its cell sums add up to zero (it telescopes), and the face flux converges to the
    exact one at the face centroids at second order on hex (measured 2.00, 2.00), at first
    order or better on jittered hex and split-box prisms (where the mean of the two LSQ cell
    gradients is a first-order face gradient; measured in the print); on uniform hex the cell
    divergence converges to div(c (grad u)^T) at second order too."""
    from ufvm.flow.solver import transpose_flux
    from ufvm.fv.fvc import Geometry
    from ufvm.mesh.generate import box

    k = 2 * np.pi
    cfun = lambda X, Y: 0.3 * np.sin(k * X + 0.4) * np.cos(k * Y)  # noqa: E731
    ferr, derr = [], []
    for N in (8, 16, 32):
        m = box(N, N, 1, (0, 0, 0), (1, 1, 1 / N), periodic="xyz", kind=kind, jitter=jitter)
        g = Geometry(m)
        x, y = m.cell_centroid[:, 0], m.cell_centroid[:, 1]
        u, _ = _tg_like(x, y, k)
        Gu = g.grad(u, np.zeros((m.n_faces - m.n_internal, 3)))
        xf, yf = m.face_centroid[:, 0], m.face_centroid[:, 1]
        cf = cfun(xf, yf)
        flux = transpose_flux(g, Gu, cf)
        tot = g.div(flux)
        assert np.abs(tot.sum(0)).max() <= 1e-13 * np.abs(tot).sum()  # telescopes
        _, Gfe = _tg_like(xf, yf, k)
        fex = (cf * m.face_area)[:, None] * np.einsum("fji,fj->fi", Gfe, m.face_normal)
        ferr.append(float(np.sqrt(np.mean(((flux - fex) / m.face_area[:, None]) ** 2))))
        # exact sum_j d/dx_j (c du_j/dx_i) = grad c . du/dx_i + c d/dx_i (div u), div u = 1.5 k cos kx cos ky
        c = cfun(x, y)
        cx, cy = 0.3 * k * np.cos(k * x + 0.4) * np.cos(k * y), -0.3 * k * np.sin(k * x + 0.4) * np.sin(k * y)
        _, Ge = _tg_like(x, y, k)
        ex = cx * Ge[:, 0, 0] + cy * Ge[:, 1, 0] - 1.5 * k * k * c * np.sin(k * x) * np.cos(k * y)
        ey = cx * Ge[:, 0, 1] + cy * Ge[:, 1, 1] - 1.5 * k * k * c * np.cos(k * x) * np.sin(k * y)
        rhs = tot / m.cell_volume[:, None]
        derr.append(float(np.sqrt(np.mean((rhs[:, 0] - ex) ** 2 + (rhs[:, 1] - ey) ** 2))))
    fo = np.log(np.array(ferr[:-1]) / ferr[1:]) / np.log(2)
    do = np.log(np.array(derr[:-1]) / derr[1:]) / np.log(2)
    print(f"transpose flux {kind} jitter {jitter}: face flux errors {ferr} (orders {fo}); "
          f"divergence errors {derr} (orders {do})")
    if kind == "hex" and jitter == 0.0:
        assert np.all(fo >= 1.9) and np.all(do >= 1.8)
    else:
        assert np.all(fo >= 0.9)


def test_run_case_reports_the_budget(tmp_path, caplog):
    """ufvm run: summary.json carries the budget and ufvm.log one line with it."""
    import logging

    from ufvm.loop import run_case

    case = box_case("volumetric", "hex", gravity=(0.0, -9.81, 0.0))
    case["time"]["end"] = 20 * 2e-4
    with caplog.at_level(logging.INFO, logger="ufvm.loop"):
        summ = run_case(case, tmp_path / "run")
    b = summ["momentum_budget"]
    assert b["relative_residual"] <= 1e-10 and b["since_step"] == 0
    assert any("momentum budget since step 0" in r.getMessage() for r in caplog.records)
