"""What the case analysis scripts (``cases/*/analysis.py``) share: the results-folder command
line, loading a study's ``summary.json`` with the study as it ran, and the provenance of the
files they write.

An analysis script makes figures and tables from a study's results and runs no flow::

    from ufvm.study.analysis import parse_results

    def main(argv=None):
        args, res = parse_results(__doc__.splitlines()[0], study="cases/x/study.toml",
                                  name="x", argv=argv)
        for run in res.runs:                # the finished runs of summary.json
            case = res.case(run)            # the validated case the run ran
            ...
        meta = res.provenance("cases/x/analysis.py", argv)   # command, study command, commit

``ufvm study`` runs ``python analysis.py RESULTS`` after the runs (``[study] analysis``), so
RESULTS is the first positional argument; without it the default is ``results/<name>``, with
``--quick`` ``results/<name>_quick`` (the study's own default folders).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence


def read_summary(folder) -> dict | None:
    """The ``summary.json`` of a study's results folder, or None when there is none."""
    f = Path(folder) / "summary.json"
    return json.loads(f.read_text()) if f.is_file() else None


def study_overrides(summary: dict) -> list[str]:
    """The ``--set`` values of the command that made ``summary`` (summary.json's ``command``)."""
    return [c[len("--set="):] for c in summary.get("command", []) if c.startswith("--set=")]


def command_line(script: str, argv: Sequence[str] | None = None) -> str:
    """``python SCRIPT ARGS``: how the script was called (``argv`` None: the process's)."""
    args = sys.argv[1:] if argv is None else list(argv)
    return " ".join(["python", script, *map(str, args)]).strip()


def provenance_line(command: str, commit: str, sources: Sequence[str]) -> str:
    """The line a results README written by an analysis script starts with."""
    return (f"Made by `{command}` at commit `{commit[:7]}` from the results of "
            + ", ".join(f"`{s}`" for s in sources))


@dataclass
class StudyResults:
    """A study's results folder: its summary and the study file loaded as the summary says it
    ran (its file, ``--set`` values and ``--quick``)."""

    folder: Path
    summary: dict
    cfg: dict = field(repr=False)
    plans: dict[str, dict] = field(repr=False)

    @property
    def summary_file(self) -> Path:
        return self.folder / "summary.json"

    @property
    def quick(self) -> bool:
        return bool(self.summary.get("quick"))

    @property
    def runs(self) -> list[dict]:
        """The finished runs (summary.json's ``runs``: metrics, cells, steps, wall times)."""
        return list(self.summary.get("runs", []))

    def plan(self, run: dict) -> dict:
        """The study's plan entry of a finished run (its values, point, deps)."""
        return self.plans[run["name"]]

    def case(self, run: dict) -> dict:
        """The validated case of a finished run."""
        from ufvm.study import sweep

        return sweep.make_case(self.cfg, self.plan(run))

    def provenance(self, script: str, argv: Sequence[str] | None = None) -> dict[str, Any]:
        """What made the files an analysis writes: its command, the study's command and commit,
        the summary it read."""
        return {"command": command_line(script, argv), "study_command": " ".join(self.summary.get("command", [])),
                "study_commit": self.summary.get("commit"), "study_summary": str(self.summary_file)}


def load_results(folder, study: str = "STUDY.toml", quick: bool = False) -> StudyResults:
    """The results of a study in ``folder``; SystemExit (a one-line message saying which
    command makes them) when the folder has no summary.json or no finished run."""
    from ufvm.study import sweep

    folder = Path(folder)
    summary = read_summary(folder)
    if summary is None:
        raise SystemExit(f"no study results at {folder / 'summary.json'}: run `ufvm study {study}"
                         f"{' --quick' if quick else ''}` first")
    if not summary.get("runs"):
        raise SystemExit(f"{folder / 'summary.json'}: no finished runs")
    cfg = sweep.load_study(summary["study_file"], study_overrides(summary), quick=summary.get("quick", False))
    return StudyResults(folder, summary, cfg, {r["name"]: r for r in sweep.plan(cfg)})


def results_parser(description: str, name: str, stem_help: str | None = None) -> argparse.ArgumentParser:
    """The command line of an analysis script: ``[RESULTS] [--quick] [--out DIR]`` (and
    ``--stem S`` when ``stem_help`` is given)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("results", nargs="?", default=None,
                    help=f"the study's results folder (default results/{name}, with --quick results/{name}_quick); "
                         "ufvm study runs `analysis.py RESULTS` after the runs ([study] analysis)")
    ap.add_argument("--quick", action="store_true", help=f"the study's --quick results (results/{name}_quick)")
    ap.add_argument("--out", default=None, help="output folder (default: the results folder)")
    if stem_help is not None:
        ap.add_argument("--stem", default=None, help=stem_help)
    return ap


def parse_results(description: str, study: str, name: str, argv: Sequence[str] | None = None,
                  stem_help: str | None = None) -> tuple[argparse.Namespace, StudyResults]:
    """Parse an analysis script's command line (:func:`results_parser`) and load the results
    it names; ``args.out`` is the output folder (the results folder unless ``--out``)."""
    a = results_parser(description, name, stem_help).parse_args(argv)
    folder = Path(a.results) if a.results else Path("results") / (name + ("_quick" if a.quick else ""))
    res = load_results(folder, study, a.quick)
    a.out = Path(a.out) if a.out else folder
    return a, res
