"""The per-vehicle surface functions (controllers.surface) and the baseline laws (controllers.baselines).

(i) containment_error / virtual_velocity equal controllers.dsc's fleet functions row for row;
(ii) every parameter is validated, naming its key;
(iii) each law contains the paper fleet: 5 followers of scenarios/paper.toml, its leaders, edges and initial
poses, driven WITHOUT the testbed loop: an independent RK4 of eq. (3) (written here, vectorised over the
fleet; no package plant code) and the ideal channel auv_mujoco.loop.fanout.Fanout building each follower's
measurement and inbox, at the scenario's dt = 1 ms, with the scenario's mean disturbance held constant (the
laws do not know it);
plus the cost per step of each law.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest
from fixtures.graphs import random_graph

from auv_mujoco.analysis import metrics
from auv_mujoco.loop.fanout import Fanout
from auv_mujoco.loop.laws import RESERVED
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.world.graph import build_graph
from auv_mujoco.world.leaders import evaluate_all
from controllers.baselines import CaoRenEgerstedt, DSCModel
from controllers.baselines.model_terms import coriolis_damping
from controllers.dsc import coordinate_error, virtual_control
from controllers.dsc_law import DSC_SIGNALS
from controllers.interface import Law, LawContext, LawError, VehicleModel
from controllers.messages import Messages
from controllers.surface import containment_error, virtual_velocity

DSC = {s.name: s for s in DSC_SIGNALS}

# ---------------------------------------------------------------------------------------------- (i) surface


def _random_fleet(rng: np.random.Generator, weight_range: tuple[float, float]):
    m, n_l = int(rng.integers(1, 9)), int(rng.integers(1, 6))  # N = m + n_l <= 13 nodes
    g = random_graph(m, n_l, rng, p_edge=float(rng.uniform(0.2, 0.9)), weight_range=weight_range)
    eta = rng.normal(0.0, 5.0, (m, 3))
    eta[:, 2] = rng.uniform(-math.pi, math.pi, m)
    nu = rng.normal(0.0, 1.0, (m, 3))
    phi = rng.normal(0.0, 5.0, (n_l, 3))
    phi[:, 2] = rng.uniform(-4.0, 4.0, n_l)  # leaders' yaw not wrapped: the law wraps the differences
    phi_dot = rng.normal(0.0, 1.0, (n_l, 3))
    return g, eta, nu, phi, phi_dot, rng.uniform(0.5, 10.0, 3)


@pytest.mark.parametrize("weights", [(1.0, 1.0), (0.1, 3.0)], ids=["unit", "random"])
def test_surface_equals_fleet_functions_row_for_row(weights):
    """Per row, against controllers.dsc.coordinate_error / virtual_control on the same broadcast.

    Measured over these 200 fleets: z1 is bit-identical (same products, same wrap, sums in node order, which
    numpy's reduction over the node axis also uses, and libm cos/sin == numpy's here: checked below); alpha is
    bit-identical except through d_i: numpy's row sum a.sum(axis=1) of a row with >= 8 nodes adds in 8
    interleaved partial sums, the per-vehicle d_i in inbox order, so with non-integer weights d_i (and alpha,
    which is divided by it) can differ in the last bits: measured in 122 of 917 rows, at most 4.1e-16 relative
    (1.9 eps). Unit weights (every shipped scenario) sum exactly either way: bit-identical, asserted. Tolerance
    where not exact: 24 eps relative, the worst case of two sums of n <= 13 positive terms (each within
    (n - 1) eps of the exact sum).
    """
    rng = np.random.default_rng(20260 + int(weights[1] * 10))
    rows = inexact = 0
    worst = 0.0
    for _ in range(200):
        g, eta, nu, phi, phi_dot, k1 = _random_fleet(rng, weights)
        assert np.array_equal(np.cos(eta[:, 2]), [math.cos(p) for p in eta[:, 2]])  # premise of bit identity
        assert np.array_equal(np.sin(eta[:, 2]), [math.sin(p) for p in eta[:, 2]])
        msgs = Messages(adjacency=g.adjacency, follower_eta=eta, follower_nu=nu, leader_phi=phi,
                        leader_phi_dot=phi_dot)
        z1_fleet = coordinate_error(eta, msgs)
        alpha_fleet = virtual_control(z1_fleet, eta, msgs, k1)
        fan = Fanout(g)
        fan.update(0.0, eta, nu, phi, phi_dot)
        for i in range(g.n_followers):
            z1 = containment_error(fan.own[i], fan.inbox[i])
            alpha = virtual_velocity(fan.own[i], fan.inbox[i], z1, k1)
            assert np.array_equal(z1, z1_fleet[i]), (i, z1, z1_fleet[i])
            rows += 1
            if np.array_equal(alpha, alpha_fleet[i]):
                continue
            inexact += 1
            assert g.n_followers + g.n_leaders >= 8 and weights != (1.0, 1.0)
            rel = float(np.max(np.abs(alpha - alpha_fleet[i]) / np.maximum(np.abs(alpha_fleet[i]), 1e-300)))
            worst = max(worst, rel)
            np.testing.assert_allclose(alpha, alpha_fleet[i], rtol=24 * np.finfo(float).eps, atol=0)
    assert rows > 500
    print(f"weights {weights}: {rows} rows, alpha inexact in {inexact}, worst relative difference {worst:.2e}")
    if weights == (1.0, 1.0):
        assert inexact == 0


def test_surface_yaw_wrap_and_empty_inbox():
    """A yaw difference of 2 pi - 0.1 counts as -0.1; an empty inbox is refused (d_i = 0)."""
    g = build_graph(["F"], ["L"], ["F <- L"])
    fan = Fanout(g)
    fan.update(0.0, np.array([[0.0, 0.0, math.pi - 0.05]]), np.zeros((1, 3)),
               np.array([[1.0, 0.0, -math.pi + 0.05]]), np.zeros((1, 3)))
    z1 = containment_error(fan.own[0], fan.inbox[0])
    assert z1[2] == pytest.approx(-0.1, abs=1e-12)
    with pytest.raises(LawError, match="no in-neighbour"):
        virtual_velocity(fan.own[0], (), z1, (1.0, 1.0, 1.0))


# ---------------------------------------------------------------------------------------------- (ii) params


@pytest.mark.parametrize("law, key, value, message", [
    (DSCModel, "k1", (5.0, 0.0, 5.0), "k1: must be > 0 on every axis"),
    (DSCModel, "k1", (5.0, 5.0), "k1: must have 3 entries"),
    (DSCModel, "k2", (1000.0, float("nan"), 160.0), "k2: must be finite on every axis"),
    (DSCModel, "k2", 5.0, "k2: must be a sequence of 3 numbers"),
    (DSCModel, "gamma_s", -0.02, "gamma_s: must be > 0"),
    (DSCModel, "gamma_s", True, "gamma_s: must be a real number"),
    (CaoRenEgerstedt, "k_p", (1.0, -1.0, 1.0), "k_p: must be > 0 on every axis"),
    (CaoRenEgerstedt, "alpha_s", (1.0, 1.0, 0.0), "alpha_s: must be > 0 on every axis"),
    (CaoRenEgerstedt, "beta", (0.5, -0.1, 0.5), "beta: must be >= 0"),
    (CaoRenEgerstedt, "beta", (0.5, 0.5), "beta: must have 3 entries"),
    (CaoRenEgerstedt, "gamma", (1.0, 1.0, float("inf")), "gamma: must be finite on every axis"),
    (CaoRenEgerstedt, "epsilon", (0.0, 0.05, 0.05), "epsilon: must be > 0 on every axis"),
    (CaoRenEgerstedt, "model", "exact", "model: must be one of 'true', 'nominal'"),
])
def test_params_refuse_bad_values_naming_the_key(law, key, value, message):
    with pytest.raises(ValueError, match="^" + message):
        law.Params(**{key: value})


def test_params_defaults_and_lists():
    """Defaults are the paper's Section 5 gains; TOML lists become tuples of floats; frozen."""
    p = DSCModel.Params()
    assert (p.k1, p.k2, p.gamma_s) == ((5.0, 5.0, 5.0), (1000.0, 1250.0, 160.0), 0.02)
    q = CaoRenEgerstedt.Params(k_p=[2, 2, 2], beta=[0, 0, 0])
    assert q.k_p == (2.0, 2.0, 2.0) and q.beta == (0.0, 0.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.k1 = (1.0, 1.0, 1.0)  # type: ignore[misc]
    for law in (DSCModel, CaoRenEgerstedt):
        assert issubclass(law, Law) and law.description and law.signals
        names = {s.name for s in law.signals}
        assert names and not names & RESERVED  # z1 is the testbed's own (from the true states)
        for s in law.signals:  # shared names are declared as the DSC laws declare them (a mixed fleet needs it)
            if s.name in DSC:
                assert (s.shape, s.unit) == (DSC[s.name].shape, DSC[s.name].unit), s.name


def test_laws_refuse_a_context_they_cannot_run():
    ctx = _contexts(load_scenario("paper"), dt_s=0.05)[0]
    with pytest.raises(LawError, match="^gamma_s: must be > dt_s / 2"):
        DSCModel(DSCModel.Params(gamma_s=0.02), ctx)
    lonely = dataclasses.replace(ctx, dt_s=0.001, neighbours=(), weights=(), leaders=())
    for law in (DSCModel, CaoRenEgerstedt):
        with pytest.raises(LawError, match="^F1: no in-neighbour"):
            law(law.Params(), lonely)


# ---------------------------------------------------------------------------------------------- the harness


def _vehicle(vp) -> VehicleModel:
    return VehicleModel(mass=(vp.m11_kg, vp.m22_kg, vp.m33_kgm2), d_lin=tuple(vp.d_lin), d_quad=tuple(vp.d_quad))


def _contexts(sc, *, dt_s: float) -> list[LawContext]:
    g = build_graph(sc.follower_names, sc.leader_names, sc.edges)
    names = g.node_names
    m = g.n_followers
    out = []
    for i, f in enumerate(sc.followers):
        js = np.flatnonzero(g.adjacency[i])  # inbox order = node order (Fanout's)
        veh = _vehicle(f.vehicle)
        out.append(LawContext(name=f.name, dt_s=dt_s,
                              M_bar=tuple(x * s for x, s in zip(veh.mass, sc.controller.nominal_mass_scale,
                                                                strict=True)),
                              vehicle=veh, neighbours=tuple(names[j] for j in js),
                              weights=tuple(float(g.adjacency[i, j]) for j in js),
                              leaders=tuple(bool(j >= m) for j in js), seed=sc.simulation.seed))
    return out


def _rates(eta, nu, tau, tau_w, mass, d_lin, d_quad):
    """(eta_dot, nu_dot) of eq. (3) for the fleet (M, 3), written out term by term from docs/equations.md."""
    psi = eta[:, 2]
    c, s = np.cos(psi), np.sin(psi)
    u, v, r = nu[:, 0], nu[:, 1], nu[:, 2]
    eta_dot = np.empty_like(nu)
    eta_dot[:, 0] = c * u - s * v
    eta_dot[:, 1] = s * u + c * v
    eta_dot[:, 2] = r
    c_nu = np.empty_like(nu)  # C(nu) nu
    c_nu[:, 0] = -mass[:, 1] * v * r
    c_nu[:, 1] = mass[:, 0] * u * r
    c_nu[:, 2] = (mass[:, 1] - mass[:, 0]) * u * v
    d_nu = (d_lin + d_quad * np.abs(nu)) * nu  # D(nu) nu
    return eta_dot, (tau - tau_w - c_nu - d_nu) / mass


def _z1(adjacency: np.ndarray, eta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Eq. (58) for a whole record (K, M, 3), vectorised: R(psi_i)^T sum_j a_ij (eta_i - eta_j), yaw wrapped."""
    nodes = np.concatenate((eta, phi), axis=1)  # (K, N, 3)
    diff = eta[:, :, None, :] - nodes[:, None, :, :]  # (K, M, N, 3)
    diff[..., 2] = np.mod(diff[..., 2] + np.pi, 2 * np.pi) - np.pi
    e = np.einsum("mn,kmnc->kmc", adjacency, diff)
    c, s = np.cos(eta[..., 2]), np.sin(eta[..., 2])
    return np.stack((c * e[..., 0] + s * e[..., 1], -s * e[..., 0] + c * e[..., 1], e[..., 2]), axis=-1)


def simulate(law_cls: type[Law], params, *, duration_s: float = 20.0, dt_s: float = 0.001,
             disturbance: bool = True) -> dict[str, np.ndarray]:
    """The paper fleet under one law, in closed loop with an RK4 of eq. (3) over each control period.

    Returns t_s (K,), eta, nu, tau, z1 (K, M, 3) (z1 of eq. (58) from the states, by :func:`_z1`, not by
    the laws), the leaders' phi (K, L, 3) and the hull distance (K, M) [m]; sample k is the state at t_k and
    the command held over [t_k, t_k+1).
    """
    sc = load_scenario("paper")
    g = build_graph(sc.follower_names, sc.leader_names, sc.edges)
    m = g.n_followers
    ctx = _contexts(sc, dt_s=dt_s)
    laws = [law_cls(params, c) for c in ctx]
    fan = Fanout(g)
    k_steps = round(duration_s / dt_s)
    t = np.arange(k_steps) * dt_s
    phi, phi_dot, _ = evaluate_all([ld.trajectory for ld in sc.leaders], t)
    # half-step leader states are not needed: the leaders enter only through the messages at t_k
    mass = np.array([c.vehicle.mass for c in ctx])
    d_lin = np.array([c.vehicle.d_lin for c in ctx])
    d_quad = np.array([c.vehicle.d_quad for c in ctx])
    tau_w = np.array([f.disturbance.mean for f in sc.followers]) if disturbance else np.zeros((m, 3))
    eta = np.array([f.eta0 for f in sc.followers], dtype=float)
    nu = np.array([f.nu0 for f in sc.followers], dtype=float)
    out = {k: np.empty((k_steps, m, 3)) for k in ("eta", "nu", "tau")}
    tau = np.empty((m, 3))
    h = dt_s
    for k in range(k_steps):
        meas = eta.copy()
        meas[:, 2] = np.mod(meas[:, 2] + np.pi, 2 * np.pi) - np.pi
        fan.update(t[k], meas, nu, phi[k], phi_dot[k])
        for i, law in enumerate(laws):
            if k == 0:
                law.reset(fan.own[i], fan.inbox[i])
            tau[i] = law.step(fan.own[i], fan.inbox[i])
        out["eta"][k], out["nu"][k], out["tau"][k] = eta, nu, tau
        # classic RK4 on (eta, nu), tau and tau_w held over the period
        k1e, k1n = _rates(eta, nu, tau, tau_w, mass, d_lin, d_quad)
        k2e, k2n = _rates(eta + 0.5 * h * k1e, nu + 0.5 * h * k1n, tau, tau_w, mass, d_lin, d_quad)
        k3e, k3n = _rates(eta + 0.5 * h * k2e, nu + 0.5 * h * k2n, tau, tau_w, mass, d_lin, d_quad)
        k4e, k4n = _rates(eta + h * k3e, nu + h * k3n, tau, tau_w, mass, d_lin, d_quad)
        eta = eta + h / 6.0 * (k1e + 2 * k2e + 2 * k3e + k4e)
        nu = nu + h / 6.0 * (k1n + 2 * k2n + 2 * k3n + k4n)
    out["t_s"] = t
    out["phi"] = phi
    out["z1"] = _z1(g.adjacency, out["eta"], phi)
    out["hull_distance_m"] = metrics.hull_distance(out["eta"][:, :, :2], phi[:, :, :2])
    return out


def summarise(run: dict[str, np.ndarray], settle_fraction: float = 0.01, steady_from_s: float = 10.0) -> dict:
    """The testbed's metric definitions (analysis.summary) on a harness run."""
    t = run["t_s"]
    z1n = metrics.norm_per_sample(run["z1"])
    settle = metrics.settle_time(z1n, t, settle_fraction * z1n[0])
    after = t >= settle
    steady = after & (t >= steady_from_s)
    return {"z1_norm_initial": float(z1n[0]), "settle_time_s": settle,
            "max_z1_norm": float(np.max(z1n[steady])) if steady.any() else math.inf,
            "max_hull_distance_m": float(np.max(run["hull_distance_m"][after])) if after.any() else math.inf,
            "tau_peak_N": float(np.max(metrics.norm_per_sample(run["tau"]))),
            "tau_abs_peak": np.max(np.abs(run["tau"]), axis=(0, 1))}


# ---------------------------------------------------------------------------------------------- model terms


def test_model_terms_match_the_hand_reference_of_eq3():
    """C(nu) nu + D(nu) nu = -M nu_dot of eq. (3) with tau = tau_w = 0 (tests/hand_reference.accel, which is
    written separately); and CRE's computed torque makes eta_ddot equal its a_des exactly (hand world
    acceleration, no disturbance): the adaptation (C5)-(C6)."""
    import hand_reference as hr

    sc = load_scenario("paper")
    vp = sc.followers[0].vehicle
    veh, hand = _vehicle(vp), hr.vehicle_dict(vp)
    rng = np.random.default_rng(7)
    for _ in range(50):
        nu = rng.normal(0.0, 1.0, 3)
        want = -np.array(veh.mass) * hr.accel(nu, np.zeros(3), np.zeros(3), hand)
        np.testing.assert_allclose(coriolis_damping(veh, nu), want, rtol=1e-12, atol=1e-12)

    ctx = _contexts(sc, dt_s=0.001)
    g = build_graph(sc.follower_names, sc.leader_names, sc.edges)
    fan = Fanout(g)
    eta = rng.normal(0.0, 3.0, (5, 3))
    eta[:, 2] = rng.uniform(-3.0, 3.0, 5)
    nu = rng.normal(0.0, 0.5, (5, 3))
    fan.update(0.0, eta, nu, rng.normal(0.0, 3.0, (3, 3)), rng.normal(0.0, 0.5, (3, 3)))
    for i in range(5):
        law = CaoRenEgerstedt(CaoRenEgerstedt.Params(), ctx[i])
        tau = law.step(fan.own[i], fan.inbox[i])
        q, qd = eta[i], hr.rot(eta[i, 2]) @ nu[i]
        acc = hr._world_acc(q, qd, tau, np.zeros(3), hand, None)
        np.testing.assert_allclose(acc, law.signals_now()["a_des"], rtol=1e-10, atol=1e-10)
        # 1e-10: a_des ~ 1-100 m/s^2 here; the two paths differ only in round-off (~1e-14 of tau / m)


# ---------------------------------------------------------------------------------------------- (iii) closed loop

# Measured with this harness (20 s, dt = 1 ms, the paper's initial poses, ||z1(0)|| = 8.03, constant
# disturbance tau_w = the scenario's mean (20 N, 10 N, 5 N m), default parameters):
#                 settle (1 %)   max ||z1||, t >= 10 s   max hull distance after settling   peak ||tau|| (stacked)
#   dsc-model     1.494 s        0.0339                  0 m                                30.9 kN
#   cre           2.555 s        0.00242                 0 m                                17.1 kN
# Bounds: 1.5x the measured value (settle time, steady ||z1||, peak ||tau||); the hull distance, measured 0
# (every follower inside the moving triangle from the settle time on), bounded by a 1 mm margin.
# dsc-model's steady ||z1|| is the unknown disturbance's: M z2_dot = -k2 z2 - tau_w leaves z2 = -tau_w / k2
# = (-0.02, -0.008, -0.031) and z1 follows it; with tau_w = 0 it falls to 1.9e-4 (leaders' acceleration and
# the filter lag only). cre's robust term rejects most of a constant tau_w inside its boundary layer
# (7.9e-4 with tau_w = 0).
MEASURED = {
    "dsc-model": {"settle_time_s": 1.494, "max_z1_norm": 0.0339, "tau_peak_N": 30944.0},
    "cre": {"settle_time_s": 2.555, "max_z1_norm": 0.00242, "tau_peak_N": 17068.0},
}
HULL_MARGIN_M = 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("name, law", [("dsc-model", DSCModel), ("cre", CaoRenEgerstedt)])
def test_law_contains_the_paper_fleet(name, law):
    """Each law, default parameters, contains the paper fleet in the independent harness (about 5 s wall)."""
    run = simulate(law, law.Params(), duration_s=20.0, dt_s=0.001, disturbance=True)
    got = summarise(run, settle_fraction=0.01, steady_from_s=10.0)
    ref = MEASURED[name]
    assert got["z1_norm_initial"] == pytest.approx(8.03, abs=0.01)  # the scenario's initial poses
    assert got["settle_time_s"] <= 1.5 * ref["settle_time_s"], got
    assert got["max_z1_norm"] <= 1.5 * ref["max_z1_norm"], got
    assert got["max_hull_distance_m"] <= HULL_MARGIN_M, got
    assert got["tau_peak_N"] <= 1.5 * ref["tau_peak_N"], got
    assert np.all(np.isfinite(run["tau"]))


def test_cost_per_step():
    """time.perf_counter over 1000 steps of each law on follower F1's inbox of the paper scenario (printed;
    the bound only catches a pathology: one step is ~10-20 us here)."""
    sc = load_scenario("paper")
    g = build_graph(sc.follower_names, sc.leader_names, sc.edges)
    fan = Fanout(g)
    t = 0.0
    phi, phi_dot, _ = evaluate_all([ld.trajectory for ld in sc.leaders], t)
    fan.update(t, np.array([f.eta0 for f in sc.followers]), np.zeros((5, 3)), phi, phi_dot)
    ctx = _contexts(sc, dt_s=0.001)[0]
    for law_cls in (DSCModel, CaoRenEgerstedt):
        law = law_cls(law_cls.Params(), ctx)
        law.reset(fan.own[0], fan.inbox[0])
        law.step(fan.own[0], fan.inbox[0])
        t0 = time.perf_counter()
        for _ in range(1000):
            law.step(fan.own[0], fan.inbox[0])
        per_step_us = (time.perf_counter() - t0) / 1000 * 1e6
        print(f"{law_cls.__name__}: {per_step_us:.1f} us per step")
        assert per_step_us < 500.0


@pytest.mark.parametrize("law", [DSCModel, CaoRenEgerstedt])
def test_harness_equals_the_testbed_loop(law):
    """The same 1 s through the testbed (MuJoCo plant, Fanout, the law named by import path) and through this
    file's harness, disturbance off: the harness is a faithful stand-in for the loop, and the loop feeds the
    laws what they expect. Measured over 5 s (dsc-model): eta within 5.3e-12 m, tau within 7.2e-8 N of
    1.5e4 N (MuJoCo's RK4 in world coordinates vs this RK4 in (eta, nu): round-off only); bounds 1000x that."""
    from auv_mujoco.loop.closed_loop import simulate as run_loop
    from auv_mujoco.scenario.load import loads_scenario

    src = load_scenario("paper").source
    text = Path(src).read_text(encoding="utf-8")
    kind = f"controllers.baselines:{law.__name__}"
    text = text.replace('kind = "pndsc"', f'kind = "{kind}"', 1).replace("enabled = true", "enabled = false", 1)
    sc = loads_scenario(text, source=str(src)).with_overrides(duration_s=1.0)
    assert sc.controller.kind == kind and not sc.followers[0].disturbance.enabled
    loop = run_loop(sc).arrays
    mine = simulate(law, law.Params(), duration_s=1.0, disturbance=False)
    k = min(len(loop["t_s"]), len(mine["t_s"]))
    assert k >= 999
    np.testing.assert_array_equal(loop["t_s"][:k], mine["t_s"][:k])
    assert np.max(np.abs(loop["eta"][:k] - mine["eta"][:k])) < 5e-9
    assert np.max(np.abs(loop["tau"][:k] - mine["tau"][:k])) < 1e-8 * np.max(np.abs(mine["tau"]))
    np.testing.assert_allclose(loop["z1"][:k], mine["z1"][:k], rtol=0, atol=1e-8)
