"""The shipped gmsh meshes, as package modules (``ufvm.mesh.library.<name>``).

Each module (``rankine``, ``gaussian_box``, ``vortex_tube``, ...) is a gmsh-API script with
``build(resolution, path) -> pathlib.Path`` (a gmsh MSH 4.1 file), ``PATCHES`` (the boundary
physical groups; the volume is ``fluid``), ``PERIODIC`` (periodic pairs of physical groups),
``WALLS`` and a command line::

    python -m ufvm.mesh.library.rankine --res small --out rankine-small.msh
    ufvm mesh build rankine --res small --out rankine-small.msh     # the same
    ufvm mesh list

A case names one with ``mesh.generator = "<name>"`` and ``mesh.resolution``; the built .msh
is cached (``ufvm.case.loader.mesh_cache_dir``).  Helpers: ``_gmsh_util`` (quiet gmsh session,
box builders, periodic declarations, lattice snapping, CLI) and ``_inspect`` (meshio-level
checks).  See README.md in this folder.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

HERE = Path(__file__).resolve().parent


def names() -> list[str]:
    """The shipped meshes (modules of this package not starting with "_")."""
    return sorted(p.stem for p in HERE.glob("*.py") if not p.stem.startswith("_"))


def get(name: str) -> ModuleType:
    """The module of shipped mesh ``name`` (imported; gmsh is imported by it)."""
    return importlib.import_module(f"{__name__}.{name}")


def source_files(name: str) -> list[Path]:
    """The files whose content defines mesh ``name``: its module and the shared helpers."""
    return [HERE / f"{name}.py", *sorted(p for p in HERE.glob("_*.py") if not p.name.startswith("__"))]
