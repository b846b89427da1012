"""benchmarks/pareto_rankine.py and benchmarks/pareto_settling.py on tiny inputs (< 60 s), and the
partial REPORT.md update of benchmarks/run_all.py (--only a subset keeps the other sections)."""

import csv
from pathlib import Path

import numpy as np
import pytest

from _cases import check_png

QUIET = lambda *a, **k: None  # noqa: E731


def read_csv(path: Path) -> list[dict]:
    lines = path.read_text().splitlines()
    assert lines[0].startswith("# command: ") and any(ln.startswith("# load_start: ") for ln in lines[:8])
    return list(csv.DictReader([ln for ln in lines if not ln.startswith("#")]))


def test_rankine_error_falls_with_mesh(tmp_path):
    from benchmarks import pareto_rankine as PR

    md, summ = PR.run(tmp_path, levels=("tiny", "small"), cfls=(2.0,), t_end=1e-4, with_openfoam=False,
                      work=tmp_path / "work", log=QUIET)
    rows = read_csv(tmp_path / "pareto_rankine.csv")
    assert {"code", "level", "cells", "cfl", "dt", "steps", "l2_error", "wall_s", "setup_s", "load"} <= set(rows[0])
    err = {r["level"]: float(r["l2_error"]) for r in rows if r["code"] == "ufvm"}
    assert 0 < err["small"] < 0.75 * err["tiny"] < 0.1  # first order or better in h (h halves)
    check_png(tmp_path / "pareto_rankine.png", (660, 900))  # 7.5 x 5.5 in at 120 dpi
    cheap = {c["error_below"]: c for c in summ["cheapest"]}
    assert cheap[max(cheap)]["ufvm"] != "none" and "Cheapest setting" in md


def test_rankine_icofoam_matches_ufvm(tmp_path):
    from benchmarks import pareto_rankine as PR
    from benchmarks.openfoam import icofoam

    if not icofoam.available():
        pytest.skip("OpenFOAM not installed (benchmarks/openfoam/install.sh)")
    rows = PR.sweep(("tiny",), (2.0,), 1e-4, tmp_path, with_openfoam=True, log=QUIET)
    by = {r["code"]: r for r in rows}
    assert "error" not in by["icoFoam"], by["icoFoam"].get("error")
    # same mesh, dt and error definition: the two codes agree to a few per cent (measured: 4 %)
    assert by["icoFoam"]["l2_error"] == pytest.approx(by["ufvm"]["l2_error"], rel=0.25)


def test_settling_analytic_and_ns(tmp_path):
    from benchmarks import pareto_settling as PS

    cfg = dict(analytic=[("rk3", None, 0.3), ("rk3", None, 0.8), ("rk3", 5e-4, 0.8)], ns=[("16x1", None)],
               ns_t_end=0.05, ns_t_avg=(0.03, 0.05))
    md, summ = PS.run(tmp_path, cfg=cfg, log=QUIET)
    rows = read_csv(tmp_path / "pareto_settling.csv")
    assert {"family", "setting", "integrator", "dt_b", "t_end", "mesh", "cells", "wall_s", "err_r", "err_theta",
            "err_dist", "load"} <= set(rows[0])
    an = {(r["dt_b"], float(r["t_end"])): r for r in rows if r["family"] == "analytic"}
    e03, e08 = float(an[("adaptive", 0.3)]["err_r"]), float(an[("adaptive", 0.8)]["err_r"])
    assert e08 < 0.1 * e03 and e03 < 0.1  # the release transient decays with T
    # the settled point is a fixed point of the RK step: fixed and adaptive dt_b end at the same place
    assert abs(float(an[("0.0005", 0.8)]["err_r"]) - e08) < 1e-6
    ns = [r for r in rows if r["family"] == "NS one-way"]
    assert len(ns) == 1 and int(ns[0]["cells"]) == 256 and np.isfinite(float(ns[0]["err_r"]))
    check_png(tmp_path / "pareto_settling.png", (624, 1440))  # 12 x 5.2 in at 120 dpi
    assert any(c["analytic"] != "none" for c in summ["cheapest"]) and "NS one-way" in md


def test_run_all_partial_report_keeps_other_sections(tmp_path):
    from benchmarks import run_all as ra

    ctx = ra.Ctx()
    ctx.out, ctx.summary, ctx.quick, ctx.threads = tmp_path, {}, True, 1
    head = {"quick": False, "started_utc": "2026-01-01 00:00:00", "finished_utc": "2026-01-01 00:01:00", "commit": "abc",
            "ufvm_modified_vs_commit": False, "machine": "m", "cpu_count": 2, "python": "3", "numba_threads": 1,
            "numba_threads_max": 2, "load_start": (1.0, 1.0, 1.0), "load_end": (1.0, 1.0, 1.0), "command": "full"}
    ra.write_report(ctx, head, {"tg": "TG BODY", "scene": "SCENE BODY"}, {"tg": (1.0, 1.0, 1.0), "scene": (1.0, 1.0, 1.0)})
    ctx.summary = {}
    h2 = dict(head, commit="def", command="python benchmarks/run_all.py --only pareto_rankine")
    for _ in range(2):  # a second partial run replaces its note and its section, it does not pile up
        ra.merge_report(ctx, h2, {"pareto_rankine": "RANKINE BODY"}, {"pareto_rankine": (2.0, 1.0, 1.0)})
    rep = (tmp_path / "REPORT.md").read_text()
    assert "TG BODY" in rep and "SCENE BODY" in rep and rep.count("RANKINE BODY") == 1
    assert rep.count("* re-run ") == 1 and "commit `def`" in rep and "commit `abc`" in rep
    heads = [ln for ln in rep.splitlines() if ln.startswith("## ")]
    assert heads == ["## Goals", f"## {ra.TITLES['tg']}", f"## {ra.TITLES['scene']}", f"## {ra.TITLES['pareto_rankine']}"]
