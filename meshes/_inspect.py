"""Compatibility shim: the shipped mesh module is ufvm/mesh/library/_inspect.py
(`python -m ufvm.mesh.library._inspect`, `import ufvm.mesh.library._inspect`); this file keeps
`python meshes/_inspect.py ...` and scripts that put meshes/ on sys.path working."""

import runpy as _runpy

from ufvm.mesh.library._inspect import *  # noqa: F401,F403

if __name__ == "__main__":
    _runpy.run_module("ufvm.mesh.library._inspect", run_name="__main__")
