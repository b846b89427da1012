"""Where a result came from: the git commit and whether the working tree differed from it.

Every case script and benchmark that writes results records these next to the command
(``git_commit()``, ``git_dirty()``); outside a git checkout they say "unknown" / None."""

from __future__ import annotations

import pathlib
import subprocess
from typing import Sequence

#: the repository root (ufvm/ lives directly below it in a checkout)
ROOT = pathlib.Path(__file__).resolve().parents[1]


def _git(args: Sequence[str], root) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=root or ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def git_commit(short: bool = True, root=None) -> str:
    """HEAD's commit hash (abbreviated unless ``short=False``), or "unknown"."""
    out = _git(["rev-parse", *(["--short"] if short else []), "HEAD"], root)
    return out if out else "unknown"


def git_dirty(paths: Sequence[str] = (), root=None, untracked: bool = True) -> bool | None:
    """True when the working tree (restricted to ``paths``) has uncommitted changes (untracked
    files count unless ``untracked=False``); None outside a checkout."""
    out = _git(["status", "--porcelain", *([] if untracked else ["--untracked-files=no"]), "--", *paths], root)
    return None if out is None else bool(out)
