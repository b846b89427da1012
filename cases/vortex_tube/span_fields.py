"""The core's vorticity at the end of the volumetric runs of C = 1.0, one cell thick against four
cells in Z, each against the one-way run: where the bubbles change omega_z, layer by layer.

    python cases/vortex_tube/span_fields.py [--runs runs/vortex_tube] [--d 900 1100] [--out DIR]

Reads the runs' final checkpoints (the run folders of cases/vortex_tube/study.toml and
study_span4.toml; not in a clean checkout) and their done.json (the core's last centre): the
vorticity of every cell within 2.5 r_c of the core, per Z layer, is written to
DIR/span_fields.npz (dx, dy, z, omega_z per run; the bubbles' last positions) and drawn in
DIR/span_fields_d<D>.png: omega_z of the one-way run, and the change (volumetric - one-way,
interpolated to one grid about each run's own centre) one cell thick and in each of the four
layers.  Costs about a minute per run (the mesh and one gradient).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
R_OUT = 2.5  # [r_c] the snapshot radius of the vortex_track metric's core files


def _plan(study: Path):
    from ufvm.study import sweep

    cfg = sweep.load_study(study, [])
    return cfg, {r["name"]: r for r in sweep.plan(cfg)}


def core_cells(study: Path, runs: Path, name: str) -> dict:
    """dx, dy, z, omega_z of the cells within R_OUT r_c of the run's last core centre, from its
    final checkpoint; the bubbles' last (x, y) relative to it."""
    from ufvm.diagnostics.vortex import vorticity
    from ufvm.io import checkpoint
    from ufvm.loop import Simulation
    from ufvm.study import sweep
    from ufvm.study.metrics_vortex_tube import RC_PAPER

    cfg, plan = _plan(study)
    d = runs / name
    done = json.loads((d / "done.json").read_text())
    last = done["metrics"]["track"]["last_row"]
    sim = Simulation(sweep.make_case(cfg, plan[name]))
    st, _ = checkpoint.read(checkpoint.latest(d / "final"))
    sim.set_state(st)
    om = vorticity(sim.solver)[:, 2]
    x = sim.mesh.cell_centroid
    rel = x[:, :2] - np.array([last[1], last[2]])
    near = np.hypot(rel[:, 0], rel[:, 1]) < R_OUT * RC_PAPER
    out = {"dx": rel[near, 0], "dy": rel[near, 1], "z": x[near, 2], "omega_z": om[near], "t": float(sim.t),
           "xc": float(last[1]), "yc": float(last[2])}
    f = d / "bubbles.csv"
    if f.is_file():
        b = np.genfromtxt(f, delimiter=",", names=True)
        k = b["t"] == b["t"].max()
        out["bubbles"] = np.column_stack([b["x"][k] - b["xc"][k], b["y"][k] - b["yc"][k]])
    return out


def _on_grid(c: dict, G, mask=None):
    from scipy.interpolate import griddata

    m = np.ones(c["dx"].size, bool) if mask is None else mask
    return griddata(np.column_stack([c["dx"][m], c["dy"][m]]), c["omega_z"][m], G, method="linear")


def plot(data: dict, d_um: int, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ufvm.study.metrics_vortex_tube import RC_PAPER

    one, v1, v4 = data["one-way"], data[f"d{d_um}_1"], data[f"d{d_um}_4"]
    n = 161
    s = np.linspace(-1.6, 1.6, n) * RC_PAPER
    X, Y = np.meshgrid(s, s)
    G = np.column_stack([X.ravel(), Y.ravel()])
    w0 = _on_grid(one, G).reshape(n, n)
    layers = np.unique(np.round(v4["z"], 9))
    panels = [("one-way: omega_z [1/s]", w0, None), ("1 cell: volumetric - one-way", _on_grid(v1, G).reshape(n, n) - w0, v1)]
    for k, z in enumerate(layers):
        m = np.isclose(v4["z"], z)
        panels.append((f"4 cells, layer {k + 1} (z = {z * 1e3:.3f} mm): vol - one-way",
                       _on_grid(v4, G, m).reshape(n, n) - w0, v4))
    fig, axs = plt.subplots(2, 3, figsize=(13, 8.2))
    lim = max(np.nanmax(np.abs(p[1])) for p in panels[1:])
    for ax, (title, f, src) in zip(axs.ravel(), panels):
        if src is None:
            im = ax.pcolormesh(X / RC_PAPER, Y / RC_PAPER, f, cmap="viridis_r", shading="auto")
        else:
            im = ax.pcolormesh(X / RC_PAPER, Y / RC_PAPER, f, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="auto")
            if "bubbles" in src:
                ax.plot(src["bubbles"][:, 0] / RC_PAPER, src["bubbles"][:, 1] / RC_PAPER, "k.", ms=4)
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=8)
        ax.set_xlabel("(x - X_c) / r_c")
        ax.set_ylabel("(y - Y_c) / r_c")
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"vortex tube C = 1.0, d_b = {d_um} um, volumetric: the core at the end of the runs "
                 f"(X_c = 5.95 h_jet), omega_z change by the bubbles (dots: their last positions)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=str(ROOT / "runs" / "vortex_tube"))
    ap.add_argument("--d", type=int, nargs="+", default=[1100])
    ap.add_argument("--out", default=str(ROOT / "results" / "vortex_tube" / "span4"))
    a = ap.parse_args(argv)
    runs, out = Path(a.runs), Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    main_study = ROOT / "cases/vortex_tube/study.toml"
    span_study = ROOT / "cases/vortex_tube/study_span4.toml"
    data = {"one-way": core_cells(main_study, runs, "C1.0_one-way")}
    for d in a.d:
        data[f"d{d}_1"] = core_cells(main_study, runs, f"C1.0_d{d}_volumetric")
        data[f"d{d}_4"] = core_cells(span_study, runs, f"C1.0_z4_d{d}_volumetric")
    flat = {f"{k}__{f}": v for k, c in data.items() for f, v in c.items()}
    np.savez_compressed(out / "span_fields.npz", **flat)
    for d in a.d:
        print(plot(data, d, out / f"span_fields_d{d}.png"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
