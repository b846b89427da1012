"""Reading case files: TOML parse, ``--set`` overrides, validation, case hash, and the
case's mesh (file, native cache or shipped generator).

    case = load_case("cases/gaussian_vortex/case.toml", overrides=["time.end=0.1"])
    mesh = load_case_mesh(case)            # None when flow.mode = "analytic"
    check_case_mesh(case, mesh)            # every patch the case names exists, and back
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import importlib
import importlib.util
import json
import logging
import re
import tomllib
from pathlib import Path
from typing import Any, Sequence

from ufvm.case import schema
from ufvm.errors import CaseError, FeatureUnavailable, MeshError

_KEY_PART = re.compile(r"^[A-Za-z0-9_\-]+$")


# --------------------------------------------------------------------------------------
# overrides


def parse_override(text: str) -> tuple[list[str | int], Any]:
    """``"section.key=value"`` -> (["section", "key"], value).

    The value is parsed as TOML (``1e-3``, ``true``, ``[0, 1, 0]``, ``"x"``); anything that
    is not valid TOML is taken as a bare string (``--set boundary.top.type=slip``).
    A purely numeric part indexes an array of tables (``bubbles.inject.0.diameter=1e-3``)."""
    if not isinstance(text, str) or "=" not in text:
        raise CaseError(f"override {text!r} must look like section.key=value", file="--set")
    dotted, _, raw = text.partition("=")
    dotted = dotted.strip()
    raw = raw.strip()
    parts = split_key(dotted, text)
    if len(parts) < 2 and not (len(parts) == 1 and isinstance(parts[0], str)):
        raise CaseError(f"override {text!r}: bad key {dotted!r}", file="--set")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return parts, value


def _dotted(parts: Sequence[str | int]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


def split_key(dotted: str, text: str | None = None) -> list[str | int]:
    """``"bubbles.inject.0.diameter"`` -> ["bubbles", "inject", 0, "diameter"] (a CaseError
    naming ``text``, the override it came from, when a part is not a plain name)."""
    text = dotted if text is None else text
    parts: list[str | int] = []
    for p in str(dotted).split("."):
        p = p.strip()
        if not p or not _KEY_PART.match(p):
            raise CaseError(f"override {text!r}: bad key {dotted!r} (dotted names like "
                            "time.end)", file="--set")
        parts.append(int(p) if p.isdigit() else p)
    return parts


def set_value(data: dict, parts: Sequence[str | int], value: Any, text: str = "") -> None:
    """Set ``data[parts...] = value`` in place, creating tables on the way (the one
    implementation behind ``--set``, study sweeps and study ``[base]`` tables)."""
    text = text or f"{_dotted(parts)}={value!r}"
    node: Any = data
    for i, p in enumerate(parts[:-1]):
        nxt = parts[i + 1]
        if isinstance(p, int):
            if not isinstance(node, list) or p >= len(node):
                n = len(node) if isinstance(node, list) else 0
                raise CaseError(f"override {text!r}: index {p} out of range "
                                f"(there are {n} entries)", file="--set",
                                key=_dotted(parts[: i + 1]))
            node = node[p]
        else:
            if not isinstance(node, dict):
                raise CaseError(f"override {text!r}: {_dotted(parts[:i])} is not a "
                                "table", file="--set", key=_dotted(parts[: i + 1]))
            if p not in node:
                node[p] = [] if isinstance(nxt, int) else {}
            node = node[p]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise CaseError(f"override {text!r}: index {last} out of range",
                            file="--set", key=_dotted(parts))
        node[last] = value
    else:
        if not isinstance(node, dict):
            raise CaseError(f"override {text!r}: {_dotted(parts[:-1])} is not a table",
                            file="--set", key=_dotted(parts))
        node[last] = value


def apply_overrides(raw: dict, overrides: Sequence[str]) -> tuple[dict, list[str]]:
    """A copy of ``raw`` with the overrides applied, and their dotted keys."""
    data = copy.deepcopy(raw)
    keys = []
    for text in overrides:
        parts, value = parse_override(text)
        keys.append(_dotted(parts))
        set_value(data, parts, value, text)
    return data, keys


def apply_values(raw: dict, values: dict[str, Any]) -> tuple[dict, list[str]]:
    """A copy of ``raw`` with ``{"dotted.key": value}`` set (parsed values: a study's sweep
    and ``[base]``), and their dotted keys."""
    data = copy.deepcopy(raw)
    keys = []
    for dotted, value in values.items():
        parts = split_key(dotted)
        keys.append(_dotted(parts))
        set_value(data, parts, copy.deepcopy(value))
    return data, keys


# --------------------------------------------------------------------------------------
# loading


def parse_toml(text: str | bytes, file: str = "<case>") -> dict:
    """Parse TOML text; a syntax error becomes a CaseError naming file, line and column."""
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as e:
            raise CaseError(f"not UTF-8 text ({e.reason} at byte {e.start})", file=file) \
                from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CaseError(f"TOML syntax error: {e}", file=file) from None
    except (ValueError, TypeError, RecursionError) as e:  # pragma: no cover - defensive
        raise CaseError(f"cannot parse TOML: {e}", file=file) from None


def load_case_text(text: str | bytes, file: str = "<case>", base_dir: Path | None = None,
                   overrides: Sequence[str] = ()) -> dict:
    """Parse, override and validate case-file text (see :func:`load_case`)."""
    raw = parse_toml(text, file)
    data, keys = apply_overrides(raw, overrides)
    try:
        case = schema.validate(data, file=file, base_dir=base_dir, overrides=keys)
    except RecursionError:  # pragma: no cover - absurdly nested input
        raise CaseError("case nested too deeply", file=file) from None
    case["_source"] = {"file": file, "overrides": list(overrides)}
    check_mesh_keys(case)
    if not case["case"]["name"]:  # named after its file (cases/x/case.toml: after its folder, x)
        stem = Path(file).stem if str(file).endswith(".toml") else ""
        name = stem if stem and stem != "case" else (Path(base_dir).name if base_dir else "")
        case["case"]["name"] = name if schema._SAFE_NAME.match(name) and ".." not in name \
            else "case"
    return case


def load_case(path: str | Path, overrides: Sequence[str] = ()) -> dict:
    """Read, override and validate a case file; returns the case dict with all defaults.

    ``case["_source"]`` records the file and the overrides.  Raises CaseError."""
    p = Path(path)
    try:
        text = p.read_bytes()
    except FileNotFoundError:
        raise CaseError("case file not found", file=str(p)) from None
    except IsADirectoryError:
        raise CaseError("is a directory, expected a .toml case file", file=str(p)) from None
    except OSError as e:
        raise CaseError(f"cannot read: {e.strerror}", file=str(p)) from None
    return load_case_text(text, file=str(p), base_dir=p.resolve().parent, overrides=overrides)


def validate_dict(raw: dict, overrides: Sequence[str] = (), name: str = "<dict>",
                  base_dir: Path | None = None) -> dict:
    """Validate a case given as a Python dict (the Python API for what a file cannot say);
    ``base_dir`` resolves its relative paths (default: as given)."""
    data, keys = apply_overrides(raw, overrides)
    case = schema.validate(data, file=name, base_dir=base_dir, overrides=keys)
    case["_source"] = {"file": name, "overrides": list(overrides)}
    check_mesh_keys(case)
    if not case["case"]["name"]:
        case["case"]["name"] = "case"
    return case


_NO_NODE_MAP = ("mesh.node_map moves the nodes of a .msh (mesh.file or a shipped mesh) or of a "
                "ufvm.mesh.generate generator that takes a node_map (box); generator {name!r} takes none")


def check_mesh_keys(case: dict) -> None:
    """The [mesh] keys a case gives are ones its kind of mesh reads, checked when the case is
    validated (a study: before any run starts), without building the mesh; a CaseError naming
    the key.  mesh.file reads the file as it is (no resolution, no params); a shipped mesh takes
    a resolution its generator parses (:func:`check_shipped_resolution`) and no params; a
    ufvm.mesh.generate function takes params (and a resolution) it accepts, and its periodic
    pairs in its params (mesh.periodic is for .msh meshes)."""
    if (case.get("flow") or {}).get("mode") == "analytic":
        return
    m = case.get("mesh") or {}
    src = case.get("_source", {}).get("file", "<case>")
    name = m.get("generator")
    if m.get("file"):
        for k in ("resolution", "params"):
            if m.get(k):
                raise CaseError(f"mesh.{k} is for a generator; mesh.file {str(m['file'])!r} is read as it is "
                                "(the key would be ignored)", file=src, key=f"mesh.{k}")
        return
    if not isinstance(name, str) or not _NAME_OK.match(name):
        return
    if name in shipped_meshes():
        if m.get("params"):
            raise CaseError(f"shipped mesh {name!r} takes mesh.resolution, not mesh.params (those are the "
                            "arguments of a ufvm.mesh.generate function; they would be ignored)", file=src,
                            key="mesh.params")
        check_shipped_resolution(case)
        return
    try:
        fn = getattr(importlib.import_module("ufvm.mesh.generate"), name, None)
    except ImportError:
        return
    if not callable(fn):
        return
    if m.get("periodic"):
        raise CaseError(f"generator {name!r} pairs its periodic patches itself: give them in mesh.params "
                        f"(e.g. periodic = \"z\"), not mesh.periodic {list(m['periodic'])!r} (it would be ignored)",
                        file=src, key="mesh.periodic")
    import inspect

    sig = inspect.signature(fn)
    if m.get("node_map") and "node_map" not in sig.parameters:
        raise CaseError(_NO_NODE_MAP.format(name=name), file=src, key="mesh.node_map")
    if "node_map" in (m.get("params") or {}):
        raise CaseError(f"generator {name!r}: give the node map as mesh.node_map (a table {{type = NAME, ...}}), "
                        "not mesh.params.node_map", file=src, key="mesh.params.node_map")
    if m.get("resolution") is not None and "resolution" not in sig.parameters:
        raise CaseError(f"generator {name!r} takes no resolution; give its arguments in mesh.params",
                        file=src, key="mesh.resolution")
    kwargs = dict(m.get("params") or {})
    if m.get("resolution") is not None:
        kwargs.setdefault("resolution", m["resolution"])
    try:
        sig.bind_partial(**kwargs)  # unknown names (a missing argument: when the mesh is built)
    except TypeError as e:
        import difflib

        unknown = [k for k in kwargs if k not in sig.parameters]
        close = difflib.get_close_matches(unknown[0], list(sig.parameters), n=1) if unknown else []
        raise CaseError(f"generator {name!r}: {e}" + (f"; did you mean {close[0]!r}?" if close else "")
                        + f" (its arguments: {', '.join(sig.parameters)})", file=src, key="mesh.params") from None


def check_shipped_resolution(case: dict) -> None:
    """A shipped mesh's ``mesh.resolution`` is one its generator can build: checked with the
    generator's own parser (``parse_res`` of ufvm/mesh/library/<name>.py), without building
    the mesh, when the case is validated; so a study refuses a bad swept resolution before any
    run starts instead of when that run starts (after its precursor, maybe an hour later).  The
    cell counts and sizes it gives must be positive.  A CaseError naming the key and the value.
    A generator without ``parse_res``, or one that cannot be imported here (gmsh missing: the
    mesh may still come from the cache), is not checked."""
    m = case.get("mesh") or {}
    name, res = m.get("generator"), m.get("resolution")
    if (case.get("flow") or {}).get("mode") == "analytic" or m.get("file") or res is None:
        return
    if not (isinstance(name, str) and _NAME_OK.match(name) and name in shipped_meshes()):
        return
    from ufvm.mesh import library

    try:
        parse = getattr(library.get(name), "parse_res", None)
    except ImportError:
        return
    if not callable(parse):
        return
    src = case.get("_source", {}).get("file", "<case>")
    named = list(getattr(library.get(name), "RESOLUTIONS", None) or ())
    where = (f"named ones: {', '.join(named)}; " if named else "") + \
        f"its forms: python -m pydoc ufvm.mesh.library.{name}"
    try:
        parsed = parse(res)
    except (ValueError, TypeError, KeyError) as e:
        raise CaseError(f"{res!r} is not a resolution of shipped mesh {name!r} ({type(e).__name__}: {e}; "
                        f"{where})", file=src, key="mesh.resolution") from None
    vals = parsed if isinstance(parsed, (tuple, list)) else (parsed,)
    bad = [v for v in vals if isinstance(v, (int, float)) and not isinstance(v, bool) and not v > 0]
    if bad:
        raise CaseError(f"{res!r} is not a resolution of shipped mesh {name!r}: it gives {tuple(vals)!r}, and "
                        f"cell counts and sizes must be positive ({where})", file=src, key="mesh.resolution")


def model_kwargs(table: dict, drop: Sequence[str] = ("type",)) -> dict:
    """The keys of a validated model table that were given or have a default, as keyword
    arguments: unset keys (None) and ``drop`` are left out.

        bc = make_bc({"type": spec["type"], **model_kwargs(spec)})"""
    return {k: v for k, v in table.items() if v is not None and k not in drop}


_HASH_EXCLUDE = ("case", "output", "checkpoint", "monitors", "plugins", "_source")
_HASH_EXCLUDE_TIME = ("end", "max_steps")
#: solver keys left out of the hash while unset (None: the solver's default), so that the cases
#: hashed before these keys existed keep their hash (their checkpoints still restart)
_HASH_OMIT_UNSET_SOLVER = ("nonorth", "nonorth_iters", "transpose", "a6_boundary", "momentum_backend",
                           "cell_velocity", "convection_face", "face_fit", "poisson_smoother")


def hashed_view(case: dict) -> dict:
    """The part of a validated case that :func:`case_hash` hashes (JSON values): the physics;
    not [case], [output], [checkpoint], [monitors], time.end, time.max_steps."""
    data = {k: v for k, v in case.items() if k not in _HASH_EXCLUDE}
    if "time" in data:
        data["time"] = {k: v for k, v in data["time"].items() if k not in _HASH_EXCLUDE_TIME}
    if isinstance(data.get("solver"), dict):
        data["solver"] = {k: v for k, v in data["solver"].items()
                          if not (k in _HASH_OMIT_UNSET_SOLVER and v is None)}
    content = mesh_content_hash(case)
    if content:
        data["_mesh_content"] = content
    return json.loads(json.dumps(data, sort_keys=True, default=str))


def case_hash(case: dict) -> str:
    """sha256 (hex, 16 chars) of the physics of a validated case (:func:`hashed_view`).

    Excludes what may change on restart: [case], [output], [checkpoint], [monitors],
    time.end and time.max_steps."""
    blob = json.dumps(hashed_view(case), sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def view_differences(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two hashed views, "key (A vs B)"."""
    out = []
    for k in sorted(set(a) | set(b)):
        full = f"{prefix}.{k}" if prefix else k
        va, vb = a.get(k, "<unset>"), b.get(k, "<unset>")
        if isinstance(va, dict) and isinstance(vb, dict):
            out += view_differences(va, vb, full)
        elif va != vb:
            out.append(f"{'mesh (its content)' if k == '_mesh_content' else full} "
                       f"({json.dumps(va)[:40]} vs {json.dumps(vb)[:40]})")
    return out


_CONTENT_CACHE: dict[tuple, str] = {}


def mesh_content_hash(case: dict) -> str:
    """What the case's mesh *is*, not where it is: the sha256 of mesh.file's bytes, or of the
    shipped generator module (ufvm/mesh/library/<name>.py and its helpers); "" when neither applies
    (structured generators: their params are in the case).  A missing file hashes as
    "missing" (the run then fails on the mesh, exit 4)."""
    m = case.get("mesh") or {}
    if (case.get("flow") or {}).get("mode") == "analytic":
        return ""
    f = m.get("file")
    if f:
        p = Path(f)
        try:
            st = p.stat()
        except OSError:
            return "missing"
        key = (str(p.resolve()), st.st_size, st.st_mtime_ns, st.st_ino)
        if key not in _CONTENT_CACHE:
            h = hashlib.sha256()
            try:
                with open(p, "rb") as fh:
                    for chunk in iter(lambda: fh.read(1 << 20), b""):
                        h.update(chunk)
            except OSError:
                return "unreadable"
            _CONTENT_CACHE[key] = h.hexdigest()[:16]
        return _CONTENT_CACHE[key]
    name = m.get("generator")
    if name and _NAME_OK.match(str(name)) and str(name) in shipped_meshes():
        return "script:" + _scripts_hash(str(name))
    return ""


# --------------------------------------------------------------------------------------
# meshes


def meshes_dir() -> Path:
    """The shipped gmsh meshes: the package folder ufvm/mesh/library/."""
    from ufvm.mesh import library

    return library.HERE


def shipped_meshes() -> list[str]:
    """Names of the shipped meshes (ufvm/mesh/library/<name>.py)."""
    from ufvm.mesh import library

    return library.names()


def mesh_cache_dir() -> Path:
    """Where built shipped meshes are cached: ``$UFVM_MESH_CACHE`` if set; else meshes/cache/
    of a source checkout (the folder next to the package, when it exists); else the user's
    cache (``$XDG_CACHE_HOME/ufvm/meshes``, default ``~/.cache/ufvm/meshes``)."""
    import os

    env = os.environ.get("UFVM_MESH_CACHE", "").strip()
    if env:
        return Path(env).expanduser()
    import ufvm

    checkout = Path(ufvm.__file__).resolve().parents[1] / "meshes"
    if checkout.is_dir():
        return checkout / "cache"
    base = os.environ.get("XDG_CACHE_HOME", "").strip() or str(Path.home() / ".cache")
    return Path(base) / "ufvm" / "meshes"


_NAME_OK = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_\-]*$")


def _load_script(name: str):
    """The module of shipped mesh ``name`` (a MeshError naming the known ones otherwise)."""
    if not isinstance(name, str) or not _NAME_OK.match(name):
        raise MeshError(f"{name!r} is not a shipped mesh name (letters, digits, '_' and '-'; "
                        f"see `ufvm mesh list`)")
    known = shipped_meshes()
    if name not in known:
        import difflib

        close = difflib.get_close_matches(name, known, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise MeshError(f"no shipped mesh {name!r}{hint} (known: {', '.join(known) or 'none'})")
    from ufvm.mesh import library

    try:
        mod = library.get(name)
    except ImportError as e:  # gmsh missing, most often
        raise MeshError(f"shipped mesh {name!r} cannot be built here: {e}") from e
    if not callable(getattr(mod, "build", None)):
        raise MeshError(f"mesh module {mod.__name__} has no build(resolution, path) function")
    return mod


def build_shipped_mesh(name: str, resolution: str | int | None, out: Path) -> Path:
    """Run shipped mesh ``name``'s ``build(resolution, path)``; returns the .msh written."""
    mod = _load_script(name)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        result = mod.build(path=out) if resolution is None else mod.build(resolution, out)
    except MeshError:
        raise
    except Exception as e:  # gmsh raises plain Exception; bad resolutions ValueError
        raise MeshError(f"mesh {name!r} resolution {resolution!r}: {type(e).__name__}: "
                        f"{e}") from e  # `ufvm --debug` shows the script's traceback
    result = Path(result) if result is not None else out
    if not result.is_file():
        raise MeshError(f"mesh script {name!r} wrote no file at {result}")
    return result


def _scripts_hash(name: str) -> str:
    """Hash of ufvm/mesh/library/<name>.py and the shared helpers (_*.py, not __init__.py)."""
    from ufvm.mesh import library

    h = hashlib.sha256()
    for p in library.source_files(name):
        try:
            h.update(p.read_bytes())
        except OSError:
            pass
    return h.hexdigest()[:10]


def _writable_dir(preferred: Path, fallback: Path | None = None) -> Path:
    """``preferred`` (created) if a file can be made there; else ``fallback`` if given and
    writable; else a private temporary folder (a read-only cache, a read-only install)."""
    import tempfile

    for d in (preferred, fallback):
        if d is None:
            continue
        try:
            d.mkdir(parents=True, exist_ok=True)
            tempfile.NamedTemporaryFile(dir=d, delete=True).close()
            return d
        except OSError:
            continue
    return Path(tempfile.mkdtemp(prefix="ufvm-mesh-"))


@contextlib.contextmanager
def cache_lock(d: Path):
    """An exclusive lock on the cache folder ``d`` (flock on the folder itself: no file of its
    own): the processes of a study that need the same mesh build it, and convert it to the
    native .npz beside it, one at a time; the others then find it made."""
    import os

    try:
        import fcntl

        fd = os.open(d, os.O_RDONLY)
    except (ImportError, OSError):  # no flock here: unlocked, as before
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


def cached_shipped_mesh(name: str, resolution: str | int | None,
                        cache_dir: Path | None = None, fallback_dir: Path | None = None) -> Path:
    """The .msh of a shipped mesh, built once into :func:`mesh_cache_dir` (or ``cache_dir``) and
    reused by every later run while the script is unchanged (``fallback_dir``, then a private
    temporary folder, when the cache cannot be written); built under the cache's lock, under a
    temporary name and renamed, so concurrent runs build it once and never read a half-written
    file."""
    import os
    import tempfile

    _load_script(name)  # a clear MeshError for an unknown name before touching the cache
    res = "default" if resolution is None else re.sub(r"[^A-Za-z0-9_.-]", "_", str(resolution))
    d = _writable_dir(Path(cache_dir) if cache_dir is not None else mesh_cache_dir(),
                      Path(fallback_dir) if fallback_dir is not None else None)
    final = d / f"{name}_{res}_{_scripts_hash(name)}.msh"
    if final.is_file():
        return final
    with cache_lock(d):
        if final.is_file():  # another process built it while this one waited
            return final
        fd, tmp = tempfile.mkstemp(prefix=f".{final.stem}.", suffix=".msh", dir=d)
        os.close(fd)
        try:
            built = build_shipped_mesh(name, resolution, Path(tmp))
            from ufvm.io.checkpoint import user_file_mode

            os.chmod(built, user_file_mode())  # mkstemp's 0600: the user's umask instead
            os.replace(built, final)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return final


def _periodic_pairs(pairs: Sequence[str]) -> list[tuple[str, str]]:
    out = []
    for p in pairs:
        a, sep, b = p.partition(":")
        if not sep or not a or not b:
            raise MeshError(f"periodic pair {p!r} must be written a:b")
        out.append((a, b))
    return out


def _mesh_api():
    try:
        return importlib.import_module("ufvm.mesh")
    except ImportError as e:
        raise FeatureUnavailable(f"ufvm.mesh is not available yet ({e})") from None


def call_mesh_reader(fn, path, *args, **kwargs):
    """``fn(path, ...)``, turning meshio's ``sys.exit(1)`` on an unreadable file (and its
    ReadError) into a MeshError naming the file."""
    import contextlib
    import io

    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            return fn(path, *args, **kwargs)
    except SystemExit:
        said = " ".join(buf.getvalue().split())
        raise MeshError(f"{path}: not a mesh file meshio can read"
                        + (f" ({said})" if said else "")) from None
    except Exception as e:
        if type(e).__name__ == "ReadError":
            raise MeshError(f"{path}: {e}") from None
        raise
    finally:
        out = buf.getvalue()
        if out.strip():
            logging.getLogger("ufvm.mesh").debug("mesh reader said: %s", out.strip())


def read_mesh(path: str | Path, periodic: Sequence[str] = ()):
    """A Mesh from a .msh (via ``ufvm.mesh.load``) or a native .npz cache."""
    p = Path(path)
    if not p.is_file():
        raise MeshError(f"mesh file not found: {p}")
    mesh_mod = _mesh_api()
    try:
        if p.suffix == ".npz":
            native = importlib.import_module("ufvm.mesh.native")
            return native.load(p)
        load = getattr(mesh_mod, "load", None)
        if load is None:
            raise FeatureUnavailable("ufvm.mesh.load is not available yet")
        return call_mesh_reader(load, p, periodic=_periodic_pairs(periodic))
    except (MeshError, FeatureUnavailable):
        raise
    except ImportError as e:
        raise FeatureUnavailable(f"mesh reader not available yet ({e})") from None
    except (ValueError, KeyError, OSError) as e:
        raise MeshError(f"{p}: {e}") from e


def load_case_mesh(case: dict, work_dir: Path | None = None):
    """The case's Mesh (None for flow.mode = "analytic").

    mesh.file: read it; mesh.generator: a shipped gmsh script (built once into the mesh cache,
    :func:`mesh_cache_dir`, and reused by every run and study: not into each run's folder) or a
    ``ufvm.mesh.generate`` function called with ``params`` as keyword arguments (e.g.
    ``generator = "box"``, ``params = {nx = 8, ny = 8, nz = 1, periodic = "z"}``).  A
    ``mesh.node_map`` .msh is made once into the cache too; a generator's (box's) nodes are
    moved by the generator before it makes the cells (built in numpy each time, no cache).
    ``work_dir`` (the run folder) is where they go only when the cache cannot be written."""
    if case["flow"]["mode"] == "analytic":
        return None
    m = case["mesh"]
    nmap = m.get("node_map")
    if m["file"]:
        f = Path(m["file"])
        if nmap:
            if f.suffix != ".msh":
                raise CaseError("mesh.node_map moves the nodes of a .msh file", file=case["_source"]["file"],
                                key="mesh.node_map")
            f = _mapped(f, nmap, work_dir)
            with cache_lock(f.parent):  # the native .npz beside it: made by one process
                return read_mesh(f, m["periodic"])
        return read_mesh(f, m["periodic"])
    name = m["generator"]
    if name in shipped_meshes():
        msh = cached_shipped_mesh(name, m["resolution"], fallback_dir=work_dir)
        if nmap:
            msh = _mapped(msh, nmap, work_dir)
        with cache_lock(msh.parent):  # the native .npz beside it: made by one process
            return read_mesh(msh, m["periodic"])
    try:
        gen = importlib.import_module("ufvm.mesh.generate")
    except ImportError as e:
        raise FeatureUnavailable(f"ufvm.mesh.generate is not available yet ({e})") from None
    fn = getattr(gen, name, None)
    if not callable(fn):
        raise MeshError(f"no mesh generator {name!r}")
    kwargs = dict(m["params"])
    if nmap:  # the generator moves its nodes before it makes the cells (box: the grid's)
        import inspect

        if "node_map" not in inspect.signature(fn).parameters:
            raise CaseError(_NO_NODE_MAP.format(name=name), file=case["_source"]["file"], key="mesh.node_map")
        from ufvm.mesh.node_map import make_map

        kwargs["node_map"] = make_map(dict(nmap))
    if m["resolution"] is not None:
        import inspect

        if "resolution" not in inspect.signature(fn).parameters:
            raise CaseError(f"generator {name!r} takes no resolution; give its arguments "
                            f"in mesh.params", file=case["_source"]["file"],
                            key="mesh.resolution")
        kwargs.setdefault("resolution", m["resolution"])
    try:
        return fn(**kwargs)
    except (MeshError, FeatureUnavailable):
        raise
    except TypeError as e:
        raise CaseError(f"generator {name!r}: {e}", file=case["_source"]["file"],
                        key="mesh.params") from None
    except Exception as e:  # bad parameter values: a user error, not a traceback
        raise MeshError(f"generator {name!r} with mesh.params {dict(m['params'])}"
                        + (f" and mesh.node_map {dict(nmap)}" if nmap else "")
                        + f": {type(e).__name__}: {e}") from e


def _mapped(msh: Path, nmap: dict, work_dir: Path | None) -> Path:
    """mesh.node_map: ``msh`` with its nodes moved, built once into the mesh cache."""
    from ufvm.mesh.node_map import mapped_msh

    d = _writable_dir(mesh_cache_dir(), Path(work_dir) if work_dir is not None else None)
    try:
        with cache_lock(d):  # named by the source's bytes and the map: made once, by one process
            return mapped_msh(Path(msh), dict(nmap), d)
    except (OSError, ValueError) as e:
        raise MeshError(f"mesh.node_map on {msh}: {type(e).__name__}: {e}") from e


def check_case_mesh(case: dict, mesh) -> None:
    """Every [boundary.<patch>] names a mesh patch, and every mesh patch has a boundary
    condition (periodic patches merged into internal faces need none).  Raises MeshError."""
    if mesh is None:
        return
    patches = list(getattr(mesh, "patch_names", ()))
    periodic: set[str] = set()
    for pair in list(getattr(mesh, "periodic", {}) or {}) + list(case["mesh"]["periodic"]):
        periodic.update(str(pair).split(":"))
    src = case.get("_source", {}).get("file", "<case>")
    mesh_name = getattr(mesh, "name", "") or "the mesh"
    for patch in case["boundary"]:
        if patch not in patches and patch not in periodic:
            import difflib

            close = difflib.get_close_matches(patch, patches, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise MeshError(f"{src}: [boundary.{patch}]: {mesh_name} has no boundary group "
                            f"{patch!r}{hint} (its groups: {', '.join(patches) or 'none'})")
    missing = [p for p in patches if p not in case["boundary"] and p not in periodic]
    if missing:
        raise MeshError(f"{src}: mesh patch(es) {', '.join(map(repr, missing))} of "
                        f"{mesh_name} have no [boundary.<patch>] condition")
    check_injections(case, mesh)


def check_injections(case: dict, mesh) -> None:
    """Every bubble release point (and, with a spread, 8 points on the rim of its release
    disk) is inside the mesh: a CaseError now, not a failure at the release time."""
    b = case.get("bubbles") or {}
    if mesh is None or not b.get("enabled") or not b.get("inject"):
        return
    import numpy as np

    pts, which = [], []
    for k, inj in enumerate(b["inject"]):
        x0 = np.asarray(inj["position"], float)
        pts.append(x0)
        which.append(k)
        r = float(inj.get("spread") or 0.0)
        if r > 0:
            for a in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
                x = x0.copy()
                x[:2] += r * np.array([np.cos(a), np.sin(a)])
                pts.append(x)
                which.append(k)
    try:
        from ufvm.bubbles.search import brute_force_all
    except ImportError:  # pragma: no cover - bubbles not built
        return
    cells = np.asarray(brute_force_all(mesh, np.array(pts)))
    bad = np.flatnonzero(cells < 0)
    if bad.size:
        i = int(bad[0])
        k = which[i]
        inj = b["inject"][k]
        what = "position" if np.allclose(pts[i], inj["position"]) else \
            f"release disk (spread {inj['spread']:g} m)"
        raise CaseError(f"bubble injection {k} at {list(map(float, inj['position']))} m "
                        f"(t = {inj['time']:g} s): its {what} reaches "
                        f"{[round(float(v), 9) for v in pts[i]]}, outside the mesh "
                        f"(bbox {np.asarray(mesh.bbox).tolist()})",
                        file=case.get("_source", {}).get("file"),
                        key=f"bubbles.inject[{k}].position")
