"""The generated protobuf/gRPC modules, made from proto/ with grpc_tools.protoc.

Nothing generated is committed. The modules come from, in order:

1. ``tetflow/_proto/`` inside the installed package, written by ``setup.py build_py``;
2. a cache directory (``$TETFLOW_PROTO_CACHE``, else ``$XDG_CACHE_HOME/tetflow``, else
   ``~/.cache/tetflow``), keyed by a hash of the .proto files, generated on first import from the
   proto sources: ``$TETFLOW_PROTO_DIR``, else the copy shipped in the package
   (``tetflow/_proto_src``), else the repository's ``proto/`` next to ``client/python``.

protoc writes imports as ``from tetflow.v1 import x_pb2``, which would resolve to this package;
they are rewritten to the private package the modules live in.
"""
from __future__ import annotations

import hashlib
import importlib
import os
import pathlib
import re
import shutil
import subprocess
import sys
import tempfile

_HERE = pathlib.Path(__file__).resolve().parent
_PROTO_PACKAGE = "tetflow/v1"  # proto package path: proto/tetflow/v1/*.proto
_modules = None


class ProtoUnavailable(ImportError):
    """The .proto sources or the protobuf compiler could not be found."""


def proto_source_dir() -> pathlib.Path:
    """The directory holding ``tetflow/v1/*.proto``."""
    candidates = []
    if os.environ.get("TETFLOW_PROTO_DIR"):
        candidates.append(pathlib.Path(os.environ["TETFLOW_PROTO_DIR"]))
    candidates.append(_HERE / "_proto_src")
    candidates.append(_HERE.parent.parent.parent / "proto")  # repo/client/python/tetflow -> repo/proto
    for c in candidates:
        if list((c / _PROTO_PACKAGE).glob("*.proto")):
            return c
    raise ProtoUnavailable(
        "tetflow: no .proto files found (looked in %s); set TETFLOW_PROTO_DIR to the repository's "
        "proto/ directory" % ", ".join(str(c) for c in candidates))


def _proto_files(src: pathlib.Path):
    return sorted((src / _PROTO_PACKAGE).glob("*.proto"))


def _hash(src: pathlib.Path) -> str:
    h = hashlib.sha256()
    for f in _proto_files(src):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def generate(src: pathlib.Path, out_root: pathlib.Path, package: str) -> None:
    """Compiles every proto in ``src/tetflow/v1`` into ``out_root/<package path>/tetflow/v1``,
    importable as ``<package>.tetflow.v1.<name>_pb2``."""
    pkg_dir = out_root.joinpath(*package.split("."))
    files = [str(f.relative_to(src)) for f in _proto_files(src)]
    with tempfile.TemporaryDirectory() as tmp:
        args = ["-I", str(src), "--python_out", tmp, "--grpc_python_out", tmp] + files
        try:
            from grpc_tools import protoc  # Debian: python3-grpc-tools
            inc = pathlib.Path(protoc.__file__).parent / "_proto"
            extra = ["-I", str(inc)] if inc.is_dir() else []
            rc = protoc.main(["grpc_tools.protoc"] + extra + args)
        except ImportError:
            plugin = shutil.which("grpc_python_plugin")
            if not shutil.which("protoc") or not plugin:
                raise ProtoUnavailable("tetflow: need grpc_tools (python3-grpc-tools) or protoc + "
                                       "grpc_python_plugin to generate the gRPC stubs")
            args = [a.replace("--grpc_python_out", "--grpc_out") for a in args]
            rc = subprocess.call(["protoc", "--plugin=protoc-gen-grpc=" + plugin] + args)
        if rc != 0:
            raise ProtoUnavailable("tetflow: protoc failed (exit %d) on %s" % (rc, files))
        gen = pathlib.Path(tmp) / _PROTO_PACKAGE
        dest = pkg_dir / _PROTO_PACKAGE
        dest.mkdir(parents=True, exist_ok=True)
        prefix = package + ".tetflow.v1"
        for py in gen.glob("*.py"):
            text = py.read_text()
            text = re.sub(r"^from tetflow\.v1 import", "from %s import" % prefix, text, flags=re.M)
            text = re.sub(r"^import tetflow\.v1\.", "import %s." % prefix, text, flags=re.M)
            (dest / py.name).write_text(text)
        for d in [pkg_dir] + [pkg_dir.joinpath(*_PROTO_PACKAGE.split("/")[:i])
                              for i in (1, 2)]:
            (d / "__init__.py").touch()


def _cache_root() -> pathlib.Path:
    if os.environ.get("TETFLOW_PROTO_CACHE"):
        return pathlib.Path(os.environ["TETFLOW_PROTO_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "tetflow"


def load():
    """Returns (pb2, pb2_grpc) for tetflow/v1/tetflow.proto, generating them if needed."""
    global _modules
    if _modules is not None:
        return _modules
    if (_HERE / "_proto" / "tetflow" / "v1" / "tetflow_pb2.py").exists():
        pb2 = importlib.import_module("tetflow._proto.tetflow.v1.tetflow_pb2")
        grpc_mod = importlib.import_module("tetflow._proto.tetflow.v1.tetflow_pb2_grpc")
        _modules = (pb2, grpc_mod)
        return _modules
    src = proto_source_dir()
    digest = _hash(src)
    package = "_tetflow_pb_" + digest
    root = _cache_root() / ("proto-" + digest)
    marker = root / package / "tetflow" / "v1" / "tetflow_pb2_grpc.py"
    if not marker.exists():
        root.parent.mkdir(parents=True, exist_ok=True)
        tmp = pathlib.Path(tempfile.mkdtemp(prefix="proto-tmp-", dir=str(root.parent)))
        try:
            generate(src, tmp, package)
            try:
                os.rename(tmp, root)  # atomic: concurrent first imports are safe
            except OSError:
                if not marker.exists():
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    if str(root) not in sys.path:
        sys.path.append(str(root))
    pb2 = importlib.import_module(package + ".tetflow.v1.tetflow_pb2")
    grpc_mod = importlib.import_module(package + ".tetflow.v1.tetflow_pb2_grpc")
    _modules = (pb2, grpc_mod)
    return _modules
