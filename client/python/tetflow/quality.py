"""Per-tet measurements for the report plots when the input is two mesh files.

These are the published definitions (Liu-Joe Q = 8*3^(5/2) V / (sum e^2)^(3/2); the six dihedral
angles), vectorised with numpy, used only to draw histograms finer than the server's statistics
record. The engine never uses them.
"""
from __future__ import annotations

import numpy as np

_EDGES = np.array([[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])
# Faces opposite vertex k; edge (i, j) is shared by the faces opposite the two other vertices.
_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
_OTHER = np.array([[2, 3], [1, 3], [1, 2], [0, 3], [0, 2], [0, 1]])


def signed_volumes(points, tets):
    p = points[tets]
    return np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]),
                     p[:, 3] - p[:, 0]) / 6.0


def orientation_sign(vol) -> float:
    """+1 when most tets are positive in file order, -1 otherwise."""
    return 1.0 if np.count_nonzero(vol > 0) >= np.count_nonzero(vol < 0) else -1.0


def liu_joe_q(points, tets):
    vol = signed_volumes(points, tets)
    vol = vol * orientation_sign(vol)
    p = points[tets]
    e2 = sum(np.sum((p[:, j] - p[:, i]) ** 2, axis=1) for i, j in _EDGES)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = 8.0 * 3.0 ** 2.5 * vol / np.power(e2, 1.5)
    return np.nan_to_num(q)


def dihedral_angles(points, tets):
    """(M, 6) dihedral angles in degrees, one per edge in the order of _EDGES."""
    p = points[tets]
    normals = []
    for f in _FACES:
        n = np.cross(p[:, f[1]] - p[:, f[0]], p[:, f[2]] - p[:, f[0]])
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        normals.append(n / np.where(norm > 0, norm, 1.0))
    out = np.empty((len(tets), 6))
    for e, (k, l) in enumerate(_OTHER):
        c = np.clip(np.einsum("ij,ij->i", normals[k], normals[l]), -1.0, 1.0)
        out[:, e] = 180.0 - np.degrees(np.arccos(c))
    return out


def label_volumes(points, tets, labels):
    vol = signed_volumes(points, tets)
    vol = vol * orientation_sign(vol)
    uniq, inv = np.unique(labels, return_inverse=True)
    return {int(u): float(v) for u, v in zip(uniq, np.bincount(inv, weights=vol))}
