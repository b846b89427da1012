"""`ufvm study`: a one-cell-thick precursor seeds swept runs with several cells in Z
(ufvm.study.seed; issue 20: the 2-D precursor of the vortex tube, the bubble runs on the
paper's four-cell span)."""
from __future__ import annotations

import textwrap

import numpy as np

from _cases import tiny_case
from ufvm.cli import main
from ufvm.io import checkpoint

CASE = tiny_case(end=0.004, sections="""
    [solver]
    threads = 1
    poisson_tol = 1e-12
    [output]
    vtk = false
    """)

STUDY = textwrap.dedent(
    """
    [study]
    name = "seed"
    case = "case.toml"
    exact_steps = true

    [precursor]
    set = { time = { end = 0.002 } }

    [[sweep]]
    name = "span"
    key = "mesh.params"
    values = [{nx = 4, ny = 4, nz = 1, hi = [0.01, 0.01, 0.0025], periodic = "z"},
              {nx = 4, ny = 4, nz = 3, hi = [0.01, 0.01, 0.0025], periodic = "z"}]
    labels = ["z1", "z3"]

    [[metric]]
    name = "ke"
    type = "summary"
    key = "kinetic_energy"
    """
)


def test_a_thin_precursor_seeds_a_thick_run(tmp_path):
    (tmp_path / "case.toml").write_text(CASE)
    (tmp_path / "study.toml").write_text(STUDY)
    out = tmp_path / "out"
    runs = tmp_path / "runs"
    rc = main(["study", str(tmp_path / "study.toml"), "--out", str(out), "--workers", "1",
               "--set", f"study.runs='{runs}'"])
    assert rc == 0
    final = {n: checkpoint.read(checkpoint.latest(runs / n / "final"))[0]["flow"] for n in ("z1", "z3")}
    u1, u3 = final["z1"]["u"], final["z3"]["u"]
    assert u3.shape[0] == 3 * u1.shape[0]
    # the 3-layer run continued the 1-layer precursor: per layer, the 1-layer run's field
    # (the box numbers cells layer by layer or column by column: compare sorted by (x, y))
    scale = np.abs(u1).max()
    assert scale > 1e-3
    a = np.sort(u1[:, 0])
    b = np.sort(u3[:, 0])
    assert np.abs(b.reshape(-1, 3) - a[:, None]).max() < 1e-9 * scale
    assert np.abs(u3[:, 2]).max() < 1e-12 * scale


def test_a_study_run_stops_where_its_monitors_say(tmp_path, capsys):
    """The case's [monitors] watch a study's runs as they watch `ufvm run`: a run past
    monitors.cfl_max fails in one line naming the reason, with the last good state kept."""
    (tmp_path / "case.toml").write_text(CASE.replace("U = 0.01", "U = 10.0") + "[monitors]\ncfl_max = 1.0\n")
    (tmp_path / "study.toml").write_text(STUDY)
    runs = tmp_path / "runs"
    rc = main(["study", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"), "--workers", "1",
               "--set", f"study.runs='{runs}'"])
    out = capsys.readouterr().out
    assert rc == 1
    assert "precursor: failed" in out and "Courant number" in out and "cfl_max" in out
    assert "Traceback" not in out
    assert checkpoint.latest(runs / "precursor" / "checkpoints") is not None  # the last good state
