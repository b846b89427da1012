"""icoFoam Taylor-Green refinement study (the table in docs/openfoam.md).

    python benchmarks/openfoam/convergence.py                       # hex+prism, N=16,32,64
    python benchmarks/openfoam/convergence.py --kinds hex --ns 32,64 --dt 0.0025
    python benchmarks/openfoam/convergence.py --ddt "CrankNicolson 0.9" --json out.json

Each run is small (<= 4k cells x 50 steps: about a second each); the observed order
is log2(e_N / e_2N) of the relative L2 velocity error.
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import tempfile

if not __package__:  # run as a file (python benchmarks/openfoam/convergence.py): the checkout's root importable
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
from benchmarks.openfoam import icofoam, tg_mesh  # noqa: E402


def study(kinds=("hex", "prism"), ns=(16, 32, 64), dt=0.01, t_end=0.5, nu=0.01,
          p_tol=1e-8, ddt="Euler", n_threads=1, root=None, verbose=True) -> list[dict]:
    root = pathlib.Path(root or tempfile.mkdtemp(prefix="icofoam_conv_"))
    rows = []
    for kind in kinds:
        prev = None
        for n in ns:
            m = tg_mesh.build(n, kind, root / f"tg{n}{kind}")
            r = icofoam.run_taylor_green(m["msh22"], dt, t_end, nu, p_tol, n_threads,
                                         root / f"case{n}{kind}", ddt=ddt)
            r["kind"], r["n"] = kind, n
            r["order_u"] = (None if prev is None
                            else math.log(prev / r["l2_error_u"]) / math.log(2.0))
            prev = r["l2_error_u"]
            rows.append(r)
            if verbose:
                o = "" if r["order_u"] is None else f"{r['order_u']:.2f}"
                print(f"{kind:5s} N={n:4d} cells={r['cells']:7d} l2_u={r['l2_error_u']:.3e} "
                      f"order={o:5s} linf_u={r['linf_error_u']:.3e} "
                      f"l2_p={r['l2_error_p']:.3e} "
                      f"p_it/step={r['p_iterations_per_step']:.1f} wall={r['wall_s']:.3f}s "
                      f"t/cell-step={r['time_per_cell_step']:.2e}s "
                      f"(cpu {r['time_per_cell_step_cpu']:.2e}s)", flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default="hex,prism")
    ap.add_argument("--ns", default="16,32,64")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--nu", type=float, default=0.01)
    ap.add_argument("--p-tol", type=float, default=1e-8)
    ap.add_argument("--ddt", default="Euler")
    ap.add_argument("--np", type=int, default=1, dest="n_threads")
    ap.add_argument("--root", default=None, help="work folder (default: a temp dir)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    rows = study(a.kinds.split(","), [int(v) for v in a.ns.split(",")], a.dt, a.t_end,
                 a.nu, a.p_tol, a.ddt, a.n_threads, a.root)
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(rows, indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
