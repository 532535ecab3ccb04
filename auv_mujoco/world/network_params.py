"""The acoustic channel's parameters: the scenario's [network] table beyond its edges.

Every value is validated in ``__post_init__`` with a ConfigError whose message starts with the field name, which
the scenario loader moves to the key path (``network.latency.value_s: must be >= 0``). The defaults are the ideal
channel (every message delivered at once, at every control step): a scenario without these keys runs exactly as
it always did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from auv_mujoco.errors import ConfigError

__all__ = ["EVENT_KINDS", "HOLD_KINDS", "LATENCY_KINDS", "LOSS_KINDS", "ChannelParams", "LatencyParams", "LinkParams",
           "LossParams", "NetworkEvent", "NetworkSpec", "QuantizationParams", "SenderParams", "TopologySpec"]

LATENCY_KINDS = ("none", "fixed", "uniform", "range")
LOSS_KINDS = ("none", "bernoulli", "gilbert_elliott")
EVENT_KINDS = ("link_down", "link_up", "vehicle_down", "vehicle_up")
HOLD_KINDS = ("zoh", "dead_reckoning")


def _nonneg(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or math.isnan(v) or v < 0:
        raise ConfigError(f"{name}: must be a number >= 0, got {v!r}")
    return float(v)


def _prob(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v <= 1.0:
        raise ConfigError(f"{name}: must be a probability in [0, 1], got {v!r}")
    return float(v)


def _choice(name: str, v: str, known: tuple[str, ...]) -> str:
    if v not in known:
        raise ConfigError(f"{name}: must be one of {', '.join(known)}, got {v!r}")
    return v


@dataclass(frozen=True)
class LatencyParams:
    """How long a message takes from its sender to a receiver (rounded up to whole control periods)."""

    kind: str = field(default="none", metadata={
        "doc": "none (delivered in the step it is sent), fixed (`value_s`), uniform (in [`min_s`, `max_s`]) or "
               "range (distance / `sound_speed_mps` + `processing_s`, the distance at the time it is sent)."})
    value_s: float = field(default=0.0, metadata={"doc": "Fixed latency, >= 0.", "unit": "s"})
    min_s: float = field(default=0.0, metadata={"doc": "Uniform latency: lower end, >= 0.", "unit": "s"})
    max_s: float = field(default=0.0, metadata={"doc": "Uniform latency: upper end, >= min_s.", "unit": "s"})
    sound_speed_mps: float = field(default=1500.0, metadata={"doc": "Range latency: speed of sound, > 0.",
                                                             "unit": "m/s"})
    processing_s: float = field(default=0.0, metadata={"doc": "Range latency: modem processing time, >= 0.",
                                                       "unit": "s"})

    def __post_init__(self) -> None:
        _choice("kind", self.kind, LATENCY_KINDS)
        for name in ("value_s", "min_s", "max_s", "processing_s"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))
        if self.max_s < self.min_s:
            raise ConfigError(f"max_s: must be >= min_s = {self.min_s}, got {self.max_s}")
        if not (isinstance(self.sound_speed_mps, int | float) and self.sound_speed_mps > 0):
            raise ConfigError(f"sound_speed_mps: must be > 0, got {self.sound_speed_mps!r}")


@dataclass(frozen=True)
class LossParams:
    """Which messages are lost: independently (Bernoulli) or in bursts (Gilbert-Elliott, a two-state chain per edge
    advanced at every transmission; the chain starts in the good state)."""

    kind: str = field(default="none", metadata={"doc": "none, bernoulli (`p`) or gilbert_elliott (the four keys "
                                                       "below)."})
    p: float = field(default=0.0, metadata={"doc": "Bernoulli: probability that a message is lost, in [0, 1]."})
    p_good_to_bad: float = field(default=0.0, metadata={
        "doc": "Gilbert-Elliott: probability of going from the good to the bad state at a transmission."})
    p_bad_to_good: float = field(default=1.0, metadata={
        "doc": "Gilbert-Elliott: probability of going from the bad to the good state at a transmission."})
    loss_good: float = field(default=0.0, metadata={"doc": "Gilbert-Elliott: loss probability in the good state."})
    loss_bad: float = field(default=1.0, metadata={"doc": "Gilbert-Elliott: loss probability in the bad state."})

    def __post_init__(self) -> None:
        _choice("kind", self.kind, LOSS_KINDS)
        for name in ("p", "p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad"):
            object.__setattr__(self, name, _prob(name, getattr(self, name)))


@dataclass(frozen=True)
class QuantizationParams:
    """Quantisation of the transmitted values: each is rounded to a multiple of its step (0: not quantised)."""

    position_m: float = field(default=0.0, metadata={"doc": "Step of x and y, >= 0.", "unit": "m"})
    angle_rad: float = field(default=0.0, metadata={"doc": "Step of psi, >= 0.", "unit": "rad"})
    speed_mps: float = field(default=0.0, metadata={"doc": "Step of the linear rates, >= 0.", "unit": "m/s"})
    rate_radps: float = field(default=0.0, metadata={"doc": "Step of the yaw rate, >= 0.", "unit": "rad/s"})

    def __post_init__(self) -> None:
        for name in ("position_m", "angle_rad", "speed_mps", "rate_radps"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))

    @property
    def active(self) -> bool:
        return any(getattr(self, n) > 0 for n in ("position_m", "angle_rad", "speed_mps", "rate_radps"))


@dataclass(frozen=True)
class SenderParams:
    """When one vehicle broadcasts (overrides of [network] for that sender)."""

    broadcast_period_s: float | None = field(default=None, metadata={
        "doc": "Time between its broadcasts, >= 0 (0: every control step); absent: the [network] value.",
        "unit": "s"})
    broadcast_jitter_s: float | None = field(default=None, metadata={
        "doc": "Each broadcast delayed by a uniform random time in [0, jitter], >= 0; absent: the [network] value.",
        "unit": "s"})

    def __post_init__(self) -> None:
        for name in ("broadcast_period_s", "broadcast_jitter_s"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _nonneg(name, v))


@dataclass(frozen=True)
class ChannelParams:
    """The default channel of every edge."""

    broadcast_period_s: float = field(default=0.0, metadata={
        "doc": "Time between a vehicle's broadcasts, >= 0 (0: every control step, the ideal network); the "
               "control period is unchanged.", "unit": "s"})
    broadcast_jitter_s: float = field(default=0.0, metadata={
        "doc": "Each broadcast is delayed by a uniform random time in [0, jitter], >= 0.", "unit": "s"})
    max_range_m: float = field(default=math.inf, metadata={
        "doc": "A link is down while its two vehicles are farther apart than this, > 0 (inf: no limit).",
        "unit": "m"})
    latency: LatencyParams = field(default_factory=LatencyParams, metadata={
        "doc": "The default latency model: `[network.latency]` below."})
    loss: LossParams = field(default_factory=LossParams, metadata={
        "doc": "The default loss model: `[network.loss]` below."})

    def __post_init__(self) -> None:
        for name in ("broadcast_period_s", "broadcast_jitter_s"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))
        if not (isinstance(self.max_range_m, int | float) and self.max_range_m > 0):
            raise ConfigError(f"max_range_m: must be > 0, got {self.max_range_m!r}")


@dataclass(frozen=True)
class LinkParams:
    """One edge's own channel (overrides of the default's latency, loss or range); in a scenario file the
    receiver and the sender are one key, ``edge = "receiver <- sender"``."""

    receiver: str = field(metadata={"key": "edge", "doc": "The edge, \"receiver <- sender\", of any topology."})
    sender: str = field(metadata={"key": "edge", "doc": "The sender of the edge."})
    latency: LatencyParams | None = field(default=None, metadata={
        "doc": "Its latency model (keys of [network.latency]); absent: [network.latency]."})
    loss: LossParams | None = field(default=None, metadata={
        "doc": "Its loss model (keys of [network.loss]); absent: [network.loss]."})
    max_range_m: float | None = field(default=None, metadata={
        "doc": "Its range limit, > 0; absent: the [network] value.", "unit": "m"})


@dataclass(frozen=True)
class NetworkEvent:
    """A scheduled change: an edge or a vehicle's modem going down or up at a time (in a scenario file the
    edge's receiver and sender are one key, ``edge = "receiver <- sender"``)."""

    t_s: float = field(metadata={"doc": "When, within the run.", "unit": "s"})
    kind: str = field(metadata={"doc": "A link, or a vehicle's modem (it neither sends nor receives while down)."})
    receiver: str | None = field(default=None, metadata={
        "key": "edge", "doc": "The edge \"receiver <- sender\": required by a link_* event, refused by a vehicle_* one."})
    sender: str | None = field(default=None, metadata={"key": "edge", "doc": "The sender of the edge."})
    vehicle: str | None = field(default=None, metadata={
        "doc": "A follower or a leader: required by a vehicle_* event, refused by a link_* one."})


@dataclass(frozen=True)
class TopologySpec:
    """A graph in force from start_s until the next one starts."""

    start_s: float = field(metadata={"doc": "When it takes over (> the previous one's, within the run).",
                                     "unit": "s"})
    edges: tuple[tuple[str, str, float], ...] = field(metadata={
        "doc": "Its edges, as network.edges; every follower needs an in-neighbour."})


@dataclass(frozen=True)
class NetworkSpec:
    """The whole channel: defaults, per-edge and per-sender overrides, events, switching topologies, hold (the
    scenario's [network] table besides `edges`; the default channel's keys are keys of [network] itself)."""

    channel: ChannelParams = field(default_factory=ChannelParams, metadata={
        "inline": True, "doc": "The default channel of every edge (its keys are keys of [network])."})
    quantization: QuantizationParams = field(default_factory=QuantizationParams, metadata={
        "doc": "Quantisation of what is sent: `[network.quantization]`."})
    dwell_s: float = field(default=1.0, metadata={
        "doc": "Every topology in force for longer than this must satisfy Assumption 1 (refused otherwise); "
               "shorter ones may cut followers off, which the run reports (metrics.json network.isolated and a "
               "warning). >= 0.", "unit": "s"})
    hold: str = field(default="zoh", metadata={
        "doc": "How PNDSC/NDSC use a neighbour's last message: as received (zero-order hold, the paper's law) or "
               "its pose moved on by its last rate times the message's age. Per-vehicle laws get the raw "
               "messages."})
    senders: tuple[tuple[str, SenderParams], ...] = field(default=(), metadata={
        "doc": "Per-sender broadcast overrides, `senders.F1 = { broadcast_period_s = 1.0 }`: "
               "`[network.senders.<name>]` below."})
    links: tuple[LinkParams, ...] = field(default=(), metadata={
        "doc": "Per-edge channel overrides: `[[network.links]]` below."})
    events: tuple[NetworkEvent, ...] = field(default=(), metadata={
        "doc": "Scheduled link and modem changes: `[[network.events]]` below."})
    topologies: tuple[TopologySpec, ...] = field(default=(), metadata={
        "doc": "Switching topologies after t = 0 (`edges` is the one in force from 0): `[[network.topologies]]` "
               "below."})
    @property
    def ideal(self) -> bool:
        """True for the ideal channel (today's runs, bit for bit): nothing above differs from the defaults."""
        return (self.channel == ChannelParams() and not self.links and not self.senders
                and not self.quantization.active and not self.events and not self.topologies)
