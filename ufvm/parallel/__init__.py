"""Domain decomposition over MPI (issue 19): the building blocks.

* ``partition``: cells split into parts by METIS (pymetis) or recursive coordinate bisection,
  halo layers, partition statistics (cells, halo fraction, edge cut).
* ``halo``: a rank's local numbering (owned cells first, then its halo) and the non-blocking
  exchange of cell values with the ranks it borders.
* ``dpoisson``: the A.5 Poisson solve over the partition, CG with global reductions
  preconditioned by one AMG cycle on each rank's block (block Jacobi), and its single-process
  emulation (the same preconditioner on any number of parts) that measures iterations vs
  ranks.

mpi4py and pymetis are optional (``pip install -e .[mpi]``): everything here imports without
them; what needs them raises ``FeatureUnavailable`` naming the package.
"""

import os

#: environment variables by which MPI launchers (MPICH/hydra, Open MPI, PMIx) tell a
#: process how many ranks it runs with
_SIZE_VARS = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS")


def launched_ranks() -> int:
    """How many MPI ranks this process was launched with (1 when not under mpirun/srun),
    read from the launcher's environment: mpi4py is not imported."""
    for k in _SIZE_VARS:
        v = os.environ.get(k)
        if v and v.isdigit() and int(v) > 1:
            return int(v)
    return 1



def mpiexec() -> str | None:
    """The ``mpiexec`` to launch ranks of this Python with: the one installed beside it (the
    mpich wheel's, in a venv), else the one on PATH; None when mpi4py is not installed."""
    import importlib.util
    import shutil
    import sys
    from pathlib import Path

    if importlib.util.find_spec("mpi4py") is None:
        return None
    exe = Path(sys.executable).with_name("mpiexec")
    return str(exe) if exe.exists() else shutil.which("mpiexec")
