"""The one-cell vs four-cell comparison of the vortex-tube study (cases/vortex_tube/span_compare.py,
issue 20): the committed results/vortex_tube/span4 tables are the script run again on the
committed run files, and the README quotes them."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SPAN = ROOT / "results" / "vortex_tube" / "span4"


def _load(name, rel):
    spec = importlib.util.spec_from_file_location(name, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


sc = _load("vt_span_compare", "cases/vortex_tube/span_compare.py")

pytestmark = pytest.mark.skipif(not (SPAN / "span_compare.csv").is_file(), reason="no committed span4 results")


def test_committed_comparison_is_the_script_on_the_committed_runs():
    rows, _ = sc.compare(SPAN, ROOT / "results" / "vortex_tube")
    ref = list(csv.DictReader((SPAN / "span_compare.csv").open()))
    assert len(rows) == len(ref) and {r["grid"] for r in rows} == {"1 cell", "4 cells"}
    full = json.loads((SPAN / "span_compare.json").read_text())["rows"]
    for a, b, c in zip(rows, ref, full):
        assert a["run"] == b["run"] == c["run"] and a["d_um"] == int(b["d_um"])
        for k in ("rs", "theta", "W", "E", "eps"):
            assert a[k] == pytest.approx(c[k], rel=1e-12), (a["run"], k)  # the JSON: every digit
            assert a[k] == pytest.approx(float(b[k]), rel=1e-7), (a["run"], k)  # the CSV keeps 8-9
    # both grids' W against the same one-way run, at the same sizes
    four = {r["d_um"] for r in rows if r["grid"] == "4 cells"}
    assert four <= {r["d_um"] for r in rows if r["grid"] == "1 cell"}
    assert all(r["cells"] == 387200 for r in rows if r["grid"] == "4 cells")
    assert all(r["cells"] == 96800 for r in rows if r["grid"] == "1 cell")


def test_readme_quotes_the_comparison():
    rows, _ = sc.compare(SPAN, ROOT / "results" / "vortex_tube")
    text = (SPAN / "README.md").read_text()
    c = sc.counts(rows)
    for g in ("1 cell", "4 cells"):
        assert f"{g}: W >= 0 in {c[g]['W_paper_sign']} of {c[g]['n']}" in text, g
    for r in rows:
        if r["grid"] == "4 cells":
            assert f"| {r['d_um']} | 4 cells | {r['rs']:.3f} |" in text
            assert f"| {r['W']:.2f} |" in text
    meta = json.loads((SPAN / "span_compare.json").read_text())
    assert meta["counts"] == c
