"""Exact-solution runs shared by the tests, the case scripts and the benchmarks.

Each returns plain numbers so that a test asserts on them and a script prints/saves them.  The
runs step a bare FlowSolver through the one driver loop (ufvm.driver.Driver, by
ufvm.stepper.run_steps on a FlowStepper): n steps of exactly dt, the same bits as a loop of
``solver.step(dt)`` calls.
"""

from __future__ import annotations

import numpy as np

from ufvm.flow.initial import taylor_green
from ufvm.flow.solver import FlowSolver
from ufvm.mesh.generate import box
from ufvm.stepper import FlowStepper, run_steps

L_TG = 2 * np.pi


def tg_mesh(N, kind="hex", jitter=0.0, seed=0):
    """Periodic [0, 2 pi]^2 box, one cell thick (periodic z), N x N columns."""
    return box(N, N, 1, (0, 0, 0), (L_TG, L_TG, L_TG / N), periodic="xyz", kind=kind, jitter=jitter, seed=seed)


def tg_delaunay_mesh(N, workdir):
    """The same box as tg_mesh, N columns per side of Frontal-Delaunay prisms one layer thick
    (the shipped meshes/taylor_green_box.py, built with gmsh into ``workdir``)."""
    from pathlib import Path

    from ufvm.case.loader import build_shipped_mesh
    from ufvm.mesh import load

    msh = build_shipped_mesh("taylor_green_box", f"{N}x1-prism", Path(workdir) / f"tg{N}.msh")
    return load(msh, periodic=["xmin:xmax", "ymin:ymax", "zmin:zmax"], cache=False)


def l2(a, b, vol):
    """Volume-weighted RMS norm of a - b ((n,3) or (n,))."""
    d = np.asarray(a) - np.asarray(b)
    d2 = (d * d).sum(axis=1) if d.ndim == 2 else d * d
    return float(np.sqrt(np.sum(d2 * vol) / np.sum(vol)))


def run_tg(mesh, nu, dt, T, U=1.0, return_solver=False, **solver_kw):
    """Taylor-Green vortex from t=0 to T with fixed dt; L2 velocity error vs the exact decay."""
    s = FlowSolver(mesh, 1.0, nu, {}, **solver_kw)
    s.set_initial("taylor_green", U=U, nu=nu)
    nst = int(round(T / dt))
    infos = run_steps(FlowStepper(s), nst, dt).infos  # the driver loop (issue 15)
    ue, _ = taylor_green(U=U, nu=nu, t=s.t)(mesh.cell_centroid)
    err = l2(s.u, ue, mesh.cell_volume)
    return (err, s, infos) if return_solver else err


def tg_advected_exact(nu, U0=(1.0, 0.5, 0.0), U=1.0):
    """The TG vortex carried by a uniform stream: u = U0 + u_TG(x - U0 t, t), an exact solution
    on the periodic box.  Returns f(x, t) -> (u (n,3), p (n,))."""
    U0 = np.asarray(U0, float)

    def f(x, t):
        u, p = taylor_green(U=U, nu=nu, t=t)(np.asarray(x) - U0 * t)
        return u + U0, p
    return f


def run_tg_advected(mesh, nu, T, U0=(1.0, 0.5, 0.0), cfl=0.25, h=None, return_solver=False, **solver_kw):
    """The advected TG vortex from 0 to T at fixed dt = cfl h / (1 + |U0|) (h: default the
    mesh's median centroid distance); L2 velocity error against the exact solution."""
    ex = tg_advected_exact(nu, U0)
    s = FlowSolver(mesh, 1.0, nu, {}, **solver_kw)
    s.set_initial(lambda x: ex(x, 0.0))
    h = float(np.median(s.geom.dn[: s.geom.ni])) if h is None else float(h)
    n = int(np.ceil(T / (cfl * h / (1.0 + np.linalg.norm(U0)))))
    run_steps(FlowStepper(s), n, T / n)  # the driver loop: n steps of T / n
    err = l2(s.u, ex(mesh.cell_centroid, s.t)[0], mesh.cell_volume)
    return (err, s) if return_solver else err


def observed_orders(h, e):
    """Pairwise log-log slopes of e over h (h decreasing)."""
    h = np.asarray(h, float)
    e = np.asarray(e, float)
    return np.log(e[:-1] / e[1:]) / np.log(h[:-1] / h[1:])


#: amplitude a of the grading map x -> x + a sin(x) of the graded Taylor-Green meshes: cell size
#: ratio (1 + a) / (1 - a) = 1.67 across the box (issue #14 asks >= 1.5)
TG_GRADING = 0.25


def graded(x, a=TG_GRADING):
    """The periodic grading map of [0, 2 pi] onto itself, x + a sin(x) (x and y)."""
    x = np.array(x, float)
    x[..., :2] = x[..., :2] + a * np.sin(x[..., :2])
    return x


def tg_graded_delaunay_mesh(N, workdir, a=TG_GRADING):
    """Frontal-Delaunay prisms of ``tg_delaunay_mesh`` with their nodes moved by ``graded``:
    cells (1 + a)/(1 - a) times larger at x, y = 0 than at pi (dx'/dx = 1 + a cos x) (the map keeps the periodic
    node matching)."""
    from pathlib import Path

    import gmsh

    from ufvm.case.loader import build_shipped_mesh
    from ufvm.mesh import load

    msh = build_shipped_mesh("taylor_green_box", f"{N}x1-prism", Path(workdir) / f"tg{N}.msh")
    out = Path(workdir) / f"tg{N}-graded.msh"
    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.open(str(msh))
        tags, xyz, _ = gmsh.model.mesh.getNodes()
        new = graded(xyz.reshape(-1, 3), a)
        for t, x in zip(tags, new):
            gmsh.model.mesh.setNode(int(t), list(x), [])
        gmsh.write(str(out))
    finally:
        gmsh.finalize()
    return load(out, periodic=["xmin:xmax", "ymin:ymax", "zmin:zmax"], cache=False)


def tg_graded_tet_mesh(N, a=TG_GRADING):
    """``tg_mesh(N, "tet")`` with its nodes moved by ``graded`` (size ratio (1 + a)/(1 - a))."""
    from ufvm.mesh.build import build_mesh  # noqa: F401  (the box builder's own path)
    import ufvm.mesh.generate as G

    grid = G._grid
    try:
        G._grid = lambda *args, **kw: graded(grid(*args, **kw), a)
        return tg_mesh(N, "tet")
    finally:
        G._grid = grid
