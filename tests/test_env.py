"""The learning environment: dm_env conformance, Gymnasium's checker, determinism, reward terms, exact
reproduction of `run` by a zero residual, and refused actions. Short episodes (0.05-0.3 s simulated)."""

from __future__ import annotations

import dataclasses
import re
import tomllib
import warnings

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from conftest import SHORT_RUN_PERIODS
from dm_control.rl import control
from dm_env import test_utils

from auv_mujoco.analysis import metrics
from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.envs.containment import REWARD_TERMS, ActionError, ContainmentEnv, FleetPhysics, make_env
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.resources import scenarios_dir
from auv_mujoco.scenario.load import load_scenario, loads_scenario, shipped_scenarios
from auv_mujoco.scenario.model import AgentSpec, RewardSpec
from auv_mujoco.scenario.reference import reference_table
from auv_mujoco.scenario.write import dump_scenario

PAPER_TEXT = (scenarios_dir() / "paper.toml").read_text()

TWO_AGENTS = """
[agent]
followers = ["F2", "F4"]
mode = "residual"
action_limit = [400.0, 400.0, 80.0]
action_period_s = 0.01

[agent.reward]
hull_distance = 1.0
target_error = 0.5
effort = 0.2
"""

CURRENT = """
[current]
speed_mps = 0.2
direction_rad = 0.7
speed_sigma_mps = 0.05
direction_sigma_rad = 0.1
"""


def scenario(extra: str = "", duration_s: float = 0.2):
    return loads_scenario(PAPER_TEXT + extra, source="paper+agent.toml").with_overrides(duration_s=duration_s)


def random_actions(env: ContainmentEnv, n: int, seed: int = 0) -> list[np.ndarray]:
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    return [rng.uniform(spec.minimum, spec.maximum) for _ in range(n)]


def rollout(env: ContainmentEnv, actions) -> list[dm_env.TimeStep]:
    out = [env.reset()]
    for a in actions:
        out.append(env.step(a))
        if out[-1].last():
            break
    return out


# ---------------------------------------------------------------------------- dm_env's own tests
class PaperEnvConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """The paper scenario as shipped (no [agent] table: the agent drives all five followers, direct)."""

    def make_object_under_test(self):
        return ContainmentEnv("paper", duration_s=0.05)

    def make_action_sequence(self):
        rng = np.random.default_rng(1)
        spec = self.environment.action_spec()
        for _ in range(60):  # 50 steps per episode: crosses an episode end
            yield rng.uniform(spec.minimum, spec.maximum)


class TwoAgentsConformance(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """Two agent followers (F2, F4), residual on PNDSC, an action every 10 control periods."""

    def make_object_under_test(self):
        return ContainmentEnv(scenario(TWO_AGENTS))

    def make_action_sequence(self):
        rng = np.random.default_rng(2)
        spec = self.environment.action_spec()
        for _ in range(25):  # 20 steps per episode
            yield rng.uniform(spec.minimum, spec.maximum)


def test_built_on_dm_control_pieces() -> None:
    env = ContainmentEnv(scenario(TWO_AGENTS))
    assert isinstance(env, control.Environment)
    phys = env.physics
    assert isinstance(phys, FleetPhysics)
    # the Physics is the ClosedLoop's own MuJoCo data and model, not a copy
    assert phys.data.ptr is phys.loop.plant.data and phys.model.ptr is phys.loop.plant.model
    # ... and the same model compiling the composed MJCF gives (byte for byte)
    from dm_control.mujoco import Physics

    def model_bytes(m):
        import mujoco

        buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
        mujoco.mj_saveModel(m, None, buf)
        return buf

    xml_model = Physics.from_xml_string(phys.loop.scene.xml).model.ptr
    np.testing.assert_array_equal(model_bytes(xml_model), model_bytes(phys.model.ptr))
    assert env.control_timestep() == pytest.approx(0.01)
    assert env.agent_followers == ("F2", "F4")
    assert phys.named.data.qpos["F2/x"].shape == (1,)  # dm_control's named indexing works


# ---------------------------------------------------------------------------- Gymnasium
def test_gymnasium_check_env() -> None:
    gymnasium = pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from auv_mujoco.envs.gymnasium_adapter import ENV_ID, GymContainmentEnv

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = gymnasium.make(
            ENV_ID,
            duration_s=0.2,
            followers=("F2", "F4"),
            mode="residual",
            action_period_s=0.01,
            disable_env_checker=True,
        ).unwrapped
        assert env.spec is not None  # so check_env also compares seeded resets and builds it again
        check_env(env)
        check_env(GymContainmentEnv("paper", duration_s=0.05))  # built directly, all five followers
    # only the (true) unbounded positions and velocities are warned about
    other = [
        str(w.message)
        for w in caught
        if "infinity" not in str(w.message) and "not having a spec" not in str(w.message)
    ]
    assert not other, other
    assert isinstance(env.observation_space, gymnasium.spaces.Dict)
    assert "reward_terms" not in env.observation_space.spaces
    assert env.action_space.shape == (2, 3)


def test_gymnasium_seed_is_the_scenario_seed_and_episode_ends() -> None:
    pytest.importorskip("gymnasium")
    from auv_mujoco.envs.gymnasium_adapter import GymContainmentEnv

    env = GymContainmentEnv(scenario(TWO_AGENTS, duration_s=0.05), action_period_s=None)
    _, info = env.reset()
    assert info["seed"] == env.dm_env.scenario.simulation.seed == 1  # the file's seed first
    _, info = env.reset(seed=7)
    assert info["seed"] == 7 and env.dm_env.seed == 7
    zero = np.zeros(env.action_space.shape)
    steps, last = 0, None
    while True:
        _, reward, terminated, truncated, info = env.step(zero)
        steps += 1
        assert reward == pytest.approx(sum(info["reward_terms"].values()), rel=1e-12, abs=1e-15)
        if terminated or truncated:
            last = (terminated, truncated)
            break
    assert steps == 50 and last == (False, True) and info["t_s"] == pytest.approx(0.05)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(zero)
    # seed 7 with a zero residual is `run` with seed 7
    ref = ClosedLoop(scenario(TWO_AGENTS, duration_s=0.05).with_overrides(seed=7)).run()
    got = env.dm_env.episode_result()
    np.testing.assert_array_equal(got.arrays["tau_w"], ref.arrays["tau_w"])
    np.testing.assert_array_equal(got.arrays["eta"], ref.arrays["eta"])


# ---------------------------------------------------------------------------- determinism
def test_same_seed_and_actions_same_observations() -> None:
    sc = scenario(TWO_AGENTS + CURRENT)
    env_a, env_b = ContainmentEnv(sc), ContainmentEnv(sc)
    actions = random_actions(env_a, 20, seed=5)
    run_a, run_b = rollout(env_a, actions), rollout(env_b, actions)
    again = rollout(env_a, actions)  # the same env, a second episode
    assert len(run_a) == 21 and run_a[-1].last()
    for x, y, z in zip(run_a, run_b, again, strict=True):
        assert x.step_type == y.step_type == z.step_type and x.reward == y.reward == z.reward
        for k in x.observation:
            assert x.observation[k].tobytes() == y.observation[k].tobytes() == z.observation[k].tobytes(), k
    env_a.seed = 2  # another seed: other disturbances and current, other velocities
    other = rollout(env_a, actions)
    assert not np.array_equal(other[-1].observation["nu"], run_a[-1].observation["nu"])


def test_reward_terms_add_up_and_are_the_documented_quantities() -> None:
    sc = scenario(TWO_AGENTS.replace("action_period_s = 0.01\n", ""), duration_s=0.1)
    env = ContainmentEnv(sc)
    steps = rollout(env, random_actions(env, 100, seed=3))
    res = env.episode_result().arrays
    w, rows, lim = sc.agent.reward, [1, 3], np.array(sc.agent.action_limit)
    assert steps[0].observation["reward_terms"].tolist() == [0.0] * len(REWARD_TERMS)
    for k, ts in enumerate(steps[1:], start=1):
        terms = ts.observation["reward_terms"]
        assert ts.reward == pytest.approx(float(np.sum(terms)), rel=1e-12, abs=1e-15)
        assert terms[3] == 0.0
        # effort: the thrust applied over step k-1, as recorded
        effort = np.mean(np.sum((res["tau"][k - 1, rows] / lim) ** 2, axis=1))
        assert terms[2] == pytest.approx(-w.effort * effort, rel=1e-12)
        if k < len(res["t_s"]):  # the state at the end of the step is the next recorded sample
            assert terms[0] == -w.hull_distance * np.mean(res["hull_distance_m"][k, rows])  # bit for bit
            target = metrics.target_error(res["eta"][k, rows], res["target_eta"][k, rows])
            assert terms[1] == pytest.approx(-w.target_error * np.mean(target), rel=1e-12)
    assert any(ts.observation["reward_terms"][0] < 0 for ts in steps[1:])  # the followers start outside


def test_reward_averaged_over_the_whole_fleet() -> None:
    env = make_env(
        scenario(duration_s=0.02), followers=("F1",), reward={"average_over": "all", "effort": 0.0}
    )
    steps = rollout(env, [np.zeros((1, 3))] * 100)
    hull = env.episode_result().arrays["hull_distance_m"]
    for k, ts in enumerate(steps[1:-1], start=1):
        assert ts.observation["reward_terms"][0] == -np.mean(hull[k])  # all five followers
        assert ts.observation["reward_terms"][2] == 0.0 and ts.reward == ts.observation["reward_terms"][0]


# ---------------------------------------------------------------------------- zero residual == run
@pytest.mark.parametrize(
    ("extra", "period", "native"),
    [("", None, "1"), ("", None, "0"), ("", 0.01, "1"), (CURRENT, 0.002, "1"), (CURRENT, 0.002, "0")],
    ids=[
        "every-control-period",
        "every-control-period-python",
        "held-10-periods",
        "with-current",
        "with-current-python",
    ],
)
def test_zero_residual_reproduces_run_bit_for_bit(
    monkeypatch, extra: str, period: float | None, native: str
) -> None:
    monkeypatch.setenv("AUV_MUJOCO_NATIVE", native)  # run's and step's loop bodies, native and Python
    sc = scenario(extra, duration_s=0.3)
    env = make_env(sc, mode="residual", followers=("F1", "F3", "F5"), action_period_s=period)
    zero = np.zeros(env.action_spec().shape)
    steps = rollout(env, [zero] * 10_000)
    assert steps[-1].last() and steps[-1].discount == 1.0
    got = env.episode_result()
    ref = ClosedLoop(sc).run()
    assert got.status == ref.status == "ok" and got.steps == ref.steps == 300
    assert set(got.arrays) == set(ref.arrays)
    for k, a in ref.arrays.items():
        assert got.arrays[k].shape == a.shape and got.arrays[k].tobytes() == a.tobytes(), k
    assert compute_summary(got)["max_z1_norm"] == compute_summary(ref)["max_z1_norm"]


# the 1000-follower swarm in the full-length pass (marked slow); tests/test_scenarios.py runs it briefly by default
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "swarm" else n
                                  for n in shipped_scenarios()])
def test_every_shipped_scenario(name: str, short_run) -> None:
    """Any scenario file: the spec holds, and a zero residual on every follower is `run` (a few periods)."""
    sc, ref = short_run(name)
    env = make_env(sc, mode="residual", followers=None)
    spec = env.observation_spec()
    steps = rollout(env, [np.zeros(env.action_spec().shape)] * 100)
    assert len(steps) == SHORT_RUN_PERIODS.get(name, 20) + 1 and steps[-1].last()
    for ts in steps:
        for k, s in spec.items():
            s.validate(ts.observation[k])
    for k, a in ref.arrays.items():
        assert env.episode_result().arrays[k].tobytes() == a.tobytes(), k


def test_direct_mode_applies_the_action() -> None:
    sc = scenario(duration_s=0.05)
    env = make_env(sc, followers=("F2",), mode="direct")
    a = np.array([[300.0, -200.0, 50.0]])
    rollout(env, [a] * 3)
    tau = env.episode_result().arrays["tau"]
    ref_tau0 = ClosedLoop(sc).run().arrays["tau"][0]
    np.testing.assert_array_equal(tau[:3, 1], np.repeat(a, 3, axis=0))
    np.testing.assert_array_equal(tau[0, [0, 2, 3, 4]], ref_tau0[[0, 2, 3, 4]])  # the others: their law


# ---------------------------------------------------------------------------- observations
def test_observation_is_what_the_follower_receives() -> None:
    env = make_env(scenario(duration_s=0.05), followers=("F4", "F1"))
    ts = rollout(env, [np.zeros((2, 3))] * 7)[-1]
    obs = ts.observation
    assert "target_eta" not in obs  # not observed unless the scenario allows it
    loop = env.physics.loop
    eta, nu = loop.plant.state()
    msg = loop.messages(loop.k, eta, nu)
    for c, i in enumerate((3, 0)):
        np.testing.assert_array_equal(obs["eta"][c], eta[i])
        np.testing.assert_array_equal(obs["nu"][c], nu[i])
        a = msg.adjacency[i]
        np.testing.assert_array_equal(obs["follower_weight"][c], a[:5])
        np.testing.assert_array_equal(obs["leader_weight"][c], a[5:])
        heard = a[:5] != 0
        np.testing.assert_array_equal(obs["follower_eta"][c][heard], msg.follower_eta[heard])
        np.testing.assert_array_equal(obs["follower_nu"][c][heard], msg.follower_nu[heard])
        assert not obs["follower_eta"][c][~heard].any() and not obs["follower_nu"][c][~heard].any()
        lheard = a[5:] != 0
        np.testing.assert_array_equal(obs["leader_phi"][c][lheard], msg.leader_phi[lheard])
        np.testing.assert_array_equal(obs["leader_phi_dot"][c][lheard], msg.leader_phi_dot[lheard])
        assert not obs["leader_phi"][c][~lheard].any()
    assert obs["t_s"][0] == pytest.approx(0.007)
    seen = make_env(scenario(duration_s=0.05), followers=("F4",), observe_target=True)
    first = seen.reset().observation
    np.testing.assert_array_equal(first["target_eta"][0], seen.physics.loop.graph.targets(loop.leaders_step(0)[0])[3])
    assert set(seen.observation_spec()) == set(first)


# ---------------------------------------------------------------------------- refused actions
def test_bad_actions_are_refused_with_a_clear_error() -> None:
    env = make_env(scenario(duration_s=0.05), followers=("F2", "F4"), action_limit=(100.0, 100.0, 20.0))
    env.reset()
    env.step(np.zeros((2, 3)))
    t = env.physics.time()
    cases = [
        (
            np.array([[0.0, 0.0, 0.0], [0.0, 150.0, 0.0]]),
            r"F4: sway tau_v = 150 N is beyond the limit \+-100 N",
        ),
        (np.array([[0.0, 0.0, -20.5], [0.0, 0.0, 0.0]]), r"F2: yaw tau_r = -20.5 N m is beyond the limit"),
        (np.array([[np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]]), r"F2: surge tau_u is nan, not a finite number"),
        (np.array([[0.0, 0.0, 0.0], [np.inf, 0.0, 0.0]]), r"F4: surge tau_u is inf"),
        (np.zeros(6), r"expected shape \(2, 3\)"),
        ("push", r"expected a numeric array"),
    ]
    for action, msg in cases:
        with pytest.raises(ActionError, match=msg):
            env.step(action)
    assert env.physics.time() == t  # nothing was stepped
    assert issubclass(ActionError, ValueError)


def test_clip_clips_but_still_refuses_non_finite() -> None:
    env = make_env(
        scenario(duration_s=0.05), followers=("F2",), out_of_bounds="clip", action_limit=(100.0, 100.0, 20.0)
    )
    rollout(env, [np.array([[1e6, -150.0, 5.0]])])
    np.testing.assert_array_equal(env.episode_result().arrays["tau"][0, 1], [100.0, -100.0, 5.0])
    with pytest.raises(ActionError, match="not a finite number"):
        env.step(np.array([[np.nan, 0.0, 0.0]]))


# ---------------------------------------------------------------------------- episode ends
def test_episode_ends_at_the_duration() -> None:
    env = make_env(scenario(duration_s=0.1), action_period_s=0.02)
    steps = rollout(env, [np.zeros((5, 3))] * 100)
    assert len(steps) == 6 and steps[-1].last() and steps[-1].discount == 1.0
    assert [s.step_type for s in steps[1:-1]] == [dm_env.StepType.MID] * 4
    assert steps[-1].observation["t_s"][0] == pytest.approx(0.1)
    assert env.step(np.zeros((5, 3))).first()  # dm_env: the step after LAST starts an episode


def test_terminate_distance_ends_with_discount_zero_and_the_penalty() -> None:
    env = make_env(scenario(duration_s=0.1), terminate_distance_m=0.5, reward={"termination": 50.0})
    steps = rollout(env, [np.zeros((5, 3))] * 100)
    last = steps[-1]
    assert len(steps) == 2 and last.last() and last.discount == 0.0
    assert last.observation["reward_terms"][3] == -50.0
    assert last.reward == pytest.approx(float(np.sum(last.observation["reward_terms"])), rel=1e-12)
    res = env.episode_result()
    assert res.status == "terminated" and "terminate_distance_m" in res.error


@pytest.mark.parametrize("native", ["1", "0"], ids=["native", "python"])
def test_divergence_ends_the_episode_with_a_finite_observation(monkeypatch, native: str) -> None:
    monkeypatch.setenv("AUV_MUJOCO_NATIVE", native)  # both loop bodies of ClosedLoop (if it has two)
    # a real divergence: absurd limits allow a 1e300 N thrust, MuJoCo warns, the loop raises
    env = make_env(scenario(duration_s=0.1), followers=("F3",), action_limit=(1e300, 1e300, 1e300))
    actions = [np.zeros((1, 3))] * 4 + [np.full((1, 3), 1e300)] * 10
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # numpy overflows on the way to the divergence
        steps = rollout(env, actions)
    last = steps[-1]
    assert len(steps) == 6 and last.last() and last.discount == 0.0
    assert all(np.isfinite(v).all() for v in last.observation.values())
    assert last.observation["reward_terms"][3] == -RewardSpec().termination
    assert np.isfinite(last.reward)
    np.testing.assert_array_equal(last.observation["eta"], steps[-2].observation["eta"])  # rewound
    assert last.observation["t_s"][0] == pytest.approx(0.004)
    res = env.episode_result()
    assert res.status == "diverged" and "F3" in res.error
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the recorded 1e300 N overflow the tau norms
        assert compute_summary(res)["status"] == "diverged"
    assert env.step(np.zeros((1, 3))).first()  # and the next episode starts cleanly
    assert env.step(np.zeros((1, 3))).mid()


# ---------------------------------------------------------------------------- configuration
def test_configuration_errors_name_the_problem() -> None:
    sc = scenario(duration_s=0.1)
    with pytest.raises(ConfigError, match=r"agent\.followers: unknown follower 'F9'"):
        make_env(sc, followers=("F9",))
    with pytest.raises(ConfigError, match=r"agent\.action_period_s: must be a whole multiple of 0\.001"):
        make_env(sc, action_period_s=0.0015)
    with pytest.raises(ConfigError, match=r"does not divide the duration"):
        make_env(sc, action_period_s=0.03)
    with pytest.raises(ConfigError, match=r"unknown agent option 'folowers'"):
        make_env(sc, folowers=("F1",))
    with pytest.raises(ConfigError, match=r"agent\.action_limit\[2\]: must be a finite number > 0"):
        make_env(sc, action_limit=(1.0, 1.0, 0.0))
    with pytest.raises(ConfigError, match=r"agent\.reward\.effort: must be a finite number >= 0"):
        make_env(sc, reward={"effort": -1.0})


def test_agent_table_round_trips_and_is_referenced() -> None:
    sc = scenario(TWO_AGENTS)
    assert sc.agent == AgentSpec(
        followers=("F2", "F4"),
        mode="residual",
        action_limit=(400.0, 400.0, 80.0),
        action_period_s=0.01,
        reward=RewardSpec(hull_distance=1.0, target_error=0.5, effort=0.2),
    )
    assert loads_scenario(dump_scenario(sc)) == sc
    assert "[agent]" not in dump_scenario(load_scenario("paper"))  # written only when set
    with pytest.raises(ConfigError, match=r"^x\.toml: agent\.followers\[0\]: unknown follower 'F7'"):
        loads_scenario(PAPER_TEXT + '\n[agent]\nfollowers = ["F7"]\n', source="x.toml")
    rows = {}
    for line in reference_table().splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            rows.setdefault(cells[0].strip("`"), []).append(cells)
    for cls in (AgentSpec, RewardSpec):
        for f in dataclasses.fields(cls):
            if f.name == "reward":
                continue
            assert f.name in rows and all(r[3] for r in rows[f.name]), f.name
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            if default is None:
                assert any(r[2] == "absent" for r in rows[f.name]), f.name
            else:
                documented = [
                    tomllib.loads("x = " + r[2].strip("`"))["x"] for r in rows[f.name] if r[2].startswith("`")
                ]
                assert (list(default) if isinstance(default, tuple) else default) in documented, f.name


def test_example_rollout_script(capsys) -> None:
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "rollout_policies.py"
    main = runpy.run_path(str(script))["main"]
    assert main(["--duration", "0.05", "--followers", "F2,F4", "--action-period", "0.01"]) == 0
    out = capsys.readouterr().out
    assert "PNDSC (run)" in out and "zero action (direct)" in out and "random (direct)" in out
    assert "[env differs!]" not in out
