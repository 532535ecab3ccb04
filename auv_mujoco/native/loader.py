"""Load and check the native core: the extension ``auv_mujoco.native._core`` built at install time.

Nothing is compiled here and nothing is searched for: the extension is imported as a module of this package,
from this package's own folder, or not at all (then the reference path runs, with one warning). Before it is
used, the loader checks:

* it is this package's extension (its file lies in this folder), and, in a checkout or an editable install,
  that it was built from the C sources beside it (a stale build is refused: ``pip install -e .`` rebuilds);
* the MuJoCo headers it was compiled with are the MuJoCo in use (``mjVERSION_HEADER == mujoco.mj_version()``),
  since it reads ``mjData`` fields at the offsets of those headers;
* the libmujoco it is handed ``mj_step`` and ``mjcb_control`` from (by ctypes, the file in the mujoco package)
  is the very copy the Python bindings use: a callback set through ``mujoco.set_mjcb_control`` must appear in
  that ``mjcb_control``;
* numpy's float64 inner loops of sin/cos/tanh/exp, read from the ufunc objects in C through numpy's header,
  reproduce numpy bit for bit on a test vector through the C entry point (libm is used for any that does not).
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from auv_mujoco.native.mode import ENV, native_mode

EXTENSION = "auv_mujoco.native._core"
"""The module the build backend produces (setup.py, auv_mujoco/native/_build.py)."""

HERE = Path(__file__).resolve().parent
SOURCES = (HERE / "auv_native.h", HERE / "auv_native.c", HERE / "numpy_loops.c")
"""Present in a checkout and an editable install (not in a wheel): then the build must match them."""

MATH_FUNCTIONS = ("sin", "cos", "tanh", "exp")
"""auv_math's members, in the order of auv_apply's `which`."""


class NativeUnavailable(RuntimeError):
    """The native core cannot be used here; the message says why (the reference path runs instead)."""


@dataclass(frozen=True)
class MujocoEntryPoints:
    """What the native loop needs from libmujoco, as addresses in the copy the Python bindings loaded."""

    library: Path
    mj_step: int
    mjcb_control: int
    """Address of the process-global ``mjcb_control`` slot."""


@dataclass(frozen=True, eq=False)
class NativeLibrary:
    """The loaded extension and what was checked about it."""

    ffi: Any
    lib: Any
    path: Path
    math: Any
    """cdata ``auv_math *``: the sin/cos/tanh/exp the C code calls."""
    numpy_math: dict[str, bool]
    """Per function: True when numpy's own inner loop is used (bitwise parity), False for libm."""
    mujoco: MujocoEntryPoints
    mujoco_header_version: int
    forces: Any
    """The force callback as a ctypes function pointer, for ``mujoco.set_mjcb_control``."""

    @property
    def bitwise(self) -> bool:
        """True when every transcendental function is numpy's: the native loop is the reference bit for bit."""
        return all(self.numpy_math.values())


# ---------------------------------------------------------------------------------------------- checks
def _version_text(v: int) -> str:
    return f"{v // 1000000}.{v // 1000 % 1000}.{v % 1000}"


def _header_mismatch(header: int, runtime: int, package: str) -> str:
    """Why a core built against other MuJoCo headers is refused: both versions, as numbers and as text."""
    loaded = f"MuJoCo {_version_text(runtime)} (mj_version() = {runtime}"
    if package != _version_text(runtime):
        loaded += f", from the Python package mujoco {package}"
    return (f"the native core was built with the headers of MuJoCo {_version_text(header)} "
            f"(mjVERSION_HEADER = {header}), but the library loaded is {loaded}); mjData's layout may differ. "
            "Rebuild it against the MuJoCo in use: `pip install --force-reinstall --no-deps --no-build-isolation .` "
            "from the source tree, with setuptools and cffi installed")


def _check_sources(ffi: Any, lib: Any) -> None:
    if not all(p.is_file() for p in SOURCES):
        return  # an installed wheel: built together with this Python code
    h = hashlib.sha256()
    for p in SOURCES:
        h.update(p.read_bytes())
    built = ffi.string(lib.auv_source_sha256()).decode()
    if built != h.hexdigest():
        raise NativeUnavailable(f"{EXTENSION} was built from other sources than the "
                                f"{', '.join(p.name for p in SOURCES)} beside it (a stale build); rebuild with "
                                "`pip install -e .`")


def _mujoco_library() -> Path:
    pkg = Path(mujoco.__file__).resolve().parent
    cands = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib"))
    if not cands:
        raise NativeUnavailable(f"no libmujoco shared library in the mujoco package ({pkg})")
    return cands[-1]


_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


def _mujoco_entry_points() -> MujocoEntryPoints:
    path = _mujoco_library()
    mj = ctypes.CDLL(str(path))  # already loaded by the bindings: the same handle, nothing new is mapped
    mj.mj_version.restype = ctypes.c_int
    if mj.mj_version() != mujoco.mj_version():
        raise NativeUnavailable(f"{path.name} is MuJoCo {_version_text(mj.mj_version())}, the bindings "
                                f"{_version_text(mujoco.mj_version())}")
    slot = ctypes.c_void_p.in_dll(mj, "mjcb_control")
    probe = _CALLBACK(lambda m, d: None)
    previous = mujoco.get_mjcb_control()
    try:
        mujoco.set_mjcb_control(probe)
        seen = slot.value
    finally:
        mujoco.set_mjcb_control(previous)
    if seen != ctypes.cast(probe, ctypes.c_void_p).value:
        raise NativeUnavailable(f"{path} is not the copy of libmujoco the Python bindings use")
    step = ctypes.cast(mj.mj_step, ctypes.c_void_p).value
    return MujocoEntryPoints(library=path, mj_step=int(step), mjcb_control=ctypes.addressof(slot))


def numpy_loop(ffi: Any, lib: Any, uf: np.ufunc) -> Any | None:
    """An ``auv_func`` holding numpy's float64 -> float64 inner loop of the unary ufunc `uf`, or None.

    Read in C through numpy's own header (numpy_loops.c), from the ufunc object (CPython: id() is its address).
    """
    out = ffi.new("auv_func *")
    return out if lib.auv_numpy_loop(ffi.cast("void *", id(uf)), uf.__name__.encode(), out) else None


def _test_vector() -> np.ndarray:
    rng = np.random.default_rng(0)
    special = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-8, 0.5, 1.0, np.pi, -np.pi, 20.0, -20.0, 40.0, 700.0,
               -745.0, 710.0, 1e6, -1e6, 1e300, np.inf, -np.inf, np.nan]
    return np.concatenate([special, rng.uniform(-4, 4, 3000), rng.uniform(-40, 40, 1000),
                           rng.normal(0, 1e-3, 500), rng.uniform(-800, 800, 500)])


def _numpy_math(ffi: Any, lib: Any) -> tuple[Any, dict[str, bool]]:
    """An auv_math filled with numpy's loops where they reproduce numpy bit for bit, libm (NULL) elsewhere."""
    math = ffi.new("auv_math *")
    members = {name for name, _ in ffi.typeof("auv_math").fields}
    if members != set(MATH_FUNCTIONS):
        raise NativeUnavailable(f"auv_math has members {sorted(members)}, the loader fills {MATH_FUNCTIONS}")
    used: dict[str, bool] = {}
    x = _test_vector()
    for which, name in enumerate(MATH_FUNCTIONS):
        uf = getattr(np, name)
        loop = numpy_loop(ffi, lib, uf)
        slot = getattr(math, name)
        ok = False
        if loop is not None:
            slot.fn, slot.data = loop.fn, loop.data
            with np.errstate(all="ignore"):
                want = uf(x)
            ok = True
            for n in (1, 3, 5, 24, x.size):  # the loop is called on short runs: check lengths and tails
                for start in (0, 7):
                    xs = np.ascontiguousarray(x[start:start + n])
                    y = np.empty_like(xs)
                    lib.auv_apply(math, which, ffi.from_buffer("double[]", xs), ffi.from_buffer("double[]", y),
                                  xs.size)
                    if not np.array_equal(y.view(np.uint64), want[start:start + n].view(np.uint64)):
                        ok = False
            if not ok:
                slot.fn, slot.data = ffi.NULL, ffi.NULL
        used[name] = ok
    return math, used


def _load() -> NativeLibrary:
    try:
        module = importlib.import_module(EXTENSION)
    except ImportError as e:
        raise NativeUnavailable(f"the native core was not built at install ({e}); reinstall with a C compiler "
                                "available (pip install .)") from e
    path = Path(module.__file__).resolve()
    if path.parent != HERE:  # never anything but this package's own build
        raise NativeUnavailable(f"{EXTENSION} was found at {path}, outside the package folder {HERE}")
    ffi, lib = module.ffi, module.lib
    _check_sources(ffi, lib)
    header = int(lib.auv_mujoco_header_version())
    if header != mujoco.mj_version():
        raise NativeUnavailable(_header_mismatch(header, mujoco.mj_version(), mujoco.__version__))
    entry = _mujoco_entry_points()
    math, used = _numpy_math(ffi, lib)
    forces = _CALLBACK(int(ffi.cast("uintptr_t", ffi.addressof(lib, "auv_forces"))))
    return NativeLibrary(ffi=ffi, lib=lib, path=path, math=math, numpy_math=used, mujoco=entry,
                         mujoco_header_version=header, forces=forces)


# ---------------------------------------------------------------------------------------------- access
_lock = threading.Lock()
_library: NativeLibrary | None = None
_failure: str | None = None
_warned = False


def load() -> NativeLibrary:
    """The native core, loaded and checked once per process, whatever the mode.

    Raises:
        NativeUnavailable: with the reason (not built, stale, another MuJoCo, ...).
    """
    global _library, _failure
    if _library is None:
        with _lock:
            if _library is None and _failure is None:
                try:
                    _library = _load()
                except NativeUnavailable as e:
                    _failure = str(e)
    if _library is None:
        raise NativeUnavailable(_failure)
    return _library


def library() -> NativeLibrary | None:
    """The native core, or None when disabled (AUV_MUJOCO_NATIVE=0) or unavailable (then warned once)."""
    global _warned
    if native_mode() == "off":
        return None
    try:
        return load()
    except NativeUnavailable as e:
        if not _warned:
            _warned = True
            warnings.warn(f"auv_mujoco: native core unavailable ({e}); using the Python reference implementation "
                          f"(about 10x slower). Set {ENV}=0 to silence this.", RuntimeWarning, stacklevel=2)
        return None


def info() -> dict[str, Any]:
    """What is in use: mode, extension path, MuJoCo, whether numpy's loops are used, or why native code is off."""
    out: dict[str, Any] = {"mode": native_mode()}
    if out["mode"] == "off":  # disabled: the extension is not even imported
        out["available"] = False
        return out
    try:
        lib = load()
    except NativeUnavailable as e:
        out.update(available=False, reason=str(e))
        return out
    out.update(available=True, path=str(lib.path), mujoco_headers=_version_text(lib.mujoco_header_version),
               libmujoco=str(lib.mujoco.library), numpy_math=dict(lib.numpy_math), bitwise=lib.bitwise)
    return out


def unavailable_reason() -> str | None:
    """Why the native core cannot be loaded in this process, or None when it can (whatever the mode)."""
    try:
        load()
    except NativeUnavailable as e:
        return str(e)
    return None


def forget() -> None:
    """Forget the loaded core, the failure and the warning (tests that simulate a missing build)."""
    global _library, _failure, _warned
    with _lock:
        _library, _failure, _warned = None, None, False
