"""The errors a user can meet, one class per documented failure.

Every error a user can cause (bad case file, bad mesh, a run that diverges, a corrupt
checkpoint) is a :class:`UfvmError`.  The CLI prints ``ufvm: <kind>: <message>`` on one line
and exits with the class's ``exit_code``; anything else is a bug and keeps its traceback.

Exit codes (documented in README.md and docs/summary-keys.md):

====  ======================  ==============================================
code  class                   meaning
====  ======================  ==============================================
0     --                      success
1     UfvmError               other documented error
2     --                      command-line usage error (argparse)
3     CaseError               case file invalid (key, type, range, name)
4     MeshError               mesh file missing/invalid or lacks a patch
5     DivergenceError         a monitor stopped the run (NaN, CFL, ...)
6     CheckpointError         checkpoint missing, corrupt or incompatible
7     FeatureUnavailable      the requested part of ufvm is not built yet
8     RunFolderError          --out holds another run, or another process is
                              writing into it (the folder's lock)
9     OutputError             the output cannot be written (read-only folder,
                              disk full, permission); checkpoints already on
                              disk stay intact and loadable
143   Interrupted             SIGTERM received; final checkpoint written (unless
                              the step in progress did not end within 0.6 s)
====  ======================  ==============================================
"""

from __future__ import annotations

from typing import Any, Sequence


class UfvmError(Exception):
    """Base class of every documented, user-facing ufvm error."""

    exit_code = 1
    kind = "error"

    def one_line(self) -> str:
        """The message on one line (what the CLI prints)."""
        return " ".join(str(self).split())


class CaseError(UfvmError, ValueError):
    """The case file (or a --set override) is invalid.

    ``file`` is the case file (or "--set"), ``key`` the dotted key at fault (may be None).
    The message already names both.
    """

    exit_code = 3
    kind = "case error"

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None):
        self.file = file
        self.key = key
        prefix = ""
        if file and key:
            prefix = f"{file}: {key}: "
        elif file:
            prefix = f"{file}: "
        elif key:
            prefix = f"{key}: "
        super().__init__(prefix + message)


class MeshError(UfvmError):
    """A mesh cannot be read/built, is invalid, or does not match the case."""

    exit_code = 4
    kind = "mesh error"


class CheckpointError(UfvmError):
    """A checkpoint is missing, truncated, corrupt or from an incompatible case."""

    exit_code = 6
    kind = "checkpoint error"

    def __init__(self, message: str, *, path: Any = None):
        self.path = path
        super().__init__(f"{path}: {message}" if path is not None else message)


class FeatureUnavailable(UfvmError):
    """The requested verb or model exists in the design but is not implemented yet."""

    exit_code = 7
    kind = "not implemented yet"


class RunFolderError(UfvmError):
    """The output folder holds another run (use --restart to continue it, --overwrite to
    replace it) or is locked by a live process writing into it."""

    exit_code = 8
    kind = "run folder error"


class OutputError(UfvmError):
    """Writing the output failed: read-only folder, disk full, no permission."""

    exit_code = 9
    kind = "output error"

    @classmethod
    def from_oserror(cls, e: OSError, what: str = "cannot write the output") -> "OutputError":
        import errno
        import os

        where = e.filename if getattr(e, "filename", None) else None
        reason = e.strerror or (os.strerror(e.errno) if e.errno else str(e))
        hint = {errno.ENOSPC: "; free space and --restart from the last checkpoint",
                errno.EROFS: "; choose a writable --out",
                errno.EACCES: "; choose a writable --out",
                errno.EDQUOT: "; free space and --restart from the last checkpoint"
                }.get(e.errno, "")
        return cls(f"{what}{f' ({where})' if where else ''}: {reason}{hint}")


class Interrupted(UfvmError):
    """The run stopped on SIGTERM (or SIGINT) after writing a final checkpoint."""

    exit_code = 143
    kind = "interrupted"


class DivergenceError(UfvmError):
    """A monitor found the solution unusable.

    Attributes: ``step``, ``time``, ``index`` (offending cell or bubble, or None),
    ``location`` (its position (3,), or None), ``quantity`` (field name), ``value``.
    """

    exit_code = 5
    kind = "divergence"

    def __init__(
        self,
        message: str,
        *,
        step: int | None = None,
        time: float | None = None,
        index: int | None = None,
        location: Sequence[float] | None = None,
        quantity: str | None = None,
        value: Any = None,
    ):
        self.step = step
        self.time = time
        self.index = index
        self.location = None if location is None else tuple(float(v) for v in location)
        self.quantity = quantity
        self.value = value
        where = []
        if step is not None:
            where.append(f"step {step}")
        if time is not None:
            where.append(f"t={time:.6g} s")
        if index is not None:
            where.append(f"index {index}")
        if self.location is not None:
            where.append("at (" + ", ".join(f"{v:.6g}" for v in self.location) + ")")
        super().__init__(message + (f" [{', '.join(where)}]" if where else ""))

    def as_dict(self) -> dict:
        """JSON-ready description (written into summary.json)."""
        val = self.value
        try:
            val = float(val) if val is not None else None
        except (TypeError, ValueError):
            val = str(val)
        return {
            "type": type(self).__name__,
            "message": self.one_line(),
            "step": self.step,
            "time": self.time,
            "index": self.index,
            "location": list(self.location) if self.location is not None else None,
            "quantity": self.quantity,
            "value": val,
        }


class NonFiniteError(DivergenceError):
    """A field holds NaN or Inf."""


class CFLError(DivergenceError):
    """The Courant number exceeds the allowed maximum."""


class PoissonNotConverged(DivergenceError):
    """The pressure Poisson solve did not reach its tolerance."""


class VolumeFractionError(DivergenceError):
    """The liquid volume fraction Theta_l fell below its bound."""


class LostBubbleError(DivergenceError):
    """A bubble is in no cell (left the domain through a non-outflow boundary)."""
