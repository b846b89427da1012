"""Case files: TOML schema and validation (schema.py), reading, --set overrides and the
case's mesh (loader.py).

    from ufvm.case import load_case
    case = load_case("cases/gaussian_vortex/case.toml", overrides=["time.end=0.1"])
"""

from __future__ import annotations

import importlib

_LOADER = ("load_case", "load_case_text", "validate_dict", "parse_override",
           "apply_overrides", "case_hash", "model_kwargs", "load_case_mesh", "check_case_mesh", "read_mesh",
           "build_shipped_mesh", "shipped_meshes", "meshes_dir")
_SCHEMA = ("Key", "Section", "REQUIRED", "register_section", "register_key",
           "register_variant", "register_check", "registry_names", "validate", "to_markdown")

__all__ = list(_LOADER + _SCHEMA)


def __getattr__(name: str):
    # lazy, so that `python -m ufvm.case.schema` does not import schema twice
    if name in _LOADER:
        return getattr(importlib.import_module("ufvm.case.loader"), name)
    if name in _SCHEMA:
        return getattr(importlib.import_module("ufvm.case.schema"), name)
    raise AttributeError(f"module 'ufvm.case' has no attribute {name!r}")
