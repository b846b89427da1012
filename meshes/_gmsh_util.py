"""Compatibility shim: the shipped mesh module is ufvm/mesh/library/_gmsh_util.py
(`python -m ufvm.mesh.library._gmsh_util`, `import ufvm.mesh.library._gmsh_util`); this file keeps
`python meshes/_gmsh_util.py ...` and scripts that put meshes/ on sys.path working."""

import runpy as _runpy

from ufvm.mesh.library._gmsh_util import *  # noqa: F401,F403

if __name__ == "__main__":
    _runpy.run_module("ufvm.mesh.library._gmsh_util", run_name="__main__")
