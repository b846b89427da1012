"""Boundary conditions: registry names, inlet profiles (Table IV polynomial, safe expressions),
convective outlet with global mass balance, pressure reference; interp_fields contents."""

import numpy as np
import pytest

from ufvm.flow import BOUNDARY_CONDITIONS, FlowSolver, make_bc
from ufvm.flow.bc import safe_expression
from ufvm.mesh.generate import box
from ufvm.registry import UnknownNameError


def test_registry_names():
    for name in ("wall", "moving_wall", "slip", "symmetry", "periodic", "velocity_inlet", "convective_outlet", "pressure_reference"):
        assert name in BOUNDARY_CONDITIONS
    with pytest.raises(UnknownNameError, match="did you mean 'wall'"):
        make_bc({"type": "wal"})


def test_polynomial_profile_table_iv():
    a = [62278, -47082, 13686, -2062, 159.5, -1.289, 0.006]
    bc = make_bc({"type": "velocity_inlet", "profile": "polynomial", "coefficients": a, "C": 1.3, "t_end": 0.27})

    class S:  # minimal solver stand-in
        class geom:
            normal = np.array([[-1.0, 0, 0]])

        class mesh:
            face_centroid = np.zeros((1, 3))

    t = 0.1
    expect = 1.3 * sum(ai * t ** (6 - i) for i, ai in enumerate(a))
    assert np.allclose(bc.velocity(t, S, np.array([0]))[0], [expect, 0, 0])
    assert np.allclose(bc.velocity(0.3, S, np.array([0])), 0.0)  # after the inflow time


def test_expression_is_sandboxed():
    f = safe_expression("0.5*sin(t) + x*y")
    assert np.isclose(f(t=1.0, x=2.0, y=3.0, z=0.0), 0.5 * np.sin(1.0) + 6.0)
    for bad in ("__import__('os')", "x.__class__", "open('f')", "(lambda: 1)()"):
        with pytest.raises(ValueError):
            safe_expression(bad)


@pytest.mark.parametrize("outlet", [{"type": "convective_outlet"}, {"type": "pressure_reference", "value": 0.0}])
def test_inlet_outlet_channel_mass_balance(outlet):
    m = box(12, 6, 1, (0, 0, 0), (2.0, 1.0, 1.0 / 6), periodic="z", kind="hex")
    bcs = {"xmin": {"type": "velocity_inlet", "profile": "expression", "expression": "4*y*(1-y)"},
           "xmax": outlet, "ymin": "wall", "ymax": "wall"}
    s = FlowSolver(m, 1.0, 0.05, bcs)
    s.set_initial("quiescent")
    for _ in range(20):
        info = s.step(0.02)
        assert info.continuity_residual < 1e-8
    a, b = m.patch_slices["xmin"]
    c, d = m.patch_slices["xmax"]
    q_in = -np.sum(s.uN[a:b] * m.face_area[a:b])
    q_out = np.sum(s.uN[c:d] * m.face_area[c:d])
    yf = m.face_centroid[a:b, 1]
    assert q_in == pytest.approx(np.sum(4 * yf * (1 - yf) * m.face_area[a:b]), rel=1e-12)
    assert q_out == pytest.approx(q_in, rel=1e-9)
    assert s.singular == (outlet["type"] != "pressure_reference")


def test_interp_fields_solid_body():
    """Solid-body rotation u = Omega (-y, x): curl = 2 Omega e_z, Du/Dt = -Omega^2 (x, y),
    grad u exact (linear field, boundary values exact)."""
    m = box(8, 8, 1, (-1, -1, 0), (1, 1, 0.25), periodic="z", kind="prism")
    W = 0.7
    s = FlowSolver(m, 1.0, 0.0, {p: {"type": "slip"} for p in ("xmin", "xmax", "ymin", "ymax")})
    s.set_initial(lambda x: (np.stack([-W * x[:, 1], W * x[:, 0], 0 * x[:, 0]], 1), None), project=False)
    s.ub = np.stack([-W * m.face_centroid[m.n_internal:, 1], W * m.face_centroid[m.n_internal:, 0], 0 * m.face_centroid[m.n_internal:, 0]], 1)
    f = s.interp_fields()
    assert set(f) >= {"u", "curl_u", "DuDt", "grad_p", "grad_u", "grad_curl_u", "grad_DuDt", "grad_grad_p"}
    assert np.allclose(f["curl_u"][:, 2], 2 * W) and np.allclose(f["curl_u"][:, :2], 0)
    x = m.cell_centroid
    assert np.allclose(f["DuDt"][:, :2], -W * W * x[:, :2])
