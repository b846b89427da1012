"""VTK output for ParaView: cell fields on the mesh as VTU, bubbles as VTP (points with
point data), and PVD collections that make a time series of either.

    series = VTKSeries(out_dir, mesh)               # out_dir/fields.pvd, bubbles.pvd, vtk/
    series.write(step, t, {"velocity": u, "pressure": p},
                 bubbles={"x": xb, "velocity": ub, "diameter": db})

Cell arrays are (n_cells,) scalars, (n_cells, 3) vectors ((n_cells, 2) are padded with a
zero z), or (n_cells, 3, 3) tensors (written as 9 components).  Every file is written under
a temporary name and renamed, so a viewer never opens a half-written file.
"""

from __future__ import annotations

import os
import weakref
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Mapping

import numpy as np

_GRID_CACHE: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()


def _pv():
    import pyvista

    return pyvista


def _as_vtk_array(name: str, a: Any, n: int, what: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim == 0 or arr.shape[0] != n:
        raise ValueError(f"{what} {name!r}: first dimension {arr.shape[:1]} != {n}")
    if arr.dtype == bool:
        arr = arr.astype(np.uint8)
    if arr.ndim == 2 and arr.shape[1] == 2:
        arr = np.column_stack([arr, np.zeros(n, arr.dtype)])
    elif arr.ndim == 3:
        arr = arr.reshape(n, -1)
    elif arr.ndim > 3:
        raise ValueError(f"{what} {name!r}: shape {arr.shape} not writable")
    return np.ascontiguousarray(arr)


def _vtk_oriented(idx: np.ndarray, ptr: np.ndarray, ctype: np.ndarray,
                  pts: np.ndarray) -> np.ndarray:
    """Node lists in VTK's orientation: a wedge's first triangle (0, 1, 2) turns counter-
    clockwise seen from its opposite triangle (VTK's parametric wedge), a tetrahedron has
    (p1-p0)x(p2-p0).(p3-p0) > 0.  Inverted cells are mirrored so that ParaView sees
    positive volumes whatever orientation the mesh builder used."""
    for vtk_type, n, swap in ((13, 6, ([1, 2, 4, 5], [2, 1, 5, 4])), (10, 4, ([1, 2], [2, 1]))):
        cells = np.flatnonzero(ctype == vtk_type)
        if cells.size == 0:
            continue
        nodes = idx[ptr[cells][:, None] + np.arange(n)]
        x = pts[nodes]
        apex = x[:, 3] if vtk_type == 10 else x[:, 3:].mean(axis=1)
        orient = np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]),
                           apex - x[:, 0])
        bad = orient < 0
        if bad.any():
            fixed = nodes[bad]
            fixed[:, swap[0]] = nodes[bad][:, swap[1]]
            idx[ptr[cells[bad]][:, None] + np.arange(n)] = fixed
    return idx


def mesh_grid(mesh) -> Any:
    """A ``pyvista.UnstructuredGrid`` of the mesh's cells (cached per mesh object)."""
    try:
        cached = _GRID_CACHE.get(mesh)
    except TypeError:
        cached = None
    if cached is not None:
        return cached.copy(deep=False)
    pv = _pv()
    ptr = np.asarray(mesh.cell_node_ptr, dtype=np.int64)
    idx = np.asarray(mesh.cell_node_idx, dtype=np.int64)
    counts = np.diff(ptr)
    n = counts.size
    cells = np.empty(n + idx.size, dtype=np.int64)
    starts = ptr[:-1] + np.arange(n)  # position of each cell's count in the flat array
    cells[starts] = counts
    mask = np.ones(cells.size, bool)
    mask[starts] = False
    cells[mask] = _vtk_oriented(idx.copy(), ptr, np.asarray(mesh.cell_type),
                                np.asarray(mesh.points, dtype=np.float64))
    grid = pv.UnstructuredGrid(cells, np.asarray(mesh.cell_type, dtype=np.uint8),
                               np.asarray(mesh.points, dtype=np.float64))
    try:
        _GRID_CACHE[mesh] = grid
    except TypeError:
        pass
    return grid.copy(deep=False)


def _save_atomic(obj: Any, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        obj.save(str(tmp), binary=True)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


#: the cell fields ``output.fields`` may name, with their units (written as the VTU field data
#: ``units``, e.g. "velocity [m/s]")
CELL_FIELDS = {"velocity": "m/s", "pressure": "Pa (dynamic, hydrostatic part removed)", "vorticity": "1/s",
               "omega_z": "1/s", "theta_l": "1 (liquid volume fraction)",
               "void_fraction": "1 (gas volume fraction, 1 - theta_l)", "grad_p": "Pa/m"}
BUBBLE_FIELDS = {"velocity": "m/s", "diameter": "m", "id": "1", "cell": "1",
                 "status": "0 active, 1 left through an outlet, 2 stuck to a wall, 3 lost (outside the mesh)"}


def _units(obj, data: Mapping[str, Any] | None, kind: str) -> None:
    """The units of the arrays as the field data ``units`` ("name [unit]", one per array)."""
    table = CELL_FIELDS if kind == "cell" else BUBBLE_FIELDS
    names = [f"{k} [{table[k]}]" for k in (data or {}) if k in table]
    if names:
        obj.field_data["units"] = np.array(names)


def write_vtu(path: str | Path, mesh, cell_data: Mapping[str, Any],
              point_data: Mapping[str, Any] | None = None, time: float | None = None) -> Path:
    """Write cell (and optional node) fields on ``mesh`` to a .vtu file (``time``, if given,
    as the field data ``TimeValue``: a series can be rebuilt from its files)."""
    grid = mesh_grid(mesh)
    if time is not None:
        grid.field_data["TimeValue"] = np.array([series_time(time)])
    _units(grid, cell_data, "cell")
    n = int(np.asarray(mesh.cell_type).shape[0])
    for name, a in cell_data.items():
        grid.cell_data[name] = _as_vtk_array(name, a, n, "cell field")
    for name, a in (point_data or {}).items():
        grid.point_data[name] = _as_vtk_array(name, a, grid.n_points, "point field")
    return _save_atomic(grid, Path(path))


def write_vtp(path: str | Path, points: Any, point_data: Mapping[str, Any] | None = None,
              time: float | None = None) -> Path:
    """Write points (e.g. bubble centres, (n, 3)) with point data to a .vtp file.
    Zero points are fine (an empty file that ParaView still opens)."""
    pv = _pv()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    poly = pv.PolyData(pts)
    if time is not None:
        poly.field_data["TimeValue"] = np.array([series_time(time)])
    _units(poly, point_data, "bubble")
    for name, a in (point_data or {}).items():
        poly.point_data[name] = _as_vtk_array(name, a, pts.shape[0], "bubble field")
    return _save_atomic(poly, Path(path))


def series_time(t: float) -> float:
    """The time written into a PVD: rounded to 12 significant digits, so that the same
    step carries the same label in every run and restart (not its round-off)."""
    return float(f"{float(t):.12g}")


class PVDWriter:
    """A ParaView collection (.pvd): one ``DataSet`` per (time, file); rewritten after every
    :meth:`add` so that a partial run is viewable.  An existing file is read back
    (restarts append to it; :meth:`truncate_after` drops entries past the restart time).

    The collection is a set of files, each listed once (adding a file again replaces its
    entry), ordered by time, and only files that exist are listed: reading back a series
    a killed run left behind rebuilds it from what is on disk."""

    def __init__(self, path: str | Path, resume: bool = True):
        self.path = Path(path)
        self.entries: list[tuple[float, int, str]] = []
        if resume and self.path.is_file():
            try:
                root = ET.parse(self.path).getroot()
                for ds in root.iter("DataSet"):
                    self.entries.append((series_time(float(ds.get("timestep", 0.0))),
                                         int(ds.get("part", 0)), ds.get("file", "")))
            except (ET.ParseError, ValueError, OSError):
                self.entries = []
            self._tidy()

    def _recover(self, pattern: str) -> None:
        """Entries for files matching ``pattern`` (relative to the collection's folder) that
        carry their time (``TimeValue``): what a lost or damaged collection listed."""
        for f in sorted(self.path.parent.glob(pattern)):
            try:
                t = _pv().read(str(f)).field_data["TimeValue"][0]
            except Exception:  # a file without its time (older ufvm) or unreadable
                continue
            self.entries.append((series_time(float(t)), 0, f.relative_to(self.path.parent)
                                 .as_posix()))

    def _tidy(self) -> None:
        """One entry per existing file (the newest wins), sorted by time."""
        seen: dict[str, tuple[float, int, str]] = {}
        for e in self.entries:
            f = e[2]
            if not f or Path(f).is_absolute() or ".." in Path(f).parts:
                continue
            if not (self.path.parent / f).is_file():
                continue
            seen[f] = e
        self.entries = sorted(seen.values(), key=lambda e: (e[0], e[1], e[2]))

    def add(self, time: float, file: str | Path, part: int = 0) -> None:
        f = Path(file)
        try:
            rel = os.path.relpath(f.resolve(), self.path.parent.resolve())
        except ValueError:  # pragma: no cover - other drive on windows
            rel = str(f)
        rel = Path(rel).as_posix()
        self.entries = [e for e in self.entries if e[2] != rel]
        self.entries.append((series_time(time), int(part), rel))
        self.entries.sort(key=lambda e: (e[0], e[1], e[2]))
        self.write()

    def truncate_after(self, time: float) -> None:
        t = series_time(time)
        self.entries = [e for e in self.entries if e[0] <= t]
        self._tidy()
        self.write()

    def write(self) -> Path:
        root = ET.Element("VTKFile", type="Collection", version="0.1",
                          byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        for t, part, f in self.entries:
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part=str(part), file=f)
        ET.indent(root)
        data = b'<?xml version="1.0"?>\n' + ET.tostring(root) + b"\n"
        from ufvm.io.checkpoint import atomic_write_bytes

        return atomic_write_bytes(self.path, data)


class VTKSeries:
    """Fields and bubbles of a run: ``out_dir/vtk/fields_<step>.vtu``,
    ``out_dir/vtk/bubbles_<step>.vtp`` collected in ``out_dir/fields.pvd`` and
    ``out_dir/bubbles.pvd``."""

    def __init__(self, out_dir: str | Path, mesh=None, resume: bool = True):
        self.out_dir = Path(out_dir)
        self.mesh = mesh
        self.fields = PVDWriter(self.out_dir / "fields.pvd", resume=resume)
        self.bubbles = PVDWriter(self.out_dir / "bubbles.pvd", resume=resume)
        if resume:  # files on disk that the collections do not list (lost or damaged .pvd)
            for pvd, pat in ((self.fields, "vtk/fields_*.vtu"), (self.bubbles, "vtk/bubbles_*.vtp")):
                listed = {e[2] for e in pvd.entries}
                missing = [f for f in sorted(self.out_dir.glob(pat))
                           if f.relative_to(self.out_dir).as_posix() not in listed]
                if missing:
                    extra = PVDWriter(pvd.path, resume=False)
                    for f in missing:
                        extra._recover(f.relative_to(self.out_dir).as_posix())
                    pvd.entries += extra.entries
                    pvd._tidy()
                    pvd.write()

    def write(self, step: int, time: float, cell_data: Mapping[str, Any] | None = None,
              bubbles: Mapping[str, Any] | None = None) -> list[Path]:
        """Write this output step.  ``bubbles`` holds ``"x"`` (n_b, 3) and per-bubble
        arrays.  Returns the files written."""
        written = []
        if cell_data is not None and self.mesh is not None:
            p = write_vtu(self.out_dir / "vtk" / f"fields_{step:08d}.vtu", self.mesh, cell_data,
                          time=time)
            self.fields.add(time, p)
            written.append(p)
        if bubbles is not None:
            data = dict(bubbles)
            x = data.pop("x")
            p = write_vtp(self.out_dir / "vtk" / f"bubbles_{step:08d}.vtp", x, data, time=time)
            self.bubbles.add(time, p)
            written.append(p)
        return written

    def drop_step(self, step: int) -> None:
        """Forget (and delete) the output of ``step``: a restart continuing from a step whose
        frame was written only because that run ended there."""
        for pvd, name in ((self.fields, f"fields_{step:08d}.vtu"),
                          (self.bubbles, f"bubbles_{step:08d}.vtp")):
            rel = f"vtk/{name}"
            if any(e[2] == rel for e in pvd.entries):
                pvd.entries = [e for e in pvd.entries if e[2] != rel]
                pvd.write()
            f = self.out_dir / "vtk" / name
            if f.is_file():
                f.unlink()

    def truncate_after(self, time: float) -> None:
        """On restart: forget outputs later than the restart time."""
        self.fields.truncate_after(time)
        self.bubbles.truncate_after(time)
