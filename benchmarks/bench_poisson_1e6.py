"""The Poisson solve alone on the 1e6-cell periodic hex box (issue 18): the serial symmetric
Gauss-Seidel cycle against the parallel Chebyshev cycle (1 and 2 threads), CG to 1e-10
relative from zero, a smooth divergence-like rhs; interleaved, best of 2; poisson_1e6.json.

    python benchmarks/bench_poisson_1e6.py [--n 100]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def a5_matrix(n):
    """(-L, singular): the A.5 pressure matrix of the periodic [0, 2 pi]^3 box of n^3 hexahedra
    (every face interior: singular), and the mesh."""
    from ufvm.fv.fvc import Geometry
    from ufvm.fv.fvm import Pattern, neg_laplacian
    from ufvm.mesh.generate import box

    L = 2 * np.pi
    m = box(n, n, n, (0, 0, 0), (L, L, L), periodic="xyz", kind="hex")
    g = Geometry(m)
    coef = g.area / g.dn
    A = neg_laplacian(Pattern(g), g, coef[: g.ni], np.zeros(g.F - g.ni))
    return A.tocsr(), True, m


def divergence_rhs(m, seed=0):
    """A right side like a step's: the volume-weighted divergence of a smooth field plus 5 %
    noise and a non-zero mean (the solver removes it on the singular system)."""
    rng = np.random.default_rng(seed)
    x = m.cell_centroid
    return m.cell_volume * (np.sin(x[:, 0]) * np.cos(2 * x[:, 1]) + 0.3 * np.cos(x[:, 2])
                            + 0.05 * rng.standard_normal(len(x)) + 0.1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "benchmarks")
    a = ap.parse_args(argv)
    import numba

    from ufvm.flow.poisson import PoissonSolver
    from ufvm.provenance import git_commit

    load0 = os.getloadavg()
    A, sing, m = a5_matrix(a.n)
    b = divergence_rhs(m)
    V = (("gauss_seidel", dict(smoother="gauss_seidel"), 1), ("chebyshev", {}, 1), ("chebyshev", {}, 2))
    S = [(v, th, PoissonSolver(A, sing, tol=1e-10, **kw)) for v, kw, th in V]
    T = {}
    for rep in range(2):
        for v, th, s in S:
            numba.set_num_threads(min(th, numba.config.NUMBA_NUM_THREADS))
            t = time.perf_counter()
            x, info = s.solve(b)
            T.setdefault((v, th), []).append((time.perf_counter() - t, info.iterations, s.setup_seconds))
    numba.set_num_threads(1)
    rows = [{"variant": v, "threads": th, "solve_s": min(t for t, _, _ in T[(v, th)]), "iterations": T[(v, th)][0][1],
             "setup_s": T[(v, th)][0][2], "us_per_cell": 1e6 * min(t for t, _, _ in T[(v, th)]) / A.shape[0]} for v, th in T]
    base = rows[0]["solve_s"]
    for r in rows:
        r["vs_gauss_seidel_1th"] = r["solve_s"] / base
    out = {"command": "python benchmarks/bench_poisson_1e6.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "commit": git_commit(root=ROOT), "cells": A.shape[0], "load_start": load0, "load_end": os.getloadavg(), "rows": rows}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "poisson_1e6.json").write_text(json.dumps(out, indent=2, default=str))
    print(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
