"""Where a fresh process's resident-memory peak (VmHWM) is reached: the mesh build, the solver
set-up and 3 steps on a periodic box (the set-up of ``bench_issue18.peak_memory``), with every
FlowSolver / Geometry / PoissonSolver method, the mesh builder's phases and a few module
functions wrapped to read VmHWM and VmRSS before and after each call (issue 18, memory).

    NUMBA_NUM_THREADS=1 python benchmarks/memory_peak_location.py [n] [kind] [nz]

Prints, per phase (the build and set-up above the RSS before the mesh, the steps above the RSS
before them, VmHWM reset there), the calls during which VmHWM rose past a threshold, innermost
first, indented by depth, in bytes per cell: ``hwm a -> b  rss c -> d``.  Linux only.
"""

from __future__ import annotations

import functools
import inspect
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def st(k):
    return int(open("/proc/self/status").read().split(k + ":")[1].split()[0]) * 1024


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    n = int(argv[0]) if argv else 100
    kind = argv[1] if len(argv) > 1 else "hex"
    nz = int(argv[2]) if len(argv) > 2 else n
    import pyamg
    import threadpoolctl  # noqa: F401  (what the driver loop imports, loaded before the marks)

    import ufvm.flow.face_velocity as FV
    import ufvm.flow.poisson as PS
    import ufvm.flow.solver as S
    import ufvm.fv.fvc as G
    import ufvm.mesh.build as B
    import ufvm.mesh.generate as GEN
    from ufvm.stepper import FlowStepper, run_steps

    rec, depth, active = [], [0], [False]

    def wrap(name, f):
        @functools.wraps(f)
        def w(*a, **k):
            if not active[0]:
                return f(*a, **k)
            h0, r0 = st("VmHWM"), st("VmRSS")
            depth[0] += 1
            try:
                return f(*a, **k)
            finally:
                depth[0] -= 1
                rec.append((name, depth[0], h0, st("VmHWM"), r0, st("VmRSS")))
        return w

    for cls, pre in ((S.FlowSolver, "S."), (G.Geometry, "G."), (PS.PoissonSolver, "P.")):
        for k, v in list(vars(cls).items()):
            if inspect.isfunction(v) and not k.startswith("__"):
                setattr(cls, k, wrap(pre + k, v))
    for k, v in list(vars(B).items()):
        if inspect.isfunction(v) and v.__module__ == B.__name__ and k.startswith("_") and not k.startswith("__"):
            setattr(B, k, wrap("B." + k, v))
    for mod, names in ((S, ("convection_diffusion_matrix", "bicgstab3", "transpose_flux", "Geometry", "neg_laplacian", "Pattern")),
                       (GEN, ("build_mesh",)), (pyamg, ("smoothed_aggregation_solver",)), (PS, ("_lanczos_lambda_max",))):
        for nm in names:
            if hasattr(mod, nm):
                setattr(mod, nm, wrap(nm, getattr(mod, nm)))
    for k, v in list(vars(FV).items()):
        if inspect.isfunction(v) and v.__module__ == FV.__name__:
            setattr(FV, k, wrap("FV." + k, v))

    def show(title, ref, nc, floor):
        print(title)
        for name, d, h0, h1, a, b in rec:
            if h1 > h0 and (h1 - ref) / nc > floor:
                print(f"{'  ' * d}{name:40s} hwm {(h0 - ref) / nc:7.1f} -> {(h1 - ref) / nc:7.1f}  rss {(a - ref) / nc:7.1f} -> {(b - ref) / nc:7.1f}")
        rec.clear()

    L = 2 * np.pi
    r0 = st("VmRSS")
    active[0] = True
    m = GEN.box(n, n, nz, (0, 0, 0), (L, L, L * nz / n), periodic="xyz", kind=kind)
    s = S.FlowSolver(m, 1.0, 0.01, {})
    s.set_initial("taylor_green", nu=0.01)
    nc = m.n_cells
    hs = st("VmHWM")
    show(f"{nc} cells; mesh + set-up: VmHWM {(hs - r0) / nc:.1f} B/cell above the RSS before the mesh", r0, nc, 0.7 * (hs - r0) / nc)
    open("/proc/self/clear_refs", "w").write("5")  # VmHWM := VmRSS
    rb = st("VmRSS")
    run_steps(FlowStepper(s), 3, 0.25 * L / n)
    active[0] = False
    h = st("VmHWM")
    show(f"3 steps: VmHWM {(h - rb) / nc:.1f} B/cell above the RSS before them ({(rb - r0) / nc:.1f} above the RSS before the mesh)",
         rb, nc, 0.7 * (h - rb) / nc)


if __name__ == "__main__":
    main()
