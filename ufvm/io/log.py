"""Logging setup.  Solvers log through ``logging.getLogger("ufvm.<module>")`` (iterations,
residuals at DEBUG/INFO); the CLI calls :func:`setup_logging` once per run to send everything
to ``DIR/ufvm.log`` and warnings (or, with ``-v``, info) to stderr.

    log = logging.getLogger(__name__)          # in any ufvm module
    log.info("poisson: %d iterations, residual %.3e", it, res)
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

ROOT = "ufvm"
FILE_FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"
CONSOLE_FORMAT = "ufvm: %(levelname)s: %(message)s"

_installed: list[logging.Handler] = []


FILE_ONLY = {"file_only": True}
"""``log.error(msg, extra=FILE_ONLY)`` goes to the log file but not to the console."""


def setup_logging(log_file: str | Path | None = None, *, level: str | int = "DEBUG",
                  console_level: str | int = "WARNING") -> logging.Logger:
    """Configure the ``ufvm`` logger: ``log_file`` (if given) at ``level``, stderr at
    ``console_level``.  Calling it again replaces the handlers it installed before."""
    teardown_logging()
    root = logging.getLogger(ROOT)
    lvl = logging._checkLevel(level) if isinstance(level, str) else level
    clvl = logging._checkLevel(console_level) if isinstance(console_level, str) \
        else console_level
    root.setLevel(min(lvl, clvl) if log_file else clvl)
    root.propagate = False
    console = logging.StreamHandler(sys.stderr)
    console.setLevel(clvl)
    console.setFormatter(logging.Formatter(CONSOLE_FORMAT))
    console.addFilter(lambda rec: not getattr(rec, "file_only", False))
    root.addHandler(console)
    _installed.append(console)
    if log_file is not None:
        path = Path(log_file)
        path.parent.mkdir(parents=True, exist_ok=True)
        fh = logging.FileHandler(path, mode="a", encoding="utf-8")
        fh.setLevel(lvl)
        fh.setFormatter(logging.Formatter(FILE_FORMAT))
        root.addHandler(fh)
        _installed.append(fh)
    return root


def teardown_logging() -> None:
    """Remove (and close) the handlers installed by :func:`setup_logging`."""
    root = logging.getLogger(ROOT)
    while _installed:
        h = _installed.pop()
        root.removeHandler(h)
        h.close()
    root.propagate = True


def get_logger(name: str) -> logging.Logger:
    """``logging.getLogger`` under the ``ufvm`` root (``get_logger("flow.poisson")``)."""
    return logging.getLogger(name if name.startswith(ROOT) else f"{ROOT}.{name}")
