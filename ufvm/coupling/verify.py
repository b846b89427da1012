"""Verification of the reaction force against an analytic flow (section III.B, Rankine vortex).

A bubble sits at a known position in the analytic Rankine vortex (eqs 24-25); its forces
F_P, F_D, F_L, F_AM (eqs 5-10, :func:`ufvm.bubbles.forces.forces_numpy`) are evaluated with the
exact liquid fields there, and the coupling distributes the reaction R = -(F_P + F_D + F_L +
F_AM) (eq. 13) on the mesh.  Measured:

* ``total_error``    |sum_c V_c f_c - R| / |R|: momentum conservation, round-off by A.10;
* ``torque_error``   error of the angular-momentum source about the vortex axis,
                     |sum_c V_c (x_c - x_0) x f_c - (x_b - x_0) x R| / (|x_b - x_0| |R|)
                     (normalised by arm times force: R is nearly radial, so (x_b - x_0) x R
                     itself is tiny): at most the kernel's first-moment error |m1| / arm;
* ``centroid_error`` |m1| / sigma, the offset of the discrete kernel centroid from x_b;
* ``l2_error``       || f - f_cont || / || f_cont || over the cells, f_cont = R G_cont(x_c)
                     with G_cont the continuum limit of the kernel used (same cutoff and taper,
                     normalised by the integral, summed over periodic images): the
                     discretisation error of the kernel, which converges with sigma / h at
                     fixed sigma.

:func:`rankine_reaction_study` runs this over mesh resolutions (sigma / h) and kernel widths.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate

from ufvm import constants as C
from ufvm.analytic.flows import RankineVortex
from ufvm.bubbles.cloud import BubbleCloud
from ufvm.bubbles.forces import BubblePhysics, forces_numpy
from ufvm.coupling.kernel import DEFAULT_CUTOFF, DEFAULT_TAPER, GaussianKernel
from ufvm.coupling.modes import make_coupling


def continuum_kernel(r2: np.ndarray, sigma: float, cutoff: float = DEFAULT_CUTOFF,
                     taper: str = DEFAULT_TAPER) -> np.ndarray:
    """The continuum limit of the discrete kernel: (exp(-r^2/2s^2) - c) on r < cutoff s
    (c = exp(-cutoff^2/2) for the "shift" taper, 0 for "none"), normalised to integral 1."""
    c = math.exp(-0.5 * cutoff**2) if taper == "shift" else 0.0
    R = cutoff * sigma
    norm = 4 * math.pi * integrate.quad(lambda r: r * r * (math.exp(-0.5 * r * r / sigma**2) - c), 0, R)[0]
    r2 = np.asarray(r2, dtype=np.float64)
    return np.where(r2 < R * R, np.maximum(np.exp(-0.5 * r2 / sigma**2) - c, 0.0), 0.0) / norm


def continuum_second_moment(sigma: float, cutoff: float = DEFAULT_CUTOFF, taper: str = DEFAULT_TAPER) -> float:
    """<|x - x_b|^2> of :func:`continuum_kernel` (3 sigma^2 for the untruncated Gaussian)."""
    c = math.exp(-0.5 * cutoff**2) if taper == "shift" else 0.0
    R = cutoff * sigma
    g = lambda r: math.exp(-0.5 * r * r / sigma**2) - c  # noqa: E731
    return integrate.quad(lambda r: r**4 * g(r), 0, R)[0] / integrate.quad(lambda r: r**2 * g(r), 0, R)[0]


def local_box(x_b, sigma: float, cells_per_sigma: float, kind: str = "hex", jitter: float = 0.0,
              cutoff: float = DEFAULT_CUTOFF, margin: float = 1.0, seed: int = 0,
              offset=(0.37, 0.21, 0.13)):
    """A box mesh around x_b that holds the kernel support (half size (cutoff + margin)
    sigma), hex spacing sigma / cells_per_sigma (rounded to whole cells), shifted by
    ``offset`` cells so that x_b is at no symmetry point of the lattice."""
    from ufvm.mesh.generate import box

    half = (cutoff + margin) * sigma
    n = max(2, int(round(2 * half * cells_per_sigma / sigma)))
    dx = 2 * half / n
    c = np.asarray(x_b, dtype=np.float64) + dx * np.asarray(offset, dtype=np.float64)
    return box(n, n, n, lo=tuple(c - half), hi=tuple(c + half), periodic="", kind=kind,
               jitter=jitter, seed=seed)


def rankine_reaction_check(mesh, flow: RankineVortex | None = None, x_b=None,
                           d_b: float = C.RANKINE_D_B, rho_b: float = C.RANKINE_RHO_B,
                           slip=(0.0, 0.0, 0.0), width: float = 1.0, unit: str = "cells",
                           mode: str = "two-way", physics: BubblePhysics | None = None,
                           **kernel_kw) -> dict:
    """Reaction force of one bubble in the analytic Rankine vortex distributed on ``mesh``.

    x_b defaults to r = 0.95 r_c, theta = 0 (section III.B) at the mesh's mid z; the bubble
    velocity is the liquid velocity plus ``slip`` (zero slip: F_D = F_L = 0, the reaction is
    pressure + added mass).  Returns the analytic reaction and the errors of the module
    docstring, plus sigma, h (local cell size) and sigma/h."""
    flow = flow or RankineVortex()
    if x_b is None:
        zmid = float(mesh.bbox[:, 2].mean())
        x_b = flow.point(C.RANKINE_R0_OVER_RC * flow.rc, 0.0, zmid)
    x_b = np.asarray(x_b, dtype=np.float64).reshape(1, 3)
    ul, wl, dul, gp = flow.fields(x_b)
    ub = ul + np.asarray(slip, dtype=np.float64)
    phys = physics or BubblePhysics(rho_l=flow.rho_l, mu_l=flow.mu_l)
    _, forces = forces_numpy(ub, d_b, rho_b, ul, wl, dul, gp, phys)
    cloud = BubbleCloud.create(x_b, ub, d=d_b, rho=rho_b)
    cloud.set_force_avg(forces)
    R = cloud.reaction()[0]
    kern = GaussianKernel(mesh, width=width, unit=unit, **kernel_kw)
    cpl = make_coupling(mode, mesh, kernel=kern, theta_min=0.0)
    out = cpl.evaluate(cloud)
    W = out.weights_force
    V = mesh.cell_volume
    total = V @ out.f
    x0 = np.array([flow.center[0], flow.center[1], 0.0])
    arm = x_b[0] - x0
    arm[2] = 0.0
    rel = mesh.cell_centroid - x0
    rel[:, 2] = 0.0
    t_exact = np.cross(arm, R)
    if mesh.periodic:  # image-aware: sum_c V_c (x_c - x0) x f_c = (x_b + m1 - x0) x R
        a = arm + W.m1[0] * np.array([1.0, 1.0, 0.0])
        t_mesh = np.cross(a, R)
    else:
        t_mesh = (V[:, None] * np.cross(rel, out.f)).sum(axis=0)
    sigma = float(W.sigma[0])
    g_cont = np.zeros(mesh.n_cells)
    for s in kern._shifts(kern.cutoff * sigma):  # periodic images, as the discrete kernel
        d2 = ((mesh.cell_centroid - (W.x[0] + s)) ** 2).sum(axis=1)
        g_cont += continuum_kernel(d2, sigma, kern.cutoff, kern.taper)
    f_cont = g_cont[:, None] * R[None, :]
    l2 = math.sqrt(float(V @ ((out.f - f_cont) ** 2).sum(axis=1)) / float(V @ (f_cont**2).sum(axis=1)))
    return {
        "x_b": x_b[0], "reaction": R, "forces": forces[0], "mesh_total": total,
        "total_error": float(np.linalg.norm(total - R) / np.linalg.norm(R)),
        "torque_exact": t_exact, "torque_mesh": t_mesh,
        "torque_error": float(np.linalg.norm(t_mesh - t_exact) / (np.linalg.norm(arm) * np.linalg.norm(R))),
        "centroid_error": float(np.linalg.norm(W.m1[0]) / sigma),
        "l2_error": l2, "sigma": sigma, "h": float(W.h[0]), "sigma_over_h": sigma / float(W.h[0]),
        "cells": int(W.ptr[1] - W.ptr[0]),
    }


def rankine_reaction_study(sigma: float = 2 * C.RANKINE_D_B, cells_per_sigma=(0.75, 1.0, 1.5, 2.0),
                           kind: str = "hex", jitter: float = 0.0, slip=(0.0, 0.0, 0.0), **kw) -> list[dict]:
    """:func:`rankine_reaction_check` at fixed absolute sigma on local boxes refined so that
    sigma / h_hex = each of ``cells_per_sigma`` (mesh convergence at fixed kernel width).
    For convergence in kernel width at a fixed mesh, call the check with several widths."""
    flow = kw.pop("flow", None) or RankineVortex()
    x_b = flow.point(C.RANKINE_R0_OVER_RC * flow.rc, 0.0, 0.0)
    rows = []
    for cps in cells_per_sigma:
        m = local_box(x_b, sigma, cps, kind=kind, jitter=jitter, cutoff=kw.get("cutoff", DEFAULT_CUTOFF))
        r = rankine_reaction_check(m, flow=flow, x_b=x_b, slip=slip, width=sigma, unit="m", **kw)
        r["cells_per_sigma"] = cps
        r["n_cells"] = m.n_cells
        rows.append(r)
    return rows
