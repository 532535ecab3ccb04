"""Ocean current (beyond the paper): a uniform, irrotational world-frame current V_c acting on every vehicle
through its relative velocity nu_r = nu - R(psi)^T V_c (docs/equations.md).

Speed and direction are each either constant or a Gauss-Markov process (exact discretisation, seeded stream
"current"), held constant over each control step: the impulse M_A dV_c of a step change is neglected, which
is the zero-order-hold model of a slowly varying current.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.world.disturbances import stream


def _finite(name: str, v: float, *, nonnegative: bool = False, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{name}: must be a finite number, got {v!r}")
    if nonnegative and v < 0:
        raise ConfigError(f"{name}: must be >= 0, got {v!r}")
    if positive and v <= 0:
        raise ConfigError(f"{name}: must be > 0, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class CurrentParams:
    """World-frame current. direction_rad is the direction the water flows *towards*, measured from north
    towards east (like psi). sigma = 0 makes a quantity constant.

    Attributes:
        speed_mps: mean speed [m/s].
        direction_rad: mean direction [rad].
        speed_sigma_mps, direction_sigma_rad: stationary standard deviations.
        gamma_speed, gamma_direction: inverse correlation times [1/s].
    """

    speed_mps: float = field(
        default=0.0,
        metadata={
            "doc": "Mean speed of the uniform world-frame current, >= 0 (0: no current).",
            "unit": "m/s",
        },
    )
    direction_rad: float = field(
        default=0.0,
        metadata={"doc": "Mean direction the water flows towards, from north towards east.", "unit": "rad"},
    )
    speed_sigma_mps: float = field(
        default=0.0,
        metadata={
            "doc": "Stationary standard deviation of the speed (Gauss-Markov); 0: constant.",
            "unit": "m/s",
        },
    )
    direction_sigma_rad: float = field(
        default=0.0,
        metadata={"doc": "Stationary standard deviation of the direction; 0: constant.", "unit": "rad"},
    )
    gamma_speed: float = field(
        default=0.05, metadata={"doc": "Inverse correlation time of the speed, > 0.", "unit": "1/s"}
    )
    gamma_direction: float = field(
        default=0.05, metadata={"doc": "Inverse correlation time of the direction, > 0.", "unit": "1/s"}
    )

    def __post_init__(self) -> None:
        _finite("current.speed_mps", self.speed_mps, nonnegative=True)
        _finite("current.direction_rad", self.direction_rad)
        _finite("current.speed_sigma_mps", self.speed_sigma_mps, nonnegative=True)
        _finite("current.direction_sigma_rad", self.direction_sigma_rad, nonnegative=True)
        _finite("current.gamma_speed", self.gamma_speed, positive=True)
        _finite("current.gamma_direction", self.gamma_direction, positive=True)

    @property
    def active(self) -> bool:
        return self.speed_mps > 0 or self.speed_sigma_mps > 0


class Current:
    """Samples V_c (world [vx, vy, 0]) on a grid of step dt_s. Speed is clipped at 0."""

    def __init__(self, params: CurrentParams, *, dt_s: float, seed: int) -> None:
        self.params = params
        self._rng = stream(seed, "current")
        p = params
        self._a = np.exp(-np.array([p.gamma_speed, p.gamma_direction]) * dt_s)
        self._mu = np.array([p.speed_mps, p.direction_rad])
        self._sigma = np.array([p.speed_sigma_mps, p.direction_sigma_rad])
        self._x = self._mu + self._sigma * self._rng.standard_normal(2)

    @property
    def velocity_world(self) -> np.ndarray:
        """V_c = [vx, vy, 0] in m/s (3,)."""
        speed = max(self._x[0], 0.0)
        return np.array([speed * math.cos(self._x[1]), speed * math.sin(self._x[1]), 0.0])

    @property
    def speed_direction(self) -> tuple[float, float]:
        return max(float(self._x[0]), 0.0), float(self._x[1])

    def advance(self) -> np.ndarray:
        n = self._rng.standard_normal(2)
        self._x = self._mu + self._a * (self._x - self._mu) + self._sigma * np.sqrt(1 - self._a**2) * n
        return self.velocity_world
