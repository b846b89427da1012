"""Logging setup and the progress bar's quiet mode."""

import io
import logging

from ufvm import progress
from ufvm.io.log import FILE_ONLY, get_logger, setup_logging, teardown_logging


def test_solver_logs_reach_file(tmp_path, capsys):
    setup_logging(tmp_path / "ufvm.log", console_level="WARNING")
    try:
        get_logger("flow.poisson").info("poisson: %d iterations, residual %.2e", 12, 3e-9)
        logging.getLogger("ufvm.bubbles").debug("substeps 40")
        get_logger("ufvm.loop").warning("dt reduced")
        get_logger("cli").error("only in the file", extra=FILE_ONLY)
    finally:
        teardown_logging()
    text = (tmp_path / "ufvm.log").read_text()
    assert "ufvm.flow.poisson: poisson: 12 iterations, residual 3.00e-09" in text
    assert "substeps 40" in text and "dt reduced" in text and "only in the file" in text
    err = capsys.readouterr().err
    assert "dt reduced" in err and "poisson" not in err and "only in the file" not in err


def test_setup_twice_replaces_handlers(tmp_path):
    setup_logging(tmp_path / "a.log")
    setup_logging(tmp_path / "b.log")
    try:
        n = len(logging.getLogger("ufvm").handlers)
    finally:
        teardown_logging()
    assert n == 2
    assert logging.getLogger("ufvm").handlers == []


class _TTY(io.StringIO):
    def isatty(self):
        return True


def test_progress_quiet_in_ci_and_without_tty(monkeypatch):
    monkeypatch.delenv("UFVM_QUIET", raising=False)
    monkeypatch.setenv("CI", "true")
    assert not progress.interactive(_TTY())
    monkeypatch.setenv("CI", "")
    assert progress.interactive(_TTY())
    assert not progress.interactive(io.StringIO())
    monkeypatch.setenv("UFVM_QUIET", "1")
    assert not progress.interactive(_TTY())
    with progress.progress(1.0, enabled=False) as bar:
        bar.advance_to(0.5, dt=1e-3)
        assert bar.n == 0.5


def test_progress_bar_runs(monkeypatch):
    with progress.progress(1.0, desc="t", enabled=True) as bar:
        bar.advance_to(0.25, dt=1e-3, cfl=0.3)
        bar.advance_to(2.0)  # clamped to the total
        assert bar.n == 1.0
