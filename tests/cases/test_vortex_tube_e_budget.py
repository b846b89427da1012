"""cases/vortex_tube/e_budget.py: E's numerator against the settled bubbles' buoyancy torque and
its denominator against the paper's (issue 20).  The two measurement functions against exact
answers, and the committed results/vortex_tube/e_budget against the script run again on the
committed tables (and the README quoting them)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results" / "vortex_tube"


def _load():
    spec = importlib.util.spec_from_file_location("vt_e_budget", ROOT / "cases/vortex_tube/e_budget.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


eb = _load()


def test_buoyancy_torque_exact():
    # two bubbles (500 and 1100 um) 3 mm and -1 mm from the core, three samples; the last
    # sample's core lies outside the window and must not count
    d = np.array([500.0, 1100.0] * 3)
    xc = np.array([0.52, 0.52, 0.53, 0.53, 0.60, 0.60])
    x = xc + np.array([3e-3, -1e-3, 3e-3, -1e-3, 9e-3, 9e-3])
    t = np.repeat([1.0, 2.0, 3.0], 2)
    b = {"t": t, "d_um": d, "x": x, "xc": xc}
    rho, g = 1000.0, 9.81
    v = np.pi / 6 * (d[:2] * 1e-6) ** 3
    want = rho * g * (v[0] * 3e-3 - v[1] * 1e-3)
    assert eb.buoyancy_torque(b, (0.5, 0.58), rho, g) == pytest.approx(want, rel=1e-12)
    with pytest.raises(ValueError, match="no bubble sample"):
        eb.buoyancy_torque(b, (0.7, 0.8), rho, g)


def test_viscous_torque_of_a_gaussian_vortex():
    # a Gaussian (Lamb-Oseen) vortex, clockwise (omega_z < 0), on the study's 1.25 x 1.24 mm
    # cells: the torque on r < R is -2 L_z mu Gamma [1 - (1 + x) exp(-x)], x = R^2 / a^2
    gam, a, R, lz, mu = 0.027, 0.0102, 0.01145, 0.005, 1e-3
    dx, dy = 1.25e-3, 0.15 / 121
    X, Y = np.meshgrid((np.arange(-40, 40) + 0.31) * dx, (np.arange(-40, 40) - 0.17) * dy)
    om = -gam / (np.pi * a**2) * np.exp(-(X**2 + Y**2) / a**2)
    cells = {"dx": X.ravel(), "dy": Y.ravel(), "omega_z": om.ravel()}
    x = (R / a) ** 2
    want = -2 * lz * mu * gam * (1 - (1 + x) * np.exp(-x))
    got = eb.viscous_torque(cells, R, mu, lz, dx * dy, ring=0.5 * dx)
    assert got == pytest.approx(want, rel=0.03)
    # not a constant: the torque of a core twice as wide is much smaller
    om2 = -gam / (np.pi * (2 * a) ** 2) * np.exp(-(X**2 + Y**2) / (2 * a) ** 2)
    got2 = eb.viscous_torque({**cells, "omega_z": om2.ravel()}, R, mu, lz, dx * dy, ring=0.5 * dx)
    assert abs(got2) < 0.5 * abs(got)


@pytest.mark.skipif(not (RESULTS / "e_budget" / "e_budget.json").is_file(), reason="no committed e_budget")
def test_committed_e_budget_is_the_script_on_the_committed_tables():
    got = eb.budget(RESULTS)
    ref = json.loads((RESULTS / "e_budget" / "e_budget.json").read_text())
    assert len(got["rows"]) == len(ref["rows"]) == 12
    for a, b in zip(got["rows"], ref["rows"]):
        for k in eb.COLUMNS:
            assert a[k] == pytest.approx(b[k], rel=1e-12, abs=1e-30), (a["case"], k)
    # what the README states: the volumetric decay change is the bubbles' buoyancy torque
    # (d_b >= 900 um, where it is well above the noise of eps) within 10 %
    big = [r for r in got["rows"] if r["d_um"] >= 900]
    assert all(0.9 <= r["ratio_volumetric"] <= 1.1 for r in big)
    text = (RESULTS / "README.md").read_text()
    for C, p in got["per_strength"].items():
        lo, hi = p["eps_paper_over_ours_range"]
        assert f"{lo:.1f}-{hi:.1f}x" in text, (C, lo, hi)
    assert f"R^2 = {got['fig21_fits']['E_viscous']['R2']:.3f}" in text
