"""A one-cell-thick precursor seeds runs on a mesh with several cells in Z (ufvm.study.seed)."""
from pathlib import Path

import numpy as np
import pytest

from ufvm.case.loader import apply_values, parse_toml, validate_dict
from ufvm.loop import Simulation
from ufvm.study.seed import SeedError, extrude_state, extrusion_maps

CASE = Path(__file__).resolve().parents[2] / "cases" / "vortex_tube" / "case.toml"
DT = 0.02  # s: the jet is on (t < 0.27 s), so the flow is far from rest


def _sim(res: str, d: Path) -> Simulation:
    raw = parse_toml(CASE.read_bytes(), file=str(CASE))
    raw, _ = apply_values(raw, {"mesh.resolution": res, "time.adaptive": False, "time.dt": DT,
                                "solver.threads": 1, "solver.poisson_tol": 1e-12})
    d.mkdir(parents=True, exist_ok=True)
    return Simulation(validate_dict(raw, [], name=str(CASE), base_dir=CASE.parent), d)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("seed")
    thin = _sim("40x7x1", d / "thin")
    for _ in range(4):
        thin.step(DT)
    thick = _sim("40x7x3", d / "thick")
    st = thin.state()
    thick.set_state({"flow": extrude_state(st["flow"], thin.mesh, thick.mesh), "t": st["t"], "step": st["step"]})
    return thin, thick


def test_seeded_state_is_divergence_free_and_layer_uniform(pair):
    thin, thick = pair
    m = extrusion_maps(thin.mesh, thick.mesh)
    flux_scale = np.abs(thick.solver.uN * thick.solver.geom.area).max() * thick.solver.rho_l
    assert np.abs(thick.solver.continuity_residual()).max() < 1e-12 * flux_scale
    assert np.array_equal(thick.solver.u, thin.solver.u[m["cells"]])
    assert np.array_equal(np.abs(thick.solver.uN), np.abs(thin.solver.uN[m["faces"]]))
    assert np.bincount(m["cells"]).tolist() == [3] * thin.mesh.n_cells  # each thin cell: 3 layers


def test_steps_from_the_seed_equal_the_thin_run(pair):
    """The 3-layer run continues the 1-layer one: a Z-independent flow stays Z-independent and
    equal to the thin run's, to the Poisson tolerance (not bitwise: the two Poisson matrices differ)."""
    thin, thick = pair
    for _ in range(2):
        thin.step(DT)
        thick.step(DT)
    m = extrusion_maps(thin.mesh, thick.mesh)
    scale = np.abs(thin.solver.u).max()
    assert scale > 1e-3  # the jet is on
    assert np.abs(thick.solver.u - thin.solver.u[m["cells"]]).max() < 1e-9 * scale
    assert np.abs(thick.solver.u[:, 2]).max() < 1e-12 * scale
    assert np.abs(thick.solver.p - thin.solver.p[m["cells"]]).max() < 1e-9 * np.abs(thin.solver.p).max()


def test_a_mesh_that_is_no_extrusion_is_refused(pair, tmp_path):
    thin, _ = pair
    flow = thin.state()["flow"]
    other = _sim("41x7x2", tmp_path / "other")  # 574 cells: not a multiple of 280
    with pytest.raises(SeedError, match="not a whole number of layers"):
        extrude_state(flow, thin.mesh, other.mesh)
    other = _sim("20x14x2", tmp_path / "other2")  # 560 = 2 x 280 cells, but other cells
    with pytest.raises(SeedError, match=r"cell 0 of this run's mesh \(X-Y .*\) has no partner"):
        extrude_state(flow, thin.mesh, other.mesh)
