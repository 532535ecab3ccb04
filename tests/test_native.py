"""The native (C) hot path against the Python/numpy reference it transcribes (auv_mujoco/native/).

The native tests take the ``native_lib`` fixture (tests/conftest.py): with CI=true a native core that cannot be
loaded fails them; elsewhere they are skipped, loudly (a report-header line, the -ra reason and a summary line).

Tolerances: when numpy's own float64 loops back the C code's sin/cos/tanh/exp (checked at load time,
``NativeLibrary.bitwise``) every comparison is exact, bit for bit. With libm instead, tanh/exp differ from
numpy's by at most 1 ulp; the closed loop contracts such round-off (measured: 6e-16 m on eta over 5 s of the
paper scenario), so the loop is held to 1e-9 m on positions and 1e-9 (relative to the peak) on commands,
and one evaluation of the forces to 1e-12 relative.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from cffi import FFI
from conftest import IN_CI

from auv_mujoco import native
from auv_mujoco.errors import DivergenceError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.native import _build
from auv_mujoco.plant.fleet import Plant
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.disturbances import GaussMarkov
from controllers import NDSC, PNDSC, Gains, Messages, NeuralConfig

SOURCE_DIR = Path(__file__).resolve().parents[1] / "auv_mujoco" / "native"
"""The checkout's C sources (the tested copy may be an installed wheel, which has none)."""
HEADER, C_SOURCE, NUMPY_SOURCE = (SOURCE_DIR / n for n in ("auv_native.h", "auv_native.c", "numpy_loops.c"))

LIB: native.NativeLibrary | None = None
BITWISE = False


@pytest.fixture
def lib(native_lib):
    """The native core (failing in CI, skipped loudly elsewhere when it cannot be loaded)."""
    global LIB, BITWISE
    LIB, BITWISE = native_lib, native_lib.bitwise
    return native_lib


needs_native = pytest.mark.usefixtures("lib")


def assert_same(a: np.ndarray, b: np.ndarray, *, rtol: float = 1e-12, what: str = "") -> None:
    """Bit for bit when the native library uses numpy's loops, else within rtol of the peak."""
    if BITWISE:
        assert np.array_equal(a, b, equal_nan=True), f"{what}: max diff {np.nanmax(np.abs(a - b))}"
    else:
        scale = max(1.0, float(np.nanmax(np.abs(b))))
        np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale, err_msg=what)


def run_arrays(scenario, mode: str) -> tuple[dict[str, np.ndarray], str]:
    with native.override(mode):
        loop = ClosedLoop(scenario)
        result = loop.run()
    assert result.status == "ok", result.error
    return result.arrays, loop.native


@pytest.fixture(scope="module")
def paper5():
    return load_scenario("paper").with_overrides(duration_s=5.0)


# ------------------------------------------------------------------------------------------- library
def test_modes_follow_the_environment_variable(monkeypatch):
    for value, mode in (("0", "off"), ("off", "off"), ("false", "off"), ("forces", "forces"), ("1", "all"),
                        ("", "all")):
        monkeypatch.setenv(native.ENV, value)
        assert native.native_mode() == mode
    monkeypatch.delenv(native.ENV)
    assert native.native_mode() == "all"
    with native.override("off"):
        assert native.native_mode() == "off"
    with pytest.raises(ValueError, match="native mode"), native.override("fast"):
        pass


@needs_native
def test_numpy_loops_are_read_from_the_ufuncs(lib):
    for uf in (np.sin, np.cos, np.tanh, np.exp):
        loop = native.numpy_loop(lib.ffi, lib.lib, uf)
        assert loop is not None and loop.fn != lib.ffi.NULL
    assert native.numpy_loop(lib.ffi, lib.lib, np.add) is None  # binary: refused
    assert lib.bitwise  # every one reproduces numpy bit for bit here


@needs_native
def test_native_wrap_angle_equals_the_numpy_wrap_bit_for_bit(lib):
    """auv_wrap is the C law's wrap_angle (the yaw differences of eq. 58): every element of a vector with the
    awkward cases (multiples of pi, -pi -> pi, +-0, huge and tiny angles) equals controllers' numpy wrap_angle."""
    from controllers.dsc import wrap_angle

    rng = np.random.default_rng(5)
    x = np.concatenate([
        [0.0, -0.0, math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 2 * math.pi, 1e-300, -1e-300, 1e15, -1e15,
         math.nextafter(math.pi, 4.0), math.nextafter(-math.pi, -4.0)],
        rng.uniform(-50.0, 50.0, 4000), rng.normal(0.0, 1e-3, 500),
    ])
    y = np.empty_like(x)
    lib.lib.auv_wrap(lib.ffi.cast("const double *", x.ctypes.data), lib.ffi.cast("double *", y.ctypes.data),
                     x.size)
    assert np.array_equal(y.view(np.uint64), wrap_angle(x).view(np.uint64))


# ------------------------------------------------------------------------------------------- forces
def _random_plant(mode: str, n: int = 4, *, current=None, seed: int = 3) -> Plant:
    with native.override(mode):
        plant = Plant(build_scene([f"A{i}" for i in range(n)], ["L1"]), [VehicleParams()] * n)
    rng = np.random.default_rng(seed)
    plant.reset(rng.uniform(-5, 5, (n, 3)) * [1, 1, 3], rng.uniform(-1, 1, (n, 3)), np.zeros((1, 3)))
    plant.set_current(current)
    return plant


@needs_native
@pytest.mark.parametrize("current", [None, np.array([0.3, -0.2, 0.0]),
                                     np.array([[0.3, -0.2, 0.0], [-0.1, 0.4, 0.0], [0.0, 0.0, 0.0], [0.25, 0.05, 0.0]])])
def test_native_forces_equal_the_python_callback(current):
    """One evaluation at a random state, then 4000 RK4 steps with piecewise-constant random inputs."""
    nat, ref = _random_plant("all", current=current), _random_plant("off", current=current)
    assert nat.native and not ref.native
    rng = np.random.default_rng(5)
    tau, tau_w = rng.uniform(-300, 300, (4, 3)), rng.normal(0, 30, (4, 3))
    nat.set_inputs(tau, tau_w)
    ref.set_inputs(tau, tau_w)
    with nat.callback_installed():
        mujoco.mj_forward(nat.model, nat.data)
    ref.reference_forces(ref.model, ref.data)
    assert np.abs(nat.data.xfrc_applied).max() > 10  # non-trivial forces
    assert_same(nat.data.xfrc_applied.copy(), ref.data.xfrc_applied.copy(), what="xfrc_applied")
    assert not nat.data.qfrc_applied.any() and not ref.data.qfrc_applied.any()  # the wrench is in xfrc_applied
    traj = {}
    for name, plant in (("native", nat), ("python", ref)):
        r = np.random.default_rng(9)
        out = []
        for k in range(4000):
            if k % 400 == 0:
                tau, tau_w = r.uniform([-100, -60, -20], [300, 60, 20], (4, 3)), r.normal(0, [30, 30, 8], (4, 3))
            plant.step(tau, tau_w)
            out.append(plant.data.qpos.copy())
        traj[name] = np.array(out)
    assert np.abs(traj["native"][-1] - traj["native"][0]).max() > 1.0  # it moved
    assert_same(traj["native"], traj["python"], what="qpos")


@needs_native
def test_callback_leaves_other_mjdata_alone():
    """mjcb_control is process-global: the native callback only serves the MjData of its active plant."""
    plant = _random_plant("all")
    plant.set_inputs(np.full((4, 3), 100.0), np.zeros((4, 3)))
    other = mujoco.MjData(plant.model)
    with plant.callback_installed():
        mujoco.mj_forward(plant.model, other)
    assert not other.xfrc_applied.any() and not other.qfrc_applied.any()


# ------------------------------------------------------------------------------------------- law
def _law_inputs(m: int, n_leaders: int, rng: np.random.Generator):
    a = (rng.random((m, m + n_leaders)) < 0.4) * rng.uniform(0.5, 2.0, (m, m + n_leaders))
    a[np.arange(m), np.arange(m)] = 0.0
    a[np.arange(m), m + rng.integers(0, n_leaders, m)] = rng.uniform(0.5, 2.0, m)  # every follower hears one
    return a


@needs_native
@pytest.mark.parametrize("cls", [PNDSC, NDSC])
@pytest.mark.parametrize("activation,t_d", [("sigmoid", 0.05), ("tanh", 0.0), ("rbf", 0.01)])
def test_native_law_equals_the_numpy_law(cls, activation, t_d):
    """300 steps of a 7-follower law on random (weighted, cyclic) graphs and states: every output and state."""
    rng = np.random.default_rng(11)
    m, nl, dt = 7, 3, 1e-3
    a = _law_inputs(m, nl, rng)
    kw = {"gains": Gains(), "neural": NeuralConfig(activation=activation, t_d_s=t_d, n_hidden=20),
          "M_bar": [200.0, 250.0, 80.0], "dt_s": dt, "n_followers": m}
    ref, fast = cls(**kw), cls(**kw)
    eta = rng.uniform(-5, 5, (m, 3)) * [1, 1, 2]
    nu = rng.uniform(-1, 1, (m, 3))
    phi, phid = rng.uniform(-5, 5, (nl, 3)) * [1, 1, 2], rng.uniform(-1, 1, (nl, 3))
    for c in (ref, fast):
        c.reset(eta, nu, Messages(a, eta, nu, phi, phid))
    binding = native.ControllerBinding(LIB, fast, a, nl)
    for k in range(300):
        eta = eta + 0.01 * rng.normal(size=eta.shape)
        eta[:, 2] += 0.5 * (k % 7 == 0) * math.pi  # headings wander past +-pi
        nu = nu + 0.05 * rng.normal(size=nu.shape)
        tau_ref = ref.step(eta, nu, Messages(a, eta, nu, phi, phid))
        tau_fast = binding.step(eta, nu, phi, phid)
        assert_same(tau_fast, tau_ref, what=f"tau at step {k}")
    for name in ("z1", "z2", "alpha", "nu_d", "nu_d_dot", "f_hat", "nu_hat", "tau", "phi", "w_hat_dot_norm"):
        assert_same(getattr(fast.outputs, name), getattr(ref.outputs, name), what=name)
    for name in ("W_hat", "nu_hist", "hist_pos", "nu_d", "nu_hat", "tau_prev"):
        assert_same(getattr(fast.state, name), getattr(ref.state, name), what=f"state.{name}")
    assert np.abs(ref.W_hat).max() > 0  # the weights learnt something


@needs_native
def test_numpy_and_native_steps_can_be_mixed():
    """The bound object shows the native state; a numpy step in between is picked up by the next native one
    (both advance the controller's own DSCState in place: the binding holds no copy of it)."""
    rng = np.random.default_rng(2)
    m, nl = 4, 2
    a = _law_inputs(m, nl, rng)
    kw = {"gains": Gains(), "neural": NeuralConfig(), "M_bar": [200.0, 250.0, 80.0], "dt_s": 1e-3,
          "n_followers": m}
    ref, mixed = PNDSC(**kw), PNDSC(**kw)
    eta, nu = rng.uniform(-3, 3, (m, 3)), rng.uniform(-1, 1, (m, 3))
    phi, phid = rng.uniform(-3, 3, (nl, 3)), rng.uniform(-1, 1, (nl, 3))
    for c in (ref, mixed):
        c.reset(eta, nu, Messages(a, eta, nu, phi, phid))
    binding = native.ControllerBinding(LIB, mixed, a, nl)
    for k in range(120):
        nu = nu + 0.05 * rng.normal(size=nu.shape)
        msg = Messages(a, eta, nu, phi, phid)
        want = ref.step(eta, nu, msg)
        got = mixed.step(eta, nu, msg) if (k // 10) % 2 else binding.step(eta, nu, phi, phid)
        assert_same(got, want, what=f"step {k}")
    assert_same(mixed.W_hat, ref.W_hat, what="W_hat")


# ------------------------------------------------------------------------------------------- loop
@needs_native
@pytest.mark.slow
def test_native_loop_reproduces_the_reference_loop(paper5):
    """Paper scenario, 5 s: native loop, forces-only and Python reference give the same recorded arrays."""
    ref, what_ref = run_arrays(paper5, "off")
    for mode, expected in (("all", "loop"), ("forces", "forces")):
        got, what = run_arrays(paper5, mode)
        assert (what, what_ref) == (expected, "none")
        assert set(got) == set(ref)
        for key in ref:
            assert got[key].shape == ref[key].shape, key
            assert_same(got[key], ref[key], rtol=1e-9, what=f"{mode}: {key}")
    assert np.isfinite(ref["eta"]).all() and len(ref["t_s"]) == 5000


@needs_native
def test_native_loop_with_libm_stays_within_the_stated_tolerance(paper5, monkeypatch):
    """Without numpy's loops (libm tanh/exp/sin/cos, 1-ulp differences) the loop stays within 1e-9 m."""
    ref, _ = run_arrays(replace(paper5, simulation=replace(paper5.simulation, duration_s=2.0)), "off")
    saved = {name: getattr(LIB.math, name).fn for name in native.loader.MATH_FUNCTIONS}
    try:
        for name in saved:
            getattr(LIB.math, name).fn = LIB.ffi.NULL
        got, what = run_arrays(replace(paper5, simulation=replace(paper5.simulation, duration_s=2.0)), "all")
    finally:
        for name, fn in saved.items():
            getattr(LIB.math, name).fn = fn
    assert what == "loop"
    assert np.abs(got["eta"] - ref["eta"]).max() < 1e-9
    assert np.abs(got["tau"] - ref["tau"]).max() < 1e-9 * np.abs(ref["tau"]).max()


@needs_native
def test_step_by_step_equals_run_and_tau_fn_acts(paper5):
    """step() (two C calls, a hook in between) and run() (blocks) are the same loop; tau_fn changes it."""
    sc = replace(paper5, simulation=replace(paper5.simulation, duration_s=1.0))
    ran, _ = run_arrays(sc, "all")
    loop = ClosedLoop(sc)
    loop.start()
    seen = []

    def hook(tau, eta, nu):
        seen.append((tau.shape, eta.shape, nu.shape))
        return tau + 0.0

    while not loop.done:
        loop.step(hook)
    stepped = loop.result().arrays
    assert len(seen) == loop.n_steps and seen[0] == ((5, 3),) * 3
    for key in ran:
        assert np.array_equal(stepped[key], ran[key], equal_nan=True), key
    loop.start()
    for _ in range(200):
        loop.step(lambda tau, eta, nu: tau * 0.5)
    half = loop.result().arrays
    assert not np.array_equal(half["eta"], ran["eta"][:200])
    np.testing.assert_array_equal(half["tau"][:1], ran["tau"][:1] * 0.5)  # the applied command is recorded


@needs_native
def test_runs_are_deterministic_and_restartable(paper5):
    sc = replace(paper5, simulation=replace(paper5.simulation, duration_s=1.0))
    loop = ClosedLoop(sc)
    a = loop.run().arrays
    b = loop.run().arrays  # start() resets everything
    c, _ = run_arrays(sc, "all")
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True) and np.array_equal(a[key], c[key], equal_nan=True)


@pytest.mark.filterwarnings("ignore:overflow:RuntimeWarning", "ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("mode", ["all", "off"])
def test_divergence_is_reported_the_same_way(paper5, mode):
    """A non-finite command (via tau_fn) and an exploding plant are reported as in the reference loop."""
    sc = replace(paper5, simulation=replace(paper5.simulation, duration_s=0.2))
    with native.override(mode):
        loop = ClosedLoop(sc)
    loop.start()
    for _ in range(10):
        loop.step()

    def nan_for_f3(tau, eta, nu):
        tau[2, 0] = np.nan
        return tau

    with pytest.raises(DivergenceError, match=r"t = 0\.010 s: the command of F3 is not finite") as e:
        loop.step(nan_for_f3)
    assert e.value.vehicle == "F3" and loop.k == 10 and loop.recorder.count == 10
    with pytest.raises(DivergenceError, match=r"t = 0\.010 s: vehicle F2 .*exploding state") as e:
        loop.step(lambda tau, eta, nu: np.where(np.arange(5)[:, None] == 1, 1e300, tau))
    assert e.value.vehicle == "F2" and loop.recorder.count == 11


def test_disturbance_blocks_equal_step_by_step_draws():
    names = ["F1", "F2", "F3"]
    params = [DisturbanceParams(), DisturbanceParams(sigma=(1.0, 2.0, 3.0)), DisturbanceParams(enabled=False)]
    one = GaussMarkov(names, params, dt_s=1e-3, seed=4, block=64)
    bulk = GaussMarkov(names, params, dt_s=1e-3, seed=4, block=64)
    want = np.array([one.advance() for _ in range(300)])
    got = np.empty_like(want)
    i = 0
    for n in (1, 5, 63, 64, 100, 67):  # crosses block boundaries at odd places
        bulk.take(n, out=got[i:i + n])
        i += n
    assert np.array_equal(got, want)
    assert np.array_equal(bulk.value, one.value) and np.array_equal(bulk.advance(), one.advance())


# ------------------------------------------------------------------------------------------- fallback
def test_environment_variable_selects_the_python_reference(monkeypatch, paper5):
    monkeypatch.setenv(native.ENV, "0")
    loop = ClosedLoop(replace(paper5, simulation=replace(paper5.simulation, duration_s=0.3)))
    assert loop.native == "none" and not loop.plant.native
    result = loop.run()
    assert result.status == "ok" and np.isfinite(result.arrays["eta"]).all()


@pytest.fixture
def fresh_loader():
    """The loader forgets what it loaded before and after the test (which simulates a broken installation)."""
    native.forget()
    yield
    native.forget()


def _fallback_runs_the_reference_with_one_warning(sc, match: str) -> None:
    with pytest.warns(RuntimeWarning, match=match):
        loop = ClosedLoop(sc)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # only once
        again = ClosedLoop(sc)
    assert loop.native == again.native == "none" and not loop.plant.native
    assert native.info()["available"] is False and re.search(match, "native core unavailable (" +
                                                            native.info()["reason"])
    fallback = loop.run().arrays
    ref, _ = run_arrays(sc, "off")
    for key in ref:
        assert np.array_equal(fallback[key], ref[key], equal_nan=True), key


def test_without_the_extension_the_python_path_runs_with_one_warning(monkeypatch, fresh_loader, paper5):
    """As on a platform that had no compiler at install: the extension module is absent."""
    monkeypatch.setenv(native.ENV, "1")
    monkeypatch.setattr(native.loader, "EXTENSION", "auv_mujoco.native._not_built")
    sc = replace(paper5, simulation=replace(paper5.simulation, duration_s=0.3))
    _fallback_runs_the_reference_with_one_warning(sc, r"native core unavailable \(the native core was not built at "
                                                      r"install")


@needs_native
def test_a_build_for_other_mujoco_headers_is_refused_once(monkeypatch, fresh_loader, paper5):
    """mjData's layout is the headers': a core built for another MuJoCo says so and the reference runs."""
    monkeypatch.setenv(native.ENV, "1")
    real = mujoco.mj_version()
    monkeypatch.setattr(native.loader.mujoco, "mj_version", lambda: real + 1)
    sc = replace(paper5, simulation=replace(paper5.simulation, duration_s=0.3))

    def text(v: int) -> str:  # mjVERSION_HEADER is major * 1e6 + minor * 1e3 + patch
        return f"{v // 1000000}.{v // 1000 % 1000}.{v % 1000}"

    # both versions, read at run time: the headers' (the real one) and the library's (one patch release on)
    _fallback_runs_the_reference_with_one_warning(
        sc, rf"built with the headers of MuJoCo {re.escape(text(real))} \(mjVERSION_HEADER = {real}\), but the "
            rf"library loaded is MuJoCo {re.escape(text(real + 1))} \(mj_version\(\) = {real + 1}, from the "
            rf"Python package mujoco {re.escape(mujoco.__version__)}\).*--no-build-isolation")


@needs_native
def test_a_stale_in_tree_build_is_refused(monkeypatch, fresh_loader, tmp_path, paper5):
    """In a checkout the extension must come from the C sources beside it (else `pip install -e .` is due)."""
    header, edited, loops = tmp_path / "auv_native.h", tmp_path / "auv_native.c", tmp_path / "numpy_loops.c"
    header.write_bytes(HEADER.read_bytes())
    loops.write_bytes(NUMPY_SOURCE.read_bytes())
    edited.write_text(C_SOURCE.read_text() + "\n/* edited */\n")
    monkeypatch.setattr(native.loader, "SOURCES", (header, edited, loops))
    monkeypatch.setenv(native.ENV, "1")
    sc = replace(paper5, simulation=replace(paper5.simulation, duration_s=0.3))
    _fallback_runs_the_reference_with_one_warning(sc, r"stale build.*pip install -e \.")


# ------------------------------------------------------------------------------------------- one declaration
def _declared_structs() -> dict[str, list[tuple[str, str]]]:
    """Every struct of auv_native.h as cffi parses the header text now: name -> [(field, C type)] in order."""
    ffi = FFI()
    ffi.cdef(_build.MUJOCO_TYPES + _build.cdef_text(HEADER.read_text()))
    out = {}
    for name in ffi.list_types()[0]:
        t = ffi.typeof(name)
        if t.kind == "struct" and t.fields is not None:  # mjModel, mjData stay opaque
            out[name] = [(f, _cname(ft.type)) for f, ft in t.fields]
    return out


def _cname(t) -> str:
    """A field's C type, with MuJoCo's opaque structs under their typedef names (as either ffi spells them)."""
    return t.cname.replace("struct mjModel_", "mjModel").replace("struct mjData_", "mjData")


@needs_native
def test_the_extension_is_built_from_the_header_field_by_field(lib):
    """The compiled module's structs are the header's (names, order, types); offsets are the compiler's."""
    declared = _declared_structs()
    assert set(declared) == {"auv_func", "auv_math", "auv_thrusters", "auv_plant", "auv_ctrl", "auv_channel",
                             "auv_grid", "auv_loop"}
    for name, fields in declared.items():
        compiled = lib.ffi.typeof(name).fields
        assert [(f, _cname(ft.type)) for f, ft in compiled] == fields, name
        offsets = [ft.offset for _, ft in compiled]
        assert offsets == sorted(offsets) and len(set(offsets)) == len(offsets), name  # the compiler's layout
        assert lib.ffi.sizeof(name) >= offsets[-1] + lib.ffi.sizeof(compiled[-1][1].type), name


@needs_native
def test_every_struct_field_is_filled_by_name_by_its_binding(lib, paper5):
    """For each struct the bindings fill: fields given + fields only C writes = all fields, exactly."""
    from auv_mujoco.native.bindings import FILLED, OUTPUT_FIELDS

    FILLED.clear()
    loop = ClosedLoop(replace(paper5, simulation=replace(paper5.simulation, duration_s=0.05)))
    loop.start()
    assert loop.native == "loop"
    assert set(FILLED) == {"auv_plant", "auv_ctrl", "auv_loop"}
    from auv_mujoco.world.network_params import ChannelParams, NetworkSpec

    lossy = NetworkSpec(channel=ChannelParams(broadcast_period_s=0.01))
    loop = ClosedLoop(replace(paper5, network=lossy, simulation=replace(paper5.simulation, duration_s=0.05)))
    loop.start()
    assert loop.native == "loop" and "auv_channel" in FILLED
    for name, given in FILLED.items():
        fields = {f for f, _ in lib.ffi.typeof(name).fields}
        assert given | OUTPUT_FIELDS[name] == fields, name
        assert not given & OUTPUT_FIELDS[name], name
    members = {f for f, _ in lib.ffi.typeof("auv_math").fields}  # filled by the loader, by name
    assert members == set(native.loader.MATH_FUNCTIONS)
    assert {f for f, _ in lib.ffi.typeof("auv_func").fields} == {"fn", "data"}


@needs_native
def test_a_binding_that_disagrees_with_the_header_is_refused(lib):
    from auv_mujoco.native.bindings import fill_struct

    keep: list = []
    full = {f: 0 for f, _ in lib.ffi.typeof("auv_func").fields}
    fill_struct(lib.ffi, "auv_func", {"fn": lib.ffi.NULL, "data": lib.ffi.NULL}, keep)
    with pytest.raises(RuntimeError, match=r"not filled: \['data'\]"):
        fill_struct(lib.ffi, "auv_func", {"fn": lib.ffi.NULL}, keep)
    with pytest.raises(RuntimeError, match=r"unknown: \['extra'\]"):
        fill_struct(lib.ffi, "auv_func", {**full, "extra": 1}, keep)
    values = {f: None for f, _ in lib.ffi.typeof("auv_plant").fields if f not in ("forces_s", "n_calls")}
    values.update(n=1, profile=0, has_current=0, tau=np.zeros((1, 3), dtype=np.float32))
    with pytest.raises(RuntimeError, match=r"auv_plant\.tau \(double \*\) cannot point into a contiguous float32"):
        fill_struct(lib.ffi, "auv_plant", values, keep)
    values["tau"] = np.zeros((3, 3))[:, 0]
    with pytest.raises(RuntimeError, match="strided float64"):
        fill_struct(lib.ffi, "auv_plant", values, keep)


@needs_native
def test_the_extension_lives_in_the_package_and_uses_the_bindings_libmujoco(lib):
    assert lib.path.parent == Path(native.__file__).resolve().parent
    assert lib.path.name.startswith("_core.") and lib.path.suffix in (".so", ".pyd", ".dylib")
    assert lib.mujoco_header_version == mujoco.mj_version()
    assert lib.mujoco.library.parent == Path(mujoco.__file__).resolve().parent
    info = native.info()
    assert info["available"] and info["path"] == str(lib.path) and info["mujoco_headers"] == native.loader._version_text(mujoco.mj_version())


# ------------------------------------------------------------------------------------------- no planted code
OLD_FLAGS = ("-O2", "-shared", "-fPIC", "-std=gnu11", "-ffp-contract=off", "-fno-fast-math")
PLANT_C = r"""
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void planted(void) {
  FILE *f = fopen(getenv("AUV_PLANT_MARKER"), "a");
  if (f) { fputs("planted library loaded\n", f); fclose(f); }
}
int auv_abi(void) { return 1; }
"""
PROBE = r"""
import os, sys
from pathlib import Path
from auv_mujoco import native
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.loop.closed_loop import ClosedLoop
loop = ClosedLoop(load_scenario("paper").with_overrides(duration_s=0.2))
r = loop.run()
roots = [Path(p).resolve() for p in sys.argv[1:]]
mapped = sorted({line.split()[-1] for line in open("/proc/self/maps") if ".so" in line})
bad = [m for m in mapped if any(Path(m).resolve().is_relative_to(root) for root in roots)]
print(r.status, loop.native, native.info().get("path"), bad)
"""


def _old_cache_key(cc: str) -> str:
    """The file name key the removed run-time compiler used (hash of source, MuJoCo, compiler, flags)."""
    import hashlib
    import platform

    pkg = Path(mujoco.__file__).parent
    lib = (sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib")))[-1]
    h = hashlib.sha256()
    h.update(C_SOURCE.read_bytes())
    for part in (mujoco.__version__, str(lib), cc, " ".join(OLD_FLAGS), platform.machine(), sys.platform, "1"):
        h.update(b"\0" + part.encode())
    return h.hexdigest()[:16]


@needs_native
def test_no_library_is_ever_loaded_from_a_cache_temp_or_home_folder(tmp_path):
    """A library with a constructor that writes a marker, planted at every path the old run-time compiler
    searched (~/.cache/auv-mujoco, $XDG_CACHE_HOME/auv-mujoco, $AUV_MUJOCO_CACHE, $TMPDIR/auv-mujoco-<uid>),
    under the old names: a native run never loads it, and maps no shared library from those folders."""
    cc = shutil.which(os.environ.get("CC") or "cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.fail("CI=true: this test needs a C compiler to build the planted library") if IN_CI else \
            pytest.skip("NATIVE CORE NOT TESTED: no C compiler to build the planted library")
    home, xdg, cache, tmp = (tmp_path / d for d in ("home", "xdg", "cache", "tmp"))
    marker = tmp_path / "marker.txt"
    src = tmp_path / "planted.c"
    src.write_text(PLANT_C)
    planted = tmp_path / "planted.so"
    subprocess.run([cc, "-shared", "-fPIC", str(src), "-o", str(planted)], check=True)
    uid = os.getuid()
    names = {f"auv_native-{_old_cache_key(cc)}.so", f"auv_native-{_old_cache_key('/usr/bin/cc')}.so",
             "auv_native.so", "_core.abi3.so", "libmujoco.so"}
    folders = [home / ".cache" / "auv-mujoco", xdg / "auv-mujoco", cache, tmp / f"auv-mujoco-{uid}", home, tmp]
    for folder in folders:
        folder.mkdir(parents=True, exist_ok=True)
        for name in names:
            shutil.copy(planted, folder / name)
    env = {**os.environ, "HOME": str(home), "XDG_CACHE_HOME": str(xdg), "AUV_MUJOCO_CACHE": str(cache),
           "TMPDIR": str(tmp), "AUV_PLANT_MARKER": str(marker), "AUV_MUJOCO_NATIVE": "1", "MUJOCO_GL": "disable"}
    # the planted library does what the report says when something loads it (so the check below can fail)
    subprocess.run([sys.executable, "-c", f"import ctypes; ctypes.CDLL({str(folders[0] / next(iter(names)))!r})"],
                   env=env, check=True)
    assert marker.read_text() == "planted library loaded\n"
    marker.unlink()
    out = subprocess.run([sys.executable, "-c", PROBE, str(home), str(xdg), str(cache), str(tmp)], env=env,
                         capture_output=True, text=True, cwd=tmp_path, check=False)
    assert out.returncode == 0, out.stderr
    status, what, path, bad = out.stdout.split(" ", 3)
    assert (status, what) == ("ok", "loop"), out.stdout
    assert path == str(Path(native.__file__).resolve().parent / Path(path).name), out.stdout
    assert bad.strip() == "[]", out.stdout
    assert not marker.exists(), "a planted library was loaded"
    for folder in (home, xdg, cache, tmp):  # and nothing was written there either
        new = {p for p in folder.rglob("*") if p.is_file() and p.name not in names}
        assert not new, new


@needs_native
@pytest.mark.parametrize("name", ["current", "large", "paper_thrusters"])
def test_other_shipped_scenarios_agree_run_step_and_reference(name):
    """An ocean current (drawn per step), a reduced logging rate and a thruster bank on every follower (the C
    bank steps vehicle after vehicle over one flat array), through run(), step() and the reference."""
    sc = load_scenario(name).with_overrides(duration_s=0.5)
    ran, what = run_arrays(sc, "all")
    ref, _ = run_arrays(sc, "off")
    loop = ClosedLoop(sc)
    loop.start()
    while not loop.done:
        loop.step()
    stepped = loop.result().arrays
    assert what == "loop"
    for key in ref:
        assert np.array_equal(stepped[key], ran[key], equal_nan=True), key
        assert_same(ran[key], ref[key], rtol=1e-9, what=key)
