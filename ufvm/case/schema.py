"""The case-file schema: every key a case file may hold, with type, unit, default, allowed
names or range and a one-line doc.

The schema is data.  A :class:`Section` holds :class:`Key` s and child sections; a section is
a plain table (``[fluid]``), a table of named tables (``[boundary.<patch>]``) or an array of
tables (``[[bubbles.inject]]``).  A section may have a *discriminator* key (``type``) whose
value adds variant keys (``[boundary.inlet] type = "velocity_inlet"`` allows ``velocity``).

Other modules extend it (PyFR's plugins register their config sections the same way)::

    from ufvm.case.schema import Key, register_key, register_section, register_variant
    register_key("solver", Key("poisson_smoother", "str", "gauss_seidel", "AMG smoother",
                               choices=["gauss_seidel", "jacobi"]))
    register_variant("boundary", "my_bc", [Key("value", "float", 0.0, "fixed value", unit="Pa")])

Allowed names may be a callable returning the current names of a registry defined elsewhere
(:func:`registry_names`), so ``ufvm.flow.bc``'s registry is the source of truth for BC names.

``python -m ufvm.case.schema --markdown > docs/case-reference.md`` regenerates the reference.
"""

from __future__ import annotations

import copy
import difflib
import importlib
import math
import sys
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, Union

from ufvm.errors import CaseError


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""Default of a key that the case file must give."""

Choices = Union[Sequence[str], Callable[[], Sequence[str]], None]


@dataclass
class Key:
    """One case-file key.

    ``type`` is one of ``float int bool str path vec3 table list[float] list[int] list[str]``
    or a union written ``a|b``; a quoted member (``vec3|'fluid'``) is a literal string.
    ``default`` is ``REQUIRED`` (must be given), ``None`` (optional, left ``None``) or a value.
    ``choices`` (names, or a callable returning them) restrict strings; ``min``/``max``
    restrict numbers (elementwise for lists).  ``check(value) -> str | None`` is an extra
    test returning an error message.
    """

    name: str
    type: str
    default: Any = None
    doc: str = ""
    unit: str = ""
    choices: Choices = None
    min: float | None = None
    max: float | None = None
    min_inclusive: bool = True
    max_inclusive: bool = True
    check: Callable[[Any], str | None] | None = None
    choices_doc: str = ""  # where the names come from (for the reference)
    list_names_in_doc: bool = True  # False: the reference gives only choices_doc

    def allowed_names(self) -> list[str] | None:
        if self.choices is None:
            return None
        names = self.choices() if callable(self.choices) else self.choices
        return list(names)

    def range_text(self) -> str:
        if self.min is None and self.max is None:
            return ""
        lo = "" if self.min is None else ("[" if self.min_inclusive else "(") + f"{self.min:g}"
        hi = "" if self.max is None else f"{self.max:g}" + ("]" if self.max_inclusive else ")")
        if self.min is None:
            return ("<= " if self.max_inclusive else "< ") + f"{self.max:g}"
        if self.max is None:
            return (">= " if self.min_inclusive else "> ") + f"{self.min:g}"
        return f"{lo}, {hi}"


@dataclass
class Section:
    """A group of keys.  ``kind``: ``table`` | ``named`` (table of named tables, e.g.
    ``boundary.<patch>``) | ``array`` (array of tables, e.g. ``[[bubbles.inject]]``)."""

    path: str
    doc: str = ""
    keys: dict[str, Key] = field(default_factory=dict)
    sections: dict[str, "Section"] = field(default_factory=dict)
    kind: str = "table"
    discriminator: str | None = None
    variants: dict[str, list[Union[Key, "Section"]]] = field(default_factory=dict)
    variant_docs: dict[str, str] = field(default_factory=dict)
    entry_name: str = "name"  # what the names of a ``named`` section stand for
    omit_unset: bool = False  # leave out keys that are unset (None): tables become kwargs

    @property
    def name(self) -> str:
        return self.path.rsplit(".", 1)[-1]

    def add(self, item: Union[Key, "Section"]) -> None:
        if isinstance(item, Key):
            self.keys[item.name] = item
        else:
            self.sections[item.name] = item


# --------------------------------------------------------------------------------------
# registry of sections and the extension API

SCHEMA = Section("", "A ufvm case file.")


def get_section(path: str) -> Section:
    """The section at dotted ``path`` ("" is the root)."""
    sec = SCHEMA
    if not path:
        return sec
    for part in path.split("."):
        if part not in sec.sections:
            raise KeyError(f"no case-file section {path!r}")
        sec = sec.sections[part]
    return sec


def register_section(
    path: str,
    doc: str,
    keys: Iterable[Key] = (),
    *,
    kind: str = "table",
    discriminator: str | None = None,
    entry_name: str = "name",
    omit_unset: bool = False,
) -> Section:
    """Add a section at dotted ``path`` (its parent must exist); returns it.

    Registering an existing path adds the keys to it instead."""
    parent_path, _, name = path.rpartition(".")
    parent = get_section(parent_path)
    if kind not in ("table", "named", "array"):
        raise ValueError(f"section kind {kind!r}")
    if name in parent.sections:
        sec = parent.sections[name]
    else:
        sec = Section(path, doc, kind=kind, discriminator=discriminator, entry_name=entry_name,
                      omit_unset=omit_unset)
        parent.sections[name] = sec
    for k in keys:
        sec.add(k)
    return sec


def register_key(section: str, key: Key) -> None:
    """Add (or replace) a key in an existing section."""
    get_section(section).add(key)


def register_variant(section: str, value: str, items: Iterable[Union[Key, Section]] = (),
                     doc: str = "") -> None:
    """Keys allowed in ``section`` when its discriminator equals ``value``."""
    sec = get_section(section)
    if sec.discriminator is None:
        raise ValueError(f"section {section!r} has no discriminator")
    sec.variants.setdefault(value, [])
    for it in items:
        sec.variants[value] = [v for v in sec.variants[value] if v.name != it.name] + [it]
    if doc:
        sec.variant_docs[value] = doc


_checks: list[Callable[[dict, "Context"], None]] = []

EXTENSION_MODULES = [
    "ufvm.flow.bc", "ufvm.flow.initial", "ufvm.flow", "ufvm.analytic.flows", "ufvm.bubbles.forces",
    "ufvm.bubbles.integrate", "ufvm.coupling.modes", "ufvm.coupling.kernel", "ufvm.loop",
]
"""Modules that may extend the schema when imported; imported (if they exist) before
validation and documentation.  Append yours if it registers keys."""

_extensions_loaded = False


def _import_if_present(name: str):
    """``name`` imported, or None when that module (not one it imports) does not exist; a
    module that exists but fails to import raises (a broken model must not silently drop
    its names or its checks from validation)."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name and (name == e.name or name.startswith(e.name + ".")):
            return None
        raise


def load_extensions() -> None:
    """Import EXTENSION_MODULES once (missing ones are skipped; a broken one raises)."""
    global _extensions_loaded
    if _extensions_loaded:
        return
    _extensions_loaded = True  # set first: an extension that validates while it imports
    try:
        for name in EXTENSION_MODULES:
            _import_if_present(name)
    except BaseException:  # a broken one raises again at the next validation, never skipped
        _extensions_loaded = False
        raise


def register_check(fn: Callable[[dict, "Context"], None]) -> Callable:
    """Add a whole-case check ``fn(case, ctx)`` run after key validation; it raises
    ``ctx.error(message, key)``.  Usable as a decorator."""
    _checks.append(fn)
    return fn


def registry_names(modules: Sequence[str], words: Sequence[str],
                   fallback: Sequence[str]) -> Callable[[], list[str]]:
    """A ``choices`` callable: the names of the first :class:`ufvm.registry.Registry` found
    in ``modules`` whose ``kind`` contains one of ``words``; ``fallback`` while no such
    registry can be imported (or it is still empty)."""

    def names() -> list[str]:
        from ufvm.registry import Registry

        for mod_name in modules:
            mod = _import_if_present(mod_name)
            if mod is None:
                continue
            for obj in vars(mod).values():
                if isinstance(obj, Registry) and any(w in obj.kind.lower() for w in words):
                    found = obj.names()
                    if found:
                        return found
        return list(fallback)

    names.__doc__ = f"registered in {', '.join(modules)}"
    return names


# --------------------------------------------------------------------------------------
# validation


@dataclass
class Context:
    """Where a value came from, for error messages."""

    file: str = "<case>"
    base_dir: Path | None = None
    overrides: tuple[str, ...] = ()

    def source(self, key: str | None) -> str:
        if key is not None:
            for ov in self.overrides:
                if key == ov or key.startswith(ov + ".") or ov.startswith(key + "."):
                    return "--set"
        return self.file

    def error(self, message: str, key: str | None = None) -> CaseError:
        return CaseError(message, file=self.source(key), key=key)


def _short(v: Any, n: int = 60) -> str:
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."


def _tname(v: Any) -> str:
    return {bool: "bool", int: "int", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(v), type(v).__name__)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_TYPE_TEXT = {
    "float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
    "path": "a file path (string)", "vec3": "an array of 3 numbers", "table": "a table",
    "list[float]": "an array of numbers", "list[int]": "an array of integers",
    "list[str]": "an array of strings", "list": "an array",
}


def type_text(t: str) -> str:
    parts = []
    for member in t.split("|"):
        if member.startswith("'"):
            parts.append(f'"{member.strip(chr(39))}"')
        else:
            parts.append(_TYPE_TEXT.get(member, member))
    return " or ".join(parts)


class _Mismatch(Exception):
    pass


def _coerce(t: str, v: Any) -> Any:
    """Value ``v`` as type member ``t``, or raise _Mismatch."""
    if t.startswith("'"):
        if v == t.strip("'"):
            return v
        raise _Mismatch
    if t == "float":
        if _is_num(v):
            return float(v)
        raise _Mismatch
    if t == "int":
        if isinstance(v, int) and not isinstance(v, bool):
            return v
        raise _Mismatch
    if t == "bool":
        if isinstance(v, bool):
            return v
        raise _Mismatch
    if t in ("str", "path"):
        if isinstance(v, str):
            return v
        raise _Mismatch
    if t == "table":
        if isinstance(v, dict):
            return copy.deepcopy(v)
        raise _Mismatch
    if t == "list":  # an array of anything (a study's swept values)
        if isinstance(v, list):
            return copy.deepcopy(v)
        raise _Mismatch
    if t == "vec3":
        if isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v):
            return [float(x) for x in v]
        raise _Mismatch
    if t.startswith("list[") and t.endswith("]"):
        inner = t[5:-1]
        if isinstance(v, list):
            return [_coerce(inner, x) for x in v]
        raise _Mismatch
    raise ValueError(f"schema type {t!r} unknown")  # a schema bug, not a user error


def _numbers(v: Any) -> list[float]:
    if _is_num(v):
        return [v]
    if isinstance(v, list):
        return [x for x in v if _is_num(x)]
    return []


def check_value(key: Key, value: Any, dotted: str, ctx: Context) -> Any:
    """Validate one value against ``key``; returns the normalised value."""
    out = None
    for member in key.type.split("|"):
        try:
            out = _coerce(member, value)
            break
        except _Mismatch:
            continue
    else:
        raise ctx.error(f"expected {type_text(key.type)}, got {_short(value)} "
                        f"({_tname(value)})", dotted)
    for x in _numbers(out):
        if isinstance(x, float) and not math.isfinite(x):
            raise ctx.error(f"value {_short(value)} is not finite", dotted)
        bad = (
            (key.min is not None and (x < key.min or (x == key.min and not key.min_inclusive)))
            or (key.max is not None and (x > key.max or (x == key.max and not key.max_inclusive)))
        )
        if bad:
            unit = f" {key.unit}" if key.unit else ""
            raise ctx.error(f"value {_short(value)} out of range: allowed {key.range_text()}"
                            f"{unit}", dotted)
    names = key.allowed_names()
    if names is not None:
        strs = [out] if isinstance(out, str) else [x for x in out if isinstance(x, str)] \
            if isinstance(out, list) else []
        literals = [m.strip("'") for m in key.type.split("|") if m.startswith("'")]
        for s in strs:
            if s not in names and s not in literals:
                close = difflib.get_close_matches(s, names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise ctx.error(f"unknown name {s!r}{hint} (allowed: {', '.join(names)})",
                                dotted)
    if key.check is not None:
        msg = key.check(out)
        if msg:
            raise ctx.error(msg, dotted)
    return out


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _validate_table(sec: Section, data: Any, dotted: str, ctx: Context) -> dict:
    if not isinstance(data, dict):
        raise ctx.error(f"expected a table, got {_short(data)} ({_tname(data)})",
                        dotted or None)
    items: dict[str, Union[Key, Section]] = {**sec.keys, **sec.sections}
    other_variants: dict[str, list[str]] = {}
    if sec.discriminator is not None:
        dkey = sec.keys[sec.discriminator]
        dval = data.get(sec.discriminator, dkey.default)
        if dval is REQUIRED:
            raise ctx.error(f"missing required key {_join(dotted, sec.discriminator)!r}",
                            _join(dotted, sec.discriminator))
        dval = check_value(dkey, dval, _join(dotted, sec.discriminator), ctx)
        for vname, vitems in sec.variants.items():
            if vname == dval:
                items.update({it.name: it for it in vitems})
            else:
                for it in vitems:
                    other_variants.setdefault(it.name, []).append(vname)
    for k in data:
        if k in items:
            continue
        if not isinstance(k, str):  # pragma: no cover - TOML keys are strings
            raise ctx.error(f"key {k!r} is not a string", dotted or None)
        full = _join(dotted, k)
        if k in other_variants:
            raise ctx.error(
                f"unknown key {full!r}: {k!r} is only valid when "
                f"{sec.discriminator} is one of {', '.join(map(repr, other_variants[k]))} "
                f"(here {sec.discriminator} = {data.get(sec.discriminator)!r})", full)
        close = difflib.get_close_matches(k, list(items), n=1, cutoff=0.6)
        hint = f"; did you mean {_join(dotted, close[0])!r}?" if close else ""
        valid = ", ".join(sorted(items)) or "(none)"
        where = f"[{dotted}]" if dotted else "the top level"
        raise ctx.error(f"unknown key {full!r}{hint} (valid keys in {where}: {valid})", full)
    out: dict[str, Any] = {}
    for name, item in items.items():
        full = _join(dotted, name)
        if isinstance(item, Key):
            if name in data:
                out[name] = check_value(item, data[name], full, ctx)
            elif item.default is REQUIRED:
                raise ctx.error(f"missing required key {full!r} ({item.doc})", full)
            elif item.default is None and sec.omit_unset:
                continue
            else:
                out[name] = copy.deepcopy(item.default)
        else:
            out[name] = _validate_section(item, data.get(name), full, ctx)
    return out


def _validate_section(sec: Section, data: Any, dotted: str, ctx: Context) -> Any:
    if sec.kind == "table":
        return _validate_table(sec, {} if data is None else data, dotted, ctx)
    if sec.kind == "named":
        if data is None:
            return {}
        if not isinstance(data, dict):
            raise ctx.error(f"expected a table of [{dotted}.<{sec.entry_name}>] tables, got "
                            f"{_short(data)} ({_tname(data)})", dotted)
        return {n: _validate_table(sec, v, f"{dotted}.{n}", ctx) for n, v in data.items()}
    # array of tables
    if data is None:
        return []
    if not isinstance(data, list):
        raise ctx.error(f"expected an array of tables ([[{dotted}]]), got {_short(data)} "
                        f"({_tname(data)})", dotted)
    return [_validate_table(sec, v, f"{dotted}[{i}]", ctx) for i, v in enumerate(data)]


def validate(raw: Any, file: str = "<case>", base_dir: Path | None = None,
             overrides: Sequence[str] = ()) -> dict:
    """Validate a parsed case (dict) and return it with every default filled in.

    ``file`` names the source in errors; ``base_dir`` resolves relative paths; ``overrides``
    are the dotted keys that came from ``--set`` (errors on them name "--set").
    Raises :class:`ufvm.errors.CaseError` on the first problem."""
    load_extensions()
    ctx = Context(file, base_dir, tuple(overrides))
    case = _validate_table(SCHEMA, raw, "", ctx)
    _resolve_paths(SCHEMA, case, ctx)
    for chk in _checks:
        chk(case, ctx)
    return case


def validate_section(sec: Section, raw: Any, file: str, overrides: Sequence[str] = (),
                     base_dir: Path | None = None) -> dict:
    """Validate ``raw`` against another tree of sections built with the same engine (a
    study file: :mod:`ufvm.study.sweep`): unknown keys with the closest valid one, types,
    ranges, names; errors name ``file`` (or "--set" for the ``overrides`` keys)."""
    ctx = Context(file, base_dir, tuple(overrides))
    out = _validate_table(sec, raw, "", ctx)
    _resolve_paths(sec, out, ctx)
    return out


def _resolve_paths(sec: Section, data: Any, ctx: Context) -> None:
    if ctx.base_dir is None:
        return
    entries = [data] if sec.kind == "table" else (
        list(data.values()) if sec.kind == "named" else list(data))
    for entry in entries:
        for name, key in sec.keys.items():
            v = entry.get(name)
            if key.type == "path" and isinstance(v, str) and v and not Path(v).is_absolute():
                entry[name] = str((ctx.base_dir / v).resolve())
        for name, child in sec.sections.items():
            if name in entry:
                _resolve_paths(child, entry[name], ctx)


# --------------------------------------------------------------------------------------
# the built-in sections

def _pair(v: str) -> str | None:
    a, sep, b = v.partition(":")
    if not sep or not a or not b or ":" in b:
        return f"periodic pair {v!r} must be written \"a:b\" (two patch names)"
    if a == b:
        return f"periodic pair {v!r} pairs a patch with itself"
    return None


def _node_map(v):
    """mesh.node_map: a known map with its parameters (ufvm.mesh.node_map.NODE_MAPS)."""
    import inspect

    from ufvm.mesh.node_map import NODE_MAPS

    if not isinstance(v, dict) or "type" not in v:
        return "expected a table {type = NAME, ...}"
    if v["type"] not in NODE_MAPS.names():
        close = difflib.get_close_matches(str(v["type"]), NODE_MAPS.names(), n=1)
        return f"unknown node map {v['type']!r}" + (f"; did you mean {close[0]!r}?" if close else
                                                     f" (known: {', '.join(NODE_MAPS.names())})")
    want = set(inspect.signature(NODE_MAPS.get(v["type"])).parameters)
    got = set(v) - {"type"}
    if got != want:
        return f"node map {v['type']!r} takes {', '.join(sorted(want))} (got {', '.join(sorted(got)) or 'none'})"
    if not all(isinstance(v[k], (int, float)) and not isinstance(v[k], bool) for k in got):
        return "its parameters are numbers"
    return None


def _pairs(vs: list[str]) -> str | None:
    for v in vs:
        msg = _pair(v)
        if msg:
            return msg
    return None


def _mesh_generators() -> list[str]:
    """Shipped gmsh meshes (ufvm/mesh/library/<name>.py) and structured generators."""
    from ufvm.mesh import library  # not ufvm.case.loader: no import cycle

    names: set[str] = set(library.names())
    gen = importlib.import_module("ufvm.mesh.generate")
    names.update(n for n, f in vars(gen).items()
                 if callable(f) and not n.startswith("_")
                 and getattr(f, "__module__", "") == gen.__name__ and n[0].islower())
    return sorted(names)


_INITIAL = registry_names(["ufvm.flow.initial", "ufvm.analytic.flows"],
                          ["initial", "analytic flow"],
                          ["quiescent", "taylor_green", "gaussian", "rankine", "lamb_oseen"])
_ANALYTIC = registry_names(["ufvm.analytic.flows", "ufvm.analytic"], ["flow", "analytic"],
                           ["quiescent", "solid_body", "gaussian", "rankine", "lamb_oseen",
                            "taylor_green"])
_BCS = registry_names(["ufvm.flow.bc", "ufvm.flow"], ["boundary", "bc"],
                      ["wall", "moving_wall", "slip", "symmetry", "periodic", "velocity_inlet",
                       "convective_outlet", "pressure_reference"])
_DRAG = registry_names(["ufvm.bubbles.forces", "ufvm.bubbles"], ["drag"],
                       ["schiller_naumann", "stokes", "none"])
_LIFT = registry_names(["ufvm.bubbles.forces", "ufvm.bubbles"], ["lift"],
                       ["sridhar_katz", "constant", "none"])
_COUPLING = registry_names(["ufvm.coupling.modes", "ufvm.coupling"], ["coupling"],
                           ["one-way", "two-way", "volumetric"])
_INTEGRATORS = registry_names(["ufvm.bubbles.integrate", "ufvm.bubbles"],
                              ["integrat", "scheme", "tableau"], ["rk3"])


def _build_default_schema() -> None:
    K = Key
    register_section("case", "What this case is and what it reproduces.", [
        K("name", "str", "", "short name of the case; names the output folder runs/<name> (default: "
          "the case file's name without .toml, e.g. mycase for mycase.toml; for a file named "
          "case.toml, its folder's name)"),
        K("description", "str", "", "one or two sentences: the physics and the setup"),
        K("reproduces", "str", "", "paper section / figure / table this case reproduces"),
        K("cost", "str", "", "expected cost, e.g. '2 min on 4 cores'"),
    ])
    register_section("mesh", "The mesh: a file, or a shipped generator and resolution. "
                     "Not needed when flow.mode = \"analytic\".  A shipped mesh is built with "
                     "gmsh once into the mesh cache and reused: `$UFVM_MESH_CACHE` if set, else "
                     "meshes/cache/ of a source checkout, else `$XDG_CACHE_HOME/ufvm/meshes` "
                     "(default ~/.cache/ufvm/meshes).", [
        K("file", "path", None, "gmsh .msh file or native .npz cache (relative to the case "
          "file)"),
        K("generator", "str", None, "shipped mesh (ufvm/mesh/library/<name>.py) or structured "
          "generator (ufvm.mesh.generate)", choices=_mesh_generators,
          choices_doc="a name listed by `ufvm mesh list`, or a function of "
          "ufvm.mesh.generate (e.g. `box`)", list_names_in_doc=False),
        K("resolution", "str|int", None, "resolution passed to the generator (name or cell "
          "count)"),
        K("params", "table", {}, "extra keyword arguments for a ufvm.mesh.generate "
          "generator"),
        K("periodic", "list[str]", [], "periodic patch pairs \"a:b\" merged into internal "
          "faces", check=_pairs),
        K("node_map", "table", None, "the nodes of the .msh (mesh.file or a shipped generator) "
          "moved before it is read, or those of a ufvm.mesh.generate box before its cells are "
          "made (the map must keep the box's sides): {type = \"radial\", a, radius} (r -> R f(r/R), f(s) = s + a s "
          "(s - 1): graded toward the centre) or {type = \"sine\", a} (x, y -> x + a sin x: the "
          "periodic grading of the Taylor-Green box); ufvm.mesh.node_map", check=_node_map),
    ])
    register_section("fluid", "Liquid properties (water by default).", [
        K("rho", "float", 1000.0, "liquid density rho_l", unit="kg/m^3", min=0.0,
          min_inclusive=False),
        K("mu", "float", 1.0e-3, "liquid dynamic viscosity mu_l", unit="Pa s", min=0.0),
    ])
    register_section("physics", "Body forces.", [
        K("gravity", "vec3", [0.0, -9.81, 0.0], "gravity vector g (the paper's g = +9.81 "
          "'down' is the vector (0, -9.81, 0))", unit="m/s^2"),
    ])
    register_section("time", "Time stepping of the flow.", [
        K("dt", "float", None, "flow time step (required unless adaptive = true); paper: "
          "4e-4 s", unit="s", min=0.0, min_inclusive=False),
        K("end", "float", REQUIRED, "end time", unit="s", min=0.0, min_inclusive=False),
        K("cfl", "float", 0.5, "target Courant number when adaptive = true", min=0.0,
          min_inclusive=False),
        K("adaptive", "bool", False, "choose dt from cfl each step"),
        K("dt_max", "float", None, "largest dt when adaptive = true", unit="s", min=0.0,
          min_inclusive=False),
        K("max_steps", "int", None, "stop after this many steps (safety limit)", min=1),
    ])
    register_section("initial", "Initial condition of the flow (Navier-Stokes mode), by name.", [
        K("type", "str", "quiescent", "initial-condition name",
          choices=_INITIAL, choices_doc="ufvm.flow.initial registry"),
        K("params", "table", {}, "keyword arguments of the initial condition (e.g. gamma, "
          "r_c, center)"),
    ], discriminator="type")
    register_section("boundary", "Boundary condition of each mesh patch "
                     "([boundary.<patch>], patch = physical group name). The keys are the "
                     "arguments of the condition in ufvm.flow.bc; keys left unset are left "
                     "out of the validated table, so the condition's own default applies.", [
        K("type", "str", REQUIRED, "boundary-condition name", choices=_BCS,
          choices_doc="ufvm.flow.bc registry"),
    ], kind="named", discriminator="type", entry_name="patch", omit_unset=True)
    register_variant("boundary", "wall", [], "no-slip wall, u = 0")
    register_variant("boundary", "moving_wall", [
        K("velocity", "vec3", REQUIRED, "wall velocity", unit="m/s")],
        "no-slip wall moving with a constant velocity (tangential part used)")
    register_variant("boundary", "slip", [], "free slip: u.n = 0, zero shear")
    register_variant("boundary", "symmetry", [], "symmetry plane")
    register_variant("boundary", "periodic", [], "periodic (pair listed in mesh.periodic)")
    register_variant("boundary", "velocity_inlet", [
        K("profile", "str", "constant", "inflow speed U(t, x): constant value, polynomial in "
          "t (Table IV) or an expression", choices=["constant", "polynomial", "expression"]),
        K("value", "float", 0.0, "constant profile: inflow speed U", unit="m/s"),
        K("coefficients", "list[float]", None, "polynomial profile: U(t) = C sum_i a_i "
          "t^(n-i), coefficients [a_1..a_n] highest power first (default: Table IV)"),
        K("C", "float", 1.0, "polynomial profile: scale factor C"),
        K("t_end", "float", None, "polynomial profile: U = 0 after this time (default: never)",
          unit="s", min=0.0),
        K("expression", "str", None, "expression profile: U of t, x, y, z with numpy "
          "functions, e.g. \"0.1*sin(t)\""),
        K("direction", "vec3", None, "inflow direction (default: the inward normal)"),
        K("mask", "str", None, "expression of x, y, z, t multiplying the profile, e.g. "
          "\"y < 0.1\""),
    ], "prescribed inflow velocity U(t, x) * direction")
    register_variant("boundary", "convective_outlet", [
        K("U", "float", None, "convective velocity U_c of du/dt + U_c du/dn = 0 "
          "(default: the mean outflow velocity)", unit="m/s", min=0.0),
    ], "convective outflow with a global mass-balance correction")
    register_variant("boundary", "pressure_reference", [
        K("value", "float", 0.0, "reference (dynamic) pressure", unit="Pa"),
    ], "fixed pressure; zero-gradient velocity")
    register_section("solver", "Linear solvers.", [
        K("poisson_tol", "float", 1.0e-8, "relative residual tolerance of the pressure "
          "Poisson solve", min=0.0, min_inclusive=False, max=1.0),
        K("poisson_maxiter", "int", 200, "maximum AMG-preconditioned iterations", min=1),
        K("poisson_smoother", "str", None, "smoother of the Poisson AMG cycle: chebyshev (the default: "
          "thread-parallel, bitwise on any thread count; its eigenvalue set-up is slow on large meshes, "
          "44 s at 1e6 cells) or gauss_seidel (serial sweeps; 7.4 s set-up at 1e6; results/benchmarks)",
          choices=["chebyshev", "gauss_seidel"]),
        K("amg", "str", "smoothed_aggregation", "pyamg hierarchy",
          choices=["smoothed_aggregation", "ruge_stuben"]),
        K("momentum_solver", "str", "bicgstab", "solver of the implicit momentum system",
          choices=["bicgstab", "gmres", "direct", "jacobi"]),
        K("momentum_tol", "float", 1.0e-10, "relative tolerance of the momentum solve",
          min=0.0, min_inclusive=False, max=1.0),
        K("threads", "int", 0, "numba threads (0 = all cores)", min=0),
        K("face_interp", "str", "auto", "predicted face velocity u^_N (A.2-A.4): auto = compact "
          "on orthogonal cells with face centroids midway between cell centroids (uniform hex), "
          "increment on other orthogonal cells (split-box prisms, graded hex), relaxed on "
          "non-orthogonal cells (tets, Delaunay prisms); relaxed = the face memory relaxes to a "
          "Rhie-Chow offset over face_tau, or over face_tau_strain strain times 1/max|grad u| "
          "(docs/decisions.md); consistent = the face increment of the pressure-free predictor "
          "(cell_velocity = faces only; its auto choice there); relaxed2 = relaxed with the "
          "non-orthogonal pressure correction second order in time (two pressure solves)",
          choices=["auto", "compact", "increment", "paper", "relaxed", "consistent", "relaxed2"]),
        K("pressure_gradient", "str", "auto", "cell pressure gradient of A.8: a6 = the paper's "
          "least-squares reconstruction from the face-normal gradients (momentum conserved on "
          "orthogonal hex grids only), a6_conservative = A.6 minus the uniform vector that makes "
          "its cell sum the boundary pressure force (momentum conserved exactly on any cell), "
          "gauss = Green-Gauss of one face pressure per face (conservative; unstable at steady "
          "state on tets); auto = a6 on orthogonal hex, a6_conservative elsewhere "
          "(docs/decisions.md); fit = the least-squares fit of a linear field to the face-normal "
          "gradients (the auto choice with cell_velocity = faces)",
          choices=["auto", "a6", "a6_conservative", "gauss", "fit"]),
        K("poisson_guess", "str", "extrapolate", "initial guess of the pressure solve: p "
          "extrapolated linearly in time, or the previous p (same converged answer to the "
          "tolerance; fewer iterations with extrapolate)", choices=["extrapolate", "previous"]),
        K("face_tau", "float", None, "fixed relaxation time of the face memory (face_interp = "
          "\"relaxed\" only; default: face_tau_strain / max|grad u|)", unit="s", min=0.0, min_inclusive=False),
        K("face_tau_strain", "float", 1.0, "relaxed face velocity without face_tau: the memory "
          "relaxes over this many strain times 1/max|grad u| of the current flow",
          min=0.0, min_inclusive=False),
        K("face_lambda", "float", None, "Rhie-Chow time of the relaxed face velocity (default: "
          "face_tau; stable for face_lambda < 2 face_tau)", unit="s", min=0.0, min_inclusive=False),
        K("nonorth", "str", None, "non-orthogonal correction of the face-normal gradients: corrected "
          "(deferred correction, the solver's default), reconstruct, none", choices=["corrected", "reconstruct",
                                                                                   "none"]),
        K("nonorth_iters", "int", None, "passes of the deferred non-orthogonal correction (solver default 2)",
          min=0, max=20),
        K("transpose", "bool", None, "include the transpose (grad u)^T viscous term (solver default true)"),
        K("a6_boundary", "str", None, "A.6 rows of wall faces: neumann (P' = 0, the solver's default), lsq, "
          "lagged, drop", choices=["neumann", "lsq", "lagged", "drop"]),
        K("momentum_backend", "str", None, "implicit momentum solve: numba (the solver's default) or scipy",
          choices=["numba", "scipy"]),
        K("cell_velocity", "str", None, "the cell velocity u^{n+1}: a8 = the paper's A.8 (the solver's "
          "default, auto), faces = the least-squares fit of a linear field to the new face velocities "
          "with the consistent face scheme (second order in space and time on prisms where A.8 is first "
          "order; not on tets; docs/decisions.md \"consistent face-velocity scheme\")",
          choices=["auto", "a8", "faces"]),
        K("convection_face", "str", None, "face value of the convected velocity: mean (skew-symmetric; "
          "the default with a8) or centroid (the mean moved to the face centroid; the default with faces)",
          choices=["auto", "mean", "centroid"]),
        K("face_fit", "str", None, "the fit of cell_velocity = faces: linear (default) or quadratic",
          choices=["linear", "quadratic"]),
    ])
    register_section("flow", "How the liquid velocity is obtained.", [
        K("mode", "str", "navier_stokes", "solve the Navier-Stokes equations, or prescribe "
          "an analytic flow (bubble-only run, no mesh needed)",
          choices=["navier_stokes", "analytic"]),
    ])
    register_section("flow.analytic", "The prescribed flow when mode = \"analytic\".", [
        K("name", "str", None, "analytic flow name", choices=_ANALYTIC,
          choices_doc="ufvm.analytic flow registry"),
        K("params", "table", {}, "parameters of the analytic flow (e.g. gamma, r_c, center)"),
    ])
    register_section("bubbles", "The Lagrangian bubbles (eqs 2-10) and their coupling.", [
        K("enabled", "bool", False, "track bubbles"),
        K("coupling", "str", "one-way", "one-way (passive), two-way (reaction force) or "
          "volumetric (reaction + Theta_l)", choices=_COUPLING,
          choices_doc="ufvm.coupling registry"),
        K("drag", "str", "schiller_naumann", "drag law (eq 7)", choices=_DRAG,
          choices_doc="ufvm.bubbles.forces drag registry"),
        K("lift", "str", "sridhar_katz", "lift law (eq 9)", choices=_LIFT,
          choices_doc="ufvm.bubbles.forces lift registry"),
        K("C_L", "float", 0.5, "lift coefficient for a constant-coefficient lift law"),
        K("C_AM", "float", 0.5, "added-mass coefficient (eq 10)", min=0.0),
        K("integrator", "str", "rk3", "bubble time integrator", choices=_INTEGRATORS,
          choices_doc="ufvm.bubbles.integrate registry"),
        K("dt", "float", None, "bubble sub-cycling time step (default: adaptive); paper: "
          "2e-6 s", unit="s", min=0.0, min_inclusive=False),
        K("adaptive", "bool", True, "choose the bubble step from the force time scales"),
        K("kernel_width", "float", 1.0, "Gaussian kernel width sigma (eq A.9)", min=0.0,
          min_inclusive=False),
        K("kernel_width_unit", "str", "cells", "unit of kernel_width",
          choices=["m", "cells", "diameters"]),
        K("theta_min", "float", 0.0, "lower clip of the liquid volume fraction Theta_l",
          min=0.0, max=1.0, max_inclusive=False),
        K("seed", "int", 0, "random seed for injections with a spread", min=0),
    ])
    register_section("bubbles.inject", "Bubble injections ([[bubbles.inject]], one table "
                     "each).", [
        K("position", "vec3", REQUIRED, "injection position", unit="m"),
        K("velocity", "vec3|'fluid'", "fluid", "initial velocity, or \"fluid\" = the liquid "
          "velocity there", unit="m/s"),
        K("diameter", "float", REQUIRED, "bubble diameter d_b", unit="m", min=0.0,
          min_inclusive=False),
        K("density", "float", 1.2, "bubble (gas) density rho_b", unit="kg/m^3", min=0.0),
        K("time", "float", 0.0, "time of the first release", unit="s", min=0.0),
        K("count", "int", 1, "number of bubbles released", min=1),
        K("interval", "float", 0.0, "time between successive releases of count > 1",
          unit="s", min=0.0),
        K("spread", "float", 0.0, "random radius around position for each release",
          unit="m", min=0.0),
    ], kind="array")
    register_section("output", "Field output (VTU/VTP/PVD) cadence and content.  The run folder "
                     "gets fields.pvd (vtk/fields_*.vtu: the cell arrays of `fields`) and, with "
                     "bubbles, bubbles.pvd (vtk/bubbles_*.vtp: one point per bubble with velocity "
                     "[m/s], diameter [m], id, cell (the cell index it was last found in) and status: "
                     "0 active, 1 left through an outlet, 2 stuck to a wall, 3 lost outside "
                     "the mesh).  Every file carries its time (field data `TimeValue`) and each "
                     "array's unit (field data `units`, e.g. `velocity [m/s]`); the times in the "
                     ".pvd files are the steps' times rounded to 12 significant digits, so a reader "
                     "finds a frame by its time (pyvista: `reader.set_active_time_value(0.3)`).", [
        K("every_steps", "int", None, "write every N flow steps", min=1),
        K("every_time", "float", None, "write every this much simulated time", unit="s",
          min=0.0, min_inclusive=False),
        K("fields", "list[str]", ["velocity", "pressure", "vorticity", "theta_l"],
          "cell fields written to VTU (units in the file's field data \"units\")",
          choices=["velocity", "pressure", "vorticity", "omega_z", "theta_l", "void_fraction", "grad_p"],
          choices_doc="velocity [m/s], pressure [Pa, dynamic], vorticity [1/s], omega_z [1/s], theta_l [1], "
                      "void_fraction [1] = 1 - theta_l, grad_p [Pa/m]"),
        K("vtk", "bool", True, "write VTU (cells) / VTP (bubbles) / PVD (series)"),
        K("bubble_tracks", "bool", True, "write bubble positions at every output"),
    ])
    register_section("checkpoint", "Restart files.", [
        K("every_steps", "int", 1000, "write a checkpoint every N steps (0 = only at the "
          "end and on SIGTERM)", min=0),
        K("keep", "int", 2, "keep the newest K checkpoints", min=1),
    ])
    register_section("monitors", "Watchdogs that stop a failing run with a clear reason.", [
        K("every_steps", "int", 1, "run the monitors every N steps", min=1),
        K("check_nan", "bool", True, "stop on NaN/Inf in any field"),
        K("cfl_max", "float", 1.0, "stop when the Courant number exceeds this", min=0.0,
          min_inclusive=False),
        K("poisson_must_converge", "bool", True, "stop when the Poisson solve misses its "
          "tolerance"),
        K("theta_l_min", "float", 0.5, "stop when Theta_l falls below this (dilute model; docs/decisions.md \"Coupling: Theta_l bound\")", min=0.0,
          max=1.0),
        K("lost_bubbles", "bool", True, "stop when a bubble is in no cell (and did not "
          "leave through an outlet)"),
    ])
    register_section("plugins", "Extra plugins of the time loop ([[plugins]], one table each; "
                     "ufvm.plugins): samplers that write a CSV into the run folder, the step log.",
                     [K("type", "str", REQUIRED, "plugin name", choices=["probe_csv", "step_log"])],
                     kind="array", discriminator="type")
    register_variant("plugins", "probe_csv", [
        K("every", "int", 1, "steps between rows", min=1),
        K("file", "str", "probes.csv", "CSV file in the run folder",
          check=lambda v: None if _SAFE_NAME.match(v) and ".." not in v else
          f"{v!r} is not a plain file name"),
        K("quantities", "list[str]", ["kinetic_energy", "max_velocity"], "columns after step and t",
          choices=["kinetic_energy", "max_velocity", "cfl", "liquid_momentum", "n_bubbles", "vortex_centre"],
          choices_doc="kinetic_energy [J], max_velocity [m/s], cfl [1], liquid_momentum [kg m/s] (3 columns), "
                      "n_bubbles, vortex_centre [m] (x, y: eq-28 centroid)"),
        K("vortex_radius", "float", 0.0229, "vortex_centre: window radius about the previous centre", unit="m",
          min=0.0, min_inclusive=False),
        K("vortex_sense", "int", -1, "vortex_centre: sign of omega_z of the vortex", min=-1, max=1),
    ], doc="a row of quantities every N steps (probes.csv)")
    register_variant("plugins", "step_log", [
        K("every", "int", 100, "steps between ufvm.log step lines", min=1),
    ], doc="the ufvm.log step line every N steps (the run has one every 100 steps already)")


_build_default_schema()


@register_check
def _check_mesh_and_flow(case: dict, ctx: Context) -> None:
    mesh, flow = case["mesh"], case["flow"]
    if flow["mode"] == "analytic":
        if not flow["analytic"]["name"]:
            raise ctx.error("flow.mode = \"analytic\" needs flow.analytic.name",
                            "flow.analytic.name")
        return
    if mesh["file"] and mesh["generator"]:
        raise ctx.error("give either mesh.file or mesh.generator, not both", "mesh.generator")
    if not mesh["file"] and not mesh["generator"]:
        raise ctx.error("missing mesh: give mesh.file or mesh.generator (or flow.mode = "
                        "\"analytic\")", "mesh.file")


@register_check
def _check_time(case: dict, ctx: Context) -> None:
    t = case["time"]
    if t["dt"] is None and not t["adaptive"]:
        raise ctx.error("missing time.dt (required unless time.adaptive = true)", "time.dt")
    if t["dt"] is not None and t["dt"] > t["end"]:
        raise ctx.error(f"time.dt = {t['dt']:g} s is larger than time.end = {t['end']:g} s",
                        "time.dt")


@register_check
def _check_output(case: dict, ctx: Context) -> None:
    o = case["output"]
    if o["every_steps"] is not None and o["every_time"] is not None:
        raise ctx.error("give either output.every_steps or output.every_time, not both",
                        "output.every_time")


@register_check
def _check_periodic(case: dict, ctx: Context) -> None:
    paired = {n for p in case["mesh"]["periodic"] for n in p.split(":")}
    for patch, bc in case["boundary"].items():
        if bc["type"] == "periodic" and patch not in paired:
            raise ctx.error(f"patch {patch!r} has type \"periodic\" but is in no "
                            f"mesh.periodic pair", f"boundary.{patch}.type")
    for p in paired:
        if p in case["boundary"] and case["boundary"][p]["type"] != "periodic":
            raise ctx.error(f"patch {p!r} is listed in mesh.periodic but has type "
                            f"{case['boundary'][p]['type']!r}", f"boundary.{p}.type")


def _exc_text(e: BaseException) -> str:
    return str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)


@register_check
def _check_model_params(case: dict, ctx: Context) -> None:
    """Build the analytic flow / initial condition from its params once, so that a
    misspelled parameter is a case error now rather than a traceback later."""
    flow = case["flow"]
    if flow["mode"] == "analytic" and flow["analytic"]["name"]:
        make_flow = importlib.import_module("ufvm.analytic.flows").make_flow
        try:
            make_flow(flow["analytic"]["name"], flow["analytic"]["params"],
                      rho_l=case["fluid"]["rho"], mu_l=case["fluid"]["mu"])
        except Exception as e:  # the user's parameters: a case error naming them
            raise ctx.error(_exc_text(e), "flow.analytic.params") from None
    if flow["mode"] == "navier_stokes":
        make_bc = importlib.import_module("ufvm.flow.bc").make_bc
        for patch, spec in case["boundary"].items():
            kwargs = {k: v for k, v in spec.items() if v is not None and k != "type"}
            try:
                make_bc({"type": spec["type"], **kwargs})
            except Exception as e:
                raise ctx.error(f"boundary condition {spec['type']!r}: {_exc_text(e)}",
                                f"boundary.{patch}") from None
        reg = importlib.import_module("ufvm.flow.initial").INITIAL_CONDITIONS
        name = case["initial"]["type"]
        if name in reg:
            try:
                f = reg.get(name)(**case["initial"]["params"])
                if callable(f):  # evaluate once at two points: bad values fail now
                    import warnings

                    import numpy as np

                    with np.errstate(all="ignore"), warnings.catch_warnings():
                        warnings.simplefilter("ignore")  # a singular point is not an error
                        u, p = f(np.array([[0.0, 0.0, 0.0], [1e-3, 2e-3, 0.0]]))
                        np.asarray(u, float)
                        if p is not None:
                            np.asarray(p, float)
            except Exception as e:
                raise ctx.error(f"initial condition {name!r}: {_exc_text(e)}",
                                "initial.params") from None


_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}$")


@register_check
def _check_case_name(case: dict, ctx: Context) -> None:
    """case.name becomes the default output folder runs/<name>: a plain name only."""
    n = case["case"]["name"]
    if n and (not _SAFE_NAME.match(n) or ".." in n):
        raise ctx.error(f"{n!r} is not a plain name (letters, digits, '_', '-', '.'; no '/', "
                        "no '..', at most 100 characters): it names the output folder "
                        "runs/<name>", "case.name")


@register_check
def _check_viscosity(case: dict, ctx: Context) -> None:
    if case["bubbles"]["enabled"] and case["fluid"]["mu"] <= 0.0:
        raise ctx.error("fluid.mu = 0 (inviscid) cannot carry bubbles: the drag law and the "
                        "bubble time scale (eqs 6-7) divide by mu; give mu > 0 or "
                        "bubbles.enabled = false", "fluid.mu")


#: the most bubble sub-steps per flow step a case may ask for (fixed bubbles.dt, or the
#: adaptive step's bound 0.5 tau_b from the Stokes response time)
MAX_SUBSTEPS = 1.0e6
MIN_DIAMETER = 1.0e-9  # [m] below it the point-bubble volume underflows (d^3 ~ 1e-27)


@register_check
def _check_bubble_cost(case: dict, ctx: Context) -> None:
    """A received case cannot make one flow step cost more than MAX_SUBSTEPS bubble
    sub-steps (a run that never ends), nor give a bubble no mass or no volume."""
    b = case["bubbles"]
    if not b["enabled"]:
        return
    t = case["time"]
    dt = t["dt"] if not t["adaptive"] else (t["dt_max"] or t["dt"])
    rho_l, mu = case["fluid"]["rho"], case["fluid"]["mu"]
    if dt and b["dt"] and dt / b["dt"] > MAX_SUBSTEPS:
        raise ctx.error(f"bubbles.dt = {b['dt']:g} s asks for {dt / b['dt']:.3g} bubble "
                        f"sub-steps per flow step of {dt:g} s (at most {MAX_SUBSTEPS:g})",
                        "bubbles.dt")
    for k, inj in enumerate(b["inject"]):
        d, rho_b = inj["diameter"], inj["density"]
        if d < MIN_DIAMETER:
            raise ctx.error(f"diameter {d:g} m is below {MIN_DIAMETER:g} m (a point bubble of "
                            "no volume)", f"bubbles.inject[{k}].diameter")
        m = rho_b + b["C_AM"] * rho_l
        if m <= 0.0:
            raise ctx.error("density 0 with C_AM = 0: a bubble of no mass has no equation of "
                            "motion", f"bubbles.inject[{k}].density")
        if dt and b["dt"] is None and mu > 0.0:
            tau = m * d * d / (18.0 * mu)
            n = dt / (0.5 * tau)
            if n > MAX_SUBSTEPS:
                raise ctx.error(f"a bubble of {d:g} m relaxes in tau_b = {tau:.3g} s: the "
                                f"adaptive bubble step (<= tau_b / 2) needs {n:.3g} sub-steps "
                                f"per flow step of {dt:g} s (at most {MAX_SUBSTEPS:g}); give a "
                                "smaller time.dt or a larger diameter",
                                f"bubbles.inject[{k}].diameter")


@register_check
def _check_bubbles(case: dict, ctx: Context) -> None:
    b = case["bubbles"]
    if b["enabled"] and b["coupling"] != "one-way" and case["flow"]["mode"] == "analytic":
        raise ctx.error(f"bubbles.coupling = {b['coupling']!r} needs flow.mode = "
                        "\"navier_stokes\" (a prescribed flow cannot feel the bubbles)",
                        "bubbles.coupling")


# --------------------------------------------------------------------------------------
# reference documentation


def _default_text(key: Key) -> str:
    if key.default is REQUIRED:
        return "**required**"
    if key.default is None:
        return "unset"
    d = key.default
    if isinstance(d, bool):
        return "`true`" if d else "`false`"
    if isinstance(d, str):
        return f'`"{d}"`'
    if isinstance(d, dict):
        return "`{}`" if not d else f"`{d}`"
    if isinstance(d, list):
        return "`[" + ", ".join(f'"{x}"' if isinstance(x, str) else f"{x:g}" for x in d) + "]`"
    return f"`{d:g}`" if isinstance(d, float) else f"`{d}`"


def _allowed_text(key: Key) -> str:
    parts = []
    names = key.allowed_names() if key.list_names_in_doc else None
    if names is not None:
        parts.append(", ".join(f"`{n}`" for n in names))
        if key.choices_doc:
            parts.append(f"({key.choices_doc})")
    elif key.choices is not None and key.choices_doc:
        parts.append(key.choices_doc)
    if key.range_text():
        parts.append(key.range_text())
    return " ".join(parts)


def _key_rows(keys: Iterable[Key]) -> list[str]:
    rows = ["| key | type | unit | default | allowed | meaning |",
            "|---|---|---|---|---|---|"]
    for k in keys:
        rows.append(f"| `{k.name}` | {type_text(k.type)} | {k.unit} | {_default_text(k)} | "
                    f"{_allowed_text(k)} | {k.doc} |")
    return rows


def _section_md(sec: Section, lines: list[str]) -> None:
    if sec.path:
        header = {"table": f"[{sec.path}]", "named": f"[{sec.path}.<{sec.entry_name}>]",
                  "array": f"[[{sec.path}]]"}[sec.kind]
        lines += [f"## `{header}`", "", sec.doc, ""]
        if sec.keys:
            lines += _key_rows(sec.keys.values()) + [""]
        for vname in sorted(sec.variants):
            vkeys = [it for it in sec.variants[vname] if isinstance(it, Key)]
            doc = sec.variant_docs.get(vname, "")
            lines.append(f"### {sec.discriminator} = `\"{vname}\"`" + (f": {doc}" if doc
                                                                        else ""))
            lines.append("")
            lines += (_key_rows(vkeys) if vkeys else ["No further keys."]) + [""]
            for it in sec.variants[vname]:
                if isinstance(it, Section):
                    lines += [f"`{it.name}` table:", ""] + _key_rows(it.keys.values()) + [""]
    for child in sec.sections.values():
        _section_md(child, lines)


EXAMPLE = """\
[case]
name = "bubble_in_vortex"
description = "one air bubble entrained by a Gaussian vortex (eq 16), fluid solved"
reproduces = "section III.A, Table I case 10"

[mesh]
generator = "gaussian_box"        # ufvm/mesh/library/gaussian_box.py; `ufvm mesh list`
resolution = "32x2"
periodic = ["zmin:zmax"]

[time]
dt = 4.0e-4
end = 1.0

[initial]
type = "gaussian"
params = { gamma0 = 0.04 }

[boundary.xmin]
type = "wall"
[boundary.xmax]
type = "wall"
[boundary.ymin]
type = "wall"
[boundary.ymax]
type = "wall"
[boundary.zmin]
type = "periodic"
[boundary.zmax]
type = "periodic"

[bubbles]
enabled = true
coupling = "volumetric"

[[bubbles.inject]]
position = [0.01145, 0.0, 0.002]
diameter = 1100e-6

[output]
every_time = 0.05
"""
"""An example case (shown in the reference; tests validate it)."""


def to_markdown() -> str:
    """The case-file reference (docs/case-reference.md), generated from the schema."""
    load_extensions()
    lines = [
        "# Case-file reference",
        "",
        "<!-- generated by `python -m ufvm.case.schema --markdown > docs/case-reference.md`;"
        " do not edit -->",
        "",
        "A case is a TOML file. Every key below is optional unless marked **required**; an",
        "unknown key is an error naming the closest valid key. Units are SI. Paths are",
        "relative to the case file. Any key can be overridden on the command line:",
        "`ufvm run case.toml --set time.end=0.5 --set boundary.top.type=slip`",
        "(values are TOML; bare words are strings).",
        "",
        "An example:",
        "",
        "```toml",
        EXAMPLE.rstrip(),
        "```",
        "",
    ]
    _section_md(SCHEMA, lines)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m ufvm.case.schema",
                                 description="Print the case-file reference.")
    ap.add_argument("--markdown", action="store_true", help="print docs/case-reference.md")
    args = ap.parse_args(argv)
    if args.markdown:
        # run as __main__ this file is a second copy: use the imported module's schema
        from ufvm.case import schema as imported
        sys.stdout.write(imported.to_markdown())
    else:
        ap.print_help()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
