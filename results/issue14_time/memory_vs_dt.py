"""Issue #14, step 1: the time error of each face_interp scheme and the size of its face
memory delta = u_N - mean(u).N at T against dt (Taylor-Green, nu = 0.02, T = 1, the set-up of
cases/taylor_green/study_time.toml: dt = T/8, T/16, T/32, errors against the T/128 run of the
same scheme on the same mesh).  delta: RMS over the internal faces at T.

  NUMBA_NUM_THREADS=1 python results/issue14_time/memory_vs_dt.py --out results/issue14_time/memory_vs_dt.json
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import numpy as np

from ufvm.flow.verification import l2, run_tg, tg_mesh

K = (8, 16, 32, 128)
RUNS = [("prism", 24, s, {}) for s in ("compact", "increment", "paper", "relaxed", "relaxed2")] + \
       [("tet", 24, s, {}) for s in ("compact", "increment", "paper", "relaxed", "relaxed2")] + \
       [("tet", 24, "relaxed", {"nonorth": "none"})]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    logging.disable(logging.INFO)
    out = []
    for kind, N, scheme, kw in RUNS:
        m = tg_mesh(N, kind)
        us, exact, memory = {}, [], []
        for k in K:
            err, s, _ = run_tg(m, 0.02, 1.0 / k, 1.0, return_solver=True, face_interp=scheme, **kw)
            us[k] = s.u.copy()
            d = (s.uN - s._interp_uN(s.u, s.ub))[: s.geom.ni]
            exact.append(err)
            memory.append(float(np.sqrt(np.mean(d * d))))
        e = [l2(us[k], us[K[-1]], m.cell_volume) for k in K[:-1]]
        r = {"kind": kind, "N": N, "scheme": scheme, "options": kw, "dt": [1.0 / k for k in K], "time_errors": e,
             "time_orders": list(np.log2(np.array(e[:-1]) / np.array(e[1:]))), "exact_errors": exact, "memory_rms": memory}
        out.append(r)
        print(f"{kind} {N} {scheme} {kw}: time errors {['%.3g' % x for x in e]} orders {['%.2f' % x for x in r['time_orders']]}; "
              f"error vs exact {['%.3g' % x for x in exact]}; |u_N - mean(u).N| {['%.3g' % x for x in memory]}", flush=True)
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
