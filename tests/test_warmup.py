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
