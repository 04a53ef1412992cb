#!/usr/bin/python3
"""Cross-tool format test: every format that both meshio and tetflow read and write, both ways.

  meshio -> tetflow: meshio writes a mesh made here (jittered labelled Kuhn grid, labels up to
                     123456) in format F; `tetflow convert F out.mesh`; out.mesh is parsed by the
                     small Medit reader below (neither tool's code) and compared exactly.
  tetflow -> meshio: the same mesh written by the Medit writer below; `tetflow convert in.mesh
                     out.F [--binary] [--compress]`; meshio reads out.F; compared exactly.

Coordinates must match bit for bit (every writer involved prints round-trip precision or raw
doubles), tets as written or, for a tet the reader re-oriented, as an even permutation of the
original with two vertices swapped, labels exactly. .gz: tetflow reads F.gz that Python's gzip
made of meshio's file, and writes F.gz that gzip unpacks for meshio.

Usage: meshio_cross_test.py PATH/TO/tetflow   (run by ctest, label formats). Exit 77 when meshio
is missing (a skip, refused by TETFLOW_ALLOWED_SKIPS=none|corpus: install-deps installs it).
"""
import gzip
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

try:
    import meshio
except ImportError as e:  # pragma: no cover - depends on the machine
    policy = os.environ.get("TETFLOW_ALLOWED_SKIPS", "all") or "all"
    print(f"meshio is not installed ({e}): skipped", file=sys.stderr)
    sys.exit(77 if policy == "all" else 1)

TETFLOW = sys.argv[1] if len(sys.argv) > 1 else "tetflow"


def make_mesh(n=3, seed=7):
    """A jittered n^3 grid of cubes, 6 Kuhn tets each, positively oriented, three labels."""
    rng = np.random.default_rng(seed)
    idx = lambda i, j, k: (i * (n + 1) + j) * (n + 1) + k
    pts = np.array([[i, j, k] for i in range(n + 1) for j in range(n + 1) for k in range(n + 1)], float)
    inner = np.all((pts > 0) & (pts < n), axis=1)
    pts[inner] += rng.uniform(-0.2, 0.2, (inner.sum(), 3))
    pts = pts * 0.1 + np.array([0.123456789012345, -2.5, 1e-3])  # digits that need 17 to round-trip
    tets, labels = [], []
    perms = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]
    for i in range(n):
        for j in range(n):
            for k in range(n):
                for p in perms:
                    c = [0, 0, 0]
                    path = [tuple(c)]
                    for axis in p:
                        c[axis] += 1
                        path.append(tuple(c))
                    t = [idx(i + a, j + b, k + d) for a, b, d in path]
                    a, b, cc, d = (pts[v] for v in t)
                    if np.dot(b - a, np.cross(cc - a, d - a)) < 0:
                        t[2], t[3] = t[3], t[2]
                    tets.append(t)
                    labels.append(1 if i == 0 else (7 if j < 2 else 123456))
    return pts, np.array(tets, dtype=np.int64), np.array(labels, dtype=np.int64)


def write_medit(path, pts, tets, labels):
    with open(path, "w") as f:
        f.write("MeshVersionFormatted 2\nDimension 3\nVertices\n%d\n" % len(pts))
        for p in pts:
            f.write("%s %s %s 0\n" % (repr(float(p[0])), repr(float(p[1])), repr(float(p[2]))))
        f.write("Tetrahedra\n%d\n" % len(tets))
        for t, l in zip(tets, labels):
            f.write("%d %d %d %d %d\n" % (t[0] + 1, t[1] + 1, t[2] + 1, t[3] + 1, l))
        f.write("End\n")


def read_medit(path):
    """Vertices and Tetrahedra of an ASCII Medit file (the sections tetflow writes)."""
    tok = open(path).read().split()
    pts = tets = labels = None
    i = 0
    while i < len(tok):
        w = tok[i]
        if w == "Vertices":
            n = int(tok[i + 1])
            a = np.array(tok[i + 2:i + 2 + 4 * n], dtype=object).reshape(n, 4)
            pts = np.array([[float(x) for x in r[:3]] for r in a])
            i += 2 + 4 * n
        elif w == "Tetrahedra":
            n = int(tok[i + 1])
            a = np.array(tok[i + 2:i + 2 + 5 * n], dtype=np.int64).reshape(n, 5)
            tets, labels = a[:, :4] - 1, a[:, 4]
            i += 2 + 5 * n
        elif w in ("Triangles", "Edges", "Corners", "Ridges", "RequiredVertices"):
            n = int(tok[i + 1])
            width = {"Triangles": 4, "Edges": 3}.get(w, 1)
            i += 2 + width * n
        else:
            i += 1
    return pts, tets, labels


def same_tet(a, b):
    """b is a (as written) or a with the reader's re-orientation (two vertices swapped)."""
    return sorted(a) == sorted(b)


def renumber_by_coordinates(ref, got):
    """got with its vertices renumbered to ref's by exact coordinates (None where one is missing)."""
    where = {tuple(p): i for i, p in enumerate(ref[0].tolist())}
    gp, gt, gl = got
    if gp is None or gt is None:
        return got
    idx = [where.get(tuple(p)) for p in gp.tolist()]
    if any(i is None for i in idx):
        return got  # compare() then names the point that differs
    idx = np.array(idx)
    pts = np.empty_like(gp)
    pts[idx] = gp
    return pts, idx[gt], gl


def compare(what, ref, got, rtol=0.0, renumbered=False):
    pts, tets, labels = ref
    if renumbered:
        got = renumber_by_coordinates(ref, got)
    gp, gt, gl = got
    errors = []
    if gp is None or gp.shape != pts.shape:
        return [f"{what}: points shape {None if gp is None else gp.shape} != {pts.shape}"]
    if not (np.array_equal(gp, pts) if rtol == 0 else np.allclose(gp, pts, rtol=rtol, atol=0)):
        k = int(np.argmax(np.any(gp != pts, axis=1)))
        errors.append(f"{what}: point {k} is {gp[k].tolist()}, want {pts[k].tolist()} (bit-exact)")
    if gt is None or gt.shape != tets.shape:
        return errors + [f"{what}: tets shape {None if gt is None else gt.shape} != {tets.shape}"]
    bad = [k for k in range(len(tets)) if not same_tet(tets[k], gt[k])]
    if bad:
        errors.append(f"{what}: tet {bad[0]} is {gt[bad[0]].tolist()}, want {tets[bad[0]].tolist()} ({len(bad)} differ)")
    if gl is None or len(gl) != len(labels):
        errors.append(f"{what}: {None if gl is None else len(gl)} labels, want {len(labels)}")
    elif not np.array_equal(np.asarray(gl, dtype=np.int64), labels):
        k = int(np.argmax(np.asarray(gl, dtype=np.int64) != labels))
        errors.append(f"{what}: tet {k}'s label is {int(gl[k])}, want {int(labels[k])}")
    return errors


def meshio_arrays(m, keys):
    """Points, tets (all tetra blocks in order: gmsh files hold one block per entity) and labels."""
    blocks = [i for i, b in enumerate(m.cells) if b.type == "tetra"]
    tets = np.concatenate([np.asarray(m.cells[i].data, dtype=np.int64) for i in blocks]) if blocks else None
    labels = None
    for k in keys:
        if k in m.cell_data:
            labels = np.concatenate([np.asarray(m.cell_data[k][i]).astype(np.int64).ravel() for i in blocks])
            break
    return np.asarray(m.points, dtype=float), tets, labels


def tetflow(*args):
    r = subprocess.run([TETFLOW, *args], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        raise RuntimeError(f"tetflow {' '.join(args)}: exit {r.returncode}: {r.stderr.strip()[-500:]}")


# (name, meshio writer arguments, tetflow --out-format and flags, label keys meshio uses, suffix)
LABEL_KEYS = ["medit:ref", "gmsh:physical", "label", "tetgen:ref"]
CASES = [
    ("medit ascii", ".mesh", dict(file_format="medit"), ["--out-format", "mesh"]),
    ("medit binary", ".meshb", dict(file_format="medit"), ["--out-format", "meshb"]),
    ("gmsh 2.2 ascii", ".msh", dict(file_format="gmsh22", binary=False), ["--out-format", "msh2"]),
    ("gmsh 2.2 binary", ".msh", dict(file_format="gmsh22", binary=True), ["--out-format", "msh2", "--binary"]),
    ("gmsh 4.1 ascii", ".msh", dict(file_format="gmsh", binary=False), ["--out-format", "msh4"]),
    ("gmsh 4.1 binary", ".msh", dict(file_format="gmsh", binary=True), ["--out-format", "msh4", "--binary"]),
    ("vtu ascii", ".vtu", dict(file_format="vtu", binary=False), ["--out-format", "vtu"]),
    ("vtu binary", ".vtu", dict(file_format="vtu", binary=True, compression=None), ["--out-format", "vtu", "--binary"]),
    ("vtu compressed", ".vtu", dict(file_format="vtu", binary=True, compression="zlib"), ["--out-format", "vtu", "--compress"]),
    ("vtk ascii", ".vtk", dict(file_format="vtk", binary=False), ["--out-format", "vtk"]),
    ("vtk binary", ".vtk", dict(file_format="vtk", binary=True), ["--out-format", "vtk", "--binary"]),
]


def cell_data_for(fmt, labels):
    if fmt.startswith("gmsh"):
        return {"gmsh:physical": [labels], "gmsh:geometrical": [labels]}
    if fmt == "medit":
        return {"medit:ref": [labels]}
    return {"label": [labels.astype(np.int32)]}


def main():
    ref = make_mesh()
    pts, tets, labels = ref
    tmp = tempfile.mkdtemp(prefix="tetflow-meshio-")
    failures, passed = [], 0
    try:
        src = os.path.join(tmp, "src.mesh")
        write_medit(src, pts, tets, labels)
        for name, ext, wargs, tf_args in CASES:
            for gz in (False, True):
                label = name + (" .gz" if gz else "")
                # meshio -> tetflow
                try:
                    mio = os.path.join(tmp, "mio" + ext)
                    want = ref
                    if wargs["file_format"] == "gmsh":
                        # meshio's MSH 4.1 writer takes one entity tag per cell block (its first
                        # value): one block per label, so the file's element order is by label.
                        order = np.argsort(labels, kind="stable")
                        want = (pts, tets[order], labels[order])
                        blocks = [("tetra", tets[labels == l]) for l in np.unique(labels)]
                        tags = [np.full(int((labels == l).sum()), l) for l in np.unique(labels)]
                        # ... and, with several blocks, each node's entity (dim 3, a label using it).
                        node_tag = np.zeros(len(pts), dtype=int)
                        for t, l in zip(tets[::-1], labels[::-1]):
                            node_tag[t] = l
                        dim_tags = np.stack([np.full(len(pts), 3), node_tag], axis=1)
                        m = meshio.Mesh(pts, blocks, point_data={"gmsh:dim_tags": dim_tags},
                                        cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags})
                    else:
                        m = meshio.Mesh(pts, [("tetra", tets)], cell_data=cell_data_for(wargs["file_format"], labels))
                    meshio.write(mio, m, **wargs)
                    inp = mio
                    if gz:
                        inp = mio + ".gz"
                        with open(mio, "rb") as f, gzip.open(inp, "wb") as g:
                            shutil.copyfileobj(f, g)
                    out = os.path.join(tmp, "back.mesh")
                    tetflow("convert", inp, out)
                    # meshio prints ASCII VTU coordinates with 11 decimals (%.11e), not round-trip.
                    rtol = 1e-11 if name == "vtu ascii" else 0.0
                    # meshio's MSH 4.1 writer regroups the nodes by entity (meshio does not read its
                    # own file back in the original numbering either): compared by coordinates.
                    errs = compare(f"meshio -> tetflow, {label}", want, read_medit(out), rtol,
                                   renumbered=wargs["file_format"] == "gmsh")
                except Exception as e:  # a tool failing is a failure of this case, not of the run
                    errs = [f"meshio -> tetflow, {label}: {e}"]
                failures += errs
                passed += not errs
                # tetflow -> meshio
                try:
                    out = os.path.join(tmp, "tf" + ext + (".gz" if gz else ""))
                    tetflow("convert", src, out, *tf_args)
                    path = out
                    if gz:
                        path = os.path.join(tmp, "tf_unpacked" + ext)
                        with gzip.open(out, "rb") as g, open(path, "wb") as f:
                            shutil.copyfileobj(g, f)
                    got = meshio_arrays(meshio.read(path), LABEL_KEYS)
                    errs = compare(f"tetflow -> meshio, {label}", ref, got)
                except Exception as e:
                    errs = [f"tetflow -> meshio, {label}: {e}"]
                failures += errs
                passed += not errs
        # TetGen .node/.ele (meshio writes them 0-based; the label is the region attribute).
        for direction in ("meshio -> tetflow", "tetflow -> meshio"):
            try:
                if direction == "meshio -> tetflow":
                    node = os.path.join(tmp, "mio.node")
                    meshio.write(node, meshio.Mesh(pts, [("tetra", tets)], cell_data={"tetgen:ref": [labels]}),
                                 file_format="tetgen")
                    out = os.path.join(tmp, "back.mesh")
                    tetflow("convert", node, out)
                    errs = compare(f"{direction}, tetgen", ref, read_medit(out))
                else:
                    node = os.path.join(tmp, "tf.node")
                    tetflow("convert", src, node)
                    errs = compare(f"{direction}, tetgen", ref, meshio_arrays(meshio.read(node), LABEL_KEYS))
            except Exception as e:
                errs = [f"{direction}, tetgen: {e}"]
            failures += errs
            passed += not errs
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for f in failures:
        print("FAIL", f)
    print(f"meshio {meshio.__version__}: {passed} cases passed, {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
