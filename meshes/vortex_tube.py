"""Compatibility shim: the shipped mesh module is ufvm/mesh/library/vortex_tube.py
(`python -m ufvm.mesh.library.vortex_tube`, `import ufvm.mesh.library.vortex_tube`); this file keeps
`python meshes/vortex_tube.py ...` and scripts that put meshes/ on sys.path working."""

import runpy as _runpy

from ufvm.mesh.library.vortex_tube import *  # noqa: F401,F403

if __name__ == "__main__":
    _runpy.run_module("ufvm.mesh.library.vortex_tube", run_name="__main__")
