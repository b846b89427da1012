"""Taylor-Green vortex convergence (verification of the flow solver, not a paper case).

2D vortex u = (cos x sin y, -sin x cos y) e^{-2 nu t} in a periodic [0, 2 pi]^2 box one cell
thick, on hexahedra and box prisms: L2 velocity error against the exact decay for N = 8, 16, 32
(dt = 0.1/N, nu = 0.05, T = 0.25) and the observed orders.  Cost: ~1 min on one core.
Run:   python cases/taylor_green/run_convergence.py [--kinds hex,prism] [--Ns 8,16,32]
Writes results/taylor_green/convergence.json.
"""

from __future__ import annotations

import argparse
import json
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default="hex,prism")
    ap.add_argument("--Ns", default="8,16,32")
    ap.add_argument("--nu", type=float, default=0.05)
    ap.add_argument("--T", type=float, default=0.25)
    ap.add_argument("--out", default=str(ROOT / "results" / "taylor_green"))
    a = ap.parse_args(argv)
    from ufvm.flow.verification import observed_orders, run_tg, tg_mesh

    Ns = [int(n) for n in a.Ns.split(",")]
    res = {}
    for kind in a.kinds.split(","):
        errs = [run_tg(tg_mesh(N, kind), a.nu, 0.1 / N, a.T) for N in Ns]
        orders = observed_orders([1 / N for N in Ns], errs).tolist()
        res[kind] = dict(N=Ns, errors=errs, orders=orders)
        print(kind, errs, orders, flush=True)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from ufvm.provenance import git_commit

    commit = git_commit(short=False, root=ROOT)
    (out / "convergence.json").write_text(json.dumps(dict(git_commit=commit, nu=a.nu, T=a.T, results=res), indent=2))


if __name__ == "__main__":
    main()
