"""``ufvm study STUDY.toml``: parameter studies over cases.

Two kinds of study file, told apart by their tables:

* a *sweep study* (``[study] type = "sweep"``, or ``[base]``, ``[[sweep]]``, ``[[metric]]``,
  ``[[chart]]`` or ``[precursor]`` tables; :mod:`ufvm.study.sweep`): any case,
  sweeps over any case keys, dependencies, metrics and charts; the generic engine;
* the *vortex-tube study* (``[study] type = "vortex_tube"``, the default of a file with only
  ``[study]``, ``[quick]`` and ``[case_overrides]`` tables; :mod:`ufvm.study.vortex_tube`):
  the paper's section IV (precursors that track the moving core, bubbles released relative
  to it, Tables VI-VII), whose runs and analysis are specific to that flow.

Both run their runs through the one driver loop (:mod:`ufvm.driver`), resume after a kill
(a finished run has its ``done.json``), and run a process pool (:mod:`ufvm.study.pool`).
"""

from __future__ import annotations

import sys
from pathlib import Path



def __getattr__(name: str):
    """The vortex-tube study's API (``study.plan``, ``study.make_case``, ...), imported on
    first use: importing ufvm.study (a worker process does, before it sets its threads) loads
    neither numpy nor numba."""
    import importlib

    vt = importlib.import_module("ufvm.study.vortex_tube")
    try:
        return getattr(vt, name)
    except AttributeError:
        raise AttributeError(f"module 'ufvm.study' has no attribute {name!r}") from None


def study_kind(path) -> str:
    """"sweep" or "vortex_tube" from the tables of the study file (a CaseError if unreadable)."""
    from ufvm.case.loader import parse_toml
    from ufvm.errors import CaseError

    p = Path(path)
    try:
        raw = parse_toml(p.read_bytes(), file=str(p))
    except OSError as e:
        raise CaseError(f"cannot read: {e.strerror or e}", file=str(p)) from None
    st = raw.get("study", {}) if isinstance(raw.get("study"), dict) else {}
    if st.get("type") == "sweep" or any(t in raw for t in ("base", "sweep", "metric", "chart", "precursor")):
        return "sweep"
    return "vortex_tube"


def load_study(path, overrides=(), quick=None) -> dict:
    """The validated configuration of either kind of study file."""
    if study_kind(path) == "sweep":
        from ufvm.study import sweep

        return sweep.load_study(path, overrides, quick)
    from ufvm.study import vortex_tube

    return vortex_tube.load_study(path, overrides, quick)


def run_study(path, out_dir=None, overrides=None, quick=None, workers=None, max_runs=None, debug=False) -> int:
    """Run (or resume) a study file; 0 when every run finished and the results are written."""
    if study_kind(path) == "sweep":
        from ufvm.study import sweep

        return sweep.run_study(path, out_dir=out_dir, overrides=overrides, quick=quick, workers=workers,
                               max_runs=max_runs, debug=debug)
    from ufvm.study import vortex_tube

    return vortex_tube.run_study(path, out_dir=out_dir, overrides=overrides, quick=quick, workers=workers,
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
