"""ufvm: unstructured finite-volume solver for bubbly vortical flows.

Implements the Euler-Lagrange / discrete element model of Finn, Shams & Apte (2010),
"Modeling and simulation of multiple bubble entrainment and interactions with two
dimensional vortical flows".  See docs/equations.md for where each equation lives.
"""

__version__ = "0.1.0"

# No process-wide side effects at import: the BLAS thread limit (ufvm's vectors are short and
# its parallel work is numba's; a multi-threaded OpenBLAS dot on a loaded 2-core machine was
# measured at 2 ms instead of 10 us, docs/decisions.md "BLAS threads") is set by the ``ufvm``
# program for itself (ufvm.cli.main) and, for library use, only while a Driver loop runs
# (ufvm.driver.run_threads).
