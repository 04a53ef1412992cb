"""Small segmented meshes made in code for the tests."""
import numpy as np

# Kuhn subdivision of the unit cube into 6 tets (all sharing the diagonal 0-7).
_CUBE = np.array([[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]])


def cube_grid(n=3, jitter=0.12, seed=1, two_labels=True):
    """An n^3 grid of cubes over [0,n]^3, 6 tets each, label 1 for x < n/2 else 2, interior
    vertices jittered (deterministically) so the engine has something to improve."""
    g = np.arange(n + 1, dtype=float)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = lambda i, j, k: (i * (n + 1) + j) * (n + 1) + k
    tets, labels = [], []
    for i in range(n):
        for j in range(n):
            for k in range(n):
                corner = [idx(i + (c >> 2 & 1), j + (c >> 1 & 1), k + (c & 1)) for c in range(8)]
                for t in _CUBE:
                    tets.append([corner[v] for v in t])
                    labels.append(1 if (not two_labels or i < n / 2) else 2)
    tets = np.array(tets, dtype=np.int32)
    interior = np.all((pts > 0) & (pts < n), axis=1)
    rng = np.random.default_rng(seed)
    pts[interior] += rng.uniform(-jitter, jitter, size=(interior.sum(), 3))
    p = pts[tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    neg = vol < 0
    tets[neg] = tets[neg][:, [0, 1, 3, 2]]
    return pts, tets, np.array(labels, dtype=np.int32)


def write_medit(path, pts, tets, labels):
    from tetflow import meshdata
    with open(path, "wb") as f:
        f.write(meshdata.to_medit_bytes(meshdata.as_arrays(pts, tets, labels)))
    return str(path)
