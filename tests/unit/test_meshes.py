"""The shipped gmsh meshes (ufvm/mesh/library/*.py): geometry, patches, periodicity, importer.

Every shipped mesh kind is built at a small resolution into a temporary directory and
checked twice: on the raw meshio data (ufvm/mesh/library/_inspect.py: cell counts, physical groups,
per-cell closedness, positive volumes, exact domain volume and patch areas, every
boundary face in exactly one group, node-for-node periodic pairing) and through
``ufvm.mesh.load`` (the Mesh contract of docs/architecture.md).
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ufvm.mesh.library._inspect as I
from ufvm.mesh import library

ROOT = Path(__file__).resolve().parents[2]
MESHES = ROOT / "meshes"  # the shipped .msh files and the compatibility shims


def script(name):
    return library.get(name)


GB = script("gaussian_box")
RK = script("rankine")
VT = script("vortex_tube")
TG = script("taylor_green_box")
TP = script("tet_pipe")

# exact (box) geometry: volume and patch areas
_gb_v = GB.LX * GB.LY * GB.LZ
_gb_a = {"xmin": GB.LY * GB.LZ, "xmax": GB.LY * GB.LZ, "ymin": GB.LX * GB.LZ,
         "ymax": GB.LX * GB.LZ, "zmin": GB.LX * GB.LY, "zmax": GB.LX * GB.LY}
_vt_a = {"inlet": 0.05 * VT.LZ, "inlet_wall": 0.10 * VT.LZ, "outlet": 0.15 * VT.LZ,
         "bottom": VT.LX * VT.LZ, "symmetry": VT.LX * VT.LZ, "zmin": 0.15, "zmax": 0.15}


def _tg(nz, n):
    lz = nz * TG.L / n
    return TG.L ** 2 * lz, {"xmin": TG.L * lz, "xmax": TG.L * lz, "ymin": TG.L * lz,
                            "ymax": TG.L * lz, "zmin": TG.L ** 2, "zmax": TG.L ** 2}


_unit = {p: 1.0 for p in ("xmin", "xmax", "ymin", "ymax", "zmin", "zmax")}
_mx_a = {"xmin": 0.25, "xmax": 0.25, "ymin": 0.25, "ymax": 0.25, "zmin": 1.0, "zmax": 1.0}

# name, resolution, cell counts {type: exact count | (lo, hi)}, exact volume, exact areas
# (None where the domain is curved: checked separately)
CASES = [
    ("gaussian_box", "16x2", {"hexahedron": 16 * 16 * 2}, _gb_v, _gb_a),
    ("gaussian_box", "8x1", {"hexahedron": 64}, _gb_v, _gb_a),
    ("gaussian_box_prism", "16x2", {"wedge": (2 * 230, 2 * 290)}, _gb_v, _gb_a),
    ("rankine", "tiny", {"wedge": (2 * 59 ** 2 * 0.97, 2 * 59 ** 2 * 1.03)}, None, None),
    ("rankine", "tiny-core", {"wedge": (2 * 59 ** 2 * 0.95, 2 * 59 ** 2 * 1.05)}, None, None),
    ("vortex_tube", "tiny", {"hexahedron": 40 * 7}, VT.LX * 0.15 * VT.LZ, _vt_a),
    ("vortex_tube", "quarter", {"hexahedron": 200 * 31}, VT.LX * 0.15 * VT.LZ, _vt_a),
    ("vortex_tube_refined", "tiny", {"hexahedron": (150, 400)}, VT.LX * 0.15 * VT.LZ, _vt_a),
    ("vortex_tube_refined", "quarter-tri", {"wedge": (6000, 11000)}, VT.LX * 0.15 * VT.LZ,
     _vt_a),
    ("tet_box", "4", {"tetra": (200, 800)}, 1.0, _unit),
    ("taylor_green_box", "8", {"hexahedron": 64}, *_tg(1, 8)),
    ("taylor_green_box", "8-prism", {"wedge": (50, 80)}, *_tg(1, 8)),
    ("taylor_green_box", "8-tet", {"tetra": (200, 1200)}, *_tg(2, 8)),
    ("tet_pipe", "4", {"tetra": (100, 1500)}, None, None),
    ("tet_pipe", "4-prism", {"wedge": (50, 400)}, None, None),
    ("mixed_box", "8x2", {"wedge": 64, "hexahedron": 32, "pyramid": 176, "tetra": 416},
     0.25, _mx_a),
]
IDS = [f"{c[0]}-{c[1]}" for c in CASES]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("meshes")
    cache = {}

    def get(name, res):
        if (name, res) not in cache:
            mod = script(name)
            path = mod.build(res, d / f"{name}-{res}.msh")
            cache[name, res] = (mod, Path(path), I.MeshInfo(path))
        return cache[name, res]

    return get


# ----------------------------------------------------------------------------- raw .msh
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_msh_cells_groups_geometry(built, case):
    name, res, counts, vol, areas = case
    mod, path, mi = built(name, res)
    # cell types and counts
    got = mi.cell_counts()
    assert set(got) == set(counts), got
    for t, c in counts.items():
        if isinstance(c, tuple):
            assert c[0] <= got[t] <= c[1], (t, got[t], c)
        else:
            assert got[t] == c, (t, got[t], c)
    # every patch is a named 2D physical group, the volume is "fluid"
    assert mi.dim_of.get("fluid") == 3
    assert {n for n, d in mi.dim_of.items() if d == 2} == set(mod.PATCHES)
    assert all(a in mod.PATCHES and b in mod.PATCHES for a, b in mod.PERIODIC)
    # closed, positively oriented cells
    v, closure, _ = mi.cell_geometry()
    assert closure.max() < 1e-12
    assert v.min() > 0
    # every exterior face in exactly one group, every group face exterior
    assert mi.boundary_coverage() == (0, 0, 0)
    if vol is not None:
        assert v.sum() == pytest.approx(vol, rel=1e-12)
        for p, a in areas.items():
            assert mi.group_area(p) == pytest.approx(a, rel=1e-12), p


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_msh_periodic_node_for_node(built, case):
    name, res = case[:2]
    mod, path, mi = built(name, res)
    assert mi.periodic, "no $Periodic section: setPeriodic not declared"
    lo, hi = mi.points.min(axis=0), mi.points.max(axis=0)
    for a, b in mod.PERIODIC:
        unmatched, shift = mi.periodic_mismatch(a, b)
        assert unmatched == 0, (a, b)
        # the translation is one domain length along one axis
        ax = int(np.argmax(np.abs(shift)))
        assert shift[ax] == pytest.approx(hi[ax] - lo[ax], rel=1e-12)
        assert np.abs(np.delete(shift, ax)).max() < 1e-12 * (hi - lo).max()


def _circle_deficit(n_seg):
    """Relative area deficit of a regular n-gon inscribed in a circle."""
    t = 2 * math.pi / n_seg
    return 1 - math.sin(t) / t


@pytest.mark.parametrize("res", ["tiny", "tiny-core"])
def test_rankine_polygonal_volume(built, res):
    mod, path, mi = built("rankine", res)
    nz = mod.RESOLUTIONS[res.split("-")[0]][1]
    n_wall = mi.group_face_counts()["wall"] // nz
    exact = math.pi * mod.R ** 2 * mod.LZ
    vol = mi.total_volume()
    deficit = 1 - vol / exact
    assert 0 < deficit < 1.5 * _circle_deficit(n_wall)  # polygon inside the circle
    assert mi.group_area("zmin") == pytest.approx(vol / mod.LZ, rel=1e-12)
    # wall: n_wall chords of the circle
    per = 1 - mi.group_area("wall") / (2 * math.pi * mod.R * mod.LZ)
    assert 0 < per < 1.5 * (math.pi / n_wall) ** 2 / 6
    # every wall node lies on the circle
    wn = np.unique(np.concatenate([c.ravel() for c in mi.group_faces("wall")]))
    r = np.hypot(mi.points[wn, 0], mi.points[wn, 1])
    assert np.abs(r - mod.R).max() < 1e-9 * mod.R
    # z extent
    assert np.ptp(mi.points[:, 2]) == pytest.approx(mod.LZ, rel=1e-12)


@pytest.mark.parametrize("res", ["4", "4-prism"])
def test_tet_pipe_polygonal_volume(built, res):
    mod, path, mi = built("tet_pipe", res)
    exact = math.pi * mod.R ** 2 * mod.L
    deficit = 1 - mi.total_volume() / exact
    inlet = mi.group_area("inlet")
    assert 0 < deficit < 0.05
    assert inlet == pytest.approx(mi.group_area("outlet"), rel=1e-12)
    if res.endswith("prism"):
        assert mi.total_volume() == pytest.approx(inlet * mod.L, rel=1e-12)
    wn = np.unique(np.concatenate([c.ravel() for c in mi.group_faces("wall")]))
    r = np.hypot(mi.points[wn, 1], mi.points[wn, 2])
    assert np.abs(r - mod.R).max() < 1e-9 * mod.R


def test_vortex_tube_jet_edge_node_line(built):
    mod, path, mi = built("vortex_tube", "quarter")
    y = np.unique(np.round(mi.points[:, 1], 9))
    assert np.any(np.abs(y - mod.Y_JET) < 1e-9)
    dy = np.diff(y)
    assert dy[y[1:] > mod.Y_JET + 1e-9] == pytest.approx(np.full(10, 0.005), rel=1e-6)
    # inlet nodes are exactly the X = 0 nodes with -0.05 <= Y <= 0
    nodes = np.unique(np.concatenate([c.ravel() for c in mi.group_faces("inlet")]))
    p = mi.points[nodes]
    assert np.all(p[:, 0] == 0.0)
    assert p[:, 1].min() == pytest.approx(mod.Y_JET, abs=1e-14) and p[:, 1].max() == 0.0
    # uniform Delta = 1.25 mm * 4 in X and in the jet block at the quarter resolution
    dx = np.diff(np.unique(np.round(mi.points[:, 0], 9)))
    assert dx == pytest.approx(np.full(200, 0.005), rel=1e-9)


def test_vortex_tube_resolutions():
    assert VT.parse_res("full") == (800, 121, 4, 40)
    assert VT.parse_res("uniform") == (800, 120, 4, 40)
    assert VT.parse_res("half") == (400, 61, 2, 20)
    assert VT.parse_res("0.5") == (400, 61, 2, 20)
    assert VT.parse_res("0.25") == (200, 31, 1, 10)
    assert GB.parse_res("64x1") == (64, 64, 1)
    assert GB.parse_res(64) == (64, 64, 4)
    assert RK.parse_res("large") == (472, 8, False)
    assert TG.parse_res("32x2-tet") == (32, 2, "tet")
    with pytest.raises(ValueError):
        VT.parse_res("1x2")


def test_rankine_small_matches_table_iii(built):
    """'small' = 118^2 x 3 of Table III: about 118^2 triangles in the disc, 3 layers."""
    mod, path, mi = built("rankine", "small")
    n_tri = mi.group_face_counts()["zmin"]
    assert abs(n_tri / 118 ** 2 - 1) < 0.03
    assert mi.cell_counts()["wedge"] == 3 * n_tri


@pytest.mark.parametrize("how", ["module", "shim"])
def test_cli_writes_file(tmp_path, how):
    """``python -m ufvm.mesh.library.NAME`` and the compatibility shim meshes/NAME.py."""
    out = tmp_path / "gb.msh"
    cmd = ["-m", "ufvm.mesh.library.gaussian_box"] if how == "module" else [str(MESHES / "gaussian_box.py")]
    r = subprocess.run([sys.executable, *cmd, "--res", "8x1", "--out", str(out)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert I.MeshInfo(out).cell_counts() == {"hexahedron": 64}


@pytest.mark.parametrize("msh", sorted(MESHES.glob("*.msh")), ids=lambda p: p.name)
def test_committed_msh_files(msh, tmp_path):
    """Committed .msh files (named <script>-<res>.msh) are valid and what the script builds."""
    name, res = msh.stem.split("-", 1)
    mod = script(name)
    mi = I.MeshInfo(msh)
    assert {n for n, d in mi.dim_of.items() if d == 2} == set(mod.PATCHES)
    v, closure, _ = mi.cell_geometry()
    assert v.min() > 0 and closure.max() < 1e-12
    assert mi.boundary_coverage() == (0, 0, 0)
    for a, b in mod.PERIODIC:
        assert mi.periodic_mismatch(a, b)[0] == 0
    fresh = I.MeshInfo(mod.build(res, tmp_path / msh.name))
    assert fresh.cell_counts() == mi.cell_counts()
    assert fresh.group_face_counts() == mi.group_face_counts()
    assert np.allclose(fresh.points, mi.points, rtol=0, atol=1e-12 * np.ptp(mi.points))


# ----------------------------------------------------------------------------- importer
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_importer(built, case):
    mesh_pkg = pytest.importorskip("ufvm.mesh")
    name, res, counts, vol, areas = case
    mod, path, mi = built(name, res)
    m = mesh_pkg.load(path, periodic=mod.PERIODIC, cache=False)
    n = len(m.cell_volume)
    assert n == mi.n_cells()
    assert m.cell_volume.min() > 0
    # closedness: sum of outward area vectors per cell vanishes at round-off
    s = m.cell_face_sign[:, None] * m.face_area_vec[m.cell_face_idx]
    cell = np.repeat(np.arange(n), np.diff(m.cell_face_ptr))
    tot = np.zeros((n, 3))
    np.add.at(tot, cell, s)
    scale = np.zeros(n)
    np.add.at(scale, cell, m.face_area[m.cell_face_idx])
    assert (np.linalg.norm(tot, axis=1) / scale).max() < 1e-12
    # patches: the non-periodic ones remain, each with its exact area
    paired = {p for pair in mod.PERIODIC for p in pair}
    assert set(m.patch_names) == set(mod.PATCHES) - paired
    for p in m.patch_names:
        a, b = m.patch_slices[p]
        assert np.all(m.face_neighbour[a:b] == -1)
        assert m.face_area[a:b].sum() == pytest.approx(mi.group_area(p), rel=1e-12)
        if areas is not None:
            assert m.face_area[a:b].sum() == pytest.approx(areas[p], rel=1e-12)
    if vol is not None:
        assert m.cell_volume.sum() == pytest.approx(vol, rel=1e-12)
    else:
        assert m.cell_volume.sum() == pytest.approx(mi.total_volume(), rel=1e-12)
    # periodic: every face of the first group became an internal face with the shift
    assert len(m.periodic) == len(mod.PERIODIC)
    for a, b in mod.PERIODIC:
        info = m.periodic[f"{a}:{b}"]
        assert len(info["faces"]) == mi.group_face_counts()[a]
        assert np.all(m.face_neighbour[info["faces"]] >= 0)
        sh = m.face_shift[info["faces"]]
        assert np.allclose(np.abs(sh).sum(axis=1), np.abs(np.asarray(info["translation"])).sum())
