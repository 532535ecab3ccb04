"""The reward's terms and the early end of an episode (formula: :mod:`auv_mujoco.envs.containment`).

The hull distance is :func:`auv_mujoco.analysis.metrics.hull_distance`, the function that gives the
recorded ``hull_distance_m`` and the summaries, so the reward and the run's metrics agree bit for bit.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from auv_mujoco.analysis import metrics

if TYPE_CHECKING:
    from auv_mujoco.scenario.model import RewardSpec

__all__ = ["REWARD_TERMS", "hull_distance", "reward_terms", "termination_reason"]

REWARD_TERMS = ("hull_distance", "target_error", "effort", "termination")
"""Order of ``observation["reward_terms"]``."""


def hull_distance(eta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(R,) planar distance of the followers' poses ``eta`` (R, 3) to the hull of the leaders' ``phi`` (L, 3), m."""
    return metrics.hull_distance(eta[:, :2], phi[:, :2])


def termination_reason(
    divergence: Exception | None,
    hull_m: np.ndarray | None,
    terminate_distance_m: float | None,
    names: tuple[str, ...],
    t_s: float,
) -> str | None:
    """Why the episode ends early, or None: a divergence, or a follower farther than
    ``terminate_distance_m`` from the leaders' hull (``hull_m`` (R,), m; ``names`` of its rows)."""
    if divergence is not None:
        return str(divergence)
    if terminate_distance_m is not None and np.any(hull_m > terminate_distance_m):
        i = int(np.argmax(hull_m))
        return (
            f"episode terminated at t = {t_s:.3f} s: {names[i]} is {hull_m[i]:.3f} m from the leaders' hull "
            f"(agent.terminate_distance_m = {terminate_distance_m})"
        )
    return None


def reward_terms(
    w: RewardSpec,
    hull_m: np.ndarray | None,
    target_error_m: np.ndarray | None,
    effort: np.ndarray | None,
    terminated: bool,
) -> np.ndarray:
    """The four signed, weighted terms in :data:`REWARD_TERMS` order (their float sum is the reward).

    Args:
        w: the weights.
        hull_m, target_error_m, effort: (R,) per rewarded follower: hull distance (m), distance to the
            target (m), mean ||tau / action_limit||^2 over the step; each may be None when its weight is 0.
        terminated: whether the episode ended early (pays ``-w.termination``).
    """
    terms = np.zeros(len(REWARD_TERMS))
    if w.hull_distance != 0.0:
        terms[0] = -w.hull_distance * float(hull_m.sum() / len(hull_m))  # x.sum() / n is np.mean(x)
    if w.target_error != 0.0:
        terms[1] = -w.target_error * float(target_error_m.sum() / len(target_error_m))
    if w.effort != 0.0:
        terms[2] = -w.effort * float(effort.sum() / len(effort))
    if terminated:
        terms[3] = -w.termination
    return terms
