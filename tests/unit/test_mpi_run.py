"""``mpirun -n 2 ufvm run CASE`` (issue 19) against the serial ``ufvm run`` of the same case:
Taylor-Green, the Rankine case file, two-way and volumetric bubbles crossing the partition and
the periodic faces, restarts across rank counts, the PVTU series, a diverging run.

Bounds: the runs converge their linear solves to 1e-12 / 1e-13; the two-rank run adds its global
sums in another order and its momentum BiCGSTAB takes other iterates, so the states differ by
round-off grown over the steps: <= 1e-10 of max |u| here (measured 1e-15 to 5e-12).  Skipped,
saying why, where mpi4py or mpiexec is missing (``pip install -e .[mpi]``)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ufvm.io import checkpoint

from ufvm.parallel import mpiexec as _mpiexec

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-10  # of max |u|, see above
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "UFVM_QUIET": "1"}

pytestmark = pytest.mark.skipif(_mpiexec() is None, reason="MPI not installed (pip install -e .[mpi]: mpi4py "
                                                           "and the mpich wheel)")

TG = textwrap.dedent("""
    [case]
    name = "tg"
    [mesh]
    generator = "box"
    params = {nx = 16, ny = 16, nz = 1, hi = [0.01, 0.01, 0.0025], periodic = "xyz"}
    [initial]
    type = "taylor_green"
    params = {U = 0.01, L = 0.01}
    [time]
    dt = 2e-3
    end = 0.04
    [solver]
    poisson_tol = 1e-12
    momentum_tol = 1e-13
    [output]
    every_steps = 10
    fields = ["velocity", "pressure", "omega_z"]
""")

# bubbles released around the middle of a tet box (where the two parts meet), swept by a
# Taylor-Green flow across the partition and through the periodic x faces
BUB = textwrap.dedent("""
    [case]
    name = "bub"
    [mesh]
    generator = "box"
    params = {nx = 8, ny = 8, nz = 2, hi = [0.01, 0.01, 0.002], periodic = "xz", kind = "tet"}
    [initial]
    type = "taylor_green"
    params = {U = 0.2, L = 0.01}
    [time]
    dt = 1e-3
    end = 0.04
    [solver]
    poisson_tol = 1e-12
    momentum_tol = 1e-13
    [boundary.ymin]
    type = "slip"
    [boundary.ymax]
    type = "slip"
    [checkpoint]
    every_steps = 20
    [output]
    every_steps = 20
    [bubbles]
    enabled = true
    coupling = "two-way"
    seed = 3
    [[bubbles.inject]]
    position = [0.005, 0.005, 0.001]
    diameter = 4e-4
    count = 16
    interval = 0.0015
    spread = 0.0045
""")


def _case(tmp_path, text, name):
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    return f


def _run(case, out, *extra, ranks=1):
    cmd = [sys.executable, "-m", "ufvm", "run", str(case), "--out", str(out), "-q", *extra]
    if ranks > 1:
        cmd = [_mpiexec(), "-n", str(ranks), *cmd]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=ENV)
    return p


def _summary(out):
    return json.loads((Path(out) / "summary.json").read_text())


def _final(out):
    st, _ = checkpoint.read(checkpoint.latest(Path(out) / "checkpoints"))
    return st


def _assert_same_state(a, b, tol=TOL):
    for k in ("u", "p", "uN"):
        x, y = np.asarray(a["flow"][k]), np.asarray(b["flow"][k])
        assert np.abs(x - y).max() <= tol * np.abs(x).max(), (k, np.abs(x - y).max() / np.abs(x).max())
    if "bubbles" in a:
        ba, bb = a["bubbles"], b["bubbles"]
        assert np.array_equal(ba["id"], bb["id"]) and np.array_equal(ba["status"], bb["status"])
        assert np.array_equal(ba["cell"], bb["cell"])
        assert np.abs(ba["x"] - bb["x"]).max() <= tol * 0.01
        assert np.abs(ba["u"] - bb["u"]).max() <= tol * max(np.abs(ba["u"]).max(), 1e-30)


def test_taylor_green_on_two_ranks_equals_serial_with_a_pvtu_series(tmp_path):
    pv = pytest.importorskip("pyvista")
    case = _case(tmp_path, TG, "tg")
    s, p = _run(case, tmp_path / "s"), _run(case, tmp_path / "p", ranks=2)
    assert s.returncode == 0 and p.returncode == 0, p.stderr[-3000:]
    a, b = _summary(tmp_path / "s"), _summary(tmp_path / "p")
    assert b["ranks"] == 2 and b["status"] == "ok" and b["steps"] == a["steps"] == 20
    assert abs(a["kinetic_energy"] - b["kinetic_energy"]) <= 1e-12 * a["kinetic_energy"]
    assert b["poisson_iterations_mean"] == a["poisson_iterations_mean"]
    _assert_same_state(_final(tmp_path / "s"), _final(tmp_path / "p"))
    log = (tmp_path / "p" / "ufvm.log").read_text()
    assert "edge cut" in log and "halo" in log  # the partition statistics line
    # the series: one .pvtu per output (pieces per rank), opened by pyvista as the whole mesh
    pvd = (tmp_path / "p" / "fields.pvd").read_text()
    assert pvd.count(".pvtu") == 3  # steps 0, 10, 20
    g = pv.read(tmp_path / "p" / "vtk" / "fields_00000020.pvtu")
    ser = pv.read(tmp_path / "s" / "vtk" / "fields_00000020.vtu")
    assert g.n_cells == ser.n_cells == 256
    order = np.argsort(np.asarray(g.cell_data["global_cell_id"]))
    u = np.asarray(g.cell_data["velocity"])[order]
    us = np.asarray(ser.cell_data["velocity"])
    assert np.abs(u - us).max() <= TOL * np.abs(us).max()


@pytest.mark.parametrize("coupling", ["two-way", "volumetric"])
def test_coupled_bubbles_crossing_the_partition_equal_serial(tmp_path, coupling):
    case = _case(tmp_path, BUB, "bub")
    s = _run(case, tmp_path / "s", "--set", f"bubbles.coupling={coupling}")
    p = _run(case, tmp_path / "p", "--set", f"bubbles.coupling={coupling}", ranks=2)
    assert s.returncode == 0 and p.returncode == 0, p.stderr[-3000:]
    a, b = _summary(tmp_path / "s"), _summary(tmp_path / "p")
    part = b["partition"]
    assert part["bubbles_migrated"] >= 5, part  # they crossed between the ranks
    assert 1 <= part["deepest_halo_layer_of_a_bubble"] <= part["halo_layers"] - 2, part  # exact fields there
    assert a["bubbles"]["counts"]["wrapped"] >= 1 and b["bubbles"]["counts"] == a["bubbles"]["counts"]
    assert b["bubbles"]["n"] == a["bubbles"]["n"] == 16
    _assert_same_state(_final(tmp_path / "s"), _final(tmp_path / "p"))
    # the bubble series: the whole cloud as one .vtp per output (pyvista cannot read .pvtp), as serially
    pv = pytest.importorskip("pyvista")
    got = pv.read(tmp_path / "p" / "vtk" / "bubbles_00000040.vtp")
    want = pv.read(tmp_path / "s" / "vtk" / "bubbles_00000040.vtp")
    assert got.n_points == want.n_points == 16 and (tmp_path / "p" / "bubbles.pvd").read_text().count(".vtp") == 3
    assert np.array_equal(np.asarray(got.point_data["id"]), np.asarray(want.point_data["id"]))
    assert np.array_equal(np.asarray(got.point_data["cell"]), np.asarray(want.point_data["cell"]))
    assert np.abs(np.asarray(got.points) - np.asarray(want.points)).max() <= 1e-12
    # the momentum budget closes on two ranks as it does serially
    assert b["momentum_budget"]["relative_residual"] <= max(10 * a["momentum_budget"]["relative_residual"], 1e-11)


def test_restart_across_rank_counts(tmp_path):
    """A serial checkpoint continued on two ranks, and a two-rank checkpoint continued
    serially, both end where the uninterrupted serial run ends (bubbles included)."""
    case = _case(tmp_path, BUB, "bub")
    ref = _run(case, tmp_path / "ref")
    half = ["--set", "time.end=0.02"]
    s1 = _run(case, tmp_path / "s1", *half)
    p1 = _run(case, tmp_path / "p1", *half, ranks=2)
    assert ref.returncode == 0 and s1.returncode == 0 and p1.returncode == 0, p1.stderr[-3000:]
    ck_s = checkpoint.latest(tmp_path / "s1" / "checkpoints")
    ck_p = checkpoint.latest(tmp_path / "p1" / "checkpoints")
    _assert_same_state(checkpoint.read(ck_s)[0], checkpoint.read(ck_p)[0])
    on2 = _run(case, tmp_path / "on2", "--restart", str(ck_s), ranks=2)
    on1 = _run(case, tmp_path / "on1", "--restart", str(ck_p))
    assert on2.returncode == 0 and on1.returncode == 0, on2.stderr[-3000:] + on1.stderr[-3000:]
    want = _final(tmp_path / "ref")
    for d in ("on2", "on1"):
        assert _summary(tmp_path / d)["steps"] == 40
        _assert_same_state(want, _final(tmp_path / d))


def test_rankine_case_on_two_ranks_equals_serial(tmp_path):
    case = ROOT / "cases" / "rankine" / "case.toml"
    few = ["--set", "time.end=2.173913043478261e-04"]  # 10 of its 23 steps
    s, p = _run(case, tmp_path / "s", *few), _run(case, tmp_path / "p", *few, ranks=2)
    assert s.returncode == 0 and p.returncode == 0, p.stderr[-3000:]
    a, b = _summary(tmp_path / "s"), _summary(tmp_path / "p")
    assert a["steps"] == b["steps"] == 10 and b["cells"] == a["cells"]
    assert abs(a["kinetic_energy"] - b["kinetic_energy"]) <= 1e-12 * a["kinetic_energy"]
    _assert_same_state(_final(tmp_path / "s"), _final(tmp_path / "p"))


def test_a_diverging_run_stops_every_rank_with_the_serial_error(tmp_path):
    """A Courant number far above the monitor's limit: both ranks stop after the same step
    with the serial exit code and message (the cell named by its global id), the last good
    state is written once, and it restarts serially."""
    case = _case(tmp_path, TG.replace("dt = 2e-3", "dt = 2e-1").replace("end = 0.04", "end = 4.0"), "tg")
    s, p = _run(case, tmp_path / "s"), _run(case, tmp_path / "p", ranks=2)
    assert s.returncode == p.returncode == 5, (s.stderr[-2000:], p.stderr[-2000:])
    a, b = _summary(tmp_path / "s"), _summary(tmp_path / "p")
    assert a["status"] == b["status"] == "diverged" and a["steps"] == b["steps"]
    assert a["error"]["type"] == b["error"]["type"] == "CFLError"
    assert abs(a["error"]["value"] - b["error"]["value"]) <= 1e-9 * a["error"]["value"]
    last = Path(b["last_good_checkpoint"])
    assert last.is_file() and p.stderr.count("ufvm: divergence") == 1
    _assert_same_state(checkpoint.read(Path(a["last_good_checkpoint"]))[0], checkpoint.read(last)[0])


def test_an_analytic_flow_case_is_refused_on_every_rank(tmp_path):
    case = ROOT / "cases" / "gaussian_direct" / "case.toml"
    p = _run(case, tmp_path / "p", ranks=2)
    assert p.returncode == 7 and "no mesh to partition" in p.stderr, p.stderr[-2000:]


def test_sigterm_stops_both_ranks_after_the_same_step_and_the_run_resumes(tmp_path):
    """SIGTERM to mpiexec (which forwards it to every rank): the ranks agree on the stop, write
    one checkpoint and exit with the serial code (143, summary "interrupted"); the checkpoint
    continues the run serially."""
    import signal
    import time

    case = _case(tmp_path, BUB.replace("end = 0.04", "end = 5.0"), "bub")
    out = tmp_path / "p"
    cmd = [_mpiexec(), "-n", "2", sys.executable, "-m", "ufvm", "run", str(case), "--out", str(out), "-q"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        t0 = time.time()
        while not (out / "fields.pvd").is_file() and time.time() - t0 < 300:  # stepping has begun
            time.sleep(0.2)
        time.sleep(2.0)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, err[-3000:]
    s = _summary(out)
    assert s["status"] == "interrupted" and 0 < s["steps"] < 5000 and err.count("ufvm: interrupted") == 1
    ck = checkpoint.latest(out / "checkpoints")
    assert ck is not None and checkpoint.read(ck)[1]["step"] == s["steps"]
    r = _run(case, tmp_path / "s", "--restart", str(ck), "--set", f"time.end={(s['steps'] + 3) * 1e-3}")
    assert r.returncode == 0, r.stderr[-2000:]
    assert _summary(tmp_path / "s")["steps"] == s["steps"] + 3
