"""Domain decomposition (issue 19): partitions, halos, the distributed Poisson solve.

The partition and the emulated solver run in this process; the two-rank checks run
``tests/unit/mpi/poisson_check.py`` under ``mpiexec -n 2`` and skip, saying why, where mpi4py or
an ``mpiexec`` is not installed (``pip install -e .[mpi]`` brings both)."""

import importlib.util
import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ufvm.mesh.generate import box
from ufvm.parallel.partition import halo_layers, partition_cells, partition_stats

HERE = Path(__file__).parent
HAS_METIS = importlib.util.find_spec("pymetis") is not None


def _mpiexec():
    from ufvm.parallel import mpiexec

    return mpiexec()


@pytest.fixture(scope="module")
def tetbox():
    return box(8, 8, 4, hi=(1, 1, 0.5), periodic="xyz", kind="tet")


@pytest.mark.parametrize("method", ["rcb", pytest.param("metis", marks=pytest.mark.skipif(not HAS_METIS, reason="pymetis not installed"))])
@pytest.mark.parametrize("P", [2, 3, 8])
def test_partition_covers_every_cell_once_and_balances(tetbox, method, P):
    part = partition_cells(tetbox, P, method)
    counts = np.bincount(part, minlength=P)
    assert part.shape == (tetbox.n_cells,) and counts.sum() == tetbox.n_cells and (counts > 0).all()
    assert counts.max() / counts.mean() <= (1.0 + 1.0 / counts.mean() if method == "rcb" else 1.05)
    st = partition_stats(tetbox, part, method)
    ni = tetbox.n_internal
    cut = int(np.sum(part[tetbox.face_owner[:ni]] != part[tetbox.face_neighbour[:ni]]))
    assert st.edge_cut == cut > 0 and "edge cut" in st.line()


def test_halo_layers_are_the_face_neighbour_shells(tetbox):
    part = partition_cells(tetbox, 4, "rcb")
    l1, l2 = halo_layers(tetbox, part, 1, 2)
    ptr, idx = tetbox.cell_cell_ptr, tetbox.cell_cell_idx
    nbrs = lambda cells: {int(j) for c in cells for j in idx[ptr[c]:ptr[c + 1]]}  # noqa: E731
    own = set(np.flatnonzero(part == 1).tolist())
    want1 = nbrs(own) - own
    want2 = nbrs(want1) - own - want1
    assert set(l1.tolist()) == want1 and set(l2.tolist()) == want2 and want2


def test_distributed_amg_iterations_do_not_grow_with_the_parts():
    """The hybrid Gauss-Seidel cycle over the serial hierarchy (emulated on 1-64 parts of a
    12,288-cell periodic tet box): CG iterations within +3 of one part."""
    logging.disable(logging.INFO)
    try:
        from ufvm.flow.solver import FlowSolver
        from ufvm.parallel.dpoisson import emulate_iterations

        m = box(16, 16, 8, hi=(1, 1, 0.5), periodic="xyz", kind="tet")
        s = FlowSolver(m, 1.0, 0.01, {})
        b = np.random.default_rng(1).standard_normal(m.n_cells)
        its = {P: emulate_iterations(s.lap, partition_cells(m, P, "rcb"), b, s.singular, tol=1e-10) for P in (1, 8, 64)}
    finally:
        logging.disable(logging.NOTSET)
    for P, (it, res) in its.items():
        assert res <= 1e-10 * 1.0001, (P, res)
    assert max(it for it, _ in its.values()) <= its[1][0] + 3, its


def _run(args, n=2):
    exe = _mpiexec()
    if exe is None:
        pytest.skip("MPI not installed (pip install -e .[mpi]: mpi4py and the mpich wheel)")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    p = subprocess.run([exe, "-n", str(n), sys.executable, str(HERE / "mpi" / "poisson_check.py"), *args],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("args", [("hex", "periodic", "metis", "amg"), ("tet", "walls", "rcb", "amg"),
                                  ("tet", "walls", "rcb", "amg", "hybrid_gs"),
                                  ("prism", "periodic", "rcb", "block_jacobi")])
def test_two_ranks_solve_the_serial_poisson_problem(args):
    """mpiexec -n 2: the halo exchange delivers every neighbour's value; the distributed
    solution equals the serial one to 1e-10 (both converged to 1e-12).  With the default AMG
    cycle (the serial Chebyshev smoother on each rank's rows) the preconditioned vector is
    bitwise the serial one and the CG iterations are the serial count; with the hybrid
    Gauss-Seidel smoother they are the emulation's on two parts, exactly."""
    out = _run(args)
    assert out["ranks"] == 2 and out["halo_ok"] and out["converged"]
    assert out["residual"] <= 1e-11 and out["rel_diff"] <= 1e-10, out
    if args[3] == "amg" and len(args) == 4:
        assert out["smoother"] == "chebyshev" and out["precond_bitwise"] and out["its"] == out["its_serial"], out
    if args[3] == "amg" and len(args) == 5:
        from ufvm.flow.solver import FlowSolver
        from ufvm.parallel.dpoisson import emulate_iterations

        kind, bcs_kind = args[0], args[1]
        n = {"hex": 24, "prism": 16, "tet": 10}[kind]
        m = box(n, n, 2, hi=(1, 1, 0.1), periodic="xyz" if bcs_kind == "periodic" else "z", kind=kind)
        bcs = {} if bcs_kind == "periodic" else {p: {"type": "wall"} for p in ("xmin", "xmax", "ymin", "ymax")}
        s = FlowSolver(m, 1.0, 0.01, bcs)
        b = np.random.default_rng(3).standard_normal(m.n_cells) * m.cell_volume
        it, _ = emulate_iterations(s.lap, partition_cells(m, 2, "rcb"), b, s.singular, tol=1e-12, maxiter=500)
        assert out["its"] == it, (out["its"], it)


@pytest.mark.parametrize("kind", ["tet", "prism", "hex"])
def test_local_mesh_gives_owned_cells_the_serial_gradient_bitwise(kind):
    """A rank's local mesh (owned cells + two halo layers): the least-squares gradient of
    every owned cell is bitwise the one on the whole mesh (same faces in the same order)."""
    from ufvm.fv.fvc import Geometry
    from ufvm.parallel.halo import build_plan
    from ufvm.parallel.submesh import HALO_PATCH, local_mesh

    m = box(8, 8, 4, hi=(1, 1, 0.5), periodic="xyz" if kind == "tet" else "z", kind=kind,
            jitter=0.2 if kind == "hex" else 0.0)
    part = partition_cells(m, 3, "rcb")
    x = m.cell_centroid
    phi = np.sin(3 * x[:, 0]) * np.cos(2 * x[:, 1]) + x[:, 2] ** 2
    phib = np.sin(3 * m.face_centroid[m.n_internal:, 0])
    g_glob = Geometry(m).grad(phi, phib)
    for r in range(3):
        plan = build_plan(m, part, r, 2)
        lm, gface = local_mesh(m, plan)
        assert HALO_PATCH in lm.patch_names and lm.n_cells == plan.n_local
        assert np.isclose(lm.cell_volume.sum(), m.cell_volume[plan.local_ids].sum(), rtol=1e-14)
        gb = gface[lm.n_internal:]
        lb = np.zeros(gb.size)
        isg = gb >= m.n_internal  # a global boundary face (the rest: the halo cut)
        lb[isg] = phib[gb[isg] - m.n_internal]
        g_loc = Geometry(lm).grad(phi[plan.local_ids], lb)
        assert np.array_equal(g_loc[:plan.n_owned], g_glob[plan.owned])


def _run_flow(kind, steps=10, n=2, walls=False):
    exe = _mpiexec()
    if exe is None:
        pytest.skip("MPI not installed (pip install -e .[mpi]: mpi4py and the mpich wheel)")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    p = subprocess.run([exe, "-n", str(n), sys.executable, str(HERE / "mpi" / "flow_check.py"), kind, str(steps),
                        *(["walls"] if walls else [])],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("kind,walls", [("hex", False), ("prism", False), ("tet", False), ("hex", True),
                                        ("prism", True), ("tet", True)])
def test_two_ranks_step_the_taylor_green_vortex_as_one(kind, walls):
    """mpiexec -n 2, 10 steps of Taylor-Green on a periodic box and with slip walls: the
    velocity equals the serial run's to 1e-12 of its maximum (both linear solves converged
    to 1e-13/1e-14; the difference is the order of the global sums: the step's cell and
    boundary sums and maxima are reduced over what each rank owns)."""
    out = _run_flow(kind, walls=walls)
    assert out["ranks"] == 2 and out["du"] <= 1e-12 and out["dp"] <= 1e-11, out


@pytest.mark.parametrize("kind", ["hex", "prism"])
def test_a_two_rank_state_restarts_serially_and_the_reverse(kind):
    """The whole-mesh state of a 2-rank run after 5 steps continues as a serial run, and a
    serial state continues on 2 ranks: both equal 10 serial steps to 1e-13 of max |u|."""
    exe = _mpiexec()
    if exe is None:
        pytest.skip("MPI not installed (pip install -e .[mpi]: mpi4py and the mpich wheel)")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    p = subprocess.run([exe, "-n", "2", sys.executable, str(HERE / "mpi" / "restart_check.py"), kind],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["to_serial"] <= 1e-13 and out["from_serial"] <= 1e-13, out


@pytest.mark.parametrize("ranks", [2, 3])
def test_bubbles_migrate_between_ranks_and_track_as_one(ranks):
    """400 bubbles in a periodic tet box, 6 moves (periodic faces crossed, ~100-200 bubbles
    change rank): every bubble on exactly one rank, in an owned cell, at bitwise the serial
    tracker's position and cell (three halo layers)."""
    exe = _mpiexec()
    if exe is None:
        pytest.skip("MPI not installed (pip install -e .[mpi]: mpi4py and the mpich wheel)")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    p = subprocess.run([exe, "-n", str(ranks), sys.executable, str(HERE / "mpi" / "bubbles_check.py"), "3"],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["ids_ok"] and out["cells_ok"] and out["owned_ok"] and out["x_diff"] == 0.0, out
    assert out["migrated"] > 50 and out["wrapped"] > 50, out


def test_two_ranks_write_a_pvtu_series_pyvista_opens(tmp_path):
    """Each rank writes its owned cells; the .pvtu opens in pyvista as the whole mesh (every
    global cell once, the fields equal the gathered ones) and the PVD lists both times."""
    exe = _mpiexec()
    if exe is None:
        pytest.skip("MPI not installed (pip install -e .[mpi]: mpi4py and the mpich wheel)")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
    p = subprocess.run([exe, "-n", "2", sys.executable, str(HERE / "mpi" / "pvtu_check.py"), str(tmp_path)],
                       capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["n_cells"] == out["mesh_cells"] and out["ids_ok"] and out["u_diff"] == 0.0, out
    assert out["times"] == [0.0, 0.05]
    assert sorted(f.name for f in tmp_path.glob("fields_0001*")) == ["fields_0001.pvtu", "fields_0001_p0.vtu", "fields_0001_p1.vtu"]
