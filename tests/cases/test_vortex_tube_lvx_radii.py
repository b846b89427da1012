"""results/vortex_tube/lvx_radii (cases/vortex_tube/lvx_radii.py, issue 20): eps and E over
discs of other radii, recomputed from the committed L_vx series, and the README's table."""

from __future__ import annotations

import csv
import json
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


def _analysis():
    import importlib.util

    spec = importlib.util.spec_from_file_location("vt_analysis", ROOT / "cases" / "vortex_tube" / "analysis.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_table_vii_E_is_the_chosen_disc():
    """Table VII's E (results/vortex_tube/table_VII.csv) is eq. 32 over r < LVX_DISC r_c from the
    committed runs/<run>__lvx_radii.csv, E_rc the same from the track's L_vx (r < r_c), and the
    two agree with the lvx_radii study's rows at those radii."""
    from ufvm.diagnostics.series import decay_rate
    from ufvm.study.metrics_vortex_tube import H_JET

    an = _analysis()
    xw = (5.2 * H_JET, 5.8 * H_JET)
    runs = an.Runs(ROOT / "results" / "vortex_tube" / "runs", flat=True)
    t7 = json.loads((ROOT / "results" / "vortex_tube" / "tables.json").read_text())["cases"]
    study = {(int(r["case"]), float(r["R_over_rc"])): float(r["E"]) for r in csv.DictReader((RES / "lvx_radii.csv").open())}
    assert len(t7) == 12 and an.LVX_DISC != 1.0
    for r in t7:
        C, d, case = float(r["C"]), int(r["d_um"]), int(r["case"])
        assert float(r["E_disc"]) == an.LVX_DISC
        one, vol = f"C{C:.1f}_one-way", f"C{C:.1f}_d{d}_volumetric"
        e = [decay_rate(s["t"], s["l_vx"], s["xc"], xw) for s in (an._lvx_disc(runs, n, an.LVX_DISC) for n in (one, vol))]
        assert (e[1] - e[0]) / e[0] * 100 == pytest.approx(float(r["E"]), rel=1e-9)
        tr = [np.genfromtxt(runs.file(n, "track.csv"), delimiter=",", names=True) for n in (one, vol)]
        er = [decay_rate(t["t"], t["l_vx"], t["xc"], xw) for t in tr]
        assert (er[1] - er[0]) / er[0] * 100 == pytest.approx(float(r["E_rc"]), rel=1e-9)
        # the study's rows come from eps_radii at full precision, these from the CSVs' 9 digits
        assert float(r["E"]) == pytest.approx(study[case, an.LVX_DISC], abs=1e-4)
        assert float(r["E_rc"]) == pytest.approx(study[case, 1.0], abs=1e-4)
        # E two-way: on the same disc where its run recorded it, else over r < r_c (and said so)
        two = f"C{C:.1f}_d{d}_two-way"
        lt = an._lvx_disc(runs, two, an.LVX_DISC)
        if lt is None:
            assert float(r["E_twoway_disc"]) == 1.0
        else:
            et = decay_rate(lt["t"], lt["l_vx"], lt["xc"], xw)
            assert float(r["E_twoway_disc"]) == an.LVX_DISC
            assert (et - e[0]) / e[0] * 100 == pytest.approx(float(r["E_twoway"]), rel=1e-9)
    # a run that recorded no such disc gives None: the analysis keeps r < r_c and says so
    assert an._lvx_disc(runs, "C1.0_one-way", 7.0) is None
    fell = sum(float(r["E_twoway_disc"]) == 1.0 for r in t7)
    md = (ROOT / "results" / "vortex_tube" / "tables.md").read_text()
    assert (f"E two-way over r < r_c in {fell} of 12 cases" in md) == (fell > 0)
