"""Case-file schema: defaults, and every documented failure names file, key and remedy."""

import textwrap
from pathlib import Path

import pytest

from ufvm.case import schema
from ufvm.case.loader import (
    apply_overrides,
    case_hash,
    load_case,
    load_case_text,
    parse_override,
    validate_dict,
)
from ufvm.errors import CaseError

BASE = textwrap.dedent(
    """
    [mesh]
    generator = "box"
    params = {nx = 4, ny = 4, nz = 1, periodic = "z"}
    [time]
    dt = 1e-3
    end = 0.01
    [boundary.xmin]
    type = "wall"
    [boundary.ymax]
    type = "moving_wall"
    velocity = [1, 0, 0]
    """
)


def load(text=BASE, overrides=(), file="case.toml"):
    return load_case_text(text, file=file, overrides=overrides)


def err(text=BASE, overrides=()):
    with pytest.raises(CaseError) as e:
        load(text, overrides)
    return str(e.value)


def test_defaults_filled():
    c = load()
    assert c["fluid"] == {"rho": 1000.0, "mu": 1e-3}
    assert c["physics"]["gravity"] == [0.0, -9.81, 0.0]
    assert c["time"]["adaptive"] is False and c["time"]["max_steps"] is None
    assert c["boundary"]["ymax"]["velocity"] == [1.0, 0.0, 0.0]
    assert c["bubbles"]["inject"] == []
    assert c["solver"]["amg"] == "smoothed_aggregation"
    assert c["flow"]["analytic"]["params"] == {}


def test_unknown_key_names_file_key_and_closest():
    msg = err(BASE + "\n[fluid]\nrhoo = 998.0\n")
    assert msg.startswith("case.toml: fluid.rhoo:")
    assert "did you mean 'fluid.rho'" in msg


def test_unknown_section_closest():
    msg = err(BASE + "\n[bubles]\nenabled = true\n")
    assert "bubles" in msg and "did you mean 'bubbles'" in msg


def test_wrong_type_names_key_value_and_type():
    msg = err(BASE.replace("dt = 1e-3", 'dt = "fast"'))
    assert "time.dt" in msg and "'fast'" in msg and "expected a number" in msg


def test_bool_is_not_a_number():
    assert "expected a number" in err(BASE + "\n[fluid]\nmu = true\n")


def test_int_accepted_for_float():
    assert load(BASE + "\n[fluid]\nrho = 998\n")["fluid"]["rho"] == 998.0


def test_out_of_range_names_range():
    msg = err(BASE + "\n[fluid]\nrho = -1.0\n")
    assert "fluid.rho" in msg and "-1.0" in msg and "> 0" in msg


def test_nan_rejected():
    assert "not finite" in err(BASE + "\n[fluid]\nmu = nan\n")


def test_unknown_model_lists_allowed():
    msg = err(BASE.replace('type = "wall"', 'type = "wal"'))
    assert "boundary.xmin.type" in msg and "did you mean 'wall'" in msg
    assert "convective_outlet" in msg


def test_variant_key_only_for_its_type():
    msg = err(BASE.replace('type = "wall"', 'type = "wall"\nU = 1.0'))
    assert "only valid when type is one of 'convective_outlet'" in msg


def test_required_key_missing():
    assert "missing required key 'time.end'" in err(BASE.replace("end = 0.01", ""))
    assert "boundary.ymax.velocity" in err(BASE.replace("velocity = [1, 0, 0]", ""))


def test_vec3_length():
    assert "array of 3 numbers" in err(BASE + "\n[physics]\ngravity = [0, -9.81]\n")


def test_toml_syntax_error_names_file_and_line():
    msg = err("[time\n")
    assert msg.startswith("case.toml:") and "line 1" in msg


def test_dt_required_unless_adaptive():
    assert "time.dt" in err(BASE.replace("dt = 1e-3", ""))
    c = load(BASE.replace("dt = 1e-3", "adaptive = true"))
    assert c["time"]["dt"] is None


def test_mesh_required_for_navier_stokes_not_for_analytic():
    text = "[time]\ndt = 1e-3\nend = 1.0\n"
    assert "mesh" in err(text)
    c = load(text + '[flow]\nmode = "analytic"\n[flow.analytic]\nname = "rankine"\n')
    assert c["flow"]["analytic"]["name"] == "rankine"


def test_two_way_needs_navier_stokes():
    text = ("[time]\ndt = 1e-3\nend = 1.0\n[flow]\nmode = \"analytic\"\n[flow.analytic]\n"
            "name = \"rankine\"\n[bubbles]\nenabled = true\ncoupling = \"two-way\"\n")
    assert "bubbles.coupling" in err(text)


def test_periodic_pairs():
    msg = err(BASE.replace('generator = "box"', 'generator = "box"\nperiodic = ["zmin"]'))
    assert "mesh.periodic" in msg and '"a:b"' in msg
    bad = BASE + '[boundary.front]\ntype = "periodic"\n'
    assert "boundary.front.type" in err(bad)


def test_inject_array_of_tables():
    text = BASE + textwrap.dedent(
        """
        [bubbles]
        enabled = true
        [[bubbles.inject]]
        position = [0.01, 0, 0.002]
        diameter = 1e-3
        [[bubbles.inject]]
        position = [0.0, 0, 0.002]
        diameter = 8e-4
        velocity = [0, 0, 0]
        count = 4
        """
    )
    c = load(text)
    inj = c["bubbles"]["inject"]
    assert inj[0]["velocity"] == "fluid" and inj[1]["velocity"] == [0.0, 0.0, 0.0]
    assert inj[1]["count"] == 4 and inj[0]["density"] == 1.2
    msg = err(text.replace("diameter = 8e-4", "diameter = -8e-4"))
    assert "bubbles.inject[1].diameter" in msg
    msg = err(text.replace("velocity = [0, 0, 0]", 'velocity = "liquid"'))
    assert "bubbles.inject[1].velocity" in msg and '"fluid"' in msg


def test_paths_resolved_relative_to_case(tmp_path):
    (tmp_path / "case.toml").write_text(BASE.replace('generator = "box"', 'file = "m.msh"')
                                        .replace('params = {nx = 4, ny = 4, nz = 1, '
                                                 'periodic = "z"}', ""))
    c = load_case(tmp_path / "case.toml")
    assert Path(c["mesh"]["file"]) == (tmp_path / "m.msh").resolve()
    assert c["case"]["name"] == tmp_path.name


def test_missing_case_file(tmp_path):
    with pytest.raises(CaseError, match="not found"):
        load_case(tmp_path / "nope.toml")


# ---- overrides -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, parts, value",
    [
        ("time.end=0.5", ["time", "end"], 0.5),
        ("boundary.top.type=slip", ["boundary", "top", "type"], "slip"),
        ('boundary.top.type="slip"', ["boundary", "top", "type"], "slip"),
        ("physics.gravity=[0, 0, -9.81]", ["physics", "gravity"], [0, 0, -9.81]),
        ("bubbles.enabled=true", ["bubbles", "enabled"], True),
        ("bubbles.inject.0.diameter=1e-3", ["bubbles", "inject", 0, "diameter"], 1e-3),
        ("case.description=a b c", ["case", "description"], "a b c"),
    ],
)
def test_parse_override(text, parts, value):
    assert parse_override(text) == (parts, value)


@pytest.mark.parametrize("bad", ["time.end", "=3", "time..end=1", "time.e nd=1"])
def test_bad_override(bad):
    with pytest.raises(CaseError, match="--set"):
        parse_override(bad)


def test_override_applied_and_blamed():
    c = load(overrides=["time.end=0.5", "boundary.xmin.type=slip"])
    assert c["time"]["end"] == 0.5 and c["boundary"]["xmin"]["type"] == "slip"
    with pytest.raises(CaseError) as e:
        load(overrides=["fluid.rhoo=1"])
    assert str(e.value).startswith("--set: fluid.rhoo:") and "fluid.rho" in str(e.value)
    with pytest.raises(CaseError, match="index 3 out of range"):
        apply_overrides({"bubbles": {"inject": []}}, ["bubbles.inject.3.diameter=1"])
    with pytest.raises(CaseError, match="not a table"):
        apply_overrides({"time": {"end": 1.0}}, ["time.end.x=1"])


def test_case_hash_ignores_end_and_output():
    a = load()
    assert case_hash(a) == case_hash(load(overrides=["time.end=5", "output.vtk=false"]))
    assert case_hash(a) != case_hash(load(overrides=["fluid.mu=2e-3"]))


def test_validate_dict_python_api():
    c = validate_dict({"time": {"dt": 1e-3, "end": 1.0}, "flow": {"mode": "analytic",
                      "analytic": {"name": "gaussian", "params": {"gamma": 0.03}}}})
    assert c["flow"]["analytic"]["params"]["gamma"] == 0.03


# ---- extension API -------------------------------------------------------------------


def test_register_key_section_variant():
    try:
        schema.register_key("solver", schema.Key("smoother", "str", "jacobi", "smoother",
                                                 choices=lambda: ["jacobi", "gs"]))
        schema.register_section("plugin_x", "a test plugin", [
            schema.Key("level", "int", 1, "level", min=0, max=3)])
        schema.register_variant("initial", "quiescent", [schema.Key("note", "str", "",
                                                                    "test")])
        c = load(BASE + "\n[plugin_x]\nlevel = 2\n[solver]\nsmoother = \"gs\"\n")
        assert c["plugin_x"]["level"] == 2 and c["solver"]["smoother"] == "gs"
        assert c["initial"]["note"] == ""
        assert "[0, 3]" in err(BASE + "\n[plugin_x]\nlevel = 7\n")
        assert "allowed: jacobi, gs" in err(BASE + "\n[solver]\nsmoother = \"sor\"\n")
    finally:
        schema.SCHEMA.sections.pop("plugin_x", None)
        schema.get_section("solver").keys.pop("smoother", None)
        schema.get_section("initial").variants.pop("quiescent", None)


def test_registry_names_fallback_and_lookup():
    fn = schema.registry_names(["ufvm.no_such_module"], ["x"], ["a", "b"])
    assert fn() == ["a", "b"]
    drag = schema.registry_names(["ufvm.bubbles.forces"], ["drag"], ["zzz"])()
    assert "schiller_naumann" in drag or drag == ["zzz"]


def test_boundary_tables_build_the_registered_conditions():
    """The schema's BC keys are the constructor arguments of ufvm.flow.bc's classes."""
    bc = pytest.importorskip("ufvm.flow.bc")
    from ufvm.case.loader import model_kwargs

    text = BASE + textwrap.dedent(
        """
        [boundary.inlet]
        type = "velocity_inlet"
        profile = "expression"
        expression = "0.1*sin(t)"
        direction = [1, 0, 0]
        [boundary.outlet]
        type = "convective_outlet"
        [boundary.top]
        type = "pressure_reference"
        value = 2.0
        """
    )
    c = load(text)
    for name, spec in c["boundary"].items():
        obj = bc.make_bc({"type": spec["type"], **model_kwargs(spec)})
        assert obj.name in (spec["type"], "slip")


def test_model_params_checked():
    pytest.importorskip("ufvm.analytic.flows")
    text = ('[time]\ndt = 1e-3\nend = 1.0\n[flow]\nmode = "analytic"\n[flow.analytic]\n'
            'name = "gaussian"\nparams = {gama = 0.03}\n')
    msg = err(text)
    assert "flow.analytic.params" in msg and "gama" in msg
    load(text.replace("gama", "gamma"))


def test_initial_params_checked():
    pytest.importorskip("ufvm.flow.initial")
    msg = err(BASE + '[initial]\ntype = "taylor_green"\nparams = {UU = 1.0}\n')
    assert "initial.params" in msg and "UU" in msg
    load(BASE + '[initial]\ntype = "taylor_green"\nparams = {U = 1.0}\n')


def test_boundary_condition_built_at_validation():
    pytest.importorskip("ufvm.flow.bc")
    msg = err(BASE + '[boundary.inlet]\ntype = "velocity_inlet"\nprofile = "expression"\n')
    assert "boundary.inlet" in msg and "expression" in msg
    msg = err(BASE + '[boundary.inlet]\ntype = "velocity_inlet"\nprofile = "expression"\n'
              'expression = "import os"\n')
    assert "boundary.inlet" in msg


def test_unset_bc_keys_left_out():
    c = load(BASE + '[boundary.inlet]\ntype = "velocity_inlet"\nprofile = "polynomial"\n'
             'coefficients = [1.0, 0.0]\n')
    inlet = c["boundary"]["inlet"]
    assert "t_end" not in inlet and "direction" not in inlet
    assert inlet["C"] == 1.0 and inlet["coefficients"] == [1.0, 0.0]
    bc = pytest.importorskip("ufvm.flow.bc")
    bc.make_bc(inlet)  # the validated table is the constructor's keyword arguments
