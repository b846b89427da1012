"""The coupled time loop: runs from a case dict, bitwise restart, determinism, couplings."""

import numpy as np
import pytest

from ufvm.case.loader import validate_dict
from ufvm.io import checkpoint
from ufvm.loop import Simulation, run_case

RC = 0.01145


def small_case(coupling="one-way", end=0.004, **over):
    raw = {
        "case": {"name": "loop_test"},
        "mesh": {"generator": "box", "params": {"nx": 12, "ny": 12, "nz": 1, "lo": [-3.5 * RC, -3.5 * RC, 0.0],
                                                  "hi": [3.5 * RC, 3.5 * RC, 0.4 * RC], "periodic": "z"}},
        "initial": {"type": "gaussian", "params": {"gamma": 0.04, "r_c": RC, "eta_1": 1.27, "sense": "clockwise"}},
        "boundary": {p: {"type": "wall"} for p in ("xmin", "xmax", "ymin", "ymax")},
        "time": {"dt": 4e-4, "end": end},
        "solver": {"poisson_tol": 1e-10},
        "bubbles": {"enabled": True, "coupling": coupling, "dt": 2e-5, "adaptive": False, "kernel_width": 1.0,
                    "inject": [{"position": [RC, 0.0, 0.2 * RC], "diameter": 1.1e-3},
                               {"position": [-0.5 * RC, 0.3 * RC, 0.2 * RC], "diameter": 0.9e-3, "time": 0.001}]},
        "output": {"vtk": False},
        "checkpoint": {"every_steps": 5, "keep": 10},
    }
    for k, v in over.items():
        raw.setdefault(k, {}).update(v)
    return validate_dict(raw)


@pytest.mark.parametrize("coupling", ["one-way", "volumetric"])
def test_restart_is_bitwise(tmp_path, coupling):
    case = small_case(coupling, end=0.004)  # 10 steps
    full = run_case(case, tmp_path / "full")
    ck = checkpoint.list_checkpoints(tmp_path / "full" / "checkpoints")
    first = [p for p in ck if "000000005" in p.name][0]
    resumed = run_case(case, tmp_path / "resumed", restart=first)
    assert resumed["steps"] == full["steps"] == 10
    assert resumed["bubbles"]["x"] == full["bubbles"]["x"]
    assert resumed["kinetic_energy"] == full["kinetic_energy"]
    a, _ = checkpoint.read(checkpoint.latest(tmp_path / "full" / "checkpoints"))
    b, _ = checkpoint.read(checkpoint.latest(tmp_path / "resumed" / "checkpoints"))
    for k in ("u", "p", "uN"):
        np.testing.assert_array_equal(a["flow"][k], b["flow"][k])
    np.testing.assert_array_equal(a["bubbles"]["x"], b["bubbles"]["x"])


def test_deterministic(tmp_path):
    case = small_case("two-way", end=0.002)
    s1 = run_case(case, tmp_path / "a")
    s2 = run_case(case, tmp_path / "b")
    for k in ("kinetic_energy", "liquid_momentum", "bubbles"):
        assert s1[k] == s2[k]


def test_couplings_from_one_key(tmp_path):
    """The same bubbles under the three couplings: one-way leaves the liquid untouched,
    volumetric displaces exactly the bubbles' volume."""
    out = {}
    for c in ("one-way", "two-way", "volumetric"):
        out[c] = run_case(small_case(c, end=0.002), tmp_path / c)
    ref = run_case(small_case("one-way", end=0.002, bubbles={"enabled": False}), tmp_path / "none")
    assert out["one-way"]["kinetic_energy"] == ref["kinetic_energy"]
    assert out["two-way"]["kinetic_energy"] != ref["kinetic_energy"]
    vb = np.pi / 6 * np.array(out["volumetric"]["bubbles"]["diameter"]) ** 3
    assert out["volumetric"]["displaced_volume"] == pytest.approx(vb.sum(), rel=1e-12)


def test_bubbles_follow_the_vortex():
    """One-way bubbles released at r_c with the fluid velocity move clockwise."""
    sim = Simulation(small_case("one-way", end=0.004))
    for _ in range(5):
        sim.step(4e-4)
    x = sim.cloud.x[0]
    assert x[1] < 0  # clockwise from theta = 0: moves to negative y
    assert np.hypot(x[0], x[1]) == pytest.approx(RC, rel=0.1)


def test_divergence_writes_last_good_state(tmp_path):
    """A monitor that rejects a step (here CFL over a tiny limit) stops the run with an error
    naming the step, and the state before that step is on disk and restartable."""
    from ufvm.errors import CFLError

    case = small_case("one-way", end=0.004, monitors={"cfl_max": 0.005})
    with pytest.raises(CFLError) as ei:
        run_case(case, tmp_path / "div")
    assert "step" in str(ei.value) or ei.value.step is not None
    p = ei.value.summary["last_good_checkpoint"]
    st, meta = checkpoint.read(p)
    assert meta["step"] == ei.value.step - 1


def test_bubble_outside_domain_is_a_case_error(tmp_path):
    from ufvm.errors import CaseError

    case = small_case("one-way", end=0.002)
    case["bubbles"]["inject"][0]["position"] = [10 * RC, 0.0, 0.2 * RC]
    with pytest.raises(CaseError, match="outside the mesh"):
        run_case(case, tmp_path / "out")
