"""Issue #14: the map of one A.5 solve with the deferred non-orthogonal correction, from the
cell gradient the correction is taken from to the one the step produces, and the stability of
extrapolating it in time (docs/decisions.md "second order in time on every mesh").

  T: G -> A.6(g_N(p(G)), G)  the A.6 gradient, whose input holds the correction k.mean(G)
     itself (what "relaxed" lags and "consistent" extrapolates);
  B: p -> p(LSQ(p))          the least-squares gradient of p ("relaxed2"), with or without the
     wall values (the owner's p on walls).
For each map's eigenvalues t: lagged |z| = |t|; extrapolated 2x^n - x^{n-1} the roots of
z^2 - 2 t z + t (T) / z^2 + 2 t z - t (B); extrapolated then one re-solve z^2 - 2 t^2 z + t^2.

  NUMBA_NUM_THREADS=1 python results/issue14_time/nonorth_map.py --out results/issue14_time/nonorth_map.json
"""

from __future__ import annotations

import argparse
import json
import logging
import types
from pathlib import Path

import numpy as np

from ufvm.flow import FlowSolver
from ufvm.flow.verification import tg_delaunay_mesh, tg_graded_tet_mesh, tg_mesh

WORK = Path("/tmp/ufvm-issue14-time-meshes")


def meshes():
    from ufvm.mesh import load
    from ufvm.mesh.library import tet_pipe as TP

    WORK.mkdir(parents=True, exist_ok=True)
    yield "periodic tets N = 6", tg_mesh(6, "tet"), {}
    yield "graded periodic tets N = 6", tg_graded_tet_mesh(6), {}
    yield "Delaunay prisms N = 8", tg_delaunay_mesh(8, WORK), {}
    yield "tet pipe N = 4 (walls)", load(TP.build("4", WORK / "pipe4.msh"), periodic=TP.PERIODIC, cache=False), {"wall": "wall"}


def matrix(f, dim, shape):
    M = np.empty((dim, dim))
    for j in range(dim):
        e = np.zeros(dim)
        e[j] = 1.0
        M[:, j] = np.asarray(f(e.reshape(shape))).ravel()
    return np.linalg.eigvals(M)


def rmax(coeffs_of_t, ev):
    return float(max(max(abs(np.roots(coeffs_of_t(t)))) for t in ev))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    logging.disable(logging.INFO)
    out = []
    for name, m, bcs in meshes():
        s = FlowSolver(m, 1.0, 1.0, bcs, face_interp="relaxed", poisson_tol=1e-13)
        g, n = s.geom, s.geom.n

        def T(G):
            p, _ = s._poisson_solve(np.zeros(n), G, np.zeros(n))
            st = types.SimpleNamespace(p_new=p, Gp_ext=G, tg=0.0)
            s._pressure_gradient(st)
            return st.Gp

        maps = {"T (A.6 recursion)": (T, 3 * n, (n, 3), lambda t: [1, -2 * t, t]),
                "B (LSQ of p, no wall values)": (lambda p: s._poisson_solve(np.zeros(n), g.grad_int(p), np.zeros(n))[0], n, (n,),
                                                 lambda t: [1, 2 * t, -t]),
                "B (LSQ of p, walls at the owner's p)": (lambda p: s._poisson_solve(np.zeros(n), s._grad_p_lsq(p), np.zeros(n))[0], n, (n,),
                                                         lambda t: [1, 2 * t, -t])}
        for mname, (f, dim, shape, ext) in maps.items():
            if "no wall" in mname and not bcs:
                continue
            ev = matrix(f, dim, shape)
            r = {"mesh": name, "cells": n, "map": mname, "spectral_radius": float(np.abs(ev).max()),
                 "n_eig_abs_gt_0.9": int(np.sum(np.abs(ev) > 0.9)),
                 "extrapolated": rmax(ext, ev), "extrapolated_then_resolved": rmax(lambda t: [1, -2 * t * t, t * t], ev)}
            out.append(r)
            print(f"{name} ({n} cells), {mname}: rho = {r['spectral_radius']:.3f} ({r['n_eig_abs_gt_0.9']} with |t| > 0.9), "
                  f"max |z| lagged {r['spectral_radius']:.3f}, extrapolated {r['extrapolated']:.3f}, "
                  f"extrapolated + one re-solve {r['extrapolated_then_resolved']:.3f}", flush=True)
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
