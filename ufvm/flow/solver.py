"""FlowSolver: the variable-density fractional-step finite-volume solver of the appendix
(Finn, Shams & Apte 2010, Steps 2-7, eqs A.1-A.8, time staggering of Fig. 22).

Storage (Fig. 22): u (cells), u_N (faces) and p at t^n; rho = rho_l Theta_l at t^{n+1/2}
(and the previous t^{n-1/2}); rho^n = (rho^{n-1/2} + rho^{n+1/2})/2, rho^{n+1} likewise.

One ``step(dt)`` from t^n to t^{n+1}:
  A.1  Crank-Nicolson momentum predictor u*: convection with the arithmetic-mean face
       velocity (Mahesh et al. 2004, kinetic-energy conserving) advected by
       u_N^{n+1/2} = 1.5 u_N^n - 0.5 u_N^{n-1} (second order, discretely divergence free);
       viscous mu_f (grad u).N A half implicit / half explicit, transpose term and the
       non-orthogonal correction explicit (extrapolated to n+1/2); old pressure gradient and
       body force f^{n+1/2} explicit.  The three components share one matrix, solved by
       BiCGSTAB with a Jacobi preconditioner (docs/decisions.md "Momentum solver").
  A.2  u^ = u* + dt/rho^{n+1} grad p^n
  A.3/4 u^_N = mean(u^).N on faces; dp/dN = (p_nb - p_cv)/dn  (+ deferred non-orthogonal
       correction k.grad p, k = N - d/dn, with grad p extrapolated to n+1)
  A.5  sum_f dt dp/dN A = sum_f rho_f^{n+1} u^_N A + V (rho^{n+3/2} - rho^{n+1/2})/dt, a
       constant-coefficient Laplacian: pyamg hierarchy once, CG + V-cycle every step
  A.6  cell grad p from the face-normal gradients by area-weighted least squares
  A.7  u_N^{n+1} = u^_N - dt/rho_f dp/dN        A.8  u^{n+1} = u^ - dt/rho^{n+1} grad p^{n+1}
``step`` runs them as named sub-steps, each passing a ``StepState`` on: ``_begin_step`` (Fig. 22
densities, boundary values, u_N^{n+1/2}), ``_predict_momentum`` (A.1), ``_predict_face_velocity``
(A.2-A.4: the face_interp scheme of ufvm.flow.face_velocity), ``_solve_pressure`` (A.5),
``_pressure_gradient`` (A.6), ``_record_impulse``, ``_correct_faces`` (A.7), ``_correct_cells``
(A.8), ``_continuity``, ``_commit``.

API
---
``FlowSolver(mesh, rho_l, mu_l, bcs=None, poisson_tol=1e-10, amg="smoothed_aggregation",
momentum_tol=1e-12, nonorth="corrected", transpose=True, poisson_maxiter=300, skew=None,
face_interp="auto", nonorth_iters=2, a6_boundary="neumann")``
  bcs: {patch name: BC object | name | table {"type": ..., ...}}; every boundary patch of the
  mesh needs one (patches merged as periodic need none).
  nonorth: "corrected" (default: deferred non-orthogonal correction k.grad p^n with the lagged
  cell gradient in the Poisson flux, hence in A.6 and A.7, and k.mean(grad u) in the viscous
  term), "reconstruct" (two-point A.4 in the Poisson flux, the correction only in the A.6
  input and the viscous term) or "none" (plain two-point A.4 everywhere); docs/decisions.md
  "non-orthogonal correction at walls".
  face_interp: "auto" (default: "compact" on orthogonal unskewed meshes, "increment" on other
  orthogonal meshes, "relaxed" on non-orthogonal ones), "compact", "paper", "increment" or
  "relaxed" (how u^_N is formed, A.2-A.4: the schemes of ufvm.flow.face_velocity; "relaxed":
  the face memory u_N - mean(u).N relaxes over ``face_tau`` [s], or without it over
  ``face_tau_strain`` / max|grad u|, to the Rhie-Chow offset -lambda/rho (g_N - mean(grad p).N),
  lambda = face_lambda or tau: second order in time on prisms, where increment is not;
  docs/decisions.md "relaxed face velocity"); "relaxed2": relaxed with the A.5 non-orthogonal
  correction from the least-squares gradient of the extrapolated pressure and one re-solve
  (second order in time on tets too; two pressure solves per step).
  skew: skewness correction of the A.4 interpolation (default off).
  cell_velocity: "auto" (default: "a8" on every mesh), "a8" (A.8) or "faces" (u^{n+1} = the
  least-squares fit of a linear field to the face velocities u_N^{n+1} over two cell rings,
  ``Geometry.face_recon(quadratic=False)``; the "auto" choices are then face_interp
  "consistent", pressure_gradient "fit" and convection_face "centroid"): second order in space
  and time on prisms where A.8 is first order; docs/decisions.md "cell velocity from the face
  velocities" and "consistent face-velocity scheme".
  face_interp "consistent" (with cell_velocity "faces" only): u^_N = u_N^n + mean(u** - u^n +
  dt/rho G^n).N, G^n the predictor's cell pressure gradient, u** the predictor with its implicit
  half re-evaluated explicitly at the face-consistent u~* = fit(u^_N) - dt/rho G^n.
  pressure_gradient "fit": the cell pressure gradient fitted to the face-normal gradients like
  the velocity (``Geometry.face_recon`` over internal and pressure faces).
  convection_face: "auto", "mean" (skew-symmetric) or "centroid" (the mean moved to the face
  centroid with the extrapolated grad u^{n+1/2}).
  a6_boundary: A.6 rows of wall faces: "neumann" (P' = 0, default), "lsq", "lagged", "drop".
  All choices are measured in docs/decisions.md.
Attributes (current time level t^n): ``u`` (n,3), ``p`` (n,) dynamic pressure, ``uN`` (F,)
face-normal velocity, ``grad_p`` (n,3), ``theta`` (n,) and ``rho`` (n,) at t^{n+1/2},
``t``, ``nstep``; ``geom`` (fv Geometry).
Methods: ``step(dt, t=None, theta_new=None, body_force=None) -> StepInfo``,
``cfl(dt)``, ``dt_for_cfl(cfl, dt_max=inf)``, ``kinetic_energy()``, ``continuity_residual()``,
``state()`` / ``set_state(d)`` (bitwise restart), ``set_initial(name_or_callable, **params)``,
``interp_fields()``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from ufvm.fv import kernels as K
from ufvm.fv.fvc import Geometry
from ufvm.fv.fvm import Pattern, convection_diffusion_matrix, neg_laplacian
from ufvm.fv.krylov import bicgstab3
from ufvm.flow.bc import make_bc
from ufvm.flow.face_velocity import FACE_VELOCITY, RELAXED, relaxation_weights, relaxed_times, resolve_face_interp
from ufvm.flow.poisson import PoissonSolver

log = logging.getLogger("ufvm.flow")

DIRICHLET, SLIP, PRESSURE = 0, 1, 2
VTK_TETRA = 10  # VTK cell type of a tetrahedron (mesh.cell_type)
_KIND = {"dirichlet": DIRICHLET, "slip": SLIP, "pressure": PRESSURE}


@dataclass
class StepInfo:
    t: float  # time reached t^{n+1}
    dt: float
    momentum_iterations: list  # BiCGSTAB iterations per component
    momentum_residual: float  # max relative residual of the three solves
    poisson_iterations: int
    poisson_residual: float  # ||b - A p|| / ||b||
    continuity_residual: float  # max_c |sum_f rho_f u_N A + V drho/dt| / max_c sum_f |rho_f u^_N A|
    cfl: float
    timings: dict = field(default_factory=dict)  # seconds: momentum, poisson, gradients, total


@dataclass
class StepState:
    """The fields one ``FlowSolver.step`` (t^n -> t^{n+1}) hands from one sub-step to the next;
    per cell (n, ...), per face (F, ...) or per boundary face (nb = F - n_internal, ...).  The
    face-velocity schemes (ufvm.flow.face_velocity) read it."""

    dt: float
    t: float  # t^n
    theta_new: np.ndarray  # Theta_l at t^{n+3/2} (n,)
    rho_new: np.ndarray  # rho at t^{n+3/2} (n,)
    rho_n: np.ndarray  # rho^n = (rho^{n-1/2} + rho^{n+1/2}) / 2 (n,)
    rho_n1: np.ndarray  # rho^{n+1} = (rho^{n+1/2} + rho^{n+3/2}) / 2 (n,)
    rf_n: np.ndarray  # rho^n on the faces (arithmetic mean; the owner's on boundary faces) (F,)
    rf_n1: np.ndarray  # rho^{n+1} on the faces (F,)
    ub_n: np.ndarray  # boundary face velocity at t^n (nb, 3)
    ub_h: np.ndarray  # ... at t^{n+1/2}
    ub_n1: np.ndarray  # ... at t^{n+1}
    m: np.ndarray = None  # advecting volumetric flux u_N^{n+1/2} A out of the owner (F,)
    Gu: np.ndarray = None  # grad u^n (n, 3, 3), [c, i, j] = du_i/dx_j
    M: object = None  # A.1 matrix (CSR, the same for the three components)
    dinv: np.ndarray = None  # 1 / diag(M) (n,)
    ustar: np.ndarray = None  # A.1 predictor u* (n, 3)
    its: list = None  # BiCGSTAB iterations of the momentum solves
    mres: float = 0.0  # their largest relative residual
    conv_b: np.ndarray = None  # convective boundary force of the predictor [N] (nb, 3)
    visc_bf: np.ndarray = None  # viscous boundary force of the predictor [N] (nb, 3)
    uhat: np.ndarray = None  # A.2 u^ = u* + dt/rho^{n+1} grad p^n (n, 3)
    uhN: np.ndarray = None  # A.3/A.4 predicted face velocity u^_N (F,)
    flux: np.ndarray = None  # A.5 mass flux rho_f u^_N A (F,)
    Gp_ext: np.ndarray = None  # grad p of the A.5 non-orthogonal correction (n, 3)
    p_new: np.ndarray = None  # A.5 p^{n+1} (n,)
    pinfo: object = None  # its PoissonSolver info (iterations, residual, rhs_norm)
    gN: np.ndarray = None  # A.4 face-normal gradient dp^{n+1}/dN (F,)
    Gp: np.ndarray = None  # cell grad p^{n+1} of A.8 (n, 3)
    pres_b: np.ndarray = None  # boundary pressure force -p_f A N [N] (nb, 3)
    uN_new: np.ndarray = None  # A.7 u_N^{n+1} (F,)
    u_new: np.ndarray = None  # A.8 u^{n+1} (n, 3)
    cres: np.ndarray = None  # continuity of u_N^{n+1} per cell [kg/s] (n,)
    tg: float = 0.0  # seconds spent in gradients
    tm: float = 0.0  # ... in the momentum predictor
    tp: float = 0.0  # ... in the pressure solve


def transpose_flux(geom, Gu, c_f):
    """Viscous transpose face flux c_f A_f (grad u)_f^T N_f (out of the owner), (F, 3), with
    (grad u)_f the mean of the two cell gradients (the owner's on boundary faces) and c_f a face
    viscosity [Pa s]; Gu[c, i, j] = du_i/dx_j.  One flux per face, added to the owner and
    subtracted from the neighbour (``geom.div``), so its sum over the cells is the boundary
    flux alone (zero in a periodic box): the term conserves momentum exactly."""
    c_f = np.asarray(c_f, float)
    if not np.any(c_f):
        return np.zeros((geom.F, 3))
    ni = geom.ni
    Gf = np.empty((geom.F, 3, 3))
    Gf[:ni] = 0.5 * (Gu[geom.owner[:ni]] + Gu[geom.neigh[:ni]])
    Gf[ni:] = Gu[geom.owner[ni:]]
    return (c_f * geom.area)[:, None] * np.einsum("fji,fj->fi", Gf, geom.normal)


#: the cell pressure gradient of A.8 (docs/decisions.md "Cell pressure gradient and momentum
#: conservation"): "a6" the paper's least-squares reconstruction from the face-normal gradients,
#: whose cell sum sum_c V_c G_c is a boundary sum (momentum conserved) on orthogonal hex grids
#: only; "a6_conservative" A.6 minus the uniform vector that makes the cell sum equal the
#: boundary pressure force (the smallest change, in the volume-weighted norm, that conserves
#: momentum exactly on any cell); "gauss" Green-Gauss of one face pressure per face
#: (conservative, more accurate on periodic tets, but measured unstable at steady state on tets);
#: "auto": a6 on orthogonal hex, a6_conservative elsewhere
PRESSURE_GRADIENT = ("auto", "a6", "a6_conservative", "gauss", "fit")

#: the cell velocity u^{n+1}: "a8" the paper's u^ - dt/rho^{n+1} grad p^{n+1}; "faces" the
#: least-squares fit of a linear field to the new face velocities u_N^{n+1} over two cell rings
#: (``Geometry.face_recon(quadratic=False)``, exact for linear fields; the quadratic fit made
#: the step unstable on the medium cylinder mesh); "auto" picks "a8" (the measured trade-off:
#: docs/decisions.md "cell velocity from the face velocities")
CELL_VELOCITY = ("auto", "a8", "faces")

#: the fit of cell vectors to face-normal components with cell_velocity "faces" (the cell
#: velocity and the "fit" pressure gradient): "linear" (12 unknowns) or "quadratic" (30, linear
#: where two rings cannot determine it), ``Geometry.face_recon``
FACE_FIT = ("linear", "quadratic")

#: the face value of the convected velocity in the momentum flux: "mean" the arithmetic mean of
#: the two cells (skew-symmetric, conserves kinetic energy exactly; Mahesh et al. 2004);
#: "centroid" the mean moved to the face centroid, + (x_f - x_mid) . grad u^{n+1/2} (second-order
#: face flux on skewed faces, not exactly skew-symmetric); "auto": centroid with cell_velocity
#: "faces", mean with "a8"
CONVECTION_FACE = ("auto", "mean", "centroid")

#: how the predicted face velocity u^_N is formed (A.2-A.4): a scheme of the registry
#: ufvm.flow.face_velocity.FACE_VELOCITY, or "auto" (picked by mesh geometry)
FACE_INTERP = ("auto", *FACE_VELOCITY)

#: "relaxed" face velocity without a fixed face_tau: the face memory relaxes over this many
#: strain times of the flow, tau = FACE_TAU_STRAIN / max|grad u| (docs/decisions.md "relaxed
#: face velocity on non-orthogonal cells")
FACE_TAU_STRAIN = 1.0

#: version of the default discretisation; bumped whenever a default that changes results
#: changes (2: face_interp "auto" and nonorth "corrected").  Studies record it with each
#: finished run and refuse to reuse runs of another version on resume.  It tracks the scheme
#: on orthogonal hex grids (the vortex-tube study's): the 2026-12-17 change of "auto" to
#: "relaxed" on non-orthogonal cells leaves those grids' results unchanged and did not bump it.
#: 3: the conservative viscous transpose flux (mu_f - mu_l), which changes volumetric runs.
SCHEME_VERSION = 3


#: the non-orthogonal correction of the face-normal gradients (module docstring, "nonorth")
NONORTH = ("corrected", "reconstruct", "none")
#: A.6 rows of the wall faces (module docstring, "a6_boundary")
A6_BOUNDARY = ("neumann", "lsq", "lagged", "drop")
#: the implicit momentum solve: the compiled Jacobi-BiCGSTAB or scipy's (``FlowSolver._solve3``)
MOMENTUM_BACKEND = ("numba", "scipy")
#: the initial guess of the A.5 solve: p extrapolated linearly in time, or p^n
POISSON_GUESS = ("extrapolate", "previous")
VTK_HEXAHEDRON = 12  # VTK cell type of a hexahedron (mesh.cell_type)


# ---------------------------------------------------------------------- the option choices
# Each "auto" option is resolved by one function here, with the measured reason for its choice.
def _check_choice(key, value, choices):
    """ValueError naming the option and its choices unless ``value`` is one of them."""
    if value not in choices:
        raise ValueError(f"{key} must be one of {', '.join(map(repr, choices))}, not {value!r}")


def resolve_nonorth(name, geom):
    """The non-orthogonal correction: as asked, "none" on orthogonal meshes (k = N - d/dn = 0
    on every face: nothing to correct)."""
    _check_choice("nonorth", name, NONORTH)
    return name if not geom.orthogonal else "none"


def resolve_cell_velocity(name):
    """cell_velocity "auto": "a8" on every mesh.  On irregular cells the A.8 cell velocity
    carries the O(h) pointwise truncation of the cell operators in modes the face velocities do
    not see (first order in h at high Reynolds number, e.g. the Rankine study), which "faces"
    removes; but "faces" is first order in dt there and loses the space order on tets, so it is
    not the default (docs/decisions.md "cell velocity from the face velocities")."""
    _check_choice("cell_velocity", name, CELL_VELOCITY)
    return "a8" if name == "auto" else name


def resolve_convection_face(name, cell_velocity):
    """convection_face "auto": the face centroid with the fitted cell velocity (whose face
    velocity is the state: the mean's O(h) skewness error in the face flux is the moving
    vortex's first order on split-box prisms); the skew-symmetric mean (exact kinetic-energy
    conservation) with A.8 (docs/decisions.md "consistent face-velocity scheme")."""
    _check_choice("convection_face", name, CONVECTION_FACE)
    if name != "auto":
        return name
    return "centroid" if cell_velocity == "faces" else "mean"


def resolve_pressure_gradient(name, mesh, geom, cell_velocity):
    """pressure_gradient "auto": A.6 on orthogonal hex grids, where its cell sum telescopes
    (sum_c V_c G_c is a boundary sum: the vortex-tube grids, uniform boxes); elsewhere A.6 with
    the uniform correction that conserves momentum (docs/decisions.md "Cell pressure gradient
    and momentum conservation").  With the fitted cell velocity, the fit to the face-normal
    gradients (the predictor's pressure gradient must interpolate back to g_N to second order,
    else the consistent face increment keeps an O(h) memory: docs/decisions.md "consistent
    face-velocity scheme")."""
    _check_choice("pressure_gradient", name, PRESSURE_GRADIENT)
    if name != "auto":
        return name
    if cell_velocity == "faces":
        return "fit"
    all_hex = bool(np.all(np.asarray(mesh.cell_type) == VTK_HEXAHEDRON))
    return "a6" if (geom.orthogonal and all_hex) else "a6_conservative"


def nonorth_extrapolates(mesh):
    """Whether a face scheme that asks for it (``FaceVelocityScheme.extrapolate_nonorth``: the
    consistent one) takes the A.5 non-orthogonal correction from grad p extrapolated to n+1: on
    meshes without tetrahedra (on tets it blows up, as with every face velocity before;
    docs/decisions.md "consistent face-velocity scheme")."""
    return not bool(np.any(np.asarray(mesh.cell_type) == VTK_TETRA))


class FlowSolver:
    __doc__ = __doc__

    def __init__(self, mesh, rho_l, mu_l, bcs=None, poisson_tol=1e-10, amg="smoothed_aggregation", momentum_tol=1e-12,
                 nonorth="corrected", transpose=True, poisson_maxiter=300, skew=None, face_interp="auto", nonorth_iters=2, a6_boundary="neumann",
                 face_tau=None, face_lambda=None, poisson_guess="extrapolate", momentum_backend="numba",
                 cell_velocity="auto", face_tau_strain=FACE_TAU_STRAIN, pressure_gradient="auto", convection_face="auto", face_fit="linear",
                 poisson_smoother="chebyshev"):
        self.mesh = mesh
        self.geom = g = Geometry(mesh)
        self.rho_l = float(rho_l)  # liquid density [kg/m^3]
        self.mu_l = float(mu_l)  # liquid dynamic viscosity [Pa s]
        self.momentum_tol = float(momentum_tol)
        self.transpose = bool(transpose)
        self.nonorth_iters = int(nonorth_iters)
        # ---- the schemes; "auto" resolved from the mesh (the measured choices: the resolve_*
        # functions above and ufvm.flow.face_velocity.auto_face_interp)
        self.nonorth = resolve_nonorth(nonorth, g)
        self.cell_velocity = resolve_cell_velocity(cell_velocity)
        self.face_interp = resolve_face_interp(face_interp, g, self.cell_velocity)
        self.convection_face = resolve_convection_face(convection_face, self.cell_velocity)
        self.pressure_gradient = resolve_pressure_gradient(pressure_gradient, mesh, g, self.cell_velocity)
        _check_choice("face_fit", face_fit, FACE_FIT)
        self.face_fit = face_fit
        self.fit_quadratic = face_fit == "quadratic"
        self._nonorth_extrapolate = nonorth_extrapolates(mesh)
        self.face_tau, self.face_lambda, self.face_tau_strain = relaxed_times(self.face_interp, face_tau, face_lambda, face_tau_strain)
        _check_choice("momentum_backend", momentum_backend, MOMENTUM_BACKEND)
        self.momentum_backend = momentum_backend
        _check_choice("poisson_guess", poisson_guess, POISSON_GUESS)
        self.poisson_guess = poisson_guess
        # skewness correction of the A.4 interpolation (x_f - x_mid).grad u.N: off by default
        # (unstable on randomly jittered prisms, docs/decisions.md "non-orthogonal cells")
        self.skew = False if skew is None else bool(skew)
        self._set_boundaries(bcs)
        _check_choice("a6_boundary", a6_boundary, A6_BOUNDARY)
        self.a6_boundary = a6_boundary
        if a6_boundary == "drop":
            # A.6 over the faces whose normal pressure gradient is known (internal, pressure)
            g.set_reconstruct_faces(self.is_pres.copy())
        self._build_operators(poisson_tol, amg, poisson_maxiter, poisson_smoother)
        self._log_schemes(face_interp, pressure_gradient, cell_velocity, convection_face)
        self._init_state()

    def _set_boundaries(self, bcs):
        """The boundary condition of every patch ({patch: BC | name | table}), and per
        boundary face its kind (``bkind``, masks ``is_dir``/``is_slip``/``is_pres``) and the
        prescribed pressure (``p_bnd``)."""
        mesh, ni = self.mesh, self.geom.ni
        bcs = dict(bcs or {})
        self.bcs = {}
        self.bkind = np.full(self.geom.F - ni, -1, dtype=np.int64)  # per boundary face: DIRICHLET/SLIP/PRESSURE
        self.p_bnd = np.zeros(self.geom.F - ni)  # Dirichlet pressure value on "pressure" faces
        for name, (a, b) in mesh.patch_slices.items():
            if b == a:
                continue
            if name not in bcs:
                raise ValueError(f"no boundary condition for patch {name!r} (patches: {', '.join(mesh.patch_names)})")
            bc = make_bc(bcs[name])
            if bc.kind == "periodic":
                raise ValueError(f"patch {name!r} is 'periodic' but the mesh has unmerged faces there; load the mesh with periodic=[...]")
            self.bcs[name] = bc
            self.bkind[a - ni : b - ni] = _KIND[bc.kind]
            if bc.kind == "pressure":
                self.p_bnd[a - ni : b - ni] = bc.p_value
        for name in bcs:
            if name not in mesh.patch_slices and make_bc(bcs[name]).kind != "periodic":
                raise ValueError(f"boundary condition for unknown patch {name!r} (patches: {', '.join(mesh.patch_names)})")
        self.is_dir = self.bkind == DIRICHLET
        self.is_slip = self.bkind == SLIP
        self.is_pres = self.bkind == PRESSURE

    def _build_operators(self, poisson_tol, amg, poisson_maxiter, poisson_smoother):
        """The operators built once: the matrix pattern, A/dn, the A.5 Laplacian and its AMG
        solver (singular without a pressure face)."""
        g = self.geom
        ni = g.ni
        self.pattern = Pattern(g)
        self.coef = g.area / g.dn  # A_f / dn_f
        self.lap = neg_laplacian(self.pattern, g, self.coef[:ni], np.where(self.is_pres, self.coef[ni:], 0.0))
        self.singular = not self.is_pres.any()
        # poisson_smoother: "chebyshev" (thread-parallel; its Lanczos set-up is slow on large
        # meshes: 44 s at 1e6 cells) or "gauss_seidel" (serial sweeps, 7.4 s set-up at 1e6)
        self.poisson = PoissonSolver(self.lap, self.singular, tol=poisson_tol, amg=amg, maxiter=poisson_maxiter,
                                     smoother=poisson_smoother)

    def _log_schemes(self, face_interp, pressure_gradient, cell_velocity, convection_face):
        """One log line of the schemes in use (the options as asked: "[auto]" marks a choice
        made from the mesh)."""
        g = self.geom
        tau = ""
        if self.face_interp in RELAXED:
            tau = f", tau = {self.face_tau:g} s" if self.face_tau is not None else f", tau = {self.face_tau_strain:g} / max|grad u|"
        auto = {k: " [auto]" if v == "auto" else "" for k, v in (("fi", face_interp), ("pg", pressure_gradient),
                                                                 ("cv", cell_velocity), ("cf", convection_face))}
        log.info("flow scheme: face_interp %s%s%s, pressure_gradient %s%s, nonorth %s; cells: max d-N angle %.3g deg, %s",
                 self.face_interp, auto["fi"], tau, self.pressure_gradient, auto["pg"], self.nonorth,
                 float(g.nonorth_deg.max()), "skewed" if g.skewed else "unskewed")
        log.info("cell velocity: %s%s, convection face value: %s%s", self.cell_velocity, auto["cv"], self.convection_face, auto["cf"])

    def _init_state(self):
        """The state at t^n = 0: the liquid at rest, Theta_l = 1."""
        n, F = self.geom.n, self.geom.F
        self.t = 0.0
        self.nstep = 0
        self.u = np.zeros((n, 3))
        self.u_prev = np.zeros((n, 3))  # u^{n-1} (for Du/Dt)
        self.uN = np.zeros(F)
        self.uN_old = np.zeros(F)
        self.p = np.zeros(n)
        self.p_prev = np.zeros(n)  # p^{n-1}: the Poisson initial guess extrapolates from it
        self.grad_p = np.zeros((n, 3))
        self.grad_p_old = np.zeros((n, 3))
        self.grad_u_old = np.zeros((n, 3, 3))
        self.gN = np.zeros(F)  # face-normal pressure gradient dp^n/dN of the last projection
        self.theta = np.ones(n)  # Theta_l at t^{n+1/2}
        self.rho = self.rho_l * self.theta  # rho at t^{n+1/2}
        self.rho_old = self.rho.copy()  # rho at t^{n-1/2}
        self.rho_n1 = self.rho.copy()  # rho^{n+1} during a step
        self.body_force = np.zeros((n, 3))
        self.last_dt = None
        self.ub = self.boundary_velocity(0.0)  # face velocity at t^n (boundary faces)

    # ------------------------------------------------------------------ helpers
    def _faces(self, name):
        a, b = self.mesh.patch_slices[name]
        return np.arange(a, b)

    def boundary_velocity(self, t):
        """(F-ni, 3) boundary face velocities at time t (slip/pressure from the current cells)."""
        ni = self.geom.ni
        ub = np.zeros((self.geom.F - ni, 3))
        for name, bc in self.bcs.items():
            f = self._faces(name)
            ub[f - ni] = bc.velocity(t, self, f)
        return ub

    def _face_rho(self, rho):
        g = self.geom
        rf = np.empty(g.F)
        rf[: g.ni] = 0.5 * (rho[g.owner[: g.ni]] + rho[g.neigh[: g.ni]])
        rf[g.ni :] = rho[g.owner[g.ni :]]
        return rf

    def boundary_mass_flux(self, t, exclude=None):
        """Net outgoing mass flux sum rho_b u_b.N A through the Dirichlet patches except ``exclude``."""
        tot = 0.0
        ni = self.geom.ni
        for name, bc in self.bcs.items():
            if bc is exclude or bc.kind != "dirichlet":
                continue
            f = self._faces(name)
            ubf = bc.velocity(t, self, f)
            tot += float(self._face_sum(self.rho_n1[self.geom.owner[f]] * np.einsum("fi,fi->f", ubf, self.geom.normal[f]) * self.geom.area[f], f))
        return tot

    def mass_source(self):
        """sum_c V (rho^{n+3/2} - rho^{n+1/2}) / dt during a step (0 outside)."""
        return getattr(self, "_mass_source", 0.0)

    def _grad_u(self, u, ub):
        return self.geom.grad(u, ub)

    def _grad_u_convective(self, u):
        """grad u for the convective face value's skewness correction (convection_face
        "centroid"): least squares over the neighbour cells only.  The wall value is left out:
        at a no-slip wall the cells do not resolve the wall layer (its thickness sqrt(nu t) is
        far below h), and the boundary row turns the jump u_c - u_wall into a gradient
        ~ u_c / (h/3) that the correction then carries into the momentum flux of the wall
        cells' internal faces, an O(u) face value error (docs/decisions.md, issue #14: the
        no-slip wall error of the Lamb-Oseen control 5.5e-4, 1.0e-3 on tiny, small, also
        with mu = 0).  Exact for linear fields like the full gradient."""
        return self.geom.grad_int(u)

    def _recon_input(self, gN, p):
        """Face-normal gradients fed to the A.6 reconstruction.  nonorth="reconstruct": the
        two-point gradients of the flux plus k . mean(grad_int p^{n+1}) (current cell LSQ
        gradient, no feedback across steps), so that A.6 is exact for linear p."""
        if self.nonorth != "reconstruct":
            return gN
        g = self.geom
        c = g.corr(g.grad_int(p))
        out = gN.copy()
        out[: g.ni] += c[: g.ni]
        out[g.ni :] += np.where(self.is_pres, c[g.ni :], 0.0)
        return out

    def _pressure_face_grad(self, p, g_corr):
        """Face-normal pressure gradient along +N (A.4): internal and pressure faces
        (p_other - p_own)/dn (+ k.grad p); other boundary faces N . grad_int p (one-sided
        least squares from neighbour cells), used only by the A.6 reconstruction."""
        g = self.geom
        ni = g.ni
        gN = np.empty(g.F)
        gN[:ni] = (p[g.neigh[:ni]] - p[g.owner[:ni]]) / g.dn[:ni]
        pb = np.where(self.is_pres, self.p_bnd, 0.0)
        own_b = g.owner[ni:]
        gN[ni:] = (pb - p[own_b]) / g.dn[ni:]
        if self.nonorth == "corrected" and g_corr is not None:
            c = g.corr(g_corr)
            gN[:ni] += c[:ni]
            gN[ni:] += np.where(self.is_pres, c[ni:], 0.0)
        other = ~self.is_pres
        if other.any():
            if self.a6_boundary == "lsq":
                gi = g.grad_int(p)
            elif self.a6_boundary == "lagged":
                gi = self.grad_p
            else:  # "neumann" / "drop": the projection's own wall value (u_N fixed)
                gi = np.zeros((g.n, 3))
            gN[ni:][other] = np.einsum("fi,fi->f", gi[own_b[other]], g.normal[ni:][other])
        return gN

    def _fit_grad_p(self, gN):
        """Cell pressure gradient fitted to the face-normal gradients gN (linear least squares
        over two cell rings, ``Geometry.face_recon``), over internal and pressure faces (the
        wall faces' gN is not a pressure gradient: u_N is fixed there)."""
        return self.geom.face_recon(gN, use_bnd=self.is_pres, quadratic=self.fit_quadratic)

    def _gauss_grad_p(self, p, g_skew):
        """Green-Gauss cell pressure gradient V_c G_c = sum_f S_f p_f from one face pressure per
        face: the midpoint mean plus the skewness correction (x_f - x_mid) . mean(g_skew)
        (internal faces), the prescribed value on pressure faces, p_own on the others.  A face's two contributions cancel in the sum over cells, so sum_c V_c G_c
        is a boundary sum (zero in a periodic box); exact for linear p when g_skew is."""
        g = self.geom
        ni = g.ni
        own_b = g.owner[ni:]
        pf = np.empty(g.F)
        pf[:ni] = 0.5 * (p[g.owner[:ni]] + p[g.neigh[:ni]]) + g.skew_corr(g_skew)[:ni]
        pf[ni:] = np.where(self.is_pres, self.p_bnd, p[own_b])
        return g.div((pf * g.area)[:, None] * g.normal) / g.volume[:, None]

    # ------------------------------------------------------------------ public API
    def cfl(self, dt, uN=None):
        """Courant number max_c dt/(2V) sum_f |u_N| A."""
        uN = self.uN if uN is None else uN
        s = self._abs_sum(np.abs(uN) * self.geom.area)
        return float(dt * np.max(s / (2.0 * self.geom.volume)))

    # ---- sums over the mesh: every cell sum (axis 0) and boundary-face sum of a step goes
    # through these, so that a partitioned solver (ufvm.parallel.dsolver) reduces them over the
    # cells and faces each rank owns
    def _cell_sum(self, a):
        """Sum over the cells of an (n, ...) array."""
        return np.sum(a, axis=0)

    def _bnd_sum(self, a):
        """Sum over the boundary faces of an (F - n_internal, ...) array."""
        return np.sum(a, axis=0)

    def _face_sum(self, a, faces):
        """Sum of the values ``a`` of the faces ``faces`` (face ids)."""
        return np.sum(a, axis=0)

    def _abs_sum(self, flux):
        g = self.geom
        return np.bincount(g.owner, weights=flux, minlength=g.n) + np.bincount(g.neigh[: g.ni], weights=flux[: g.ni], minlength=g.n)

    def dt_for_cfl(self, cfl, dt_max=np.inf):
        """Largest dt with cfl(dt) <= cfl (CFL-adaptive time step)."""
        c1 = self.cfl(1.0)
        return float(min(dt_max, cfl / c1)) if c1 > 0 else float(dt_max)

    def kinetic_energy(self):
        """sum_c rho_c^n V_c |u_c|^2 / 2  [J]."""
        rho_n = 0.5 * (self.rho_old + self.rho)
        return float(0.5 * np.sum(rho_n * self.geom.volume * np.einsum("ci,ci->c", self.u, self.u)))

    def liquid_momentum(self):
        """sum_c V_c rho_c u_c [kg m/s] with the density the solver advances u with at this time
        level, rho^{n+1} = (rho^{n+1/2} + rho^{n+3/2}) / 2 (Fig. 22): the momentum its steps
        conserve (ufvm.diagnostics.momentum).  (3,)."""
        rho = 0.5 * (self.rho_old + self.rho)
        return ((self.geom.volume * rho)[:, None] * self.u).sum(0)

    def _cell_max(self, a) -> float:
        """max over the cells (the partitioned solver: over the cells of every rank)."""
        return float(np.max(a))

    def continuity_residual(self, dt=None):
        """Per-cell discrete continuity sum_f rho_f u_N A (+ V drho/dt), [kg/s]."""
        g = self.geom
        r = g.div(self._face_rho(self.rho_n1) * self.uN * g.area)
        if dt is not None and getattr(self, "_drho", None) is not None:
            r = r + g.volume * self._drho
        return r

    def set_initial(self, init, project=True, **params):
        """Initial velocity (and pressure if the flow gives one) from a named initial
        condition (ufvm.flow.initial) or a callable ``f(x (n,3)) -> (u (n,3), p (n,) or None)``.
        The face velocity is interpolated and, if ``project``, made discretely divergence free
        by one projection (which also corrects the cell velocity, not the pressure)."""
        from ufvm.flow.initial import INITIAL_CONDITIONS

        f = init if callable(init) else INITIAL_CONDITIONS.get(init)(**params)
        x = self.mesh.cell_centroid
        u, p = f(x)
        g = self.geom
        self.u = np.array(u, float).reshape(g.n, 3)
        self.u_prev = self.u.copy()
        self.p = np.zeros(g.n) if p is None else np.array(p, float).reshape(g.n)
        if self.singular and p is not None:
            self.p -= self.p.mean()
        self.p_prev = self.p.copy()
        self.ub = self.boundary_velocity(self.t)
        self.uN = self._interp_uN(self.u, self.ub)
        if self.cell_velocity == "faces":
            # the face velocity is the state: the flow's own value at the face centroids (the
            # mean of the two cells is first order on skewed faces)
            uf = np.array(f(self.mesh.face_centroid)[0], float).reshape(g.F, 3)
            self.uN[: g.ni] = np.einsum("fi,fi->f", uf[: g.ni], g.normal[: g.ni])
        if project:
            self._initial_projection()
        if self.cell_velocity == "faces":
            self.u = g.face_recon(self.uN, quadratic=self.fit_quadratic)
            self.u_prev = self.u.copy()
        self.uN_old = self.uN.copy()
        gp0 = g.grad_int(self.p)
        self.gN = self._pressure_face_grad(self.p, gp0)
        self.grad_p = g.reconstruct(self._recon_input(self.gN, self.p))
        if self.pressure_gradient == "fit":
            self.grad_p = self._fit_grad_p(self.gN)
        self.grad_p_old = self.grad_p.copy()
        self.grad_u_old = self._grad_u(self.u, self.ub)

    def _interp_uN(self, u, ub, Gu=None):
        """A.4 face-normal velocity: mean(u).N, plus the skewness correction
        (x_f - x_mid).grad u . N (x_mid: midpoint of the two centroids) when Gu is given."""
        g = self.geom
        uN = g.face_normal(u, ub)
        if Gu is not None:
            c = g.skew_corr(Gu)  # (F,3): r_f . grad u_q
            uN[: g.ni] += np.einsum("fq,fq->f", c[: g.ni], g.normal[: g.ni])
        ni = g.ni
        bn = uN[ni:]
        bn[self.is_slip] = 0.0
        if self.is_pres.any():
            own = g.owner[ni:][self.is_pres]
            bn[self.is_pres] = np.einsum("fi,fi->f", u[own], g.normal[ni:][self.is_pres])
        return uN

    def _relax_weights(self, dt, Gu):
        """"relaxed" (ufvm.flow.face_velocity): (1 - e^{-dt/tau}, (1 - e^{-dt/tau}) lambda) for a
        fixed face_tau, or for tau = face_tau_strain / S with S = max_c |grad u|_F (Gu: grad
        u^n; the flow's shortest strain time; lambda = tau)."""
        S = 0.0
        if self.face_tau is None:
            S = float(np.sqrt(np.max(np.einsum("cij,cij->c", Gu, Gu), initial=0.0)))
        return relaxation_weights(dt, self.face_tau, self.face_lambda, self.face_tau_strain, S)

    def _free_faces(self):
        """(F,) bool: the faces whose normal velocity the projection changes (internal and
        pressure faces; u_N is prescribed on the others)."""
        free = np.ones(self.geom.F, bool)
        free[self.geom.ni:] = self.is_pres
        return free

    def _grad_dirichlet(self, s, u, ub):
        """grad of the cell vector field u with the boundary values ub on Dirichlet faces and the
        owner's value on the others (the time counted in ``s.tg``)."""
        T = time.perf_counter()
        g = self.geom
        G = g.grad(u, np.where(self.is_dir[:, None], ub, u[g.owner[g.ni:]]))
        s.tg += time.perf_counter() - T
        return G

    def _initial_projection(self):
        g = self.geom
        rf = self._face_rho(self.rho)
        b = g.div(rf * self.uN * g.area)
        # -L phi = div(rho u_N A): then u_N + snGrad(phi)/rho_f is discretely divergence free
        phi, info = self.poisson.solve(b)
        gN = self._phi_face_grad(phi)
        ni = g.ni
        free = np.ones(g.F, bool)
        free[ni:] = self.is_pres
        self.uN = np.where(free, self.uN + gN / rf, self.uN)
        gc = g.reconstruct(np.where(free, gN, 0.0))
        self.u = self.u + gc / self.rho[:, None]
        log.info("initial projection: %d its, max |div| before %.3e", info.iterations, np.abs(b).max())

    def _phi_face_grad(self, phi):
        g = self.geom
        ni = g.ni
        gN = np.zeros(g.F)
        gN[:ni] = (phi[g.neigh[:ni]] - phi[g.owner[:ni]]) / g.dn[:ni]
        gN[ni:] = np.where(self.is_pres, -phi[g.owner[ni:]] / g.dn[ni:], 0.0)
        return gN

    def _solve3(self, M, rhs, x0, dinv):
        """The three momentum components with one matrix: Jacobi-BiCGSTAB (ufvm.fv.krylov, one
        compiled call; ``momentum_backend="scipy"``: scipy's bicgstab per component).  A
        component the compiled solver leaves above 10x the tolerance (a breakdown) is retried
        with scipy from where it stopped, and the better of the two kept."""
        n = rhs.shape[0]
        rhs = np.ascontiguousarray(rhs)
        if self.momentum_backend == "numba":
            out, its, res = bicgstab3(M.indptr, M.indices, M.data, dinv, rhs, np.ascontiguousarray(x0), self.momentum_tol, 500)
            its = [int(i) for i in its]
            res = res.copy()
            retry = [i for i in range(3) if res[i] > 10.0 * self.momentum_tol]
        else:
            out, its, res, retry = np.empty((n, 3)), [0, 0, 0], np.zeros(3), [0, 1, 2]
            out[:] = x0
        P = spla.LinearOperator(M.shape, matvec=lambda x: dinv * x, dtype=float) if retry else None
        for i in retry:
            bi = rhs[:, i]
            bn = np.linalg.norm(bi)
            if bn == 0.0:
                out[:, i] = 0.0
                its[i], res[i] = 0, 0.0
                continue
            cnt = [0]

            def cb(xk, cnt=cnt):
                cnt[0] += 1

            xi, info = spla.bicgstab(M, bi, x0=out[:, i].copy(), rtol=self.momentum_tol, atol=0.0, maxiter=500, M=P, callback=cb)
            ri = float(np.linalg.norm(bi - M @ xi) / bn)
            its[i] += cnt[0]
            if self.momentum_backend != "numba" or ri < res[i]:
                out[:, i] = xi
                res[i] = ri
        return out, its, float(res.max())

    # ------------------------------------------------------------------ the step
    def step(self, dt, t=None, theta_new=None, body_force=None):
        """Advance u, u_N, p from t^n to t^{n+1} = t + dt (Steps 2-7 of the appendix).
        theta_new: Theta_l at t^{n+3/2} (default: unchanged); body_force: f^{n+1/2} (n,3) or
        (3,) [N/m^3] (interphase force + buoyancy -Theta_b rho_l g)."""
        T0 = time.perf_counter()
        s = self._begin_step(dt, t, theta_new, body_force)  # Fig. 22 densities, boundary values, u_N^{n+1/2}
        self._predict_momentum(s)  # A.1   u*
        self._predict_face_velocity(s)  # A.2-A.4   u^, u^_N
        self._solve_pressure(s)  # A.5   p^{n+1}
        self._pressure_gradient(s)  # A.6   dp/dN, the cell grad p^{n+1}
        self._record_impulse(s)  # the momentum the step put in (ufvm.diagnostics.momentum)
        self._correct_faces(s)  # A.7   u_N^{n+1}
        self._correct_cells(s)  # A.8   u^{n+1}
        cr = self._continuity(s)
        self._commit(s)
        info = StepInfo(self.t, s.dt, s.its, s.mres, s.pinfo.iterations, s.pinfo.residual / max(s.pinfo.rhs_norm, 1e-300), cr,
                        self.cfl(s.dt), {"momentum": s.tm, "poisson": s.tp, "gradients": s.tg, "total": time.perf_counter() - T0})
        log.debug("step %d t=%.6g dt=%.3g: momentum its %s res %.2e, poisson %d its res %.2e, continuity %.2e, CFL %.3f",
                  self.nstep, self.t, s.dt, s.its, s.mres, s.pinfo.iterations, info.poisson_residual, cr, info.cfl)
        return info

    def _begin_step(self, dt, t, theta_new, body_force):
        """The step's fields at the start (Fig. 22): rho^{n+3/2} = rho_l Theta_l^{n+3/2}, rho^n and
        rho^{n+1} as the means of the two half levels about them, drho/dt for A.5; the body force
        f^{n+1/2}; the boundary conditions advanced and their face velocities at t^n, t^{n+1/2},
        t^{n+1}; the advecting face velocity u_N^{n+1/2} = 1.5 u_N^n - 0.5 u_N^{n-1} (prescribed
        on the boundary); grad u^n."""
        g = self.geom
        n, ni = g.n, g.ni
        t = self.t if t is None else float(t)
        dt = float(dt)
        V = g.volume
        theta_new = self.theta if theta_new is None else np.asarray(theta_new, float)
        rho_new = self.rho_l * theta_new  # t^{n+3/2}
        rho_n = 0.5 * (self.rho_old + self.rho)  # t^n
        rho_n1 = 0.5 * (self.rho + rho_new)  # t^{n+1}
        self.rho_n1 = rho_n1
        self._drho = (rho_new - self.rho) / dt
        self._mass_source = float(self._cell_sum(V * self._drho))
        if body_force is not None:
            self.body_force = np.broadcast_to(np.asarray(body_force, float), (n, 3)).copy()
        for name, bc in self.bcs.items():
            bc.advance(dt, t, self, self._faces(name))
        s = StepState(dt, t, theta_new, rho_new, rho_n, rho_n1, self._face_rho(rho_n), self._face_rho(rho_n1),
                      ub_n=self.ub, ub_h=self.boundary_velocity(t + 0.5 * dt), ub_n1=self.boundary_velocity(t + dt))
        uNh = 1.5 * self.uN - 0.5 * self.uN_old
        bh = uNh[ni:]
        bh[self.is_dir] = np.einsum("fi,fi->f", s.ub_h[self.is_dir], g.normal[ni:][self.is_dir])
        bh[self.is_slip] = 0.0
        s.m = uNh * g.area  # volumetric flux out of the owner
        Tg = time.perf_counter()
        s.Gu = self._grad_u(self.u, s.ub_n)
        s.tg = time.perf_counter() - Tg
        return s

    def _predict_momentum(self, s):
        """A.1, the Crank-Nicolson momentum predictor u* (module docstring): convection by the
        face flux rho_f u_N^{n+1/2} A of the mean face velocity, viscous mu_f (grad u).N A half
        implicit / half explicit, the old pressure gradient and f^{n+1/2} explicit; one matrix for
        the three components.  Sets s.M, s.dinv, s.ustar, s.its, s.mres and the predictor's
        boundary forces s.conv_b, s.visc_bf.  (Issue 18, memory: the temporaries are locals of
        the sub-steps, or deleted, once read for the last time.)"""
        Tm = time.perf_counter()
        mu_f = self.mu_l * self._face_rho(self.theta)  # mu at n+1/2 on the faces (Theta_l arithmetic mean)
        s.M = self._momentum_matrix(s, mu_f)
        rhs, corr_w, bnd = self._momentum_rhs(s, mu_f)
        del mu_f
        cflux = self._momentum_solve(s, rhs, corr_w)
        del rhs, corr_w
        s.tm = time.perf_counter() - Tm
        self._predictor_boundary_forces(s, cflux, *bnd)
        s.m = s.rf_n = None  # read for the last time

    def _momentum_matrix(self, s, mu_f):
        """A.1 matrix rho^{n+1} V/dt + the implicit halves of convection (0.25 rho_f m per cell
        pair) and diffusion (0.5 mu_f A/dn), with the Dirichlet and pressure faces' diagonal."""
        g = self.geom
        ni = g.ni
        rf_n1, m = s.rf_n1, s.m
        conv = 0.25 * rf_n1[:ni] * m[:ni]
        visc = 0.5 * mu_f[:ni] * self.coef[:ni]
        visc_b = 0.5 * mu_f[ni:] * self.coef[ni:]
        d_bnd = np.where(self.is_dir, visc_b, 0.0) + np.where(self.is_pres, 0.5 * rf_n1[ni:] * m[ni:], 0.0)
        # face_pair_matrix(self.pattern, g, conv - visc, -conv - visc, conv + visc, -conv + visc, d_bnd, rho V / dt)
        # bit for bit, its four coefficient arrays formed face by face (issue 18, memory)
        return convection_diffusion_matrix(self.pattern, g, conv, visc, d_bnd, s.rho_n1 * g.volume / s.dt)

    def _momentum_rhs(self, s, mu_f):
        """A.1 right-hand side: rho^n V/dt u^n + the explicit halves of the face fluxes (out of
        the owner) + the viscous transpose flux - V grad p^n + V f^{n+1/2} + the known Dirichlet
        values at n+1.  Returns it, the weights mu_f A of the deferred non-orthogonal viscous
        correction, and the explicit boundary fluxes the bookkeeping reads again."""
        g = self.geom
        n, F, ni = g.n, g.F, g.ni
        V, A = g.volume, g.area
        rf_n, rf_n1, m, ub_n, ub_n1 = s.rf_n, s.rf_n1, s.m, s.ub_n, s.ub_n1
        ubar_b = np.where(self.is_pres[:, None], self.u[g.owner[ni:]], ub_n)
        rfm = rf_n * m
        conv_expl_b = -0.5 * rfm[ni:, None] * ubar_b  # the explicit convective boundary flux
        wv = 0.5 * mu_f * self.coef
        wv[ni:] = np.where(self.is_dir, wv[ni:], np.where(self.is_slip, 2.0 * wv[ni:], 0.0))
        visc_expl_b = wv[ni:, None] * (ub_n - self.u[g.owner[ni:]])  # the explicit viscous boundary flux
        skew_conv = self.convection_face == "centroid" and g.skewed
        if not skew_conv:
            # the explicit fluxes' cell sums face by face (no (F, 3) flux, face mean or
            # difference: issue 18, memory), the arithmetic of the branch below
            divF = K.momentum_flux_div(g.cfp, g.cfi, g.cfs, g.owner, g.neigh, ni, np.ascontiguousarray(self.u, float),
                                       np.ascontiguousarray(ubar_b, float), np.ascontiguousarray(ub_n, float), rfm, wv)
            del ubar_b, rfm, wv
        else:
            ubar = g.face_mean(self.u, ubar_b)
            Fx = -0.5 * rfm[:, None] * ubar
            del ubar, ubar_b
            du = np.empty((F, 3))
            du[:ni] = self.u[g.neigh[:ni]] - self.u[g.owner[:ni]]
            du[ni:] = ub_n - self.u[g.owner[ni:]]
            Fx += wv[:, None] * du
            del du, wv, rfm
            # convective face value moved to the face centroid, r_f . grad u^{n+1/2} (grad u
            # extrapolated from t^n and t^{n-1}): second-order face fluxes on skewed faces
            Tg2 = time.perf_counter()
            Gh = self._grad_u_convective(1.5 * self.u - 0.5 * self.u_prev if self.nstep > 0 else self.u)
            s.tg += time.perf_counter() - Tg2
            Fx -= (rf_n1 * m)[:, None] * g.skew_corr(Gh)
            divF = g.div(Fx)
            del Fx
        corr_mask = np.ones(F, bool)
        corr_mask[ni:] = self.is_dir
        corr_w = np.where(corr_mask, mu_f * A, 0.0)
        # transpose term div(mu (grad u)^T) (docs/decisions.md "Viscous transpose term"): a face
        # flux (mu_f - mu_l) A (grad u)_f^T N, the same for both cells of a face, so that it
        # telescopes (momentum conserved exactly); the constant mu_l grad(div u) it leaves out is
        # itself a divergence.  Exactly zero where Theta_l = 1.
        c_t = mu_f - self.mu_l
        flux_t = transpose_flux(g, s.Gu, c_t) if (self.transpose and np.any(c_t)) else None
        rhs_t = g.div(flux_t) if flux_t is not None else 0.0
        rhs = rhs_t + (s.rho_n * V / s.dt)[:, None] * self.u + divF - V[:, None] * self.grad_p + V[:, None] * self.body_force
        del divF, rhs_t, c_t
        visc_b = 0.5 * mu_f[ni:] * self.coef[ni:]
        # known boundary values at n+1 (Dirichlet faces)
        if self.is_dir.any():
            kb = np.where(self.is_dir[:, None], (visc_b - 0.5 * rf_n1[ni:] * m[ni:])[:, None] * ub_n1, 0.0)
            rhs += np.stack([np.bincount(g.owner[ni:], weights=kb[:, i], minlength=n) for i in range(3)], axis=1)
        trans_b = flux_t[ni:].copy() if flux_t is not None else 0.0
        return rhs, corr_w, (visc_b, conv_expl_b, visc_expl_b, trans_b)

    def _momentum_solve(self, s, rhs, corr_w):
        """A.1 solve M u* = rhs (``_solve3``).  On non-orthogonal meshes the viscous correction
        is time-centred, k.grad((u* + u^n)/2), by ``nonorth_iters`` Picard passes (the first
        uses u^n: explicit; an explicit correction alone is unstable at large viscous CFL).
        Sets s.dinv, s.ustar, s.its, s.mres; returns the last pass's correction flux."""
        g = self.geom
        M = s.M
        s.dinv = dinv = 1.0 / M.data[self.pattern.diag_slot]  # = 1 / M.diagonal(), without the search
        x0 = 2.0 * self.u - self.u_prev if self.nstep > 0 else self.u
        s.its = []
        Gs = s.Gu
        npass = self.nonorth_iters if self.nonorth != "none" else 1
        predictor = FACE_VELOCITY.get(self.face_interp).predictor
        cflux = None
        for k in range(npass):
            if self.nonorth != "none":
                # deferred non-orthogonal viscous correction flux mu_f A k_f . mean(grad u_i)
                # (zero on boundary faces other than Dirichlet ones)
                cflux = corr_w[:, None] * g.corr(0.5 * (s.Gu + Gs))
                rhs_k = rhs + g.div(cflux)
            else:
                rhs_k = rhs
            ustar, it_k, s.mres = self._solve3(M, rhs_k, x0, dinv)
            s.its.extend(it_k)
            if k + 1 < npass:
                # the next pass's gradient from the predictor as the face scheme carries it
                # ("consistent": the grid-scale part of u* that the face velocities cannot carry
                # makes the centred correction first order in dt)
                us_c = ustar if predictor is None else predictor(self, s, ustar)
                Gs = self._grad_dirichlet(s, us_c, s.ub_n1)
                x0 = ustar
        s.ustar = ustar
        return cflux

    def _predictor_boundary_forces(self, s, cflux, visc_b, conv_expl_b, visc_expl_b, trans_b):
        """Momentum bookkeeping (ufvm.diagnostics.momentum): the boundary forces [N] of the
        predictor as the discretisation applies them, s.conv_b and s.visc_bf (nb, 3); the
        interior fluxes telescope."""
        g = self.geom
        ni = g.ni
        own_b = g.owner[ni:]
        ustar, ub_n1, rfm1_b = s.ustar, s.ub_n1, 0.5 * (s.rf_n1[ni:] * s.m[ni:])
        visc_corr_b = cflux[ni:] if cflux is not None else 0.0  # the last pass's, as solved
        s.conv_b = (conv_expl_b
                    - np.where(self.is_dir[:, None], rfm1_b[:, None] * ub_n1, 0.0)
                    - np.where(self.is_pres[:, None], rfm1_b[:, None] * ustar[own_b], 0.0))
        s.visc_bf = (visc_expl_b
                     + np.where(self.is_dir[:, None], visc_b[:, None] * (ub_n1 - ustar[own_b]), 0.0)
                     + trans_b + visc_corr_b)

    def _predict_face_velocity(self, s):
        """A.2 u^ = u* + dt/rho^{n+1} grad p^n (the old pressure gradient removed); A.3/A.4 the
        predicted face velocity u^_N by the scheme ``face_interp`` (ufvm.flow.face_velocity)."""
        s.uhat = s.ustar + (s.dt / s.rho_n1)[:, None] * self.grad_p
        s.uhN = FACE_VELOCITY.get(self.face_interp).predict(self, s)
        s.M = s.dinv = s.ustar = None  # read for the last time (issue 18, memory: 88 B per hex cell)

    def _solve_pressure(self, s):
        """A.5, the pressure Poisson equation sum_f dt dp/dN A = sum_f rho_f^{n+1} u^_N A
        + V (rho^{n+3/2} - rho^{n+1/2})/dt: the constant-coefficient Laplacian (pyamg hierarchy
        built once, CG + V-cycle), with the deferred non-orthogonal correction k.grad p and the
        prescribed pressure faces on the right (``_poisson_solve``); a ``nonorth_picard`` face
        scheme ("relaxed2") takes the correction from the least-squares gradient of the
        extrapolated pressure and solves twice.  Sets s.flux (rho_f u^_N A), s.Gp_ext (the
        correction's gradient), s.p_new, s.pinfo (iterations of both solves)."""
        Tp = time.perf_counter()
        g = self.geom
        V, A = g.volume, g.area
        s.flux = s.rf_n1 * s.uhN * A
        src = g.div(s.flux) + V * self._drho  # sum rho u^_N A + V drho/dt
        rhs0 = src / s.dt
        scheme = FACE_VELOCITY.get(self.face_interp)
        # non-orthogonal correction with the lagged gradient grad p^n (extrapolating it to
        # n+1 is unstable on skewed cells, docs/decisions.md "Non-orthogonal correction")
        s.Gp_ext = self.grad_p
        picard = scheme.nonorth_picard and self.nonorth == "corrected"
        if scheme.extrapolate_nonorth and self.nstep > 0 and self._nonorth_extrapolate:
            # with the consistent face scheme, the correction from grad p extrapolated to the
            # new pressure, 2 G^n - G^{n-1}: the lagged one is its first order in dt on graded
            # Delaunay prisms (docs/decisions.md "consistent face-velocity scheme")
            s.Gp_ext = 2.0 * self.grad_p - self.grad_p_old
        elif picard:
            # the correction from the least-squares gradient of p extrapolated to n+1 (re-solved
            # once below)
            s.Gp_ext = self._grad_p_lsq(2.0 * self.p - self.p_prev if self.nstep > 0 else self.p)
        # initial guess: p extrapolated linearly in time (fewer iterations than from p^n, the
        # converged p the same to the tolerance; docs/decisions.md "Poisson initial guess")
        if self.poisson_guess == "extrapolate" and self.last_dt and self.nstep > 0:
            x0 = self.p + min(s.dt / self.last_dt, 2.0) * (self.p - self.p_prev)
        else:
            x0 = self.p
        s.p_new, s.pinfo = self._poisson_solve(rhs0, s.Gp_ext, x0)
        if picard:
            # one Picard pass: the correction from the least-squares gradient of the pressure
            # just found, A.5 solved again from there.  The map p -> p of a pass contracts
            # (spectral radius 0.31 on periodic tets, 0.45 in the tet pipe), so the
            # correction's error is O(dt^2) x 0.31 and the two-step recursion is stable; with
            # the A.6 gradient (which feeds its own correction back) the map has eigenvalues -1
            # and the extrapolation grows (docs/decisions.md "second order in time on every mesh")
            s.Gp_ext = self._grad_p_lsq(s.p_new)
            p1, info1 = s.p_new, s.pinfo
            s.p_new, s.pinfo = self._poisson_solve(rhs0, s.Gp_ext, p1)
            s.pinfo.iterations += info1.iterations
        s.tp = time.perf_counter() - Tp

    def _grad_p_lsq(self, p):
        """Least-squares cell gradient of p for the A.5 non-orthogonal correction of a
        ``nonorth_picard`` scheme: the prescribed value on pressure faces, the owner's value on
        the others (P' = 0 at walls, as A.6's wall rows; without wall values the one-sided wall
        stencils make the correction's map p -> p grow, spectral radius 2.0 in the tet pipe)."""
        g = self.geom
        own_b = g.owner[g.ni:]
        return g.grad(p, np.where(self.is_pres, self.p_bnd, p[own_b]))

    def _poisson_solve(self, rhs0, Gcorr, x0):
        """A.5 for p: L p = rhs0 - div(A k.mean(Gcorr)) - (the prescribed pressure faces)
        (the deferred non-orthogonal correction from the cell gradient Gcorr; at the boundary
        on pressure faces only) from the initial guess x0.  Returns (p, PoissonSolver info)."""
        g = self.geom
        n, ni = g.n, g.ni
        rhsL = rhs0
        if self.nonorth == "corrected":
            c = g.corr(Gcorr)
            c[ni:] = np.where(self.is_pres, c[ni:], 0.0)
            rhsL = rhsL - g.div(g.area * c)
        if self.is_pres.any():
            rhsL = rhsL - np.bincount(g.owner[ni:], weights=np.where(self.is_pres, self.coef[ni:] * self.p_bnd, 0.0), minlength=n)
        # L p = rhsL  <=>  (-L) p = -rhsL
        return self.poisson.solve(-rhsL, x0=x0)

    def _pressure_gradient(self, s):
        """A.4/A.6: the face-normal pressure gradient dp^{n+1}/dN (s.gN) and the cell pressure
        gradient of A.8 (s.Gp) by ``pressure_gradient``: A.6's least-squares reconstruction from
        the face-normal gradients ("a6"), minus the uniform vector that makes its cell sum the
        boundary pressure force ("a6_conservative"), Green-Gauss ("gauss") or the face fit
        ("fit"); s.pres_b, the boundary pressure force -p_f A N [N] of each boundary face."""
        g = self.geom
        ni = g.ni
        V, A = g.volume, g.area
        own_b = g.owner[ni:]
        p_new = s.p_new
        Tg2 = time.perf_counter()
        s.gN = self._pressure_face_grad(p_new, s.Gp_ext)
        s.Gp_ext = None  # read for the last time
        Gp = Gp_a6 = g.reconstruct(self._recon_input(s.gN, p_new))
        s.tg += time.perf_counter() - Tg2
        # boundary pressure force -sum_b S_f p_f: the owner's pressure on walls for "a6" and
        # "gauss" (their own wall values), extrapolated to the face with the A.6 gradient for
        # "a6_conservative"; the rest of -sum_c V_c G_c is the interior imbalance, zero when
        # the cell sum telescopes
        p_b = np.where(self.is_pres, self.p_bnd, p_new[own_b])
        if self.pressure_gradient == "a6_conservative":
            p_b = np.where(self.is_pres, p_b, p_new[own_b] + np.einsum(
                "fi,fi->f", self.mesh.face_centroid[ni:] - self.mesh.cell_centroid[own_b], Gp_a6[own_b]))
        s.pres_b = -(p_b * A[ni:])[:, None] * g.normal[ni:]
        if self.pressure_gradient == "a6_conservative":
            # the uniform vector that makes sum_c V_c G_c the boundary force (A.8 then changes
            # the momentum by the boundary impulse alone)
            Gp = Gp_a6 - (self._cell_sum(V[:, None] * Gp_a6) + self._bnd_sum(s.pres_b)) / self._cell_sum(V)
        elif self.pressure_gradient == "gauss":
            # the face pressures' skewness correction from A.6's gradient of p^{n+1} (current
            # time level; the lagged grad p^n made it first order in time on Delaunay prisms)
            Gp = self._gauss_grad_p(p_new, Gp_a6)
        elif self.pressure_gradient == "fit":
            Gp = self._fit_grad_p(s.gN)
        s.Gp = Gp

    def _record_impulse(self, s):
        """``last_impulse``: the momentum [N s] the step puts into the liquid, by source (body
        force, the predictor's boundary fluxes, the boundary pressure force, and the interior
        imbalance of the cell pressure gradient, zero where its cell sum telescopes)."""
        V, dt = self.geom.volume, s.dt
        pres_total = -self._cell_sum(V[:, None] * s.Gp)
        pres_b_total = self._bnd_sum(s.pres_b)
        self.last_impulse = {
            "body": dt * self._cell_sum(V[:, None] * self.body_force),
            "boundary_convective": dt * self._bnd_sum(s.conv_b),
            "boundary_viscous": dt * self._bnd_sum(s.visc_bf),
            "boundary_pressure": dt * pres_b_total,
            "pressure_interior": dt * (pres_total - pres_b_total),
        }

    def _correct_faces(self, s):
        """A.7 u_N^{n+1} = u^_N - dt/rho_f dp^{n+1}/dN on the faces the projection changes
        (internal and pressure faces; the prescribed value elsewhere)."""
        s.uN_new = np.where(self._free_faces(), s.uhN - s.dt / s.rf_n1 * s.gN, s.uhN)
        s.uhN = None  # read for the last time

    def _correct_cells(self, s):
        """A.8 u^{n+1} = u^ - dt/rho^{n+1} grad p^{n+1}; with cell_velocity "faces" instead the
        least-squares fit of a linear field to the new face velocities (``Geometry.face_recon``)."""
        if self.cell_velocity == "faces":
            s.u_new = self.geom.face_recon(s.uN_new, quadratic=self.fit_quadratic)
        else:
            s.u_new = s.uhat - (s.dt / s.rho_n1)[:, None] * s.Gp
        s.uhat = None  # read for the last time

    def _continuity(self, s):
        """The discrete continuity of the new face velocities in every cell, s.cres = sum_f
        rho_f u_N^{n+1} A + V drho/dt [kg/s]; returns its maximum relative to the largest cell
        sum of |rho_f u^_N A|."""
        g = self.geom
        s.cres = g.div(s.rf_n1 * s.uN_new * g.area) + g.volume * self._drho
        scale = self._abs_sum(np.abs(s.flux))
        return float(self._cell_max(np.abs(s.cres)) / max(self._cell_max(scale), 1e-300))

    def _commit(self, s):
        """The new time level t^{n+1}: the state moves one level (the old one kept where the
        next step extrapolates from it), the boundary velocities at t^{n+1}."""
        self.u_prev = self.u
        self.u = s.u_new
        self.p_prev = self.p
        self.uN_old = self.uN
        self.uN = s.uN_new
        self.p = s.p_new
        self.grad_p_old = self.grad_p
        self.grad_p = s.Gp
        self.gN = s.gN
        self.grad_u_old = s.Gu
        self.rho_old = self.rho
        self.rho = s.rho_new
        self.theta = s.theta_new
        self.ub = s.ub_n1
        self.ub[self.is_slip | self.is_pres] = self.boundary_velocity(s.t + s.dt)[self.is_slip | self.is_pres]
        self.t = s.t + s.dt
        self.nstep += 1
        self.last_dt = s.dt
        self.last_continuity = s.cres

    # ------------------------------------------------------------------ checkpoints
    _STATE = ("u", "u_prev", "uN", "uN_old", "p", "gN", "grad_p", "grad_p_old", "grad_u_old", "theta", "rho", "rho_old", "ub", "body_force", "p_prev")
    _STATE_OPTIONAL = {"p_prev": "p"}  # key added later -> what a checkpoint without it restarts from

    def state(self):
        """All arrays needed for a bitwise restart (plus t, nstep, last_dt, BC states)."""
        d = {k: np.array(getattr(self, k), copy=True) for k in self._STATE}
        d["t"] = np.array(self.t)
        d["nstep"] = np.array(self.nstep)
        d["last_dt"] = np.array(np.nan if self.last_dt is None else self.last_dt)
        for name, bc in self.bcs.items():
            if getattr(bc, "ub", None) is not None:
                d[f"bc:{name}:ub"] = np.array(bc.ub, copy=True)
        return d

    def set_state(self, d):
        for k in self._STATE:
            src = self._STATE_OPTIONAL.get(k, k) if k not in d else k  # a checkpoint older than the key
            setattr(self, k, np.array(d[src], copy=True))
        self.t = float(d["t"])
        self.nstep = int(d["nstep"])
        ld = float(d["last_dt"])
        self.last_dt = None if np.isnan(ld) else ld
        for name, bc in self.bcs.items():
            key = f"bc:{name}:ub"
            if key in d:
                bc.ub = np.array(d[key], copy=True)

    # ------------------------------------------------------------------ for the bubbles
    def interp_fields(self):
        """Fields the bubble code interpolates, at t^n: u, curl u, Du/Dt, grad p (n,3) each,
        and their least-squares cell gradients grad_<name> (n,3,3) [i, j] = d field_i / dx_j.
        Du/Dt = (u^n - u^{n-1})/dt + (grad u) u."""
        g = self.geom
        Gu = g.grad(self.u, self.ub)
        curl = np.stack([Gu[:, 2, 1] - Gu[:, 1, 2], Gu[:, 0, 2] - Gu[:, 2, 0], Gu[:, 1, 0] - Gu[:, 0, 1]], axis=1)
        dudt = (self.u - self.u_prev) / self.last_dt if self.last_dt else np.zeros_like(self.u)
        DuDt = dudt + np.einsum("cij,cj->ci", Gu, self.u)
        out = {"u": self.u, "curl_u": curl, "DuDt": DuDt, "grad_p": self.grad_p, "grad_u": Gu}
        for k in ("curl_u", "DuDt", "grad_p"):
            out["grad_" + k] = g.grad_int(out[k])
        return out
