"""Checkpoints: round trip, atomic writes, pruning, and clear errors for damaged files."""

import os

import numpy as np
import pytest

from ufvm.errors import CheckpointError
from ufvm.io import checkpoint as ck


def state():
    rng = np.random.default_rng(1)
    return {"flow": {"u": rng.normal(size=(10, 3)), "p": rng.normal(size=10)},
            "bubbles": {"x": rng.normal(size=(3, 3)), "id": np.arange(3)},
            "t_hist": np.linspace(0, 1, 5), "n": 7}


def test_round_trip(tmp_path):
    s = state()
    p = ck.write(tmp_path, s, step=12, time=0.25, case_hash="abc", extra={"dt": 1e-3})
    assert p.name == "ckpt_000000012.ufvmck"
    r, meta = ck.read(p)
    np.testing.assert_array_equal(r["flow"]["u"], s["flow"]["u"])
    np.testing.assert_array_equal(r["bubbles"]["id"], s["bubbles"]["id"])
    assert int(r["n"]) == 7
    assert meta["step"] == 12 and meta["time"] == 0.25 and meta["case_hash"] == "abc"
    assert meta["dt"] == 1e-3 and meta["ufvm_version"]


def test_keep_last_k_and_latest(tmp_path):
    for step in (5, 10, 15, 20):
        ck.write(tmp_path, state(), step=step, time=step * 0.1, keep=2)
    names = [p.name for p in ck.list_checkpoints(tmp_path)]
    assert names == ["ckpt_000000015.ufvmck", "ckpt_000000020.ufvmck"]
    assert ck.latest(tmp_path).name == "ckpt_000000020.ufvmck"
    assert ck.latest(tmp_path / "none") is None
    assert ck.resolve(tmp_path) == ck.latest(tmp_path)
    run = tmp_path.parent / (tmp_path.name + "_run")
    (run / "checkpoints").mkdir(parents=True)
    ck.write(run / "checkpoints", state(), step=3, time=0.3)
    assert ck.resolve(run).name == "ckpt_000000003.ufvmck"
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="no checkpoint"):
        ck.resolve(tmp_path / "empty")
    with pytest.raises(CheckpointError, match="not found"):
        ck.resolve(tmp_path / "missing")


def test_truncated_file_names_file(tmp_path):
    p = ck.write(tmp_path, state(), step=1, time=0.0)
    data = p.read_bytes()
    for cut in (3, 20, len(data) // 2, len(data) - 1):
        p.write_bytes(data[:cut])
        with pytest.raises(CheckpointError, match="truncated") as e:
            ck.read(p)
        assert str(p) in str(e.value)


def test_corrupt_byte_is_checksum_error(tmp_path):
    p = ck.write(tmp_path, state(), step=1, time=0.0)
    data = bytearray(p.read_bytes())
    data[-40] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="checksum") as e:
        ck.read(p)
    assert p.name in str(e.value)


def test_bad_magic_and_header(tmp_path):
    p = tmp_path / "ckpt_000000001.ufvmck"
    p.write_bytes(b"hello world, not a checkpoint at all")
    with pytest.raises(CheckpointError, match="bad magic"):
        ck.read(p)
    p.write_bytes(ck.MAGIC + (5).to_bytes(8, "little") + b"{oops" + b"x" * 10)
    with pytest.raises(CheckpointError, match="header"):
        ck.read(p)
    good = ck.encode({"u": np.zeros(2)}, {"step": 1})
    p.write_bytes(good + b"extra")
    with pytest.raises(CheckpointError, match="trailing"):
        ck.read(p)


def test_missing_and_other_case(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        ck.read(tmp_path / "nope.ufvmck")
    p = ck.write(tmp_path, state(), step=1, time=0.0, case_hash="aaa")
    with pytest.raises(CheckpointError, match="different case"):
        ck.read(p, case_hash="bbb")
    ck.read(p, case_hash="aaa")


def test_object_arrays_refused(tmp_path):
    with pytest.raises(CheckpointError, match="object"):
        ck.write(tmp_path, {"x": np.array([{}, 1], dtype=object)}, step=1, time=0)


def test_atomic_write_never_leaves_partial_file(tmp_path, monkeypatch):
    good = ck.write(tmp_path, state(), step=1, time=0.0, keep=None)
    before = good.read_bytes()

    # a crash after part of the data hit the disk: the final name must not appear
    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError):
        ck.write(tmp_path, state(), step=2, time=0.1, keep=None)
    with pytest.raises(OSError):
        ck.write(tmp_path, {"other": np.zeros(3)}, step=1, time=0.0, keep=None)
    monkeypatch.undo()
    assert not (tmp_path / "ckpt_000000002.ufvmck").exists()
    assert good.read_bytes() == before  # the old file under that name is intact
    assert [p.name for p in tmp_path.iterdir()] == [good.name]  # no temp files left
    ck.read(good)


def test_checkpointer(tmp_path):
    from ufvm.case.loader import load_case_text

    case = load_case_text('[mesh]\ngenerator = "box"\n[time]\ndt = 1e-3\nend = 1.0\n'
                          '[checkpoint]\nevery_steps = 3\nkeep = 2\n', file="c.toml")
    ckp = ck.Checkpointer.from_case(case, tmp_path)
    calls = []

    def make():
        calls.append(1)
        return {"u": np.full(2, len(calls))}

    for step in range(1, 11):
        ckp.maybe_write(step, step * 1e-3, make)
    assert len(calls) == 3  # steps 3, 6, 9: the state is only built when due
    assert [p.name for p in ckp.kept()] == ["ckpt_000000006.ufvmck", "ckpt_000000009.ufvmck"]
    final = ckp.write(10, 0.01, {"u": np.zeros(2)}, reason="end")
    state, meta = ckp.restore(tmp_path)  # a run folder resolves to its newest checkpoint
    assert meta["step"] == 10 and meta["reason"] == "end" and ckp.last == final
    other = ck.Checkpointer(tmp_path / "checkpoints", case_hash="different")
    with pytest.raises(CheckpointError, match="different case"):
        other.restore(final)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_GOOD = ck.encode({"u": np.arange(6.0).reshape(2, 3)}, {"step": 1, "time": 0.0})


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_are_checkpoint_errors(data):
    with pytest.raises(CheckpointError):
        ck.decode(data, "x.ufvmck")


@settings(max_examples=200, deadline=None)
@given(st.integers(0, len(_GOOD) - 1), st.integers(1, 255), st.booleans())
def test_any_flipped_byte_or_cut_is_detected(pos, flip, cut):
    data = bytearray(_GOOD)
    if cut:
        data = data[:pos]
    else:
        data[pos] ^= flip
    try:
        state, meta = ck.decode(bytes(data), "x.ufvmck")
    except CheckpointError:
        return
    # only a harmless flip in the small header (e.g. one whitespace for another) can pass:
    # then data and metadata are intact
    np.testing.assert_array_equal(state["u"], np.arange(6.0).reshape(2, 3))
    assert meta == {"step": 1, "time": 0.0}
