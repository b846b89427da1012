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



def _claiming_fn(r):
    """A run that claims its folder first, as sweep's run does (module level: picklable for the
    worker processes)."""
    from ufvm.study.pool import claim

    if "dir" in r:
        claim(r["dir"], r["name"])
    return {"name": r["name"]}


@pytest.mark.parametrize("workers", [1, 2])
def test_a_run_held_by_another_process_is_skipped_not_failed(tmp_path, capsys, workers):
    """Two `ufvm study` calls sharing a runs folder: the run the other holds (its live
    running.pid) is skipped, its dependent waits, the independent run goes on, and the call
    ends incomplete (resume later), not failed (it was reported as a failed run)."""
    import os

    held = tmp_path / "a"
    held.mkdir()
    (held / "running.pid").write_text(f"{os.getppid()}\n")  # a live process other than this one
    runs = [{"name": "a", "deps": [], "dir": str(held)}, {"name": "b", "deps": ["a"]}, {"name": "c", "deps": []}]
    done, failed, stopped = run_graph(runs, set(), _claiming_fn, workers=workers)
    out = capsys.readouterr().out
    assert done == {"c"} and failed == {} and stopped
    assert "a: skipped: a is being run by process" in out and "failed" not in out
    assert (held / "running.pid").read_text().split()[0] == str(os.getppid())  # the other's lock kept
