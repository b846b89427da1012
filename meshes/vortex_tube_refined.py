"""Compatibility shim: the shipped mesh module is ufvm/mesh/library/vortex_tube_refined.py
(`python -m ufvm.mesh.library.vortex_tube_refined`, `import ufvm.mesh.library.vortex_tube_refined`); this file keeps
`python meshes/vortex_tube_refined.py ...` and scripts that put meshes/ on sys.path working."""

import runpy as _runpy

from ufvm.mesh.library.vortex_tube_refined import *  # noqa: F401,F403

if __name__ == "__main__":
    _runpy.run_module("ufvm.mesh.library.vortex_tube_refined", run_name="__main__")
