"""Study runs over MPI ranks: ``[study] ranks = N`` (issue 19).

Each run of such a study is launched as ``mpiexec -n N python -m ufvm.study.mpi CFG RUN``: every
rank builds the run's case, steps its share (``ufvm.parallel.simulation.ParallelSimulation``)
through the same ``ufvm.study.sweep.run_one``, with checkpoints in the serial layout written by
rank 0 (a killed study resumes them, on any number of ranks); rank 0 measures the metrics on the
gathered state and writes ``done.json``, which the study then reads as for a serial run.

Metrics over MPI (this version): the kinds measured at the end of a run on the whole state
(:data:`MPI_KINDS`; ``error_norm`` over the cells); kinds that sample the run while it goes are
refused when the study file is loaded, naming the metric.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

from ufvm.errors import CaseError, FeatureUnavailable

#: metric kinds a run over MPI ranks measures (on the gathered state at its end)
MPI_KINDS = ("error_norm", "spacing", "summary", "cost")


def check(cfg: dict, file: str) -> None:
    """CaseError naming the first metric that cannot be measured over MPI ranks."""
    if cfg["study"]["ranks"] <= 1:
        return
    for m in cfg["metric"]:
        if m["type"] not in MPI_KINDS or (m["type"] == "error_norm" and m.get("on", "cells") != "cells"):
            raise CaseError(f"metric kind {m['type']!r}" + (" on faces" if m["type"] == "error_norm" else "") +
                            f" is not measured over MPI ranks yet (kinds that are: {', '.join(MPI_KINDS)}, "
                            "error_norm on cells); give study.ranks = 1", file=file, key=f"metric {m['name']}")


def global_view(sim):
    """What the end-of-run metrics read of a serial simulation (mesh, velocity, time), for the
    whole mesh of a ParallelSimulation (collective: the velocity is gathered)."""
    return SimpleNamespace(mesh=sim.global_mesh, solver=SimpleNamespace(u=sim.solver.gather("u")), t=sim.t,
                           step_no=sim.step_no, cloud=None, case=sim.case)


def launch(cfg: dict, run: dict) -> dict:
    """Run ``run`` over ``cfg["study"]["ranks"]`` MPI ranks; returns its done.json record."""
    from ufvm.parallel import mpiexec
    from ufvm.study.pool import claim

    exe = mpiexec()
    if exe is None:
        raise FeatureUnavailable("study.ranks > 1 needs MPI: pip install -e '.[mpi]' (mpi4py and an mpiexec; "
                                 "docs/parallel.md)")
    d = Path(cfg["runs"]) / run["name"]
    d.mkdir(parents=True, exist_ok=True)
    lock = claim(d, run["name"])
    try:
        f = d / "study_cfg.json"
        f.write_text(json.dumps(cfg, default=str))
        n = int(cfg["study"]["ranks"])
        env = {**os.environ, "NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "1")}
        p = subprocess.run([exe, "-n", str(n), sys.executable, "-m", "ufvm.study.mpi", str(f), json.dumps(run)],
                           capture_output=True, text=True, env=env)
        if p.returncode != 0:
            tail = [ln for ln in p.stderr.splitlines() if ln.strip()][-3:]
            raise RuntimeError(f"run {run['name']} on {n} MPI ranks failed (exit {p.returncode}): " + " | ".join(tail))
        return json.loads((d / "done.json").read_text())
    finally:
        lock.unlink(missing_ok=True)


def main(argv=None) -> int:
    from mpi4py import MPI

    from ufvm.study.sweep import run_one

    argv = sys.argv[1:] if argv is None else argv
    comm = MPI.COMM_WORLD
    import logging

    lg = logging.getLogger("ufvm")
    lg.addHandler(logging.NullHandler())
    lg.propagate = False
    try:
        cfg = json.loads(Path(argv[0]).read_text())
        run = json.loads(argv[1])
        run_one(cfg, run, comm=comm)
    except Exception as e:  # noqa: BLE001 - any rank's failure ends the job (the others may wait)
        sys.stderr.write(f"ufvm study: rank {comm.rank} of {comm.size}: {type(e).__name__}: {e}\n")
        sys.stderr.flush()
        comm.Abort(1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
