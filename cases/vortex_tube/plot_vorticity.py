"""Vorticity field of a vortex-tube checkpoint (Fig 8 style).

    python cases/vortex_tube/plot_vorticity.py RUN_DIR_OR_CKPT OUT.png [--mesh quarter] [--title T]

RUN_DIR_OR_CKPT: a checkpoint file, a checkpoints/ folder or a run folder of the study (its
final/ state; inject/ in the former engine's precursors).  The mesh resolution must be the
one the run used.
"""
import argparse
import sys
from pathlib import Path

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("ckpt")
    ap.add_argument("png")
    ap.add_argument("--mesh", default="quarter")
    ap.add_argument("--title", default="")
    a = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ufvm.io import checkpoint
    from ufvm.diagnostics.vortex import vorticity as _vorticity
    from ufvm.loop import Simulation
    from ufvm.study import sweep

    p = Path(a.ckpt)
    for sub in ("final", "inject"):
        if p.is_dir() and (p / sub).is_dir():
            p = p / sub
            break
    st, _ = checkpoint.read(checkpoint.resolve(p))
    cfg = sweep.load_study(Path(__file__).with_name("study.toml"), [f'case.mesh.resolution="{a.mesh}"'])
    sim = Simulation(sweep.make_case(cfg, sweep.plan(cfg)[0]))  # the first precursor's case: the flow
    sim.set_state({k: st[k] for k in ("flow", "t", "step")})
    om = _vorticity(sim.solver)[:, 2]
    x = sim.mesh.cell_centroid
    v = float(np.percentile(np.abs(om), 99.5)) or 1.0
    fig, ax = plt.subplots(figsize=(12, 2.6))
    tc = ax.tricontourf(x[:, 0] / 0.1, x[:, 1] / 0.1, np.clip(om, -v, v), np.linspace(-v, v, 41), cmap="RdBu_r")
    fig.colorbar(tc, ax=ax, label="omega_z [1/s]")
    ax.set_aspect("equal")
    ax.set_xlabel("X/h_jet")
    ax.set_ylabel("Y/h_jet")
    ax.set_title(f"{a.title} t = {float(st['t']):.3f} s ({a.mesh})", fontsize=9)
    fig.savefig(a.png, dpi=90, bbox_inches="tight")
    return 0


if __name__ == "__main__":
    sys.exit(main())
