"""The numbers results/vortex_tube/README.md quotes for the x C study (issue #20: the counts the
issue asks for, computed here from the committed results/vortex_tube/table_VI.csv,
table_VII.csv and tables.json, and from core_time_bubbles/table_VI.csv, the same tables with
the core taken at the bubbles' time level).  When the study is rerun and analysis.py rewrites
the tables, this test fails until the README says the new numbers.

    python tests/cases/test_vortex_tube_xc_docs.py     # prints every phrase the README must hold
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RES = ROOT / "results" / "vortex_tube"
README = RES / "README.md"
CASE_README = ROOT / "cases" / "vortex_tube" / "README.md"
RS_TOL, THETA_TOL, E_FACTOR = 0.05, 0.1, 1.5  # the bars: r_s / r_c, rad, E ours / paper's


def _table(path: Path) -> dict[int, dict[str, float]]:
    rows = {}
    for r in csv.DictReader(path.open()):
        rows[int(r["case"])] = {k: (float(v) if v != "" else float("nan")) for k, v in r.items()}
    return rows


def _rng(v, fmt=".3f", sign=True) -> str:
    f = f"+{fmt}" if sign else fmt
    return f"{min(v):{f}} to {max(v):{f}}"


def _fit(x, y) -> str:
    x, y = np.asarray(x), np.asarray(y)
    sl, ic = np.polyfit(x, y, 1)
    r2 = 1 - np.sum((y - (sl * x + ic)) ** 2) / np.sum((y - y.mean()) ** 2)
    return f"E = {sl:.1f} R_rel {'-' if ic < 0 else '+'} {abs(ic):.1f}, R^2 = {r2:.3f}"


def phrases(res: Path = RES) -> dict[str, str]:
    """{what: the phrase the README must hold}, from the tables in ``res``."""
    t6, t7 = _table(res / "table_VI.csv"), _table(res / "table_VII.csv")
    n = len(t6)
    out = {}
    for cp, col in (("volumetric", "volumetric"), ("one-way", "oneway")):
        d = [r[f"rs_{cp}"] - r[f"paper_rs_{col}"] for r in t6.values()]
        dt = [r[f"theta_{cp}"] - r[f"paper_theta_{col}"] for r in t6.values()]
        out[f"rs_{cp}"] = (f"{cp} r_s within {RS_TOL} r_c of Table VI in **{sum(abs(v) <= RS_TOL for v in d)} of {n}** "
                           f"(ours - paper's {_rng(d)} r_c)")
        out[f"theta_{cp}"] = (f"{cp} theta_s within {THETA_TOL} rad in **{sum(abs(v) <= THETA_TOL for v in dt)} of "
                              f"{n}** (ours - paper's {_rng(dt, '.2f')} rad)")
    pc = [100 * (r["rs_two-way"] / r["rs_one-way"] - 1) for r in t6.values()]
    out["two_way"] = (f"two-way vs one-way r_s {_rng(pc, '.2f')} % (within 1 % in {sum(abs(p) <= 1 for p in pc)} of "
                      f"{n})")
    tb = res / "core_time_bubbles" / "table_VI.csv"
    if tb.is_file():
        b = _table(tb)
        pb = [100 * (r["rs_two-way"] / r["rs_one-way"] - 1) for r in b.values()]
        out["two_way_bubble_time"] = (f"with the core at the bubbles' time level {_rng(pb, '.2f')} % (within 1 % in "
                                      f"{sum(abs(p) <= 1 for p in pb)} of {n})")
        dv = [r["rs_volumetric"] - r["paper_rs_volumetric"] for r in b.values()]
        dtv = [r["theta_volumetric"] - r["paper_theta_volumetric"] for r in b.values()]
        out["volumetric_bubble_time"] = (f"at the bubbles' time level the volumetric r_s are within {RS_TOL} r_c in "
                                         f"{sum(abs(v) <= RS_TOL for v in dv)} of {n} and theta_s within {THETA_TOL} "
                                         f"rad in {sum(abs(v) <= THETA_TOL for v in dtv)} of {n}")
    E = [r["E"] for r in t7.values()]
    f = [r["E"] / r["paper_E"] for r in t7.values()]
    out["E"] = (f"E > 0 in **{sum(v > 0 for v in E)} of {n}** ({min(E):.1f} to {max(E):.1f} %), within a factor "
                f"{E_FACTOR} of the paper's in **{sum(1 / E_FACTOR <= v <= E_FACTOR for v in f)} of {n}** (ours / "
                f"paper's {min(f):.2f}-{max(f):.2f})")
    if "E_rc" in next(iter(t7.values())):  # E over r < r_c beside Table VII's disc (analysis.LVX_DISC)
        Er = [r["E_rc"] for r in t7.values()]
        fr = [r["E_rc"] / r["paper_E"] for r in t7.values()]
        out["E_rc"] = (f"over r < r_c (`E_rc` in table_VII.csv) E is > 0 in {sum(v > 0 for v in Er)} of {n} but "
                       f"within 1.5x in {sum(1 / E_FACTOR <= v <= E_FACTOR for v in fr)} of {n}")
        out["fit_rc"] = _fit([t7[c]["R_rel"] for c in sorted(t7)], [t7[c]["E_rc"] for c in sorted(t7)])
    W = [r["W"] for r in t7.values()]
    pw = [r["paper_W"] for r in t7.values()]
    assert min(pw) >= 0  # the paper's W are none negative: "the paper's sign" is W >= 0
    out["W"] = (f"W >= 0, the paper's sign (its W are {min(pw):.2f} to {max(pw):.2f} %), in **"
                f"{sum(w >= 0 for w in W)} of {n}** (ours {min(W):.1f} to {max(W):.1f} %)")
    cases = sorted(t7)
    out["fit_ours"] = _fit([t7[c]["R_rel"] for c in cases], [t7[c]["E"] for c in cases])
    out["fit_paper"] = _fit([t7[c]["paper_R_rel"] for c in cases], [t7[c]["paper_E"] for c in cases])
    pre = json.loads((res / "tables.json").read_text())["precursors"]
    p = [pre[k] for k in sorted(pre, key=lambda s: float(s.lstrip("C")))]
    out["U_c"] = "U_c = " + " / ".join(f"{100 * q['U_c_over_Umax']:.1f}" for q in p) + " % of U_max"
    out["Y_c"] = "Y_c = " + " / ".join(f"{q['Y_c_mean_over_hjet']:.2f}" for q in p) + " h_jet"
    out["r_core"] = "r_core at the release " + " / ".join(f"{100 * q['r_core_at_inject']:.2f}" for q in p) + " cm"
    return out


def _text(p: Path) -> str:
    return " ".join(p.read_text().split())


@pytest.mark.skipif(not (RES / "table_VI.csv").is_file(), reason="the x C study's tables are not committed yet")
def test_readme_quotes_the_x_c_tables():
    text = _text(README)
    missing = {k: s for k, s in phrases().items() if s not in text}
    assert not missing, f"results/vortex_tube/README.md should say (from the committed tables): {missing}"


@pytest.mark.skipif(not (RES / "table_VI.csv").is_file(), reason="the x C study's tables are not committed yet")
def test_case_readme_quotes_the_x_c_precursors():
    text = _text(CASE_README)
    ph = phrases()
    for k in ("U_c", "Y_c", "r_core"):
        assert ph[k] in text, f"cases/vortex_tube/README.md should say {ph[k]!r}"


if __name__ == "__main__":
    for k, s in phrases().items():
        print(f"{k}: {s}")
