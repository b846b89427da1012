"""Verification tests: orders of convergence and error bounds against exact solutions.

Every test here is marked ``slow`` (``pytest -m "not slow"`` runs the unit and case tests
alone in a few minutes); CI runs them all.
"""

import pytest


def pytest_collection_modifyitems(config, items):
    here = __file__.rsplit("/", 1)[0]
    for item in items:
        if str(item.fspath).startswith(here):
            item.add_marker(pytest.mark.slow)
