"""The saturation-aware PNDSC (controllers/saturation_aware.py) against plain PNDSC, with and without thrusters.

The loop is driven by hand here (the law needs the previous step's achieved force, which the closed loop does not
pass to a law yet; the lead wires the variant): leaders, measurement, law, thrusters, plant, disturbances, in
ClosedLoop's order. The plain-PNDSC branch of this hand loop reproduces ClosedLoop.run bit for bit (checked)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.analysis import metrics
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario
from controllers.gains import GainError
from controllers.saturation_aware import SaturationAwarePNDSC


def _variant(c, **kw) -> SaturationAwarePNDSC:
    return SaturationAwarePNDSC(gains=c.gains, neural=c.neural, M_bar=c.M_bar, dt_s=c.dt_s,
                                n_followers=c.n_followers, initial=c.initial, **kw)


MODE = "forces" if native.library() is not None else "off"
"""The hand loop's plant: the native force callback where the core is built (the law and the thrusters stay in
Python), else numpy; test_hand_loop_is_the_closed_loop compares it with ClosedLoop in the same mode."""


def run(name: str, duration_s: float, *, aware: bool, **kw) -> dict[str, np.ndarray]:
    sc = load_scenario(name)
    sc = replace(sc, simulation=replace(sc.simulation, duration_s=duration_s))
    with native.override(MODE):
        loop = ClosedLoop(sc)
        if aware:
            loop.controller = _variant(loop.controller, **kw)
        loop.start()
        law, plant = loop.controller, loop.plant
        applied = None
        out = {k: [] for k in ("eta", "tau_cmd", "tau", "z1")}
        for k in range(loop.n_steps):
            phi, _, _ = loop.leaders.at(k)
            plant.set_leaders(phi)
            eta, nu = plant.state()
            msg = loop.messages(k, eta, nu)
            tau_cmd = law.step(eta, nu, msg, tau_applied_prev=applied) if aware else law.step(eta, nu, msg)
            tau = plant.actuate(tau_cmd).copy()
            applied = tau
            plant.step(tau, loop.tau_w, nstep=sc.simulation.substeps)
            loop._advance_inputs()
            out["eta"].append(eta)
            out["tau_cmd"].append(tau_cmd)
            out["tau"].append(tau)
            out["z1"].append(law.z1.copy())
        res = {k: np.array(v) for k, v in out.items()}
        # the distance to the leaders' hull at the last sampled step (the only one the tests read)
        res["hull"] = metrics.hull_distance(res["eta"][-1:, :, :2], phi[None, :, :2])
        res["W_max"] = np.abs(law.W_hat).max()
        return res


def test_hand_loop_is_the_closed_loop():
    mine = run("paper_thrusters", 0.2, aware=False)
    sc = load_scenario("paper_thrusters")
    with native.override(MODE):
        ref = ClosedLoop(replace(sc, simulation=replace(sc.simulation, duration_s=0.2))).run().arrays
    assert np.array_equal(mine["eta"], ref["eta"]) and np.array_equal(mine["tau_cmd"], ref["tau_cmd"])


def test_without_saturation_it_is_pndsc_bit_for_bit():
    """dtau = 0 and e = 0: every step is PNDSC's (paper scenario, ideal actuator)."""
    a = run("paper", 0.3, aware=False)
    b = run("paper", 0.3, aware=True, K_e=5.0)
    for k in ("eta", "tau_cmd", "z1"):
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.slow
def test_the_network_does_not_learn_the_clipped_part():
    """3 s of paper_thrusters: PNDSC's weights wind up on the clipped command (measured max |What| 3.4e4 at
    6 s), the variant's stay of the order of the ideal-actuator run's (measured 20); the command peak falls from
    7.8e5 N to 2.1e4 N (the first steps, before the auxiliary state has built up)."""
    plain = run("paper_thrusters", 3.0, aware=False)
    aware = run("paper_thrusters", 3.0, aware=True, K_e=5.0)
    assert plain["W_max"] > 1e3 and aware["W_max"] < 100.0
    assert np.abs(aware["tau_cmd"]).max() < 0.1 * np.abs(plain["tau_cmd"]).max()


@pytest.mark.slow
@pytest.mark.parametrize("aware", [True, False], ids=["variant-contains", "pndsc-does-not"])
def test_with_thrusters_the_variant_contains_and_pndsc_does_not(aware):
    """20 s of paper_thrusters (measured: ||z1|| 8.0 -> 0.044 and every follower inside the hull at 20 s with
    the variant; PNDSC ends at ||z1|| = 3.9, 0.41 m outside). One run per case, so the two run side by side."""
    r = run("paper_thrusters", 20.0, aware=aware, **({"K_e": 5.0} if aware else {}))
    z1 = np.linalg.norm(r["z1"][-1])
    if aware:
        assert z1 < 0.1 and r["hull"][-1].max() == 0.0, (z1, r["hull"][-1])
    else:
        assert z1 > 2.0 and r["hull"][-1].max() > 0.0, (z1, r["hull"][-1])


def test_chen_term_step_and_validation():
    sc = load_scenario("paper")
    loop = ClosedLoop(replace(sc, simulation=replace(sc.simulation, duration_s=0.01)))
    law = _variant(loop.controller, K_e=2.0, chen_term=True, mu=1e-3)
    law._e[...] = [[0.1, 0.0, 0.0]] * law.n_followers
    law.dtau[...] = [[-200.0, 0.0, 0.0]] * law.n_followers
    law.outputs.z2[...] = 0.0
    law._advance_aux()
    dt, g = law.dt_s, -200.0 / law.M_bar[0, 0]
    c = (abs(-0.1 * g) + 0.5 * g * g) / 0.01  # z2 = 0, so zbar2 = -e and |zbar2^T g dtau| = |-0.1 g|; |e|^2 = 0.01
    want = (0.1 + dt * (-2.0 * 0.1 + g)) / (1.0 + dt * c)
    assert law._e[0, 0] == pytest.approx(want, rel=1e-12)
    with pytest.raises(GainError, match="K_e"):
        _variant(loop.controller, K_e=0.0)
