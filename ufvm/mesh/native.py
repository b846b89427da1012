"""Native mesh format: one ``.npz`` holding every Mesh array plus JSON metadata.

A gmsh file is imported once (``ufvm mesh import``) and the result cached next to it as
``<file>.ufvm.npz``, keyed by the file's SHA-256 and the periodic pairs; runs reuse the cache.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ufvm.errors import MeshError
from ufvm.io.checkpoint import user_file_mode
from ufvm.mesh.mesh import Mesh

FORMAT_VERSION = 1
_ARRAY_FIELDS = [f.name for f in dataclasses.fields(Mesh) if f.name not in ("name", "n_internal", "patch_names", "patch_slices", "periodic", "meta")]


def save(mesh: Mesh, path) -> Path:
    path = Path(path)
    arrays = {k: getattr(mesh, k) for k in _ARRAY_FIELDS}
    per = {}
    for pname, info in mesh.periodic.items():
        arrays[f"periodic__{pname}"] = info["faces"]
        per[pname] = [float(x) for x in info["translation"]]
    meta = {
        "format": FORMAT_VERSION,
        "name": mesh.name,
        "n_internal": mesh.n_internal,
        "patch_names": list(mesh.patch_names),
        "patch_slices": {k: list(map(int, v)) for k, v in mesh.patch_slices.items()},
        "periodic": per,
        "meta": {k: v for k, v in mesh.meta.items() if isinstance(v, (str, int, float, bool, list))},
    }
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    # a temporary file of its own in the same folder, renamed into place: two processes
    # converting the same mesh at once (two runs, a study's workers) never write into one file
    # nor rename each other's away, and a reader sees the whole file or none
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, user_file_mode())  # mkstemp's 0600: the mode open() would give
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def load(path) -> Mesh:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["__meta__"]).decode())
            arrays = {k: z[k] for k in _ARRAY_FIELDS}
            periodic = {
                p: {"faces": z[f"periodic__{p}"], "translation": np.array(t)} for p, t in meta["periodic"].items()
            }
    except Exception as exc:  # corrupt, truncated or foreign file
        raise MeshError(f"{path}: not a readable ufvm native mesh ({exc.__class__.__name__}: {exc})") from None
    if meta.get("format") != FORMAT_VERSION:
        raise MeshError(f"{path}: native mesh format {meta.get('format')} is not {FORMAT_VERSION}; re-import it")
    return Mesh(
        name=meta["name"],
        n_internal=int(meta["n_internal"]),
        patch_names=tuple(meta["patch_names"]),
        patch_slices={k: tuple(v) for k, v in meta["patch_slices"].items()},
        periodic=periodic,
        meta=meta.get("meta", {}),
        **arrays,
    )


def file_hash(path, extra: str = "") -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    h.update(extra.encode())
    return h.hexdigest()
