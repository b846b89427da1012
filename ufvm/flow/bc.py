"""Boundary conditions of the flow solver, registered by the name case files use.

A condition acts on the faces of one patch.  What the solver asks of it:
  ``kind``            "dirichlet"  face velocity given (wall, moving_wall, velocity_inlet,
                                   convective_outlet): the viscous term is implicit in the cell
                                   value, u_N at the face is fixed, Neumann for the pressure;
                      "slip"       zero normal velocity, zero tangential stress (explicit);
                      "pressure"   fixed (dynamic) pressure, zero-gradient velocity;
                                   u_N from the projection (Dirichlet for the Poisson equation);
                      "periodic"   nothing: periodic pairs are internal faces of the mesh.
  ``velocity(t, solver, faces)``   (nf, 3) face velocity at time t (dirichlet kinds);
  ``advance(dt, solver, faces)``   per-step update (convective outlet), called before A.1;
  ``p_value``                      the pressure of a "pressure" patch.

Names: wall, moving_wall, slip (= symmetry), periodic, velocity_inlet, convective_outlet,
pressure_reference.  ``make_bc(spec)`` turns a case-file table ``{"type": "...", ...}`` into
an object; unknown names raise with a close match.
"""

from __future__ import annotations

import ast

import numpy as np

from ufvm.registry import Registry

BOUNDARY_CONDITIONS: Registry[type] = Registry("boundary condition")

_NP_NAMES = {
    k: getattr(np, k)
    for k in ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "sinh", "cosh", "arctan2", "arctan", "abs",
              "minimum", "maximum", "where", "pi", "heaviside", "clip", "ones_like", "zeros_like")
}


#: limits of a boundary expression: its length, its number of syntax nodes, the size of a
#: number written in it, and a power's literal exponent.  Numbers are evaluated as floats, so
#: no expression can build a huge integer (``9**9**9`` overflows at once instead of running
#: for hours with the GIL held, deaf to SIGTERM).
EXPR_MAX_CHARS = 1000
EXPR_MAX_NODES = 400
EXPR_MAX_LITERAL = 1e15
EXPR_MAX_EXPONENT = 64.0


class _FloatLiterals(ast.NodeTransformer):
    def visit_Constant(self, node):
        if isinstance(node.value, int) and not isinstance(node.value, bool):
            return ast.copy_location(ast.Constant(float(node.value)), node)
        return node


def safe_expression(src: str, names=("t", "x", "y", "z")):
    """Compile an arithmetic expression of ``names`` and numpy functions; anything else
    (attributes, subscripts, lambdas, other names, strings, huge numbers or powers) raises
    ValueError naming it.  The expression is tried once on sample values, so one that
    cannot give numbers fails here, not during the run."""
    if not isinstance(src, str):
        raise ValueError(f"expression {src!r} must be a string")
    if len(src) > EXPR_MAX_CHARS:
        raise ValueError(f"expression of {len(src)} characters (at most {EXPR_MAX_CHARS})")
    try:
        tree = ast.parse(src, mode="eval")
    except (SyntaxError, ValueError, MemoryError, RecursionError) as e:
        msg = getattr(e, "msg", None) or str(e)
        raise ValueError(f"expression {src!r}: syntax error ({msg})") from None
    allowed = set(names) | set(_NP_NAMES)
    ok_nodes = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Load, ast.Constant, ast.Compare,
                ast.BoolOp, ast.IfExp, ast.operator, ast.unaryop, ast.cmpop, ast.boolop)
    bad_ops = (ast.LShift, ast.RShift, ast.BitAnd, ast.BitOr, ast.BitXor, ast.MatMult, ast.Invert)
    nodes = list(ast.walk(tree))
    if len(nodes) > EXPR_MAX_NODES:
        raise ValueError(f"expression {src!r}: too long ({len(nodes)} syntax nodes, at most {EXPR_MAX_NODES})")
    for node in nodes:
        if not isinstance(node, ok_nodes) or isinstance(node, bad_ops):
            raise ValueError(f"expression {src!r}: {type(node).__name__} is not allowed")
        if isinstance(node, ast.Name) and node.id not in allowed:
            raise ValueError(f"expression {src!r}: unknown name {node.id!r} (allowed: {', '.join(sorted(allowed))})")
        if isinstance(node, ast.Call) and not isinstance(node.func, ast.Name):
            raise ValueError(f"expression {src!r}: only plain function calls are allowed")
        if isinstance(node, ast.Call) and node.keywords:
            raise ValueError(f"expression {src!r}: keyword arguments are not allowed")
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"expression {src!r}: {v!r} is not a number (only numbers, "
                                 "names and numpy functions)")
            if not abs(v) <= EXPR_MAX_LITERAL:
                raise ValueError(f"expression {src!r}: number {v!r} is too large (at most {EXPR_MAX_LITERAL:g})")
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow):
            e = node.right
            while isinstance(e, ast.UnaryOp) and isinstance(e.op, (ast.USub, ast.UAdd)):
                e = e.operand
            if isinstance(e, ast.Constant) and not abs(e.value) <= EXPR_MAX_EXPONENT:
                raise ValueError(f"expression {src!r}: exponent {e.value!r} is too large (at most {EXPR_MAX_EXPONENT:g})")
    tree = ast.fix_missing_locations(_FloatLiterals().visit(tree))
    code = compile(tree, "<bc expression>", "eval")

    def raw(**kw):
        with np.errstate(all="ignore"):
            return eval(code, {"__builtins__": {}}, {**_NP_NAMES, **kw})

    def f(**kw):
        try:
            return raw(**kw)
        except OverflowError:  # a float power out of range: the NaN/Inf monitor stops the run
            return np.inf

    # one trial evaluation at sample values: strings, wrong arities, overflow ... fail now
    sample = {n: (0.5 if n == "t" else np.array([0.0, 0.25, 1.0])) for n in names}
    try:
        val = np.asarray(raw(**sample), dtype=float)
    except Exception as e:
        raise ValueError(f"expression {src!r} does not evaluate to numbers: {type(e).__name__}: {e}") from None
    if val.ndim > 1 or (val.ndim == 1 and val.shape[0] != 3):
        raise ValueError(f"expression {src!r} gives shape {val.shape}, not one value per face")
    return f


class BC:
    kind = "dirichlet"
    name = "?"

    def velocity(self, t, solver, faces):
        raise NotImplementedError

    def advance(self, dt, t, solver, faces):
        pass

    def __repr__(self):
        return f"{type(self).__name__}()"


@BOUNDARY_CONDITIONS.register("wall")
class Wall(BC):
    """No-slip stationary wall: u = 0."""

    name = "wall"

    def velocity(self, t, solver, faces):
        return np.zeros((len(faces), 3))


@BOUNDARY_CONDITIONS.register("moving_wall")
class MovingWall(BC):
    """No-slip wall moving with a constant velocity vector ``velocity`` (tangential part used)."""

    name = "moving_wall"

    def __init__(self, velocity=(0.0, 0.0, 0.0)):
        self.U = np.asarray(velocity, float)

    def velocity(self, t, solver, faces):
        n = solver.geom.normal[faces]
        u = np.broadcast_to(self.U, (len(faces), 3))
        return u - np.einsum("fi,i->f", n, self.U)[:, None] * n


@BOUNDARY_CONDITIONS.register("slip")
@BOUNDARY_CONDITIONS.register("symmetry")
class Slip(BC):
    """Free slip / symmetry plane: u.n = 0, zero tangential stress."""

    kind = "slip"
    name = "slip"

    def velocity(self, t, solver, faces):
        g = solver.geom
        uc = solver.u[g.owner[faces]]
        n = g.normal[faces]
        return uc - np.einsum("fi,fi->f", uc, n)[:, None] * n


@BOUNDARY_CONDITIONS.register("periodic")
class Periodic(BC):
    """Marker: the patch is one side of a periodic pair merged by the mesh (no faces left)."""

    kind = "periodic"
    name = "periodic"


@BOUNDARY_CONDITIONS.register("velocity_inlet")
class VelocityInlet(BC):
    """Prescribed inflow velocity U(t, x) * direction (default: -N, into the domain).

    profile "constant":   value=U
    profile "polynomial": U(t) = C * sum_{i=1..7} a_i t^(7-i) for 0 <= t <= t_end, 0 after
                          (Table IV; ``coefficients`` = [a_1..a_7], ``C``, ``t_end``)
    profile "expression": ``expression`` of t, x, y, z with numpy functions (e.g. "0.1*sin(t)")
    ``mask`` (optional expression of x, y, z, t): multiplies the profile (e.g. "y < 0.1")."""

    name = "velocity_inlet"

    def __init__(self, profile="constant", value=0.0, coefficients=None, C=1.0, t_end=np.inf, expression=None,
                 direction=None, mask=None):
        self.profile = profile
        if profile == "constant":
            self._U = lambda t, x, y, z: np.full(x.shape, float(value))
        elif profile == "polynomial":
            if coefficients is None:
                from ufvm import constants as Cn

                coefficients = getattr(Cn, "INFLOW_COEFFS", None)
                if coefficients is None:
                    raise ValueError("velocity_inlet polynomial: give 'coefficients' [a_1..a_7]")
            a = np.asarray(coefficients, float)
            deg = len(a) - 1

            def U(t, x, y, z, a=a, deg=deg):
                val = C * sum(a[i] * t ** (deg - i) for i in range(deg + 1)) if 0.0 <= t <= t_end else 0.0
                return np.full(x.shape, val)

            self._U = U
        elif profile == "expression":
            if not expression:
                raise ValueError("velocity_inlet expression: give 'expression'")
            f = safe_expression(str(expression))
            self._U = lambda t, x, y, z: np.broadcast_to(np.asarray(f(t=t, x=x, y=y, z=z), float), x.shape)
        else:
            raise ValueError(f"velocity_inlet: unknown profile {profile!r} (constant, polynomial, expression)")
        self.direction = None if direction is None else np.asarray(direction, float) / np.linalg.norm(direction)
        self._mask = safe_expression(str(mask)) if mask else None

    def velocity(self, t, solver, faces):
        xf = solver.mesh.face_centroid[faces]
        x, y, z = xf[:, 0], xf[:, 1], xf[:, 2]
        U = np.array(self._U(t, x, y, z), float)
        if self._mask is not None:
            U = U * np.asarray(self._mask(t=t, x=x, y=y, z=z), float)
        d = -solver.geom.normal[faces] if self.direction is None else np.broadcast_to(self.direction, (len(faces), 3))
        return U[:, None] * d


@BOUNDARY_CONDITIONS.register("convective_outlet")
class ConvectiveOutlet(BC):
    """Convective outflow du/dt + U_c du/dn = 0 (implicit in the face value, explicit in the
    cell value), U_c = ``U`` or the mean outflow velocity; then a global mass-balance
    correction adds a uniform normal velocity so that the net mass flux through the boundary
    balances the density change inside (exact discrete continuity for the Poisson system)."""

    name = "convective_outlet"

    def __init__(self, U=None):
        self.Uc = U
        self.ub = None

    def velocity(self, t, solver, faces):
        if self.ub is None:
            self.ub = solver.u[solver.geom.owner[faces]].copy()
        return self.ub

    def advance(self, dt, t, solver, faces):
        g = solver.geom
        uc = solver.u[g.owner[faces]]
        if self.ub is None:
            self.ub = uc.copy()
        n = g.normal[faces]
        A = g.area[faces]
        Uc = self.Uc
        if Uc is None:
            Uc = max(float(np.sum(np.einsum("fi,fi->f", self.ub, n) * A) / A.sum()), 0.0)
        a = dt * Uc / g.dn[faces]
        self.ub = (self.ub + a[:, None] * uc) / (1.0 + a[:, None])
        # global mass balance (rho on the face = owner density at n+1)
        rho_b = solver.rho_n1[g.owner[faces]]
        other = solver.boundary_mass_flux(t + dt, exclude=self) + solver.mass_source()
        mine = float(np.sum(rho_b * np.einsum("fi,fi->f", self.ub, n) * A))
        dU = -(other + mine) / float(np.sum(rho_b * A))
        self.ub = self.ub + dU * n


@BOUNDARY_CONDITIONS.register("pressure_reference")
class PressureReference(BC):
    """Fixed dynamic pressure ``value`` (Dirichlet for the Poisson equation), zero-gradient
    velocity; removes the pressure null space."""

    kind = "pressure"
    name = "pressure_reference"

    def __init__(self, value=0.0):
        self.p_value = float(value)

    def velocity(self, t, solver, faces):
        return solver.u[solver.geom.owner[faces]].copy()


def make_bc(spec):
    """A BC object from an object (returned as is), a name, or a table {"type": name, ...}."""
    if isinstance(spec, BC):
        return spec
    if isinstance(spec, str):
        return BOUNDARY_CONDITIONS.get(spec)()
    spec = dict(spec)
    name = spec.pop("type", None)
    if name is None:
        raise ValueError(f"boundary condition table {spec!r} needs a 'type'")
    cls = BOUNDARY_CONDITIONS.get(name)
    try:
        return cls(**spec)
    except TypeError as exc:
        raise ValueError(f"boundary condition {name!r}: {exc}") from None
