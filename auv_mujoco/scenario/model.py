"""The resolved description of one experiment (what a scenario file becomes once loaded and validated).

Everything is a frozen dataclass with defaults filled in. The meaning (and unit) of every scenario-file key is
the ``metadata`` of its field (``{"doc": ..., "unit": ...}``), from which ``auv_mujoco.scenario.reference``
generates docs/scenario-reference.md; ``auv_mujoco.scenario.load`` reads TOML, ``.write`` writes it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace
from typing import Any

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF
from auv_mujoco.plant.contacts import PhysicsSpec
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.scenario import limits
from auv_mujoco.world.currents import CurrentParams
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.leaders import Trajectory
from auv_mujoco.world.network_params import NetworkSpec
from controllers.gains import Gains, InitialState, NeuralConfig
from controllers.safety import SafetyParams

FORCES_LOGGING = ("auto", "on", "off")
"""logging.forces: record the wrench's parts always, never, or when the followers have thrusters."""

@dataclass(frozen=True)
class FollowerSpec:
    """One follower AUV: its name, initial state and true parameters (Table 1 unless overridden)."""

    name: str = field(
        metadata={
            "doc": "Follower name (a letter, then letters, digits, '_' or '-'); unique among all vehicles.",
        },
    )
    eta0: tuple[float, float, float] = field(
        metadata={"doc": "Initial pose [x north, y east, psi] (eq. 1).", "unit": "m, m, rad"}
    )
    nu0: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0),
        metadata={"doc": "Initial body velocity [u surge, v sway, r yaw rate].", "unit": "m/s, m/s, rad/s"},
    )
    vehicle: VehicleParams = field(
        default_factory=VehicleParams,
        metadata={"doc": "Inline table overriding keys of [vehicle] for this follower."},
    )
    disturbance: DisturbanceParams = field(
        default_factory=DisturbanceParams,
        metadata={"doc": "Inline table overriding keys of [disturbance] for this follower."},
    )
    controller: ControllerSpec | None = field(
        default=None,
        metadata={
            "doc": "Inline table overriding keys of [controller] for this follower (its own law, gains or "
            "parameters: a mixed fleet); `params` is inherited only when the kind is the same.",
        },
    )


@dataclass(frozen=True)
class LeaderSpec:
    """One leader: a name and an analytic trajectory (its TOML table is kept to write the scenario back)."""

    name: str = field(metadata={"doc": "Leader name (like a follower name); unique among all vehicles."})
    trajectory: Trajectory = field(
        metadata={
            "doc": "The leader's path phi(t): its own (`kind`) or an offset from a shared one (`path`).",
        },
    )
    table: dict[str, Any] = field(
        default_factory=dict, compare=False, metadata={"doc": "The resolved TOML table (not a file key)."}
    )


LEADER_PATH_KEYS: dict[str, str] = {
    "kind": "The leader's own path: line, circle, sine or spline, with that kind's keys in the same table.",
    "path": "Instead of `kind`: the name of a shared [paths.<name>] table.",
}
"""The two ways a [[leaders]] table gives its trajectory (the rest are the keys of the path kind, or of
:class:`auv_mujoco.world.leaders.Offset` with ``path``), with their meanings."""


@dataclass(frozen=True)
class ControllerSpec:
    """A containment law with its parameters (the fleet's [controller], or one follower's override).

    Attributes:
        kind: a law name (controllers.registry): "pndsc" (eqs. 58-65), "ndsc" (the baseline), another built-in,
            an entry point, "package.module:Class" or "/abs/path/file.py:Class" (made absolute when loaded).
        params: the law's parameters (its Params dataclass keywords), for laws other than pndsc/ndsc.
        gains, neural, initial: as in `controllers.gains` (initial: the states at t = 0).
        nominal_mass_scale: Mbar = scale * diag(M) of each follower (1 = exact knowledge, the default).
    """

    kind: str = field(
        default="pndsc",
        metadata={
            "doc": "Containment law: pndsc (predictor-based neural DSC, eqs. 58-65), ndsc (the baseline), "
            "another built-in or installed law (`auv-mujoco controllers` lists them), \"package.module:Class\", "
            "or \"file.py:Class\" (relative to the scenario file). docs/controllers.md.",
        },
    )
    params: dict[str, Any] = field(
        default_factory=dict,
        metadata={
            "doc": "The law's own parameters (keywords of its Params dataclass), for laws other than pndsc and "
            "ndsc (which take [controller.gains], [controller.neural] and [controller.initial]).",
        },
    )
    nominal_mass_scale: tuple[float, float, float] = field(
        default=(1.0, 1.0, 1.0),
        metadata={
            "doc": "The controller's nominal mass is scale * diag(M) of each follower (1: exact), > 0.",
        },
    )
    safety: SafetyParams | None = field(
        default=None,
        metadata={"doc": "A control-barrier-function filter around the law (docs/bodies.md): absent, none."},
    )
    gains: Gains = field(
        default_factory=Gains, metadata={"doc": "Gains of eqs. (58)-(65) (paper Section 5 values)."}
    )
    neural: NeuralConfig = field(
        default_factory=NeuralConfig,
        metadata={"doc": "The single-hidden-layer network (reconstructed defaults: the paper gives none)."},
    )
    initial: InitialState = field(
        default_factory=InitialState,
        metadata={
            "doc": "The laws' internal states at t = 0 (reconstructed: the paper gives none; defaults are the "
            "shipped choices).",
        },
    )


@dataclass(frozen=True)
class SimulationSpec:
    """Time settings. The control period must be a whole multiple of the physics timestep."""

    duration_s: float = field(default=80.0, metadata={"doc": "Simulated duration.", "unit": "s"})
    timestep_s: float = field(default=0.001, metadata={"doc": "MuJoCo physics timestep.", "unit": "s"})
    control_period_s: float = field(
        default=0.001,
        metadata={
            "doc": "Control period; a whole multiple of `timestep_s` (thrust and disturbances are held over "
            "it).",
            "unit": "s",
        },
    )
    integrator: str = field(
        default="RK4",
        metadata={"doc": "MuJoCo integrator (RK4 is fourth order with the force evaluated at every stage)."},
    )
    seed: int = field(
        default=0, metadata={"doc": "Seed of every random stream (disturbances, current), integer >= 0."}
    )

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
        if self.timestep_s < limits.MIN_STEP_S:
            raise ConfigError(f"simulation.timestep_s: must be at least {limits.MIN_STEP_S:g} s (every time over "
                              f"the control period must fit a 64-bit step count), got {self.timestep_s!r}")
        ratio = self.control_period_s / self.timestep_s
        if ratio > limits.C_INT_MAX:
            raise ConfigError(f"simulation.control_period_s: {ratio:.3g} physics steps per control period, more "
                              f"than the {limits.C_INT_MAX} the native core counts in a C int")
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ConfigError(
                f"simulation.control_period_s: must be a whole multiple of timestep_s = {self.timestep_s}, "
                f"got {self.control_period_s}"
            )
        if self.duration_s < self.control_period_s:
            raise ConfigError("simulation.duration_s: must be at least one control period")
        steps = self.duration_s / self.control_period_s
        if steps > limits.MAX_STEPS:
            raise ConfigError(f"simulation.duration_s: {steps:.3g} control steps, more than the 2^53 a run can "
                              "count exactly; shorten simulation.duration_s")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"simulation.seed: must be an integer >= 0, got {self.seed!r}")


@dataclass(frozen=True)
class LoggingSpec:
    """What is recorded. every: keep one control step in `every` in trajectory.npz (1 = all, so the run can
    be re-simulated from the file). rerun_rate_hz: rate of the Rerun recording in simulated time."""

    every: int = field(
        default=1,
        metadata={
            "doc": "Keep one control step in `every` in trajectory.npz (1: all, so the run can be "
            "re-simulated).",
        },
    )
    rerun_rate_hz: float = field(
        default=50.0, metadata={"doc": "Rate of the Rerun recording, in simulated time.", "unit": "Hz"}
    )
    forces: str = field(
        default="auto",
        metadata={
            "doc": "Record the parts of each vehicle's wrench (force_thrust, force_damping, ...: "
            "trajectory.npz and arrows in the Rerun plan view): on, off, or auto (on when thrusters are declared).",
        },
    )

    def __post_init__(self) -> None:
        if self.forces not in FORCES_LOGGING:
            raise ConfigError(f"logging.forces: must be one of {', '.join(FORCES_LOGGING)}, got {self.forces!r}")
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
    oscillation_band_N: the smallest swing of ||tau|| (all followers stacked) that counts as a turn of the
    command in tau_turns_transient (Fig. 7's oscillations).
    """

    settle_fraction: float = field(
        default=0.01,
        metadata={
            "doc": "Settled once ||z1|| (all followers stacked) stays below settle_fraction * ||z1(0)|| for "
            "the rest of the run; in (0, 1).",
        },
    )
    transient_s: float = field(
        default=10.0,
        metadata={"doc": "Window [0, transient_s] over which transient learning is measured.", "unit": "s"},
    )
    oscillation_band_N: float = field(
        default=100.0,
        metadata={
            "doc": "Smallest swing of ||tau|| (all followers stacked) counted as a turn of the command in "
            "tau_turns_transient (Fig. 7's oscillations); > 0.",
            "unit": "N",
        },
    )

    def __post_init__(self) -> None:
        if not (0 < self.settle_fraction < 1):
            raise ConfigError(f"metrics.settle_fraction: must be in (0, 1), got {self.settle_fraction!r}")
        if not (self.transient_s > 0 and math.isfinite(self.transient_s)):
            raise ConfigError(f"metrics.transient_s: must be > 0, got {self.transient_s!r}")
        b = self.oscillation_band_N
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not (math.isfinite(b) and b > 0):
            raise ConfigError(f"metrics.oscillation_band_N: must be a finite number > 0, got {b!r}")


AGENT_MODES = ("direct", "residual")
OUT_OF_BOUNDS_POLICIES = ("error", "clip")


def _weight(value: object, path: str, *, positive: bool = False) -> None:
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    if not ok or value < 0 or (positive and value == 0):
        raise ConfigError(f"{path}: must be a finite number {'> 0' if positive else '>= 0'}, got {value!r}")


@dataclass(frozen=True)
class RewardSpec:
    """Weights of the learning environment's reward (``auv_mujoco.envs.containment``), all finite and >= 0.

    reward = -(hull_distance * mean_i d_hull_i + target_error * mean_i e_i + effort * mean_i
    ||tau_i / action_limit||^2) - termination * [the episode was terminated], the means over the rewarded
    followers (the agent's, or all).

    Attributes:
        hull_distance: weight of the planar distance to the leaders' convex hull (containment error), 1/m.
        target_error: weight of the planar distance to the containment target phi_d of eq. (8), 1/m.
        effort: weight of the squared applied thrust, normalised by the action limits (dimensionless).
        termination: penalty added once when the episode is terminated (divergence, or a follower beyond
            `terminate_distance_m`), so that ending an episode early never pays.
        average_over: "agent" (the agent's followers) or "all" (the whole fleet) enter the means.
    """

    hull_distance: float = field(
        default=1.0,
        metadata={"doc": "Weight of the mean planar distance to the leaders' convex hull.", "unit": "1/m"},
    )
    target_error: float = field(
        default=0.0,
        metadata={
            "doc": "Weight of the mean planar distance to the containment target phi_d (eq. 8).",
            "unit": "1/m",
        },
    )
    effort: float = field(
        default=0.01,
        metadata={
            "doc": "Weight of the mean squared applied thrust ||tau / action_limit||^2 (dimensionless).",
        },
    )
    termination: float = field(
        default=100.0,
        metadata={
            "doc": "Penalty added once when the episode is terminated (divergence or "
            "`terminate_distance_m`), so that ending an episode early never pays.",
        },
    )
    average_over: str = field(
        default="agent",
        metadata={"doc": "Whose errors enter the means: agent (the agent's followers) or all (the fleet)."},
    )

    def __post_init__(self) -> None:
        for name in ("hull_distance", "target_error", "effort", "termination"):
            _weight(getattr(self, name), f"agent.reward.{name}")
        if self.average_over not in ("agent", "all"):
            raise ConfigError(
                f"agent.reward.average_over: must be 'agent' or 'all', got {self.average_over!r}"
            )


@dataclass(frozen=True)
class AgentSpec:
    """Who a learning agent drives in ``auv_mujoco.envs.containment`` and how (ignored by ``run``).

    Attributes:
        followers: names of the followers the agent drives (None: every follower); the others keep the
            configured law.
        mode: "direct" (the action is the follower's thrust) or "residual" (added to the law's command).
        action_limit: bound |a| <= limit per body axis [surge N, sway N, yaw N m], > 0.
        out_of_bounds: "error" (refuse an action beyond the limits) or "clip" (clip it to them).
        observe_target: whether a follower observes its containment target phi_d (eq. 8).
        action_period_s: how long an action is held, s; a whole multiple of the control period (None:
            one control period). The law still runs every control period.
        terminate_distance_m: end the episode (discount 0) once a rewarded follower is farther than this
            from the leaders' hull, m (None: never).
        reward: the reward weights.
    """

    followers: tuple[str, ...] | None = field(
        default=None,
        metadata={
            "doc": "Names of the followers a learning agent drives; absent: every follower. The others keep "
            "the [controller] law.",
        },
    )
    mode: str = field(
        default="direct",
        metadata={
            "doc": "direct: the action is the follower's body-frame thrust; residual: it is added to the "
            "law's command.",
        },
    )
    action_limit: tuple[float, float, float] = field(
        default=(2000.0, 2000.0, 500.0),
        metadata={
            "doc": "Action bound |a| <= limit per body axis [surge, sway, yaw], > 0.",
            "unit": "N, N, N m",
        },
    )
    out_of_bounds: str = field(
        default="error",
        metadata={
            "doc": "An action beyond the limits: error (refused with a message) or clip (clipped); a "
            "non-finite action is always refused.",
        },
    )
    observe_target: bool = field(
        default=False,
        metadata={"doc": "true: each agent follower also observes its containment target phi_d (eq. 8)."},
    )
    action_period_s: float | None = field(
        default=None,
        metadata={
            "doc": "How long an action is held; a whole multiple of `control_period_s` that divides "
            "`duration_s`; absent: one control period (the law still runs every control period).",
            "unit": "s",
        },
    )
    terminate_distance_m: float | None = field(
        default=None,
        metadata={
            "doc": "End the episode (discount 0) once a rewarded follower is farther than this from the "
            "leaders' hull; absent: never.",
            "unit": "m",
        },
    )
    reward: RewardSpec = field(
        default_factory=RewardSpec,
        metadata={
            "doc": "The reward weights: reward = -(hull_distance * mean d_hull + target_error * mean "
            "e_target + effort * mean ||tau / action_limit||^2) - termination * [terminated]; every weight "
            "finite and >= 0.",
        },
    )

    def __post_init__(self) -> None:
        if self.followers is not None:
            names = tuple(self.followers)
            if not names:
                raise ConfigError("agent.followers: give at least one follower (or leave it out for all)")
            if not all(isinstance(n, str) for n in names):
                raise ConfigError(f"agent.followers: expected follower names, got {list(names)!r}")
            dup = sorted({n for n in names if names.count(n) > 1})
            if dup:
                raise ConfigError(f"agent.followers: repeated {', '.join(dup)}")
            object.__setattr__(self, "followers", names)
        if self.mode not in AGENT_MODES:
            raise ConfigError(f"agent.mode: must be one of {', '.join(AGENT_MODES)}, got {self.mode!r}")
        if self.out_of_bounds not in OUT_OF_BOUNDS_POLICIES:
            raise ConfigError(
                f"agent.out_of_bounds: must be one of {', '.join(OUT_OF_BOUNDS_POLICIES)}, "
                f"got {self.out_of_bounds!r}"
            )
        lim = tuple(self.action_limit)
        if len(lim) != DOF:
            raise ConfigError(
                f"agent.action_limit: expected {DOF} numbers [surge N, sway N, yaw N m], got {len(lim)}"
            )
        for i, x in enumerate(lim):
            _weight(x, f"agent.action_limit[{i}]", positive=True)
        object.__setattr__(self, "action_limit", tuple(float(x) for x in lim))
        if not isinstance(self.observe_target, bool):
            raise ConfigError(f"agent.observe_target: expected true or false, got {self.observe_target!r}")
        for name in ("action_period_s", "terminate_distance_m"):
            if getattr(self, name) is not None:
                _weight(getattr(self, name), f"agent.{name}", positive=True)
        if not isinstance(self.reward, RewardSpec):
            raise ConfigError(f"agent.reward: expected a RewardSpec, got {type(self.reward).__name__}")


CHECK_KEYS = {
    "settle_time_s": "settle time (s) <= bound",
    "max_hull_distance_m": "max distance to the leaders' hull after settling (m) <= bound",
    "max_hull_distance_after_transient_m": "max distance to the leaders' hull over [transient_s, end] (m) <= bound "
    "(also for a run that never settles)",
    "max_target_error_m": "max planar distance to phi_d after settling (m) <= bound",
    "max_z1_norm": "steady-state max ||z1|| over [max(settle time, transient_s), end] <= bound",
    "max_tau_norm_N": "peak ||tau|| over the run (all followers stacked) <= bound",
    "max_w_hat_dot_l2": "truncated L2 norm of What_dot <= bound",
    "max_saturation_fraction": "fraction of (sample, thruster) pairs with a clipped thruster share <= bound "
    "(needs thrusters; docs/thrusters.md)",
    "max_thrust_energy_J": "sum over thrusters of int |thrust x speed along its axis| dt (J) <= bound (needs "
    "thrusters)",
    "min_clearance_m": "smallest hull-to-hull clearance of any follower over the run (m) >= bound: a lower "
    "limit (docs/bodies.md)",
}


TOP_TABLES: dict[str, str] = {
    "vehicle": "True plant parameters (Table 1) of every follower; a follower's `vehicle = { ... }` "
    "overrides single keys. The table must be valid on its own.",
    "disturbance": "Disturbance tau_w of every follower (`kind` picks the model; each kind reads the keys "
    "its rows name); a follower's `disturbance = { ... }` overrides single keys. The table must be valid on its "
    "own, and every key written must be one its kind reads.",
    "paths": "Shared leader paths, one `[paths.<name>]` table each (a path kind and its keys); leaders on "
    "one follow it at a body-frame offset.",
    "network": "The communication graph.",
}
"""Meanings of the top-level tables that are not a :class:`Scenario` field: [vehicle] and [disturbance] are
the defaults of every follower's parameters, [paths] the shared leader paths, [network] holds ``edges``."""


@dataclass(frozen=True)
class Scenario:
    """A whole experiment (``agent`` matters only to the learning environment,
    ``auv_mujoco.envs.containment``)."""

    name: str = field(metadata={"doc": "Name of the scenario (used for the run folder and in reports)."})
    followers: tuple[FollowerSpec, ...] = field(
        metadata={"doc": "One table per follower AUV (at least one)."}
    )
    leaders: tuple[LeaderSpec, ...] = field(
        metadata={
            "doc": "One table per leader (at least one): EITHER its own path (`kind` plus that kind's keys) "
            "OR a shared path `path = \"<name>\"` of `[paths.<name>]` with a body-frame `offset` (the keys "
            "below `path`).",
        },
    )
    edges: tuple[tuple[str, str, float], ...] = field(
        metadata={
            "key": None,  # read from [network] edges
            "doc": "Communication edges \"receiver <- sender\" (weight 1), or [receiver, sender, weight] "
            "with a weight > 0. Every follower needs a directed path from a leader (Assumption 1); leaders "
            "receive from nobody.",
        },
    )
    description: str = field(default="", metadata={"doc": "Free text."})
    current: CurrentParams = field(
        default_factory=CurrentParams,
        metadata={"doc": "Ocean current acting on the followers, each at its own position (docs/currents.md)."}
    )
    controller: ControllerSpec = field(
        default_factory=ControllerSpec, metadata={"doc": "The containment law every follower runs."}
    )
    network: NetworkSpec = field(
        default_factory=NetworkSpec,
        metadata={"doc": "The acoustic channel (the [network] keys besides `edges`; default: the ideal network)."},
    )
    simulation: SimulationSpec = field(default_factory=SimulationSpec, metadata={"doc": "Time settings."})
    physics: PhysicsSpec = field(
        default_factory=PhysicsSpec,
        metadata={"doc": "What MuJoCo simulates beyond eq. (3): contacts between the hulls (off by default)."},
    )
    logging: LoggingSpec = field(default_factory=LoggingSpec, metadata={"doc": "What is recorded."})
    metrics: MetricsSpec = field(
        default_factory=MetricsSpec, metadata={"doc": "How the summary metrics are defined."}
    )
    checks: dict[str, float] = field(
        default_factory=dict,
        metadata={
            "doc": "Pass/fail bounds on the run's metrics; each key is optional (absent: not checked), a "
            "finite number >= 0.",
        },
    )
    source: str | None = field(
        default=None, compare=False,
        metadata={"key": None, "doc": "Where the scenario was read from (not a file key)."},
    )
    agent: AgentSpec = field(
        default_factory=AgentSpec,
        metadata={
            "doc": "The learning environment (`auv_mujoco.envs.containment`): which followers an agent "
            "drives and how. `run` ignores this table.",
        },
    )

    @property
    def follower_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.followers)

    @property
    def leader_names(self) -> tuple[str, ...]:
        return tuple(ld.name for ld in self.leaders)

    def controller_of(self, i: int) -> ControllerSpec:
        """The law follower i runs (its own override, else the fleet's [controller])."""
        own = self.followers[i].controller
        return self.controller if own is None else own

    @property
    def records_forces(self) -> bool:
        """Whether a run records the parts of each vehicle's wrench (``logging.forces``: on, or auto with thrusters)."""
        mode = self.logging.forces
        return mode == "on" or (mode == "auto" and any(f.vehicle.thrusters for f in self.followers))

    @property
    def mixed(self) -> bool:
        """True when some follower runs another law (or other parameters) than the fleet's."""
        return any(f.controller is not None and f.controller != self.controller for f in self.followers)

    def with_overrides(
        self,
        *,
        controller: str | None = None,
        duration_s: float | None = None,
        seed: int | None = None,
        logging_every: int | None = None,
    ) -> Scenario:
        """A copy with the command line's overrides applied (validated like the file: each value against its
        key's range, then by its dataclass)."""
        out = self
        if controller is not None:
            from controllers.interface import LawError
            from controllers.registry import normalise_kind, resolve

            try:
                resolve(controller)
                kind = normalise_kind(controller)
            except LawError as e:
                raise ConfigError(str(e)) from None

            def switched(c: ControllerSpec) -> ControllerSpec:  # another law's params do not carry over
                return c if c.kind == kind else replace(c, kind=kind, params={})

            out = replace(out, controller=switched(out.controller), followers=tuple(
                f if f.controller is None else replace(f, controller=switched(f.controller)) for f in out.followers))
        sim = out.simulation
        if duration_s is not None:
            sim = replace(sim, duration_s=_override(SimulationSpec, "duration_s", duration_s))
            if sim.duration_s > out.simulation.duration_s:  # the last topology is in force for longer
                _check_dwell(out, sim.duration_s)
        if seed is not None:
            sim = replace(sim, seed=_override(SimulationSpec, "seed", seed))
        if sim is not out.simulation:
            out = replace(out, simulation=sim)
        if logging_every is not None:
            out = replace(out, logging=replace(out.logging, every=_override(LoggingSpec, "every", logging_every)))
        return out


def _check_dwell(scenario: Scenario, duration_s: float) -> None:
    """Assumption 1 over a run of ``duration_s`` (``--duration``), as the loader checks the file's duration."""
    from auv_mujoco.scenario.load import check_dwell  # load imports this module
    from auv_mujoco.validation import Issue

    net = scenario.network
    try:
        check_dwell(net.topologies, net.dwell_s, scenario.follower_names, scenario.leader_names, duration_s)
    except Issue as issue:
        raise ConfigError(f"simulation.duration_s = {duration_s:g}: {issue.path}: {issue.what}") from None


def _override(cls: type, name: str, value: Any) -> Any:
    """A command-line value of field ``name`` of ``cls`` (simulation.* or logging.*), checked against the
    field's range as the loader checks a file's (``fields.number_problem``); ConfigError naming the key."""
    from auv_mujoco.scenario.fields import field_specs, number_problem  # fields imports this module

    key = f"{'simulation' if cls is SimulationSpec else 'logging'}.{name}"
    f = field_specs(cls)[name]
    if f.kind == "int":
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        x: Any = int(value)
    else:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            return x  # the dataclass refuses it, in its own words
    problem = number_problem(x, f)
    if problem is not None:
        raise ConfigError(f"{key}: {problem}")
    return x
