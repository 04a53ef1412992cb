"""Meshes on the client side: what users hand to ``submit`` and get back from ``result``.

A mesh is given as a file path, a ``meshio.Mesh`` (the label comes from cell data) or numpy
arrays ``(points (N,3) float, tets (M,4) int, labels (M,) int)``. Conversion is plain data
reshaping; the server validates and reads the file formats.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
import tempfile
from typing import Any

import numpy as np

# Cell-data names that carry the material label, in order of preference (as meshq.py).
LABEL_KEYS = ("label", "labels", "material", "component", "gmsh:physical", "medit:ref", "ref",
              "region", "CellEntityIds", "gmsh:geometrical")


@dataclasses.dataclass
class MeshArrays:
    """A segmented tet mesh as numpy arrays (0-based tets, one label per tet)."""
    points: np.ndarray   # (N, 3) float64
    tets: np.ndarray     # (M, 4) int32
    labels: np.ndarray   # (M,) int32

    def __iter__(self):  # points, tets, labels = mesh_arrays
        return iter((self.points, self.tets, self.labels))

    def to_meshio(self):
        import meshio
        return meshio.Mesh(self.points, [("tetra", self.tets)],
                           cell_data={"medit:ref": [self.labels]})


def as_arrays(points, tets, labels) -> MeshArrays:
    p = np.ascontiguousarray(points, dtype=np.float64)
    t = np.ascontiguousarray(tets, dtype=np.int64)
    lab = np.ascontiguousarray(labels, dtype=np.int64).reshape(-1)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError("points must have shape (N, 3), got %s" % (p.shape,))
    if t.ndim != 2 or t.shape[1] != 4:
        raise ValueError("tets must have shape (M, 4), got %s" % (t.shape,))
    if lab.shape[0] != t.shape[0]:
        raise ValueError("need one label per tet: %d labels for %d tets" % (lab.shape[0], t.shape[0]))
    return MeshArrays(p, t.astype(np.int32), lab.astype(np.int32))


def from_meshio(mesh) -> MeshArrays:
    """Tets and labels of a ``meshio.Mesh`` (all 'tetra' blocks, label from cell data)."""
    blocks = [i for i, c in enumerate(mesh.cells) if c.type == "tetra"]
    if not blocks:
        raise ValueError("the meshio.Mesh has no 'tetra' cells")
    key = next((k for k in LABEL_KEYS if k in mesh.cell_data), None)
    if key is None:
        for k, v in mesh.cell_data.items():  # any integer cell array
            if all(np.issubdtype(np.asarray(v[i]).dtype, np.integer) for i in blocks):
                key = k
                break
    tets = np.concatenate([mesh.cells[i].data for i in blocks])
    if key is None:
        raise ValueError("the meshio.Mesh has no label cell data (looked for %s)"
                         % ", ".join(LABEL_KEYS))
    labels = np.concatenate([np.asarray(mesh.cell_data[key][i]).reshape(-1) for i in blocks])
    return as_arrays(mesh.points, tets, labels)


def read(path) -> MeshArrays:
    import meshio
    return from_meshio(meshio.read(str(path)))


def coerce(mesh: Any):
    """Returns ("path", str) for a file path, ("arrays", MeshArrays) otherwise."""
    if isinstance(mesh, (str, os.PathLike)):
        p = pathlib.Path(mesh)
        if not p.exists():
            raise FileNotFoundError("%s: no such file" % p)
        return "path", str(p)
    if isinstance(mesh, MeshArrays):
        return "arrays", mesh
    if hasattr(mesh, "cells") and hasattr(mesh, "points"):
        return "arrays", from_meshio(mesh)
    if isinstance(mesh, (tuple, list)) and len(mesh) == 3:
        return "arrays", as_arrays(*mesh)
    if isinstance(mesh, dict) and {"points", "tets", "labels"} <= set(mesh):
        return "arrays", as_arrays(mesh["points"], mesh["tets"], mesh["labels"])
    raise TypeError("mesh must be a path, a meshio.Mesh, (points, tets, labels) or MeshArrays; "
                    "got %s" % type(mesh).__name__)


def to_medit_bytes(m: MeshArrays) -> bytes:
    """Medit ASCII (1-based, Tetrahedra ref = label): the lossless text form the server reads."""
    import io
    out = io.StringIO()
    out.write("MeshVersionFormatted 2\nDimension 3\nVertices\n%d\n" % len(m.points))
    np.savetxt(out, np.column_stack([m.points, np.zeros(len(m.points))]),
               fmt=["%.17g", "%.17g", "%.17g", "%d"])
    out.write("Tetrahedra\n%d\n" % len(m.tets))
    np.savetxt(out, np.column_stack([m.tets.astype(np.int64) + 1, m.labels]), fmt="%d")
    out.write("End\n")
    return out.getvalue().encode()


def read_bytes(data: bytes, fmt: str) -> MeshArrays:
    """Parses mesh file bytes (as fetched from the server) with meshio."""
    suffix = {"mesh": ".mesh", "medit": ".mesh", "msh": ".msh", "msh2": ".msh", "msh4": ".msh",
              "msh22": ".msh", "msh41": ".msh", "vtu": ".vtu", "vtk": ".vtk"}.get(fmt.lower(),
                                                                                "." + fmt.lower())
    with tempfile.TemporaryDirectory() as tmp:
        p = pathlib.Path(tmp) / ("result" + suffix)
        p.write_bytes(data)
        return read(p)


TETGEN_EXTS = (".node", ".ele")


def is_tetgen_path(path) -> bool:
    return str(path).lower().endswith(TETGEN_EXTS)


def write_tetgen(arrays: MeshArrays, path) -> str:
    """Writes ``STEM.node`` and ``STEM.ele`` (1-based, the region label as the .ele attribute,
    as ``tetflow convert`` writes them) for a path ending in .node or .ele; returns the .node
    path. Each file is written to a temporary and renamed, so no half-written file is left."""
    path = str(path)
    if not is_tetgen_path(path):
        raise ValueError("%s: a TetGen path ends in .node or .ele" % path)
    stem = path[: path.rfind(".")]
    pts, tets, labels = arrays.points, arrays.tets, arrays.labels
    node = ["%d 3 0 0\n" % len(pts)]
    node += ["%d %r %r %r\n" % (i + 1, float(p[0]), float(p[1]), float(p[2])) for i, p in enumerate(pts)]
    ele = ["%d 4 1\n" % len(tets)]
    ele += ["%d %d %d %d %d %d\n" % (i + 1, t[0] + 1, t[1] + 1, t[2] + 1, t[3] + 1, lab)
            for i, (t, lab) in enumerate(zip(tets.tolist(), labels.tolist()))]
    for ext, lines in ((".node", node), (".ele", ele)):
        tmp = stem + ext + ".part"
        with open(tmp, "w") as f:
            f.writelines(lines)
        os.replace(tmp, stem + ext)
    return stem + ".node"
