"""The kernel-width study (cases/vortex_tube/study_kernel_width.toml + kernel_width_sweep.py):
its shared runs are the vortex-tube study's, and the quick study makes its table."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from _cases import check_png
from ufvm.study import sweep

ROOT = Path(__file__).resolve().parents[2]
VT = ROOT / "cases" / "vortex_tube"
KW = VT / "study_kernel_width.toml"
#: what a vortex_track metric writes beside the run (not what stops it or moves the release)
OUTPUT_KEYS = {"snapshot_x", "snapshot_file", "end_snapshot_file", "end_radial_file", "field_x", "field_file",
               "lvx_radii", "lvx_radii_file"}


def test_shared_runs_are_the_vortex_tube_studys(tmp_path):
    """pre_C1.0, C1.0_one-way and C1.0_d1100_volumetric have the vortex-tube study's
    fingerprints and its stop/release metrics (copied into the runs folder, they are reused);
    the other widths differ from the study's volumetric run only in bubbles.kernel_width.
    Both studies read one runs folder (an empty one here): a bubble run's release times count
    from its precursor's final time when that precursor has run (relative_time)."""
    same = [f"study.runs='{tmp_path / 'runs'}'"]
    kw, vt = sweep.load_study(KW, same), sweep.load_study(VT / "study.toml", same)
    pk, pv = {r["name"]: r for r in sweep.plan(kw)}, {r["name"]: r for r in sweep.plan(vt)}
    assert list(pk) == ["pre_C1.0", "C1.0_one-way", "C1.0_d1100_volumetric_s1.0mm", "C1.0_d1100_volumetric",
                        "C1.0_d1100_volumetric_s2.0mm"]
    for name in ("pre_C1.0", "C1.0_one-way", "C1.0_d1100_volumetric"):
        assert sweep._fingerprint(sweep.make_case(kw, pk[name])) == sweep._fingerprint(sweep.make_case(vt, pv[name])), name
    mv = {m["name"]: m for m in vt["metric"]}
    for m in kw["metric"]:
        want = {k: v for k, v in mv[m["name"]].items() if k not in OUTPUT_KEYS}
        assert {k: v for k, v in m.items() if k not in OUTPUT_KEYS} == want, m["name"]
    ref = sweep.make_case(vt, pv["C1.0_d1100_volumetric"])["bubbles"]
    for name, sigma in (("C1.0_d1100_volumetric_s1.0mm", 1.0e-3), ("C1.0_d1100_volumetric_s2.0mm", 2.0e-3)):
        b = sweep.make_case(kw, pk[name])["bubbles"]
        assert b["kernel_width"] == sigma and b["kernel_width_unit"] == "m"
        assert {k: v for k, v in b.items() if k != "kernel_width"} == {k: v for k, v in ref.items() if k != "kernel_width"}


def test_quick_study_and_its_table(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert sweep.run_study(KW, quick=True) == 0
    res = tmp_path / "results" / "vortex_tube_kernel_width_quick"
    runs = {r["name"]: r for r in json.loads((res / "summary.json").read_text())["runs"]}
    assert set(runs) == {"pre_C1.0", "C1.0_one-way", "C1.0_d1100_volumetric_s1cell", "C1.0_d1100_volumetric_s2cells"}
    # [study] analysis wrote the table: one row per width, r_s the runs' own settling metric
    rows = list(csv.DictReader((res / "kernel_width.csv").open()))
    assert [(r["run"], r["sigma"], r["sigma_unit"]) for r in rows] == \
        [("C1.0_d1100_volumetric_s1cell", "1", "cells"), ("C1.0_d1100_volumetric_s2cells", "2", "cells")]
    meta = json.loads((res / "kernel_width.json").read_text())
    for r in meta["rows"]:
        assert r["case"] == 10 and r["paper_W"] == 14.84 and r["paper_E"] == 144.7  # Table VII, case 10
        assert r["rs_volumetric"] == runs[r["run"]]["metrics"]["settling"]["settling"]["1100"]["r_s_over_rc"]
        assert r["rs_one_way"] == runs["C1.0_one-way"]["metrics"]["settling"]["settling"]["1100"]["r_s_over_rc"]
        assert math.isfinite(r["W"]) and math.isfinite(r["E"])
        assert 0 < r["rs_volumetric"] < 3
    assert meta["command"].startswith("python cases/vortex_tube/kernel_width_sweep.py")
    assert meta["study_command"].startswith("ufvm study") and meta["commit"]
    check_png(res / "kernel_width.png", (340, 1100))  # 11 x 3.4 in at 100 dpi
