"""Meshes: the ``Mesh`` dataclass, the meshio/gmsh importer, structured generators, the
native cache.

``load(path, periodic=[("zmin", "zmax")])`` reads a gmsh ``.msh`` (through meshio) or a native
``.npz``; a ``.msh`` is imported once and cached beside it as ``<file>.ufvm.npz``.
"""

from __future__ import annotations

from pathlib import Path

from ufvm.errors import MeshError
from ufvm.linalg import malloc as _malloc
from ufvm.mesh.mesh import Mesh

_malloc.configure()  # freed mesh-sized arrays go back to the system (issue 18, memory)

__all__ = ["Mesh", "load", "import_msh"]


def _norm_periodic(periodic):
    out = []
    for p in periodic or ():
        if isinstance(p, str):
            if ":" not in p:
                raise MeshError(f"periodic pair {p!r} must be written 'a:b'")
            a, b = p.split(":", 1)
            out.append((a.strip(), b.strip()))
        else:
            a, b = p
            out.append((str(a), str(b)))
    return out


def import_msh(path, periodic=(), name=None) -> Mesh:
    """Read a gmsh file with meshio and build the connectivity (no cache)."""
    import meshio

    from ufvm.mesh.build import from_meshio

    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: mesh file not found")
    try:
        m = meshio.read(path, file_format="gmsh")
    except (Exception, SystemExit) as exc:  # meshio calls sys.exit on some unreadable files
        raise MeshError(f"{path}: meshio cannot read it as a gmsh file ({exc.__class__.__name__}: {exc})") from None
    try:
        return from_meshio(m, periodic=_norm_periodic(periodic), name=name or path.stem, meta={"source": str(path)})
    except MeshError as exc:
        raise MeshError(f"{path}: {exc}") from None


def cache_path(path) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".ufvm.npz")


def load(path, periodic=(), cache=True, name=None) -> Mesh:
    """Load a mesh: native ``.npz`` directly, ``.msh`` through the cache."""
    from ufvm.mesh import native

    path = Path(path)
    if path.suffix == ".npz":
        return native.load(path)
    periodic = _norm_periodic(periodic)
    key = native.file_hash(path, repr(sorted(periodic))) if path.exists() else None
    cp = cache_path(path)
    if cache and key and cp.exists():
        try:
            m = native.load(cp)
            if m.meta.get("hash") == key:
                return m
        except MeshError:
            pass  # stale or corrupt cache: rebuild
    m = import_msh(path, periodic=periodic, name=name)
    if cache and key:
        m.meta["hash"] = key
        try:
            native.save(m, cp)
        except OSError:
            pass  # read-only location: run without a cache
    return m
