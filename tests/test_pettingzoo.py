"""The PettingZoo parallel environment: PettingZoo's own API and seed tests, isolation of each agent to its inbox,
per-agent rewards and terminations, exact reproduction of `run` by zero residuals, and the missing-extra error.
Short episodes (0.02-0.3 s simulated on the paper scenario: 1 ms control period)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import SHORT_RUN_PERIODS

from auv_mujoco.analysis import metrics
from auv_mujoco.envs import MissingExtraError, make_parallel_env
from auv_mujoco.envs.actions import ActionError
from auv_mujoco.envs.rewards import REWARD_TERMS
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario, shipped_scenarios


def _have_pettingzoo() -> bool:
    try:
        import pettingzoo  # noqa: F401
    except ImportError:
        return False
    return True


IN_CI = os.environ.get("CI", "").strip().lower() == "true"
# CI installs the `test` extra, which has pettingzoo: there these tests run (and fail if it is missing)
NEEDS_PZ = pytest.mark.skipif(not _have_pettingzoo() and not IN_CI,
                              reason="pettingzoo is not installed (pip install 'auv-mujoco[pettingzoo]')")

# The paper's graph (scenarios/paper.toml): F1 <- L1, F5;  F2 <- L2, F1;  F3 <- L3, F2;  F4 <- F1, F3;  F5 <- F4, L2
NON_NEIGHBOUR_OF_F1 = "F3"  # F1 hears only F5 and L1
OUT_NEIGHBOUR_OF_F3 = "F4"  # F4 hears F3


def rollout(env, actions_fn, seed=None):
    """Every (obs, rewards, terminations, truncations, infos) of one episode, actions from actions_fn(k, agents)."""
    steps = [env.reset(seed=seed)]
    k = 0
    while env.agents:
        steps.append(env.step(actions_fn(k, list(env.agents))))
        k += 1
    return steps


def zeros(k, agents):
    return {a: np.zeros(3) for a in agents}


# ---------------------------------------------------------------------------- PettingZoo's own tests
@NEEDS_PZ
@pytest.mark.parametrize(
    "options",
    [
        {},  # as shipped: every follower an agent, direct thrust
        {"mode": "residual", "followers": ("F2", "F4"), "action_limit": (400.0, 400.0, 80.0),
         "action_period_s": 0.005, "reward": {"target_error": 0.5, "effort": 0.2}},
        {"terminate_distance_m": 2.5, "reward": {"termination": 10.0}},  # F3, F5 leave after one step
    ],
    ids=["direct-all", "residual-two", "early-termination"],
)
def test_parallel_api_test(options) -> None:
    from pettingzoo.test import parallel_api_test

    env = make_parallel_env("paper", duration_s=0.05, **options)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=100)  # 50 steps (or 10) end the episode before 100 cycles
    assert not [str(w.message) for w in caught]  # PettingZoo warns about every API deviation it finds


@NEEDS_PZ
def test_parallel_seed_test_and_whole_episodes_are_deterministic() -> None:
    from pettingzoo.test import parallel_seed_test

    def make():
        return make_parallel_env("paper", duration_s=0.03, mode="residual", action_limit=(300.0, 300.0, 60.0))

    parallel_seed_test(make, num_cycles=30)  # (it compares the first step only: it stops once any key exists)

    def episode(env, seed):
        for i, a in enumerate(env.possible_agents):
            env.action_space(a).seed(100 + i)
        return rollout(env, lambda k, agents: {a: env.action_space(a).sample() for a in agents}, seed=seed)

    env1, env2 = make(), make()
    first, again, other = episode(env1, 7), episode(env2, 7), episode(env1, 8)
    assert len(first) == len(again) == 31
    from gymnasium.utils.env_checker import data_equivalence

    assert all(data_equivalence(x, y) for x, y in zip(first, again, strict=True))
    # another seed gives other disturbances (so the check above could fail); the initial state is the file's
    assert data_equivalence(first[0][0], other[0][0])
    assert not data_equivalence(first[-1][0], other[-1][0])
    # an unseeded reset after a seeded one draws the next scenario seed: reproducible too
    env1.reset(seed=5)
    env2.reset(seed=5)
    assert env1.reset()[1]["F1"]["seed"] == env2.reset()[1]["F1"]["seed"] != 5


# ---------------------------------------------------------------------------- each agent sees only its inbox
@NEEDS_PZ
def test_observation_is_the_inbox_and_a_non_neighbour_cannot_change_it() -> None:
    env = make_parallel_env("paper", duration_s=0.05)
    obs, _ = env.reset()
    o1 = obs["F1"]
    assert env.observation_space("F1").contains(o1)
    assert o1["neighbour_leader"].tolist() == [0.0, 1.0]  # F5 then L1: followers first, scenario order
    loop = env._physics.loop
    eta, _ = loop.plant.state()
    np.testing.assert_array_equal(o1["neighbour_eta"][0], eta[4])  # F5's broadcast pose
    np.testing.assert_array_equal(o1["neighbour_eta"][1], loop.leaders_step(0)[0][0])  # L1's phi
    before = {a: env.observe(a) for a in env.possible_agents}
    # move and spin the non-neighbour F3 in the plant itself: F1's observation is the same bit for bit,
    # F4 (which hears F3) sees it
    data = loop.plant.data
    data.joint(f"{NON_NEIGHBOUR_OF_F1}/x").qpos[0] += 3.0
    data.joint(f"{NON_NEIGHBOUR_OF_F1}/yaw").qvel[0] += 0.5
    after = {a: env.observe(a) for a in env.possible_agents}
    for key in before["F1"]:
        assert after["F1"][key].tobytes() == before["F1"][key].tobytes(), key
    assert after[OUT_NEIGHBOUR_OF_F3]["neighbour_eta"][1, 0] == before[OUT_NEIGHBOUR_OF_F3]["neighbour_eta"][1, 0] + 3.0
    assert not np.array_equal(after[OUT_NEIGHBOUR_OF_F3]["z1"], before[OUT_NEIGHBOUR_OF_F3]["z1"])
    assert not np.array_equal(after["F3"]["nu"], before["F3"]["nu"])
    # the global state, for centralised critics, is the only place that holds everything
    state = env.state()
    assert env.state_space.contains(state) and state.shape == (6 * 5 + 6 * 3 + 1,)
    np.testing.assert_array_equal(state[:15].reshape(5, 3), loop.plant.state()[0])


@NEEDS_PZ
def test_a_non_neighbours_action_does_not_reach_the_next_observation() -> None:
    """Direct thrust on every follower: one step with a different action of F3 only. The vehicles are separate
    bodies, so after one step F1's observation (its own state, F5's and L1's) is the same bit for bit."""

    def one_step(tau_f3):
        env = make_parallel_env("paper", duration_s=0.05)
        env.reset(seed=2)
        actions = {a: np.array([100.0, -50.0, 10.0]) for a in env.agents}
        actions[NON_NEIGHBOUR_OF_F1] = tau_f3
        return env.step(actions)[0]

    a, b = one_step(np.zeros(3)), one_step(np.array([2000.0, 2000.0, 500.0]))
    for key in a["F1"]:
        assert a["F1"][key].tobytes() == b["F1"][key].tobytes(), key
    assert not np.array_equal(a[OUT_NEIGHBOUR_OF_F3]["neighbour_eta_dot"], b[OUT_NEIGHBOUR_OF_F3]["neighbour_eta_dot"])


# ---------------------------------------------------------------------------- run, rewards, terminations
@NEEDS_PZ
@pytest.mark.parametrize("native", ["1", "0"])
def test_zero_residual_reproduces_run_bit_for_bit_and_z1_is_the_laws(monkeypatch, native: str) -> None:
    monkeypatch.setenv("AUV_MUJOCO_NATIVE", native)  # run's and step's loop bodies, native and Python
    sc = load_scenario("paper").with_overrides(duration_s=0.3)
    env = make_parallel_env(sc, mode="residual")
    steps = rollout(env, zeros)
    assert len(steps) == 301 and all(steps[-1][3].values())  # truncated at the duration
    assert all(env.observation_space(a).contains(o) for s in steps for a, o in s[0].items())
    got, ref = env.episode_result(), ClosedLoop(sc).run()
    assert got.status == ref.status == "ok" and got.steps == ref.steps == 300
    assert set(got.arrays) == set(ref.arrays)
    for key, arr in ref.arrays.items():
        assert got.arrays[key].shape == arr.shape and got.arrays[key].tobytes() == arr.tobytes(), key
    # an agent's z1, computed from its inbox alone, is the z1 its law computed (recorded every step) bit for
    # bit: the sums run over the same terms in the same order, the law's masked-out ones adding exact zeros
    z1_obs = np.array([[s[0][a]["z1"] for a in env.possible_agents] for s in steps[:-1]])  # (300, 5, 3)
    assert z1_obs.tobytes() == ref.arrays["z1"].tobytes()


@NEEDS_PZ
def test_rewards_are_each_followers_own_terms_or_the_fleets() -> None:
    sc = load_scenario("paper").with_overrides(duration_s=0.02)
    w = {"hull_distance": 1.0, "target_error": 0.5, "effort": 0.2}
    env = make_parallel_env(sc, mode="residual", reward=w)
    steps = rollout(env, zeros)
    res = env.episode_result().arrays  # as run records them, (K, M) or (K, M, 3)
    lim = np.array(env.scenario.agent.action_limit)
    names = env.possible_agents
    for k in (1, 10):  # the observation after step k - 1 is the state at step k
        _, rewards, _, _, infos = steps[k]
        target = metrics.target_error(res["eta"][k], res["target_eta"][k])
        for i, a in enumerate(names):
            terms = infos[a]["reward_terms"]
            assert list(terms) == list(REWARD_TERMS)
            assert terms["hull_distance"] == -res["hull_distance_m"][k, i]  # bit for bit
            assert terms["target_error"] == -0.5 * target[i]
            # effort: the thrust applied over step k - 1 (the law's: zero residual), as recorded
            effort = np.sum((res["tau"][k - 1, i] / lim) ** 2)
            assert terms["effort"] == pytest.approx(-0.2 * effort, rel=1e-12) and terms["effort"] < 0.0
            assert terms["termination"] == 0.0 and rewards[a] == sum(terms.values())
        assert len(set(rewards.values())) == len(names)  # each its own
    team = make_parallel_env(sc, mode="residual", reward=dict(w, average_over="all"))
    _, rewards, _, _, infos = rollout(team, zeros)[10]
    assert len(set(rewards.values())) == 1  # one shared reward: the fleet's means
    assert infos["F1"]["reward_terms"]["hull_distance"] == -np.mean(res["hull_distance_m"][10])


@NEEDS_PZ
def test_an_agent_leaving_the_hull_is_terminated_alone() -> None:
    env = make_parallel_env("paper", duration_s=0.02, mode="residual", terminate_distance_m=2.5,
                            reward={"termination": 10.0})
    env.reset()
    _, _, terminated, truncated, infos = env.step(zeros(0, env.agents))
    # at t = 0 F3 and F5 are 3.17 m and 3.03 m from the leaders' hull, the others at most 2.29 m
    assert [a for a, t in terminated.items() if t] == ["F3", "F5"] and not any(truncated.values())
    assert infos["F3"]["status"] == "terminated" and "F3 is 3.1" in infos["F3"]["reason"]
    assert infos["F3"]["reward_terms"]["termination"] == -10.0 and infos["F1"]["reward_terms"]["termination"] == 0.0
    assert env.agents == ["F1", "F2", "F4"]
    steps = rollout_from(env)
    assert len(steps) == 19 and all(steps[-1][3].values()) and set(steps[-1][3]) == {"F1", "F2", "F4"}
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})


def rollout_from(env):
    out = []
    while env.agents:
        out.append(env.step(zeros(0, env.agents)))
    return out


@NEEDS_PZ
def test_divergence_terminates_every_agent_with_finite_observations() -> None:
    # direct mode, 1e12 N of surge on F2 from an action limit that allows it: the plant diverges
    env = make_parallel_env("paper", duration_s=0.05, action_limit=(1e12, 1e12, 1e12))
    env.reset()
    for _ in range(50):
        actions = zeros(0, env.agents)
        actions["F2"] = np.array([1e12, 0.0, 0.0])
        obs, _, terminated, truncated, infos = env.step(actions)
        if any(terminated.values()):
            break
    assert all(terminated.values()) and not any(truncated.values()) and env.agents == []
    assert "diverged" in infos["F1"]["reason"]
    assert all(np.isfinite(o[k]).all() for o in obs.values() for k in o)
    assert env.episode_result().status == "diverged"


# ---------------------------------------------------------------------------- errors and the extra
@NEEDS_PZ
def test_bad_actions_and_options_are_refused_with_a_clear_error() -> None:
    env = make_parallel_env("paper", duration_s=0.05)
    env.reset()
    good = zeros(0, env.agents)
    cases = [
        ({**good, "F9": np.zeros(3)}, "unknown agent 'F9'"),
        ({a: v for a, v in good.items() if a != "F2"}, "no action for F2"),
        ({**good, "F2": np.zeros(2)}, r"action for F2: expected 3 real numbers .* got shape \(2,\)"),
        ({**good, "F2": np.array([1j, 0, 0])}, "action for F2: expected 3 real numbers .* of complex128"),
        ({**good, "F2": np.array([np.nan, 0.0, 0.0])}, "action for F2: surge tau_u is nan"),
        ({**good, "F4": np.array([0.0, 0.0, 501.0])}, r"action for F4: yaw tau_r = 501 N m is beyond the limit"),
    ]
    for actions, message in cases:
        with pytest.raises(ActionError, match=message):
            env.step(actions)
    assert env.step(good)[4]["F1"]["t_s"] == pytest.approx(0.001)  # nothing was stepped before
    with pytest.raises(ConfigError, match="make_parallel_env: unknown agent option 'folowers'"):
        make_parallel_env("paper", folowers=("F1",))
    with pytest.raises(ConfigError, match="agent.observe_target: not available"):
        make_parallel_env("paper", observe_target=True)
    with pytest.raises(ConfigError, match="unknown follower 'F7'"):
        make_parallel_env("paper", followers=("F7",))


def test_missing_pettingzoo_is_one_line_naming_the_extra(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pettingzoo", None)  # import pettingzoo raises ImportError
    with pytest.raises(MissingExtraError, match=r"^make_parallel_env needs PettingZoo.*"
                       r"pip install 'auv-mujoco\[pettingzoo\]'$"):
        make_parallel_env("paper")


def test_importing_the_package_imports_no_optional_extra() -> None:
    code = ("import sys, auv_mujoco, auv_mujoco.envs, auv_mujoco.envs.containment; "
            "print(sorted(m for m in ('pettingzoo', 'gymnasium') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@NEEDS_PZ
def test_the_docs_example_runs(capsys) -> None:
    text = (Path(__file__).resolve().parents[1] / "docs" / "learning.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.DOTALL).group(1)
    exec(compile(code, "docs/learning.md", "exec"), {})  # noqa: S102 - our own documentation
    assert capsys.readouterr().out.strip() == "ok"


@NEEDS_PZ
# the 1000-follower swarm in the full-length pass (marked slow); tests/test_scenarios.py runs it briefly by default
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "swarm" else n
                                  for n in shipped_scenarios()])
def test_every_shipped_scenario(name: str, short_run) -> None:
    """Any scenario file: observations lie in their spaces, and zero residuals on every follower are `run`."""
    sc, ref = short_run(name)
    env = make_parallel_env(sc, mode="residual")
    steps = rollout(env, zeros)
    assert len(steps) == SHORT_RUN_PERIODS.get(name, 20) + 1 and all(steps[-1][3].values())
    assert all(env.observation_space(a).contains(o) for s in steps for a, o in s[0].items())
    for key, arr in ref.arrays.items():
        assert env.episode_result().arrays[key].tobytes() == arr.tobytes(), key


@NEEDS_PZ
def test_agents_observe_the_channels_held_messages_and_their_age() -> None:
    """With a non-ideal network an agent's inbox is what its channel delivered: ages grow between broadcasts."""
    import dataclasses

    from auv_mujoco.envs import make_parallel_env
    from auv_mujoco.resources import scenarios_dir
    from auv_mujoco.scenario.load import loads_scenario

    text = (scenarios_dir() / "paper.toml").read_text().replace(
        "\n[controller]\n", '\nbroadcast_period_s = 0.1\nlatency = { kind = "fixed", value_s = 0.02 }\n\n[controller]\n', 1)
    sc = loads_scenario(text)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration_s=0.3))
    env = make_parallel_env(sc, mode="residual")
    env.reset(seed=1)
    ages = []
    for _ in range(150):
        obs, *_ = env.step({a: np.zeros(3) for a in env.agents})
        ages.append(obs["F1"]["neighbour_age_s"].copy())
    ages = np.array(ages)
    assert ages.max() > 0.09 and ages.min() >= 0.0  # stale between broadcasts (0.1 s period + 0.02 s latency)
    assert np.any(np.diff(ages[:, 0]) < 0)  # and refreshed when a message arrives
