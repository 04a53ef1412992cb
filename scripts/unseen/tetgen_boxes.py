#!/usr/bin/python3
# An unseen TetGen mesh: unit cube (label 1) with two interior boxes (2, 3) and an octahedron (4),
# every facet pre-triangulated on a grid (so interfaces carry vertices); constrained Delaunay of
# seeded random interior points, `tetgen -pAi -Q`, no quality refinement.
import numpy as np, subprocess, sys
nodes, index, tris = [], {}, []
def vid(p):
    k = tuple(np.round(p, 9))
    if k not in index: nodes.append(p); index[k] = len(nodes)
    return index[k]
def grid(p0, u, v, n, jitter_rng=None):
    p0, u, v = map(np.asarray, (p0, u, v))
    ids = [[vid(p0 + u * i / n + v * j / n) for j in range(n + 1)] for i in range(n + 1)]
    for i in range(n):
        for j in range(n):
            a, b, c, d = ids[i][j], ids[i + 1][j], ids[i + 1][j + 1], ids[i][j + 1]
            tris.extend([(a, b, c), (a, c, d)] if (i + j) % 2 else [(a, b, d), (b, c, d)])
def box(lo, hi, n):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float); e = hi - lo
    X, Y, Z = np.diag(e)
    for base, u, v in [(lo, X, Y), (lo + Z, X, Y), (lo, X, Z), (lo + Y, X, Z), (lo, Y, Z), (lo + X, Y, Z)]:
        grid(base, u, v, n)
box((0, 0, 0), (1, 1, 1), 10)
box((0.15, 0.2, 0.22), (0.45, 0.52, 0.5), 6)
box((0.58, 0.12, 0.5), (0.9, 0.45, 0.86), 6)
c = np.array((0.68, 0.7, 0.3)); r = 0.17
for sx in (1, -1):
    for sy in (1, -1):
        for sz in (1, -1):
            A, B, C = c + r * np.array((sx, 0, 0)), c + r * np.array((0, sy, 0)), c + r * np.array((0, 0, sz))
            n = 5
            for i in range(n):
                for j in range(n - i):
                    P = lambda a, b: A + (B - A) * a / n + (C - A) * b / n
                    tris.append((vid(P(i, j)), vid(P(i + 1, j)), vid(P(i, j + 1))))
                    if i + j + 1 < n: tris.append((vid(P(i + 1, j)), vid(P(i + 1, j + 1)), vid(P(i, j + 1))))
rng = np.random.default_rng(int(sys.argv[2]))
pts = rng.random((int(sys.argv[1]), 3)) * 0.98 + 0.01
with open("tetgen_unseen.poly", "w") as f:
    f.write(f"{len(nodes)} 3 0 0\n")
    for i, p in enumerate(nodes): f.write(f"{i+1} {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}\n")
    f.write(f"{len(tris)} 0\n")
    for t in tris: f.write(f"1\n3 {t[0]} {t[1]} {t[2]}\n")
    f.write("0\n4\n1 0.05 0.05 0.05 1\n2 0.3 0.35 0.35 2\n3 0.75 0.3 0.7 3\n4 0.68 0.7 0.3 4\n")
with open("tetgen_unseen.a.node", "w") as f:
    f.write(f"{len(pts)} 3 0 0\n")
    for i, p in enumerate(pts): f.write(f"{i+1} {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}\n")
subprocess.run(["tetgen", "-pAi", "-Q", "tetgen_unseen.poly"], check=True)
