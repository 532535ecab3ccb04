"""The obstacle-avoidance sonar of the safety filter (``[controller.safety] sonar_range_m``; docs/bodies.md).

Each follower whose safety filter has a sonar (range > 0) gets, before its law's step, the range and the
body-frame bearing of every other vehicle (follower or leader) whose centre lies within that range, each with
Gaussian noise (``sonar_range_sigma_m``, ``sonar_bearing_sigma_rad``) drawn from its own stream
(auv_mujoco.world.disturbances.stream(seed, "sonar", follower): adding a sonar moves no other stream). The
reading is handed to the follower's ``SafeLaw`` (controllers.safety) as ``sonar`` (K, 2) [range m, bearing rad]:
what a real sonar gives, not the other vehicles' identities or velocities.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from auv_mujoco.world.disturbances import stream
from controllers.interface import Law
from controllers.safety import SafeLaw

__all__ = ["Sonar"]


class Sonar:
    """The sonars of the followers whose laws are SafeLaw objects with a sonar range."""

    def __init__(self, laws: Sequence[Law], names: Sequence[str], seed: int) -> None:
        self.users = [i for i, law in enumerate(laws) if isinstance(law, SafeLaw) and law.safety.sonar_range_m > 0]
        self.laws = laws
        self.names = tuple(names)
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        self.rng = {i: stream(self.seed, "sonar", self.names[i]) for i in self.users}

    @property
    def active(self) -> bool:
        return bool(self.users)

    def sense(self, eta: np.ndarray, leaders_eta: np.ndarray) -> None:
        """Give each sonar user its reading of this step, from the true poses (M, 3) and (L, 3)."""
        pos = np.concatenate((eta[:, :2], leaders_eta[:, :2]))
        for i in self.users:
            law = self.laws[i]
            s = law.safety
            d = pos - eta[i, :2]
            rng = np.hypot(d[:, 0], d[:, 1])
            seen = np.flatnonzero((rng <= s.sonar_range_m) & (np.arange(len(pos)) != i))
            bearing = np.arctan2(d[seen, 1], d[seen, 0]) - eta[i, 2]
            noise = self.rng[i].standard_normal((len(seen), 2))
            law.sonar = np.column_stack((rng[seen] + s.sonar_range_sigma_m * noise[:, 0],
                                         bearing + s.sonar_bearing_sigma_rad * noise[:, 1]))
