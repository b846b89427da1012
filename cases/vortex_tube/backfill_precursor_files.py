"""Write a finished precursor's end-of-run snapshot files from its final state, where the run
was made under a study file whose precursor metric did not ask for them.

Why: the x C study's pre_C1.0 was run by ``study_kernel_width.toml`` (the same case, so the
same run folder and fingerprint as ``study.toml``'s pre_C1.0), whose ``pre_track`` metric names
no ``end_snapshot_file`` / ``end_radial_file``: Fig 11(c, d) and Fig 12 of C = 1.0 need them.
The files are functions of the final state and of the track's last centre only, so they are
computed here the way the metric computes them at the end of a run
(``ufvm.study.metrics_vortex_tube.core_snapshot`` about the last row of the track, radius 2.5
r_c, the vorticity of ``ufvm.diagnostics.vortex.vorticity``).  What the metric records during
the run (the formation snapshot, Fig 11(a, b); the Fig 8 fields) cannot be made from the final
state and is not written.

    python cases/vortex_tube/backfill_precursor_files.py runs/vortex_tube/pre_C1.0 [--study FILE]
        [--check] [--quick] [--set KEY=VALUE ...]

``--check``: compute the files of a precursor that has them and compare byte for byte (the
backfill against the metric), without writing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def _spec(cfg: dict) -> dict:
    """The study's precursor vortex_track metric, with its defaults."""
    return next(m for m in cfg["metric"] if m["type"] == "vortex_track" and m.get("measured_on") == "precursor")


def end_files(study: Path, pre: Path, quick: bool | None = None, overrides=()) -> dict[str, str]:
    """{file name: CSV text} of the end snapshot files the study's precursor metric names, from
    the run folder ``pre`` (its done.json's last track row and its final checkpoint); ``quick``
    and ``overrides`` as ``ufvm study`` takes them."""
    from ufvm.diagnostics.vortex import vorticity
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation
    from ufvm.study import sweep
    from ufvm.study.metrics_vortex_tube import core_snapshot, write_csv

    cfg = sweep.load_study(study, list(overrides), quick=quick)
    runs = {r["name"]: r for r in sweep.plan(cfg)}
    if pre.name not in runs:
        raise SystemExit(f"{pre.name}: not a run of {study}")
    spec = _spec(cfg)
    done = json.loads((pre / "done.json").read_text())
    m = done["metrics"][spec["name"]]
    last = [float(v) for v in m["last_row"]]
    sim = Simulation(sweep.make_case(cfg, runs[pre.name]))
    st, _ = checkpoint.read(checkpoint.latest(pre / "final"))
    sim.set_state(st)
    if abs(float(sim.t) - last[0]) > 1e-12 * max(1.0, abs(last[0])):
        raise SystemExit(f"{pre}: the final state's t = {sim.t!r} is not the track's last row's {last[0]!r}")
    cells, radial = core_snapshot(sim, vorticity(sim.solver)[:, 2], (last[1], last[2]), 2.5 * float(spec["r_c"]))
    out = {}
    tmp = Path(pre) / ".backfill_tmp"
    tmp.mkdir(exist_ok=True)
    try:
        for key, header, rows in (("end_snapshot_file", ["dx", "dy", "omega_z"], cells),
                                  ("end_radial_file", ["r", "omega_z"], radial)):
            name = spec.get(key)
            if name:
                write_csv(tmp / name, header, rows)
                out[name] = (tmp / name).read_text()
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("precursor", help="the precursor's run folder (done.json, final/)")
    ap.add_argument("--study", default=str(ROOT / "cases" / "vortex_tube" / "study.toml"))
    ap.add_argument("--check", action="store_true", help="compare with the files the run has; write nothing")
    ap.add_argument("--quick", action="store_true", help="the study's reduced configuration")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as ufvm study --set")
    a = ap.parse_args(argv)
    pre = Path(a.precursor)
    files = end_files(Path(a.study), pre, quick=a.quick or None, overrides=a.set)
    bad = 0
    for name, text in files.items():
        f = pre / name
        if a.check:
            same = f.is_file() and f.read_text() == text
            bad += not same
            print(f"{f}: {'byte for byte the same' if same else 'DIFFERS' if f.is_file() else 'missing'}")
        elif f.is_file():
            print(f"{f}: exists, left as it is")
        else:
            f.write_text(text)
            print(f"{f}: written from {pre / 'final'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
