"""Kernel-width sensitivity of the volumetric coupling in the vortex-tube study: case 10
(C = 1.0, d_b = 1100 um) rerun with sigma = 1.0, 1.25, 2.0 mm from the study's own precursor
and one-way run, then r_s/r_c, W (eq. 29) and E (eq. 32) side by side.

    python cases/vortex_tube/kernel_width_sweep.py [--runs runs/vortex_tube]
        [--widths-mm 1.0 1.25 2.0] [--case C,D]

Each width is the study restricted to one case (`ufvm study ... --set sweep.strength=[...]
--set sweep.bubbles={values = [the one-way run, the volumetric run of that size with
bubbles.kernel_width = sigma], ...}`) in runs/kernel_width/s<um>/ with copies of pre_C<c> and
C<c>_one-way (neither uses the kernel: the same cases, so they are not run again);
results/vortex_tube/kernel_width/summary.json and .csv collect them (with the commit).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

from ufvm.provenance import git_commit, git_dirty
from ufvm.study import sweep
from ufvm.study.metrics_vortex_tube import write_csv


def toml_value(v) -> str:
    """A TOML value (inline) of numbers, strings, booleans, arrays and tables."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML value for {v!r}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", default=str(ROOT / "cases/vortex_tube/study.toml"))
    ap.add_argument("--runs", default=None, help="the study's run folders (default: the study's)")
    ap.add_argument("--widths-mm", type=float, nargs="+", default=[1.0, 1.25, 2.0])
    ap.add_argument("--case", default="1.0,1100", help="C,d_um")
    ap.add_argument("--work", default=str(ROOT / "runs/kernel_width"))
    ap.add_argument("--out", default=str(ROOT / "results/vortex_tube/kernel_width"))
    a = ap.parse_args(argv)
    cfg = sweep.load_study(a.study)
    src = Path(a.runs or cfg["runs"])
    C, d = a.case.split(",")
    C, d = float(C), int(d)
    tag = f"C{C:.1f}"
    st = next(x for x in cfg["sweep"] if x["name"] == "strength")
    strength = st["values"][st["labels"].index(tag)]
    bub = next(x for x in cfg["sweep"] if x["name"] == "bubbles")
    val = dict(zip(bub["labels"], bub["values"]))
    iw = bub["keys"].index("bubbles.kernel_width")
    rows = []
    for w in a.widths_mm:
        base = Path(a.work) / f"s{round(w * 1000)}"
        runs = base / "runs"
        for name in (f"pre_{tag}", f"{tag}_one-way"):
            if not (runs / name / "done.json").is_file():
                if not (src / name / "done.json").is_file():
                    raise SystemExit(f"{src / name}: not a finished run (run the study first)")
                shutil.copytree(src / name, runs / name, dirs_exist_ok=True)
        vol = list(val[f"d{d}_volumetric"])
        vol[iw] = w * 1e-3
        bubbles = {"values": [val["one-way"], vol], "labels": ["one-way", f"d{d}_volumetric"]}
        cmd = [sys.executable, "-m", "ufvm", "study", a.study, "--set", f"sweep.strength=[{strength!r}]",
               "--set", f"sweep.bubbles={toml_value(bubbles)}", "--set", "study.workers=1",
               "--set", f'study.runs="{runs}"', "--out", str(base / "out")]
        subprocess.run(cmd, check=True, cwd=ROOT)
        s = json.loads((base / "out" / "tables.json").read_text())
        c = next(c for c in s["cases"] if abs(c["d_um"] - d) < 1 and abs(c["C"] - C) < 1e-9)
        rows.append({"sigma_mm": w, "rs_volumetric": c["rs_volumetric"], "rs_one_way": c["rs_one-way"],
                     "W": c["W"], "E": c["E"], "paper_rs_volumetric": c["paper_rs_volumetric"],
                     "paper_W": c["paper_W"], "paper_E": c["paper_E"], "case": c["case"]})
    out = Path(a.out)
    keys = list(rows[0])
    write_csv(out / "kernel_width.csv", keys, [[r[k] for k in keys] for r in rows])
    (out / "summary.json").write_text(json.dumps(
        {"rows": rows, "commit": git_commit(), "dirty": git_dirty(untracked=False), "source_runs": str(src),
         "command": "python cases/vortex_tube/kernel_width_sweep.py"}, indent=1, sort_keys=True) + "\n")
    print("| sigma [mm] | r_s/r_c volumetric | W [%] | E [%] |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['sigma_mm']} | {r['rs_volumetric']:.3f} | {r['W']:.2f} | {r['E']:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
