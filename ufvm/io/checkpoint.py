"""Checkpoints: the run's state (numpy arrays) plus JSON metadata in one file, written
atomically, checksummed, and pruned to the newest K.

File layout (``ckpt_<step:09d>.ufvmck``)::

    b"UFVMCKP2"                     8-byte magic
    uint64 little-endian            length of the JSON header in bytes
    JSON header                     {"meta_bytes": m, "payload_bytes": n, "sha256": hex}
    meta                            m bytes of JSON (the metadata)
    payload                         n bytes: an uncompressed .npz (numpy savez) of the arrays

The sha256 covers meta and payload, so any damage to the data is detected.

``meta`` holds step, time, case_hash, ufvm_version, created (UTC) and any extra items.
A file that is truncated, has a bad magic, a bad header or a checksum mismatch raises
:class:`ufvm.errors.CheckpointError` naming the file.

The state is a dict of numpy arrays; one level of nested dicts is allowed
(``{"flow": {"u": ..., "p": ...}, "bubbles": {...}}``) and is stored as ``"flow/u"``.

    path = write(out / "checkpoints", state, step=120, time=0.048, case_hash=h, keep=2)
    state, meta = read(latest(out / "checkpoints"))
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import json
import math
import os
import re
import struct
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ufvm.errors import CheckpointError


def current_umask() -> int:
    """The process's umask now (read, not changed: Linux reports it in /proc/self/status;
    elsewhere it is set and put back at once).  Read at each write, not at import, so that a
    program that sets its umask after importing ufvm gets files with that umask."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def user_file_mode() -> int:
    """The mode ``open()`` gives a new file (0o666 less the umask); for the files made by
    ``tempfile.mkstemp`` (0600) and renamed into place."""
    return 0o666 & ~current_umask()


def __getattr__(name: str):
    if name == "_UMASK":  # the former import-time constant (ufvm.mesh.node_map reads it)
        return current_umask()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


MAGIC = b"UFVMCKP2"
SUFFIX = ".ufvmck"
_NAME = re.compile(r"^ckpt_(\d+)" + re.escape(SUFFIX) + r"$")
_SEP = "/"


def checkpoint_name(step: int) -> str:
    return f"ckpt_{int(step):09d}{SUFFIX}"


def _flatten(state: Mapping[str, Any]) -> dict[str, np.ndarray]:
    flat: dict[str, np.ndarray] = {}
    for k, v in state.items():
        if not isinstance(k, str) or not k or _SEP in k:
            raise CheckpointError(f"state key {k!r} must be a non-empty string without '/'")
        if isinstance(v, Mapping):
            for k2, v2 in v.items():
                if not isinstance(k2, str) or not k2 or _SEP in k2:
                    raise CheckpointError(f"state key {k}/{k2!r} must be a non-empty string "
                                          "without '/'")
                if isinstance(v2, Mapping):
                    raise CheckpointError(f"state {k}/{k2}: only one level of nesting")
                flat[f"{k}{_SEP}{k2}"] = _array(f"{k}/{k2}", v2)
        else:
            flat[k] = _array(k, v)
    return flat


def _array(name: str, v: Any) -> np.ndarray:
    a = np.asarray(v)
    if a.dtype == object:
        raise CheckpointError(f"state {name}: object arrays cannot be checkpointed")
    return a


def _unflatten(flat: Mapping[str, np.ndarray]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in flat.items():
        if _SEP in k:
            a, b = k.split(_SEP, 1)
            out.setdefault(a, {})[b] = v
        else:
            out[k] = v
    return out


def _json_safe(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, Path):
        return str(v)
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


def encode(state: Mapping[str, Any], meta: Mapping[str, Any]) -> bytes:
    """The bytes of a checkpoint file."""
    buf = io.BytesIO()
    np.savez(buf, **_flatten(state))
    payload = buf.getvalue()
    meta_b = json.dumps(dict(meta), default=_json_safe, sort_keys=True).encode()
    header = json.dumps({"meta_bytes": len(meta_b), "payload_bytes": len(payload),
                         "sha256": hashlib.sha256(meta_b + payload).hexdigest()},
                        sort_keys=True).encode()
    return MAGIC + struct.pack("<Q", len(header)) + header + meta_b + payload


def decode(data: bytes, path: Any = "<bytes>") -> tuple[dict, dict]:
    """(state, meta) from checkpoint bytes; CheckpointError naming ``path`` if damaged."""
    if len(data) < len(MAGIC) + 8:
        raise CheckpointError(f"truncated checkpoint ({len(data)} bytes)", path=path)
    if data[: len(MAGIC)] != MAGIC:
        raise CheckpointError("not a ufvm checkpoint (bad magic)", path=path)
    (hlen,) = struct.unpack("<Q", data[len(MAGIC): len(MAGIC) + 8])
    start = len(MAGIC) + 8
    if hlen > len(data) - start:
        raise CheckpointError("truncated checkpoint (header cut short)", path=path)
    try:
        header = json.loads(data[start: start + hlen].decode("utf-8"))
        mbytes = int(header["meta_bytes"])
        nbytes = int(header["payload_bytes"])
        digest = str(header["sha256"])
        if mbytes < 0 or nbytes < 0:
            raise ValueError
    except (ValueError, KeyError, TypeError, UnicodeDecodeError, OverflowError):
        raise CheckpointError("corrupt checkpoint header", path=path) from None
    body = data[start + hlen:]
    if len(body) < mbytes + nbytes:
        raise CheckpointError(f"truncated checkpoint: {len(body)} of {mbytes + nbytes} "
                              "bytes of data", path=path)
    if len(body) > mbytes + nbytes:
        raise CheckpointError("corrupt checkpoint: trailing bytes", path=path)
    if hashlib.sha256(body).hexdigest() != digest:
        raise CheckpointError("corrupt checkpoint: checksum mismatch", path=path)
    try:
        meta = json.loads(body[:mbytes].decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError):
        raise CheckpointError("corrupt checkpoint metadata (not JSON)", path=path) from None
    check_meta(meta, path)
    payload = body[mbytes:]
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as z:
            flat = {k: z[k] for k in z.files}
    except Exception as e:  # checksum matched, so this is a writer bug; still be clear
        raise CheckpointError(f"unreadable checkpoint payload ({' '.join(str(e).split())})",
                              path=path) from None
    for k in flat:
        if not k or k.startswith(_SEP) or k.endswith(_SEP) or k.count(_SEP) > 1:
            raise CheckpointError(f"corrupt checkpoint: bad field name {k!r}", path=path)
    return _unflatten(flat), meta


def check_meta(meta: Any, path: Any = None) -> None:
    """The metadata must be a table with an integer step >= 0, a finite time >= 0 and a
    string case hash (CheckpointError otherwise)."""
    if not isinstance(meta, dict):
        raise CheckpointError(f"corrupt checkpoint metadata: a {type(meta).__name__}, not a "
                              "table", path=path)
    step, t = meta.get("step"), meta.get("time")
    if not isinstance(step, int) or isinstance(step, bool) or step < 0:
        raise CheckpointError(f"corrupt checkpoint metadata: step {step!r} is not an integer "
                              ">= 0", path=path)
    if not isinstance(t, (int, float)) or isinstance(t, bool) or not _finite(t) or t < 0:
        raise CheckpointError(f"corrupt checkpoint metadata: time {t!r} is not a finite "
                              "number >= 0", path=path)
    if not isinstance(meta.get("case_hash", ""), str):
        raise CheckpointError("corrupt checkpoint metadata: case_hash is not a string",
                              path=path)


def _finite(x) -> bool:
    """A finite number (a Python int too large for a float is not: it is no time value)."""
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file in the same folder, fsync,
    ``os.replace``; the final name never holds a partial file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        try:
            os.fchmod(fd, user_file_mode())  # mkstemp's 0600 would hide results from others
        except OSError:  # pragma: no cover
            pass
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # pragma: no cover - platforms without directory fsync
        pass
    return path


def write(directory: str | Path, state: Mapping[str, Any], *, step: int, time: float,
          case_hash: str = "", keep: int | None = 2, extra: Mapping[str, Any] | None = None
          ) -> Path:
    """Write ``state`` as checkpoint ``directory/ckpt_<step>.ufvmck``; keep the newest
    ``keep`` (None: keep all).  Returns the path."""
    from ufvm import __version__

    meta = {
        "step": int(step),
        "time": float(time),
        "case_hash": case_hash,
        "ufvm_version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if extra:
        meta.update(extra)
    directory = Path(directory)
    path = atomic_write_bytes(directory / checkpoint_name(step), encode(state, meta))
    if keep is not None:
        prune(directory, keep)
    return path


def read(path: str | Path, *, case_hash: str | None = None, case_view: dict | None = None) -> tuple[dict, dict]:
    """(state, meta) of a checkpoint file.  With ``case_hash``, a checkpoint written for a
    different case (physics) is a CheckpointError."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise CheckpointError("checkpoint not found", path=p) from None
    except IsADirectoryError:
        raise CheckpointError("is a directory, expected a checkpoint file", path=p) from None
    except OSError as e:
        raise CheckpointError(f"cannot read checkpoint: {e.strerror}", path=p) from None
    state, meta = decode(data, p)
    if case_hash is not None:
        if not meta.get("case_hash"):
            raise CheckpointError("has no case hash, so it cannot be matched to this case "
                                  f"(this case {case_hash})", path=p)
        if meta["case_hash"] != case_hash:
            diff = ""
            if isinstance(meta.get("case_view"), dict) and case_view is not None:
                from ufvm.case.loader import view_differences

                keys = view_differences(meta["case_view"], case_view)
                if keys:
                    diff = "; differs in " + ", ".join(keys[:6]) + (f" and {len(keys) - 6} more" if len(keys) > 6
                                                                   else "") + " (checkpoint vs this case)"
            raise CheckpointError(f"written for a different case (case hash "
                                  f"{meta['case_hash']}, this case {case_hash}){diff}", path=p)
    return state, meta


#: per-bubble arrays of a Simulation's state: their trailing shape (the first axis is n)
_BUBBLE_ROWS = {"x": (3,), "u": (3,), "d": (), "rho": (), "cell": (), "status": (), "id": (),
                "force_avg": (5, 3)}


def restore_state(sim, state: Mapping[str, Any], path: Any = None) -> None:
    """``sim.set_state(state)`` after checking the state field by field against what this
    simulation writes (``sim.state()``): every field of the flow and the bubbles present,
    with this mesh's shapes and kinds of number; anything inconsistent is a CheckpointError
    naming the field, never a traceback."""
    template = sim.state()
    if not isinstance(state, Mapping):
        raise CheckpointError("corrupt checkpoint: no state table", path=path)

    def bad(msg):
        return CheckpointError(f"inconsistent checkpoint state: {msg}", path=path)

    def same_kind(a, b):
        ka, kb = np.asarray(a).dtype.kind, np.asarray(b).dtype.kind
        num = {"f": "f", "i": "i", "u": "i", "b": "b"}
        return num.get(ka, ka) == num.get(kb, kb) or (ka in "iu" and kb in "iu")

    for group, want in template.items():
        if group not in state:
            raise bad(f"field {group!r} missing")
        got = state[group]
        if isinstance(want, Mapping) != isinstance(got, Mapping):
            raise bad(f"field {group!r} has the wrong structure")
        if not isinstance(want, Mapping):
            if np.shape(got) != np.shape(want) or not same_kind(got, want):
                raise bad(f"{group}: shape {np.shape(got)} {np.asarray(got).dtype}, expected "
                          f"{np.shape(want)} {np.asarray(want).dtype}")
            continue
        if group == "bubbles":
            if "x" not in got:
                raise bad("bubbles/x missing")
            n = np.shape(got["x"])[0] if np.ndim(got["x"]) else -1
            for k, w in want.items():
                if k not in got:
                    raise bad(f"bubbles/{k} missing")
                shp = np.shape(got[k])
                if np.asarray(w).dtype == np.uint8 and np.ndim(w) == 1:  # JSON bytes
                    if len(shp) != 1 or np.asarray(got[k]).dtype != np.uint8:
                        raise bad(f"bubbles/{k}: expected a byte string")
                elif k in _BUBBLE_ROWS:
                    if shp != (n, *_BUBBLE_ROWS[k]):
                        raise bad(f"bubbles/{k}: shape {shp}, expected {(n, *_BUBBLE_ROWS[k])}")
                elif shp != np.shape(w):
                    raise bad(f"bubbles/{k}: shape {shp}, expected {np.shape(w)}")
                if not same_kind(got[k], w):
                    raise bad(f"bubbles/{k}: {np.asarray(got[k]).dtype} numbers, expected "
                              f"{np.asarray(w).dtype}")
            continue
        for k, w in want.items():  # flow, levels: what both have must agree
            if k in got and (np.shape(got[k]) != np.shape(w) or not same_kind(got[k], w)):
                raise bad(f"{group}/{k}: shape {np.shape(got[k])} {np.asarray(got[k]).dtype}, "
                          f"expected {np.shape(w)} {np.asarray(w).dtype}")
    for group, got in state.items():  # arrays of the levels this fresh state does not have
        if isinstance(got, Mapping) and group in ("levels", "prev_level"):
            for k, v in got.items():
                if np.asarray(v).dtype.kind not in "fiub":
                    raise bad(f"{group}/{k}: not numbers")
    try:
        sim.set_state(state)
    except CheckpointError:
        raise
    except (KeyError, ValueError, TypeError, IndexError, AttributeError, UnicodeDecodeError,
            OverflowError, RecursionError) as e:
        name = e.args[0] if isinstance(e, KeyError) and e.args else e
        raise bad(f"{type(e).__name__}: {' '.join(str(name).split())}") from None


def list_checkpoints(directory: str | Path) -> list[Path]:
    """Checkpoint files in ``directory``, oldest (lowest step) first."""
    d = Path(directory)
    if not d.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in d.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def latest(directory: str | Path) -> Path | None:
    """The newest checkpoint in ``directory`` (None if there is none)."""
    found = list_checkpoints(directory)
    return found[-1] if found else None


def resolve(path: str | Path) -> Path:
    """A checkpoint file from a file, a checkpoint folder, or a run folder (its
    ``checkpoints/``); CheckpointError if there is none."""
    p = Path(path)
    if p.is_file():
        return p
    if not p.exists():
        raise CheckpointError("restart path not found", path=p)
    for d in (p, p / "checkpoints"):
        last = latest(d)
        if last is not None:
            return last
    raise CheckpointError("no checkpoint (ckpt_*.ufvmck) found", path=p)


def prune(directory: str | Path, keep: int) -> list[Path]:
    """Delete all but the newest ``keep`` checkpoints; returns the deleted paths."""
    if keep < 1:
        raise ValueError("keep must be >= 1")
    files = list_checkpoints(directory)
    removed = files[:-keep]
    for p in removed:
        try:
            p.unlink()
        except FileNotFoundError:
            pass
    return removed


class Checkpointer:
    """The run's checkpoint plugin: writes every ``every_steps`` steps (0 = only when asked:
    at the end, on SIGTERM, after a divergence with the last good state) into
    ``directory``, keeping the newest ``keep``.

        ck = Checkpointer.from_case(case, out_dir)
        state, meta = ck.restore(restart)            # restart: a path from the CLI
        ...
        ck.maybe_write(step, t, lambda: {"flow": solver.state(), "bubbles": cloud.state()})
    """

    def __init__(self, directory: str | Path, case_hash: str = "", every_steps: int = 0,
                 keep: int = 2):
        self.directory = Path(directory)
        self.case_hash = case_hash
        self.every_steps = int(every_steps)
        self.keep = int(keep)
        self.last: Path | None = None

    @classmethod
    def from_case(cls, case: Mapping[str, Any], out_dir: str | Path) -> "Checkpointer":
        from ufvm.case.loader import case_hash

        c = case["checkpoint"]
        return cls(Path(out_dir) / "checkpoints", case_hash(case), c["every_steps"], c["keep"])

    def due(self, step: int) -> bool:
        return self.every_steps > 0 and step > 0 and step % self.every_steps == 0

    def maybe_write(self, step: int, time: float, state, **extra) -> Path | None:
        """Write if due; ``state`` may be a callable returning the state (only called then)."""
        if not self.due(step):
            return None
        return self.write(step, time, state() if callable(state) else state, **extra)

    def write(self, step: int, time: float, state: Mapping[str, Any], **extra) -> Path:
        self.last = write(self.directory, state, step=step, time=time,
                          case_hash=self.case_hash, keep=self.keep, extra=extra or None)
        return self.last

    def restore(self, path: str | Path) -> tuple[dict, dict]:
        """(state, meta) from a checkpoint file or folder, checked against this case."""
        return read(resolve(path), case_hash=self.case_hash or None)

    def kept(self) -> list[Path]:
        return list_checkpoints(self.directory)
