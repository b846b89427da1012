"""The native .npz cache of a user's .msh (ufvm.mesh.native.save through ufvm.mesh.load) when
two processes convert the same file at once (two `ufvm run`s, a study's workers on one
mesh.file): each writes through its own temporary file and renames it into place, so neither
fails nor leaves a half-written or stray file (issue #15)."""

from __future__ import annotations

import multiprocessing as mp
import os
from pathlib import Path

import numpy as np
import pytest

from ufvm.io.checkpoint import user_file_mode
from ufvm.mesh import cache_path, native

pytest.importorskip("gmsh")


@pytest.fixture(scope="module")
def msh(tmp_path_factory) -> Path:
    from ufvm.case.loader import build_shipped_mesh

    return build_shipped_mesh("gaussian_box", "4x1", tmp_path_factory.mktemp("m") / "box.msh")


class _BarrierNumpy:
    """numpy as native.save sees it, with both processes held inside np.savez together (after
    opening their output, before and after writing), so their writes overlap every time."""

    def __init__(self, barrier):
        self._barrier = barrier

    def __getattr__(self, name):
        return getattr(np, name)

    def savez(self, *a, **kw):
        self._barrier.wait(60)
        np.savez(*a, **kw)
        self._barrier.wait(60)


def _convert(path: str, barrier, out) -> None:
    import ufvm.mesh as M

    native.np = _BarrierNumpy(barrier)
    save = native.save

    def recording_save(mesh, p):
        try:
            return save(mesh, p)
        except BaseException as e:  # ufvm.mesh.load runs on without a cache on OSError: record it
            out.put(("save failed", f"{type(e).__name__}: {e}"))
            raise

    native.save = recording_save
    try:
        m = M.load(path)
        out.put(("mesh", int(m.n_cells), float(np.sum(m.cell_volume))))
    except BaseException as e:
        out.put(("load failed", f"{type(e).__name__}: {e}"))


def test_two_processes_converting_one_msh_at_once_both_get_a_valid_mesh_and_cache(msh):
    ctx = mp.get_context("spawn")  # no fork of a process that has run numba's threads
    barrier, out = ctx.Barrier(2), ctx.Queue()
    ps = [ctx.Process(target=_convert, args=(str(msh), barrier, out)) for _ in range(2)]
    for p in ps:
        p.start()
    got = [out.get(timeout=240) for _ in range(2)]
    for p in ps:
        p.join(60)
    while not out.empty():
        got.append(out.get())
    assert all(p.exitcode == 0 for p in ps)
    assert [g[0] for g in got] == ["mesh", "mesh"], got
    assert got[0][1] == got[1][1] == 16 and got[0][2] == pytest.approx(got[1][2], rel=1e-14)
    cp = cache_path(msh)
    cached = native.load(cp)  # a whole, readable cache of the same mesh
    assert cached.n_cells == 16 and cached.meta["hash"] == native.file_hash(msh, repr([]))
    assert sorted(p.name for p in msh.parent.iterdir()) == [msh.name, cp.name]  # no temporary left
    assert cp.stat().st_mode & 0o777 == user_file_mode()


def test_save_leaves_no_temporary_when_the_write_fails(tmp_path, monkeypatch):
    from ufvm.mesh import generate

    m = generate.box(2, 2, 1)

    def broken(*a, **kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(native.np, "savez", broken)
    with pytest.raises(OSError):
        native.save(m, tmp_path / "m.npz")
    assert list(tmp_path.iterdir()) == []


def test_save_gives_the_users_file_mode(tmp_path):
    from ufvm.mesh import generate

    p = native.save(generate.box(2, 2, 1), tmp_path / "m.npz")
    assert p.stat().st_mode & 0o777 == user_file_mode() and native.load(p).n_cells == 4
    assert os.listdir(tmp_path) == ["m.npz"]
