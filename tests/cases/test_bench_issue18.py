"""benchmarks/bench_issue18.py pieces on tiny inputs: the per-setting pairing and ratios, a
ufvm run's record, the peak-memory probe of a fresh process."""

import pytest

from benchmarks import bench_issue18 as B


def test_pairs_best_of_reps_and_ratios():
    rows = []
    for rep, (u1, g, u2, p, um) in enumerate([(2.0, 4.0, 1.5, 5.0, 1.8), (1.0, 5.0, 0.8, 4.0, 0.9)]):
        for code, t in (("ufvm1", u1), ("GAMG", g), ("ufvm2", u2), ("PCG", p), ("ufvm1m", um)):
            rows.append({"setting": "s", "code": code, "cells": 10, "steps": 2, "rep": rep, "us_cs": t, "us_cs_cpu": t,
                         "l2_error_u": 1e-3 if code.startswith("ufvm") else 2e-3, "poisson_share": 0.3, "poisson_its": 5.0})
    rows.append({"setting": "s", "code": "mesh", "cells": 10, "wall_s": 1.0})
    (r,) = B.pairs(rows)
    assert r["ufvm_us_cs"] == 1.0 and r["GAMG_us_cs"] == 4.0 and r["PCG_us_cs"] == 4.0
    assert r["wall_ratio_GAMG"] == pytest.approx(0.25) and r["speedup_2threads"] == pytest.approx(1.25)
    assert r["wall_ratio_GAMG_2th"] == pytest.approx(0.2) and r["err_ratio_GAMG"] == pytest.approx(0.5)
    assert r["wall_ratio_GAMG_matched"] == pytest.approx(0.225)


def test_ufvm_run_record():
    from ufvm.mesh.generate import box

    m = box(8, 8, 1, (0, 0, 0), (6.283185307179586, 6.283185307179586, 0.785), periodic="xyz", kind="hex")
    r = B._ufvm_run(m, 0.05, 2, 1)
    assert r["us_cs"] > 0 and 0 < r["poisson_share"] < 1 and r["l2_error_u"] < 1e-2 and r["poisson_its"] >= 1


def test_peak_memory_probe():
    d = B.peak_memory(6)
    assert d["cells"] == 216 and d["peak_hwm"] >= d["after_setup_rss"] > d["base_rss"] and d["poisson_kB_per_cell"] > 0
