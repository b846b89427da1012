"""Compatibility shim: the shipped mesh module is ufvm/mesh/library/gaussian_box_prism.py
(`python -m ufvm.mesh.library.gaussian_box_prism`, `import ufvm.mesh.library.gaussian_box_prism`); this file keeps
`python meshes/gaussian_box_prism.py ...` and scripts that put meshes/ on sys.path working."""

import runpy as _runpy

from ufvm.mesh.library.gaussian_box_prism import *  # noqa: F401,F403

if __name__ == "__main__":
    _runpy.run_module("ufvm.mesh.library.gaussian_box_prism", run_name="__main__")
