"""Compatibility shim: the shipped mesh module is ufvm/mesh/library/rankine.py
(`python -m ufvm.mesh.library.rankine`, `import ufvm.mesh.library.rankine`); this file keeps
`python meshes/rankine.py ...` and scripts that put meshes/ on sys.path working."""

import runpy as _runpy

from ufvm.mesh.library.rankine import *  # noqa: F401,F403

if __name__ == "__main__":
    _runpy.run_module("ufvm.mesh.library.rankine", run_name="__main__")
