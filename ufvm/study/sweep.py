"""Sweep studies: ``ufvm study STUDY.toml`` over any case.

A study file names a base case, sweeps over any of its keys, an optional precursor whose
final state seeds every swept run, metrics measured on each run, and charts::

    [study]
    name = "rankine_convergence"
    case = "case.toml"              # the base case (relative to the study file)
    exact_steps = true              # fixed time.dt: round(time.end / dt) steps of exactly dt

    [base]                          # case keys set in every run (TOML dotted keys)
    time.end = 5e-4

    [[sweep]]                       # one axis; keys in one axis vary together
    name = "level"
    keys = ["mesh.resolution", "time.dt"]
    values = [["tiny", 2.17e-5], ["small", 1.09e-5]]

    [[metric]]                      # measured at the end of each run
    name = "error"
    type = "error_norm"             # a kind of ufvm.study.metrics.METRICS
    flow = "rankine"

    [[chart]]
    x = "spacing"                   # a metric, a sweep name, or "cost"
    y = ["error"]
    log = true
    orders = true                   # observed orders between neighbouring points

    [quick]                         # --quick: these replace the file's values (never --set's)
    study.label = "quick"
    sweep.level = [["tiny", 2.17e-5]]

The whole file is validated up front with the case schema engine (unknown keys with the
closest valid one, types, ranges) and every run's case is built and validated before any run
starts.  Runs go through the one driver loop (:mod:`ufvm.driver`) with checkpoints, so a killed
study resumes (finished runs have ``done.json``; an unfinished one restarts from its newest
checkpoint).  Results: ``<out>/summary.json`` (every run's metrics and cost, observed orders),
``<out>/runs.csv``, one PNG per chart.
"""

from __future__ import annotations

import copy
import json
import math
import os
import time
from pathlib import Path
from typing import Any, Sequence

from ufvm.case.schema import REQUIRED as REQ
from ufvm.case.schema import Key, Section, validate_section
from ufvm.errors import CaseError

INCOMPLETE = 10  # exit code: runs left for a later call (the same as the vortex-tube study)

#: a checkpoint's record of the run's cost so far: [time-loop wall s, 1 if every call before
#: this one recorded it (0: a checkpoint written without it), calls that worked on the run]
COST_KEY = "_cost__wall_loop_s"

#: sweep keys under this prefix are not case keys: run parameters for the charts (x, by), e.g.
#: ``param.refinement`` = 1 / N beside the mesh of a multi-key axis
PARAM = "param."


# ------------------------------------------------------------------------------ the schema
def _schema() -> Section:
    root = Section("", "A ufvm sweep-study file.")
    st = Section("study", "The study.")
    for k in (Key("type", "str", "sweep", "kind of study file", choices=("sweep",)),
              Key("name", "str", None, "study name (default: the file's name); names the folders"),
              Key("case", "path", None, "base case file, relative to the study file (required)"),
              Key("out", "str", None, "results folder (default results/<name>[_quick])"),
              Key("runs", "str", None, "run folders (default runs/<name>[_quick])"),
              Key("label", "str", "", "a line on every chart"),
              Key("workers", "int", 1, "runs at a time (processes)", min=1, max=64),
              Key("ranks", "int", 1, "MPI ranks of each run (mpiexec -n RANKS; docs/parallel.md): the metrics "
                  "measured at the end of a run (ufvm.study.mpi.MPI_KINDS)", min=1, max=65536),
              Key("exact_steps", "bool", False, "fixed time.dt: round(time.end / dt) steps of exactly dt "
                  "(no shortened last step)"),
              Key("checkpoint_every", "int", 200, "steps between a run's checkpoints (resume)", min=1)):
        st.add(k)
    st.add(Key("analysis", "path", None, "a script run after the runs, relative to the study file: "
               "python SCRIPT RESULTS_DIR (figures and tables from summary.json)"))
    root.add(st)
    root.add(Key("base", "table", {}, "case keys set in every run (a partial case)"))
    pre = Section("precursor", "A run whose final state seeds every swept run.")
    pre.add(Key("set", "table", {}, "case keys of the precursor over [base] (a partial case)"))
    pre.add(Key("name", "str", "precursor", "its run name"))
    pre.add(Key("enabled", "bool", True, "false: no precursor"))
    pre.add(Key("per", "list[str]", [], "sweep axes with one precursor per value (run <name>_<labels> with "
                "those axes' keys; each swept run starts from the precursor of its point)"))
    pre.add(Key("relative_time", "bool", False, "the swept runs' time.end and bubbles.inject times count "
                "from their precursor's final time"))
    root.add(pre)
    sw = Section("sweep", "One sweep axis.", kind="array")
    for k in (Key("name", "str", None, "axis name (default: its first key)"),
              Key("key", "str", None, "the swept case key (one key)"),
              Key("keys", "list[str]", None, "the swept case keys (varying together); keys param.NAME are "
                  "not case keys but run parameters for the charts (x, by)"),
              Key("values", "list", REQ, "the values (with keys: one array per value)"),
              Key("labels", "list[str]", None, "run-name labels of the values"),
              Key("precursor", "bool", True, "false: these runs do not start from the precursor")):
        sw.add(k)
    root.add(sw)
    from ufvm.study.metrics import load_kinds

    kinds = load_kinds()
    me = Section("metric", "A quantity measured on each run (ufvm.study.metrics).", kind="array",
                 discriminator="type")
    me.add(Key("type", "str", REQ, "metric kind", choices=tuple(kinds.names())))
    me.add(Key("name", "str", REQ, "its name (in summary.json, charts)"))
    me.add(Key("measured_on", "str", "all", "the runs it is measured on", choices=("all", "precursor", "swept")))
    me.variants = {name: list(kinds.get(name).keys) for name in kinds.names()}
    root.add(me)
    ch = Section("chart", "A chart of the results.", kind="array")
    for k in (Key("x", "str", REQ, "a metric, a sweep axis, a swept key (e.g. param.NAME), or \"cost\""),
              Key("y", "list[str]", REQ, "metrics"),
              Key("log", "bool", False, "log-log axes"),
              Key("orders", "bool", False, "observed orders log(e_i/e_j)/log(x_i/x_j) between neighbours"),
              Key("file", "str", None, "PNG name (default <y>_vs_<x>.png)"),
              Key("by", "list[str]", [], "sweep axes (or swept case keys): one line per combination of "
                  "their values, the observed orders within each"),
              Key("history", "bool", False, "the y metrics are time series (error_history): one line per "
                  "run against x = \"t\" [s]")):
        ch.add(k)
    root.add(ch)
    q = Section("quick", "--quick: values that replace the file's (never the command line's).")
    q.add(Key("study", "table", {}, "[study] keys"))
    q.add(Key("base", "table", {}, "case keys over [base]"))
    q.add(Key("precursor", "table", {}, "case keys over [precursor].set"))
    q.add(Key("sweep", "table", {}, "axis name -> values"))
    q.add(Key("metric", "table", {}, "metric name -> {key = value} (e.g. a settling window)"))
    root.add(q)
    return root


SCHEMA = None


def schema() -> Section:
    global SCHEMA
    if SCHEMA is None:
        SCHEMA = _schema()
    return SCHEMA


# ------------------------------------------------------------------------------ config
def _merge(dst: dict, src: dict) -> dict:
    """Deep merge of tables (src wins)."""
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _merge(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)
    return dst


def _flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        full = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict) and v:
            out.update(_flatten(v, full))
        else:
            out[full] = v
    return out


_PLAIN = __import__("re").compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}$")


def _confine(cfg: dict, set_study: dict, path) -> None:
    """The names that become folders (study.name, the precursor's name, the run labels) are
    plain names, and study.out / study.runs from the study file stay inside the folder the
    study runs in (the command line, --out or --set, may name any place).  CaseError."""
    def plain(v, key):
        if not _PLAIN.match(str(v)) or ".." in str(v):
            raise CaseError(f"{v!r} is not a plain name (letters, digits, '_', '-', '.'; no '/' or '..'): it "
                            "names folders", file=str(path), key=key)

    plain(cfg["name"], "study.name")
    if cfg["has_precursor"]:
        plain(cfg["precursor"]["name"], "precursor.name")
    for i, ax in enumerate(cfg["sweep"]):
        for lab in ax["labels"]:
            plain(lab, f"sweep[{i}].labels")
    for k in ("out", "runs"):
        v = cfg["study"][k]
        if v is None or k in set_study:
            continue
        pv = Path(v)
        if not v or pv.is_absolute() or ".." in pv.parts or v.startswith("~"):
            raise CaseError(f"{v!r}: a path in a study file must be relative and stay inside the folder the study "
                            "runs in (no absolute path, no '..'); give another place with --out or --set on the "
                            "command line", file=str(path), key=f"study.{k}")


#: the --set forms load_study accepts (named in its error for any other)
OVERRIDE_FORMS = ("study.KEY=V, sweep.NAME=[...] (or {values = [...], labels = [...]}), metric.NAME.KEY=V, "
                  "precursor.SECTION.KEY=V (a case key of the precursor) or case.SECTION.KEY=V (a case key of "
                  "every run; base.SECTION.KEY=V is the same)")


def _check_precursor_keys(cfg: dict, raw: dict, set_pre: list, path) -> None:
    """Case keys for a precursor the study does not run are refused, not ignored: --set
    precursor.SECTION.KEY=V without [precursor] (or with enabled = false), [quick.precursor]
    without [precursor].  CaseError naming the key."""
    if cfg["has_precursor"]:
        return
    why = "the study has no precursor (no [precursor] table)" if "precursor" not in raw else \
        "the study's precursor is disabled (precursor.enabled = false)"
    if set_pre:
        key = "precursor." + ".".join(set_pre[0][0])
        raise CaseError(f"--set {key}=...: {why}, so the key would be ignored; set a key of every run with "
                        f"case.{'.'.join(set_pre[0][0])}=V", file="--set", key=key)
    if "precursor" not in raw and cfg["quick"]["precursor"]:
        k = next(iter(_flatten(cfg["quick"]["precursor"])))
        raise CaseError(f"[quick] precursor.{k}: {why}, so the key would be ignored", file=str(path),
                        key=f"quick.precursor.{k}")


def load_study(path, overrides: Sequence[str] = (), quick: bool | None = None) -> dict:
    """The validated study: file < [quick] (with quick) < --set (``study.KEY=V``,
    ``sweep.NAME=[...]``, ``case.SECTION.KEY=V`` / ``base.SECTION.KEY=V``: the case keys of every
    run).  Values are parsed by the case loader's ``--set`` parser.  CaseError (exit 3)."""
    from ufvm.case.loader import parse_override, parse_toml

    path = Path(path)
    try:
        raw = parse_toml(path.read_bytes(), file=str(path))
    except OSError as e:
        raise CaseError(f"cannot read: {e.strerror or e}", file=str(path)) from None
    base_dir = path.resolve().parent
    cfg0 = validate_section(schema(), raw, file=str(path), base_dir=base_dir)  # the file as written
    set_study, set_sweep, set_case, set_metric = {}, {}, [], {}
    set_pre: list = []  # precursor.SECTION.KEY=V: case keys of the precursor (over [precursor].set)
    from_quick: set = set()  # the sweep values [quick] gives (an unknown axis there: the file's fault)
    for o in overrides or ():
        parts, value = parse_override(o)
        head = parts[0]
        rest = ".".join(str(p) for p in parts[1:])
        if head == "study" and len(parts) == 2:
            set_study[rest] = value
        elif head == "sweep" and len(parts) == 2:
            set_sweep[rest] = value
        elif head == "metric" and len(parts) == 3:
            set_metric.setdefault(str(parts[1]), {})[str(parts[2])] = value
        elif head in ("case", "base") and len(parts) >= 3:
            set_case.append(o.split(".", 1)[1])
        elif head == "precursor" and len(parts) >= 3:
            set_pre.append(([str(q) for q in parts[1:]], value))
        else:
            raise CaseError(f"override {o!r}: give {OVERRIDE_FORMS}", file="--set")
    quick = bool(set_study.get("quick", False)) if quick is None else bool(quick)
    set_study.pop("quick", None)
    merged = copy.deepcopy(raw)
    merged.setdefault("study", {})
    if quick:  # [quick] replaces the file's values ...
        q = cfg0["quick"]
        merged["study"].update(q["study"])
        _merge(merged.setdefault("base", {}), q["base"])
        _merge(merged.setdefault("precursor", {}).setdefault("set", {}), q["precursor"])
        for name, vals in q["sweep"].items():
            if name not in set_sweep:  # ... and the command line's replace [quick]'s
                set_sweep[name] = vals
                from_quick.add(name)
        ms = {m.get("name"): m for m in merged.get("metric", []) if isinstance(m, dict)}
        for name, kv in q["metric"].items():
            if name not in ms or not isinstance(kv, dict):
                raise CaseError(f"[quick.metric.{name}]: no metric named {name!r} (a table of its keys)",
                                file=str(path), key=f"quick.metric.{name}")
            ms[name].update(kv)
    for keys_, v in set_pre:  # the command line's precursor keys over [quick]'s
        d = merged.setdefault("precursor", {}).setdefault("set", {})
        for k_ in keys_[:-1]:
            d = d.setdefault(k_, {})
        d[keys_[-1]] = v
    ms = {m.get("name"): m for m in merged.get("metric", []) if isinstance(m, dict)}
    for name, kv in set_metric.items():  # the command line last
        if name not in ms:
            raise CaseError(f"no metric named {name!r} (metrics: {', '.join(map(str, ms)) or 'none'})",
                            file="--set", key=f"metric.{name}")
        ms[name].update(kv)
    merged["study"].update(set_study)
    cfg = validate_section(schema(), merged, file=str(path), base_dir=base_dir,
                           overrides=[f"study.{k}" for k in set_study])
    from ufvm.study.metrics import METRICS

    for m in cfg["metric"]:
        check = getattr(METRICS.get(m["type"]), "check", None)
        if check is not None:
            check(m, str(path))
    from ufvm.study.mpi import check as check_mpi

    check_mpi(cfg, str(path))
    cfg["has_precursor"] = "precursor" in raw and cfg["precursor"]["enabled"]
    _check_precursor_keys(cfg, raw, set_pre, path)
    st = cfg["study"]
    if not cfg["study"]["case"]:
        raise CaseError("missing required key 'study.case' (the base case file)", file=str(path), key="study.case")
    cfg["case_overrides"] = set_case
    cfg["quick_mode"] = bool(quick)
    cfg["study_file"] = str(path.resolve())
    cfg["name"] = st["name"] or path.stem
    names = []
    swept_by: dict[str, str] = {}  # case key -> the axis that sweeps it
    for i, ax in enumerate(cfg["sweep"]):
        keys = ax["keys"] or ([ax["key"]] if ax["key"] else None)
        if not keys:
            raise CaseError("a sweep needs key = \"section.key\" or keys = [...]", file=str(path),
                            key=f"sweep[{i}]")
        if ax["key"] and ax["keys"]:  # key was ignored
            raise CaseError(f"give key = \"section.key\" (one key) or keys = [...], not both (key = {ax['key']!r}, "
                            f"keys = {ax['keys']!r})", file=str(path), key=f"sweep[{i}].key")
        ax["keys"] = keys
        ax["name"] = ax["name"] or keys[0]
        if ax["name"] in names:  # the runs' points (and --set sweep.NAME) would name one of them
            raise CaseError(f"two sweep axes named {ax['name']!r} (sweep[{names.index(ax['name'])}] and sweep[{i}]); "
                            "give each its own name", file=str(path), key=f"sweep[{i}].name")
        names.append(ax["name"])
        for k in keys:  # one case key in two axes: the later axis' value won over the other's
            if k in swept_by:
                raise CaseError(f"case key {k!r} is swept by two axes ({swept_by[k]!r} and {ax['name']!r}); keys "
                                "that vary together go in one axis (keys = [...])", file=str(path),
                                key=f"sweep[{i}].key" + ("s" if ax["keys"] and len(keys) > 1 else ""))
            swept_by[k] = ax["name"]
        if ax["labels"] is not None and len(ax["labels"]) != len(ax["values"]):  # zip dropped or made up some
            raise CaseError(f"{len(ax['labels'])} labels for {len(ax['values'])} values (one label per value)",
                            file=str(path), key=f"sweep[{i}].labels")
        named = dict(zip(map(json.dumps, ax["values"]), ax["labels"] or ()))
        if ax["name"] in set_sweep:
            ax["values"] = set_sweep.pop(ax["name"])
            if isinstance(ax["values"], dict) and set(ax["values"]) <= {"values", "labels"}:
                # {values = [...], labels = [...]}: new values with their run-name labels
                vl = ax["values"]
                ax["values"], labs = vl.get("values"), vl.get("labels") or []
                if not isinstance(ax["values"], list) or not isinstance(labs, list) or \
                        not all(isinstance(x, str) for x in labs) or len(labs) not in (0, len(ax["values"])):
                    raise CaseError("expected {values = [...], labels = [one string per value]}",
                                    file=str(path), key=f"sweep.{ax['name']}")
                named.update(zip(map(json.dumps, ax["values"]), labs))
            if not isinstance(ax["values"], list):
                raise CaseError(f"expected an array, got {ax['values']!r}", file="--set", key=f"sweep.{ax['name']}")
        if len(keys) > 1:
            for v in ax["values"]:
                if not isinstance(v, list) or len(v) != len(keys):
                    raise CaseError(f"each value of a {len(keys)}-key sweep is an array of {len(keys)}, got "
                                    f"{v!r:.60}", file=str(path), key=f"sweep[{i}].values")
        if not ax["values"]:
            raise CaseError("a sweep needs at least one value", file=str(path), key=f"sweep[{i}].values")
        # the values may have changed (--set, [quick]): the file's label of each value kept
        ax["labels"] = [named.get(json.dumps(v)) or _label(v) for v in ax["values"]]
    if set_sweep:
        import difflib

        k = next(iter(set_sweep))
        close = difflib.get_close_matches(k, names, n=1)
        raise CaseError(f"unknown sweep {k!r}" + (f"; did you mean {close[0]!r}?" if close else
                                                   f" (sweeps: {', '.join(names) or 'none'})"),
                        **({"file": str(path), "key": f"quick.sweep.{k}"} if k in from_quick else
                           {"file": "--set", "key": f"sweep.{k}"}))
    for a in cfg["precursor"]["per"]:  # one precursor per value of these axes
        if a not in names:
            raise CaseError(f"unknown sweep {a!r} (sweeps: {', '.join(names) or 'none'})", file=str(path),
                            key="precursor.per")
    _confine(cfg, set_study, path)
    _check_ignored(cfg, path)
    metrics = {m["name"] for m in cfg["metric"]}
    for i, ch in enumerate(cfg["chart"]):
        for y in ch["y"]:
            if y not in metrics:
                raise CaseError(f"unknown metric {y!r} (metrics: {', '.join(sorted(metrics)) or 'none'})",
                                file=str(path), key=f"chart[{i}].y")
        if ch["history"] and ch["x"] != "t":
            raise CaseError(f"a history chart has x = \"t\", got {ch['x']!r}", file=str(path), key=f"chart[{i}].x")
        swept = {k for ax in cfg["sweep"] for k in ax["keys"]}
        if not ch["history"] and ch["x"] not in metrics | set(names) | swept | {"cost"}:
            raise CaseError(f"unknown x {ch['x']!r} (a metric, a sweep, a swept key or \"cost\")", file=str(path),
                            key=f"chart[{i}].x")
        for b in ch["by"]:
            if b not in set(names) | swept:
                raise CaseError(f"unknown by {b!r} (a sweep axis or a swept case key)", file=str(path),
                                key=f"chart[{i}].by")
    root = Path.cwd()
    tag = "_quick" if quick else ""
    cfg["out"] = str(Path(st["out"]) if st["out"] else root / "results" / (cfg["name"] + tag))
    cfg["runs"] = str(Path(st["runs"]) if st["runs"] else root / "runs" / (cfg["name"] + tag))
    _check_run_folders(cfg, path)
    return cfg


def _chart_file(ch: dict) -> str:
    """The PNG name of a chart (its file, or <y>_vs_<x>.png)."""
    return ch["file"] or f"{'_'.join(ch['y'])}_vs_{ch['x']}.png".replace("/", "_")


def _check_ignored(cfg: dict, path) -> None:
    """Study keys that would be accepted and then ignored or overwritten are refused (CaseError
    naming the key): two metrics of one name (one value in summary.json), a metric measured
    only on a precursor the study does not run, two charts writing one PNG, a case.name in
    [base], [precursor].set or a sweep (each run's case is named <study>_<run>)."""
    seen: dict[str, int] = {}
    for i, m in enumerate(cfg["metric"]):
        if m["name"] in seen:
            raise CaseError(f"two metrics named {m['name']!r} (metric[{seen[m['name']]}] and metric[{i}]): "
                            "summary.json keeps one value per name", file=str(path), key=f"metric[{i}].name")
        seen[m["name"]] = i
        if m["measured_on"] == "precursor" and not cfg["has_precursor"]:
            raise CaseError(f"metric {m['name']!r} is measured_on = \"precursor\" but the study has no precursor "
                            "(it would never be measured)", file=str(path), key=f"metric[{i}].measured_on")
    files: dict[str, int] = {}
    for i, ch in enumerate(cfg["chart"]):
        f = _chart_file(ch)
        if f in files:
            raise CaseError(f"chart[{files[f]}] and chart[{i}] both write {f}; give one a file = \"NAME.png\"",
                            file=str(path), key=f"chart[{i}].file")
        files[f] = i
    named = [("base.case.name", "case.name" in _flatten(cfg["base"])),
             ("precursor.set.case.name", "case.name" in _flatten(cfg["precursor"]["set"]))]
    named += [(f"sweep[{i}].keys", "case.name" in ax["keys"]) for i, ax in enumerate(cfg["sweep"])]
    for key, bad in named:
        if bad:
            raise CaseError("case.name would be ignored: each run's case is named <study name>_<run name>",
                            file=str(path), key=key)


def _check_run_folders(cfg: dict, path) -> None:
    """Every planned run has a folder of its own: two runs of one name (labels that coincide,
    values that print alike, a precursor named like a run) would share checkpoints and
    done.json (the second refused only after the first ran, or resumed from the other's
    state).  CaseError naming the two runs."""
    first: dict[str, dict] = {}
    for r in plan(cfg):
        o = first.setdefault(r["name"], r)
        if o is r:
            continue
        key = "precursor.name" if "precursor" in (o["kind"], r["kind"]) else "sweep"
        if key == "sweep":
            for i, ax in enumerate(cfg["sweep"]):
                if o["point"].get(ax["name"]) != r["point"].get(ax["name"]):
                    key = f"sweep[{i}].labels"
                    break
        raise CaseError(f"two runs in one run folder {r['name']!r}: {o['kind']} {o['point'] or ''} and {r['kind']} "
                        f"{r['point'] or ''}; give labels = [...] (one per value) that tell them apart",
                        file=str(path), key=key)


# ------------------------------------------------------------------------------ plan
def _label(v) -> str:
    s = "-".join(_label(x) for x in v) if isinstance(v, list) else (f"{v:g}" if isinstance(v, float) else str(v))
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in s)[:60]


def plan(cfg: dict) -> list[dict]:
    """The runs: the precursor (if any), then the product of the sweep axes, each with its
    case values and deps."""
    import itertools

    runs = []
    pre = cfg["precursor"]
    has_pre = cfg["has_precursor"]
    axes = cfg["sweep"]
    per = [ax for ax in axes if ax["name"] in pre["per"]]
    pre_of: dict[tuple, str] = {}  # the value indices of the per axes -> that precursor's name
    if has_pre:  # one precursor, or one per value of the [precursor] per axes
        for combo in itertools.product(*[list(enumerate(ax["values"])) for ax in per]):
            values, point, tags = _flatten(pre["set"]), {}, [pre["name"]]
            for ax, (i, v) in zip(per, combo):
                values.update(dict(zip(ax["keys"], v if len(ax["keys"]) > 1 else [v])))
                point[ax["name"]] = v
                tags.append(ax["labels"][i] if ax["labels"] else _label(v))
            pre_of[tuple(i for i, _ in combo)] = "_".join(tags)
            runs.append({"name": "_".join(tags), "kind": "precursor", "values": values, "deps": [], "point": point})
    combos = itertools.product(*[list(enumerate(ax["values"])) for ax in axes]) if axes else [()]
    for combo in combos:
        values, point, tags, use_pre = {}, {}, [], True
        for ax, (i, v) in zip(axes, combo):
            vs = v if len(ax["keys"]) > 1 else [v]
            values.update(dict(zip(ax["keys"], vs)))
            point[ax["name"]] = v
            tags.append(ax["labels"][i] if ax["labels"] else _label(v))
            use_pre = use_pre and ax["precursor"]
        name = "_".join(tags) or "run"
        mine = pre_of.get(tuple(i for ax, (i, _) in zip(axes, combo) if ax["name"] in pre["per"]))
        runs.append({"name": name, "kind": "run", "values": values, "point": point,
                     "deps": [mine] if has_pre and use_pre else []})
    return runs


def make_case(cfg: dict, run: dict) -> dict:
    """The validated case of one run: base case file < [base] < (precursor set) < the run's
    values < --set case keys."""
    from ufvm.case.loader import apply_values, parse_toml, validate_dict

    p = Path(cfg["study"]["case"])
    try:
        raw = parse_toml(p.read_bytes(), file=str(p))
    except OSError as e:
        raise CaseError(f"cannot read the base case: {e.strerror or e}", file=cfg["study_file"],
                        key="study.case") from None
    raw, _ = apply_values(raw, _flatten(cfg["base"]))
    raw, keys = apply_values(raw, {k: v for k, v in run["values"].items() if not k.startswith(PARAM)})
    raw.setdefault("case", {})["name"] = f"{cfg['name']}_{run['name']}"
    where = f"{cfg['study_file']} [run {run['name']}]"
    case = validate_dict(raw, cfg["case_overrides"], name=where, base_dir=p.parent)
    case["_source"]["base_case"] = str(p)
    mf = case["mesh"]["file"] if case["flow"]["mode"] != "analytic" else None
    if mf and not Path(mf).is_file():  # found before any run starts, not when this one does
        raise CaseError(f"mesh file not found: {mf}", file=where, key="mesh.file")
    if cfg["precursor"]["relative_time"] and run["deps"]:
        _shift_times(case, _precursor_time(cfg, run))
    return case


def _precursor_time(cfg: dict, run: dict) -> float:
    """The final time of the run's precursor (its done.json), 0 before it has run (the case is
    validated with the times counted from 0)."""
    f = Path(cfg["runs"]) / run["deps"][0] / "done.json"
    try:
        return float(json.loads(f.read_text())["time"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0.0


def _shift_times(case: dict, t0: float) -> None:
    """[precursor] relative_time: the validated case's time.end and bubbles.inject times (as
    given, --set included) counted from t0, the precursor's final time."""
    case["time"]["end"] = t0 + case["time"]["end"]
    for inj in (case.get("bubbles") or {}).get("inject") or []:
        inj["time"] = t0 + inj["time"]


def _measured(spec: dict, run: dict) -> bool:
    """Whether the metric ``spec`` is measured on ``run`` (its measured_on: all / precursor / swept)."""
    return spec.get("measured_on", "all") in ("all", "precursor" if run["kind"] == "precursor" else "swept")


# ------------------------------------------------------------------------------ metrics
def _metric_value(spec: dict, sim, case: dict, summary: dict, sampler=None):
    from ufvm.study.metrics import load_kinds

    return load_kinds().get(spec["type"]).value(spec, sim, case, summary, sampler)


# ------------------------------------------------------------------------------ one run
def _fingerprint(case: dict) -> str:
    from ufvm.case.loader import case_hash

    return case_hash(case)


def _monitor_guard(cks, comm):
    if comm is None:
        from ufvm.plugins import MonitorGuard

        return MonitorGuard(cks)
    from ufvm.parallel.run import ParallelMonitors

    return ParallelMonitors(cks)


def _extruded(cfg: dict, run: dict, flow: dict, mesh, n_pre: int) -> dict:
    """The precursor's flow state on this run's mesh when that mesh extrudes the precursor's
    in Z (a one-cell-thick 2-D precursor seeding runs with several cells in Z: ufvm.study.seed);
    any other change of mesh is refused."""
    from ufvm.case.loader import load_case_mesh
    from ufvm.study.seed import SeedError, extrude_state

    def refused(why: str) -> CaseError:
        return CaseError(f"the precursor's state has {n_pre} cells, this run's mesh {mesh.n_cells}{why}: a "
                         "precursor seeds runs on its own mesh or on an extrusion of it in Z (precursor = false "
                         "on a mesh sweep)", file=cfg["study_file"], key=f"sweep {run['name']}")

    if mesh.n_cells % n_pre:
        raise refused("")
    pre_run = next(r for r in plan(cfg) if r["name"] == run["deps"][0])
    thin = load_case_mesh(make_case(cfg, pre_run), Path(cfg["runs"]) / pre_run["name"])
    try:
        return extrude_state(flow, thin, mesh)
    except SeedError as e:
        raise refused(f" ({e})") from None


def run_one(cfg: dict, run: dict, comm=None) -> dict:
    """One run of the study in its folder: restart from its newest checkpoint (resume) or
    from the precursor's final state, the driver loop with checkpoints and the metrics'
    samplers, then the metrics; writes done.json and returns it.  With ``study.ranks`` > 1 the
    run is launched over MPI ranks (``ufvm.study.mpi``), which call this with their ``comm``."""
    if comm is None and cfg["study"].get("ranks", 1) > 1:
        from ufvm.study.mpi import launch

        return launch(cfg, run)
    from ufvm.driver import Driver
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation
    from ufvm.plugins import Checkpoints
    from ufvm.study.pool import claim

    d = Path(cfg["runs"]) / run["name"]
    d.mkdir(parents=True, exist_ok=True)
    lock = claim(d, run["name"]) if comm is None else None  # over MPI: the launcher holds it
    root = comm is None or comm.rank == 0
    T = time.perf_counter()
    try:
        case = make_case(cfg, run)
        h = _fingerprint(case)
        if case["flow"]["mode"] == "analytic":
            return _run_analytic(cfg, run, case, h, d, T)
        if comm is None:
            sim = Simulation(case, d)
        else:
            from ufvm.parallel.simulation import ParallelSimulation

            sim = ParallelSimulation(case, d, comm)
        from ufvm.study.metrics import load_kinds

        METRICS = load_kinds()  # with the kinds of KIND_MODULES (a worker process imports them here)
        samplers = {m["name"]: METRICS.get(m["type"]).sampler(m) for m in cfg["metric"]
                    if getattr(METRICS.get(m["type"]), "sampler", None) is not None and _measured(m, run)}

        def extra():
            return {f"{k}__{a}": v for k, s in samplers.items() for a, v in s.state().items()}

        base, ck_args = Checkpoints, ()
        if comm is not None:  # the gathered state, written by rank 0
            from ufvm.parallel.run import ParallelCheckpoints as base

            ck_args = (comm,)

        # the run's cost over all the calls that worked on it: the time loop's wall time up to
        # the checkpoint a call resumes from travels in that checkpoint (COST_KEY)
        import numpy as np

        cost = {"before": 0.0, "known": True, "calls": 1, "T0": None}

        class StudyCheckpoints(base):
            def write(self, drv):
                st = drv.sim.state()
                st["study"] = extra()
                st["study"][COST_KEY] = np.array([cost["before"] + time.perf_counter() - cost["T0"],
                                                  float(cost["known"]), float(cost["calls"])])
                self.last = self.write_state(st, drv.sim.step_no, drv.sim.t)
                return self.last

        last = checkpoint.latest(d / "checkpoints")
        if last is not None:
            st, _ = checkpoint.read(last)
            sim.set_state(st)
            sv = st.get("study", {})
            c = np.asarray(sv.get(COST_KEY, [0.0, 0.0, 0.0]), float).ravel()
            cost.update(before=float(c[0]), known=bool(c[1]), calls=max(int(c[2]), 1) + 1)
            for k, s in samplers.items():
                mine = {a[len(k) + 2:]: v for a, v in sv.items() if a.startswith(f"{k}__")}
                if mine:
                    s.set_state(mine)
        elif run["deps"]:
            pre = checkpoint.latest(Path(cfg["runs"]) / run["deps"][0] / "final")
            st, _ = checkpoint.read(pre)
            n_mesh = getattr(sim, "global_mesh", sim.mesh).n_cells
            n_pre = len(st["flow"]["u"]) if "u" in st["flow"] else n_mesh
            if n_pre != n_mesh:
                st["flow"] = _extruded(cfg, run, st["flow"], getattr(sim, "global_mesh", sim.mesh), n_pre)
            sim.set_state({k: v for k, v in st.items() if k in ("flow", "t", "step")})
            if sim.cloud is not None:
                sim.t_b = sim.t
                sim.reset_levels(both=sim.staggered)
            pre_done = None  # a sampler may continue from the precursor's record (its metrics)
            for s in samplers.values():
                if callable(getattr(s, "from_precursor", None)):
                    if pre_done is None:
                        pre_done = json.loads((Path(cfg["runs"]) / run["deps"][0] / "done.json").read_text())
                    s.from_precursor(pre_done)
        tm = case["time"]
        kw: dict[str, Any] = {}
        if cfg["study"]["exact_steps"] and not tm["adaptive"]:
            n_total = int(round(tm["end"] / tm["dt"]))
            kw = {"n_steps": max(0, n_total - sim.step_no), "dt": tm["dt"]}
        cks = StudyCheckpoints(*ck_args, d / "checkpoints", case_hash=h, every_steps=cfg["study"]["checkpoint_every"],
                               keep=2, final=False)
        T0 = cost["T0"] = time.perf_counter()
        # the case's [monitors] as in `ufvm run`: a step they reject stops the run (a failed run
        # of the study, its reason in one line) with the state before it as the last good checkpoint
        Driver(sim, [_monitor_guard(cks, comm), *samplers.values(), cks], case=case, **kw).run()
        wall_call = time.perf_counter() - T0
        wall = cost["before"] + wall_call
        summ = sim.summary()
        summ["wall_loop_s"] = wall
        st_final = sim.state()
        final = checkpoint.write(d / "final", st_final, step=sim.step_no, time=sim.t, case_hash=h, keep=1) \
            if root else None
        n_cells = getattr(sim, "global_mesh", sim.mesh).n_cells
        if comm is not None:
            from ufvm.study.mpi import global_view

            final = comm.bcast(final, root=0)
            sim = global_view(sim)  # the end-of-run metrics read the whole mesh
        metrics: dict[str, Any] = {}
        for m in (m for m in cfg["metric"] if _measured(m, run)):  # in file order (a summary metric may
            # name an earlier one: metrics.NAME)
            metrics[m["name"]] = _metric_value(m, sim, case, {**summ, "metrics": metrics}, samplers.get(m["name"]))
        from ufvm.flow.solver import SCHEME_VERSION

        res = {"name": run["name"], "kind": run["kind"], "point": run["point"], "values": run["values"],
               "metrics": metrics, "scheme": SCHEME_VERSION,
               "cells": n_cells, "steps": sim.step_no, "time": sim.t, "wall_loop_s": wall,
               "wall_loop_s_this_call": wall_call, "calls": cost["calls"], "wall_loop_s_complete": cost["known"],
               "wall_s": time.perf_counter() - T, "cost_cell_steps": n_cells * sim.step_no,
               "case_hash": h, "final_checkpoint": str(final)}
        if comm is not None:
            res["ranks"] = int(comm.size)
        if root:
            _write_json(d / "done.json", res)
        return res
    finally:
        if lock is not None:
            lock.unlink(missing_ok=True)


class AnalyticRun:
    """What a metric sees of a bubble-only run in an analytic flow (flow.mode = "analytic"):
    the flow and the recorded trajectories (ufvm.bubbles.direct.Trajectories)."""

    def __init__(self, flow, trajectories):
        self.flow, self.trajectories = flow, trajectories


def _run_analytic(cfg: dict, run: dict, case: dict, h: str, d: Path, T: float) -> dict:
    """A run of a case with ``flow.mode = "analytic"``: the bubbles integrated in the prescribed
    flow (no mesh, no flow solve: ufvm.bubbles.direct), their trajectories in bubbles.csv, the
    metrics that can be measured without a mesh (kinds with ``analytic = True``)."""
    from ufvm.analytic.flows import make_flow
    from ufvm.bubbles.direct import run_case as run_direct_case
    from ufvm.flow.solver import SCHEME_VERSION
    from ufvm.study.metrics import load_kinds

    kinds = load_kinds()
    measured = [m for m in cfg["metric"] if _measured(m, run)]
    for m in measured:
        if not getattr(kinds.get(m["type"]), "analytic", False):
            ok = sorted(n for n in kinds.names() if getattr(kinds.get(n), "analytic", False))
            raise CaseError(f"metric {m['name']!r} ({m['type']}) needs a mesh run; on a case with flow.mode = "
                            f"\"analytic\" a study measures {', '.join(ok)}", file=cfg["study_file"],
                            key=f"metric {m['name']}.type")
    an = case["flow"]["analytic"]
    flow = make_flow(an["name"], an["params"], rho_l=case["fluid"]["rho"], mu_l=case["fluid"]["mu"])
    T0 = time.perf_counter()
    tr = run_direct_case(case, record_dt=case["output"]["every_time"])
    wall = time.perf_counter() - T0
    tr.write_csv(d / "bubbles.csv")
    summ = {"steps": int(tr.t.size - 1), "time": float(tr.t[-1]), "wall_loop_s": wall}
    metrics: dict[str, Any] = {}
    for m in measured:
        metrics[m["name"]] = kinds.get(m["type"]).value(m, AnalyticRun(flow, tr), case, {**summ, "metrics": metrics},
                                                       None)
    res = {"name": run["name"], "kind": run["kind"], "point": run["point"], "values": run["values"],
           "metrics": metrics, "scheme": SCHEME_VERSION, "cells": 0, "steps": summ["steps"], "time": summ["time"],
           "wall_loop_s": wall, "wall_loop_s_this_call": wall, "calls": 1, "wall_loop_s_complete": True,
           "wall_s": time.perf_counter() - T, "cost_cell_steps": 0, "case_hash": h, "final_checkpoint": None,
           "flow": an["name"], "bubbles": int(tr.x.shape[1])}
    _write_json(d / "done.json", res)
    return res


class _RunOne:
    def __init__(self, cfg):
        self.cfg = cfg

    def __call__(self, run):
        return run_one(self.cfg, run)


def _write_json(path: Path, data) -> None:
    """Atomically, through a temporary file of its own (two studies writing one summary.json
    at once no longer share one .tmp name)."""
    from ufvm.io.checkpoint import atomic_write_bytes

    atomic_write_bytes(path, (json.dumps(data, indent=1, sort_keys=True, default=str) + "\n").encode())


def precursors_to_rerun(todo: list[dict], done: set, runs_dir: Path) -> set:
    """The finished runs whose final state (final/) is gone while a run not done yet starts
    from it: a runs folder copied without its checkpoints (an archive of the small files of
    the finished runs, another machine) keeps every finished run, and such a precursor runs
    again (deterministic: its seed is the same state) instead of failing its dependents."""
    from ufvm.io import checkpoint

    needed = {dep for r in todo if r["name"] not in done for dep in r["deps"]}
    gone = {name for name in needed & done if checkpoint.latest(runs_dir / name / "final") is None}
    for name in sorted(gone):
        print(f"{name}: finished, but its final state ({runs_dir / name / 'final'}) is gone and runs not "
              "done yet start from it: it runs again", flush=True)
    return gone


def check_done(cfg: dict, run: dict) -> bool:
    """True when the run's folder holds a finished run of this very case (its case hash);
    a finished run of another case is an error naming the folder (not reused)."""
    from ufvm.errors import RunFolderError

    f = Path(cfg["runs"]) / run["name"] / "done.json"
    if not f.is_file():
        return False
    try:
        d = json.loads(f.read_text())
    except (OSError, ValueError):
        raise RunFolderError(f"{f}: unreadable record of a finished run; remove the folder to rerun it") from None
    want = _fingerprint(make_case(cfg, run))
    if d.get("case_hash") != want:
        raise RunFolderError(f"{f}: a finished run of another case (hash {d.get('case_hash')} != {want}); "
                             "use another study.runs folder")
    from ufvm.flow.solver import SCHEME_VERSION

    if "scheme" in d and d["scheme"] != SCHEME_VERSION:  # made with another version of the default scheme
        raise RunFolderError(f"{f}: a finished run of solver scheme {d['scheme']} (now {SCHEME_VERSION}); use "
                             "another study.runs folder")
    return True


# ------------------------------------------------------------------------------ analysis
def _orders(x, y) -> list[float | None]:
    out = []
    for i in range(len(x) - 1):
        try:
            out.append(math.log(y[i] / y[i + 1]) / math.log(x[i] / x[i + 1]))
        except (ValueError, ZeroDivisionError, TypeError):
            out.append(None)
    return out


def _xval(res: dict, x: str):
    if x == "cost":
        return res["wall_loop_s"]
    if x in res["metrics"]:
        return res["metrics"][x]
    if x in res["point"]:
        return res["point"][x]
    return res["values"].get(x)  # a swept key (a case key or a param.)


def _group_label(cfg: dict, res: dict, by: str) -> str:
    """The label of a run's value of sweep axis (or swept case key) ``by``."""
    for ax in cfg["sweep"]:
        if ax["name"] == by and by in res["point"]:
            v = res["point"][by]
            for val, lab in zip(ax["values"], ax["labels"]):
                if val == v:
                    return lab
            return _label(v)
    return _label(res["values"].get(by))


def _series(ch: dict, runs: list[dict]) -> dict:
    """x_values and, per y metric, the values (and observed orders) of runs sorted by x."""
    pts = sorted(((_xval(r, ch["x"]), r) for r in runs), key=lambda p: (isinstance(p[0], str), p[0]))
    out: dict[str, Any] = {"x_values": [p[0] for p in pts], "series": {}}
    for y in ch["y"]:
        ys = [p[1]["metrics"].get(y) for p in pts]
        ser = {"values": ys}
        if ch["orders"] and all(isinstance(v, (int, float)) for v in ys) and \
                all(isinstance(v, (int, float)) for v in out["x_values"]):
            ser["orders"] = _orders(out["x_values"], ys)
        out["series"][y] = ser
    return out


def analyse(cfg: dict, results: list[dict], out: Path) -> dict:
    """summary.json's charts part: per chart the series (x, y per metric) and the observed
    orders; writes runs.csv and the PNGs."""
    rows = [r for r in results if not (cfg["has_precursor"] and r.get("name") == cfg["precursor"]["name"])
            and r.get("kind") != "precursor"]
    charts = []
    for ch in cfg["chart"]:
        if ch["history"]:
            entry = {"x": "t", "y": list(ch["y"]), "history": True,
                     "runs": {r["name"]: {y: r["metrics"].get(y) for y in ch["y"]} for r in rows}}
            pts = rows
        else:
            groups: dict[tuple, list] = {}
            for r in rows:
                if _xval(r, ch["x"]) is not None:
                    groups.setdefault(tuple(_group_label(cfg, r, b) for b in ch["by"]), []).append(r)
            entry = {"x": ch["x"], "y": list(ch["y"])}
            if ch["by"]:
                entry["by"] = list(ch["by"])
                entry["groups"] = [{"by": dict(zip(ch["by"], g)), **_series(ch, rs)} for g, rs in groups.items()]
                pts = rows
            else:
                entry.update(_series(ch, groups.get((), [])))
                pts = groups.get((), [])
        entry["file"] = _chart_file(ch)
        charts.append(entry)
        if not pts:
            entry["file"] = None  # nothing finished yet for this chart
            continue
        try:
            _plot(cfg, ch, entry, out / entry["file"])
        except ImportError:  # matplotlib missing: the numbers are in summary.json
            entry["file"] = None
        except ValueError as e:  # e.g. log axes with a zero value: said, the numbers are kept
            entry["file"], entry["plot_error"] = None, str(e)
    # runs.csv
    names = sorted({k for r in rows for k, v in r["metrics"].items() if isinstance(v, (int, float))})
    axes = [ax["name"] for ax in cfg["sweep"]]
    lines = [",".join(["run", *axes, "cells", "steps", "wall_loop_s", *names])]
    for r in rows:
        lines.append(",".join([r["name"], *[json.dumps(r["point"].get(a)).replace(",", ";") for a in axes],
                               str(r["cells"]), str(r["steps"]), f"{r['wall_loop_s']:.4g}",
                               *[("" if r["metrics"].get(n) is None else f"{r['metrics'][n]:.9g}") for n in names]]))
    (out / "runs.csv").write_text("\n".join(lines) + "\n")
    return {"charts": charts}


def _plot(cfg, ch, entry, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    if entry.get("history"):
        for run, ys in entry["runs"].items():
            for y, h in ys.items():
                if isinstance(h, dict) and h.get("t"):
                    ax.plot(h["t"], h["values"], "o-", ms=2, lw=1, label=f"{run}" + (f" {y}" if len(ys) > 1 else ""))
    for g in entry.get("groups") or [{"by": {}, **{k: entry[k] for k in ("x_values", "series") if k in entry}}]:
        xs = g.get("x_values", [])
        tag = " ".join(str(v) for v in g["by"].values())
        for y, ser in g.get("series", {}).items():
            lab = f"{tag} {y}".strip() if len(g["series"]) > 1 or not tag else tag
            if ser.get("orders"):
                lab += " (orders " + ", ".join("-" if o is None else f"{o:.2f}" for o in ser["orders"]) + ")"
            ax.plot(xs, ser["values"], "o-", label=lab)
    if ch["log"]:
        ax.set_xscale("log")
        ax.set_yscale("log")
    elif entry.get("history") and any(isinstance(h, dict) and h.get("values") and min(h["values"]) > 0
                                      for ys in entry["runs"].values() for h in ys.values()):
        ax.set_yscale("log")
    ax.set_xlabel(ch["x"] + (" [s]" if ch["x"] in ("cost", "t") else ""))
    ax.set_ylabel(", ".join(ch["y"]))
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(f"{cfg['name']} {cfg['study']['label']}".strip(), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------ driver
def run_study(path, out_dir=None, overrides=None, quick=None, workers=None, max_runs=None, debug=False) -> int:
    """Run (or resume) a sweep study: 0 when every run finished and the results are written,
    1 when a run failed, INCOMPLETE (10) when runs are left for a later call."""
    from ufvm.provenance import git_commit
    from ufvm.study.pool import run_graph

    cfg = load_study(path, overrides or (), quick)
    if out_dir is not None:
        cfg["out"] = str(Path(out_dir))
    w = int(workers if workers is not None else cfg["study"]["workers"])
    if w < 1:
        raise CaseError("workers must be >= 1", file="--workers")
    todo = plan(cfg)
    for r in todo:  # every run's case is valid before any run starts
        make_case(cfg, r)
    out, runs_dir = Path(cfg["out"]), Path(cfg["runs"])
    try:
        out.mkdir(parents=True, exist_ok=True)
        runs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        from ufvm.errors import OutputError

        raise OutputError.from_oserror(e, "cannot create the study's folders") from None
    done = {r["name"] for r in todo if check_done(cfg, r)}
    done -= precursors_to_rerun(todo, done, runs_dir)
    print(f"ufvm study {cfg['name']}{' [' + cfg['study']['label'] + ']' if cfg['study']['label'] else ''}: "
          f"{len(todo)} runs, {len(done)} already done, {w} worker(s); runs in {runs_dir}", flush=True)
    T0 = time.perf_counter()
    n_done = [len(done)]

    def on_done(r, res):
        n_done[0] += 1
        ms = ", ".join(f"{k} {v:.4g}" for k, v in res["metrics"].items() if isinstance(v, (int, float)))
        print(f"[{n_done[0]}/{len(todo)}] {r['name']} done ({res['wall_s']:.1f} s){': ' + ms if ms else ''}",
              flush=True)

    done, failed, stopped = run_graph(todo, done, _RunOne(cfg), workers=w, max_runs=max_runs, debug=debug,
                                      on_done=on_done)
    results = [json.loads((runs_dir / r["name"] / "done.json").read_text()) for r in todo if r["name"] in done]
    complete = len(done) == len(todo)
    summ: dict[str, Any] = {"study": cfg["name"], "study_file": cfg["study_file"], "label": cfg["study"]["label"],
                            "quick": cfg["quick_mode"], "commit": git_commit(short=False),
                            "command": ["ufvm", "study", str(path), *[f"--set={o}" for o in overrides or ()]]
                            + (["--quick"] if cfg["quick_mode"] else []),
                            "runs_total": len(todo), "runs_done": sorted(done), "runs_failed": failed,
                            "complete": complete, "wall_s_this_call": time.perf_counter() - T0,
                            "runs": results,
                            "config": {k: cfg[k] for k in ("study", "base", "precursor", "sweep", "metric", "runs")}}
    if results:
        summ.update(analyse(cfg, results, out))
    _write_json(out / "summary.json", summ)
    bad_analysis = bool(results and cfg["study"]["analysis"] and _run_analysis(cfg, out, debug))
    print(f"ufvm study: {len(done)}/{len(todo)} runs done, {len(failed)} failed; results in {out}", flush=True)
    if not complete and not failed:
        print(f"ufvm study: {len(todo) - len(done)} runs left; run the same command again to resume", flush=True)
    hard = [v for v in failed.values() if v != "dependency failed"]
    if bad_analysis and not hard:
        return 1
    return 0 if complete and not failed else (1 if hard else INCOMPLETE)


def _run_analysis(cfg: dict, out: Path, debug: bool = False) -> int:
    """[study] analysis: ``python SCRIPT OUT`` in a child process (this ufvm importable there);
    its exit status (a failure is one line, its stderr with --debug)."""
    import subprocess
    import sys

    import ufvm

    script = str(cfg["study"]["analysis"])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(Path(ufvm.__file__).resolve().parents[1]),
                                         *([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])])
    r = subprocess.run([sys.executable, script, str(out)], env=env, capture_output=True, text=True)
    if r.stdout:
        print(r.stdout, end="", flush=True)
    if r.returncode:
        last = (r.stderr.strip().splitlines() or ["(no message)"])[-1]
        print(f"ufvm study: the analysis {script} failed (exit {r.returncode}): {last}"
              + (f"\n{r.stderr}" if debug else ""), flush=True)
    return r.returncode
