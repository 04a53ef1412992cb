"""Build hook: copies proto/tetflow/v1/*.proto into the package and compiles them into
tetflow/_proto/ (grpc_tools.protoc), so an installed package needs no repository. Without this
step (running from the source tree) the stubs are generated on first import into a cache."""
import pathlib
import shutil
import sys

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = pathlib.Path(__file__).resolve().parent


class BuildWithStubs(build_py):
    def run(self):
        super().run()
        sys.path.insert(0, str(HERE))
        from tetflow import _stubs
        src = _stubs.proto_source_dir()
        pkg = pathlib.Path(self.build_lib) / "tetflow"
        dest_src = pkg / "_proto_src" / "tetflow" / "v1"
        dest_src.mkdir(parents=True, exist_ok=True)
        for f in (src / "tetflow" / "v1").glob("*.proto"):
            shutil.copy2(f, dest_src / f.name)
        _stubs.generate(src, pathlib.Path(self.build_lib), "tetflow._proto")


setup(cmdclass={"build_py": BuildWithStubs})
