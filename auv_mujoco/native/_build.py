"""Build-time only: the cffi (API, out-of-line) builder of the extension ``auv_mujoco.native._core``.

setup.py names :func:`make_builder` in ``cffi_modules``; the build backend (setuptools) runs it at install time (``pip install .`` or
``pip install -e .``) with the build requirements of pyproject.toml (setuptools, cffi, mujoco for its headers).
Nothing here runs when the package is used.

* The cdef is the part of ``auv_native.h`` between its "cdef begin" and "cdef end" lines, so the structs and
  functions are declared once, for the C compiler and for cffi alike; cffi's generated module checks at compile
  time that its view of every struct matches the compiler's.
* The C source is compiled with ``FLAGS`` (the ones that make the native loop bit for bit the numpy reference:
  no floating-point contraction, no fast-math) and linked only against libm: MuJoCo's ``mj_step`` and
  ``mjcb_control`` are handed in at run time from the libmujoco the Python bindings loaded, so no path of the
  (temporary, isolated) build environment is recorded in the extension.
* The MuJoCo header version and a hash of the C sources are compiled in; the loader compares them with the
  MuJoCo in use and, in a checkout, with the sources beside it (a stale editable build is refused, not used).
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
from pathlib import Path

import numpy
from cffi import FFI

HERE = Path(__file__).resolve().parent
HEADER = HERE / "auv_native.h"
SOURCE = HERE / "auv_native.c"
NUMPY_SOURCE = HERE / "numpy_loops.c"
"""Reads numpy's inner loops through numpy's own header (the only file that includes Python and numpy)."""
MODULE = "auv_mujoco.native._core"
FLAGS = ("-O2", "-std=gnu11", "-ffp-contract=off", "-fno-fast-math", "-g0")
"""Appended after Python's own CFLAGS, so they win (the last -O, -std and -g count). -g0 only drops the debug
information (which would record the temporary build environment's include paths); it does not change the code."""

MUJOCO_TYPES = """
typedef struct mjModel_ mjModel;
typedef struct mjData_ mjData;
typedef void (*mjfGeneric)(const mjModel *m, mjData *d);
"""
"""What the cdef needs from <mujoco/mujoco.h>: the two structs stay opaque to Python."""


def source_sha256() -> str:
    """sha256 over the header and the C source (what the loader compares in a checkout)."""
    h = hashlib.sha256()
    for path in (HEADER, SOURCE, NUMPY_SOURCE):
        h.update(path.read_bytes())
    return h.hexdigest()


def cdef_text(header: str) -> str:
    """The declarations between the cdef markers of the header."""
    m = re.search(r"/\* ---- cdef begin ---- \*/(.*)/\* ---- cdef end ---- \*/", header, re.DOTALL)
    if m is None:
        raise RuntimeError(f"{HEADER.name}: no 'cdef begin' ... 'cdef end' section")
    return m.group(1)


def numpy_include() -> Path:
    """numpy's C headers (numpy is installed with mujoco, a build requirement)."""
    return Path(numpy.get_include())


def mujoco_include() -> Path:
    """The include/ folder of the installed mujoco wheel (found without importing mujoco)."""
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("building auv_mujoco.native._core needs the mujoco package (a build requirement)")
    inc = Path(next(iter(spec.submodule_search_locations))) / "include"
    if not (inc / "mujoco" / "mujoco.h").is_file():
        raise RuntimeError(f"no mujoco/mujoco.h under {inc}")
    return inc


def build_inputs(mujoco_inc: Path) -> str:
    """A C comment naming the versions of the headers the build reads (MuJoCo's and numpy's).

    It goes into the generated ``_core.c``, so a build tree left from another MuJoCo or numpy (setuptools
    reuses ``build/`` when the generated source is unchanged) is compiled again instead of reused.
    """
    m = re.search(r"#define\s+mjVERSION_HEADER\s+(\d+)", (mujoco_inc / "mujoco" / "mujoco.h").read_text())
    version = m.group(1) if m else "unknown"
    return f"/* mjVERSION_HEADER {version}; numpy {numpy.__version__} */\n"


def make_builder() -> FFI:
    """The FFI builder of the extension (cffi calls it at build time)."""
    ffi = FFI()
    ffi.cdef(MUJOCO_TYPES + cdef_text(HEADER.read_text()))
    rel = Path(__file__).resolve().parents[2]  # the project root: setuptools wants relative source paths
    mujoco_inc, numpy_inc = mujoco_include(), numpy_include()
    ffi.set_source(
        MODULE,
        build_inputs(mujoco_inc) + '#include "auv_native.h"\n',
        sources=[str(SOURCE.relative_to(rel)), str(NUMPY_SOURCE.relative_to(rel))],
        include_dirs=[str(HERE.relative_to(rel)), str(mujoco_inc), str(numpy_inc)],
        define_macros=[("AUV_SOURCE_SHA256", f'"{source_sha256()}"')],
        extra_compile_args=list(FLAGS),
        libraries=["m"],
        depends=[str(HEADER.relative_to(rel))],
        optional=True,  # no compiler at install: the package installs, says so once at run time, runs numpy
    )
    return ffi


