"""The resolved description of one experiment (what a scenario file becomes once loaded and validated).

Everything is a frozen dataclass with defaults filled in; `auv_mujoco.scenario_io` reads and writes TOML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from controllers.gains import Gains, NeuralConfig

from auv_mujoco.currents import CurrentParams
from auv_mujoco.disturbances import GaussMarkovParams
from auv_mujoco.errors import ConfigError
from auv_mujoco.params import VehicleParams
from auv_mujoco.trajectories import Trajectory

CONTROLLER_KINDS = ("pndsc", "ndsc")


@dataclass(frozen=True)
class FollowerSpec:
    """One follower AUV: its name, initial state and true parameters (Table 1 unless overridden)."""

    name: str
    eta0: tuple[float, float, float]
    nu0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    disturbance: GaussMarkovParams = field(default_factory=GaussMarkovParams)


@dataclass(frozen=True)
class LeaderSpec:
    """One leader: a name and an analytic trajectory (its TOML table is kept to write the scenario back)."""

    name: str
    trajectory: Trajectory
    table: dict[str, Any] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class ControllerSpec:
    """The containment law every follower runs, with its gains and network.

    Attributes:
        kind: "pndsc" (eqs. 58-65) or "ndsc" (the baseline).
        gains, neural: as in `controllers.gains`.
        nominal_mass_scale: Mbar = scale * diag(M) of each follower (1 = exact knowledge, the default).
    """

    kind: str = "pndsc"
    gains: Gains = field(default_factory=Gains)
    neural: NeuralConfig = field(default_factory=NeuralConfig)
    nominal_mass_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class SimulationSpec:
    """Time settings. The control period must be a whole multiple of the physics timestep."""

    duration_s: float = 80.0
    timestep_s: float = 0.001
    control_period_s: float = 0.001
    integrator: str = "RK4"
    seed: int = 0

    @property
    def substeps(self) -> int:
        return round(self.control_period_s / self.timestep_s)

    @property
    def n_control_steps(self) -> int:
        return round(self.duration_s / self.control_period_s)

    def __post_init__(self) -> None:
        for name in ("duration_s", "timestep_s", "control_period_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"simulation.{name}: must be a finite number > 0, got {v!r}")
        ratio = self.control_period_s / self.timestep_s
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ConfigError(
                f"simulation.control_period_s: must be a whole multiple of timestep_s = {self.timestep_s}, "
                f"got {self.control_period_s}"
            )
        if self.duration_s < self.control_period_s:
            raise ConfigError("simulation.duration_s: must be at least one control period")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"simulation.seed: must be an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True)
class LoggingSpec:
    """What is recorded. every: keep one control step in `every` in trajectory.npz (1 = all, so the run can
    be re-simulated from the file). rerun_rate_hz: rate of the Rerun recording in simulated time."""

    every: int = 1
    rerun_rate_hz: float = 50.0

    def __post_init__(self) -> None:
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise ConfigError(f"logging.every: must be an integer >= 1, got {self.every!r}")
        r = self.rerun_rate_hz
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0:
            raise ConfigError(f"logging.rerun_rate_hz: must be a finite number > 0, got {r!r}")


@dataclass(frozen=True)
class MetricsSpec:
    """How the summary metrics are defined.

    settle_fraction: the run has settled once ||z1(t)|| (all followers stacked) stays below
    settle_fraction * ||z1(0)|| for the rest of the run (0.01: the 100x fall of the issue).
    transient_s: the window [0, transient_s] over which transient learning is measured.
    """

    settle_fraction: float = 0.01
    transient_s: float = 10.0

    def __post_init__(self) -> None:
        if not (0 < self.settle_fraction < 1):
            raise ConfigError(f"metrics.settle_fraction: must be in (0, 1), got {self.settle_fraction!r}")
        if not (self.transient_s > 0 and math.isfinite(self.transient_s)):
            raise ConfigError(f"metrics.transient_s: must be > 0, got {self.transient_s!r}")


CHECK_KEYS = {
    "settle_time_s": "settle time (s) <= bound",
    "max_hull_distance_m": "max distance to the leaders' hull after settling (m) <= bound",
    "max_target_error_m": "max planar distance to phi_d after settling (m) <= bound",
    "max_z1_norm": "max ||z1|| after settling <= bound",
    "max_tau_norm_N": "peak ||tau|| over the run (all followers stacked) <= bound",
    "max_w_hat_dot_l2": "truncated L2 norm of What_dot <= bound",
}


@dataclass(frozen=True)
class Scenario:
    """A whole experiment."""

    name: str
    followers: tuple[FollowerSpec, ...]
    leaders: tuple[LeaderSpec, ...]
    edges: tuple[tuple[str, str, float], ...]
    description: str = ""
    current: CurrentParams = field(default_factory=CurrentParams)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    simulation: SimulationSpec = field(default_factory=SimulationSpec)
    logging: LoggingSpec = field(default_factory=LoggingSpec)
    metrics: MetricsSpec = field(default_factory=MetricsSpec)
    checks: dict[str, float] = field(default_factory=dict)
    source: str | None = field(default=None, compare=False)

    @property
    def follower_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.followers)

    @property
    def leader_names(self) -> tuple[str, ...]:
        return tuple(ld.name for ld in self.leaders)

    def with_overrides(
        self,
        *,
        controller: str | None = None,
        duration_s: float | None = None,
        seed: int | None = None,
        logging_every: int | None = None,
    ) -> Scenario:
        """A copy with the command line's overrides applied (validated like the file)."""
        out = self
        if controller is not None:
            if controller not in CONTROLLER_KINDS:
                raise ConfigError(f"controller.kind: must be one of {', '.join(CONTROLLER_KINDS)}, got {controller!r}")
            out = replace(out, controller=replace(out.controller, kind=controller))
        sim = out.simulation
        if duration_s is not None:
            sim = replace(sim, duration_s=float(duration_s))
        if seed is not None:
            sim = replace(sim, seed=int(seed))
        if sim is not out.simulation:
            out = replace(out, simulation=sim)
        if logging_every is not None:
            out = replace(out, logging=replace(out.logging, every=int(logging_every)))
        return out
