"""Tests of the containment laws (controllers/): validation, distributedness, eq. (58)/(60'), learning.

Everything here is pure numpy: no MuJoCo. The closed-loop tests integrate the controller model
``Mbar nu_dot = -f(nu) + tau`` (eq. 5 with Mbar = M) and ``eta_dot = R(psi) nu`` themselves.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import controllers
from controllers import (
    NDSC,
    PNDSC,
    FeatureMap,
    GainError,
    Gains,
    MessageError,
    Messages,
    NeuralConfig,
    build_xi,
)
from controllers.interface import LawError
from controllers.registry import BUILTIN, batched_form, native_kind, resolve

M_TABLE1 = np.array([200.0, 250.0, 80.0])  # m11, m22, m33 of Table 1 [kg, kg, kg m^2]


def make_controller(kind, **kwargs):
    """The batched (fleet) form of the registry's law ``kind``."""
    return batched_form(resolve(kind))(**kwargs)


# ----------------------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("k1", (5.0, math.nan, 5.0)),
        ("k1", (5.0, 5.0)),
        ("k1", "fast"),
        ("k2", (1000.0, -1.0, 160.0)),
        ("k2", (1000.0, 1250.0, 160.0, 1.0)),
        ("kappa", (2000.0, 0.0, 800.0)),
        ("kappa", (math.inf, 2500.0, 800.0)),
        ("Gamma", math.nan),
        ("Gamma", -1.0),
        ("Gamma", math.inf),
        ("k_W", -1e-4),
        ("k_W", math.nan),
        ("gamma_s", 0.0),
        ("gamma_s", math.nan),
    ],
)
def test_gains_reject_bad_values_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(GainError, match=rf"^gains\.{field}:"):
        Gains(**{field: value})


def test_gains_defaults_are_section5_and_k_w_may_be_zero() -> None:
    g = Gains()
    assert g.k2 == (1000.0, 1250.0, 160.0) and g.kappa == (2000.0, 2500.0, 800.0)
    assert Gains(k_W=0.0).k_W == 0.0
    assert isinstance(GainError("x"), ValueError)


def test_gain_message_shows_the_value() -> None:
    with pytest.raises(GainError, match=r"gains\.k2: must be > 0 on every axis, got \(1000, -1, 160\)"):
        Gains(k2=(1000.0, -1.0, 160.0))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_hidden", 0),
        ("n_hidden", 2.5),
        ("activation", "relu"),
        ("sigmoid_a", -2.0),
        ("sigmoid_a", math.nan),
        ("bias", math.nan),
        ("t_d_s", -0.01),
        ("t_d_s", math.inf),
        ("nu_scale", (1.0, 1.0)),
        ("nu_scale", (1.0, math.nan, 1.0)),
        ("tau_scale", (1000.0, 0.0, 200.0)),
        ("weight_scale", math.inf),
        ("weight_scale", 0.0),
        ("rbf_width", -1.0),
        ("seed", -1),
    ],
)
def test_neural_config_rejects_bad_values_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(GainError, match=rf"^neural\.{field}:"):
        NeuralConfig(**{field: value})


def test_registry_dispatch_to_the_batched_form_and_unknown_kind() -> None:
    kw = dict(gains=Gains(), neural=NeuralConfig(), M_bar=np.tile(M_TABLE1, (2, 1)), dt_s=0.01, n_followers=2)
    assert type(make_controller("pndsc", **kw)) is PNDSC
    assert type(make_controller("NDSC", **kw)) is NDSC
    with pytest.raises(LawError, match="'lqr'"):
        make_controller("lqr", **kw)


def test_the_registry_declares_which_laws_are_batched_and_native() -> None:
    """Exactly PNDSC and NDSC run batched, and in C with the kinds auv_native.h gives them (0 PNDSC, 1 NDSC);
    the saturation-aware variants need each vehicle's applied force, the baselines are per-vehicle only."""
    batched = {name: batched_form(resolve(name)) for name in BUILTIN}
    assert {name for name, fleet in batched.items() if fleet is not None} == {"pndsc", "ndsc"}
    assert batched["pndsc"] is PNDSC and batched["ndsc"] is NDSC
    assert native_kind(PNDSC) == 0 and native_kind(NDSC) == 1
    from controllers.saturation_aware import SaturationAwareNDSC, SaturationAwarePNDSC

    assert native_kind(SaturationAwarePNDSC) is None and native_kind(SaturationAwareNDSC) is None
    assert native_kind(FeatureMap) is None


def test_controller_rejects_bad_construction() -> None:
    kw = dict(gains=Gains(), neural=NeuralConfig(), M_bar=np.tile(M_TABLE1, (2, 1)), dt_s=0.01, n_followers=2)
    with pytest.raises(GainError, match="dt_s"):
        PNDSC(**{**kw, "dt_s": 0.04})  # = 2 gamma_s: Euler step of filter (61) no longer contracts
    with pytest.raises(GainError, match="dt_s"):
        PNDSC(**{**kw, "dt_s": math.nan})
    with pytest.raises(GainError, match="M_bar"):
        PNDSC(**{**kw, "M_bar": np.ones((3, 3))})
    with pytest.raises(GainError, match="M_bar"):
        PNDSC(**{**kw, "M_bar": np.array([[200.0, -1.0, 80.0]] * 2)})


def test_messages_validation() -> None:
    eta, nu, phi = np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((1, 3))
    a = np.array([[0.0, 1.0, 1.0], [1.0, 0.0, 0.0]])
    Messages(a, eta, nu, phi, phi)
    with pytest.raises(MessageError, match="adjacency"):
        Messages(np.ones((2, 2)), eta, nu, phi, phi)  # wrong shape
    with pytest.raises(MessageError, match="a_ii"):
        Messages(np.array([[1.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), eta, nu, phi, phi)
    with pytest.raises(MessageError, match=">= 0"):
        Messages(np.array([[0.0, -1.0, 1.0], [1.0, 0.0, 0.0]]), eta, nu, phi, phi)
    with pytest.raises(MessageError, match="leader_phi_dot"):
        Messages(a, eta, nu, phi, np.zeros((2, 3)))
    # follower 1 listens to nobody: Assumption 1 is broken, named at reset
    c = PNDSC(gains=Gains(), neural=NeuralConfig(), M_bar=M_TABLE1, dt_s=0.01, n_followers=2)
    with pytest.raises(MessageError, match="follower 1"):
        c.reset(eta, nu, Messages(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]), eta, nu, phi, phi))


def test_controllers_do_not_import_mujoco() -> None:
    """controllers/ are pure laws: no module imports mujoco, dm_control or auv_mujoco."""
    import ast
    import pathlib

    forbidden = {"mujoco", "dm_control", "auv_mujoco"}
    for path in pathlib.Path(controllers.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            assert not {n.split(".")[0] for n in names} & forbidden, f"{path.name} imports {names}"


# ------------------------------------------------------------------------------------------ features


@pytest.mark.parametrize("activation", ["sigmoid", "tanh", "rbf"])
def test_feature_map_is_vectorised_deterministic_and_bounded(activation: str) -> None:
    cfg = NeuralConfig(activation=activation, n_hidden=7, bias=0.5, seed=3)
    rng = np.random.default_rng(0)
    xi = build_xi(rng.normal(size=(6, 3)), rng.normal(size=(6, 3)), rng.normal(0.0, 500.0, (6, 3)))
    phi = FeatureMap(cfg)(xi)
    assert phi.shape == (6, 8)
    np.testing.assert_array_equal(phi[:, 0], 0.5)
    rows = np.vstack([FeatureMap(cfg)(xi[k : k + 1]) for k in range(6)])
    np.testing.assert_array_equal(phi, rows)  # same seed, same layer; each row only uses its own xi
    lo = -1.0 if activation == "tanh" else 0.0
    assert np.all(phi[:, 1:] >= lo) and np.all(phi[:, 1:] <= 1.0)


def test_feature_map_sigmoid_matches_its_definition_with_input_scaling() -> None:
    cfg = NeuralConfig(n_hidden=5, sigmoid_a=2.0, nu_scale=(2.0, 1.0, 0.5), tau_scale=(1000.0, 1000.0, 200.0))
    fm = FeatureMap(cfg)
    xi = build_xi(
        np.array([[1.0, -0.5, 0.2]]), np.array([[0.9, -0.4, 0.1]]), np.array([[300.0, -200.0, 40.0]])
    )
    scaled = xi[0] / np.array([1, 2.0, 1.0, 0.5, 2.0, 1.0, 0.5, 1000.0, 1000.0, 200.0])
    expected = 1.0 / (1.0 + np.exp(-2.0 * (scaled @ fm.V)))
    np.testing.assert_allclose(fm(xi)[0, 1:], expected, rtol=1e-14)


# ------------------------------------------------------------------------------------ distributedness


def _random_network(rng: np.random.Generator, m: int = 5, n_leaders: int = 3) -> np.ndarray:
    """Random 0/1 adjacency (m, m + n_leaders), no self-loops, every follower has an in-neighbour."""
    while True:
        a = (rng.random((m, m + n_leaders)) < 0.35).astype(float)
        a[np.arange(m), np.arange(m)] = 0.0
        if np.all(a.sum(axis=1) > 0) and np.any(a[:, m:] > 0) and np.all((a == 0).sum(axis=1) > 1):
            return a


@pytest.mark.parametrize("kind", ["pndsc", "ndsc"])
def test_each_follower_uses_only_its_in_neighbours(kind: str) -> None:
    rng = np.random.default_rng(42)
    m, n_leaders = 5, 3
    a = _random_network(rng, m, n_leaders)
    eta = np.column_stack([rng.uniform(-5, 5, (m, 2)), rng.uniform(-np.pi, np.pi, m)])
    nu = rng.normal(0.0, 0.3, (m, 3))
    phi = np.column_stack([rng.uniform(-5, 5, (n_leaders, 2)), rng.uniform(-np.pi, np.pi, n_leaders)])
    phi_dot = rng.normal(0.0, 0.5, (n_leaders, 3))

    def run(eta: np.ndarray, nu: np.ndarray, phi: np.ndarray, phi_dot: np.ndarray) -> np.ndarray:
        c = make_controller(
            kind, gains=Gains(), neural=NeuralConfig(), M_bar=M_TABLE1, dt_s=0.01, n_followers=m
        )
        msg = Messages(a, eta, nu, phi, phi_dot)
        c.reset(eta, nu, msg)
        taus = [c.step(eta, nu, msg) for _ in range(4)]  # several steps: weights and predictor too
        return np.stack(taus)  # (4, M, 3)

    base = run(eta, nu, phi, phi_dot)
    n_checked = {True: 0, False: 0}
    for j in range(m + n_leaders):
        e2, n2, p2, pd2 = eta.copy(), nu.copy(), phi.copy(), phi_dot.copy()
        if j < m:  # follower j: its own measurement and what it broadcasts
            e2[j] += [3.0, -2.0, 1.0]
            n2[j] += [0.5, 0.2, -0.3]
        else:
            p2[j - m] += [3.0, -2.0, 1.0]
            pd2[j - m] += [0.5, 0.2, -0.3]
        out = run(e2, n2, p2, pd2)
        for i in range(m):
            if i == j:
                continue
            if a[i, j] == 0.0:
                assert np.array_equal(out[:, i], base[:, i]), f"follower {i} reacted to non-neighbour {j}"
            else:
                assert not np.allclose(out[:, i], base[:, i]), f"follower {i} ignored in-neighbour {j}"
            n_checked[a[i, j] != 0.0] += 1
    assert n_checked[True] >= 5 and n_checked[False] >= 5


def test_non_finite_broadcast_of_a_non_neighbour_cannot_reach_a_follower() -> None:
    """The neighbour sums are masked, so even NaN from a non-neighbour leaves a command bitwise intact."""
    a = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])  # follower 0 hears the leader; 1 hears 0 and the leader
    eta = np.array([[1.0, 2.0, 0.1], [0.0, 1.0, -0.2]])
    nu = np.zeros((2, 3))
    phi, phi_dot = np.array([[0.0, 0.0, 0.0]]), np.zeros((1, 3))

    def tau_with(broadcast_eta: np.ndarray) -> np.ndarray:
        c = PNDSC(gains=Gains(), neural=NeuralConfig(), M_bar=M_TABLE1, dt_s=0.01, n_followers=2)
        c.reset(eta, nu, Messages(a, eta, nu, phi, phi_dot))
        return c.step(eta, nu, Messages(a, broadcast_eta, nu, phi, phi_dot))

    good = tau_with(eta)
    bad = eta.copy()
    bad[1] = np.nan  # nobody listens to follower 1
    np.testing.assert_array_equal(tau_with(bad), good)
    bad = eta.copy()
    bad[0] = np.nan  # follower 1 listens to follower 0
    out = tau_with(bad)
    np.testing.assert_array_equal(out[0], good[0])
    assert np.all(np.isnan(out[1, :2]))


# ---------------------------------------------------------------------------------- eqs. (58), (60')


def _rot(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _wrap(a: float) -> float:
    w = (a + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if w == -math.pi else w


def _loop_z1_alpha(eta, nu, a, phi, phi_dot, k1):
    """Eqs. (58) and (60') follower by follower, written independently of the library."""
    m = eta.shape[0]
    z1, alpha = np.zeros((m, 3)), np.zeros((m, 3))
    nodes_eta = np.vstack([eta, phi])
    for i in range(m):
        s = np.zeros(3)
        feed = np.zeros(3)
        for j in range(a.shape[1]):
            if a[i, j] == 0.0:
                continue
            d = eta[i] - nodes_eta[j]
            d[2] = _wrap(d[2])
            s += a[i, j] * d
            if j < m:
                feed += a[i, j] * _rot(eta[i, 2]).T @ _rot(eta[j, 2]) @ nu[j]
            else:
                feed += a[i, j] * _rot(eta[i, 2]).T @ phi_dot[j - m]
        z1[i] = _rot(eta[i, 2]).T @ s
        alpha[i] = (-np.asarray(k1) * z1[i] + feed) / a[i].sum()
    return z1, alpha


def test_z1_and_alpha_match_a_per_follower_loop_and_wrap_yaw() -> None:
    rng = np.random.default_rng(7)
    m, n_leaders = 5, 3
    a = _random_network(rng, m, n_leaders) * rng.uniform(0.5, 2.0, (m, m + n_leaders))  # weighted
    a[0] = 0.0
    a[0, 1] = a[0, 2] = 1.0  # follower 0 hears followers 1 and 2 only, across the +-pi seam
    eta = np.column_stack([rng.uniform(-5, 5, (m, 2)), rng.uniform(-np.pi, np.pi, m)])
    eta[0, 2], eta[1, 2], eta[2, 2] = math.pi, math.pi - 0.01, -math.pi + 0.01
    nu = rng.normal(0.0, 0.5, (m, 3))
    phi = np.column_stack([rng.uniform(-5, 5, (n_leaders, 2)), rng.uniform(-np.pi, np.pi, n_leaders)])
    phi_dot = rng.normal(0.0, 0.5, (n_leaders, 3))
    msg = Messages(a, eta, nu, phi, phi_dot)
    k1 = (5.0, 4.0, 3.0)
    z1_ref, alpha_ref = _loop_z1_alpha(eta, nu, a, phi, phi_dot, k1)

    z1 = controllers.coordinate_error(eta, msg)
    np.testing.assert_allclose(z1, z1_ref, rtol=1e-12, atol=1e-12)
    # yaw differences +0.01 and -0.01 (not 2 pi - 0.01): their sum is ~0, not ~2 pi
    assert abs(z1[0, 2]) < 1e-9
    alpha = controllers.virtual_control(z1, eta, msg, np.asarray(k1))
    np.testing.assert_allclose(alpha, alpha_ref, rtol=1e-12, atol=1e-12)

    # the controller reports the same z1/alpha, and the first step after reset has nu_d = alpha,
    # nu_d_dot = 0, What = 0: tau = -k2 (nu - alpha) exactly (eq. 63)
    c = PNDSC(gains=Gains(k1=k1), neural=NeuralConfig(), M_bar=M_TABLE1, dt_s=0.01, n_followers=m)
    c.reset(eta, nu, msg)
    tau = c.step(eta, nu, msg)
    np.testing.assert_allclose(c.z1, z1_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.nu_d_dot, 0.0, atol=1e-12)
    np.testing.assert_array_equal(c.f_hat, 0.0)
    np.testing.assert_allclose(tau, -np.array(Gains().k2) * (nu - alpha_ref), rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(c.nu_hat, nu)  # Remark 2: nuhat(0) = nu(0)


def test_step_attributes_and_network_input_timing() -> None:
    """tau = -k2 z2 + Mbar nu_d_dot + What^T phi each step; xi holds nu(t - t_d) and tau(t - dt)."""
    m, dt = 3, 0.01
    neural = NeuralConfig(t_d_s=0.031)  # rounds to 3 control periods
    rng = np.random.default_rng(3)
    a = np.array([[0, 0, 0, 1.0, 0], [1.0, 0, 0, 0, 1.0], [0, 1.0, 0, 1.0, 0]])
    phi, phi_dot = rng.normal(size=(2, 3)), np.zeros((2, 3))
    for cls in (PNDSC, NDSC):
        c = cls(gains=Gains(), neural=neural, M_bar=M_TABLE1, dt_s=dt, n_followers=m)
        assert c.n_delay == 3
        nus = [rng.normal(0.0, 0.3, (m, 3)) for _ in range(8)]
        eta = rng.normal(size=(m, 3))
        c.reset(eta, nus[0], Messages(a, eta, nus[0], phi, phi_dot))
        taus = []
        for k, nu in enumerate(nus):
            eta = eta + dt * rng.normal(size=(m, 3))
            msg = Messages(a, eta, nu, phi, phi_dot)
            w_before = c.W_hat.copy()
            tau = c.step(eta, nu, msg)
            nu_delayed = nus[max(k - 3, 0)]
            tau_prev = taus[-1] if taus else np.zeros((m, 3))
            np.testing.assert_array_equal(c.phi, c.features(build_xi(nu, nu_delayed, tau_prev)))
            np.testing.assert_allclose(c.f_hat, np.einsum("mk,mkj->mj", c.phi, w_before), rtol=1e-12)
            np.testing.assert_allclose(
                tau, -np.array(Gains().k2) * c.z2 + M_TABLE1 * c.nu_d_dot + c.f_hat, rtol=1e-12, atol=1e-9
            )
            np.testing.assert_allclose(c.z2, nu - c.nu_d, rtol=1e-12, atol=1e-12)
            assert c.w_hat_dot_norm.shape == (m,) and np.all(np.isfinite(c.w_hat_dot_norm))
            taus.append(tau)
        assert np.all(np.isnan(c.nu_hat)) == (cls is NDSC)


# ------------------------------------------------------------------------------ closed-loop learning

BIAS_N = np.array([30.0, -20.0, 8.0])  # constant part of f [N, N, N m], e.g. a current


def _f_true(nu: np.ndarray) -> np.ndarray:
    """f = C(nu) nu + D(nu) nu + bias with Table 1's coefficients, (M, 3) -> (M, 3)."""
    u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
    c_nu = np.column_stack([-250.0 * v * r, 200.0 * u * r, 50.0 * u * v])
    d_nu = np.column_stack(
        [(70 + 100 * np.abs(u)) * u, (100 + 200 * np.abs(v)) * v, (50 + 100 * np.abs(r)) * r]
    )
    return c_nu + d_nu + BIAS_N


def _toy_closed_loop(kind: str, dt_s: float, duration_s: float, substeps: int) -> dict[str, np.ndarray]:
    """5 followers, 3 static leaders; tau held over each control period, plant by RK4 substeps."""
    m = 5
    a = np.zeros((m, m + 3))
    a[0, [4, 5]] = 1.0
    a[1, 6] = 1.0
    a[2, 7] = 1.0
    a[3, [0, 1]] = 1.0
    a[4, [2, 3]] = 1.0  # every follower has a path from a leader (Assumption 1)
    leaders = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.3], [5.0, 8.0, -0.2]])
    rng = np.random.default_rng(1)
    eta = np.column_stack([rng.uniform(-2, 8, m), rng.uniform(-2, 6, m), rng.uniform(-0.5, 0.5, m)])
    nu = np.zeros((m, 3))
    c = make_controller(kind, gains=Gains(), neural=NeuralConfig(), M_bar=M_TABLE1, dt_s=dt_s, n_followers=m)

    def msg(eta: np.ndarray, nu: np.ndarray) -> Messages:
        return Messages(a, eta, nu, leaders, np.zeros((3, 3)))

    def rhs(eta: np.ndarray, nu: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c_, s_ = np.cos(eta[:, 2]), np.sin(eta[:, 2])
        eta_dot = np.column_stack([c_ * nu[:, 0] - s_ * nu[:, 1], s_ * nu[:, 0] + c_ * nu[:, 1], nu[:, 2]])
        return eta_dot, (tau - _f_true(nu)) / M_TABLE1

    c.reset(eta, nu, msg(eta, nu))
    n = int(round(duration_s / dt_s))
    log = {
        "z1": np.empty(n),
        "f": np.empty((n, m, 3)),
        "f_hat": np.empty((n, m, 3)),
        "wdot": np.empty((n, m)),
    }
    h = dt_s / substeps
    for k in range(n):
        tau = c.step(eta, nu, msg(eta, nu))
        log["z1"][k] = np.linalg.norm(c.z1)
        log["f"][k], log["f_hat"][k], log["wdot"][k] = _f_true(nu), c.f_hat, c.w_hat_dot_norm
        for _ in range(substeps):
            k1 = rhs(eta, nu, tau)
            k2 = rhs(eta + 0.5 * h * k1[0], nu + 0.5 * h * k1[1], tau)
            k3 = rhs(eta + 0.5 * h * k2[0], nu + 0.5 * h * k2[1], tau)
            k4 = rhs(eta + h * k3[0], nu + h * k3[1], tau)
            eta = eta + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            nu = nu + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    log["t_s"] = np.arange(n) * dt_s
    return log


@pytest.fixture(scope="module")
def toy_pndsc() -> dict[str, np.ndarray]:
    return _toy_closed_loop("pndsc", dt_s=0.01, duration_s=10.0, substeps=5)


@pytest.fixture(scope="module")
def toy_ndsc() -> dict[str, np.ndarray]:
    # NDSC's learning loop is damped only by k2: its forward-Euler step needs dt_s < k2 / (Gamma |phi|^2)
    # ~ 160 / (1e4 * 10) = 1.6 ms in yaw; at 10 ms it diverges. 2 ms is still stable.
    return _toy_closed_loop("ndsc", dt_s=0.002, duration_s=10.0, substeps=1)


def test_pndsc_network_learns_f_in_closed_loop(toy_pndsc: dict[str, np.ndarray]) -> None:
    """After 5 s the network output tracks the true f: RMS error < 10 % of RMS f on every axis.

    Measured: about 3.6 %, 4.5 %, 1.2 % (u, v, r). The leakage alone explains a few per cent: at steady
    state f_hat = f g / (1 + g) with g = |phi|^2 / (k_W (kappa + k2)) ~ 10 / 0.3 in surge.
    """
    sel = toy_pndsc["t_s"] >= 5.0
    err = toy_pndsc["f_hat"][sel] - toy_pndsc["f"][sel]
    rel = np.sqrt(np.mean(err**2, axis=(0, 1))) / np.sqrt(np.mean(toy_pndsc["f"][sel] ** 2, axis=(0, 1)))
    assert np.all(rel < 0.10), rel


def test_pndsc_z1_converges(toy_pndsc: dict[str, np.ndarray]) -> None:
    z1 = toy_pndsc["z1"]
    assert z1[-1] < z1[0] / 100.0, (z1[0], z1[-1])  # measured ~1.5e4 x


def test_ndsc_z1_converges(toy_ndsc: dict[str, np.ndarray]) -> None:
    z1 = toy_ndsc["z1"]
    assert z1[-1] < z1[0] / 100.0, (z1[0], z1[-1])  # measured ~4.6e4 x


def test_pndsc_weight_rate_has_smaller_l2_norm_than_ndsc(toy_ndsc: dict[str, np.ndarray]) -> None:
    """Theorems 2/4 vs Corollary 1: ||What_dot||_L2 is smaller with PNDSC, same 2 ms period.

    Measured: 4.3e4 (PNDSC) against 4.8e5 (NDSC), about 11x.
    """
    toy_pndsc = _toy_closed_loop("pndsc", dt_s=0.002, duration_s=10.0, substeps=1)

    def l2(log: dict[str, np.ndarray]) -> float:
        dt = log["t_s"][1] - log["t_s"][0]
        return float(np.sqrt(np.sum(log["wdot"] ** 2) * dt))

    assert l2(toy_pndsc) < 0.5 * l2(toy_ndsc)


@pytest.mark.parametrize("activation", ["sigmoid", "tanh", "rbf"])
def test_runs_are_bitwise_deterministic(activation: str) -> None:
    """Same inputs and seed, same commands bit for bit (the hidden layer comes from neural.seed only)."""
    rng = np.random.default_rng(5)
    a = _random_network(rng)
    eta, nu = rng.normal(size=(5, 3)), rng.normal(0.0, 0.3, (5, 3))
    phi, phi_dot = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    msg = Messages(a, eta, nu, phi, phi_dot)
    outs = []
    for _ in range(2):
        c = PNDSC(
            gains=Gains(),
            neural=NeuralConfig(activation=activation),
            M_bar=M_TABLE1,
            dt_s=0.01,
            n_followers=5,
        )
        c.reset(eta, nu, msg)
        outs.append(np.stack([c.step(eta, nu, msg) for _ in range(5)]))
    np.testing.assert_array_equal(outs[0], outs[1])
    assert np.all(np.isfinite(outs[0]))
