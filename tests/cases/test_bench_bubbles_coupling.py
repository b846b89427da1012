"""benchmarks/bench_bubbles.py --coupling pieces on a tiny mesh (< 10 s): every timed part of a
coupling evaluation runs, the fused pass's stages stop where they say, and the A/B summary."""

import json

import numpy as np
import pytest


@pytest.fixture(scope="module")
def setup():
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.coupling.modes import make_coupling
    from ufvm.mesh.generate import box

    m = box(10, 10, 4, periodic="z", kind="hex", hi=(1.0, 1.0, 0.4))
    rng = np.random.default_rng(2)
    x = rng.uniform(0.1, 0.9, (40, 3)) * np.array([1.0, 1.0, 0.4])
    c = BubbleCloud.create(x, d=0.02, ids=np.arange(40))
    c.set_force_avg(rng.normal(size=(40, 5, 3)) * 1e-6)
    return m, c, make_coupling("volumetric", m)


def test_every_part_runs_and_the_stages_stop(setup):
    from benchmarks import bench_bubbles as BB

    m, c, mode = setup
    start = (c.id.copy(), c.x - 0.01)
    fns = BB._coupling_part_fns(mode, c, start)
    for tag in ("force", "theta"):
        assert f"{tag}: fused to scatter into cells" in fns and f"{tag}: weights() + scatter" in fns
    res = {k: f() for k, f in fns.items()}
    out = mode.evaluate(c, start=start)
    # the last stage is the force scatter the mode divides by V; earlier stages scatter nothing
    full, mass, m1 = res["force: fused to scatter into cells"]
    assert np.array_equal(full / m.cell_volume[:, None], out.f)
    assert np.all(mass > 0) and np.all(np.isfinite(m1))
    for up in ("ball query", "A.9 weights + A.10 mass", "normalise, m1, images merged"):
        assert not res[f"force: fused to {up}"][0].any()
    assert np.array_equal(res["Theta_l: weights() + theta_from"], out.theta)
    (wb, wm, cb, cm), _ = BB._timed(fns["mid_positions"], 3)
    assert 0 < wb <= wm and 0 <= cb <= cm


def test_summary_table(tmp_path):
    from benchmarks import bench_bubbles as BB

    paths = []
    for side, t in (("before", 4.0), ("after", 1.0)):
        rows = [{"coupling": "two-way", "bubbles": 10, "part": "loop", "coupling_us_per_bubble_step": 2 * t,
                 "bubbles_us_per_bubble_step": 1.0, "load_average_1min": 3.0},
                {"coupling": "two-way", "bubbles": 10, "part": "evaluate", "wall_best_us_per_bubble": t,
                 "wall_median_us_per_bubble": t + 1, "cpu_best_us_per_bubble": t, "cpu_median_us_per_bubble": t}]
        p = tmp_path / f"{side}.json"
        p.write_text(json.dumps({"meta": {"label": f"{side} rep 1"}, "rows": rows}))
        paths.append(p)
    tab = BB.coupling_summary(paths)
    assert "| two-way | 10 | 8.00 / 8.00 | 2.00 / 2.00 |" in tab
    assert "| two-way | 10 | evaluate | 4.000 / 5.000 | 1.000 / 2.000 | 4.000 / 4.000 | 1.000 / 1.000 | 4.00x |" in tab
