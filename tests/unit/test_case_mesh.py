"""The case's mesh: shipped scripts built once into a cache, generators, patch checks."""

import textwrap

import pytest

from ufvm.case import loader
from ufvm.case.loader import check_case_mesh, load_case_mesh, load_case_text
from ufvm.errors import CaseError, MeshError

SCRIPT = textwrap.dedent(
    '''
    """A fake mesh script for the tests."""
    import pathlib
    COUNT = pathlib.Path(__file__).with_name("count.txt")

    def build(resolution="2", path="fake.msh"):
        n = int(COUNT.read_text()) if COUNT.exists() else 0
        COUNT.write_text(str(n + 1))
        pathlib.Path(path).write_text(f"mesh {resolution} v1")
        return pathlib.Path(path)
    '''
)


@pytest.fixture
def fake_meshes(tmp_path, monkeypatch):
    d = tmp_path / "meshes"
    d.mkdir()
    (d / "fake.py").write_text(SCRIPT)
    (d / "_helper.py").write_text("X = 1\n")
    import importlib.util

    from ufvm.mesh import library

    def get(name):
        spec = importlib.util.spec_from_file_location(f"fake_meshes_{name}", d / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    monkeypatch.setattr(library, "HERE", d)  # the shipped meshes' package folder
    monkeypatch.setattr(library, "get", get)
    monkeypatch.setenv("UFVM_MESH_CACHE", str(d / "cache"))
    return d


def test_shipped_mesh_cached(fake_meshes):
    assert loader.shipped_meshes() == ["fake"]
    a = loader.cached_shipped_mesh("fake", "4")
    b = loader.cached_shipped_mesh("fake", "4")
    assert a == b and a.parent == fake_meshes / "cache"
    assert a.read_text() == "mesh 4 v1" and (fake_meshes / "count.txt").read_text() == "1"
    loader.cached_shipped_mesh("fake", "8")  # another resolution: another build
    assert (fake_meshes / "count.txt").read_text() == "2"
    (fake_meshes / "_helper.py").write_text("X = 2\n")  # a helper changed: rebuild
    c = loader.cached_shipped_mesh("fake", "4")
    assert c != a and (fake_meshes / "count.txt").read_text() == "3"
    assert not [p for p in (fake_meshes / "cache").iterdir() if p.name.startswith(".")]


def test_unknown_shipped_mesh(fake_meshes):
    with pytest.raises(MeshError, match="did you mean 'fake'"):
        loader.cached_shipped_mesh("fak", None)


def test_generator_and_patch_checks():
    pytest.importorskip("ufvm.mesh.generate")
    text = textwrap.dedent(
        """
        [mesh]
        generator = "box"
        params = {nx = 2, ny = 2, nz = 1, periodic = "z"}
        [time]
        dt = 1e-3
        end = 1.0
        [boundary.xmin]
        type = "wall"
        [boundary.xmax]
        type = "wall"
        [boundary.ymin]
        type = "wall"
        [boundary.ymax]
        type = "slip"
        """
    )
    case = load_case_text(text, file="c.toml")
    mesh = load_case_mesh(case)
    assert mesh.n_cells == 4
    check_case_mesh(case, mesh)
    bad = load_case_text(text.replace("[boundary.ymax]", "[boundary.top]"), file="c.toml")
    with pytest.raises(MeshError, match="no boundary group 'top'"):
        check_case_mesh(bad, mesh)
    with pytest.raises(CaseError, match="mesh.params"):
        load_case_mesh(load_case_text(text.replace("nx = 2", "nxx = 2"), file="c.toml"))
    assert load_case_mesh(load_case_text(
        '[time]\ndt = 1\nend = 1\n[flow]\nmode = "analytic"\n[flow.analytic]\n'
        'name = "gaussian"\n', file="a.toml")) is None
