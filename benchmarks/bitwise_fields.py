"""Fields after a few steps on five small boxes, saved to compare two commits bit for bit (issue 18,
memory work: results must not change).

    python benchmarks/bitwise_fields.py save OUT.npz      (run from each checkout's root)
    python benchmarks/bitwise_fields.py compare A.npz B.npz

Boxes: periodic hex 12^3 (Taylor-Green), walled prism 10x10x6 and walled jittered tet 7x7x5
(a shear flow, walls on x and y, periodic z), periodic tet 8^3 and jittered periodic prism
9x9x4 (Taylor-Green); 4 steps each.  Saved: u, p, u_N, grad p, g_N, u^{n-1}, grad u, the
least-squares matrices Minv and Ninv (as (n, 3, 3), unpacked where stored packed), N, |S|.
``compare`` prints every array that is not np.array_equal and exits 1 if any.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path.cwd()))

SYM = [[0, 1, 2], [1, 3, 4], [2, 4, 5]]


def save(path):
    from ufvm.flow import FlowSolver
    from ufvm.mesh.generate import box
    from ufvm.stepper import FlowStepper, run_steps

    L = 2 * np.pi
    out = {}

    def shear(x):
        u = np.zeros_like(x)
        u[:, 0] = np.sin(x[:, 1]) * np.cos(x[:, 2])
        u[:, 1] = 0.3 * np.sin(x[:, 0]) * np.sin(x[:, 2])
        return u, None

    def run(tag, m, bcs, init="taylor_green"):
        s = FlowSolver(m, 1.0, 0.01, bcs)
        s.set_initial(init, nu=0.01) if init == "taylor_green" else s.set_initial(init)
        dt = 0.2 * L / max(round(m.n_cells ** (1 / 3)), 1)
        run_steps(FlowStepper(s), 4, dt)  # the driver loop
        for k in ("u", "p", "uN", "grad_p", "gN", "u_prev", "grad_u_old"):
            out[f"{tag}:{k}"] = np.array(getattr(s, k))
        g = s.geom
        for k in ("Minv", "Ninv"):
            M = np.asarray(getattr(g, k))
            out[f"{tag}:{k}"] = M[:, SYM] if M.ndim == 2 else M
        out[f"{tag}:normal"] = np.array(g.normal)
        out[f"{tag}:area"] = np.array(g.area)

    walls = {k: "wall" for k in ("xmin", "xmax", "ymin", "ymax")}
    run("hex", box(12, 12, 12, (0, 0, 0), (L, L, L), periodic="xyz", kind="hex"), {})
    run("prism", box(10, 10, 6, (0, 0, 0), (L, L, L), periodic="z", kind="prism"), walls, init=shear)
    run("tet", box(8, 8, 8, (0, 0, 0), (L, L, L), periodic="xyz", kind="tet"), {})
    run("tetw", box(7, 7, 5, (0, 0, 0), (L, L, L), periodic="z", kind="tet", jitter=0.15), walls, init=shear)
    run("prismj", box(9, 9, 4, (0, 0, 0), (L, L, L), periodic="xyz", kind="prism", jitter=0.2), {})
    np.savez(path, **out)
    print(f"saved {len(out)} arrays to {path}")


def compare(pa, pb) -> int:
    a, b = np.load(pa), np.load(pb)
    bad = [k for k in a.files if k not in b.files or not np.array_equal(a[k], b[k])]
    for k in bad:
        print("differs:", k)
    print(f"{len(a.files)} arrays, {len(bad)} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    if sys.argv[1] == "save":
        save(sys.argv[2])
    else:
        sys.exit(compare(sys.argv[2], sys.argv[3]))
