"""results/vortex_tube/lvx_radii (cases/vortex_tube/lvx_radii.py, issue 20): eps and E over
discs of other radii, recomputed from the committed L_vx series, and the README's table."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RES = ROOT / "results" / "vortex_tube" / "lvx_radii"

pytestmark = pytest.mark.skipif(not (RES / "lvx_radii.csv").is_file(), reason="no committed lvx_radii")


def test_eps_and_E_from_the_committed_series():
    from ufvm.diagnostics.series import decay_rate
    from ufvm.study.metrics_vortex_tube import H_JET

    xw = (5.2 * H_JET, 5.8 * H_JET)  # the study's decay window (study.toml: no relative_to)
    rows = list(csv.DictReader((RES / "lvx_radii.csv").open()))
    assert len(rows) >= 12 and len(rows) % 6 == 0  # six radii per case
    for r in rows:
        C, R = float(r["C"]), float(r["R_over_rc"])
        eps = {}
        for cp in ("one-way", f"d{int(r['d_um'])}_volumetric"):
            a = np.genfromtxt(RES / f"C{C:.1f}_{cp}__lvx_radii.csv", delimiter=",", names=True)
            col = f"l_vx_{R:g}".replace(".", "")
            eps[cp] = decay_rate(a["t"], a[col], a["xc"], xw)
            if R == 1.0:  # the r_c disc is the track's own L_vx, bit for bit
                tr = np.genfromtxt(RES / f"C{C:.1f}_{cp}__track.csv", delimiter=",", names=True)
                k = np.searchsorted(tr["t"], a["t"])
                np.testing.assert_array_equal(tr["l_vx"][k], a[col])
        assert eps["one-way"] == pytest.approx(float(r["eps_oneway"]), rel=1e-7)
        vol = f"d{int(r['d_um'])}_volumetric"
        assert eps[vol] == pytest.approx(float(r["eps_volumetric"]), rel=1e-7)
        E = (eps[vol] - eps["one-way"]) / eps["one-way"] * 100
        # the series in the CSVs keep 9 digits: E to 1e-4 points (the README quotes 0.1)
        assert E == pytest.approx(float(r["E"]), abs=1e-4)
    text = (RES / "README.md").read_text()
    for r in rows:
        assert f"| {float(r['R_over_rc']):g} | {float(r['eps_oneway']):.3e} | {float(r['eps_volumetric']):.3e} | " \
               f"{float(r['E']):.1f} |" in text
