"""ufvm's benchmark scripts (benchmarks/README.md), a package so that they import each other
and the OpenFOAM harness (benchmarks/openfoam/) by their qualified names
(``from benchmarks.openfoam import icofoam``).  Run one from the checkout's root as
``python -m benchmarks.run_all`` or as a file, ``python benchmarks/run_all.py``: a script that
imports the package puts the checkout's root on ``sys.path`` only when run as a file."""
