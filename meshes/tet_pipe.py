"""Compatibility shim: the shipped mesh module is ufvm/mesh/library/tet_pipe.py
(`python -m ufvm.mesh.library.tet_pipe`, `import ufvm.mesh.library.tet_pipe`); this file keeps
`python meshes/tet_pipe.py ...` and scripts that put meshes/ on sys.path working."""

import runpy as _runpy

from ufvm.mesh.library.tet_pipe import *  # noqa: F401,F403

if __name__ == "__main__":
    _runpy.run_module("ufvm.mesh.library.tet_pipe", run_name="__main__")
