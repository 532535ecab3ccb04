"""The learning environments' episodes as runs: each episode is one RunSession, so the sinks `run` uses see it
(start at reset, observers fed per control step, ran/finish/close at its end or when it is cut short). Short
episodes of the paper scenario (1 ms control period)."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.envs.containment import make_env
from auv_mujoco.envs.episodes import EPISODE_DIR, episode_run_dirs
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.loop.run_once import RunDirSink, Sink
from auv_mujoco.scenario.load import load_scenario, loads_scenario
from auv_mujoco.scenario.write import dump_scenario
from auv_mujoco.sinks.run_dir import write_json

TWO_AGENTS = {"followers": ("F2", "F4"), "mode": "residual", "action_limit": (400.0, 400.0, 80.0),
              "reward": {"hull_distance": 1.0, "target_error": 0.5, "effort": 0.2}}


def paper(duration_s: float):
    return load_scenario("paper").with_overrides(duration_s=duration_s)


def actions(n: int, rows: int = 2, seed: int = 7) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-1.0, 1.0, (rows, 3)) * [300.0, 300.0, 60.0] for _ in range(n)]


def episode(env, acts) -> list:
    """(step type, reward, discount, observation bytes) of every step of one episode from reset."""
    ts = env.reset()
    out = [(ts.step_type, ts.reward, ts.discount, {k: v.tobytes() for k, v in ts.observation.items()})]
    for a in acts:
        ts = env.step(a)
        out.append((ts.step_type, ts.reward, ts.discount, {k: v.tobytes() for k, v in ts.observation.items()}))
        if ts.last():
            break
    return out


class Log(Sink):
    """A sink and observer that notes every call; ``fail_in`` raises in that step."""

    def __init__(self, calls: list, fail_in: str | None = None) -> None:
        self.calls, self.fail_in = calls, fail_in
        self.interval_s = 0.0  # fed whenever the feed is asked: after every control step
        self.fed: list[tuple[int, int]] = []  # (n_recorded, the loop's recorder count then)
        self.loop = None

    def _note(self, what: str) -> None:
        self.calls.append(what)
        if what == self.fail_in:
            raise RuntimeError(f"fails in {what}")

    def start(self, loop):
        self.loop = loop
        self._note("start")
        return [self]

    def update(self, arrays, n_recorded):
        assert arrays is self.loop.recorder.arrays  # the record itself, growing
        self.fed.append((n_recorded, self.loop.recorder.count))

    def ran(self, result):
        self._note("ran")
        self.status = result.status

    def finish(self, result, summary=None):
        if summary is None:  # the observer's finish
            self.calls.append("observed-finish")
            return
        self.summary = summary
        self._note("finish")

    def close(self):
        self.calls.append("close")


# ---------------------------------------------------------------------------- the run directory of an episode
def test_an_episode_through_a_run_dir_sink_writes_the_loops_record_and_its_summary(tmp_path) -> None:
    env = make_env(paper(0.03), sinks=episode_run_dirs(tmp_path), action_period_s=0.002, **TWO_AGENTS)
    steps = episode(env, actions(100))
    assert len(steps) == 16 and steps[-1][0].name == "LAST"
    d = tmp_path / EPISODE_DIR.format(0)
    assert sorted(p.name for p in d.iterdir()) == ["metrics.json", "scenario.toml", "trajectory.npz"]
    result = env.episode_result()  # the loop's result of what ran (valid until the next reset)
    raw = env.physics.loop.recorder.trimmed()
    with np.load(d / "trajectory.npz") as z:
        for k, a in result.arrays.items():
            assert z[k].dtype == a.dtype and z[k].shape == a.shape and z[k].tobytes() == a.tobytes(), k
        for k, a in raw.items():  # and what the recorder holds, bit for bit
            assert z[k].tobytes() == a.tobytes(), k
    write_json(tmp_path / "expected.json", compute_summary(result))
    assert (d / "metrics.json").read_text() == (tmp_path / "expected.json").read_text()
    metrics = json.loads((d / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["steps"] == 30 and metrics["wall_time_s"] > 0
    assert (d / "scenario.toml").read_text() == dump_scenario(env.scenario)
    # the next episode, with another seed, gets a folder of its own; the first one is left as it was
    first = (d / "trajectory.npz").read_bytes()
    env.seed = 11
    episode(env, actions(100, seed=8))
    d1 = tmp_path / EPISODE_DIR.format(1)
    assert tomllib.loads((d1 / "scenario.toml").read_text())["simulation"]["seed"] == 11
    assert (d / "trajectory.npz").read_bytes() == first
    env.close()


def test_a_zero_residual_episode_writes_the_run_of_the_scenario(tmp_path) -> None:
    """Against ClosedLoop.run, which no environment code touches: the episode's trajectory.npz is `run`'s."""
    sc = paper(0.02)
    env = make_env(sc, sinks=[RunDirSink(tmp_path, "")], mode="residual", followers=None)
    episode(env, [np.zeros((5, 3))] * 100)
    ref = ClosedLoop(sc).run()
    with np.load(tmp_path / "trajectory.npz") as z:
        for k, a in ref.arrays.items():
            assert z[k].tobytes() == a.tobytes(), k


# ---------------------------------------------------------------------------- sinks only observe
def test_sinks_change_no_observation_reward_or_record(tmp_path) -> None:
    acts = actions(100, seed=3)
    bare = make_env(paper(0.03), **TWO_AGENTS)
    calls: list = []
    watched = make_env(paper(0.03), sinks=[Log(calls), RunDirSink(tmp_path, "")], **TWO_AGENTS)
    for _ in range(2):  # two episodes each (the second's reset finds the first one ended)
        assert episode(watched, acts) == episode(bare, acts)
        for k, a in bare.episode_result().arrays.items():
            assert watched.episode_result().arrays[k].tobytes() == a.tobytes(), k


# ---------------------------------------------------------------------------- the lifecycle
def test_an_episode_is_a_session_from_reset_to_its_end_and_close_cuts_one_short() -> None:
    calls: list = []
    log = Log(calls)
    env = make_env(paper(0.01), sinks=[log], action_period_s=0.002, **TWO_AGENTS)
    episode(env, actions(100))
    assert calls == ["start", "observed-finish", "ran", "finish", "close"]
    assert log.status == "ok" and log.summary["steps"] == 10
    # fed after every one of the 10 control periods, with the record as it grew
    assert log.fed == [(k, k) for k in range(1, 11)]
    calls.clear()
    env.reset()
    env.step(actions(1)[0])
    assert calls == ["start"]
    env.close()  # mid-episode: finished as cut short, then closed
    assert calls == ["start", "observed-finish", "ran", "finish", "close"]
    assert log.status == "interrupted" and "close()" in log.summary["error"] and log.summary["steps"] == 2
    env.close()
    assert calls[-1] == "close" and len(calls) == 5  # nothing is open any more


def test_reset_mid_episode_finishes_the_cut_episode_first(tmp_path) -> None:
    env = make_env(paper(0.01), sinks=episode_run_dirs(tmp_path), **TWO_AGENTS)
    env.reset()
    for a in actions(3):
        env.step(a)
    env.reset()
    cut = json.loads((tmp_path / EPISODE_DIR.format(0) / "metrics.json").read_text())
    assert cut["status"] == "interrupted" and cut["steps"] == 3 and "reset()" in cut["error"]
    assert not (tmp_path / EPISODE_DIR.format(1)).exists()  # written when it ends
    env.close()
    assert json.loads((tmp_path / EPISODE_DIR.format(1) / "metrics.json").read_text())["steps"] == 0


@pytest.mark.parametrize("fail_in", ["start", "ran", "finish"])
def test_every_started_sink_is_closed_when_one_raises(fail_in: str) -> None:
    a_calls, b_calls, c_calls = [], [], []
    sinks = [Log(a_calls), Log(b_calls, fail_in=fail_in), Log(c_calls)]
    env = make_env(paper(0.005), sinks=sinks, **TWO_AGENTS)
    with pytest.raises(RuntimeError, match=f"fails in {fail_in}"):
        episode(env, actions(100))
    assert a_calls[-1] == "close" and b_calls[-1] == "close"
    assert c_calls == [] if fail_in == "start" else c_calls[-1] == "close"  # c: never started, or closed
    env.close()  # nothing left open: no sink is called again
    assert a_calls.count("close") == b_calls.count("close") == 1


# ---------------------------------------------------------------------------- the adapters
def test_gymnasium_episodes_end_at_truncation_or_when_reset(tmp_path) -> None:
    gym = pytest.importorskip("auv_mujoco.envs.gymnasium_adapter")
    env = gym.GymContainmentEnv("paper", duration_s=0.005, sinks=episode_run_dirs(tmp_path), followers=("F1",))
    env.reset(seed=4)
    truncated = False
    while not truncated:
        *_, truncated, _ = env.step(np.zeros((1, 3)))
    done = json.loads((tmp_path / EPISODE_DIR.format(0) / "metrics.json").read_text())
    assert done["status"] == "ok" and done["steps"] == 5 and done["seed"] == 4
    env.reset(seed=5)
    env.step(np.zeros((1, 3)))
    env.reset()
    cut = json.loads((tmp_path / EPISODE_DIR.format(1) / "metrics.json").read_text())
    assert cut["status"] == "interrupted" and cut["steps"] == 1 and cut["seed"] == 5
    env.close()


def test_pettingzoo_episode_ends_with_its_last_agent(tmp_path) -> None:
    pytest.importorskip("pettingzoo")
    from auv_mujoco.envs import make_parallel_env

    env = make_parallel_env("paper", duration_s=0.05, terminate_distance_m=0.5, sinks=episode_run_dirs(tmp_path))
    env.reset(seed=1)
    env.step({a: np.zeros(3) for a in env.agents})
    assert env.agents == []  # every follower starts farther than 0.5 m from the leaders' hull
    d = tmp_path / EPISODE_DIR.format(0)
    got = json.loads((d / "metrics.json").read_text())
    assert got["status"] == "terminated" and got["steps"] == 1
    assert got["error"].count("terminate_distance_m") == 5  # one reason per agent
    # scenario.toml holds this environment's own [agent] table, not the wrapped environment's
    assert loads_scenario((d / "scenario.toml").read_text()).agent.terminate_distance_m == 0.5
    env.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == [EPISODE_DIR.format(0)]
