"""The equation maps name code that exists: every `ufvm.x.y` in docs/equations*.md resolves."""

import importlib
import re
from pathlib import Path

import pytest

DOCS = sorted((Path(__file__).resolve().parents[2] / "docs").glob("equations*.md"))


def _resolve(name):
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(name)


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_equation_map_names_exist(doc):
    names = set(re.findall(r"`(ufvm\.[A-Za-z_][\w\.]*)`", doc.read_text()))
    missing = []
    for n in sorted(names):
        try:
            _resolve(n.rstrip("."))
        except (ImportError, AttributeError):
            missing.append(n)
    assert not missing, f"{doc.name} names code that does not exist: {missing}"


ROOT = Path(__file__).resolve().parents[2]


def _architecture_tree() -> tuple[set[str], set[str]]:
    """The package folders and the module files that docs/architecture.md's tree names, each
    file under the folder of the entry it is written in (``mesh/  ... node_map.py``)."""
    block = (ROOT / "docs" / "architecture.md").read_text().split("```", 2)[1]
    folder = "ufvm"
    named_dirs, named_files = set(), set()
    for line in block.splitlines():
        m = re.match(r"^  (\w[\w/]*)/\s", line)
        if m:
            folder = f"ufvm/{m.group(1)}"
            named_dirs.add(folder)
        elif re.match(r"^  \S", line):
            folder = "ufvm"
        named_files |= {f"{folder}/{f}" for f in re.findall(r"\b([A-Za-z_]\w*\.py)\b", line)}
    return named_dirs, named_files


def _package_modules() -> set[str]:
    """The module files of ufvm/ (git's list where there is one: a colleague's untracked work in
    progress is not the tree yet), but the packages' __init__.py."""
    import subprocess

    try:
        files = subprocess.run(["git", "ls-files", "ufvm"], cwd=ROOT, capture_output=True, text=True,
                               timeout=60, check=True).stdout.split()
    except (OSError, subprocess.SubprocessError):
        files = []
    if not files:
        files = [p.relative_to(ROOT).as_posix() for p in (ROOT / "ufvm").rglob("*.py")]
    return {f for f in files if f.endswith(".py") and not f.endswith("/__init__.py") and (ROOT / f).is_file()}


def test_architecture_names_the_tree():
    """docs/architecture.md: every ufvm/ path its tree names exists, and every package
    folder of ufvm/ is in the tree."""
    named_dirs, named_files = _architecture_tree()
    missing = sorted(f for f in named_files if not (ROOT / f).is_file())
    assert not missing, f"docs/architecture.md names files that do not exist: {missing}"
    pkgs = {p.parent.relative_to(ROOT).as_posix() for p in (ROOT / "ufvm").glob("**/__init__.py")}
    pkgs.discard("ufvm")
    assert pkgs <= named_dirs, f"package folders missing from docs/architecture.md: {sorted(pkgs - named_dirs)}"


def test_architecture_describes_every_module():
    """Every module file of ufvm/ is named in docs/architecture.md's tree, in its own folder's
    entry: a new module that the tree does not describe fails."""
    _, named_files = _architecture_tree()
    undescribed = sorted(_package_modules() - named_files)
    assert not undescribed, (f"modules missing from the tree of docs/architecture.md (name each in its "
                             f"folder's entry, with what it holds): {undescribed}")
