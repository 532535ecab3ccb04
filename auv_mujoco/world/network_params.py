"""The acoustic channel's parameters: the scenario's [network] table beyond its edges.

Every value is validated in ``__post_init__`` with a ConfigError whose message starts with the field name, which
the scenario loader moves to the key path (``network.latency.value_s: must be >= 0``). The defaults are the ideal
channel (every message delivered at once, at every control step): a scenario without these keys runs exactly as
it always did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from auv_mujoco.errors import ConfigError
from controllers.messages import MSG_SIZE

__all__ = [
    "EVENT_KINDS",
    "HOLD_KINDS",
    "LATENCY_KINDS",
    "LOSS_KINDS",
    "MAC_KINDS",
    "MODULATIONS",
    "SPREADING_KINDS",
    "ChannelParams",
    "LatencyParams",
    "LinkParams",
    "LossParams",
    "MediumParams",
    "NetworkEvent",
    "NetworkSpec",
    "QuantizationParams",
    "SenderParams",
    "TopologySpec",
]

LATENCY_KINDS = ("none", "fixed", "uniform", "range")
LOSS_KINDS = ("none", "bernoulli", "gilbert_elliott", "propagation")
MODULATIONS = ("bpsk", "fsk")
EVENT_KINDS = ("link_down", "link_up", "vehicle_down", "vehicle_up")
HOLD_KINDS = ("zoh", "dead_reckoning")
MAC_KINDS = ("aloha", "tdma")
SPREADING_KINDS = ("spherical", "practical")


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
    source_level_db: float = field(default=170.0, metadata={
        "doc": "Propagation: the modems' source level.", "unit": "dB re 1 uPa at 1 m"})
    spreading: str = field(default="practical", metadata={
        "doc": "Propagation: spreading loss, spherical (20 log10 r) or practical (15 log10 r)."})
    carrier_khz: float = field(default=25.0, metadata={
        "doc": "Propagation: carrier frequency (Thorp's absorption and the noise are taken there), > 0.",
        "unit": "kHz"})
    bandwidth_khz: float = field(default=5.0, metadata={"doc": "Propagation: the receiver's band, > 0.",
                                                        "unit": "kHz"})
    noise_psd_db: float | None = field(default=None, metadata={
        "doc": "Propagation: a flat ambient noise power spectral density; absent: Coates's empirical turbulence, "
               "shipping, wind and thermal noise at the carrier.", "unit": "dB re 1 uPa^2/Hz"})
    shipping: float = field(default=0.5, metadata={"doc": "Propagation (Coates's noise): shipping activity, in "
                                                         "[0, 1]."})
    wind_mps: float = field(default=5.0, metadata={"doc": "Propagation (Coates's noise): wind speed, >= 0.",
                                                    "unit": "m/s"})
    modulation: str = field(default="bpsk", metadata={
        "doc": "Propagation: bpsk (coherent, BER = erfc(sqrt(Eb/N0)) / 2) or fsk (non-coherent binary, "
               "BER = exp(-Eb/N0 / 2) / 2); Eb/N0 = SNR x bandwidth / bit rate ([network.medium] bit_rate_bps; "
               "without the medium the bit rate is the bandwidth and a message has the medium's default size)."})

    def __post_init__(self) -> None:
        _choice("kind", self.kind, LOSS_KINDS)
        for name in ("p", "p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad", "shipping"):
            object.__setattr__(self, name, _prob(name, getattr(self, name)))
        _choice("spreading", self.spreading, SPREADING_KINDS)
        _choice("modulation", self.modulation, MODULATIONS)
        for name in ("carrier_khz", "bandwidth_khz"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0 or not math.isfinite(v):
                raise ConfigError(f"{name}: must be a number > 0, got {v!r}")
            object.__setattr__(self, name, float(v))
        object.__setattr__(self, "wind_mps", _nonneg("wind_mps", self.wind_mps))
        for name in ("source_level_db", "noise_psd_db"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)):
                raise ConfigError(f"{name}: must be a finite number, got {v!r}")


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
class MediumParams:
    """The shared acoustic medium (docs/network.md, "The shared medium"): packets that take time, half-duplex
    modems, collisions at the receivers and the medium access. Off (bit_rate_bps = 0, the default): a message takes
    no time on the water and nothing interferes, today's channel bit for bit."""

    bit_rate_bps: float = field(default=0.0, metadata={
        "doc": "Every modem's bit rate, >= 0; a message occupies the water for its size / this rate. 0: the medium "
               "is off (every other key of this table must keep its default).", "unit": "bit/s"})
    message_bits: int = field(default=0, metadata={
        "doc": "Size of a message, >= 0; 0: header_bits + field_bits per field it carries (10: pose, world-frame "
               "rate, body velocity, time sent).", "unit": "bit"})
    field_bits: int = field(default=32, metadata={"doc": "Bits per transmitted field (message_bits = 0), >= 1.",
                                                  "unit": "bit"})
    header_bits: int = field(default=32, metadata={
        "doc": "Bits of a message besides its fields (addresses, checksum; message_bits = 0), >= 0.", "unit": "bit"})
    sound_speed_mps: float = field(default=1500.0, metadata={
        "doc": "Speed of sound: a packet's bits reach a vehicle at the distance / this speed after they are sent "
               "(where it overlaps others), > 0.", "unit": "m/s"})
    half_duplex: bool = field(default=True, metadata={
        "doc": "A modem cannot hear while it talks: a packet that reaches a vehicle while it is transmitting, for "
               "any part of it, is lost."})
    collisions: bool = field(default=True, metadata={
        "doc": "Two packets that overlap at a receiver are both lost (unless capture_sir_db keeps the stronger); "
               "every vehicle within max_range_m (the largest of [network] and [[network.links]]) of the receiver interferes, "
               "whether or not it is an edge."})
    capture_sir_db: float | None = field(default=None, metadata={
        "doc": "Capture: a packet whose received level exceeds the power sum of the packets overlapping it by "
               "this much survives (received level: source level less the spreading loss `spreading`); absent: "
               "no capture.", "unit": "dB"})
    spreading: str = field(default="practical", metadata={
        "doc": "Spreading loss of the capture model's received level: spherical (20 log10 r) or practical "
               "(15 log10 r)."})
    mac: str = field(default="aloha", metadata={
        "doc": "Medium access: aloha (a vehicle sends whenever its broadcast is due) or tdma (it sends at the start "
               "of its next slot of a frame of one slot per vehicle)."})
    tdma_slot_s: float = field(default=0.0, metadata={
        "doc": "TDMA: length of a slot, >= a packet's duration + tdma_guard_s; 0: exactly that.", "unit": "s"})
    tdma_guard_s: float = field(default=0.0, metadata={
        "doc": "TDMA: the part of a slot left for the packet's propagation, >= fleet_diameter_m / sound_speed_mps "
               "+ one control period (a slot starts at the first control step at or after its time).",
        "unit": "s"})
    tdma_order: tuple[str, ...] = field(default=(), metadata={
        "doc": "TDMA: the vehicles in slot order, each once; empty: followers then leaders, in file order."})
    fleet_diameter_m: float = field(default=0.0, metadata={
        "doc": "TDMA: the largest distance between two vehicles during the run (what the guard must cover), > 0 "
               "with tdma; it must be at least the diameter of the initial positions.", "unit": "m"})

    def __post_init__(self) -> None:
        object.__setattr__(self, "bit_rate_bps", _nonneg("bit_rate_bps", self.bit_rate_bps))
        for name, low in (("message_bits", 0), ("field_bits", 1), ("header_bits", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ConfigError(f"{name}: must be an integer >= {low}, got {v!r}")
        if not (isinstance(self.sound_speed_mps, int | float) and self.sound_speed_mps > 0):
            raise ConfigError(f"sound_speed_mps: must be > 0, got {self.sound_speed_mps!r}")
        if self.capture_sir_db is not None and not (isinstance(self.capture_sir_db, int | float)
                                                    and math.isfinite(self.capture_sir_db)):
            raise ConfigError(f"capture_sir_db: must be a finite number, got {self.capture_sir_db!r}")
        _choice("spreading", self.spreading, SPREADING_KINDS)
        _choice("mac", self.mac, MAC_KINDS)
        for name in ("tdma_slot_s", "tdma_guard_s", "fleet_diameter_m"):
            object.__setattr__(self, name, _nonneg(name, getattr(self, name)))
        order = self.tdma_order
        if not isinstance(order, list | tuple) or not all(isinstance(x, str) for x in order):
            raise ConfigError(f"tdma_order: must be an array of vehicle names, got {order!r}")
        object.__setattr__(self, "tdma_order", tuple(order))
        if len(set(order)) != len(order):
            raise ConfigError(f"tdma_order: names a vehicle twice: {list(order)!r}")
        if self.bit_rate_bps == 0:
            set_keys = [f.name for f in fields(self) if getattr(self, f.name) != f.default
                        and f.name != "bit_rate_bps"]
            if set_keys:
                raise ConfigError(f"bit_rate_bps: must be > 0 when other keys of [network.medium] are set "
                                  f"({', '.join(set_keys)})")
        if self.mac == "tdma":
            if self.fleet_diameter_m <= 0:
                raise ConfigError("fleet_diameter_m: must be > 0 with mac = \"tdma\" (what the guard must cover)")
            if self.tdma_slot_s and self.tdma_slot_s < self.packet_s + self.tdma_guard_s - 1e-12:  # round-off
                raise ConfigError(f"tdma_slot_s: must be >= a packet's duration {self.packet_s:g} s + tdma_guard_s "
                                  f"{self.tdma_guard_s:g} s, got {self.tdma_slot_s:g}")
            if self.tdma_guard_s < self.fleet_diameter_m / self.sound_speed_mps - 1e-12:
                raise ConfigError(f"tdma_guard_s: must be >= fleet_diameter_m / sound_speed_mps = "
                                  f"{self.fleet_diameter_m / self.sound_speed_mps:g} s, got {self.tdma_guard_s:g}")

    @property
    def active(self) -> bool:
        """Whether the medium is on (packets take time, and interfere as asked)."""
        return self.bit_rate_bps > 0

    @property
    def bits(self) -> int:
        """A message's size: message_bits, or the header and one field_bits per transmitted field."""
        return self.message_bits or self.header_bits + MSG_SIZE * self.field_bits

    @property
    def slot_s(self) -> float:
        """TDMA: a slot's length (tdma_slot_s, or a packet and the guard when it is 0)."""
        return self.tdma_slot_s or self.packet_s + self.tdma_guard_s

    @property
    def packet_s(self) -> float:
        """How long a message occupies the water (0 with the medium off)."""
        return self.bits / self.bit_rate_bps if self.active else 0.0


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
    medium: MediumParams = field(default_factory=MediumParams, metadata={
        "doc": "The shared medium (packet durations, half-duplex modems, collisions, TDMA): `[network.medium]` "
               "below."})

    @property
    def ideal(self) -> bool:
        """True for the ideal channel (today's runs, bit for bit): nothing above differs from the defaults."""
        return (self.channel == ChannelParams() and not self.links and not self.senders
                and not self.quantization.active and not self.events and not self.topologies
                and not self.medium.active)
