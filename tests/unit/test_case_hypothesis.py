"""Property tests: malformed case input only ever raises a documented CaseError."""

import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ufvm.case import schema
from ufvm.case.loader import load_case_text, parse_override
from ufvm.errors import CaseError

SECTIONS = sorted(schema.SCHEMA.sections)

scalars = st.one_of(
    st.none().map(lambda _: 1),
    st.booleans(),
    st.integers(min_value=-10**6, max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(string.ascii_lowercase + "_.", min_size=1,
                                                    max_size=10), inner, max_size=4)),
    max_leaves=12,
)


def _known_key_names():
    names = set()

    def walk(sec):
        names.update(sec.keys)
        names.update(sec.sections)
        for items in sec.variants.values():
            names.update(i.name for i in items)
        for s in sec.sections.values():
            walk(s)

    walk(schema.SCHEMA)
    return sorted(names)


keys = st.one_of(st.sampled_from(_known_key_names()),
                 st.text(string.ascii_letters + "_", min_size=1, max_size=8))
section_tables = st.dictionaries(keys, values, max_size=6)
cases = st.dictionaries(st.one_of(st.sampled_from(SECTIONS), keys),
                        st.one_of(section_tables, values), max_size=8)


def _toml_value(v):
    """A TOML literal for v (a subset; inline tables for dicts)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if v != v:
            return "nan"
        if v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode().replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + "}"
    raise TypeError(v)


def _toml(case: dict) -> str:
    lines = []
    for k, v in case.items():
        lines.append(f'"{k}" = {_toml_value(v)}')
    return "\n".join(lines)


def _only_case_error(fn):
    try:
        fn()
    except CaseError as e:
        msg = str(e)
        assert msg.startswith(("h.toml: ", "--set: ")), msg  # names its source
        assert "\n" not in e.one_line()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases)
def test_random_structures_give_case_error_or_valid(case):
    _only_case_error(lambda: load_case_text(_toml(case), file="h.toml"))


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_random_text_gives_case_error(text):
    _only_case_error(lambda: load_case_text(text, file="h.toml"))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=100))
def test_random_bytes_give_case_error(data):
    _only_case_error(lambda: load_case_text(data, file="h.toml"))


BASE = ('[mesh]\ngenerator = "box"\n[time]\ndt = 1e-3\nend = 1.0\n'
        '[boundary.xmin]\ntype = "wall"\n')


@settings(max_examples=300, deadline=None)
@given(st.lists(st.text(max_size=30), max_size=3))
def test_random_overrides_give_case_error(overrides):
    _only_case_error(lambda: load_case_text(BASE, file="h.toml", overrides=overrides))


@settings(max_examples=200, deadline=None)
@given(st.sampled_from(_known_key_names()), st.sampled_from(SECTIONS), values)
def test_overrides_of_known_keys(key, section, value):
    ov = f"{section}.{key}={_toml_value(value)}"
    _only_case_error(lambda: load_case_text(BASE, file="h.toml", overrides=[ov]))


@given(st.text(max_size=40))
def test_parse_override_total(text):
    _only_case_error(lambda: parse_override(text))
