"""Soak: N random SIGKILL / restart cycles of a small two-way case, ending bitwise equal to the
uninterrupted run, with the ParaView series complete and monotone (issue 17).

    python benchmarks/soak_kill_restart.py                  # 200 cycles (~3-5 min on 2 cores)
    python benchmarks/soak_kill_restart.py --cycles 20 --json results/reliability/soak.json

Each cycle is one ``ufvm run`` (``ufvm.cli.main`` in a forked child of this process, so a
cycle costs no interpreter start: the kernels are compiled once here), killed with SIGKILL
after a random delay (uniform in [0, --max-delay] s: during the set-up, a step, a VTK write, a
checkpoint write or its pruning).  The next cycle continues the run the way a user would:
``--restart DIR`` when DIR holds a checkpoint, ``--overwrite`` when the kill came before the
first one.  After the cycles the run is finished with ``--restart DIR --set time.end=T`` and
compared with an uninterrupted run to the same T (same process set-up):

* every array of the final checkpoint bitwise equal, and its step and time;
* ``fields.pvd`` and ``bubbles.pvd`` equal entry by entry (times and files), strictly
  increasing in time, every listed file present and byte-identical to the reference's file,
  no VTK file that the collection does not list, no temporary file left;
* every checkpoint on disk readable after every kill.

The numba threading layer is set to ``workqueue`` (fork-safe; GNU OpenMP is not) for both.
Exit status 0 when every check holds.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import sys
import tempfile
import textwrap
import time
from pathlib import Path

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

CASE = textwrap.dedent(
    """
    [case]
    name = "soak"
    description = "Taylor-Green cell with three two-way bubbles (soak of SIGKILL/restart)"
    [mesh]
    generator = "box"
    params = {nx = 6, ny = 6, nz = 1, hi = [0.01, 0.01, 0.0025], periodic = "z"}
    [physics]
    gravity = [0.0, -0.2, 0.0]
    [initial]
    type = "taylor_green"
    params = {U = 0.01, L = 0.01}
    [time]
    dt = 1e-3
    end = 1000.0
    [boundary.xmin]
    type = "slip"
    [boundary.xmax]
    type = "slip"
    [boundary.ymin]
    type = "slip"
    [boundary.ymax]
    type = "slip"
    [bubbles]
    enabled = true
    coupling = "two-way"
    [[bubbles.inject]]
    position = [0.004, 0.004, 0.00125]
    diameter = 2e-4
    count = 3
    interval = 0.05
    [output]
    every_time = 0.01
    [checkpoint]
    every_steps = 5
    keep = 2
    """
)


def _child(argv: list[str]) -> None:
    """In a forked child: run the CLI, exit with its code (stdout/stderr to a log file)."""
    from ufvm.cli import main

    try:
        rc = main(argv)
    except BaseException:  # a traceback is a failure of the soak
        import traceback

        traceback.print_exc()
        rc = 99
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(rc)


def spawn(argv: list[str], log: Path) -> int:
    pid = os.fork()
    if pid == 0:
        fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        _child(argv)
    return pid


def wait(pid: int) -> int:
    _, st = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(st)


def flat_state(path: Path) -> tuple[dict, dict]:
    from ufvm.io import checkpoint

    st, meta = checkpoint.read(path)
    return checkpoint._flatten(st), meta


def pvd_entries(path: Path) -> list[tuple[float, str]]:
    import xml.etree.ElementTree as ET

    return [(float(d.get("timestep")), d.get("file")) for d in ET.parse(path).getroot().iter("DataSet")]


def soak(cycles: int, max_delay: float, seed: int, work: Path) -> dict:
    import numpy as np

    from ufvm.cli import main
    from ufvm.io import checkpoint

    rng = random.Random(seed)
    case = work / "soak.toml"
    case.write_text(CASE)
    log = work / "children.log"
    # compile every kernel once in this process (the children inherit them)
    T = time.perf_counter()
    assert main(["run", str(case), "--out", str(work / "warm"), "-q", "--set", "time.end=0.02"]) == 0
    warm_s = time.perf_counter() - T
    out = work / "soak"
    stats = {"killed": 0, "exited_before_kill": 0, "restarts": 0, "overwrites": 0,
             "no_checkpoint_yet": 0, "bad_exit": []}
    steps_seen = []
    T = time.perf_counter()
    for i in range(cycles):
        has_ck = checkpoint.latest(out / "checkpoints") is not None
        argv = ["run", str(case), "--out", str(out), "-q"]
        if has_ck:
            argv += ["--restart", str(out)]
            stats["restarts"] += 1
        elif out.exists():
            argv += ["--overwrite"]
            stats["overwrites"] += 1
        pid = spawn(argv, log)
        time.sleep(rng.uniform(0.0, max_delay))
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        rc = wait(pid)
        if rc == -signal.SIGKILL:
            stats["killed"] += 1
        else:
            stats["exited_before_kill"] += 1
            if rc != 0:
                stats["bad_exit"].append((i, rc))
        for ck in checkpoint.list_checkpoints(out / "checkpoints"):  # none damaged
            checkpoint.read(ck)
        last = checkpoint.latest(out / "checkpoints")
        if last is None:
            stats["no_checkpoint_yet"] += 1
        steps_seen.append(checkpoint.read(last)[1]["step"] if last else 0)
    soak_s = time.perf_counter() - T
    k = steps_seen[-1]
    end = (k + 7) * 1e-3  # finish a few steps past the last checkpoint (not on the output cadence)
    pid = spawn(["run", str(case), "--out", str(out), "-q", "--restart", str(out),
                 "--set", f"time.end={end!r}"], log)
    rc_final = wait(pid)
    T = time.perf_counter()
    pid = spawn(["run", str(case), "--out", str(work / "straight"), "-q", "--set", f"time.end={end!r}"], log)
    rc_ref = wait(pid)
    ref_s = time.perf_counter() - T
    checks: dict[str, object] = {"final_exit": rc_final, "reference_exit": rc_ref}
    a, ma = flat_state(checkpoint.latest(out / "checkpoints"))
    b, mb = flat_state(checkpoint.latest(work / "straight" / "checkpoints"))
    checks["state_keys_equal"] = sorted(a) == sorted(b)
    checks["state_bitwise_equal"] = checks["state_keys_equal"] and all(
        a[key].dtype == b[key].dtype and a[key].shape == b[key].shape
        and np.array_equal(a[key], b[key], equal_nan=a[key].dtype.kind == "f") for key in a)
    checks["final_step_time_equal"] = (ma["step"], ma["time"]) == (mb["step"], mb["time"])
    checks["final_step"] = ma["step"]
    for name in ("fields.pvd", "bubbles.pvd"):
        ea, eb = pvd_entries(out / name), pvd_entries(work / "straight" / name)
        times = [t for t, _ in ea]
        same_bytes = all((out / f).is_file() and (out / f).read_bytes() == (work / "straight" / f).read_bytes()
                         for _, f in eb)
        checks[name] = {"entries": len(ea), "equal_to_reference": ea == eb,
                        "strictly_increasing": all(x < y for x, y in zip(times, times[1:])),
                        "files_byte_identical": same_bytes}
    listed = {f for n in ("fields.pvd", "bubbles.pvd") for _, f in pvd_entries(out / n)}
    on_disk = {p.relative_to(out).as_posix() for p in (out / "vtk").iterdir()}
    checks["unlisted_vtk_files"] = sorted(on_disk - listed)
    checks["temporary_files_left"] = sorted(p.name for p in out.rglob("*") if ".tmp" in p.name)
    ok = (rc_final == 0 and rc_ref == 0 and not stats["bad_exit"] and checks["state_bitwise_equal"]
          and checks["final_step_time_equal"] and not checks["unlisted_vtk_files"]
          and not checks["temporary_files_left"]
          and all(checks[n]["equal_to_reference"] and checks[n]["strictly_increasing"]
                  and checks[n]["files_byte_identical"] for n in ("fields.pvd", "bubbles.pvd")))
    sm = json.loads((out / "summary.json").read_text())
    checks["bubbles_at_end"] = {"n": sm["bubbles"]["n"], "active": sm["bubbles"]["active"],
                                "coupling": sm["coupling"]}
    return {"ok": bool(ok), "cycles": cycles, "max_delay_s": max_delay, "seed": seed,
            "cycle_stats": stats, "progress_steps_after_cycles": k,
            "checkpoint_step_went_back": sum(1 for x, y in zip(steps_seen, steps_seen[1:]) if y < x),
            "checks": checks, "wall_s": {"warm": round(warm_s, 1), "cycles": round(soak_s, 1),
                                         "reference": round(ref_s, 1)},
            "threading_layer": os.environ.get("NUMBA_THREADING_LAYER")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--max-delay", type=float, default=0.6, help="kill after U(0, this) s")
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--work", default=None, help="working folder (default: a temporary one)")
    ap.add_argument("--json", default=None, help="write the result here")
    ap.add_argument("--commit", default=None,
                    help="the commit measured, when run from an export without .git")
    a = ap.parse_args(argv)
    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="ufvm-soak-"))
    work.mkdir(parents=True, exist_ok=True)
    T = time.perf_counter()
    res = soak(a.cycles, a.max_delay, a.seed, work)
    res["wall_s"]["total"] = round(time.perf_counter() - T, 1)
    res["commit"] = a.commit
    if not a.commit:
        try:
            import subprocess

            res["commit"] = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                           text=True, cwd=Path(__file__).parent).stdout.strip()
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, cwd=Path(__file__).parent).stdout
            res["working_tree_modified"] = bool(dirty.strip())
        except OSError:
            pass
    res["command"] = "python benchmarks/soak_kill_restart.py " + " ".join(argv if argv is not None else sys.argv[1:])
    text = json.dumps(res, indent=2, default=str)
    print(text)
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(text + "\n")
    if not a.work and res["ok"]:
        shutil.rmtree(work, ignore_errors=True)
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
