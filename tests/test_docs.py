"""The equation maps name code that exists: every `ufvm.x.y` in docs/equations*.md resolves."""

import importlib
import re
from pathlib import Path

import pytest

DOCS = sorted((Path(__file__).resolve().parents[1] / "docs").glob("equations*.md"))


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
