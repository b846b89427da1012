"""Smoke test of benchmarks/run_all.py pieces (< 30 s): report writing, bytes model, failure
classification, Poisson wrapper, bubble-cost helper, on tiny meshes."""

import numpy as np
import pytest


@pytest.fixture(scope="module")
def ra():
    from benchmarks import run_all

    return run_all


def test_helpers_and_report(ra, tmp_path):
    assert ra.md_table([{"a": 1, "b": 0.123456}], ["a", "b"]).splitlines()[2] == "| 1 | 0.1235 |"
    ctx = ra.Ctx()
    ctx.out, ctx.summary, ctx.quick, ctx.threads = tmp_path, {}, True, 1
    head = {"quick": True, "started_utc": "x", "finished_utc": "y", "commit": "abc", "ufvm_modified_vs_commit": False,
            "machine": "m", "cpu_count": 2, "python": "3", "numba_threads": 1, "numba_threads_max": 2,
            "load_start": (1.0, 1.0, 1.0), "load_end": (1.0, 1.0, 1.0)}
    ra.write_report(ctx, head, {"tg": "text"}, {"tg": (1.0, 1.0, 1.0)})
    rep = (tmp_path / "REPORT.md").read_text()
    assert "commit `abc`" in rep and "load average" in rep and "text" in rep


def test_tg_pieces(ra):
    from ufvm.flow.verification import tg_mesh

    m = tg_mesh(8, "hex")
    s = ra.tg_solver(m, 0.01)
    infos = ra.record_poisson(s)
    i = s.step(0.05)
    assert len(infos) == 1 and infos[0].iterations == i.poisson_iterations
    assert 0 < ra.conv_factor(infos[0]) < 1
    b = ra.bytes_model(s, i, i.poisson_iterations)
    assert all(v > 0 for v in b.values()) and b["total"] == pytest.approx(sum(b[k] for k in ("momentum", "poisson", "gradients", "other")))
    s2 = ra.tg_solver(m, 0.0)
    E0 = s2.kinetic_energy()
    cls, k, _ = ra.classify_run(s2, 0.05, 3, E0)
    assert cls == "stable" and k == 3
    # a blow-up is detected and classified, not a crash
    s3 = ra.tg_solver(m, 0.0)
    s3.u[0, 0] = np.nan
    cls, k, _ = ra.classify_run(s3, 0.05, 2, E0)
    assert cls != "stable"


def test_bubble_cost_and_triad(ra):
    from ufvm.flow.verification import tg_mesh

    m = tg_mesh(8, "hex")
    s = ra.tg_solver(m, 0.01)
    s.step(0.05)
    f, b, dense = ra.bubble_step_cost(m, s, n_bub=2, reps=1)
    assert f > 0 and b > 0 and dense > 0
    assert ra.triad_bandwidth(1, n=200_000, reps=1) > 1e8
