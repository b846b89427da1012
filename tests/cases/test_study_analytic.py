"""`ufvm study` on a case with flow.mode = "analytic" (bubble-only runs in a prescribed flow,
no mesh): the Table I study of cases/gaussian_direct (section III.A)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from ufvm import constants as C
from ufvm.analytic.flows import GaussianVortex
from ufvm.analytic.settling import settling_location
from ufvm.cli import main

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "cases" / "gaussian_direct" / "study.toml"


def test_table_I_study_settles_at_the_theory(tmp_path, capsys):
    """Two Table I cases (4 and 10) through the study: the direct integration settles at the
    eqs 19-23 point (to 1e-6 r_c and rad), and the metric's theory column is that point."""
    body = STUDY.read_text()
    f = tmp_path / "study.toml"
    f.write_text(body.replace('case = "case.toml"', f'case = "{STUDY.parent / "case.toml"}"'))
    rc = main(["study", str(f), "--out", str(tmp_path / "out"), "--set", f"study.runs='{tmp_path / 'runs'}'",
               "--set", "study.analysis=''", "--max-runs", "14"])
    assert rc == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    runs = {r["name"]: r for r in s["runs"]}
    assert len(runs) == 14
    for k in (4, 10):
        m = runs[f"case{k:02d}"]["metrics"]["settling"]
        d, g, _ = C.TABLE_I[k]
        th = settling_location(GaussianVortex(gamma0=g), d)
        assert m["theory_r_s_over_rc"][0] == pytest.approx(th.r_s / C.GAUSS_RC, rel=1e-9)
        assert abs(m["r_s_over_rc"][0] - th.r_s / C.GAUSS_RC) < 1e-6
        assert abs(m["theta_s"][0] - th.theta_s) < 1e-6
        assert m["n_samples"] == 10  # the records of 2.9 < t <= 3.0 s, 0.01 s apart
        assert runs[f"case{k:02d}"]["cells"] == 0  # no mesh
    assert (tmp_path / "runs" / "case10" / "bubbles.csv").read_text().startswith("t,bubble,x,y,z")


def test_a_mesh_metric_on_an_analytic_case_is_refused(tmp_path, capsys):
    body = STUDY.read_text().replace('case = "case.toml"', f'case = "{STUDY.parent / "case.toml"}"')
    body += '\n[[metric]]\nname = "ke"\ntype = "energy_change"\n'
    f = tmp_path / "study.toml"
    f.write_text(body)
    rc = main(["study", str(f), "--out", str(tmp_path / "out"), "--set", f"study.runs='{tmp_path / 'runs'}'",
               "--set", "study.analysis=''", "--max-runs", "1"])
    out = capsys.readouterr().out
    assert rc == 1
    assert "metric 'ke' (energy_change) needs a mesh run" in out and "direct_settling" in out
    assert "Traceback" not in out
