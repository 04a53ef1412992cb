#!/usr/bin/python3
"""Every local verb of the C++ `tetflow` CLI with the exit codes and messages README.md and
client/cpp/README.md state: 0 ok; 2 usage; 3 bad input (mesh or option refused); 4 local file
error. Bad input names the file and the line; no output file is left behind on an error.

Usage: cli_verbs_test.py PATH/TO/tetflow   (ctest cli_verbs_test, label cli)
"""
import json
import os
import subprocess
import sys
import tempfile

TETFLOW = sys.argv[1] if len(sys.argv) > 1 else "tetflow"
failures = []


def run(*args, timeout=300):
    r = subprocess.run([TETFLOW, *args], capture_output=True, text=True, timeout=timeout)
    return r.returncode, r.stdout, r.stderr


def check(what, cond, detail=""):
    if not cond:
        failures.append(f"{what}{': ' + detail if detail else ''}")


def expect(what, args, code, stderr_has=(), stdout_has=()):
    rc, out, err = run(*args)
    check(what, rc == code, f"exit {rc}, want {code}; stderr: {err.strip()[-300:]}")
    for s in stderr_has:
        check(what, s in err, f"stderr lacks {s!r}: {err.strip()[-300:]}")
    for s in stdout_has:
        check(what, s in out, f"stdout lacks {s!r}: {out.strip()[-300:]}")
    return out, err


def main():
    d = tempfile.mkdtemp(prefix="tetflow-cli-")
    ex = os.path.join(d, "ex.mesh")
    bad = os.path.join(d, "bad.mesh")
    with open(bad, "w") as f:  # a tet naming vertex 9 of 4: line 11
        f.write("MeshVersionFormatted 2\nDimension 3\nVertices\n4\n0 0 0 0\n1 0 0 0\n0 1 0 0\n"
                "0 0 1 0\nTetrahedra\n1\n1 2 3 9 1\nEnd\n")
    missing = os.path.join(d, "missing.mesh")

    # The verb list.
    expect("no verb", [], 2, stderr_has=["usage: tetflow VERB"])
    expect("unknown verb", ["nosuchverb"], 2, stderr_has=["unknown verb 'nosuchverb'"])

    # example
    expect("example without OUT", ["example"], 2, stderr_has=["usage: tetflow example"])
    expect("example --n 0", ["example", os.path.join(d, "n0.mesh"), "--n", "0"], 2)
    check("example --n 0 writes nothing", not os.path.exists(os.path.join(d, "n0.mesh")))
    expect("example", ["example", ex, "--n", "6"], 0, stderr_has=["wrote " + ex])

    # stats
    out, _ = expect("stats", ["stats", ex], 0)
    check("stats text", "Q" in out and "tets" in out.lower(), out[:200])
    out, _ = expect("stats --json", ["stats", ex, "--json"], 0)
    try:
        j = json.loads(out)
        check("stats --json counts", j.get("tets") == 6 * 6 * 6 * 6 and j.get("labels") == 3, str(j)[:200])
    except ValueError as e:
        failures.append(f"stats --json is not JSON: {e}: {out[:200]}")
    expect("stats of a missing file", ["stats", missing], 4, stderr_has=[missing + ": cannot open"])
    expect("stats of a bad file", ["stats", bad], 3, stderr_has=[bad + ":11:", "vertex index 9"])
    expect("stats without FILE", ["stats"], 2)

    # convert
    vtu = os.path.join(d, "ex.vtu")
    expect("convert", ["convert", ex, vtu], 0, stderr_has=["wrote " + vtu])
    out, _ = expect("stats of the converted file", ["stats", vtu, "--json"], 0)
    check("convert keeps the tets", json.loads(out or "{}").get("tets") == 6 ** 4)
    expect("convert without OUT", ["convert", ex], 2, stderr_has=["usage: tetflow convert"])
    expect("convert to an unknown extension", ["convert", ex, os.path.join(d, "x.xyz")], 3,
           stderr_has=["x.xyz: cannot tell the output format"])
    expect("convert to an unknown --out-format", ["convert", ex, os.path.join(d, "y.msh"), "--out-format", "nope"],
           3, stderr_has=["unknown mesh format 'nope'"])
    expect("convert into a missing folder", ["convert", ex, os.path.join(d, "no", "dir", "x.mesh")], 4,
           stderr_has=[os.path.join(d, "no", "dir", "x.mesh")])
    out_bad = os.path.join(d, "from_bad.vtu")
    expect("convert a bad file", ["convert", bad, out_bad], 3, stderr_has=[bad + ":11:"])
    check("convert of a bad file leaves no output", not os.path.exists(out_bad))
    expect("convert a missing file", ["convert", missing, out_bad], 4, stderr_has=[missing])

    # improve (local)
    imp = os.path.join(d, "imp.mesh")
    out, err = expect("improve", ["improve", ex, imp, "--outer_iterations=1"], 0, stderr_has=["wrote " + imp])
    check("improve prints one line per step", len([l for l in out.splitlines() if l.strip()]) >= 3, out[:300])
    out, _ = expect("improve --json", ["improve", ex, imp, "--outer_iterations=1", "--json", "--quiet"], 0)
    lines = [l for l in out.splitlines() if l.strip()]
    try:
        steps = [json.loads(l)["step"] for l in lines]
        check("improve --json steps", steps[0] == "input" and steps[-1] == "final", str(steps))
    except (ValueError, KeyError) as e:
        failures.append(f"improve --json: not one JSON object per step: {e}: {out[:200]}")
    out, _ = expect("improve --help", ["improve", "--help"], 0, stdout_has=["--outer_iterations", "--topology"])
    expect("improve without OUT", ["improve", ex], 2, stderr_has=["usage: tetflow improve"])
    no = os.path.join(d, "refused.mesh")
    expect("improve with an option out of range", ["improve", ex, no, "--outer_iterations=0"], 3,
           stderr_has=["option 'outer_iterations': '0' is not an integer in [1, "])
    expect("improve with 1e9 for an int option", ["improve", ex, no, "--outer_iterations=1e9"], 3,
           stderr_has=["option 'outer_iterations': '1e9' is not an integer in [1, "])
    expect("improve with an unknown option", ["improve", ex, no, "--no_such_option=1"], 3,
           stderr_has=["unknown option 'no_such_option'"])
    expect("improve a bad file", ["improve", bad, no], 3, stderr_has=[bad + ":11:"])
    expect("improve a missing file", ["improve", missing, no], 4, stderr_has=[missing])
    check("refused improves leave no output", not os.path.exists(no))

    # flip (the topological step alone)
    fl = os.path.join(d, "flip.mesh")
    expect("flip", ["flip", ex, fl], 0)
    check("flip writes its output", os.path.exists(fl))
    expect("flip a bad file", ["flip", bad, os.path.join(d, "flip_bad.mesh")], 3, stderr_has=[bad + ":11:"])

    # bench-io (prints figures; here only that it runs on a tiny file)
    expect("bench-io", ["bench-io", ex, "--repeat", "1"], 0)
    expect("bench-io of a missing file", ["bench-io", missing, "--repeat", "1"], 4, stderr_has=[missing])

    for f in failures:
        print("FAIL", f)
    print(f"cli_verbs_test: {len(failures)} failures")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
