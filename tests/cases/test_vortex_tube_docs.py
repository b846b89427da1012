"""The numbers the vortex-tube READMEs quote are the committed tables' (issue #20: docs that
cannot go stale).  Each quoted count, range or fit is computed here from
results/vortex_tube/velocity_sqrtC/table_VI.csv, table_VII.csv and tables.json (the precursors)
and looked up, formatted as the README writes it, in results/vortex_tube/velocity_sqrtC/README.md,
results/vortex_tube/velocity_scale_C/README.md and cases/vortex_tube/README.md.  When the
study is rerun and analysis.py rewrites the tables, this test fails until the text says the
new numbers."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RES = ROOT / "results" / "vortex_tube" / "velocity_sqrtC"
README = RES / "README.md"
CASE_README = ROOT / "cases" / "vortex_tube" / "README.md"
VS_C_README = ROOT / "results" / "vortex_tube" / "velocity_scale_C" / "README.md"

pytestmark = pytest.mark.skipif(not (RES / "table_VI.csv").is_file(), reason="no committed vortex-tube tables")


def _text(p: Path) -> str:
    """The file with its line breaks and runs of spaces as single spaces (the README wraps)."""
    return " ".join(p.read_text().split())


def _table(name: str) -> dict[int, dict[str, float]]:
    """A table's rows by case number, every column a float (NaN when empty)."""
    rows = {}
    for r in csv.DictReader((RES / name).open()):
        rows[int(r["case"])] = {k: (float(v) if v != "" else float("nan")) for k, v in r.items()}
    return rows


@pytest.fixture(scope="module")
def t6():
    return _table("table_VI.csv")


@pytest.fixture(scope="module")
def t7():
    return _table("table_VII.csv")


def _quoted(text: str, s: str) -> None:
    assert s in text, f"the README should say {s!r} (from the committed tables)"


def test_settling_radii_quoted(t6):
    """Table VI: how many r_s are within 0.05 r_c of the paper, and by how much the others miss."""
    text = _text(README)
    dv = {c: r["rs_volumetric"] - r["paper_rs_volumetric"] for c, r in t6.items()}
    d1 = {c: r["rs_one-way"] - r["paper_rs_oneway"] for c, r in t6.items()}
    n_v = sum(abs(v) <= 0.05 for v in dv.values())
    n_1 = sum(abs(v) <= 0.05 for v in d1.values())
    _quoted(text, f"within 0.05 r_c of Table VI in **{n_v} of 12**")
    _quoted(text, f"**One-way**: within 0.05 r_c in **{n_1} of 12**")
    c1 = [dv[c] for c in (1, 4, 7, 10)]
    _quoted(text, f"C = 1.0 all four (+{min(c1):.3f} to +{max(c1):.3f})")
    assert all(abs(v) <= 0.05 for v in c1)
    hi = [dv[c] for c in (2, 5, 8, 11, 3, 6, 9, 12)]
    _quoted(text, f"settle too far out (+{min(hi):.3f} to +{max(hi):.3f})")
    ok13 = [c for c in (2, 5, 8, 11) if abs(dv[c]) <= 0.05]
    _quoted(text, f"C = 1.3 cases {' and '.join(map(str, ok13))}")
    above = sum(v > 0 for v in d1.values())
    _quoted(text, f"(+{min(d1.values()):.3f} to +{max(d1.values()):.3f} r_c, above the paper in {above} of 12)")
    gap = [t6[c]["rs_volumetric"] - t6[c]["rs_one-way"] for c in t6]
    n_ge = sum(g >= 0 for g in gap)
    _quoted(text, f"volumetric r_s >= one-way r_s in {n_ge} of 12 (by {min(gap):.2f}-{max(gap):.2f} r_c")


def test_settling_angles_quoted(t6):
    """theta_s: volumetric below the paper's by a range, one-way a fraction of the paper's."""
    text = _text(README)
    dv = [r["theta_volumetric"] - r["paper_theta_volumetric"] for r in t6.values()]
    below = sum(v < 0 for v in dv)
    n01 = sum(abs(v) <= 0.1 for v in dv)
    _quoted(text, f"volumetric theta_s below the paper's in **{below} of 12**, by {min(map(abs, dv)):.2f}-"
                  f"{max(map(abs, dv)):.2f} rad (within 0.1 rad in {n01} of 12)")
    ratio = [r["theta_one-way"] / r["paper_theta_oneway"] for r in t6.values()]
    n1 = sum(abs(r["theta_one-way"] - r["paper_theta_oneway"]) <= 0.1 for r in t6.values())
    _quoted(text, f"one-way theta_s is **{min(ratio):.2f}-{max(ratio):.2f} of the paper's** (within 0.1 rad in "
                  f"{n1} of 12)")


def test_two_way_against_one_way_quoted(t6):
    """Two-way vs one-way r_s, relative and absolute."""
    text = _text(README)
    pc = [100 * (r["rs_two-way"] / r["rs_one-way"] - 1) for r in t6.values()]
    _quoted(text, f"**Two-way vs one-way r_s: +{min(pc):.2f} to +{max(pc):.2f} %**")
    _quoted(text, f"within 1 % in {sum(p <= 1 for p in pc)} of 12, within 2 % in {sum(p <= 2 for p in pc)} of 12")
    ab = [r["rs_two-way"] - r["rs_one-way"] for r in t6.values()]
    _quoted(text, f"In absolute terms +{min(ab):.4f} to +{max(ab):.4f} r_c")


def test_table_vii_quoted(t7):
    """E (sign, range, factor to the paper's), the E-R_rel fits, R_rel, W (sign, range)."""
    text = _text(README)
    E = {c: r["E"] for c, r in t7.items()}
    pE = {c: r["paper_E"] for c, r in t7.items()}
    _quoted(text, f"**E > 0 in {sum(v > 0 for v in E.values())} of 12** ({min(E.values()):.1f}-"
                  f"{max(E.values()):.0f} %)")
    f = [E[c] / pE[c] for c in E]
    n15 = sum(1 / 1.5 <= v <= 1.5 for v in f)
    _quoted(text, f"**{min(f):.2f}-{max(f):.2f}x the paper's** (within a factor 1.5 in {n15} of 12")
    cases = sorted(t7)
    for xk, yk, who in (("R_rel", "E", "ours"), ("paper_R_rel", "paper_E", "paper")):
        x = np.array([t7[c][xk] for c in cases])
        y = np.array([t7[c][yk] for c in cases])
        sl, ic = np.polyfit(x, y, 1)
        r2 = 1 - np.sum((y - (sl * x + ic)) ** 2) / np.sum((y - y.mean()) ** 2)
        s = f"E = {sl:.1f} R_rel {'-' if ic < 0 else '+'} {abs(ic):.1f}, R^2 = {r2:.3f}"
        _quoted(text, s if who == "ours" else s.replace("E = ", ""))
    rr = [t7[c]["R_rel"] for c in cases]
    pr = [t7[c]["paper_R_rel"] for c in cases]
    _quoted(text, f"R_rel {min(rr):.3f}-{max(rr):.2f} (the paper's, from its Table VI: {min(pr):.3f}-{max(pr):.2f}")
    W = {c: r["W"] for c, r in t7.items()}
    neg = sorted(v for v in W.values() if v < 0)
    pos = sorted(c for c, v in W.items() if v >= 0)
    _quoted(text, f"negative in {len(neg)} of 12** ({neg[0]:.1f} to {neg[-1]:.1f} %; "
                  + " and ".join(f"+{W[c]:.1f}" for c in pos) + f" % in cases {' and '.join(map(str, pos))})")
    pw = [t7[c]["paper_W"] for c in cases]
    _quoted(text, f"the paper's {min(pw):.0f}-{max(pw):.0f} %")


def _md_rows(path: Path, head: str) -> list[list[str]]:
    """The rows of the markdown table under the line starting with ``head``."""
    lines = path.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(head))
    rows = []
    for ln in lines[i + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split("|")])
    return rows


def test_markdown_tables_quote_the_tables(t6, t7):
    """The READMEs' own tables: the settling-theory table's one-way column, the kernel-width
    table's study row, the velocity-scale table's x sqrt(C) column."""
    rows = _md_rows(README, "| case | C | d_b | theory")
    assert len(rows) == 12
    for r in rows:
        c = int(r[0])
        assert r[-1] == f"{t6[c]['rs_one-way']:.3f}", (c, r[-1])
        assert r[4] == f"{t6[c]['paper_rs_oneway']:.2f}", c
    kw = {r[0]: r for r in _md_rows(README, "| sigma [mm]")}
    st = kw["1.25 (the study)"]
    assert st[1:] == [f"{t6[10]['rs_volumetric']:.3f}", f"{t7[10]['W']:.2f}", f"{t7[10]['E']:.1f}"]
    vs = _md_rows(VS_C_README, "| case | C | d_b |")
    assert len(vs) == 8
    for r in vs:
        c = int(r[0])
        assert r[3] == f"{t6[c]['rs_one-way']:.3f}", (c, r[3])
        assert r[5] == f"{t6[c]['paper_rs_oneway']:.2f}", c


def test_precursor_numbers_in_both_readmes():
    """U_c, Y_c and r_core at the release of the three precursors (tables.json) as both
    READMEs quote them."""
    pre = json.loads((RES / "tables.json").read_text())["precursors"]
    p = [pre[k] for k in ("C1.0", "C1.3", "C1.6")]
    uc = " / ".join(f"{100 * q['U_c_over_Umax']:.1f}" for q in p)
    yc = " / ".join(f"{q['Y_c_mean_over_hjet']:.2f}" for q in p)
    rc = " / ".join(f"{100 * q['r_core_at_inject']:.2f}" for q in p)
    for path in (README, CASE_README):
        text = _text(path)
        _quoted(text, f"U_c = {uc} % of U_max")
        _quoted(text, f"Y_c = {yc} h_jet")
        _quoted(text, f"{rc} cm")  # r_core at the release
    g = " / ".join(f"{q['gamma_measured_at_inject'] * 1e4:.0f}" for q in p)
    _quoted(_text(README), f"circulation in the 4 r_c window at the release {g} cm^2/s")
