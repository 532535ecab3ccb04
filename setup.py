"""Build steps pyproject.toml cannot declare (everything else is there).

* ``cffi_modules``: the native core, compiled by the build backend at install time into the extension
  ``auv_mujoco/native/_core.*.so`` (see auv_mujoco/native/_build.py). In an editable install it is built in place,
  beside the sources (git-ignored); ``pip install -e .`` again after editing the C code or the header.
* The shipped data folders ``models/``, ``scenarios/`` and ``sweeps/`` at the repository root go into the wheel as
  ``auv_mujoco/_data/{models,scenarios,sweeps}`` (auv_mujoco/resources.py finds them there, or beside the package
  in a checkout and an editable install).
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
DATA = ("models", "scenarios", "sweeps")


class BuildPyWithData(build_py):
    """build_py, plus the data folders copied under auv_mujoco/_data/ of the build tree (not when editable)."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        for folder in DATA:
            for src in sorted((ROOT / folder).rglob("*")):
                if src.is_file() and "__pycache__" not in src.parts:
                    rel = src.relative_to(ROOT)
                    dst = Path(self.build_lib, "auv_mujoco", "_data", rel)
                    self.mkpath(str(dst.parent))
                    self.copy_file(str(src), str(dst), preserve_mode=False)


setup(cmdclass={"build_py": BuildPyWithData}, cffi_modules=["auv_mujoco/native/_build.py:make_builder"])
