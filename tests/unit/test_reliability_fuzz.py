"""Fuzz (hypothesis) of what ufvm receives: case files and --set values, and checkpoints.
Whatever the input: a documented exit code, a one-line message ``ufvm: <kind>: ...`` (no
traceback), and no file written outside --out (docs/reliability.md)."""

import contextlib
import json
import os
import random
import signal
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from test_reliability import TINY  # noqa: E402  (tests/ is on sys.path)
from ufvm.cli import main
from ufvm.io import checkpoint

DOCUMENTED = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 143}
LIMIT_S = int(os.environ.get('UFVM_FUZZ_LIMIT_S', 20))  # "nothing hangs": one example (two steps of a 4x4 box) takes well under 1 s


class Hung(BaseException):
    """Raised by SIGALRM: a BaseException, so that no handler of ufvm's can take it."""


@contextlib.contextmanager
def time_limit(seconds: int):
    def handler(signum, frame):
        raise Hung(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, handler)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)

#: keys a received case may set (the mesh's size is left alone: a huge mesh is a cost, not a
#: fault)
KEYS = ["case.name", "case.description", "fluid.rho", "fluid.mu", "physics.gravity", "time.dt",
        "time.end", "time.cfl", "time.adaptive", "time.dt_max", "initial.type", "initial.params",
        "initial.params.U", "initial.params.L", "boundary.xmin.type", "boundary.xmin.velocity",
        "boundary.xmin.expression", "boundary.xmin.profile", "boundary.xmin.mask",
        "boundary.ymax.value", "solver.poisson_tol", "solver.poisson_maxiter", "solver.amg",
        "solver.face_interp", "solver.threads", "flow.mode", "flow.analytic.name", "bubbles.enabled",
        "bubbles.coupling", "bubbles.drag", "bubbles.dt", "bubbles.kernel_width", "bubbles.inject",
        "bubbles.inject.0.position", "bubbles.inject.0.diameter", "bubbles.inject.0.time",
        "bubbles.inject.0.count", "output.every_steps", "output.every_time", "output.fields",
        "output.vtk", "checkpoint.every_steps", "checkpoint.keep", "monitors.cfl_max",
        "monitors.theta_l_min", "mesh.file", "mesh.generator", "mesh.periodic", "nonsense.key",
        "time.edn"]

BUBBLE_TABLE = ('\n[bubbles]\nenabled = true\n[[bubbles.inject]]\nposition = [0.005, 0.005, '
                '0.00125]\ndiameter = 1e-4\n')

scalars = st.one_of(
    st.integers(-10**20, 10**20), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.sampled_from(["", "wall", "slip", "../../../x", "/etc/passwd", "9**9**9", "\"abc\"*3",
                     "sin(t)", "x**99999", "__import__('os')", "expression", "two-way",
                     "taylor_green", "lamb_oseen", "gaussian_box", "box", "..", "a" * 300]),
    st.text(max_size=12))
values = st.one_of(scalars, st.lists(scalars, max_size=4),
                   st.dictionaries(st.sampled_from(["gamma", "U", "L", "r_c", "x"]), scalars,
                                   max_size=2))


def toml_literal(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == float("inf") else
                                     "-inf" if v == float("-inf") else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_literal(x) for x in v) + "]"
    return "{" + ", ".join(f"{k} = {toml_literal(x)}" for k, x in v.items()) + "}"


def snapshot(root: Path) -> set:
    return {p.relative_to(root).as_posix() for p in root.rglob("*")}


def check_outcome(rc, err: str, root: Path, before: set, out: Path, allowed=DOCUMENTED):
    event(f"exit {rc}")
    assert rc in allowed, (rc, err)
    if rc != 0:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ufvm: ") and "Traceback" not in err, err
    outside = {p for p in snapshot(root) - before
               if not (root / p).resolve().is_relative_to(out.resolve())}
    assert not outside, outside


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(sets=st.lists(st.tuples(st.sampled_from(KEYS), values), max_size=4),
       bubbles=st.booleans(), garble=st.one_of(st.none(), st.integers(0, len(TINY) - 1)),
       junk=st.sampled_from(["", "=", "[", "\x00", "]]", "\"", "\\u00"]))
def test_fuzz_case_files_and_overrides(sets, bubbles, garble, junk, capsys):
    root = Path(tempfile.mkdtemp(prefix="ufvm-fuzz-"))
    cwd = os.getcwd()
    os.chdir(root)
    try:
        text = TINY + (BUBBLE_TABLE if bubbles else "")
        if garble is not None:
            text = text[:garble] + junk + text[garble:]
        case = root / "case.toml"
        case.write_text(text)
        out = root / "out"
        before = snapshot(root)
        argv = ["run", str(case), "--out", str(out), "-q"]
        for k, v in sets:
            argv += ["--set", f"{k}={toml_literal(v)}"]
        argv += ["--set", "time.max_steps=2"]  # bounded cost, whatever the fuzz set
        try:
            with time_limit(LIMIT_S):
                rc = main(argv)
        except Hung as e:
            raise AssertionError(f"{e}: ufvm {' '.join(argv)} with {case.read_text()!r}") from None
        _, err = capsys.readouterr()
        check_outcome(rc, err, root, before, out)
        try:
            with time_limit(LIMIT_S):
                rc = main(["check", str(case), *argv[5:]])
        except Hung as e:
            raise AssertionError(f"{e}: ufvm check {' '.join(argv[5:])}") from None
        _, err = capsys.readouterr()
        check_outcome(rc, err, root, before, out)
    finally:
        os.chdir(cwd)


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory):
    d = tmp_path_factory.mktemp("ck")
    case = d / "tiny.toml"
    case.write_text(TINY)
    assert main(["run", str(case), "--out", str(d / "run"), "-q"]) == 0
    return case, checkpoint.latest(d / "run" / "checkpoints")


arrays = st.one_of(
    st.builds(lambda n, k: np.zeros((n,) * k), st.integers(0, 20), st.integers(0, 3)),
    st.builds(lambda n: np.full(n, np.nan), st.integers(0, 40)),
    st.builds(lambda n: np.arange(n, dtype=np.int8), st.integers(0, 40)),
    st.builds(lambda b: np.frombuffer(b, np.uint8), st.binary(max_size=30)),
    st.just(np.array("text")), st.just(np.array([True, False])))


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(op=st.sampled_from(["drop", "replace", "add", "meta", "bytes", "truncate"]),
       pick=st.integers(0, 10**6), arr=arrays,
       meta=st.dictionaries(st.sampled_from(["step", "time", "case_hash", "x"]), scalars,
                            max_size=4),
       seed=st.integers(0, 2**32 - 1))
def test_fuzz_checkpoints(good_checkpoint, op, pick, arr, meta, seed, capsys):
    case, ck = good_checkpoint
    root = Path(tempfile.mkdtemp(prefix="ufvm-fuzzck-"))
    raw = ck.read_bytes()
    state, m = checkpoint.read(ck)
    flat = checkpoint._flatten(state)
    keys = sorted(flat)
    r = random.Random(seed)
    if op == "bytes":
        b = bytearray(raw)
        for _ in range(1 + pick % 4):
            b[r.randrange(len(b))] ^= 1 << r.randrange(8)
        data = bytes(b)
    elif op == "truncate":
        data = raw[: pick % len(raw)]
    else:
        if op == "drop":
            flat.pop(keys[pick % len(keys)])
        elif op == "replace":
            flat[keys[pick % len(keys)]] = arr
        elif op == "add":
            flat[r.choice(["flow/extra", "bubbles/x", "levels/a_t", "zz"])] = arr
        elif op == "meta":
            m = {**m, **meta}
        try:
            data = checkpoint.encode(checkpoint._unflatten(flat), m)
        except (TypeError, ValueError):  # not encodable (e.g. a NaN step): nothing to read
            return
    bad = root / "fuzz.ufvmck"
    bad.write_bytes(data)
    out = root / "out"
    before = snapshot(root)
    try:
        with time_limit(LIMIT_S):
            rc = main(["run", str(case), "--out", str(out), "--restart", str(bad), "--set",
                       "time.end=0.008", "-q"])
    except Hung as e:
        raise AssertionError(f"{e}: restart from a checkpoint mutated by {op}") from None
    _, err = capsys.readouterr()
    check_outcome(rc, err, root, before, out, allowed={0, 3, 5, 6})
    if op in ("bytes", "truncate"):
        assert rc == 6
