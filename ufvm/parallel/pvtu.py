"""Parallel output: one ``.vtu`` piece per rank (its owned cells) and a ``.pvtu`` that
ParaView and pyvista open as one grid; ``PVDWriter`` then lists the ``.pvtu`` as any other
file of a series.  Every piece carries ``global_cell_id`` so the pieces map back onto the mesh.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from ufvm.io.vtk import write_vtu

_VTK_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.float32): "Float32", np.dtype(np.int64): "Int64",
              np.dtype(np.int32): "Int32", np.dtype(np.int8): "Int8", np.dtype(np.uint8): "UInt8"}


def owned_view(mesh, n_owned: int):
    """The first ``n_owned`` cells of a local mesh as the minimal mesh ``write_vtu`` needs
    (their nodes only)."""
    ptr = np.asarray(mesh.cell_node_ptr)[:n_owned + 1]
    idx = np.asarray(mesh.cell_node_idx)[:ptr[-1]]
    nodes, inv = np.unique(idx, return_inverse=True)
    return SimpleNamespace(points=np.asarray(mesh.points)[nodes], cell_type=np.asarray(mesh.cell_type)[:n_owned],
                           cell_node_ptr=ptr.copy(), cell_node_idx=inv.astype(np.int64), n_cells=n_owned)


def write_pvtu(comm, path, view, cell_data: dict, global_ids, time=None) -> Path:
    """Every rank writes ``<stem>_p<rank>.vtu`` beside ``path``; rank 0 writes ``path``
    (.pvtu) naming the pieces.  Returns ``path``."""
    path = Path(path)
    data = {k: np.asarray(v) for k, v in cell_data.items()}
    data["global_cell_id"] = np.asarray(global_ids, np.int64)
    piece = path.with_name(f"{path.stem}_p{comm.rank}.vtu")
    write_vtu(piece, view, data, time=time)
    pieces = comm.gather(piece.name, root=0)
    if comm.rank == 0:
        root = ET.Element("VTKFile", type="PUnstructuredGrid", version="0.1", byte_order="LittleEndian")
        grid = ET.SubElement(root, "PUnstructuredGrid", GhostLevel="0")
        ET.SubElement(grid, "PPointData")
        pc = ET.SubElement(grid, "PCellData")
        for k, v in data.items():
            ncomp = 1 if v.ndim == 1 else int(np.prod(v.shape[1:]))
            ET.SubElement(pc, "PDataArray", type=_VTK_TYPES.get(v.dtype, "Float64"), Name=k, NumberOfComponents=str(ncomp))
        pp = ET.SubElement(grid, "PPoints")
        ET.SubElement(pp, "PDataArray", type="Float64", NumberOfComponents="3")
        for name in pieces:
            ET.SubElement(grid, "Piece", Source=name)
        ET.indent(root)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_bytes(b'<?xml version="1.0"?>\n' + ET.tostring(root) + b"\n")
        tmp.replace(path)
    comm.Barrier()
    return path
