"""The OpenFOAM icoFoam reference harness (docs/openfoam.md): ``icofoam`` (case set-up, runs,
log parsing), ``tg_mesh`` (the Taylor-Green gmsh meshes both codes read), ``convergence``
(icoFoam's own refinement study)."""
