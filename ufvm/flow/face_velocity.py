"""The predicted face velocity u^_N of the fractional step (Finn, Shams & Apte 2010, appendix
A.2-A.4): one scheme per name, selected by the FlowSolver option and case key
``solver.face_interp``.

The paper forms u^_N by interpolating the cell velocity u^ = u* + dt/rho^{n+1} grad p^n (A.2)
to the faces (A.3/A.4: "paper").  The other schemes carry or re-impose the face velocity of
the last projection so that the pressure is not decoupled on the grid scale (docs/decisions.md
"face velocity on skewed cells", "relaxed face velocity on non-orthogonal cells",
"consistent face-velocity scheme").  With g_N = dp^n/dN the compact face-normal pressure
gradient of the last projection (the one A.7 adds back) and mean(.).N the A.4 interpolation:

  compact     u^_N = mean(u*).N + dt/rho_f g_N
  increment   u^_N = u_N^n + mean(u* - u^n).N + dt/rho_f g_N
  paper       u^_N = mean(u^).N                                          (A.3/A.4)
  relaxed     u^_N = mean(u*).N + e^{-dt/tau} delta^n - (1 - e^{-dt/tau}) lambda/rho_f D^n
                     + dt/rho_f g_N,  delta = u_N - mean(u).N,  D = g_N - mean(grad p).N
  consistent  u^_N = u_N^n + mean(u** - u^n + dt/rho G^n).N   (cell_velocity "faces" only)
  relaxed2    u^_N as relaxed; A.5's non-orthogonal correction k.grad p from the least-squares
              gradient of p extrapolated to n+1, then A.5 solved once more with the gradient
              of that pressure (second order in dt where the lagged A.6 gradient is first order)

(on every boundary face other than a pressure face, u^_N = mean(u*).N, the prescribed value).
Each scheme is a ``FaceVelocityScheme`` whose ``predict(solver, s)`` returns u^_N (F,) from
the solver's state at t^n and the step's fields ``s`` (``ufvm.flow.solver.StepState``: dt,
ustar, uhat, ub_n, ub_n1, rho_n1, rf_n1, Gu, M, dinv).  ``resolve_face_interp`` turns
"auto" into a scheme by the mesh's geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ufvm.registry import Registry, UnknownNameError


@dataclass(frozen=True)
class FaceVelocityScheme:
    name: str
    predict: Callable  # (solver, s: StepState) -> u^_N (F,)
    equation: str  # the scheme in one line
    requires: tuple | None = None  # (cell_velocity, why): the only cell velocity it works with
    # the predictor as the face velocities carry it, u~*(solver, s, ustar), for the predictor's
    # time-centred non-orthogonal correction passes (None: u* itself)
    predictor: Callable | None = None
    # the A.5 non-orthogonal correction from grad p extrapolated to n+1, 2 G^n - G^{n-1}
    # (on meshes without tetrahedra), instead of the lagged G^n
    extrapolate_nonorth: bool = False
    # A.5's non-orthogonal correction from 2 G^n - G^{n-1} on every mesh, then A.5 solved once
    # more with the correction from the gradient of that pressure (one Picard pass): second
    # order in dt where the lagged G^n is first order (tets)
    nonorth_picard: bool = False


FACE_VELOCITY: Registry[FaceVelocityScheme] = Registry("face velocity scheme")


def _scheme(name, equation, **kw):
    def deco(fn):
        FACE_VELOCITY.register(name)(FaceVelocityScheme(name, fn, equation, **kw))
        return fn
    return deco


def resolve_face_interp(name, geom, cell_velocity) -> str:
    """The scheme name for the option ``face_interp`` (``name``) on a mesh of Geometry
    ``geom`` with the (resolved) ``cell_velocity``: "auto" picks by geometry, a registered name
    is checked against the cell velocity it needs.  ValueError for an unknown name (with the
    closest registered one)."""
    if name != "auto":
        try:
            FACE_VELOCITY.get(name)
        except UnknownNameError as e:
            raise ValueError(f"face_interp: {e}; or 'auto' (picked by the mesh)") from None
    if name == "auto":
        name = auto_face_interp(geom, cell_velocity)
    need = FACE_VELOCITY.get(name).requires
    if need is not None and cell_velocity != need[0]:
        raise ValueError(f"face_interp {name!r} needs cell_velocity {need[0]!r} ({need[1]})")
    return name


def auto_face_interp(geom, cell_velocity) -> str:
    """face_interp "auto" (the measured choices, docs/decisions.md):

    * cell_velocity "faces": "consistent".  The face velocity is the prognostic variable,
      carried by increments (compact and relaxed re-impose the interpolation of the cells every
      step); "consistent" is the increment of the pressure-free predictor with its implicit half
      at the face-consistent state (second order in dt where "increment" is first order:
      "consistent face-velocity scheme").
    * cell_velocity "a8", orthogonal cells whose face centroids sit at the midpoint of the two
      cell centroids (uniform hex): "compact", second order in time with no face memory.
    * orthogonal skewed or graded cells (split boxes, graded hex): "increment"; there the compact
      re-interpolation re-imposes the skewed-face error every step and has no pressure
      stabilisation at steady state ("face velocity on skewed cells").
    * non-orthogonal cells (tets, Delaunay prisms): "relaxed" with the strain-time memory; the
      increment's frozen memory does not converge once the flow pattern moves ("relaxed face
      velocity on non-orthogonal cells")."""
    if cell_velocity == "faces":
        return "consistent"
    if geom.orthogonal:
        return "compact" if not geom.skewed else "increment"
    return "relaxed"


@_scheme("compact", "u^_N = mean(u*).N + dt/rho_f dp^n/dN")
def compact(solver, s):
    """The old pressure gradient removed at the face with the compact gradient that A.7 adds
    back (docs/decisions.md); no face memory."""
    Gus = solver._grad_dirichlet(s, s.ustar, s.ub_n1) if solver.skew else None
    return np.where(solver._free_faces(), solver._interp_uN(s.ustar, s.ub_n1, Gus) + s.dt / s.rf_n1 * solver.gN,
                    solver._interp_uN(s.ustar, s.ub_n1))


@_scheme("increment", "u^_N = u_N^n + mean(u* - u^n).N + dt/rho_f dp^n/dN")
def increment(solver, s):
    """The face velocity of the last projection carried by the interpolated increment of the
    predictor."""
    du_c = s.ustar - solver.u
    du_b = s.ub_n1 - s.ub_n
    Gus = solver._grad_dirichlet(s, du_c, du_b) if solver.skew else None
    inc = solver._interp_uN(du_c, du_b, Gus)
    return np.where(solver._free_faces(), solver.uN + inc + s.dt / s.rf_n1 * solver.gN, solver._interp_uN(s.ustar, s.ub_n1))


@_scheme("paper", "u^_N = mean(u^).N (A.3/A.4)")
def paper(solver, s):
    """The paper's A.3/A.4: the cell velocity u^ of A.2 interpolated to the faces."""
    Guh = solver._grad_dirichlet(s, s.uhat, s.ub_n1) if solver.skew else None
    return solver._interp_uN(s.uhat, s.ub_n1, Guh)


@_scheme("relaxed", "u^_N = mean(u*).N + e^{-dt/tau} delta^n - (1 - e^{-dt/tau}) lambda/rho_f D^n + dt/rho_f dp^n/dN")
def relaxed(solver, s):
    """The face memory delta = u_N - mean(u).N relaxes towards the Rhie-Chow offset
    -lambda/rho D, D = g_N - mean(grad p).N, over a time tau (exponential integrator;
    ``FlowSolver._relax_weights``: a fixed face_tau, or face_tau_strain / max|grad u|)."""
    g = solver.geom
    ni = g.ni
    if solver.skew:
        Gus = solver._grad_dirichlet(s, s.ustar, s.ub_n1)
        inc = solver._interp_uN(s.ustar, s.ub_n1, Gus) - solver._interp_uN(solver.u, s.ub_n, s.Gu)
        delta = solver.uN - solver._interp_uN(solver.u, s.ub_n, s.Gu)
    else:
        inc = solver._interp_uN(s.ustar - solver.u, s.ub_n1 - s.ub_n)
        delta = solver.uN - solver._interp_uN(solver.u, s.ub_n)
    D = solver.gN - solver._interp_uN(solver.grad_p, solver.grad_p[g.owner[ni:]])
    w, wl = solver._relax_weights(s.dt, s.Gu)  # 1 - e^{-dt/tau}, (1 - e^{-dt/tau}) lambda
    return np.where(solver._free_faces(), solver.uN + inc + s.dt / s.rf_n1 * solver.gN - w * delta - wl / s.rf_n1 * D,
                    solver._interp_uN(s.ustar, s.ub_n1))


@_scheme("relaxed2", "u^_N as relaxed; A.5's non-orthogonal correction k.grad p from the extrapolated p, then one re-solve",
         nonorth_picard=True)
def relaxed2(solver, s):
    """"relaxed" (the same face memory and weights) with the A.5 non-orthogonal correction
    second order in dt (``nonorth_picard``, ``FlowSolver._solve_pressure``): k.mean(grad p) from
    the least-squares gradient of 2 p^n - p^{n-1}, then A.5 solved once more with the gradient
    of the pressure found.  The lagged A.6 gradient of "relaxed" leaves an O(dt) pressure error
    dt L^-1 div(A k.d(grad p)/dt) that A.8 accumulates (tets: time orders 1.12, 1.23 -> 2.02, 2.09,
    docs/decisions.md "second order in time on every mesh").  On orthogonal meshes (no
    correction) it is "relaxed", bit for bit."""
    return relaxed(solver, s)


def consistent_predictor(solver, s, ustar):
    """face_interp "consistent": u~* = fit(u_N^n + mean(u* - u^n + dt/rho G^n).N) - dt/rho G^n,
    the predictor as the face velocities carry it (G^n: the predictor's cell pressure
    gradient; fit: ``Geometry.face_recon``)."""
    g = solver.geom
    Gr = (s.dt / s.rho_n1)[:, None] * solver.grad_p
    uh = np.where(solver._free_faces(), solver.uN + solver._interp_uN(ustar - solver.u + Gr, s.ub_n1 - s.ub_n),
                  solver._interp_uN(ustar, s.ub_n1))
    return g.face_recon(uh, quadratic=solver.fit_quadratic) - Gr


@_scheme("consistent", "u^_N = u_N^n + mean(u** - u^n + dt/rho G^n).N", requires=("faces", "it advances the face velocity"),
         predictor=consistent_predictor, extrapolate_nonorth=True)
def consistent(solver, s):
    """u^_N = u_N^n + mean(u** - u^n + dt/rho G^n).N with G^n the cell pressure gradient the
    predictor used and u** the predictor whose implicit half is taken at the face-consistent
    u~* = fit(u^_N) - dt/rho G^n (one explicit pass).

    The implicit half H = M - rho V/dt re-taken at the face-consistent predictor,
    rho V/dt u** + H u~* = rhs = M u*:  u** = u* + w dt/(rho V) H (u* - u~*), limited by
    w = min(1, beta^-2), beta = dt diag(H)/(rho V) the cell's implicit (viscous) number: the
    full pass where beta <= 1, bounded where beta >> 1 (unlimited it blows up at viscous
    CFL > ~1; w = 1/(1 + beta) or 1/(1 + beta^2) cost the time order on split-box prisms,
    1.41/1.78 and 1.39/1.76)."""
    dt, ustar = s.dt, s.ustar
    Gr = (dt / s.rho_n1)[:, None] * solver.grad_p
    du_b = s.ub_n1 - s.ub_n
    uh_fixed = solver._interp_uN(ustar, s.ub_n1)
    dlt = ustar - consistent_predictor(solver, s, ustar)
    Dl = s.rho_n1 * solver.geom.volume / dt
    beta = np.maximum(1.0 / (s.dinv * Dl) - 1.0, 0.0)
    w = np.minimum(1.0, 1.0 / np.maximum(beta * beta, 1e-300))
    ustar2 = ustar + (w / Dl)[:, None] * (s.M @ dlt - Dl[:, None] * dlt)  # u**
    return np.where(solver._free_faces(), solver.uN + solver._interp_uN(ustar2 - solver.u + Gr, du_b), uh_fixed)


#: the schemes with the relaxed face memory (face_tau, face_lambda, face_tau_strain apply)
RELAXED = ("relaxed", "relaxed2")


def relaxation_weights(dt, face_tau, face_lambda, face_tau_strain, strain):
    """"relaxed": (1 - e^{-dt/tau}, (1 - e^{-dt/tau}) lambda) for a fixed ``face_tau`` (lambda =
    ``face_lambda``), or for tau = face_tau_strain / ``strain`` (lambda = tau; strain = 0 gives
    the limits 0 and dt, i.e. the increment form while the liquid is at rest)."""
    if face_tau is not None:
        a = math.exp(-dt / face_tau)
        return 1.0 - a, (1.0 - a) * face_lambda
    x = dt * strain / face_tau_strain  # dt / tau
    if x <= 0.0:
        return 0.0, dt
    w = -math.expm1(-x)
    return w, dt * w / x


def relaxed_times(face_interp, face_tau, face_lambda, face_tau_strain):
    """The relaxed scheme's times, checked: (face_tau [s] or None, face_lambda [s],
    face_tau_strain [-]).  face_lambda defaults to face_tau; the lagged Rhie-Chow offset is
    unstable for face_lambda >= 2 face_tau."""
    relaxed = face_interp in RELAXED
    if relaxed and face_tau is not None and not float(face_tau) > 0:
        raise ValueError(f"face_interp 'relaxed' needs face_tau > 0 [s] (or None: face_tau_strain strain times), got {face_tau!r}")
    if relaxed and face_tau is None and face_lambda is not None:
        raise ValueError("face_lambda needs a fixed face_tau (with face_tau = None, lambda = tau)")
    if not float(face_tau_strain) > 0:
        raise ValueError(f"face_tau_strain must be > 0, got {face_tau_strain!r}")
    tau = None if face_tau is None else float(face_tau)
    lam = tau if face_lambda is None else float(face_lambda)
    if relaxed and tau is not None and not lam < 2.0 * tau:
        raise ValueError(f"face_lambda = {lam} must be < 2 face_tau = {2 * tau} (the lagged Rhie-Chow offset is unstable beyond)")
    return tau, lam, float(face_tau_strain)
