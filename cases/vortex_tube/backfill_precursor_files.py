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
state and is not written from it; the formation snapshot (Fig 11 a, b) is taken from the same
precursor run again only as far as that snapshot (``--formation RUN``: the study with
``--set metric.pre_track.stop_x=0.1`` and ``--set study.runs=OTHER``; the adaptive steps up to
there do not depend on where it stops, and its track must equal the first rows of the
precursor's, which is checked), with its time recorded in done.json beside a ``backfilled``
note saying what was made how.

    python cases/vortex_tube/backfill_precursor_files.py runs/vortex_tube/pre_C1.0 [--study FILE]
        [--check] [--quick] [--set KEY=VALUE ...] [--formation RUN]

``--check``: compute the files of a precursor that has them and compare byte for byte (the
backfill against the metric), without writing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _spec(cfg: dict) -> dict:
    """The study's precursor vortex_track metric, with its defaults."""
    return next(m for m in cfg["metric"] if m["type"] == "vortex_track" and m.get("measured_on") == "precursor")


def end_files(study: Path, pre: Path, quick: bool | None = None, overrides=()) -> dict[str, str]:
    """{file name: CSV text} of the end snapshot files the study's precursor metric names, from
    the run folder ``pre`` (its done.json's last track row and its final checkpoint); ``quick``
    and ``overrides`` as ``ufvm study`` takes them."""
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation
    from ufvm.study import sweep
    from ufvm.study.metrics_vortex_tube import write_end_snapshots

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
    out = {}
    tmp = Path(pre) / ".backfill_tmp"
    tmp.mkdir(exist_ok=True)
    try:
        write_end_snapshots(tmp, spec, sim, (last[1], last[2]))
        out = {f.name: f.read_text() for f in sorted(tmp.iterdir())}
    finally:
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    return out


def formation(pre: Path, short: Path, spec_name: str = "pre_track", file: str = "core_fig11ab.csv") -> dict:
    """Copy the formation snapshot of ``short`` (the same precursor run again to its
    snapshot) into ``pre``, after checking that its track is the first rows of ``pre``'s, and
    record snapshot_t and the provenance in ``pre``'s done.json.  Returns what was recorded."""
    a = (short / "track.csv").read_text().splitlines()
    b = (pre / "track.csv").read_text().splitlines()
    if len(a) < 2 or b[:len(a)] != a:
        raise SystemExit(f"{short}/track.csv is not the start of {pre}/track.csv: not the same run")
    sd = json.loads((short / "done.json").read_text())
    t_snap = sd["metrics"][spec_name].get("snapshot_t")
    if t_snap is None or not (short / file).is_file():
        raise SystemExit(f"{short}: no formation snapshot ({file}, snapshot_t)")
    d = json.loads((pre / "done.json").read_text())
    m = d["metrics"][spec_name]
    (pre / file).write_bytes((short / file).read_bytes())
    m["snapshot_t"] = t_snap
    note = m.setdefault("backfilled", {})
    note[file] = (f"from {short.name} run again to its formation snapshot (its {len(a) - 1} track rows equal to "
                  f"this run's), cases/vortex_tube/backfill_precursor_files.py")
    tmp = pre / "done.json.tmp"
    tmp.write_text(json.dumps(d, indent=1, sort_keys=True) + "\n")
    tmp.replace(pre / "done.json")
    return {"snapshot_t": t_snap, "rows_equal": len(a) - 1}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("precursor", help="the precursor's run folder (done.json, final/)")
    ap.add_argument("--study", default=str(ROOT / "cases" / "vortex_tube" / "study.toml"))
    ap.add_argument("--check", action="store_true", help="compare with the files the run has; write nothing")
    ap.add_argument("--quick", action="store_true", help="the study's reduced configuration")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as ufvm study --set")
    ap.add_argument("--formation", default=None, metavar="RUN",
                    help="the same precursor run again to its formation snapshot: copy that snapshot")
    a = ap.parse_args(argv)
    pre = Path(a.precursor)
    if a.formation:
        print(f"{pre}: formation snapshot from {a.formation}: {formation(pre, Path(a.formation))}")
        return 0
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
