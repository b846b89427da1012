"""docs/case-reference.md is generated from the schema and must be current."""

from pathlib import Path

from ufvm.case.schema import SCHEMA, Key, Section, to_markdown

DOC = Path(__file__).resolve().parents[2] / "docs" / "case-reference.md"


def test_reference_is_current():
    assert DOC.is_file(), "missing docs/case-reference.md"
    assert DOC.read_text(encoding="utf-8") == to_markdown(), (
        "docs/case-reference.md is stale (the schema or a registry changed); regenerate: "
        "python -m ufvm.case.schema --markdown > docs/case-reference.md")


def _walk(sec: Section):
    yield from sec.keys.values()
    for items in sec.variants.values():
        for it in items:
            if isinstance(it, Key):
                yield it
    for child in sec.sections.values():
        yield from _walk(child)


def test_every_key_documented():
    for k in _walk(SCHEMA):
        assert k.doc, f"key {k.name!r} has no doc"


def test_example_is_valid():
    from ufvm.case.loader import load_case_text
    from ufvm.case.schema import EXAMPLE

    case = load_case_text(EXAMPLE, file="example.toml")
    assert case["bubbles"]["inject"][0]["velocity"] == "fluid"
