"""Bubble fields sampled locally (ufvm/bubbles/local_fields.py): LocalLevel rows equal the
dense interp_fields() + set_level rows BITWISE (tolerance zero: assert_array_equal) on hex,
prism and tet meshes; a level stays valid after the solver moves on (FlowSolver rebinds its
arrays); coupled runs give the same bubble trajectories with local and dense levels, bitwise."""

import numpy as np
import pytest

from ufvm.bubbles.interp import FIELD_NAMES, DenseLevel, MeshFieldSampler
from ufvm.bubbles.local_fields import LocalLevel, einsum_order
from ufvm.case.loader import validate_dict
from ufvm.flow import FlowSolver
from ufvm.loop import Simulation
from ufvm.mesh.generate import box


def _init(x):
    u = np.stack([np.sin(np.pi * x[:, 0]) * np.cos(np.pi * x[:, 1]),
                  -np.cos(np.pi * x[:, 0]) * np.sin(np.pi * x[:, 1]),
                  0.3 * np.sin(4 * np.pi * x[:, 2]) * x[:, 0]], 1)
    return u, None


BCS = {
    "closed": {"xmin": "wall", "xmax": {"type": "slip"}, "ymin": "wall",
               "ymax": {"type": "moving_wall", "velocity": [1.0, 0.0, 0.2]}},
    "channel": {"xmin": {"type": "velocity_inlet", "profile": "expression", "expression": "4*y*(1-y)"},
                "xmax": {"type": "convective_outlet"}, "ymin": "wall", "ymax": "wall"},
}


def _solver(kind, bcs="closed", n=6):
    m = box(n, n, 3, (0, 0, 0), (1, 1, 0.5), periodic="z", kind=kind, jitter=0.15)
    s = FlowSolver(m, 1.0, 0.01, BCS[bcs])
    s.set_initial(_init)
    return s


def _dense(s):
    fl = s.interp_fields()
    grads = {"u": fl["grad_u"], **{k: fl["grad_" + k] for k in FIELD_NAMES[1:]}}
    return DenseLevel.from_fields(s.mesh.n_cells, {k: fl[k] for k in FIELD_NAMES}, grads)


@pytest.mark.parametrize("kind", ["hex", "prism", "tet"])
def test_rows_bitwise_equal_to_interp_fields(kind):
    s = _solver(kind)
    first = LocalLevel.from_solver(s)  # t = 0: no dt yet, Du/Dt = (grad u) u
    V0, G0 = _dense(s).dense()
    for _ in range(3):
        s.step(0.01)
    assert np.abs(s.ub).max() > 0.5 and s.last_dt == 0.01
    lv = LocalLevel.from_solver(s)
    V, G = _dense(s).dense()
    assert np.abs(V[:, 6:9]).max() > 1.0 and np.abs(G[:, 3:12]).max() > 1.0  # non-trivial fields
    rng = np.random.default_rng(1)
    cells = rng.choice(s.mesh.n_cells, 12, replace=False)
    v, g = lv.rows(cells)
    np.testing.assert_array_equal(v, V[cells])
    np.testing.assert_array_equal(g, G[cells])
    # local: the rows asked for, ring 1 only at them and their face neighbours
    assert lv.n_computed == 12
    nbrs = {int(o) for c in cells for o in s.mesh.cell_cell_idx[s.mesh.cell_cell_ptr[c]:s.mesh.cell_cell_ptr[c + 1]]}
    assert lv.n_a == len(nbrs | {int(c) for c in cells})
    # asking again computes nothing; more cells extend the storage
    assert lv.ensure(cells) == 0
    more = rng.choice(s.mesh.n_cells, 40)
    v2, g2 = lv.rows(more)
    np.testing.assert_array_equal(v2, V[more])
    np.testing.assert_array_equal(g2, G[more])
    vd, gd = lv.dense()
    np.testing.assert_array_equal(vd, V)
    np.testing.assert_array_equal(gd, G)
    # the t = 0 level, filled only now, after three steps: still the t = 0 fields
    vd0, gd0 = first.dense()
    np.testing.assert_array_equal(vd0, V0)
    np.testing.assert_array_equal(gd0, G0)


def test_parallel_fill_bitwise(monkeypatch):
    """Above PARALLEL_CELLS new cells the fill kernels run over threads: same rows."""
    import numba

    import ufvm.bubbles.local_fields as LF

    monkeypatch.setattr(LF, "PARALLEL_CELLS", 200)
    s = _solver("tet", n=8)
    assert s.mesh.n_cells >= LF.PARALLEL_CELLS
    s.step(0.01)
    V, G = _dense(s).dense()
    old = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        vd, gd = LocalLevel.from_solver(s).dense()
    finally:
        numba.set_num_threads(old)
    np.testing.assert_array_equal(vd, V)
    np.testing.assert_array_equal(gd, G)


def test_einsum_order_probe_matches_numpy():
    rng = np.random.default_rng(7)
    G = rng.normal(size=(20000, 3, 3))
    u = rng.normal(size=(20000, 3))
    p = [G[:, :, j] * u[:, None, j] for j in range(3)]
    ref = (p[0] + p[2]) + p[1] if einsum_order() == 1 else (p[0] + p[1]) + p[2]
    np.testing.assert_array_equal(np.einsum("cij,cj->ci", G, u), ref)


@pytest.mark.parametrize("bcs", ["closed", "channel"])
def test_level_survives_solver_steps(bcs):
    """A level keeps references to the solver's arrays; FlowSolver.step rebinds them (never
    writes into them), so a level filled after later steps still gives its own time's rows."""
    s = _solver("prism", bcs)
    s.step(0.01)
    lv = LocalLevel.from_solver(s)
    saved = {k: np.array(getattr(s, k), copy=True) for k in ("u", "u_prev", "grad_p", "ub")}
    V, G = _dense(s).dense()
    for _ in range(3):
        s.step(0.01)
    for k, a in saved.items():
        np.testing.assert_array_equal(getattr(lv, k), a, err_msg=k)
    assert not np.array_equal(s.u, saved["u"])
    vd, gd = lv.dense()
    np.testing.assert_array_equal(vd, V)
    np.testing.assert_array_equal(gd, G)


@pytest.mark.parametrize("method", ["linear", "gaussian"])
def test_sampler_local_equals_dense(method):
    s = _solver("tet")
    s.step(0.01)
    la, da = LocalLevel.from_solver(s), _dense(s)
    s.step(0.01)
    lb, db = LocalLevel.from_solver(s), _dense(s)
    rng = np.random.default_rng(3)
    x = rng.uniform([0.05, 0.05, 0.0], [0.95, 0.95, 0.5], (30, 3))
    out = {}
    for name, (a, b) in {"local": (la, lb), "dense": (da, db)}.items():
        sm = MeshFieldSampler(s.mesh, method=method, sigma=0.15)
        sm.set_level("a", 0.01, a)
        sm.set_level("b", 0.02, b)
        out[name] = np.concatenate([sm.sample(x, t) for t in (0.01, 0.013, 0.02, 0.025)])
    np.testing.assert_array_equal(out["local"], out["dense"])
    if method == "linear":
        assert la.n_computed <= 30 < s.mesh.n_cells


RC = 0.01145


def _case(coupling, kind="hex", end=0.0032):
    raw = {
        "case": {"name": "local_fields"},
        "mesh": {"generator": "box", "params": {"nx": 10, "ny": 10, "nz": 2, "lo": [-3.5 * RC, -3.5 * RC, 0.0],
                                                  "hi": [3.5 * RC, 3.5 * RC, 0.4 * RC], "periodic": "z",
                                                  "kind": kind}},
        "initial": {"type": "gaussian", "params": {"gamma": 0.04, "r_c": RC, "eta_1": 1.27, "sense": "clockwise"}},
        "boundary": {p: {"type": "wall"} for p in ("xmin", "xmax", "ymin", "ymax")},
        "time": {"dt": 4e-4, "end": end},
        "solver": {"poisson_tol": 1e-10},
        "bubbles": {"enabled": True, "coupling": coupling, "adaptive": True, "kernel_width": 1.0,
                    "inject": [{"position": [RC, 0.0, 0.2 * RC], "diameter": 1.1e-3, "count": 3, "interval": 4e-4,
                                "spread": 0.3 * RC},
                               {"position": [-0.5 * RC, 0.3 * RC, 0.1 * RC], "diameter": 0.9e-3, "time": 0.001}]},
        "output": {"vtk": False},
    }
    return validate_dict(raw)


def _run(case, levels, steps=8):
    sim = Simulation(case, bubble_levels=levels)
    xs = []
    for _ in range(steps):
        sim.step(4e-4)
        xs.append(np.concatenate([sim.cloud.x, sim.cloud.u], axis=1))
    return sim, xs


@pytest.mark.parametrize("coupling,kind", [("one-way", "hex"), ("one-way", "tet"), ("volumetric", "prism"),
                                           ("two-way", "hex")])
def test_coupled_trajectories_identical(coupling, kind):
    case = _case(coupling, kind)
    sl, xl = _run(case, "local")
    sd, xd = _run(case, "dense")
    assert sl.cloud.n == sd.cloud.n == 4
    for a, b in zip(xl, xd):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sl.solver.u, sd.solver.u)
    assert np.ptp(sl.cloud.x[:, 1]) > 0  # the bubbles moved apart
    # the local levels computed a few cells only
    for _, lvl in sl.sampler.levels.values():
        assert lvl.kind == "local" and lvl.n_computed < sl.mesh.n_cells // 4


def test_restart_from_dense_checkpoint_state():
    """A state written by a dense-level run (the checkpoint layout before local levels)
    restores into a local-level run and continues bitwise like the dense run."""
    case = _case("volumetric", "hex")
    sd, _ = _run(case, "dense", steps=4)
    st = sd.state()
    sl = Simulation(case)
    sl.set_state(st)
    assert sl.sampler.levels["a"][1].kind == "dense"
    for _ in range(3):
        sd.step(4e-4)
        sl.step(4e-4)
        np.testing.assert_array_equal(sl.cloud.x, sd.cloud.x)
    # local state round trip: same object for level b and the previous level
    st2 = sl.state()
    s3 = Simulation(case)
    s3.set_state(st2)
    assert s3._level_prev[1] is s3.sampler.levels["b"][1]
    for _ in range(2):
        sl.step(4e-4)
        s3.step(4e-4)
        np.testing.assert_array_equal(s3.cloud.x, sl.cloud.x)


def test_bad_level_option():
    with pytest.raises(ValueError, match="bubble_levels"):
        Simulation(_case("one-way"), bubble_levels="sparse")


def test_parallel_interpolation_kernel(monkeypatch):
    """Above PARALLEL_MIN bubbles the slot interpolation runs over threads: same values."""
    import ufvm.bubbles.interp as I

    s = _solver("hex")
    s.step(0.01)
    lv = LocalLevel.from_solver(s)
    rng = np.random.default_rng(5)
    x = rng.uniform([0.05, 0.05, 0.0], [0.95, 0.95, 0.5], (50, 3))
    sm = MeshFieldSampler(s.mesh)
    cells, xm, _ = sm.tracker.locate(x)
    ser = I.interp_linear_level(lv, sm.centroid, cells, xm)
    monkeypatch.setattr(I, "PARALLEL_MIN", 1)
    par = I.interp_linear_level(LocalLevel.from_solver(s), sm.centroid, cells, xm)
    np.testing.assert_array_equal(par, ser)
    V, G = _dense(s).dense()
    np.testing.assert_array_equal(ser, I.interp_linear(V, G, sm.centroid, cells, xm))
