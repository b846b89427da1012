"""ufvm warmup (ufvm.warmup): the cold-cache probe, and the warm-up cases run."""

import io

from ufvm import warmup as W


def test_cache_probe_sees_an_empty_numba_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert W.cache_is_cold() is True
    (tmp_path / "ufvm" / "fv").mkdir(parents=True)
    (tmp_path / "ufvm" / "fv" / "kernels.lsq_grad-55.py311.nbi").write_bytes(b"")
    assert W.cache_is_cold() is False


def test_warmup_runs_every_step_and_says_so():
    """With the kernels already compiled by the suite this takes a few seconds; it must run
    every step of STEPS without error and report each."""
    buf = io.StringIO()
    out = W.warmup(stream=buf)
    assert list(out) == [w for w, _ in W.STEPS]
    text = buf.getvalue()
    assert text.count("ufvm warmup [") == len(W.STEPS) and "done in" in text


def test_run_says_when_it_will_compile(tmp_path, monkeypatch, capsys):
    """ufvm run on a cold numba cache says, before the silence of the compilation, that it
    compiles once and that `ufvm warmup` does it ahead."""
    from ufvm import cli

    monkeypatch.setattr(W, "cache_is_cold", lambda: True)
    case = tmp_path / "c.toml"
    case.write_text('[case]\nname = "w"\n[mesh]\ngenerator = "box"\n'
                    'params = { nx = 4, ny = 4, nz = 1, periodic = "xyz" }\n'
                    '[time]\ndt = 1e-3\nend = 2e-3\n[output]\nvtk = false\n')
    assert cli.main(["run", str(case), "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert "first run on this install" in err and "ufvm warmup" in err


def test_warmup_steps_go_through_the_driver_loop(monkeypatch):
    """The warm-up's flow and bubble steps are runs of the one driver loop (ufvm.driver.Driver):
    3 flow meshes + the multilevel mesh twice (serial and parallel kernels) + 3 couplings,
    3 steps each."""
    from ufvm import driver

    runs = []
    real = driver.Driver.run

    def counted(self):
        out = real(self)
        runs.append(self.n)
        return out

    monkeypatch.setattr(driver.Driver, "run", counted)
    W.warmup(progress=False)
    assert runs == [3] * 8


def test_refresh_stale_cache_removes_kernels_compiled_from_other_sources(tmp_path, monkeypatch):
    """A cache stamped with another digest of the sources loses its kernel files (numba would
    keep a callee module's old code in a caller's cache), in the folder numba's own locator
    gives a module under NUMBA_CACHE_DIR; the same digest keeps them; no stamp writes one and
    removes nothing."""
    from ufvm.warmup import _STAMP, refresh_stale_cache, sources_digest

    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    cache = tmp_path / "cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    from numba.core.caching import UserProvidedCacheLocator

    where = cache / UserProvidedCacheLocator.get_suitable_cache_subpath(str(pkg / "sub" / "b.py"))  # numba's own
    kern = [where / "b.f-3.py311.nbi", where / "b.f-3.py311.1.nbc"]
    for f in kern:
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(b"machine code")
    assert refresh_stale_cache(pkg) == 0 and all(f.is_file() for f in kern)  # no stamp yet: written
    stamp = cache / UserProvidedCacheLocator.get_suitable_cache_subpath(str(pkg / "a.py")) / _STAMP
    assert stamp.read_text().strip() == sources_digest(pkg)
    assert refresh_stale_cache(pkg) == 0 and all(f.is_file() for f in kern)  # same sources
    (pkg / "a.py").write_text("x = 3\n")  # another module edited
    assert refresh_stale_cache(pkg) == 2 and not any(f.exists() for f in kern)
    assert stamp.read_text().strip() == sources_digest(pkg)
    assert refresh_stale_cache(pkg) == 0
