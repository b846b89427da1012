"""Finite-volume operators: explicit (fvc), implicit matrices (fvm), numba kernels."""

from ufvm.fv.fvc import Geometry
from ufvm.linalg import malloc as _malloc

_malloc.configure()  # freed mesh-sized arrays go back to the system (issue 18, memory)

__all__ = ["Geometry"]
