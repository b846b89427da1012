"""Finite-volume operators: explicit (fvc), implicit matrices (fvm), numba kernels."""

from ufvm.fv.fvc import Geometry

__all__ = ["Geometry"]
