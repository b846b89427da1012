"""Vortex-tube diagnostics (eq. 28 centroid, Figs 11-12 mappings, core radius, circulation,
L_vx eq. 30, eps eq. 31, W eq. 29, E eq. 32) and the reaction-force analysis of section V
(eqs 40-47, R_rel, Fig 21).  See docs/equations_diagnostics.md.

Names are imported lazily from the submodules (so ``python -m ufvm.diagnostics.reaction``
runs cleanly)."""

from __future__ import annotations

import importlib

_NAMES = {
    "Reaction": "reaction",
    "gaussian_u_theta": "reaction",
    "paper_fit": "reaction",
    "paper_rrel": "reaction",
    "reaction_force": "reaction",
    "relative_reaction": "reaction",
    "vortex_force_band": "reaction",
    "vortex_force_band_numeric": "reaction",
    "vortex_force_cells": "reaction",
    "vortex_force_local": "reaction",
    "vortex_force_total": "reaction",
    "H_JET": "series",
    "X_WINDOW": "series",
    "VortexTracker": "series",
    "convective_speed": "series",
    "decay_rate": "series",
    "decay_rate_change": "series",
    "fit_line": "series",
    "mean_height": "series",
    "peak_vorticity_increase": "series",
    "PolarMap": "vortex",
    "VortexSnapshot": "vortex",
    "angular_momentum": "vortex",
    "angular_momentum_gaussian": "vortex",
    "azimuthal_distribution": "vortex",
    "azimuthal_velocity": "vortex",
    "circulation": "vortex",
    "circulation_line": "vortex",
    "core_radius": "vortex",
    "fit_gaussian_profile": "vortex",
    "gamma0_gaussian": "vortex",
    "gaussian_profile": "vortex",
    "gaussian_profile_error": "vortex",
    "measure_vortex": "vortex",
    "peak_vorticity": "vortex",
    "polar_coordinates": "vortex",
    "polar_map": "vortex",
    "radial_profile": "vortex",
    "vorticity_centroid": "vortex",
    "window_mask": "vortex",
}

__all__ = sorted(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        return getattr(importlib.import_module(f"ufvm.diagnostics.{_NAMES[name]}"), name)
    raise AttributeError(f"module 'ufvm.diagnostics' has no attribute {name!r}")


def __dir__():
    return __all__
