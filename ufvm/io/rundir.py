"""The run folder (``ufvm run --out DIR``) treated as a small database.

* **Lock.** ``DIR/.ufvm.lock`` is held with ``flock`` for the whole run: a second writer is
  refused (:class:`ufvm.errors.RunFolderError`, exit 8) naming the process that holds it.
  The kernel drops the lock when its process dies, so the lock of a killed run is stale by
  construction; the file is never deleted (deleting a lock file races with a second writer
  that has it open), only emptied on release.
* **Identity.** ``DIR/run.json`` names the run: the case hash (physics, time step and the
  mesh *content*), the case name, when it was created.  A folder that holds a run (an
  identity, checkpoints, a summary of a run that started, a ParaView series) is refused
  unless the user asked to continue it (``--restart`` of the same case) or to replace it
  (``--overwrite``, which removes only the files ufvm writes).
* **Stray temporaries.** A SIGKILL during an atomic write can leave ``.<name>.*.tmp*``; they
  are removed when the next writer takes the lock (nobody else can be writing then).

    folder = RunFolder(out)
    with folder.locked():
        folder.admit(case_hash, restart=..., overwrite=...)
        ...
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import fcntl
import json
import os
import re
import shutil
import socket
from pathlib import Path
from typing import Any

from ufvm.errors import OutputError, RunFolderError

LOCK_FILE = ".ufvm.lock"
RUN_FILE = "run.json"
#: every entry ufvm writes into a run folder (what --overwrite removes; nothing else)
OWN_FILES = ("run.json", "summary.json", "case.json", "ufvm.log", "fields.pvd", "bubbles.pvd",
             "bubbles.csv")
OWN_DIRS = ("checkpoints", "vtk")
_TMP = re.compile(r"^\..+\.tmp(\d*\.(vtu|vtp))?$|^\..+\.tmp\d+\.(vtu|vtp)$")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunFolder:
    """One run folder: its lock, its identity, its own files."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fd: int | None = None
        self.stale: dict | None = None  # what the lock file said when a dead run held it

    # ---- lock -------------------------------------------------------------------------
    def acquire(self) -> None:
        """Take the folder's lock (creating the folder); RunFolderError if a live process
        holds it, OutputError if the folder cannot be written."""
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)  # & ~umask, as open()
        except OSError as e:
            raise OutputError.from_oserror(e, f"cannot use output folder {self.path}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            holder = self._read_lock(fd)
            os.close(fd)
            if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                who = f"process {holder.get('pid')} on {holder.get('host')}" if holder else \
                    "another process"
                since = f" since {holder['started_utc']}" if holder.get("started_utc") else ""
                raise RunFolderError(f"{self.path} is in use: {who} is writing a run into it"
                                     f"{since}; wait for it to finish or choose another "
                                     "--out") from None
            raise OutputError.from_oserror(e, f"cannot lock {self.path / LOCK_FILE}") from None
        old = self._read_lock(fd)
        if old.get("pid") and old.get("state") == "running":
            # the kernel released its flock: that process died without releasing (SIGKILL)
            self.stale = old
        info = {"pid": os.getpid(), "host": socket.gethostname(), "started_utc": _now(),
                "state": "running"}
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(info) + "\n").encode(), 0)
        except OSError as e:
            os.close(fd)
            raise OutputError.from_oserror(e, f"cannot write {self.path / LOCK_FILE}") from None
        self._fd = fd

    @staticmethod
    def _read_lock(fd: int) -> dict:
        try:
            raw = os.pread(fd, 4096, 0)
            d = json.loads(raw.decode() or "{}")
            return d if isinstance(d, dict) else {}
        except (OSError, ValueError, UnicodeDecodeError):
            return {}

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            os.ftruncate(self._fd, 0)
        except OSError:
            pass
        try:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
        finally:
            os.close(self._fd)
            self._fd = None

    @contextlib.contextmanager
    def locked(self):
        self.acquire()
        try:
            yield self
        finally:
            self.release()

    # ---- identity -----------------------------------------------------------------------
    def identity(self) -> dict | None:
        """The run this folder holds, or None when it holds nothing a run would lose.

        A folder holds a run when it has checkpoints, a ParaView series, or the summary of a
        run that finished, stopped or diverged; its identity is run.json (or, for a folder
        written before run.json existed, its summary).  What a run that failed before its
        first result left (a summary, a log, run.json) is not a run: it may be replaced."""
        p = self.path
        ident: dict[str, Any] = {}
        f = p / RUN_FILE
        if f.is_file():
            try:
                d = json.loads(f.read_text(encoding="utf-8"))
                ident = d if isinstance(d, dict) else {"damaged": True}
            except (OSError, ValueError, UnicodeDecodeError):
                ident = {"damaged": True}
        summ: dict[str, Any] = {}
        if (p / "summary.json").is_file():
            try:
                summ = json.loads((p / "summary.json").read_text(encoding="utf-8"))
                summ = summ if isinstance(summ, dict) else {}
            except (OSError, ValueError, UnicodeDecodeError):
                summ = {"status": "unreadable"}
        from ufvm.io.checkpoint import list_checkpoints

        has_ck = bool(list_checkpoints(p / "checkpoints"))
        has_series = any((p / n).exists() for n in ("fields.pvd", "bubbles.pvd", "vtk",
                                                    "bubbles.csv"))
        finished = summ.get("status") in ("ok", "interrupted", "diverged", "unreadable")
        if not (has_ck or has_series or finished):
            return None
        out = {"case_hash": summ.get("case_hash"), "case_name": summ.get("case_name"),
               "legacy": not ident}
        out.update(ident)
        if summ.get("status"):
            out["status"] = summ["status"]
        return out

    def holds_run(self) -> bool:
        return self.identity() is not None

    def write_identity(self, case_hash: str, case_name: str, **extra) -> None:
        from ufvm.io.checkpoint import atomic_write_bytes

        d = {"case_hash": case_hash, "case_name": case_name, "created_utc": _now(), **extra}
        atomic_write_bytes(self.path / RUN_FILE, (json.dumps(d, indent=2, sort_keys=True)
                                                  + "\n").encode())

    def admit(self, case_hash: str, case_name: str, *, resume: bool, overwrite: bool) -> str:
        """Decide whether this run may write here: "new" (empty folder), "resume" (the
        folder's own run continues), "overwrite" (the old run's files were removed).
        RunFolderError otherwise.  Call with the lock held."""
        ident = self.identity()
        if ident is None:
            return "new"
        if overwrite:
            self.clear()
            return "overwrite"
        what = f"case {ident.get('case_name')!r}" if ident.get("case_name") else "a run"
        if resume:
            h = ident.get("case_hash")
            if h == case_hash:
                return "resume"
            raise RunFolderError(
                f"{self.path} holds a run of another case ({what}, case hash {h}; this case "
                f"{case_hash}); choose another --out, or --overwrite to replace it")
        status = f", status {ident['status']}" if ident.get("status") else ""
        raise RunFolderError(
            f"{self.path} already holds {what}{status}; use --restart {self.path} to continue "
            "it, --overwrite to replace it, or another --out")

    def clear(self) -> None:
        """Remove the files ufvm writes into a run folder (and nothing else)."""
        for n in OWN_FILES:
            with contextlib.suppress(FileNotFoundError):
                (self.path / n).unlink()
        for n in OWN_DIRS:
            d = self.path / n
            if d.is_dir() and not d.is_symlink():
                shutil.rmtree(d)
            elif d.exists() or d.is_symlink():
                d.unlink()
        self.clean_tmp()

    def clean_tmp(self) -> list[Path]:
        """Remove the temporary files of interrupted atomic writes (lock held)."""
        removed = []
        for d in (self.path, self.path / "checkpoints", self.path / "vtk"):
            if not d.is_dir():
                continue
            for f in d.iterdir():
                if _TMP.match(f.name) and f.is_file():
                    with contextlib.suppress(FileNotFoundError):
                        f.unlink()
                        removed.append(f)
        return removed


def discard_after(out: str | Path, step: int) -> None:
    """On a restart at ``step`` into the run's own folder: remove the checkpoints and VTK
    files of later steps (a killed run's future: the restart recomputes them, bitwise)."""
    from ufvm.io.checkpoint import list_checkpoints, _NAME

    out = Path(out)
    for p in list_checkpoints(out / "checkpoints"):
        m = _NAME.match(p.name)
        if m and int(m.group(1)) > step:
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
    vtk = out / "vtk"
    if vtk.is_dir():
        pat = re.compile(r"^(fields|bubbles)_(\d+)\.(vtu|vtp)$")
        for p in vtk.iterdir():
            m = pat.match(p.name)
            if m and int(m.group(2)) > step:
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
