"""The one driver loop (ufvm/driver.py) and its plugins (ufvm/plugins.py), issue #15; and the
application-layer items that came with it (case names, output fields and units, restart
mismatch naming the keys, solver options as case keys, no side effects at import)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from _cases import tiny_case
from ufvm.case.loader import hashed_view, load_case, load_case_text, validate_dict
from ufvm.cli import main
from ufvm.driver import Driver, Plugin
from ufvm.errors import CaseError
from ufvm.loop import Simulation
from ufvm.plugins import BubbleRecorder, Probe, StopWhen

ROOT = Path(__file__).resolve().parents[2]

TINY = tiny_case(bubble=True)  # tests/_cases.py: the 4 x 4 x 1 Taylor-Green box, one bubble


def _case(*over):
    return load_case_text(TINY, overrides=over)


def test_hooks_run_in_order_and_a_plugin_stops_the_loop():
    calls = []

    class Rec(Plugin):
        def start(self, drv):
            calls.append(("start", drv.sim.step_no))

        def before_step(self, drv):
            calls.append(("before", drv.sim.step_no))

        def after_step(self, drv):
            calls.append(("after", drv.sim.step_no))

        def finish(self, drv):
            calls.append(("finish", drv.sim.step_no))

        def close(self, drv):
            calls.append(("close", drv.sim.step_no))

    sim = Simulation(_case())
    drv = Driver(sim, [Rec(), StopWhen(lambda d: d.sim.step_no >= 2, "two steps")]).run()
    assert calls == [("start", 0), ("before", 0), ("after", 1), ("before", 1), ("after", 2), ("finish", 2),
                     ("close", 2)]
    assert drv.stop_reason == "two steps" and sim.step_no == 2


def test_fixed_steps_take_exactly_dt_and_t_end_lands_on_end():
    dt = 0.003 / 7  # a step that does not divide 1 ms: the t_end loop shortens its last step
    sim = Simulation(_case())
    seen = []
    Driver(sim, [Probe(lambda d: d.dt)], n_steps=3, dt=dt).run()
    assert sim.step_no == 3
    sim2 = Simulation(_case("time.end=0.001"))
    dts = Probe(lambda d: d.dt)
    Driver(sim2, [dts], dt=dt).run()
    seen = dts.values
    assert seen[:-1] == [dt, dt] and seen[-1] < dt and sim2.t == pytest.approx(1e-3, rel=1e-14)


def test_the_driver_equals_a_hand_written_loop_bitwise():
    """The loop the case scripts had (sim.step(dt) n times) and the Driver give the same bits."""
    a, b = Simulation(_case()), Simulation(_case())
    for _ in range(4):
        a.step(1e-3)
    rec = BubbleRecorder(n_ids=1)
    Driver(b, [rec], n_steps=4, dt=1e-3).run()
    assert np.array_equal(a.solver.u, b.solver.u) and np.array_equal(a.cloud.x, b.cloud.x)
    assert len(rec.t) == 5 and np.array_equal(rec.x[-1][0], b.cloud.x[0])


def test_the_injection_schedule_is_an_extension_point():
    """injector.place moves each release (the vortex-tube study's core-relative point)."""
    case = _case("bubbles.inject.0.count=3", "bubbles.inject.0.interval=1e-3")
    sim = Simulation(case)
    sim.injector.place = lambda t, inj: [0.002 + t, 0.003, 0.00125]
    Driver(sim, [], n_steps=3, dt=1e-3).run()
    x0 = sim.cloud.x[np.argsort(sim.cloud.id)]
    assert sim.cloud.n == 3 and x0[0, 1] != 0.005  # not the table's position


#: calls that advance a state in time: the flow or a simulation (``X.step(dt)``), or bubbles
#: by one interval (ufvm.bubbles.integrate's ``advance`` / ``advance_analytic``)
_STEPPERS = {"step", "advance", "advance_analytic"}
_LOOPS = ("For", "AsyncFor", "While", "ListComp", "SetComp", "DictComp", "GeneratorExp")


def _time_loops(tree) -> list[str]:
    """``X.step(...)`` calls anywhere, and stepper calls (``_STEPPERS``) inside a loop or a
    comprehension: what a time loop of its own looks like.  A string that is a Python program
    (the code a benchmark hands to ``python -c`` or ``mpiexec``) is searched too."""
    import ast

    def name(call):
        f = call.func
        return f.attr if isinstance(f, ast.Attribute) else (f.id if isinstance(f, ast.Name) else None)

    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "step":
            found.append(f"line {node.lineno}: .step(")
        if type(node).__name__ in _LOOPS:
            for sub in ast.walk(node):
                if isinstance(sub, ast.Call) and name(sub) in _STEPPERS - {"step"}:
                    found.append(f"line {sub.lineno}: {name(sub)}( in a loop")
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and "\n" in node.value:
            try:
                code = ast.parse(node.value)
            except SyntaxError:
                continue
            found += [f"line {node.lineno} (code in a string): {h}" for h in _time_loops(code)]
    return found


def _step_methods_only(tree) -> list[str]:
    """The hits of :func:`_time_loops` that are not inside a method named ``step``: a module of
    one-step adapters (ufvm/stepper.py) has none."""
    import ast

    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef) and node.name == "step":
            inside |= {n.lineno for n in ast.walk(node) if hasattr(n, "lineno")}
    return [h for h in _time_loops(tree) if int(h.split(":")[0].split()[1]) not in inside]


#: the one loop (ufvm/driver.py) and Simulation.step itself (ufvm/loop.py)
LOOP_FILES = {"ufvm/driver.py", "ufvm/loop.py"}
#: one-step adapters the driver loop steps (a bare FlowSolver, a bubble cloud, sims in lockstep):
#: a ``.step(`` call only inside their ``step`` methods
STEP_ADAPTERS = {"ufvm/stepper.py"}
#: files not yet on the driver loop (none now: benchmarks/bench_issue18.py, the last, steps
#: through ufvm.stepper).  The test fails once such a file has no loop, so that its entry goes.
NOT_YET: set[str] = set()
#: files in the numerical core's folders that are searched all the same: runs built on the step,
#: not the step (ufvm/flow/verification.py's exact-solution runs step by the driver loop)
SEARCHED_IN_CORE = {"ufvm/flow/verification.py"}


def test_one_time_loop_in_the_code():
    """The flow is stepped only by the driver (and Simulation.step itself, ufvm/loop.py, which
    also advances its bubbles): no other file of the package, the cases or the benchmarks calls
    ``X.step(`` or advances bubbles interval by interval in a loop; the benchmarks step a bare
    solver or a bubble cloud through ufvm.stepper's one-step adapters.  The numerical core
    (ufvm/flow, fv, bubbles, parallel: the step itself, the bubble integrators and their
    whole-run drivers such as ufvm.bubbles.direct.run_direct) is not searched, but for the runs
    built on the step there (SEARCHED_IN_CORE)."""
    import ast

    found = {}
    files = [*ROOT.glob("ufvm/**/*.py"), *ROOT.glob("cases/**/*.py"), *ROOT.glob("benchmarks/**/*.py")]
    assert any(p.match("benchmarks/run_all.py") for p in files)
    assert SEARCHED_IN_CORE <= {p.relative_to(ROOT).as_posix() for p in files}
    for p in files:
        rel = p.relative_to(ROOT).as_posix()
        if rel.startswith(("ufvm/flow/", "ufvm/parallel/", "ufvm/fv/", "ufvm/bubbles/")) and rel not in SEARCHED_IN_CORE:
            continue
        tree = ast.parse(p.read_text(), filename=rel)
        if rel in STEP_ADAPTERS:
            assert _time_loops(tree), rel  # the search sees the adapters' steps
            assert not _step_methods_only(tree), (rel, _step_methods_only(tree))
            continue
        hits = _time_loops(tree)
        if hits:
            found[rel] = hits
    allowed = LOOP_FILES | NOT_YET
    assert set(found) <= allowed, {k: v for k, v in found.items() if k not in allowed}
    assert set(found) == allowed, (f"no loop found in {sorted(allowed - set(found))}: the search misses the loop, "
                                   "or a NOT_YET file is on the driver loop now (remove it from NOT_YET)")


def test_the_loop_search_sees_the_patterns():
    import ast

    def hits(src):
        return _time_loops(ast.parse(textwrap.dedent(src)))

    assert hits("for k in range(n):\n    sim.step(dt)\n")
    assert hits("infos = [s.step(dt) for _ in range(nst)]\n")
    assert hits("self.solver.step(dt)\n")
    assert hits("while t < t_end:\n    advance_analytic(c, flow, t, t + dt)\n    t += dt\n")
    assert hits("for k in range(10):\n    integrate.advance(c, f, t0 + k, t0 + k + 1)\n")
    assert hits("WORKER = '''\nimport x\nfor _ in range(steps):\n    info = s.step(dt)\n'''\n")
    assert not hits("advance_analytic(c, flow, 0.0, 2.9)\nfor c in cases:\n    run_direct(flow, c, 3.0)\n")
    assert not hits("for name in names:\n    plot(name)\n")
    assert not hits("DOC = '''\nRun: python x.py --steps 5 (s.step(dt) per step\n'''\n")
    adapters = ast.parse(textwrap.dedent("""
        class A:
            def step(self, dt):
                for s in self.sims:
                    s.step(dt)
        def run(a):
            a.step(1.0)
        """))
    assert [h.split(":")[1] for h in _step_methods_only(adapters)] == [" .step("]


def test_the_benchmarks_step_through_the_driver():
    """ufvm.stepper's adapters: a bare solver stepped by the driver equals the hand-written
    loop bitwise; a bubble interval equals the integrator called directly; the timer sees each
    step; Lockstep steps its members in turn."""
    from ufvm.analytic.flows import GaussianVortex
    from ufvm.bubbles.cloud import BubbleCloud
    from ufvm.bubbles.integrate import advance_analytic
    from ufvm.flow import FlowSolver
    from ufvm.mesh.generate import box
    from ufvm.stepper import BubbleStepper, FlowStepper, Lockstep, run_steps

    m = box(6, 6, 1, (0, 0, 0), (2 * np.pi, 2 * np.pi, 1.0), periodic="xyz", kind="hex")
    a, b = (FlowSolver(m, 1.0, 0.01, {}) for _ in range(2))
    for s in (a, b):
        s.set_initial("taylor_green", nu=0.01)
    for _ in range(3):
        a.step(0.1)
    timer = run_steps(FlowStepper(b), 3, 0.1)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.p, b.p) and b.t == a.t
    assert len(timer.wall) == len(timer.cpu) == 3 and all(w > 0 for w in timer.wall)
    assert [i.poisson_iterations for i in timer.infos] and timer.timings()["total"] > 0

    flow = GaussianVortex(gamma0=0.04)
    x0 = np.asarray(flow.point(flow.rc, 0.0))[None]
    c1, c2 = (BubbleCloud.create(x0, flow.velocity(x0), d=900e-6, rho=1.2) for _ in range(2))
    n1 = advance_analytic(c1, flow, 0.0, 0.01, dt_b=1e-4)
    bs = BubbleStepper(c2, flow, dt_b=1e-4)
    run_steps(bs, 1, 0.01)
    assert np.array_equal(c1.x, c2.x) and np.array_equal(n1, bs.last_info) and bs.t == 0.01

    s1, s2 = Simulation(_case()), Simulation(_case())
    lock = Lockstep([s1, s2])
    run_steps(lock, 2, 1e-3)
    assert s1.step_no == s2.step_no == 2 and np.array_equal(s1.solver.u, s2.solver.u) and min(lock.walls) > 0


def test_case_named_after_its_file(tmp_path):
    body = TINY.replace('name = "tiny"\n', "")
    (tmp_path / "vortex_a.toml").write_text(body)
    assert load_case(tmp_path / "vortex_a.toml")["case"]["name"] == "vortex_a"
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "case.toml").write_text(body)
    assert load_case(tmp_path / "folder" / "case.toml")["case"]["name"] == "folder"


def test_output_fields_are_validated():
    with pytest.raises(CaseError, match="did you mean 'velocity'"):
        _case('output.fields=["velocty"]')


def test_void_fraction_omega_z_and_units_in_the_vtu(tmp_path):
    pv = pytest.importorskip("pyvista")
    out = tmp_path / "run"
    rc = main(["run", str(_write(tmp_path, TINY)), "--out", str(out), "-q",
               "--set", 'output.fields=["velocity", "omega_z", "void_fraction"]', "--set", "bubbles.coupling=volumetric"])
    assert rc == 0
    g = pv.read(sorted((out / "vtk").glob("fields_*.vtu"))[-1])
    assert {"velocity", "omega_z", "void_fraction"} <= set(g.cell_data)
    assert list(g.field_data["units"]) == ["velocity [m/s]", "omega_z [1/s]",
                                           "void_fraction [1 (gas volume fraction, 1 - theta_l)]"]
    assert 0 < float(np.max(g.cell_data["void_fraction"])) < 1e-3  # one 100 um bubble


def _write(tmp_path, text, name="tiny.toml"):
    p = tmp_path / "case" / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def test_restart_mismatch_names_the_keys(tmp_path, capsys):
    f = _write(tmp_path, TINY)
    out = tmp_path / "run"
    assert main(["run", str(f), "--out", str(out), "-q"]) == 0
    capsys.readouterr()
    rc = main(["run", str(f), "--restart", str(out), "-q", "--set", "time.dt=2e-3", "--set", "fluid.mu=2e-3"])
    err = capsys.readouterr().err
    assert rc == 6 and "differs in fluid.mu (0.001 vs 0.002), time.dt (0.001 vs 0.002)" in err, err


def test_verbose_and_debug_after_the_verb(tmp_path, capsys):
    f = _write(tmp_path, TINY)
    assert main(["check", str(f), "--no-mesh", "-v"]) == 0
    assert main(["check", str(f), "--no-mesh", "--debug"]) == 0


def test_solver_options_are_case_keys_passed_to_the_solver():
    case = _case('solver.momentum_backend="scipy"', "solver.nonorth_iters=1", "solver.transpose=false")
    sim = Simulation(case)
    assert sim.solver.momentum_backend == "scipy"
    # unset options are not part of the case hash: older cases keep their hash
    assert "momentum_backend" not in hashed_view(_case())["solver"]
    assert hashed_view(case)["solver"]["momentum_backend"] == "scipy"
    with pytest.raises(CaseError, match="did you mean 'neumann'"):
        _case('solver.a6_boundary="neuman"')


def test_importing_ufvm_changes_no_environment():
    code = ("import os; before = dict(os.environ); import ufvm, ufvm.loop, ufvm.study, ufvm.driver; "
            "print(dict(os.environ) == before)")
    env = {k: v for k, v in __import__("os").environ.items() if not k.endswith("_NUM_THREADS")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert r.stdout.strip() == "True", r.stderr


def test_log_has_a_summary_line_and_no_per_step_debug(tmp_path):
    f = _write(tmp_path, TINY)
    out = tmp_path / "run"
    assert main(["run", str(f), "--out", str(out), "-q"]) == 0
    log = (out / "ufvm.log").read_text()
    assert "run finished: 5 steps (5 this call), t = 0.005 s" in log
    assert " step 1 t=" not in log and " step 2 t=" not in log
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 5


PROBE = TINY + textwrap.dedent(
    """
    [[plugins]]
    type = "probe_csv"
    quantities = ["kinetic_energy", "liquid_momentum", "n_bubbles"]
    """
)


def test_case_file_plugins_probe_csv_and_restart(tmp_path):
    f = _write(tmp_path, PROBE)
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", str(f), "--out", str(a), "-q"]) == 0
    rows = (a / "probes.csv").read_text().splitlines()
    assert rows[0] == "step,t,kinetic_energy,Px,Py,Pz,n_bubbles" and len(rows) == 7  # steps 0..5
    s = json.loads((a / "summary.json").read_text())
    assert float(rows[-1].split(",")[2]) == pytest.approx(s["kinetic_energy"], rel=1e-9)
    # stopped at 3 steps, restarted to 5: the same file as the uninterrupted run
    assert main(["run", str(f), "--out", str(b), "-q", "--set", "time.end=0.003"]) == 0
    assert main(["run", str(f), "--out", str(b), "-q", "--restart", str(b)]) == 0
    assert (b / "probes.csv").read_text() == (a / "probes.csv").read_text()


def test_unknown_plugin_is_a_case_error():
    with pytest.raises(CaseError, match="did you mean 'probe_csv'"):
        load_case_text(TINY + '[[plugins]]\ntype = "probe_cvs"\n')


def test_progress_bar_shows_step_dt_and_cfl(monkeypatch, capsys):
    import ufvm.progress as P
    from ufvm.plugins import ProgressBar

    monkeypatch.setattr(P, "interactive", lambda stream=None: True)
    sim = Simulation(_case("time.end=0.003"))
    Driver(sim, [ProgressBar("tiny")]).run()
    err = capsys.readouterr().err.replace("\r", "\n")
    last = [ln for ln in err.splitlines() if "step=" in ln][-1]
    assert "step=3" in last and "dt=0.001" in last and "CFL=" in last and "0.003/0.003" in last
