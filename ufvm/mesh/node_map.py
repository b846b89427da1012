"""Node maps of a mesh (case key ``mesh.node_map``): the nodes of a .msh moved by a smooth map
before the mesh is read, e.g. to grade a shipped mesh, or those of a ``ufvm.mesh.generate.box``
grid before its cells are made (the box's ``node_map`` argument: :func:`make_map`'s function).

  radial  r -> R f(r/R), f(s) = s + a s (s - 1) in the x-y plane (z unchanged): cells
          (1 - a)/(1 + a) times the uniform size at the centre, growing to r = R, which stays
          (the ``-core`` graded variant of the Rankine meshes: a = 0.4, R = 5 r_c)
  sine    x -> x + a sin(x), y -> y + a sin(y) (z unchanged): a periodic grading of the
          [0, 2 pi]^2 Taylor-Green box, cells (1 + a)/(1 - a) times larger at 0 than at pi
          (the map's slope 1 + a cos x; it keeps the periodic node matching)

:func:`mapped_msh` writes the moved mesh once into a cache folder (named by the source and the
map) and returns its path.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from ufvm.registry import Registry

NODE_MAPS: Registry[Callable[..., Callable[[np.ndarray], np.ndarray]]] = Registry("mesh node map")


@NODE_MAPS.register("radial")
def radial(a: float, radius: float):
    def f(x):
        x = np.array(x, float)
        s = np.hypot(x[:, 0], x[:, 1]) / radius
        scale = np.where(s > 0, 1.0 + a * (s - 1.0), 1.0)
        x[:, :2] *= scale[:, None]
        return x
    return f


@NODE_MAPS.register("sine")
def sine(a: float):
    def f(x):
        x = np.array(x, float)
        x[:, :2] = x[:, :2] + a * np.sin(x[:, :2])
        return x
    return f


def make_map(spec: dict) -> Callable[[np.ndarray], np.ndarray]:
    """The map of a ``mesh.node_map`` table ``{type = NAME, PARAM = value, ...}``."""
    spec = dict(spec)
    return NODE_MAPS.get(spec.pop("type"))(**spec)


def mapped_msh(src: Path, spec: dict, cache_dir: Path) -> Path:
    """``src`` (.msh) with its nodes moved by the map of ``spec``, written once into
    ``cache_dir`` (named by the source's bytes and the map; built under a temporary name and
    renamed, so that concurrent runs never read a half-written file)."""
    import gmsh

    src = Path(src)
    h = hashlib.sha256(src.read_bytes())
    h.update(json.dumps(spec, sort_keys=True).encode())
    out = Path(cache_dir) / f"{src.stem}-{spec['type']}-{h.hexdigest()[:12]}.msh"
    if out.is_file():
        return out
    f = make_map(spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=".msh", dir=out.parent)
    os.close(fd)
    try:
        gmsh.initialize()
        try:
            gmsh.option.setNumber("General.Terminal", 0)
            gmsh.open(str(src))
            tags, xyz, _ = gmsh.model.mesh.getNodes()
            for t, x in zip(tags, f(xyz.reshape(-1, 3))):
                gmsh.model.mesh.setNode(int(t), list(x), [])
            gmsh.write(tmp)
        finally:
            gmsh.finalize()
        from ufvm.io.checkpoint import _UMASK

        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp's 0600: the user's umask instead
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out

