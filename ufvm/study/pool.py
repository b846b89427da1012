"""The studies' one scheduler: a run graph (each run names the runs it depends on) executed
in this process or in a pool of worker processes, resumable (what is done is skipped).

A worker process runs one numba thread and one BLAS thread (set in the worker itself by
:func:`_worker_init` before it imports numpy; the caller's environment is not touched), and
dies with the study's process.  A failed run is one line (``--debug``: with its traceback);
the runs that depend on it are not started.
"""

from __future__ import annotations

import os
import time
import traceback
from typing import Any, Callable

#: set in each worker process (only there) before numpy / numba load
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
              "MKL_NUM_THREADS": "1", "UFVM_QUIET": "1"}


class Stopped(Exception):
    """A run stopped on purpose (testing: stop_after_steps); the study stops after it."""


def _worker_init(parent_pid: int) -> None:
    """In each worker process: one thread each for numba and BLAS, and die with the study's
    process.  Linux asks the kernel to send SIGKILL when the parent dies (prctl
    PR_SET_PDEATHSIG); everywhere a watchdog thread checks every 0.2 s that the parent is
    still the parent.  A worker left behind by a SIGKILL of ``ufvm study`` would otherwise go
    on writing into the runs (or block forever)."""
    import signal
    import threading

    os.environ.update(WORKER_ENV)
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.2)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="ufvm-parent-watch", daemon=True).start()


def call(fn: Callable, *args) -> dict:
    """``fn(*args)`` as a result record: {"ok", "res"} or {"ok": False, "error", "traceback"}."""
    try:
        return {"ok": True, "res": fn(*args)}
    except Stopped as e:
        return {"ok": False, "stopped": True, "error": str(e)}
    except RunBusy as e:  # another live process runs it: not a failure, left for a later call
        return {"ok": False, "busy": True, "error": str(e)}
    except Exception as e:  # recorded, the others go on
        if _interrupted(e):  # the study's SIGTERM / Ctrl-C met inside a compiled kernel: stop the study
            raise KeyboardInterrupt(str(e)) from e
        return {"ok": False, "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}


def _interrupted(e: BaseException) -> bool:
    """Whether ``e`` carries a KeyboardInterrupt (the study's SIGTERM handler raises one; raised
    inside a numba kernel it comes back as "SystemError: ... returned a result with an exception
    set" with the KeyboardInterrupt as its cause)."""
    seen = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _report_failure(name: str, o: dict, debug: bool) -> None:
    print(f"{name}: failed: {o['error']}" + (f"\n{o.get('traceback', '')}" if debug and o.get("traceback") else ""),
          flush=True)


def run_graph(runs: list[dict], done: set, fn: Callable, *, workers: int = 1, max_runs: int | None = None,
              order: Callable[[dict], Any] | None = None, debug: bool = False,
              on_done: Callable[[dict, dict], None] | None = None) -> tuple[set, dict, bool]:
    """Run every run of ``runs`` (dicts with "name" and "deps") not in ``done``, a run once
    all its deps are done, ``fn(run)`` in this process (``workers`` 1) or in worker
    processes; ``order(run)`` sorts the ready runs (default: plan order).  At most
    ``max_runs`` are started (None: all).  Returns (done, failed {name: error}, stopped); a run
    another live process holds (``RunBusy``) is skipped, neither done nor failed, its dependents
    left pending, and ``stopped`` is then true (runs are left for a later call)."""
    done = set(done)
    failed: dict[str, str] = {}
    busy: set[str] = set()  # runs another live process holds (claim): neither done nor failed
    pending = [r for r in runs if r["name"] not in done]
    n_started = 0
    stopped = False
    key = order or (lambda r: 0)

    def ready():
        return sorted((r for r in pending if all(d in done for d in r["deps"])), key=key)

    def drop_orphans():
        for r in [r for r in pending if any(d in failed for d in r["deps"])]:
            failed[r["name"]] = "dependency failed"
            pending.remove(r)

    def finished(r, o):
        nonlocal stopped
        if o["ok"]:
            done.add(r["name"])
            if on_done is not None:
                on_done(r, o["res"])
        elif o.get("busy"):  # its dependents stay pending: the study is left incomplete
            print(f"{r['name']}: skipped: {o['error']} (this call goes on with the other runs)", flush=True)
            busy.add(r["name"])
        else:
            failed[r["name"]] = o["error"]
            _report_failure(r["name"], o, debug)
            stopped = stopped or bool(o.get("stopped"))

    if workers <= 1:
        while pending and not stopped:
            drop_orphans()
            rd = ready()
            if not rd:
                break
            if max_runs is not None and n_started >= max_runs:
                stopped = True
                break
            r = rd[0]
            pending.remove(r)
            n_started += 1
            finished(r, call(fn, r))
        return done, failed, stopped or bool(pending) or bool(busy)
    import concurrent.futures as cf
    import multiprocessing as mp

    ex = cf.ProcessPoolExecutor(int(workers), mp_context=mp.get_context("spawn"), initializer=_worker_init,
                                initargs=(os.getpid(),))
    try:
        futs: dict[Any, dict] = {}
        while pending or futs:
            drop_orphans()
            rd = ready()
            while rd and len(futs) < workers and not stopped and (max_runs is None or n_started < max_runs):
                r = rd.pop(0)
                pending.remove(r)
                futs[ex.submit(call, fn, r)] = r
                n_started += 1
            if not futs:
                stopped = stopped or bool(pending)
                break
            fin, _ = cf.wait(list(futs), return_when=cf.FIRST_COMPLETED)
            for f in fin:
                finished(futs.pop(f), f.result())
    except BaseException:
        # stop the workers too (an orphaned worker would go on writing into the runs)
        for p in list(getattr(ex, "_processes", {}).values()):
            p.terminate()
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        ex.shutdown(wait=True)
    return done, failed, stopped or bool(busy)


class RunBusy(RuntimeError):
    """The run is held by another live process (its running.pid): two ``ufvm study`` calls
    sharing a runs folder each run what the other does not hold."""


def claim(run_dir, name: str):
    """Mark ``run_dir`` as being run by this process (running.pid); a RunBusy error if another
    live process holds it.  Returns the lock file (remove it when the run ends)."""
    from pathlib import Path

    lock = Path(run_dir) / "running.pid"
    if lock.is_file():  # another live process on this run (e.g. an orphaned worker): refuse
        try:
            pid = int(lock.read_text().split()[0])
            if pid != os.getpid():
                os.kill(pid, 0)
                raise RunBusy(f"{name} is being run by process {pid} ({lock})")
        except (ValueError, ProcessLookupError, IndexError):
            pass
        except PermissionError:
            raise RunBusy(f"{name} is being run by another process ({lock})") from None
    lock.write_text(f"{os.getpid()}\n")
    return lock
