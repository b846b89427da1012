"""A study's bad input is refused when it is loaded, before any run starts (issue #15):
overrides that would be accepted and ignored, malformed overrides, a shipped mesh's resolution
that its generator cannot parse (found only when that run started, possibly after a 50-minute
precursor)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from _cases import tiny_case
from ufvm.case.loader import load_case_text, validate_dict
from ufvm.cli import main
from ufvm.errors import CaseError
from ufvm.study import sweep

ROOT = Path(__file__).resolve().parents[2]
VT_CASE = ROOT / "cases" / "vortex_tube" / "case.toml"

STUDY = textwrap.dedent(
    """
    [study]
    name = "val"
    case = "case.toml"

    [[sweep]]
    name = "mu"
    key = "fluid.mu"
    values = [1e-3, 2e-3]

    [[metric]]
    name = "cost"
    type = "cost"
    """
)

PRECURSOR = "\n[precursor]\nset = { time = { end = 0.002 } }\n"


def _files(tmp_path, study=STUDY, case=None):
    (tmp_path / "case.toml").write_text(case or tiny_case("val"))
    (tmp_path / "study.toml").write_text(study)
    return tmp_path / "study.toml"


# ------------------------------------------------------------------ --set precursor.* with no precursor
def test_a_precursor_override_of_a_study_without_precursor_is_refused(tmp_path):
    f = _files(tmp_path)
    with pytest.raises(CaseError) as e:
        sweep.load_study(f, ["precursor.time.end=1.0"])
    msg = str(e.value)
    assert "precursor.time.end" in msg and "no precursor" in msg
    # the same key on a study that has one is taken (the precursor's case)
    f = _files(tmp_path, STUDY + PRECURSOR)
    cfg = sweep.load_study(f, ["precursor.time.end=0.003"])
    assert cfg["precursor"]["set"]["time"]["end"] == 0.003


def test_a_precursor_override_of_a_disabled_precursor_is_refused(tmp_path):
    f = _files(tmp_path, STUDY + PRECURSOR + "enabled = false\n")
    with pytest.raises(CaseError) as e:
        sweep.load_study(f, ["precursor.time.end=1.0"])
    assert "precursor.time.end" in str(e.value) and "enabled = false" in str(e.value)


def test_quick_precursor_keys_of_a_study_without_precursor_are_refused(tmp_path):
    f = _files(tmp_path, STUDY + "\n[quick]\nprecursor = { time = { end = 0.001 } }\n")
    with pytest.raises(CaseError) as e:
        sweep.load_study(f)  # a fault of the file, with or without --quick
    assert e.value.key == "quick.precursor.time.end" and "no precursor" in str(e.value)


def test_the_cli_refuses_a_precursor_override_with_exit_3_and_no_run_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    f = _files(tmp_path)
    rc = main(["study", str(f), "--set", "precursor.time.end=1.0", "--max-runs", "0"])
    err = capsys.readouterr().err
    assert rc == 3 and "precursor.time.end" in err and "no precursor" in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("bad", ["foo.bar=1", "study.a.b=1", "sweep.mu.x=[1]", "metric.cost=1", "case.x=1",
                                 "precursor.x=1"])
def test_a_malformed_override_names_every_accepted_form(tmp_path, bad):
    f = _files(tmp_path, STUDY + PRECURSOR)
    with pytest.raises(CaseError) as e:
        sweep.load_study(f, [bad])
    msg = str(e.value)
    assert bad in msg
    for form in ("study.KEY=V", "sweep.NAME=[...]", "metric.NAME.KEY=V", "precursor.SECTION.KEY=V",
                 "case.SECTION.KEY=V"):
        assert form in msg, (form, msg)


# ------------------------------------------------------------------ shipped-mesh resolutions
def _vt_case(res):
    from ufvm.case.loader import parse_toml

    raw = parse_toml(VT_CASE.read_bytes(), file=str(VT_CASE))
    raw["mesh"]["resolution"] = res
    return raw


@pytest.mark.parametrize("res", ["7x", "axb", "1x1x1", "0.0"])
def test_a_bad_vortex_tube_resolution_is_a_case_error_at_validation(res):
    with pytest.raises(CaseError) as e:
        validate_dict(_vt_case(res), name="vt", base_dir=VT_CASE.parent)
    assert e.value.key == "mesh.resolution" and repr(res) in str(e.value) and "vortex_tube" in str(e.value)


@pytest.mark.parametrize("res", ["tiny", "full-2d", "40x7x1", "0.25"])
def test_good_vortex_tube_resolutions_pass(res):
    case = validate_dict(_vt_case(res), name="vt", base_dir=VT_CASE.parent)
    assert case["mesh"]["resolution"] == res


@pytest.mark.parametrize("gen,res,ok", [
    ("gaussian_box", "tiny", True), ("gaussian_box", "16x2", True), ("gaussian_box", "16xx2", False),
    ("gaussian_box", "0x2", False), ("gaussian_box", "-4", False),
    ("rankine", "small-core", True), ("rankine", "smal", False), ("rankine", "10x0", False),
    ("tet_pipe", "4-prism", True), ("tet_pipe", "4-hex", False),
    ("taylor_green_box", "16x2-tet", True), ("taylor_green_box", "16-quad", False),
    ("mixed_box", "8x2", True), ("mixed_box", "6x2", False),
    ("vortex_tube_refined", "tiny-tri", True), ("vortex_tube_refined", "tiny-quad", False),
    ("tet_box", "small", True), ("tet_box", "8", True), ("tet_box", "eight", False), ("tet_box", "0", False),
])
def test_every_shipped_generator_checks_its_resolution_when_the_case_is_loaded(gen, res, ok):
    text = tiny_case("r").replace('generator = "box"', f'generator = "{gen}"\nresolution = "{res}"')
    text = "\n".join(ln for ln in text.splitlines() if not ln.startswith("params = {nx"))
    if ok:
        assert load_case_text(text)["mesh"]["resolution"] == res
    else:
        with pytest.raises(CaseError) as e:
            load_case_text(text)
        assert e.value.key == "mesh.resolution" and repr(res) in str(e.value)


def test_a_bad_resolution_in_a_sweep_refuses_the_study_before_any_run(tmp_path, capsys, monkeypatch):
    """A swept resolution the generator cannot parse: `ufvm study` exits 3 naming the run, the
    key and the value, and no run (not even the precursor) has started."""
    monkeypatch.chdir(tmp_path)
    study = textwrap.dedent(
        f"""
        [study]
        name = "vtres"
        case = "{VT_CASE}"

        [precursor]
        set = {{ time = {{ end = 0.01 }} }}

        [[sweep]]
        name = "mesh"
        key = "mesh.resolution"
        values = ["tiny", "7x"]

        [[metric]]
        name = "cost"
        type = "cost"
        """
    )
    (tmp_path / "study.toml").write_text(study)
    rc = main(["study", str(tmp_path / "study.toml"), "--max-runs", "0"])
    err = capsys.readouterr().err
    assert rc == 3, err
    assert "[run 7x]" in err and "mesh.resolution" in err and "'7x'" in err
    assert not (tmp_path / "runs").exists()


# ------------------------------------------------------------------ keys accepted and ignored, runs that collide
AXIS = '\n[[sweep]]\nname = "dt"\nkey = "time.dt"\nvalues = [1e-3, 5e-4]\n'


@pytest.mark.parametrize("extra,key,words", [
    # one axis with key and keys: key was ignored
    ('\n[[sweep]]\nname = "b"\nkey = "time.dt"\nkeys = ["fluid.rho"]\nvalues = [1.0]\n', "sweep[1].key",
     "not both"),
    # two axes of one name: the second's point overwrote the first's
    ('\n[[sweep]]\nname = "mu"\nkey = "fluid.rho"\nvalues = [1000.0]\n', "sweep[1].name", "two sweep axes"),
    # one case key in two axes: the later axis' value won silently
    ('\n[[sweep]]\nname = "mu2"\nkey = "fluid.mu"\nvalues = [3e-3]\n', "sweep[1].key", "fluid.mu"),
    # two metrics of one name: one value in summary.json
    ('\n[[metric]]\nname = "cost"\ntype = "spacing"\n', "metric[1].name", "two metrics"),
    # a metric measured only on the precursor of a study without one: never measured
    ('\n[[metric]]\nname = "h"\ntype = "spacing"\nmeasured_on = "precursor"\n', "metric[1].measured_on",
     "no precursor"),
    # two charts writing one PNG
    ('\n[[chart]]\nx = "mu"\ny = ["cost"]\n\n[[chart]]\nx = "mu"\ny = ["cost"]\nlog = true\n', "chart[1].file",
     "chart[0]"),
    # the run's case name is the study's: a case.name set in [base] was overwritten
    ('\n[base]\ncase.name = "mine"\n', "base.case.name", "ignored"),
])
def test_study_keys_that_would_be_ignored_or_overwritten_are_refused(tmp_path, extra, key, words):
    f = _files(tmp_path, STUDY + extra)
    with pytest.raises(CaseError) as e:
        sweep.load_study(f)
    assert e.value.key == key and words in str(e.value), (e.value.key, str(e.value))


def test_sweep_labels_must_match_the_values(tmp_path):
    f = _files(tmp_path, STUDY.replace("values = [1e-3, 2e-3]", 'values = [1e-3, 2e-3]\nlabels = ["a"]'))
    with pytest.raises(CaseError) as e:
        sweep.load_study(f)  # the second value's label was made up, a third label would be dropped
    assert e.value.key == "sweep[0].labels" and "1 labels for 2 values" in str(e.value)


@pytest.mark.parametrize("values,labels", [("[1.0000001e-3, 1.0000002e-3]", None),  # both labelled "0.001"
                                          ("[1e-3, 2e-3]", '["a", "a"]')])
def test_two_runs_in_one_folder_are_refused(tmp_path, values, labels):
    """Runs of different cases with one name share a run folder: the second would find the
    first's done.json and checkpoints (refused only after the first had run, or resumed from
    the other case's state)."""
    body = STUDY.replace("values = [1e-3, 2e-3]", f"values = {values}" + (f"\nlabels = {labels}" if labels else ""))
    f = _files(tmp_path, body)
    with pytest.raises(CaseError) as e:
        sweep.load_study(f)
    assert "one run folder" in str(e.value) and e.value.key == "sweep[0].labels", str(e.value)


def test_a_precursor_named_like_a_run_is_refused(tmp_path):
    body = STUDY.replace("values = [1e-3, 2e-3]", 'values = [1e-3, 2e-3]\nlabels = ["precursor", "b"]')
    f = _files(tmp_path, body + PRECURSOR)
    with pytest.raises(CaseError) as e:
        sweep.load_study(f)
    assert "one run folder" in str(e.value)


def test_quick_sweep_of_an_unknown_axis_names_the_study_file(tmp_path):
    f = _files(tmp_path, STUDY + '\n[quick]\nsweep.muu = [1e-3]\n')
    with pytest.raises(CaseError) as e:
        sweep.load_study(f, quick=True)
    assert e.value.key == "quick.sweep.muu" and "did you mean 'mu'" in str(e.value) and str(f) in str(e.value)


# ------------------------------------------------------------------ [mesh] keys the mesh would not read
@pytest.mark.parametrize("old,new,key", [
    # a structured generator: mesh.periodic was ignored (its pairs are its params.periodic)
    ('[initial]', 'periodic = ["zmin:zmax"]\n[initial]', "mesh.periodic"),
    # a misspelt argument of the generator: found when the mesh was built (the run's start)
    ('periodic = "z"}', 'periodc = "z"}', "mesh.params"),
    ('generator = "box"', 'generator = "box"\nresolution = "tiny"', "mesh.resolution"),
])
def test_mesh_keys_a_structured_generator_would_not_read_are_refused_at_load(old, new, key):
    text = tiny_case("m")
    assert old in text
    with pytest.raises(CaseError) as e:
        load_case_text(text.replace(old, new, 1))
    assert e.value.key == key, str(e.value)


def test_a_misspelt_generator_argument_names_the_close_one():
    with pytest.raises(CaseError) as e:
        load_case_text(tiny_case("m").replace('periodic = "z"}', 'periodc = "z"}'))
    assert "did you mean 'periodic'" in str(e.value)


@pytest.mark.parametrize("mesh,key", [
    ('[mesh]\nfile = "box.msh"\nresolution = "tiny"\n', "mesh.resolution"),
    ('[mesh]\nfile = "box.msh"\nparams = {nx = 4}\n', "mesh.params"),
    ('[mesh]\ngenerator = "gaussian_box"\nresolution = "tiny"\nparams = {nx = 4}\n', "mesh.params"),
])
def test_mesh_keys_a_file_or_shipped_mesh_would_ignore_are_refused_at_load(mesh, key):
    text = tiny_case("m")
    start = text.index("[mesh]")
    end = text.index("[initial]")
    with pytest.raises(CaseError) as e:
        load_case_text(text[:start] + mesh + text[end:])
    assert e.value.key == key and "ignored" in str(e.value), str(e.value)


def test_a_misspelt_generator_argument_in_a_sweep_refuses_the_study(tmp_path):
    body = STUDY.replace('key = "fluid.mu"\nvalues = [1e-3, 2e-3]',
                         'key = "mesh.params.nzz"\nvalues = [1, 2]')
    f = _files(tmp_path, body)
    cfg = sweep.load_study(f)
    with pytest.raises(CaseError) as e:
        for r in sweep.plan(cfg):  # what ufvm study does before any run starts
            sweep.make_case(cfg, r)
    assert e.value.key == "mesh.params" and "[run 1]" in str(e.value) and "nzz" in str(e.value)


def test_a_missing_mesh_file_of_a_run_refuses_the_study_before_any_run(tmp_path, capsys, monkeypatch):
    """A swept mesh.file that is not there failed only when its run started (exit 4), after
    the runs before it; now `ufvm study` refuses the study naming the run and the file."""
    monkeypatch.chdir(tmp_path)
    from ufvm.mesh import generate, native

    native.save(generate.box(4, 4, 1, hi=(0.01, 0.01, 0.0025), periodic="z"), tmp_path / "a.npz")
    text = tiny_case("m")
    s, e = text.index("[mesh]"), text.index("[initial]")
    case = text[:s] + '[mesh]\nfile = "a.npz"\n' + text[e:]
    body = STUDY.replace('key = "fluid.mu"\nvalues = [1e-3, 2e-3]',
                         f'key = "mesh.file"\nvalues = ["{tmp_path / "a.npz"}", "{tmp_path / "b.npz"}"]\n'
                         'labels = ["a", "b"]')
    f = _files(tmp_path, body, case)
    rc = main(["study", str(f), "--max-runs", "0"])
    err = capsys.readouterr().err
    assert rc == 3 and "[run b]" in err and "mesh.file" in err and "b.npz" in err, err
    assert not (tmp_path / "runs").exists()
    # the file present: the study plans its two runs
    native.save(generate.box(4, 4, 1, hi=(0.01, 0.01, 0.0025), periodic="z"), tmp_path / "b.npz")
    assert main(["study", str(f), "--max-runs", "0"]) == 10
