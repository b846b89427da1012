"""The study's run graph (ufvm/study/pool.py): an interrupt stops the study, a failure does not."""
import pytest

from ufvm.study.pool import run_graph


def _runs(n):
    return [{"name": f"r{i}", "deps": []} for i in range(n)]


def test_an_interrupt_inside_a_kernel_stops_the_study():
    """SIGTERM raises KeyboardInterrupt in the main thread; met inside a numba kernel it comes
    back as a SystemError caused by it.  The study stops there: the next runs do not start (they
    did, and the killed run was recorded as failed)."""
    started = []

    def fn(r):
        started.append(r["name"])
        try:
            raise KeyboardInterrupt("signal 15")
        except KeyboardInterrupt as k:
            raise SystemError("CPUDispatcher(<function _bicgstab3>) returned a result with an exception set") from k

    with pytest.raises(KeyboardInterrupt):
        run_graph(_runs(3), set(), fn, workers=1)
    assert started == ["r0"]


def test_a_failed_run_lets_the_others_go_on(capsys):
    def fn(r):
        if r["name"] == "r1":
            raise SystemError("a genuine failure")
        return {"name": r["name"]}

    done, failed, stopped = run_graph(_runs(3), set(), fn, workers=1)
    assert done == {"r0", "r2"} and set(failed) == {"r1"} and not stopped
    assert "r1: failed: SystemError: a genuine failure" in capsys.readouterr().out
