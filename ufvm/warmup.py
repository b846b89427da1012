"""One-time compilation of ufvm's numba kernels, with progress (``ufvm warmup``).

Every kernel is compiled with ``cache=True``: the first process that calls it compiles it
(tens of seconds for the whole code on a small machine) and writes the machine code to numba's
cache (``__pycache__`` beside the modules, or ``NUMBA_CACHE_DIR``); later runs load it in well
under a second.  :func:`warmup` runs tiny cases through every code path a run can take (flow on
hex, prisms and tets, walls and periodic faces, the three couplings, the analytic bubble
integrator), each through the driver loop (:class:`ufvm.driver.Driver`, the one time loop of
the code), so that this happens once, up front, with a progress bar, instead of silently inside
a user's first run.  :func:`cache_is_cold` tells ``ufvm run`` whether to say so.
"""

from __future__ import annotations

import glob
import os
import time
from pathlib import Path

import numpy as np

#: a kernel every flow run compiles; its cache index says whether the cache is warm
_PROBE = ("fv", "kernels.lsq_grad-")  # (package subfolder, cache file stem)


def cache_is_cold() -> bool | None:
    """True when numba has no cached machine code of ufvm's kernels yet (the next run compiles
    them), False when it has, None when the cache location cannot be told."""
    import ufvm

    pkg = Path(ufvm.__file__).resolve().parent
    sub, stem = _PROBE
    where = [pkg / sub / "__pycache__"]
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        where = [Path(env)]
    try:
        for d in where:
            if glob.glob(str(d / "**" / f"{stem}*.nbi"), recursive=True):
                return False
        return True
    except OSError:
        return None


#: the digest of ufvm's sources the cached kernels were compiled from (refresh_stale_cache)
_STAMP = "ufvm-sources.sha1"


def _cache_dirs(pkg: Path) -> list[Path]:
    """Where numba keeps the machine code of the package's kernels, one folder per source
    folder, the package's own first: ``__pycache__`` beside the modules, or with
    ``NUMBA_CACHE_DIR`` the folder numba's own locator names below it (``<folder>_<sha1>``,
    numba.core.caching.UserProvidedCacheLocator)."""
    folders = [pkg] + sorted({f.parent for f in pkg.rglob("*.py")} - {pkg})
    env = os.environ.get("NUMBA_CACHE_DIR")
    if not env:
        return [d / "__pycache__" for d in folders]
    from numba.core.caching import UserProvidedCacheLocator

    return [Path(env) / UserProvidedCacheLocator.get_suitable_cache_subpath(str(d / "x.py")) for d in folders]


def sources_digest(pkg: Path | None = None) -> str:
    """sha1 over every ``.py`` file of the package (relative path and contents)."""
    import hashlib

    import ufvm

    pkg = Path(pkg or Path(ufvm.__file__).resolve().parent)
    h = hashlib.sha1()
    for f in sorted(pkg.rglob("*.py")):
        h.update(str(f.relative_to(pkg)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def refresh_stale_cache(pkg: Path | None = None) -> int:
    """Remove ufvm's cached kernels when its sources changed since they were cached; returns
    how many cache files went.

    numba checks a cached kernel against the time stamp of its own source file only.  A kernel
    that calls or inlines a function of another module (the stage kernels of
    bubbles/integrate.py inline bubbles/forces.py's force law) keeps that function's old machine
    code after the other module is edited or updated (``git pull`` of an editable install): it
    runs the old physics and says nothing.  So the digest of all sources is kept beside the
    cache; where it differs, every cached ufvm kernel is removed and compiles again on use.
    Without a stamp (a cache from before this check, or none) the stamp is written and nothing
    removed.  A cache location that cannot be written is left as it is (0)."""
    import ufvm

    pkg = Path(pkg or Path(ufvm.__file__).resolve().parent)
    dirs = _cache_dirs(pkg)
    stamp = dirs[0] / _STAMP
    digest = sources_digest(pkg)
    try:
        if not stamp.is_file():
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.write_text(digest + "\n")
            return 0
        if stamp.read_text().strip() == digest:
            return 0
        gone = 0
        for d in dirs:
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                f.unlink(missing_ok=True)
                gone += 1
        stamp.write_text(digest + "\n")
        return gone
    except OSError:
        return 0


def _case(kind, periodic, walls=(), n=4, nz=1, bubbles=None, dt=1e-3):
    """The validated case of a tiny warm-up run: a box of n x n x nz cells of ``kind`` with
    the Taylor-Green vortex (or, with ``bubbles``, at rest with those bubbles) and no-slip
    ``walls``."""
    from ufvm.case.loader import validate_dict

    raw = {"case": {"name": "warmup"},
           "mesh": {"generator": "box", "params": {"nx": n, "ny": n, "nz": nz, "lo": [0, 0, 0],
                                                     "hi": [1e-2, 1e-2, 1e-2 * nz / n], "periodic": periodic,
                                                     "kind": kind}},
           "fluid": {"rho": 1000.0, "mu": 1e-3},
           "boundary": {w: {"type": "wall"} for w in walls},
           "time": {"dt": dt, "end": 1.0},
           "output": {"vtk": False}}
    if bubbles is None:
        raw["initial"] = {"type": "taylor_green", "params": {"U": 0.01, "L": 1e-2}}
    else:
        raw["bubbles"] = bubbles
    return validate_dict(raw)


def _run(case, steps=3):
    """``steps`` steps of ``case`` through the driver loop (ufvm.driver: the one time loop)."""
    from ufvm.driver import Driver
    from ufvm.loop import Simulation

    Driver(Simulation(case), n_steps=steps, dt=case["time"]["dt"]).run()


def _flow(kind, periodic, walls):
    _run(_case(kind, periodic, walls, nz=1 if kind != "tet" else 2))


def _multilevel_flow():
    """Flow steps on a mesh large enough for a multilevel Poisson hierarchy (the tiny meshes
    have one level: no cycle), once with the serial and once with the thread-parallel kernels
    of ufvm.linalg.kernels (they start at PAR_MIN rows, beyond a quick warm-up mesh)."""
    from ufvm.linalg import kernels as K

    case = _case("hex", "xyz", n=12, nz=12)
    old = K.PAR_MIN
    try:
        for par_min in (old, 1):
            K.PAR_MIN = par_min
            _run(case)
    finally:
        K.PAR_MIN = old


def _bubbles(coupling):
    _run(_case("hex", "xz", ("ymin", "ymax"), n=6, dt=2e-4,
               bubbles={"enabled": True, "coupling": coupling, "kernel_width": 1.0,
                        "inject": [{"position": [0.005, 0.005, 0.0008], "diameter": 5e-4}]}))


def _analytic():
    from ufvm.analytic.flows import GaussianVortex
    from ufvm.analytic.settling import settling_location
    from ufvm.bubbles.direct import integrate_to_rest

    flow = GaussianVortex()
    settling_location(flow, 900e-6)
    x0 = flow.point(flow.rc, 0.0)[None]
    integrate_to_rest(flow, [900e-6], x0, flow.velocity(x0), t_max=0.01, chunk=0.01)


#: (what, how) in the order they run
STEPS = (
    ("flow on hex, periodic", lambda: _flow("hex", "xyz", ())),
    ("flow on prisms, walls", lambda: _flow("prism", "xz", ("ymin", "ymax"))),
    ("flow on tets, periodic", lambda: _flow("tet", "xyz", ())),
    ("multilevel Poisson, serial and parallel kernels", _multilevel_flow),
    ("bubbles, one-way", lambda: _bubbles("one-way")),
    ("bubbles, two-way", lambda: _bubbles("two-way")),
    ("bubbles, volumetric", lambda: _bubbles("volumetric")),
    ("analytic flows and settling theory", _analytic),
)


def warmup(progress: bool = True, stream=None) -> dict:
    """Compile (or load from the cache) every kernel by running the tiny cases of STEPS, saying
    each step on ``stream`` (stderr) with ``progress``; returns the seconds per step."""
    import logging
    import sys

    stream = stream or sys.stderr
    out = {}
    quiet = logging.getLogger("ufvm")
    level = quiet.level
    quiet.setLevel(logging.WARNING)
    T0 = time.perf_counter()
    try:
        with np.errstate(all="ignore"):
            for k, (what, fn) in enumerate(STEPS):
                if progress:
                    print(f"ufvm warmup [{k + 1}/{len(STEPS)}] {what} ...", end="", file=stream, flush=True)
                T = time.perf_counter()
                fn()
                out[what] = round(time.perf_counter() - T, 2)
                if progress:
                    print(f" {out[what]:.1f} s", file=stream, flush=True)
    finally:
        quiet.setLevel(level)
    if progress:
        print(f"ufvm warmup: done in {time.perf_counter() - T0:.1f} s; the kernels are cached for later runs",
              file=stream, flush=True)
    return out
