"""Reference data shipped with ufvm.

``paper_tables.json``: Tables V, VI and VII of Finn, Shams & Apte (2010) (case parameters,
settling coordinates for one-way/two-way and volumetric coupling, vortex distortion W and E);
see the "citation" field.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

DATA_DIR = Path(__file__).resolve().parent


@lru_cache(maxsize=None)
def _load(name: str) -> str:
    return (DATA_DIR / name).read_text()


def load_paper_tables() -> dict:
    """The paper's Tables V-VII as a dict (a fresh copy each call)."""
    return json.loads(_load("paper_tables.json"))
