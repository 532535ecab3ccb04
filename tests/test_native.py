"""The native (C) hot path against the Python/numpy reference it transcribes (auv_mujoco/native/__init__.py).

Tolerances: when numpy's own float64 loops back the C code's sin/cos/tanh/exp (checked at load time,
``NativeLibrary.bitwise``) every comparison is exact, bit for bit. With libm instead, tanh/exp differ from
numpy's by at most 1 ulp; the closed loop contracts such round-off (measured: 6e-16 m on eta over 5 s of the
paper scenario), so the loop is held to 1e-9 m on positions and 1e-9 (relative to the peak) on commands,
and one evaluation of the forces to 1e-12 relative.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.world.disturbances import GaussMarkov, GaussMarkovParams
from auv_mujoco.errors import DivergenceError
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.fleet import Plant, _ForceInjection
from auv_mujoco.scenario.io import load_scenario
from auv_mujoco.plant.scene import build_scene
from auv_mujoco.loop.closed_loop import ClosedLoop
from controllers import NDSC, PNDSC, Gains, Messages, NeuralConfig

LIB = native.library() if native.native_mode() != "off" else None
needs_native = pytest.mark.skipif(LIB is None, reason="native code unavailable or disabled")
BITWISE = LIB is not None and LIB.bitwise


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
def test_library_is_cached_under_a_key_of_source_mujoco_and_flags():
    assert LIB.path.parent == native.cache_dir()
    assert LIB.path.name == f"auv_native-{native._key(native._compiler())}.so"
    key = native._key(native._compiler())
    old = native.FLAGS
    try:
        native.FLAGS = (*old, "-DAUV_OTHER")
        assert native._key(native._compiler()) != key  # other flags, other file
    finally:
        native.FLAGS = old
    info = native.info()
    assert info["available"] and info["path"] == str(LIB.path)


@needs_native
def test_cached_library_loads_without_compiling(monkeypatch):
    def no_compiler(*a, **k):
        raise AssertionError("the compiler must not run when the library is cached")

    monkeypatch.setattr(native.subprocess, "run", no_compiler)
    assert native._build() == LIB.path


def test_numpy_loops_are_read_from_the_ufuncs():
    for uf in (np.sin, np.cos, np.tanh, np.exp):
        loop = native._numpy_loop(uf)
        assert loop is not None and loop[0] != 0
    assert native._numpy_loop(np.add) is None  # binary: refused


# ------------------------------------------------------------------------------------------- forces
def _random_plant(mode: str, n: int = 4, *, current=None, seed: int = 3) -> Plant:
    with native.override(mode):
        plant = Plant(build_scene([f"A{i}" for i in range(n)], ["L1"]), [VehicleParams()] * n)
    rng = np.random.default_rng(seed)
    plant.reset(rng.uniform(-5, 5, (n, 3)) * [1, 1, 3], rng.uniform(-1, 1, (n, 3)), np.zeros((1, 3)))
    plant.set_current(current)
    return plant


@needs_native
@pytest.mark.parametrize("current", [None, np.array([0.3, -0.2, 0.0])])
def test_native_forces_equal_the_python_callback(current):
    """One evaluation at a random state, then 4000 RK4 steps with piecewise-constant random inputs."""
    nat, ref = _random_plant("all", current=current), _random_plant("off", current=current)
    assert nat.native and not ref.native
    rng = np.random.default_rng(5)
    nat.tau[:] = ref.tau[:] = rng.uniform(-300, 300, (4, 3))
    nat.tau_w[:] = ref.tau_w[:] = rng.normal(0, 30, (4, 3))
    with nat.callback_installed():
        mujoco.mj_forward(nat.model, nat.data)
    _ForceInjection(ref)(ref.model, ref.data)
    assert np.abs(nat.data.qfrc_applied).max() > 10  # non-trivial forces
    assert_same(nat.data.qfrc_applied.copy(), ref.data.qfrc_applied.copy(), what="qfrc_applied")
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
    plant.tau[:] = 100.0
    other = mujoco.MjData(plant.model)
    with plant.callback_installed():
        mujoco.mj_forward(plant.model, other)
    assert not other.qfrc_applied.any()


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
    for name in ("z1", "z2", "alpha", "nu_d", "nu_d_dot", "f_hat", "nu_hat", "phi", "w_hat_dot_norm", "W_hat",
                 "_nu_d", "_nu_hat", "_tau_prev", "_nu_hist"):
        assert_same(getattr(fast, name), getattr(ref, name), what=name)
    assert fast._hist_pos == ref._hist_pos
    assert np.abs(ref.W_hat).max() > 0  # the weights learnt something


@needs_native
def test_numpy_and_native_steps_can_be_mixed():
    """The bound object shows the native state; a numpy step in between is picked up by the next native one."""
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
    for name in ("sin", "cos", "tanh", "exp"):
        monkeypatch.setattr(getattr(LIB.math, name), "fn", None)
    got, what = run_arrays(replace(paper5, simulation=replace(paper5.simulation, duration_s=2.0)), "all")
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
    params = [GaussMarkovParams(), GaussMarkovParams(sigma=(1.0, 2.0, 3.0)), GaussMarkovParams(enabled=False)]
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


def test_without_a_compiler_the_python_path_runs_with_one_warning(monkeypatch, tmp_path, paper5):
    sc = replace(paper5, simulation=replace(paper5.simulation, duration_s=0.3))
    monkeypatch.setenv(native.ENV, "1")
    monkeypatch.setenv("AUV_MUJOCO_CACHE", str(tmp_path / "empty-cache"))
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr(native.shutil, "which", lambda name: None)
    native._reset_for_tests()
    try:
        with pytest.warns(RuntimeWarning, match="native code unavailable.*no C compiler"):
            loop = ClosedLoop(sc)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # only once
            again = ClosedLoop(sc)
        assert loop.native == again.native == "none"
        assert "no C compiler" in native.info()["reason"]
        fallback = loop.run().arrays
    finally:
        native._reset_for_tests()
    monkeypatch.delenv("CC")
    monkeypatch.undo()
    ref, _ = run_arrays(sc, "off")
    for key in ref:
        assert np.array_equal(fallback[key], ref[key], equal_nan=True), key


@needs_native
@pytest.mark.parametrize("name", ["current", "large"])
def test_other_shipped_scenarios_agree_run_step_and_reference(name):
    """An ocean current (drawn per step) and a reduced logging rate, through run(), step() and the reference."""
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
