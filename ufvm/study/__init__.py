"""``ufvm study STUDY.toml``: parameter studies over cases.

A study file (:mod:`ufvm.study.sweep`) names a base case, sweeps over any of its keys, a
precursor (or one per value of some axes) whose final state seeds the swept runs, metrics
measured on each run (:mod:`ufvm.study.metrics`, with the vortex-tube kinds of
:mod:`ufvm.study.metrics_vortex_tube`), charts, and an optional analysis script run after the
runs (``cases/<name>/analysis.py``: figures and tables only).

Runs go through the one driver loop (:mod:`ufvm.driver`), resume after a kill (a finished run
has its ``done.json``, an unfinished one restarts from its newest checkpoint), and run in a
process pool (:mod:`ufvm.study.pool`).
"""

from __future__ import annotations

import sys

#: exit code of a study that stopped with runs left (--max-runs, an interrupted run): run it again
INCOMPLETE = 10


def load_study(path, overrides=(), quick=None) -> dict:
    """The validated configuration of a study file (a CaseError, exit 3, if it is not valid)."""
    from ufvm.study import sweep

    return sweep.load_study(path, overrides, quick)


def run_study(path, out_dir=None, overrides=None, quick=None, workers=None, max_runs=None, debug=False) -> int:
    """Run (or resume) a study file: 0 when every run finished and the results are written,
    1 when a run (or the analysis) failed, INCOMPLETE (10) when runs are left for a later call."""
    from ufvm.study import sweep

    return sweep.run_study(path, out_dir=out_dir, overrides=overrides, quick=quick, workers=workers,
                           max_runs=max_runs, debug=debug)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m ufvm.study", description=__doc__.splitlines()[0])
    ap.add_argument("study")
    ap.add_argument("--out", default=None)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--quick", action="store_true", help="the study's reduced configuration")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--max-runs", type=int, default=None)
    ap.add_argument("--debug", action="store_true")
    a = ap.parse_args(argv)
    return run_study(a.study, out_dir=a.out, overrides=a.set, quick=True if a.quick else None, workers=a.workers,
                     max_runs=a.max_runs, debug=a.debug)


if __name__ == "__main__":
    sys.exit(main())
