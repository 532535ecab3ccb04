"""Roll out a zero-action and a random policy in the learning environment and compare them with PNDSC.

Each policy runs one episode of ``auv_mujoco.envs.containment.ContainmentEnv`` on the scenario; PNDSC is ``run`` of the
same scenario and seed (``ClosedLoop.run``). The metrics are ``compute_summary`` of each recording, so they
are the numbers ``auv-mujoco run`` writes to metrics.json (``n/a``: undefined, e.g. never settled), plus the
episode's return (PNDSC's: that of a zero residual, which reproduces ``run``) and the mean distance to the
leaders' hull over the run.

    python examples/rollout_policies.py                       # paper scenario, 10 s, all followers, direct
    python examples/rollout_policies.py --duration 5 --followers F2,F4 --mode residual --action-period 0.01

With ``--mode residual`` the zero policy is PNDSC itself (its row equals PNDSC's, bit for bit).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.envs.containment import make_env
from auv_mujoco.errors import AuvMujocoError
from auv_mujoco.loop.closed_loop import ClosedLoop, RunResult
from auv_mujoco.scenario.load import load_scenario

COLUMNS = (
    ("status", "status", "{}"),
    ("return", "return", "{:.4g}"),
    ("settle_time_s", "settle s", "{:.3f}"),
    ("max_hull_distance_m", "max hull m", "{:.4f}"),
    ("max_target_error_m", "max target m", "{:.4f}"),
    ("max_z1_norm", "max |z1|", "{:.4f}"),
    ("mean_hull_distance_m", "mean hull m", "{:.4f}"),
    ("tau_peak_N", "peak |tau| N", "{:.1f}"),
    ("tau_l2", "L2 |tau|", "{:.1f}"),
)


def row(result: RunResult, episode_return: float | None) -> dict[str, object]:
    out = compute_summary(result)
    out["return"] = episode_return
    hull = result.arrays["hull_distance_m"]
    out["mean_hull_distance_m"] = float(np.mean(hull)) if hull.size else None
    return out


def rollout(env, policy) -> tuple[RunResult, float]:
    ts = env.reset()
    total = 0.0
    while not ts.last():
        ts = env.step(policy(ts.observation))
        total += ts.reward
    return env.episode_result(), total


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "scenario", nargs="?", default="paper", help="scenario file or shipped name (default paper)"
    )
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per episode (default 10)")
    p.add_argument("--seed", type=int, default=None, help="scenario seed (default: the file's)")
    p.add_argument(
        "--followers", default=None, help="comma-separated agent followers (default: [agent] or all)"
    )
    p.add_argument(
        "--mode", choices=("direct", "residual"), default=None, help="default: the [agent] table's"
    )
    p.add_argument("--action-period", type=float, default=None, help="s an action is held (default: [agent])")
    p.add_argument("--policy-seed", type=int, default=0, help="seed of the random policy")
    args = p.parse_args(argv)
    try:
        sc = load_scenario(args.scenario).with_overrides(duration_s=args.duration, seed=args.seed)
        agent = {}
        if args.followers:
            agent["followers"] = tuple(s.strip() for s in args.followers.split(",") if s.strip())
        if args.mode:
            agent["mode"] = args.mode
        if args.action_period is not None:
            agent["action_period_s"] = args.action_period
        env = make_env(sc, **agent)
    except AuvMujocoError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    spec = env.action_spec()
    rng = np.random.default_rng(args.policy_seed)
    mode = env.scenario.agent.mode
    print(
        f"scenario {sc.name}: {args.duration:g} s, seed {env.seed}, agent drives "
        f"{', '.join(env.agent_followers)} ({mode}), an action every {env.control_timestep():g} s, "
        f"|a| <= {list(env.scenario.agent.action_limit)} [N, N, N m]"
    )

    rows: list[tuple[str, dict[str, object], float]] = []
    t0 = time.perf_counter()
    ref = ClosedLoop(sc).run()
    wall = time.perf_counter() - t0
    # The reward depends only on the state and the applied thrust, so PNDSC's return is that of a zero
    # residual (whose recording is `run`'s, bit for bit).
    law, law_return = rollout(make_env(sc, **{**agent, "mode": "residual"}), lambda obs: np.zeros(spec.shape))
    same = all(np.array_equal(law.arrays[k], v, equal_nan=True) for k, v in ref.arrays.items())
    name = f"{sc.controller.kind.upper()} (run)" + ("" if same else " [env differs!]")
    rows.append((name, row(ref, law_return), wall))
    policies = {
        f"zero action ({mode})": lambda obs: np.zeros(spec.shape),
        f"random ({mode})": lambda obs: rng.uniform(spec.minimum, spec.maximum),
    }
    for name, policy in policies.items():
        t0 = time.perf_counter()
        result, ret = rollout(env, policy)
        rows.append((name, row(result, ret), time.perf_counter() - t0))

    def fmt(value: object, pattern: str) -> str:
        return "n/a" if value is None else pattern.format(value)

    width = max(len(name) for name, _, _ in rows)
    head = [f"{'policy':<{width}}"] + [f"{label:>12}" for _, label, _ in COLUMNS] + [f"{'wall s':>8}"]
    print("  ".join(head))
    for name, values, wall in rows:
        cells = [f"{name:<{width}}"] + [f"{fmt(values.get(key), pat):>12}" for key, _, pat in COLUMNS]
        print("  ".join(cells + [f"{wall:>8.2f}"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
