"""Progress bar for runs: a tqdm bar with ETA over simulated time on an interactive
terminal; silent when stderr is not a TTY, when CI=true, or when asked to be quiet.

    with progress(total=case["time"]["end"], desc="gaussian", unit="s") as bar:
        ...
        bar.advance_to(t, dt=dt, cfl=cfl)    # sets the position and the postfix
"""

from __future__ import annotations

import os
import sys
from typing import Any


def interactive(stream=None) -> bool:
    """True on an interactive terminal outside CI (and without UFVM_QUIET=1)."""
    if os.environ.get("UFVM_QUIET", "").strip() not in ("", "0"):
        return False
    if os.environ.get("CI", "").strip().lower() in ("1", "true", "yes"):
        return False
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class _Quiet:
    n = 0.0

    def advance_to(self, value: float, **postfix: Any) -> None:
        self.n = value

    def update(self, n: float = 1) -> None:
        self.n += n

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Bar(_Quiet):
    def __init__(self, total: float, desc: str, unit: str):
        from tqdm import tqdm

        self._bar = tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True,
                         bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} {unit} "
                                    "[{elapsed}<{remaining}{postfix}]")

    def advance_to(self, value: float, **postfix: Any) -> None:
        value = min(float(value), float(self._bar.total))
        if postfix:  # before the update, which draws the bar: the step just taken, not the one before
            self._bar.set_postfix({k: (f"{v:.3g}" if isinstance(v, float) else v)
                                   for k, v in postfix.items()}, refresh=False)
        self._bar.update(value - self._bar.n)

    def update(self, n: float = 1) -> None:
        self._bar.update(n)

    @property
    def n(self) -> float:  # type: ignore[override]
        return self._bar.n

    def close(self) -> None:
        self._bar.close()


def progress(total: float, desc: str = "", unit: str = "s", enabled: bool | None = None):
    """A progress bar (or a silent stand-in); ``enabled=None`` decides by
    :func:`interactive`."""
    if enabled is None:
        enabled = interactive()
    return _Bar(total, desc, unit) if enabled else _Quiet()


progress_bar = progress
"""Alias of :func:`progress` (``progress_bar(total=..., desc=...)``)."""
