"""The ``ufvm`` command: verbs ``mesh``, ``run``, ``check``, ``study``, ``bench``.

    ufvm mesh list
    ufvm mesh build gaussian_box --res 64x4 --out gaussian_box.msh
    ufvm mesh import box.msh --periodic zmin:zmax --out box.npz
    ufvm check cases/gaussian_vortex/case.toml
    ufvm run cases/gaussian_vortex/case.toml --set time.end=0.1 --out runs/gaussian
    ufvm run cases/gaussian_vortex/case.toml --restart runs/gaussian
    ufvm study cases/rankine/study.toml --quick
    ufvm bench

Every documented failure prints one line ``ufvm: <kind>: <reason>`` and exits non-zero with
the code of its :mod:`ufvm.errors` class (3 case, 4 mesh, 5 divergence, 6 checkpoint,
7 not implemented yet, 8 run folder, 9 output not writable, 143 SIGTERM); ``run`` still
writes ``DIR/summary.json``.  ``run`` treats DIR as a database (:mod:`ufvm.io.rundir`): it
holds DIR's lock while it writes, refuses a DIR that holds another run unless ``--restart``
continues it or ``--overwrite`` replaces it, and writes nothing before the case validates
(docs/reliability.md).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import importlib
import json
import logging
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from ufvm import __version__
from ufvm.errors import (CaseError, FeatureUnavailable, MeshError, OutputError,
                         RunFolderError, UfvmError)

log = logging.getLogger("ufvm.cli")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _optional_module(name: str, what: str):
    """Import ``name``; FeatureUnavailable if that module (not one it imports) is missing."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name and (name == e.name or name.startswith(e.name + ".")):
            raise FeatureUnavailable(f"{what} ({name} does not exist yet)") from None
        raise


# --------------------------------------------------------------------------------------
# mesh


def _cmd_mesh_list(args) -> int:
    from ufvm.case.loader import meshes_dir, shipped_meshes

    names = shipped_meshes()
    if not names:
        print(f"no shipped meshes in {meshes_dir()}")
        return 0
    for n in names:
        first = ""
        try:
            text = (meshes_dir() / f"{n}.py").read_text(encoding="utf-8")
            import ast

            doc = ast.get_docstring(ast.parse(text)) or ""
            first = doc.strip().splitlines()[0] if doc.strip() else ""
        except (OSError, SyntaxError, ValueError):
            pass
        print(f"{n:24s} {first}")
    return 0


def _cmd_mesh_build(args) -> int:
    from ufvm.case.loader import build_shipped_mesh

    res = args.res
    out = Path(args.out) if args.out else Path(f"{args.name}" + (f"_{res}" if res else "")
                                                 + ".msh")
    try:
        path = build_shipped_mesh(args.name, res, out)
    except OSError as e:  # a read-only or full --out
        raise OutputError.from_oserror(e, f"cannot write {out}") from None
    print(f"wrote {path}")
    return 0


def _mesh_summary(mesh) -> str:
    n_cells = getattr(mesh, "n_cells", None)
    if n_cells is None:
        n_cells = len(getattr(mesh, "cell_volume", []))
    patches = ", ".join(getattr(mesh, "patch_names", ())) or "none"
    per = ", ".join(getattr(mesh, "periodic", {}) or {}) or "none"
    return (f"{getattr(mesh, 'name', 'mesh')}: {n_cells} cells; patches: {patches}; "
            f"periodic: {per}")


def _cmd_mesh_import(args) -> int:
    from ufvm.case.loader import read_mesh

    src = Path(args.file)
    if not src.is_file():
        raise MeshError(f"mesh file not found: {src}")
    out = Path(args.out) if args.out else src.with_suffix(".npz")
    mesh_mod = _optional_module("ufvm.mesh", "ufvm mesh import needs ufvm.mesh")
    if src.suffix != ".npz" and hasattr(mesh_mod, "import_msh"):  # no side cache: --out is it
        pairs = []
        for p in args.periodic:
            a, sep, b = p.partition(":")
            if not sep or not a or not b:
                raise MeshError(f"periodic pair {p!r} must be written a:b")
            pairs.append((a, b))
        from ufvm.case.loader import call_mesh_reader

        mesh = call_mesh_reader(mesh_mod.import_msh, src, periodic=pairs)
    else:
        mesh = read_mesh(src, args.periodic or ())
    native = _optional_module("ufvm.mesh.native", "the native mesh cache is not available")
    try:
        native.save(mesh, out)
    except OSError as e:
        raise MeshError(f"cannot write {out}: {e.strerror or e}") from None
    print(f"wrote {out} ({_mesh_summary(mesh)})")
    return 0


# --------------------------------------------------------------------------------------
# check / run


def _load(args):
    from ufvm.case.loader import load_case

    return load_case(args.case, overrides=args.set or ())


def _cmd_check(args) -> int:
    from ufvm.case.loader import check_case_mesh, load_case_mesh

    case = _load(args)
    lines = [f"{args.case}: case {case['case']['name']!r} is valid"]
    if case["flow"]["mode"] == "analytic":
        lines.append(f"flow: analytic {case['flow']['analytic']['name']!r} (no mesh needed)")
    elif not args.no_mesh:
        mesh = load_case_mesh(case)
        check_case_mesh(case, mesh)
        lines.append(f"mesh {_mesh_summary(mesh)}")
        lines.append(f"boundaries: {len(case['boundary'])} conditions match the mesh patches")
    if case["bubbles"]["enabled"]:
        n = sum(inj["count"] for inj in case["bubbles"]["inject"])
        lines.append(f"bubbles: {n} in {len(case['bubbles']['inject'])} injection(s), "
                     f"{case['bubbles']['coupling']} coupling")
    print("\n".join(lines))
    return 0


def _write_json(path: Path, data: dict) -> None:
    from ufvm.io.checkpoint import atomic_write_bytes

    atomic_write_bytes(path, (json.dumps(data, indent=2, sort_keys=True, default=str)
                              + "\n").encode())


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
        return True
    except ValueError:
        return False


def _invalid_case_summary(args, e: UfvmError) -> None:
    """An invalid case still leaves a summary where the caller said it would be, but only in
    a folder that holds no run and that nobody is writing into (nothing of a run is ever
    replaced by a run that did not start)."""
    from ufvm.io.rundir import RunFolder

    if not args.out:
        return
    folder = RunFolder(args.out)
    try:
        if Path(args.out).exists() and folder.holds_run():
            return
        folder.acquire()
    except UfvmError:
        return
    try:
        _write_json(Path(args.out) / "summary.json", {
            "ufvm_version": __version__, "command": ["ufvm", *args.argv],
            "case_file": str(Path(args.case).resolve()), "status": "failed",
            "stage": "validation",
            "exit_code": e.exit_code, "started_utc": _now(), "finished_utc": _now(),
            "error": {"type": type(e).__name__, "message": e.one_line()}})
    except OSError:
        pass
    finally:
        folder.release()


#: after SIGTERM, how long the current step may take to end (and the final checkpoint to be
#: written) before the run stops without it: a run stops within a second of SIGTERM
SIGTERM_GRACE_S = 0.6


@contextlib.contextmanager
def _sigterm_deadline(out: Path, summary: dict):
    """Chain a SIGTERM handler onto graceful_termination's: the first SIGTERM also arms a
    timer; if the step in progress has not ended when it fires (a step that costs more than
    a second, however it came to), the process writes summary.json (status "interrupted",
    the newest checkpoint on disk) and exits 143 at once."""
    import signal
    import threading

    armed: list[threading.Timer] = []

    def hard_exit():
        try:
            from ufvm.io import checkpoint

            last = checkpoint.latest(out / "checkpoints")
            msg = (f"SIGTERM: the step in progress did not end within {SIGTERM_GRACE_S:g} s; "
                   "stopped without a final checkpoint"
                   + (f" (newest checkpoint {last})" if last else " (no checkpoint yet)"))
            final = {**summary, "status": "interrupted", "exit_code": 143, "finished_utc": _now(),
                     "last_good_checkpoint": str(last) if last else None,
                     "error": {"type": "Interrupted", "message": msg}}
            try:
                _write_json(out / "summary.json", final)
                from ufvm.io.log import FILE_ONLY

                log.info("%s", _closing_line(final), extra=FILE_ONLY)
            except Exception:  # pragma: no cover - a full disk: the message still goes out
                pass
            sys.stderr.write(f"ufvm: interrupted: {msg}\n")
            sys.stderr.flush()
        finally:
            os._exit(143)

    lock = threading.Lock()

    def arm():
        with lock:
            if not armed:
                t = threading.Timer(SIGTERM_GRACE_S, hard_exit)
                t.daemon = True
                armed.append(t)
                t.start()

    def handler(signum, frame):
        if callable(prev):
            prev(signum, frame)
        arm()

    # Python runs `handler` on the main thread only between bytecodes, so a long compiled
    # kernel delays it; the C-level handler writes the signal number to the wakeup socket at
    # once, and this watcher thread arms the deadline from there without the main thread.
    import socket

    rsock, wsock = socket.socketpair()
    wsock.setblocking(False)
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            try:
                data = rsock.recv(64)
            except OSError:
                return
            if not data:
                return
            if signal.SIGTERM in data:
                arm()

    try:
        prev = signal.getsignal(signal.SIGTERM)
        signal.signal(signal.SIGTERM, handler)
        prev_fd = signal.set_wakeup_fd(wsock.fileno(), warn_on_full_buffer=False)
    except ValueError:  # not the main thread: no signals here
        rsock.close()
        wsock.close()
        yield
        return
    watcher = threading.Thread(target=watch, name="ufvm-sigterm-watch", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        stop.set()
        signal.set_wakeup_fd(prev_fd)
        for t in armed:
            t.cancel()
        signal.signal(signal.SIGTERM, prev)
        wsock.close()  # the watcher's recv returns b"" and it ends
        rsock.close()


def _cmd_run(args) -> int:
    from ufvm.parallel import launched_ranks

    n_ranks = launched_ranks()
    if n_ranks > 1:
        return _cmd_run_mpi(args, n_ranks)
    return _cmd_run_one(args)


def _cmd_run_mpi(args, n_ranks: int) -> int:
    """``mpirun -n N ufvm run CASE``: rank 0 does what the serial command does (the run folder,
    ufvm.log, summary.json, the exit code) with the loop over the ranks
    (``ufvm.parallel.run.run_case``); the other ranks load the same case and run their share
    once rank 0 has admitted the folder (docs/parallel.md)."""
    try:
        from mpi4py import MPI
    except ImportError:
        raise FeatureUnavailable(f"ufvm run was launched on {n_ranks} MPI ranks, but mpi4py is not installed: "
                                 "pip install -e '.[mpi]' (docs/parallel.md)") from None
    comm = MPI.COMM_WORLD
    if comm.size != n_ranks:
        raise FeatureUnavailable(f"the launcher started {n_ranks} ranks, but mpi4py's MPI sees {comm.size}: this "
                                 "mpirun is not the MPI that mpi4py uses (use the mpiexec installed with it, "
                                 "docs/parallel.md)")
    from ufvm.parallel import run as prun

    if comm.rank == 0:
        sent = []

        def runner(case, out, restart, stop=None):
            comm.bcast(("go", str(out), None if restart is None else str(restart)), root=0)
            sent.append(True)
            return prun.run_case(case, out, restart, stop=stop, comm=comm)
        try:
            return _cmd_run_one(args, runner=runner)
        finally:
            if not sent:  # rank 0 stopped before the run (it says why): the others end too
                comm.bcast(("stop", None, None), root=0)
    what, out, restart = comm.bcast(None, root=0)
    if what != "go":
        return 0
    lg = logging.getLogger("ufvm")  # ufvm.log and the console are rank 0's
    lg.addHandler(logging.NullHandler())
    lg.propagate = False
    case = _load(args)
    from ufvm.monitors import graceful_termination

    with graceful_termination() as flag:
        try:
            prun.run_case(case, Path(out), None if restart is None else Path(restart), stop=flag, comm=comm)
        except UfvmError as e:  # every rank met it; rank 0 reports it
            return e.exit_code
    return 0


def _cmd_run_one(args, runner=None) -> int:
    from ufvm.case.loader import case_hash
    from ufvm.io import checkpoint
    from ufvm.io.rundir import RunFolder, discard_after

    try:
        case = _load(args)
    except UfvmError as e:
        _invalid_case_summary(args, e)
        raise
    h = case_hash(case)
    if args.out:
        out = Path(args.out)
    elif args.restart:  # continue the run where it is: the folder that holds the checkpoint
        r = checkpoint.resolve(args.restart)
        out = r.parent.parent if r.parent.name == "checkpoints" else r.parent
    else:
        out = Path("runs") / case["case"]["name"]
    # the restart checkpoint is read (and matched to this case) before anything is written
    restart, restart_meta = None, None
    if args.restart:
        restart = checkpoint.resolve(args.restart)
        from ufvm.case.loader import hashed_view

        _, restart_meta = checkpoint.read(restart, case_hash=h, case_view=hashed_view(case))  # corrupt/other case: 6
        t_end = case["time"]["end"]
        if restart_meta["time"] > t_end * (1 + 1e-12):
            raise CaseError(f"time.end = {t_end:.6g} s is before the checkpoint's time "
                            f"{restart_meta['time']:.6g} s (step {restart_meta['step']}); "
                            "give a later --set time.end", file=str(args.case), key="time.end")
        if args.overwrite and _inside(restart, out):
            raise RunFolderError(f"--overwrite would delete the checkpoint {restart} this run "
                                 "restarts from; drop --overwrite to continue that run")
    folder = RunFolder(out)
    folder.acquire()  # a second writer: RunFolderError (8); not writable: OutputError (9)
    try:
        how = folder.admit(h, case["case"]["name"], resume=restart is not None,
                           overwrite=args.overwrite)
        folder.clean_tmp()
        if how == "resume" and restart is not None and _inside(restart, out):
            discard_after(out, restart_meta["step"])
        return _run_locked(args, case, out, h, restart, how, folder, runner)
    except OSError as e:
        raise OutputError.from_oserror(e) from None
    finally:
        folder.release()


def _run_locked(args, case, out: Path, h: str, restart, how: str, folder, runner=None) -> int:
    # -q: no progress bar for this run (UFVM_QUIET while it runs; the caller's value after)
    quiet_before = os.environ.get("UFVM_QUIET")
    if args.quiet:
        os.environ["UFVM_QUIET"] = "1"
    try:
        return _run_logged(args, case, out, h, restart, how, folder, runner)
    finally:
        if args.quiet:
            if quiet_before is None:
                os.environ.pop("UFVM_QUIET", None)
            else:
                os.environ["UFVM_QUIET"] = quiet_before


def _run_logged(args, case, out: Path, h: str, restart, how: str, folder, runner=None) -> int:
    from ufvm.io.log import FILE_ONLY, setup_logging, teardown_logging

    # ufvm.log: INFO (the run's lines, a progress line every 100 steps, the loop's summary
    # and, last, the run's closing line: status, exit code, steps, time, wall); the solver's
    # per-step DEBUG lines only with --debug or UFVM_LOG_LEVEL=DEBUG
    file_level = "DEBUG" if getattr(args, "debug", False) else \
        (os.environ.get("UFVM_LOG_LEVEL", "").strip().upper() or "INFO")
    if file_level not in ("DEBUG", "INFO", "WARNING", "ERROR"):
        raise CaseError(f"UFVM_LOG_LEVEL={file_level!r}: give DEBUG, INFO, WARNING or ERROR", file="environment")
    setup_logging(out / "ufvm.log", level=file_level, console_level="INFO" if args.verbose else "WARNING")
    if not args.quiet:
        from ufvm.warmup import cache_is_cold

        if cache_is_cold():
            print("ufvm: first run on this install: compiling the numba kernels (once, about a "
                  "minute on 2 cores; cached for later runs; `ufvm warmup` does it ahead with "
                  "progress)", file=sys.stderr, flush=True)
    # a full disk must not turn every log record into a traceback on stderr
    raise_exc, logging.raiseExceptions = logging.raiseExceptions, False
    if folder.stale:
        log.info("%s: the previous run (pid %s, started %s) was killed; its stale lock was "
                 "taken over", out, folder.stale.get("pid"), folder.stale.get("started_utc"))
    summary: dict[str, Any] = {
        "ufvm_version": __version__,
        "python": platform.python_version(),
        "host": platform.node(),
        "command": ["ufvm", *args.argv],
        "case_name": case["case"]["name"],
        "case_file": str(Path(args.case).resolve()),
        "case_hash": h,
        "overrides": list(args.set or []),
        "out_dir": str(out.resolve()),
        "restart": None,
        "started_utc": _now(),
        "status": "failed",
        "exit_code": 1,
        "error": None,
    }
    t0 = time.perf_counter()
    result: dict[str, Any] = {}
    failing_output = False
    succeeded = False
    try:
        if how != "resume" or not (out / "run.json").is_file():
            folder.write_identity(h, case["case"]["name"], ufvm_version=__version__)
        _write_json(out / "case.json", case)
        log.info("ufvm %s: case %s (%s), hash %s, output %s (%s)", __version__,
                 case["case"]["name"], args.case, h, out, how)
        if restart is not None:
            summary["restart"] = str(restart)
            log.info("restart from %s", restart)
        loop = _optional_module("ufvm.loop", "ufvm run needs the time loop")
        if not hasattr(loop, "run_case"):
            raise FeatureUnavailable("ufvm run needs ufvm.loop.run_case (not there yet)")
        from ufvm.monitors import graceful_termination

        # the loop checks the flag after each step; a step that does not end within
        # SIGTERM_GRACE_S is not waited for
        with graceful_termination() as stop_flag, _sigterm_deadline(out, summary):
            try:
                import inspect

                run_case = runner or loop.run_case
                takes_stop = "stop" in inspect.signature(run_case).parameters
                result = (run_case(case, out, restart, stop=stop_flag) if takes_stop
                          else run_case(case, out, restart)) or {}
            except OSError as e:  # read-only, disk full: one line, exit 9
                failing_output = True
                raise OutputError.from_oserror(e) from None
            except (ZeroDivisionError, FloatingPointError, OverflowError) as e:
                # arithmetic that broke down inside a step (a flow far beyond what the time
                # step resolves, e.g. a Courant number of 1e7): a divergence, exit 5; the
                # traceback goes to ufvm.log
                from ufvm.errors import DivergenceError

                log.info("arithmetic failure inside the run", exc_info=True, extra=FILE_ONLY)
                raise DivergenceError(
                    f"the solution broke down inside a step ({type(e).__name__}: {e}); reduce "
                    "time.dt or set time.adaptive = true", quantity=type(e).__name__) from None
        # the loop's keys (docs/summary-keys.md); the CLI's own keys take precedence
        summary.update({k: v for k, v in dict(result).items() if k not in summary})
        summary["status"] = "ok"
        summary["exit_code"] = 0
        done = [f"{summary['steps']} steps" if "steps" in summary else "",
                f"t = {summary['time']:.6g} s" if isinstance(summary.get("time"), (int, float))
                else ""]
        print(f"ufvm: done{': ' + ', '.join(d for d in done if d) if any(done) else ''}; "
              f"results in {out} (summary.json, ufvm.log)")
        succeeded = True
        return 0
    except UfvmError as e:
        from ufvm.errors import DivergenceError, Interrupted

        partial = getattr(e, "summary", None)
        if isinstance(partial, dict):
            summary.update({k: v for k, v in partial.items() if k not in summary})
            if isinstance(e, DivergenceError) and partial.get("last_good_checkpoint") and e.args:
                e.args = (f"{e.args[0]}; last good state {partial['last_good_checkpoint']}",
                          *e.args[1:])
        summary["status"] = ("diverged" if isinstance(e, DivergenceError) else
                             "interrupted" if isinstance(e, Interrupted) else "failed")
        summary["exit_code"] = e.exit_code
        summary["error"] = (e.as_dict() if isinstance(e, DivergenceError) else
                            {"type": type(e).__name__, "message": e.one_line()})
        if isinstance(e, OutputError):
            from ufvm.io import checkpoint

            last = checkpoint.latest(out / "checkpoints")
            summary["last_good_checkpoint"] = str(last) if last else None
            failing_output = True
        try:
            log.error("%s: %s", e.kind, e.one_line(), extra=FILE_ONLY)
        except Exception:  # pragma: no cover - the log's disk is full too
            pass
        raise
    except KeyboardInterrupt:
        summary["status"] = "interrupted"
        summary["exit_code"] = 130
        summary["error"] = {"type": "KeyboardInterrupt", "message": "interrupted (Ctrl-C)"}
        raise
    except Exception as e:
        if isinstance(e, OSError):  # writing case.json, run.json, ...: one line, exit 9
            err = OutputError.from_oserror(e)
            summary.update(status="failed", exit_code=err.exit_code,
                           error={"type": "OutputError", "message": err.one_line()})
            failing_output = True
            raise err from None
        # a bug: record it, keep the traceback
        summary["error"] = {"type": type(e).__name__, "message": str(e)}
        log.exception("internal error", extra=FILE_ONLY)
        raise
    finally:
        summary["finished_utc"] = _now()
        summary["wall_s"] = round(time.perf_counter() - t0, 3)
        try:
            _write_json(out / "summary.json", summary)
        except OSError as e:
            if succeeded and not failing_output:
                raise OutputError.from_oserror(e, "cannot write summary.json") from None
        finally:
            try:
                log.info("%s", _closing_line(summary), extra=FILE_ONLY)  # the log's last line
            finally:
                teardown_logging()
                logging.raiseExceptions = raise_exc


def _closing_line(summary: dict) -> str:
    """The last line of ufvm.log: how the run ended (summary.json's status and exit code),
    its steps, simulated time and wall time."""
    parts = [f"status {summary.get('status')}", f"exit code {summary.get('exit_code')}"]
    if isinstance(summary.get("steps"), int):
        parts.append(f"{summary['steps']} steps")
    if isinstance(summary.get("time"), (int, float)):
        parts.append(f"t = {summary['time']:.6g} s")
    if isinstance(summary.get("wall_s"), (int, float)):
        parts.append(f"{summary['wall_s']:.3g} s wall")
    return "ufvm run ended: " + ", ".join(parts) + " (summary.json)"


# --------------------------------------------------------------------------------------
# study / bench


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """While ``ufvm study`` runs (the program, not the library call): SIGTERM raises
    KeyboardInterrupt in the main thread, so that the pool's workers are stopped with the
    study; the previous handler is restored after."""
    import signal

    def _term(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        old = signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread: no signals here
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _cmd_study(args) -> int:
    path = Path(args.study)
    if not path.is_file():
        raise CaseError("study file not found", file=str(path))
    mod = _optional_module("ufvm.study", "ufvm study is not implemented yet")
    fn = getattr(mod, "run_study", None)
    if fn is None:
        raise FeatureUnavailable("ufvm study is not implemented yet (no ufvm.study.run_study)")
    import inspect

    wanted: dict[str, Any] = {}
    if args.out:
        wanted["out_dir"] = Path(args.out)
    if args.set:
        wanted["overrides"] = list(args.set)
    if args.quick:
        wanted["quick"] = True
    if args.workers is not None:
        wanted["workers"] = args.workers
    if args.max_runs is not None:
        wanted["max_runs"] = args.max_runs
    if getattr(args, "debug", False):
        wanted["debug"] = True
    params = inspect.signature(fn).parameters
    takes_any = any(p.kind is p.VAR_KEYWORD for p in params.values())
    for k in wanted:
        if k not in params and not takes_any:
            raise FeatureUnavailable(f"ufvm study: option for {k!r} is not supported by "
                                     "ufvm.study.run_study yet")
    with _sigterm_as_interrupt():  # the program's SIGTERM stops the workers with the study
        result = fn(path, **wanted)
    return int(result) if isinstance(result, int) else 0


def _cmd_bench(args) -> int:
    import ufvm

    script = Path(ufvm.__file__).resolve().parents[1] / "benchmarks" / "run_all.py"
    if not script.is_file():  # an installed package: the benchmarks are not part of it
        raise FeatureUnavailable(f"ufvm bench runs benchmarks/run_all.py of a source checkout, and this ufvm "
                                 f"({Path(ufvm.__file__).resolve().parent}) is not in one; run it from a git "
                                 "clone (pip install -e .)")
    return subprocess.call([sys.executable, str(script), *args.bench_args])


# --------------------------------------------------------------------------------------
# parser


def _add_set(p: argparse.ArgumentParser, study: bool = False) -> None:
    if study:  # what ufvm.study.sweep.load_study accepts
        p.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                       help="override a key of the study file: study.KEY=V, sweep.NAME=[...], "
                            "metric.NAME.KEY=V, precursor.SECTION.KEY=V, or a key of its base "
                            "case as case.SECTION.KEY=V (values parsed as TOML; bare words are "
                            "strings); repeatable, e.g. --set case.time.end=0.5")
        return
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", default=[],
                   help="override a case key (value parsed as TOML; bare words are "
                        "strings); repeatable, e.g. --set time.end=0.5")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="ufvm",
        description="Unstructured finite-volume Euler-Lagrange solver for bubbly vortical "
                    "flows (Finn, Shams & Apte 2010).",
        epilog="Exit codes: 0 ok, 1 error, 2 usage, 3 case, 4 mesh, 5 divergence, "
               "6 checkpoint, 7 not implemented yet, 8 run folder (another run, locked), "
               "9 output not writable (read-only, disk full), 10 study incomplete (runs left: "
               "run it again to resume), 141 output pipe closed (| head), 143 SIGTERM.")
    ap.add_argument("--version", action="version", version=f"ufvm {__version__}")
    ap.add_argument("-v", "--verbose", action="store_true", help="log INFO to stderr")
    ap.add_argument("--debug", action="store_true",
                    help="show tracebacks for documented errors too")
    sub = ap.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True
    # -v and --debug are accepted after the verb too (`ufvm run case.toml -v`)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                        help="log INFO to stderr")
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks for documented errors too")
    _add_parser = sub.add_parser

    def add_parser(name, **kw):
        kw.setdefault("parents", [common])
        return _add_parser(name, **kw)

    sub.add_parser = add_parser  # type: ignore[method-assign]

    pm = sub.add_parser("mesh", help="build a shipped mesh or import a gmsh file",
                        description="Meshes: build a shipped gmsh script, import a .msh to "
                                    "the native .npz cache, or list the shipped meshes.")
    msub = pm.add_subparsers(dest="mesh_verb", metavar="ACTION")
    msub.required = True
    _add_mesh_parser = msub.add_parser  # -v / --debug after the action too (`ufvm mesh list -v`)
    msub.add_parser = lambda name, **kw: _add_mesh_parser(name, **{"parents": [common], **kw})  # type: ignore[method-assign]
    pl = msub.add_parser("list", help="list the shipped meshes (ufvm/mesh/library/*.py)",
                         description="List the shipped mesh scripts.")
    pl.set_defaults(func=_cmd_mesh_list)
    pb = msub.add_parser("build", help="build a shipped mesh to .msh",
                         description="Run the shipped mesh NAME's build(resolution, path) "
                                     "(ufvm.mesh.library.NAME).")
    pb.add_argument("name", metavar="NAME", help="shipped mesh name (see `ufvm mesh list`)")
    pb.add_argument("--res", default=None, help="resolution (script-specific, e.g. 64x4)")
    pb.add_argument("--out", default=None, help="output .msh (default NAME_RES.msh)")
    pb.set_defaults(func=_cmd_mesh_build)
    pi = msub.add_parser("import", help="convert a .msh to the native .npz cache",
                         description="Read a gmsh .msh, build the connectivity (merging "
                                     "periodic pairs), write the native .npz.")
    pi.add_argument("file", metavar="FILE.msh")
    pi.add_argument("--periodic", action="append", metavar="A:B", default=[],
                    help="periodic patch pair; repeatable")
    pi.add_argument("--out", default=None, help="output .npz (default FILE.npz)")
    pi.set_defaults(func=_cmd_mesh_import)

    pr = sub.add_parser("run", help="run a case",
                        description="Run a case; writes DIR/summary.json, DIR/ufvm.log, "
                                    "DIR/case.json, VTK output and checkpoints.  The case keys: "
                                    "docs/case-reference.md of a checkout, or `python -m "
                                    "ufvm.case.schema --markdown` (the same text, with an example "
                                    "case) where only the package is installed.")
    pr.add_argument("case", metavar="CASE.toml")
    _add_set(pr)
    pr.add_argument("--out", default=None, metavar="DIR",
                    help="output folder (default: the run folder of --restart, else "
                         "runs/<case name>)")
    pr.add_argument("--restart", default=None, metavar="PATH",
                    help="checkpoint file, checkpoint folder or previous run folder")
    pr.add_argument("--overwrite", action="store_true",
                    help="replace the run that DIR holds (its summary, log, series and "
                         "checkpoints); without it a folder holding another run is refused")
    pr.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    pr.set_defaults(func=_cmd_run)

    pc = sub.add_parser("check", help="validate a case and its mesh without running",
                        description="Validate a case file (keys, types, ranges, names) and "
                                    "check that its mesh has every boundary group it names.")
    pc.add_argument("case", metavar="CASE.toml")
    _add_set(pc)
    pc.add_argument("--no-mesh", action="store_true", help="do not load the mesh")
    pc.set_defaults(func=_cmd_check)

    ps = sub.add_parser("study", help="run a parameter study",
                        description="Run a study file (dispatches to ufvm.study.run_study).")
    ps.add_argument("study", metavar="STUDY.toml")
    ps.add_argument("--out", default=None, metavar="DIR", help="results folder")
    ps.add_argument("--quick", action="store_true", help="the study's reduced configuration")
    ps.add_argument("--workers", type=int, default=None, metavar="N",
                    help="runs in parallel (processes)")
    ps.add_argument("--max-runs", type=int, default=None, metavar="N",
                    help="start at most N runs this time (resume later)")
    _add_set(ps, study=True)
    ps.set_defaults(func=_cmd_study)

    pbn = sub.add_parser("bench", help="run the benchmarks of a source checkout (benchmarks/run_all.py)",
                         description="Run benchmarks/run_all.py of the source checkout this ufvm "
                                     "is in (an installed package has no benchmarks: exit 7); "
                                     "extra arguments are passed on.")
    pbn.add_argument("bench_args", nargs=argparse.REMAINDER, metavar="ARGS")
    pbn.set_defaults(func=_cmd_bench)
    pw = sub.add_parser("warmup", help="compile the numba kernels once, with progress",
                        description="Compile (or load from numba's cache) every kernel by "
                                    "running tiny cases through each code path, one line per "
                                    "step; later runs start without compiling.")
    pw.set_defaults(func=_cmd_warmup)
    return ap


def _cmd_warmup(args) -> int:
    from ufvm.warmup import warmup

    warmup(progress=not getattr(args, "quiet", False))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ufvm`` console script; returns the exit code.

    As the program itself (``argv`` None: the console script, ``python -m ufvm``), ``run``
    leaves with ``os._exit`` once its output is flushed and closed: the interpreter's
    teardown of numba, VTK and numpy takes about 0.5 s, which would make a SIGTERM wait
    for it (docs/reliability.md: a run stops within a second)."""
    as_program = argv is None
    if as_program:  # the program's own threads: BLAS pinned to one unless the user chose
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    try:
        rc = _main(argv)
        if as_program:
            sys.stdout.flush()  # here, where a closed pipe is caught, not in the interpreter's exit
    except BrokenPipeError:  # `ufvm mesh list | head -1`: the reader left; no traceback
        if not as_program:
            raise
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing left to flush at exit
        rc = 141  # 128 + SIGPIPE, as a shell reports a process a closed pipe ended
    if as_program and _RAN.get("run"):
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(rc)
    return rc


_RAN: dict[str, bool] = {}


def _main(argv: Sequence[str] | None = None) -> int:
    ap = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    # `ufvm bench --quick ...`: everything after the verb belongs to benchmarks/run_all.py
    # (argparse's REMAINDER would take a leading option for one of its own)
    i = next((k for k, a in enumerate(argv) if not a.startswith("-")), None)
    if i is not None and argv[i] == "bench" and argv[i + 1:i + 2] not in (["-h"], ["--help"]):
        rest = argv[i + 1:]
        args = ap.parse_args(argv[: i + 1])
        args.bench_args = rest[1:] if rest[:1] == ["--"] else rest
    else:
        args = ap.parse_args(argv)
    args.argv = argv
    _RAN["run"] = args.func is _cmd_run
    if args.func in (_cmd_run, _cmd_study, _cmd_bench, _cmd_warmup, _cmd_check):
        from ufvm.warmup import refresh_stale_cache

        gone = refresh_stale_cache()
        if gone and not getattr(args, "quiet", False):
            print(f"ufvm: ufvm's sources changed since its kernels were compiled: {gone} cached kernel "
                  "files removed (a kernel would have kept another module's old code); they compile "
                  "again on first use", file=sys.stderr, flush=True)
    try:
        return int(args.func(args) or 0)
    except UfvmError as e:
        if args.debug:
            raise
        print(f"ufvm: {e.kind}: {e.one_line()}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("ufvm: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        from ufvm.registry import UnknownNameError

        if isinstance(e, UnknownNameError) and not args.debug:
            print(f"ufvm: case error: {e}", file=sys.stderr)
            return CaseError.exit_code
        raise


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
