"""cases/vortex_tube/settling_theory.py takes the "end" profile about the vortex centre at the
checkpoint's time (it took the track's last row, 6 mm downstream of the newest checkpoint)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("vt_settling_theory",
                                                  ROOT / "cases" / "vortex_tube" / "settling_theory.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_centre_is_the_tracks_at_the_checkpoint_time():
    mod = _script()
    t = np.linspace(0.0, 1.0, 11)
    track = {"t": t, "xc": 0.1 + 0.3 * t, "yc": 0.05 - 0.01 * t}
    xc, yc = mod.centre_at(track, 0.73)
    assert xc == pytest.approx(0.1 + 0.3 * 0.73, rel=1e-14)
    assert yc == pytest.approx(0.05 - 0.01 * 0.73, rel=1e-14)
    # the former choice (last row) would be 0.4: the test tells them apart
    assert abs(xc - track["xc"][-1]) > 0.05
    with pytest.raises(ValueError, match="outside the track"):
        mod.centre_at(track, 1.5)
