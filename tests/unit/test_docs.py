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


def test_architecture_names_the_tree():
    """docs/architecture.md: every ufvm/ path its tree names exists, and every package
    folder of ufvm/ is in the tree."""
    root = Path(__file__).resolve().parents[2]
    text = (root / "docs" / "architecture.md").read_text()
    block = text.split("```", 2)[1]
    folder = "ufvm"
    named_dirs, missing = set(), []
    for line in block.splitlines():
        m = re.match(r"^  (\w[\w/]*)/\s", line)
        if m:
            folder = f"ufvm/{m.group(1)}"
            named_dirs.add(folder)
        elif re.match(r"^  \S", line):
            folder = "ufvm"
        for f in re.findall(r"\b([A-Za-z_]\w*\.py)\b", line):
            if not (root / folder / f).is_file():
                missing.append(f"{folder}/{f}")
    assert not missing, f"docs/architecture.md names files that do not exist: {missing}"
    pkgs = {p.parent.relative_to(root).as_posix() for p in (root / "ufvm").glob("**/__init__.py")}
    pkgs.discard("ufvm")
    assert pkgs <= named_dirs, f"package folders missing from docs/architecture.md: {sorted(pkgs - named_dirs)}"
