"""Native (C) hot path of the closed loop: build, cache, load and bind `_native/auv_native.c`.

What runs in C (each function is a transcription of the numpy reference, in the same order of operations):

* the eq. (3) force injection as an ``mjcb_control`` callback (reference: ``plant._ForceInjection``), evaluated
  at every RK4 stage without the GIL or a Python frame;
* the PNDSC/NDSC law (reference: ``controllers.dsc.NeuralDSC.step``), one call per control step;
* the loop body of ``ClosedLoop.step`` (leaders, measurement, law, record, plant step), so that ``run()`` makes
  one Python call per block of control steps.

Exactness: sums run in numpy's order, the build turns floating-point contraction off, and the transcendental
functions are numpy's own float64 inner loops (read from the ufunc objects and validated bit for bit at load
time; libm when that fails). With them the native loop reproduces the numpy reference bit for bit.

Build and cache: at first use the source is compiled with the system C compiler (``$CC`` or ``cc``)::

    cc -O2 -shared -fPIC -std=gnu11 -ffp-contract=off -I<mujoco>/include auv_native.c <libmujoco> -Wl,-rpath,...

into ``$AUV_MUJOCO_CACHE``, else ``$XDG_CACHE_HOME/auv-mujoco``, else ``~/.cache/auv-mujoco``, as
``auv_native-<key>.so`` where key hashes the source, the MuJoCo version and library path, the compiler and its
flags (a per-user temporary directory when the cache is not writable). Later processes load the cached file
without calling the compiler; concurrent builds are safe (atomic rename). At load the library is checked: ABI
and struct sizes, one libmujoco shared with the Python bindings, and numpy's loops against numpy.

The callback serves the plant activated *in the calling thread* (a thread-local pointer set around each step);
it does nothing for any other MjData, so it cannot be handed to ``mujoco.batch`` or rollout threads as is.

Switches: ``AUV_MUJOCO_NATIVE=0`` (or off/false/no) disables all native code; ``AUV_MUJOCO_NATIVE=forces`` keeps
only the force callback (numpy controller, per-step Python loop). Without a working compiler the Python
implementation is used, with one warning.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

ABI = 1
"""Must equal AUV_ABI of the C source."""

SOURCE = Path(__file__).with_name("auv_native.c")
FLAGS = ("-O2", "-shared", "-fPIC", "-std=gnu11", "-ffp-contract=off", "-fno-fast-math")
ENV = "AUV_MUJOCO_NATIVE"
MODES = ("all", "forces", "off")

_p = ctypes.c_void_p
_i = ctypes.c_int
_ll = ctypes.c_longlong
_d = ctypes.c_double


class _Func(ctypes.Structure):
    _fields_ = [("fn", _p), ("data", _p)]


class _Math(ctypes.Structure):
    _fields_ = [("sin", _Func), ("cos", _Func), ("tanh", _Func), ("exp", _Func)]


class _Plant(ctypes.Structure):
    _fields_ = [
        ("d", _p), ("math", _p), ("n", _i), ("profile", _i), ("qadr", _p), ("dadr", _p),
        ("mass", _p), ("rigid", _p), ("added", _p), ("d_lin", _p), ("d_quad", _p), ("mj_mass", _p),
        ("tau", _p), ("tau_w", _p), ("current", _p), ("has_current", _i), ("pad_", _i), ("scratch", _p),
        ("forces_s", _d), ("n_calls", _ll),
    ]


class _Ctrl(ctypes.Structure):
    _fields_ = [
        ("math", _p), ("m", _i), ("n_leaders", _i), ("n_in", _i), ("n_hidden", _i), ("n_feat", _i),
        ("activation", _i), ("kind", _i), ("n_delay", _i),
        ("nb_ptr", _p), ("nb_idx", _p), ("nb_w", _p), ("deg", _p), ("k1", _p), ("k2", _p), ("kappa_k2", _p),
        ("M_bar", _p), ("in_scale", _p), ("V", _p), ("centres", _p),
        ("Gamma", _d), ("k_W", _d), ("gamma_s", _d), ("dt", _d), ("bias", _d), ("half_a", _d), ("rbf_den", _d),
        ("W_hat", _p), ("nu_hist", _p), ("hist_pos", _p), ("nu_d_state", _p), ("nu_hat_state", _p),
        ("tau_prev", _p),
        ("z1", _p), ("z2", _p), ("alpha", _p), ("nu_d", _p), ("nu_d_dot", _p), ("f_hat", _p), ("nu_hat", _p),
        ("tau", _p), ("phi", _p), ("wdot_norm", _p), ("scratch", _p),
    ]


_RECORDED = ("t_s", "eta", "nu", "tau", "tau_w", "f", "f_hat", "z1", "z2", "nu_d", "nu_hat", "w_hat_dot_norm",
             "leaders_eta", "leaders_eta_dot", "current_world")


class _Loop(ctypes.Structure):
    _fields_ = [
        ("m", _p), ("d", _p), ("plant", _p), ("ctrl", _p), ("math", _p),
        ("n", _i), ("n_leaders", _i), ("substeps", _i), ("every", _i),
        ("mocap", _p), ("phi_all", _p), ("phi_dot_all", _p), ("t_grid", _p), ("mass_nominal", _p),
        ("tau_w_seq", _p), ("current_seq", _p), ("seq_k0", _ll),
        *[(f"r_{n}", _p) for n in ("t", "eta", "nu", "tau", "tau_w", "f", "f_hat", "z1", "z2", "nu_d", "nu_hat",
                                   "wnorm", "leaders_eta", "leaders_eta_dot", "current")],
        ("rec_count", _ll), ("eta", _p), ("nu", _p), ("tau_law", _p), ("scratch", _p),
        ("k_done", _ll), ("status", _i), ("bad", _i), ("warned", _i), ("pad_", _i), ("t_before", _d),
        ("t_control", _d), ("t_record", _d), ("t_step", _d),
    ]


_STRUCTS = (_Func, _Math, _Plant, _Ctrl, _Loop)


# ---------------------------------------------------------------------------------------------- mode
_override: str | None = None


def native_mode() -> str:
    """"all" (default), "forces" (force callback only) or "off", from AUV_MUJOCO_NATIVE (read at each call)."""
    if _override is not None:
        return _override
    v = os.environ.get(ENV, "1").strip().lower()
    if v in ("0", "off", "false", "no", "python"):
        return "off"
    if v == "forces":
        return "forces"
    return "all"


@contextlib.contextmanager
def override(mode: str) -> Iterator[None]:
    """Use `mode` ("all", "forces", "off") for objects built inside the block (bench, tests)."""
    global _override
    if mode not in MODES:
        raise ValueError(f"native mode must be one of {MODES}, got {mode!r}")
    old, _override = _override, mode
    try:
        yield
    finally:
        _override = old


# ---------------------------------------------------------------------------------------------- build
def cache_dir() -> Path:
    """Where compiled libraries are kept (AUV_MUJOCO_CACHE, XDG_CACHE_HOME/auv-mujoco, ~/.cache/auv-mujoco)."""
    if os.environ.get("AUV_MUJOCO_CACHE"):
        return Path(os.environ["AUV_MUJOCO_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "auv-mujoco"


def _mujoco_library() -> Path:
    pkg = Path(mujoco.__file__).parent
    cands = sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib"))
    if not cands:
        raise OSError(f"no libmujoco shared library next to {pkg}")
    return cands[-1]


def _compiler() -> str | None:
    cc = os.environ.get("CC") or "cc"
    return shutil.which(cc) or shutil.which("gcc") or shutil.which("clang")


def _build_command(cc: str, out: Path) -> list[str]:
    inc = Path(mujoco.__file__).parent / "include"
    lib = _mujoco_library()
    return [cc, *FLAGS, f"-I{inc}", str(SOURCE), "-o", str(out), str(lib), f"-Wl,-rpath,{lib.parent}", "-lm"]


def _key(cc: str) -> str:
    h = hashlib.sha256()
    h.update(SOURCE.read_bytes())
    for part in (mujoco.__version__, str(_mujoco_library()), cc, " ".join(FLAGS), platform.machine(),
                 sys.platform, str(ABI)):
        h.update(b"\0" + part.encode())
    return h.hexdigest()[:16]


def _build() -> Path:
    """The cached library, compiled first if needed. Raises OSError/RuntimeError when it cannot be built."""
    cc = _compiler()
    if cc is None:
        raise OSError("no C compiler found (set CC or install cc/gcc/clang)")
    name = f"auv_native-{_key(cc)}.so"
    dirs = [cache_dir(), Path(tempfile.gettempdir()) / f"auv-mujoco-{os.getuid() if hasattr(os, 'getuid') else 0}"]
    for d in dirs:
        if (d / name).exists():
            return d / name
    for d in dirs:  # the user cache, or a temporary directory when that is not writable
        try:
            d.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=name[:-3] + ".", suffix=".tmp.so", dir=d)
            break
        except OSError:
            continue
    else:
        raise OSError(f"no writable cache directory among {', '.join(map(str, dirs))}")
    target = d / name
    os.close(fd)
    try:
        cmd = _build_command(cc, Path(tmp))
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        if out.returncode != 0:
            last = (out.stderr.strip().splitlines() or [f"exit status {out.returncode}"])[-1]
            raise RuntimeError(f"compiling {SOURCE.name} failed: {last}")
        os.replace(tmp, target)  # atomic: a concurrent build of the same key writes the same bytes
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return target


# ---------------------------------------------------------------------------------------------- numpy loops
class _UFunc(ctypes.Structure):
    """The head of numpy's PyUFuncObject (numpy/ufuncobject.h), up to the type signatures."""

    _fields_ = [
        ("ob_refcnt", ctypes.c_ssize_t), ("ob_type", _p), ("nin", _i), ("nout", _i), ("nargs", _i),
        ("identity", _i), ("functions", ctypes.POINTER(_p)), ("data", ctypes.POINTER(_p)), ("ntypes", _i),
        ("reserved1", _i), ("name", ctypes.c_char_p), ("types", ctypes.POINTER(ctypes.c_char)),
    ]


def _numpy_loop(uf: np.ufunc) -> tuple[int, int] | None:
    """(function, data) of numpy's float64 -> float64 inner loop of a unary ufunc, or None."""
    try:
        s = _UFunc.from_address(id(uf))
        if s.nin != 1 or s.nout != 1 or s.nargs != 2 or s.name != uf.__name__.encode():
            return None
        dnum = np.dtype(np.float64).num
        for i in range(s.ntypes):
            if ord(s.types[2 * i]) == dnum and ord(s.types[2 * i + 1]) == dnum:
                return int(s.functions[i] or 0), int(s.data[i] or 0)
    except (ValueError, OverflowError, AttributeError):
        return None
    return None


def _test_vector() -> np.ndarray:
    rng = np.random.default_rng(0)
    special = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-8, 0.5, 1.0, np.pi, -np.pi, 20.0, -20.0, 40.0, 700.0,
               -745.0, 710.0, 1e6, -1e6, 1e300, np.inf, -np.inf, np.nan]
    return np.concatenate([special, rng.uniform(-4, 4, 3000), rng.uniform(-40, 40, 1000),
                           rng.normal(0, 1e-3, 500), rng.uniform(-800, 800, 500)])


# ---------------------------------------------------------------------------------------------- library
@dataclass
class NativeLibrary:
    """The loaded library and what was checked about it."""

    lib: ctypes.CDLL
    path: Path
    math: _Math
    numpy_math: dict[str, bool]
    """Per function: True when numpy's own inner loop is used (bitwise parity), False for libm."""
    forces: Any = field(init=False)

    def __post_init__(self) -> None:
        self.forces = self.lib.auv_forces  # the mjcb_control callback (a ctypes function pointer)

    @property
    def bitwise(self) -> bool:
        """True when every transcendental function is numpy's: the native loop is the reference bit for bit."""
        return all(self.numpy_math.values())

    def math_ptr(self) -> int:
        return ctypes.addressof(self.math)


_lock = threading.Lock()
_library: NativeLibrary | None = None
_failure: str | None = None
_warned = False


def _declare(lib: ctypes.CDLL) -> None:
    lib.auv_abi.restype = _i
    lib.auv_sizeof.restype = _ll
    lib.auv_sizeof.argtypes = [_i]
    lib.auv_mjcb_control_address.restype = _p
    lib.auv_set_plant.restype = _p
    lib.auv_set_plant.argtypes = [_p]
    lib.auv_apply.restype = None
    lib.auv_apply.argtypes = [_p, _i, _p, _p, _ll]
    lib.auv_wrap.restype = None
    lib.auv_wrap.argtypes = [_p, _p, _ll]
    lib.auv_ctrl_scratch_len.restype = _ll
    lib.auv_ctrl_scratch_len.argtypes = [_i, _i, _i, _i]
    lib.auv_ctrl_step.restype = None
    lib.auv_ctrl_step.argtypes = [_p, _p, _p, _p, _p]
    lib.auv_loop_control.restype = None
    lib.auv_loop_control.argtypes = [_p, _ll]
    lib.auv_loop_finish.restype = _i
    lib.auv_loop_finish.argtypes = [_p, _ll, _p]
    lib.auv_loop_run.restype = _i
    lib.auv_loop_run.argtypes = [_p, _ll, _ll]


def _load() -> NativeLibrary:
    path = _build()
    lib = ctypes.CDLL(str(path))
    _declare(lib)
    if lib.auv_abi() != ABI:
        raise RuntimeError(f"{path.name}: ABI {lib.auv_abi()} != {ABI}")
    for i, s in enumerate(_STRUCTS):
        if lib.auv_sizeof(i) != ctypes.sizeof(s):
            raise RuntimeError(f"{path.name}: struct {s.__name__} has {lib.auv_sizeof(i)} bytes in C, "
                               f"{ctypes.sizeof(s)} in Python")
    # one libmujoco in the process: the callback slot the library sees is the bindings' one
    mj = ctypes.CDLL(str(_mujoco_library()))
    if lib.auv_mjcb_control_address() != ctypes.addressof(_p.in_dll(mj, "mjcb_control")):
        raise RuntimeError(f"{path.name} is linked to another copy of libmujoco than the Python bindings")
    math = _Math()
    used: dict[str, bool] = {}
    x = _test_vector()
    for which, name in enumerate(("sin", "cos", "tanh", "exp")):
        uf = getattr(np, name)
        loop = _numpy_loop(uf)
        slot = getattr(math, name)
        ok = False
        if loop is not None and loop[0]:
            slot.fn, slot.data = loop
            with np.errstate(all="ignore"):
                want = uf(x)
            ok = True
            for n in (1, 3, 5, 24, x.size):  # the loop is called on short runs: check lengths and tails
                for start in (0, 7):
                    xs = np.ascontiguousarray(x[start:start + n])
                    y = np.empty_like(xs)
                    lib.auv_apply(ctypes.addressof(math), which, xs.ctypes.data, y.ctypes.data, xs.size)
                    if not np.array_equal(y.view(np.uint64), want[start:start + n].view(np.uint64)):
                        ok = False
            if not ok:
                slot.fn, slot.data = None, None
        used[name] = ok
    return NativeLibrary(lib=lib, path=path, math=math, numpy_math=used)


def library() -> NativeLibrary | None:
    """The native library, or None when disabled (AUV_MUJOCO_NATIVE=0) or unavailable (warned once)."""
    global _library, _failure, _warned
    if native_mode() == "off":
        return None
    if _library is not None:
        return _library
    with _lock:
        if _library is None and _failure is None:
            try:
                _library = _load()
            except (OSError, RuntimeError, subprocess.SubprocessError, AttributeError) as e:
                _failure = f"{type(e).__name__}: {e}"
    if _library is None:
        if not _warned:
            _warned = True
            warnings.warn(f"auv_mujoco: native code unavailable ({_failure}); using the Python implementation "
                          f"(about 10x slower). Set {ENV}=0 to silence this.", RuntimeWarning, stacklevel=2)
        return None
    return _library


def info() -> dict[str, Any]:
    """What is in use: mode, library path, whether numpy's loops are used, or why native code is off."""
    lib = library()
    out: dict[str, Any] = {"mode": native_mode(), "available": lib is not None}
    if lib is not None:
        out.update(path=str(lib.path), numpy_math=dict(lib.numpy_math), bitwise=lib.bitwise)
    elif _failure is not None:
        out["reason"] = _failure
    return out


def _reset_for_tests() -> None:
    global _library, _failure, _warned
    _library, _failure, _warned = None, None, False


# ---------------------------------------------------------------------------------------------- bindings
def _ptr(a: np.ndarray | None) -> int | None:
    return None if a is None else a.ctypes.data


def _f64(a: Any) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64))


class PlantBinding:
    """The C view of a Plant: its MjData, parameters and the tau / tau_w / current buffers it owns.

    The struct points into arrays of the plant (``tau``, ``tau_w``, ``_current_buf``), which must be written in
    place, never rebound.
    """

    def __init__(self, lib: NativeLibrary, plant: Any) -> None:
        self.lib = lib
        f = plant.fleet
        n = plant.n
        self._keep = [
            np.ascontiguousarray(plant.scene.qpos_adr, dtype=np.int32),
            np.ascontiguousarray(plant.scene.dof_adr, dtype=np.int32),
            _f64(f.mass), _f64(f.rigid), _f64(f.added), _f64(f.d_lin), _f64(f.d_quad), _f64(plant._mj_mass),
        ]
        self.scratch = np.zeros(3 * n)
        s = _Plant()
        s.d = plant.data._address
        s.math = lib.math_ptr()
        s.n = n
        s.qadr, s.dadr, s.mass, s.rigid, s.added, s.d_lin, s.d_quad, s.mj_mass = (_ptr(a) for a in self._keep)
        s.tau, s.tau_w, s.current = _ptr(plant.tau), _ptr(plant.tau_w), _ptr(plant._current_buf)
        s.scratch = _ptr(self.scratch)
        self.struct = s
        self.address = ctypes.addressof(s)
        self.callback = lib.forces

    def set_current(self, on: bool) -> None:
        self.struct.has_current = int(on)

    def activate(self) -> int:
        """Serve this plant from the callback in this thread; returns the previous plant (for restore)."""
        return self.lib.lib.auv_set_plant(self.address)

    def restore(self, previous: int | None) -> None:
        self.lib.lib.auv_set_plant(previous)


_KINDS = {"PNDSC": 0, "NDSC": 1}
_ACTIVATIONS = {"sigmoid": 0, "tanh": 1, "rbf": 2}


def controller_unsupported(controller: Any) -> str | None:
    """Why the C law cannot stand in for this controller object, or None when it can."""
    from controllers import NDSC, PNDSC

    if type(controller) not in (PNDSC, NDSC):
        return f"{type(controller).__name__} has no native implementation"
    fm = controller.features
    if fm.config.activation not in _ACTIVATIONS:
        return f"activation {fm.config.activation!r} has no native implementation"
    if fm.n_inputs != 10:
        return "the native law needs the 10-input AUV network"
    return None


class ControllerBinding:
    """Runs a PNDSC/NDSC object's law in C on buffers that *are* that object's state arrays.

    After binding, the reference object's state (``W_hat``, ``_nu_hist``, ``_nu_d``, ``_nu_hat``, ``_tau_prev``,
    ``_hist_pos``) and its per-step attributes (``z1`` ... ``w_hat_dot_norm``) are the buffers the C law writes,
    so the object always shows the state of the last step, whichever implementation took it. If the numpy
    ``step``/``reset`` rebinds an attribute, :meth:`ensure` notices and copies the state back in.
    """

    STATE = ("W_hat", "_nu_hist", "_nu_d", "_nu_hat", "_tau_prev")
    OUTPUT = ("z1", "z2", "alpha", "nu_d", "nu_d_dot", "f_hat", "nu_hat", "tau", "phi", "w_hat_dot_norm")

    def __init__(self, lib: NativeLibrary, controller: Any, adjacency: np.ndarray, n_leaders: int) -> None:
        reason = controller_unsupported(controller)
        if reason:
            raise ValueError(reason)
        self.lib = lib
        self.ref = c = controller
        fm, cfg, g = c.features, c.features.config, c.gains
        m, p = c.n_followers, fm.n_features
        a = np.asarray(adjacency, dtype=float)
        rows, cols = np.nonzero(a)  # row-major: neighbours of each row in ascending node order (numpy's sum order)
        nb_ptr = np.zeros(m + 1, dtype=np.int32)
        np.add.at(nb_ptr, rows + 1, 1)
        self._keep = [
            np.cumsum(nb_ptr).astype(np.int32), cols.astype(np.int32), _f64(a[rows, cols]),
            _f64(a.sum(axis=1)),  # d_i exactly as virtual_control computes it
            _f64(c._k1), _f64(c._k2), _f64(c._kappa + c._k2), _f64(c.M_bar), _f64(fm.input_scale),
            _f64(fm.V if fm.V is not None else np.zeros((fm.n_inputs, cfg.n_hidden))),
            _f64(fm.centres if fm.centres is not None else np.zeros((cfg.n_hidden, fm.n_inputs - 1))),
        ]
        if fm.n_inputs - 1 > 64:
            raise ValueError("too many network inputs for the native law")
        self.buffers: dict[str, np.ndarray] = {
            "W_hat": np.zeros((m, p, 3)), "_nu_hist": np.zeros((c.n_delay + 1, m, 3)), "_nu_d": np.zeros((m, 3)),
            "_nu_hat": np.zeros((m, 3)), "_tau_prev": np.zeros((m, 3)),
        }
        for name in self.OUTPUT:
            shape = {"phi": (m, p), "w_hat_dot_norm": (m,)}.get(name, (m, 3))
            self.buffers[name] = np.full(shape, np.nan)
        self.hist_pos = np.zeros(1, dtype=np.int64)
        self.scratch = np.zeros(lib.lib.auv_ctrl_scratch_len(m, n_leaders, fm.n_inputs, cfg.n_hidden))
        s = _Ctrl()
        s.math = lib.math_ptr()
        s.m, s.n_leaders, s.n_in, s.n_hidden, s.n_feat = m, n_leaders, fm.n_inputs, cfg.n_hidden, p
        s.activation = _ACTIVATIONS[cfg.activation]
        s.kind = _KINDS[type(c).__name__]
        s.n_delay = c.n_delay
        (s.nb_ptr, s.nb_idx, s.nb_w, s.deg, s.k1, s.k2, s.kappa_k2, s.M_bar, s.in_scale, s.V,
         s.centres) = (_ptr(x) for x in self._keep)
        s.Gamma, s.k_W, s.gamma_s, s.dt = float(g.Gamma), float(g.k_W), float(g.gamma_s), float(c.dt_s)
        s.bias, s.half_a, s.rbf_den = float(cfg.bias), 0.5 * cfg.sigmoid_a, 2.0 * cfg.rbf_width**2
        b = self.buffers
        s.W_hat, s.nu_hist, s.hist_pos = _ptr(b["W_hat"]), _ptr(b["_nu_hist"]), _ptr(self.hist_pos)
        s.nu_d_state, s.nu_hat_state, s.tau_prev = _ptr(b["_nu_d"]), _ptr(b["_nu_hat"]), _ptr(b["_tau_prev"])
        s.z1, s.z2, s.alpha, s.nu_d, s.nu_d_dot = (_ptr(b[n]) for n in ("z1", "z2", "alpha", "nu_d", "nu_d_dot"))
        s.f_hat, s.nu_hat, s.tau, s.phi = (_ptr(b[n]) for n in ("f_hat", "nu_hat", "tau", "phi"))
        s.wdot_norm, s.scratch = _ptr(b["w_hat_dot_norm"]), _ptr(self.scratch)
        self.struct = s
        self.address = ctypes.addressof(s)
        self.load()

    def load(self) -> None:
        """Copy the reference object's state into the buffers and make them its attributes."""
        c = self.ref
        for name, buf in self.buffers.items():
            buf[...] = getattr(c, name)
            setattr(c, name, buf)
        self.hist_pos[0] = c._hist_pos

    def ensure(self) -> None:
        """Before a native step: reload if the numpy implementation has replaced any state array."""
        c, b = self.ref, self.buffers
        if not c._ready:
            raise RuntimeError(f"{type(c).__name__}.step() called before reset()")
        if (c.W_hat is not b["W_hat"] or c._nu_hist is not b["_nu_hist"] or c._nu_d is not b["_nu_d"]
                or c._nu_hat is not b["_nu_hat"] or c._tau_prev is not b["_tau_prev"]
                or c._hist_pos != self.hist_pos[0]):
            self.load()

    def done(self) -> None:
        """After a native step."""
        self.ref._hist_pos = int(self.hist_pos[0])

    def step(self, eta: np.ndarray, nu: np.ndarray, leader_phi: np.ndarray, leader_phi_dot: np.ndarray) -> np.ndarray:
        """The reference's ``step(eta, nu, Messages(adjacency, eta, nu, phi, phi_dot))``, in C: tau (M, 3)."""
        self.ensure()
        eta, nu = _f64(eta), _f64(nu)
        lp, lpd = _f64(leader_phi).reshape(-1, 3), _f64(leader_phi_dot).reshape(-1, 3)
        self.lib.lib.auv_ctrl_step(self.address, _ptr(eta), _ptr(nu), _ptr(lp), _ptr(lpd))
        self.done()
        return self.buffers["tau"].copy()


class LoopBinding:
    """The C loop around a started ClosedLoop: plant, law, leaders' table, disturbance block and recorder."""

    def __init__(self, lib: NativeLibrary, loop: Any, *, max_block: int) -> None:
        plant = loop.plant
        if plant._native is None:
            raise ValueError("the plant has no native binding")
        sc = loop.scenario
        m, nl = plant.n, len(sc.leaders)
        self.lib = lib
        self.ctrl = ControllerBinding(lib, loop.controller, loop.graph.adjacency, nl)
        self.plant = plant._native
        self.max_block = int(max_block)
        self.tau_w_seq = np.zeros((self.max_block, m, 3))
        self.current_seq = np.zeros((self.max_block, 3)) if loop.current is not None else None
        self.eta, self.nu, self.tau_law, self.tau_applied = (np.zeros((m, 3)) for _ in range(4))
        self.scratch = np.zeros(3 * m)
        phi = _f64(loop.phi_all) if nl else np.zeros((loop.n_steps, 0, 3))
        phid = _f64(loop.phi_dot_all) if nl else np.zeros((loop.n_steps, 0, 3))
        self._keep = [phi, phid, _f64(loop.t_grid), _f64(loop.mass_nominal),
                      np.ascontiguousarray(plant.scene.leader_mocap, dtype=np.int32).reshape(-1)]
        rec = loop.recorder.arrays
        for name in _RECORDED:
            a = rec[name]
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError(f"recorder array {name} is not contiguous float64")
        s = _Loop()
        s.m, s.d = plant.model._address, plant.data._address
        s.plant, s.ctrl, s.math = self.plant.address, self.ctrl.address, lib.math_ptr()
        s.n, s.n_leaders, s.substeps, s.every = m, nl, sc.simulation.substeps, loop.recorder.every
        s.phi_all, s.phi_dot_all, s.t_grid, s.mass_nominal, s.mocap = (_ptr(a) for a in self._keep)
        s.tau_w_seq, s.current_seq = _ptr(self.tau_w_seq), _ptr(self.current_seq)
        for cname, name in zip(("t", "eta", "nu", "tau", "tau_w", "f", "f_hat", "z1", "z2", "nu_d", "nu_hat",
                                "wnorm", "leaders_eta", "leaders_eta_dot", "current"), _RECORDED, strict=True):
            setattr(s, f"r_{cname}", _ptr(rec[name]))
        self._rec = rec  # keep the recorder's arrays alive
        s.rec_count = loop.recorder.count
        s.eta, s.nu, s.tau_law, s.scratch = _ptr(self.eta), _ptr(self.nu), _ptr(self.tau_law), _ptr(self.scratch)
        s.k_done = loop.k
        self.struct = s
        self.address = ctypes.addressof(s)

    # thin wrappers (the caller installs the callback)
    def control(self, k: int) -> None:
        self.ctrl.ensure()
        self.lib.lib.auv_loop_control(self.address, k)
        self.ctrl.done()

    def finish(self, k: int, tau: np.ndarray) -> int:
        return self.lib.lib.auv_loop_finish(self.address, k, _ptr(tau))

    def run(self, k0: int, k1: int) -> int:
        self.ctrl.ensure()
        try:
            return self.lib.lib.auv_loop_run(self.address, k0, k1)
        finally:
            self.ctrl.done()

    def timings(self) -> dict[str, float]:
        s = self.struct
        return {"controller": s.t_control, "recording": s.t_record, "plant": s.t_step}
