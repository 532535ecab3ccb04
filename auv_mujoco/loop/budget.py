"""Memory a run will need, estimated from the scenario alone, and refused before anything is allocated.

The estimate (bytes) adds named parts, each counted from the shapes the run allocates:

* ``record``: the recorder's memory map, exactly (:func:`auv_mujoco.loop.recorder.record_shapes` and
  :func:`~auv_mujoco.loop.recorder.layout`, the function and the layout the Recorder itself allocates from):
  ceil(n / every) samples of the testbed's signals, of the laws' declared signals (:func:`record_signals`,
  learnt from the laws' classes as the loop learns them from the laws) and of the thrusters';
* ``derived``: the arrays the loop's result computes from the record after the run
  (:func:`~auv_mujoco.loop.recorder.derived_shapes`: targets, hull distances, z1 from the true states, the
  wrench parts when ``logging.forces`` records them) and, over a channel, the per-sample channel arrays of
  :func:`auv_mujoco.loop.network_record.network_arrays` (msg_age_s and link_up, (K, E) each);
* ``analysis``: the temporaries of that computation, of the summary and of writing trajectory.npz (which copies
  nothing): ANALYSIS_OVERHEAD times the testbed's arrays of the record and the derived arrays (a law's declared
  signals are written, not analysed);
* ``channel``: the acoustic channel's per-edge state (:class:`auv_mujoco.world.channel.Channel`): the delivery
  log, one row per message kept, at most one per broadcast of each edge's sender over the run (CHANNEL_LOG_BYTES
  per row at its peak), the messages on the way, the streams' uniforms;
* ``leaders``: the leaders' table, of which the loop holds one window (:class:`auv_mujoco.loop.closed_loop
  .LeadersTable`: phi, phi_dot and t of two chunks of steps, plus the evaluation of one chunk): ``min(n,
  LEADERS_STEPS) * (9 L + 1)`` floats, whatever the duration (a long run thinned by ``[logging] every`` fits);
* ``network`` and ``delay``: the controller's weights ``M (s + 1) 3`` and hidden layer ``2 s n_in`` for s hidden
  neurons, and the ``nu(t - t_d)`` ring buffer of ``(t_d / dt + 1) M 3`` floats;
* ``thrusters``: the allocation's table of 2^n subset pseudo-inverses per follower (n thrusters);
* ``recording`` (when a Rerun recording is written): the recording is encoded in memory and written at the
  end, and the run's peak grows by ``RRD_MEMORY_FACTOR`` times its encoded size, counted as
  ``RRD_BYTES_PER_VEHICLE_FRAME`` per vehicle per frame at ``[logging] rerun_rate_hz`` plus
  ``RRD_BYTES_PER_FOLLOWER`` per follower (its entities' chunks);
* ``current``: a ``grid`` current's window (:func:`auv_mujoco.world.current_grid.window_bytes_bound`: two time
  slices of u and v over at most the whole layer, with the temporaries of reading the next);
* ``graph``: the communication graph's dense adjacency, ``M (M + L)`` floats, ``GRAPH_COPIES`` times (it is
  a model of the graph, :class:`auv_mujoco.world.graph.Graph`, quadratic in the fleet: 8 GB at 32 000 followers);
* ``base``: a fixed ``BASE_BYTES`` for MuJoCo, the interpreter and the imports.

A refusal names the scenario key behind the largest share (the parts grouped by the key that drives them): the
law (``controller.kind``) and its signal when a declared signal is most of the record. Sizes are Python integers
and floats (no int64 or float conversion that could overflow), so ``duration_s = 1e308`` gives an estimate of
``inf`` and a one-line refusal, not an OverflowError. The limit is the memory the process may use
(:func:`memory_limit_bytes`): ``AUV_MUJOCO_MEMORY_LIMIT`` if set (bytes, or with a suffix K/M/G/T), else the
smallest of the cgroup's ``memory.max``, ``RLIMIT_AS`` and 90 % of ``MemAvailable``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from auv_mujoco.errors import ConfigError

BASE_BYTES = 300e6
"""MuJoCo, numpy and the interpreter (measured peak RSS of a 1 s paper run: 70 MB without a Rerun recording, 150 MB
with one), and the few megabytes any run allocates besides its arrays."""

RRD_BYTES_PER_VEHICLE_FRAME = 134.0
RRD_BYTES_PER_FOLLOWER = 115e3
"""The encoded recording's size: per vehicle and frame, and per follower (one chunk per entity and send, each with
its schema), fitted to the shipped recordings (paper 80 s: 4.66 MB, large 30 s: 7.05 MB; bounding the swarm's
80.8 MB at 122 MB)."""
RRD_MEMORY_FACTOR = 7.0
"""The run's peak memory grows by this many times the recording's encoded size (measured: the swarm's 80.8 MB
recording raised its peak by 562 MB, 7.0 x, over the same run without one, and its 2 s run's 70.8 MB by 610 MB,
8.6 x, which the size's per-follower part, 116 MB there, covers: 926 MB peak against 1274 MB estimated; the
paper and large runs by 103 and 157 MB, within the base's allowance for Rerun's libraries)."""

ANALYSIS_OVERHEAD = 0.5
"""Peak temporaries of the result, the summary and the trajectory's write, per byte of the testbed's recorded and
derived arrays (measured 0.17-0.31 over 25-40 s of the shipped scenarios, the most with thrusters and the wrench
parts; tests/test_budget.py checks the whole estimate against the peak of runs)."""

WRITING_BYTES = float(8 << 20)
"""trajectory.npz is written in chunks of this many bytes (``sinks.run_dir.WRITE_BACK_BYTES``), by a thread, while
the summary's temporaries are alive: the peak then holds one chunk more (measured: 8.5 MB above the other parts
in 3 runs of 4 of the dense-channel case of tests/test_budget.py, 0 in the fourth)."""
CHANNEL_LOG_BYTES = 48.0
"""Bytes per row of the channel's delivery log at its peak: arrival step, edge and sent time (24 bytes), held in
chunks while deliveries() joins them into one copy (24 more); ages() then sorts that copy by edge with 16 bytes of
indices per row, once the chunks are gone (40)."""

GRAPH_COPIES = 2.5
"""Dense (M, M + L) adjacencies alive at once while a graph is built and checked (measured: 2.1-2.2 x its size
in the peak of building the 4000- and 8000-follower bench fleets, whose adjacency is 128 and 512 MB)."""

RANGE_NOMINAL_M = 1500.0
"""The distance a range latency is counted over when no max_range_m bounds it (1 s of sound): it sets only how
many messages each edge holds on the way."""

LEADERS_STEPS = 3 * 4096.0
"""Control steps of the leaders' table in memory at once: the window of 2 x closed_loop.TABLE_CHUNK steps plus
the phi, phi_dot, phi_ddot of the chunk being evaluated (tests/test_long_runs.py checks it against TABLE_CHUNK)."""

NEURAL_INPUTS = 16.0
"""Upper bound of the network's input size n_in (10 in the paper's design)."""

ROW_BYTES = 20e3
"""Memory per run of a sweep held by the parent (its RunSpec with the scenario dict and its result row);
measured 9-14 kB for the shipped sweeps (tracemalloc), rounded up."""

_FLOAT = 8.0
_DOF = 3


@dataclass(frozen=True)
class Estimate:
    """Estimated bytes per part; ``keys`` names the scenario key that drives each part, ``hints`` what to do."""

    parts: dict[str, float]
    keys: dict[str, str]
    hints: dict[str, str]

    @property
    def total(self) -> float:
        return sum(self.parts.values())

    @property
    def largest(self) -> str:
        return max(self.parts, key=lambda k: self.parts[k])

    def by_key(self) -> dict[str, float]:
        """Bytes per scenario key (the parts a key drives, added), without the fixed "base"."""
        out: dict[str, float] = {}
        for part, v in self.parts.items():
            if part != "base":
                out[self.keys[part]] = out.get(self.keys[part], 0.0) + v
        return out

    def to_blame(self, limit: float) -> str:
        """The part to name when the total exceeds ``limit``: the largest part of the key with the largest share
        ("base", the fixed cost, only when it alone exceeds the limit)."""
        rest = [k for k in self.parts if k != "base"]
        if "base" in self.parts and (self.parts["base"] > limit or not rest):
            return "base"
        shares = self.by_key()
        key = max(shares, key=lambda k: shares[k])
        return max((k for k in rest if self.keys[k] == key), key=lambda k: self.parts[k])


def _f(x: object) -> float:
    try:
        return float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return math.inf


def _law_key(sc: object, i: int) -> str:
    return "controller.kind" if sc.followers[i].controller is None else f"followers[{i}].controller.kind"  # type: ignore[attr-defined]


def record_signals(scenario: object) -> tuple[dict[str, tuple[int, ...]] | None, dict[str, str]]:
    """The laws' declared signals as the loop will record them, before any law is built: None for the batched
    DSC fleet (:func:`auv_mujoco.loop.laws.fleet_law`'s condition: one built-in batchable law for every
    follower), else the union in follower order of each follower's law class's ``signals``
    (:func:`auv_mujoco.loop.laws.law_signals` over the built laws: the first declaration of a name wins), name
    -> per-follower shape. Also: signal name -> the scenario key of the first law declaring it.

    A law that cannot be resolved, or a declaration the loop will refuse, is left out here: the loop reports it
    (exit 2) before it allocates anything.
    """
    from auv_mujoco.loop.laws import RESERVED
    from controllers.dsc_law import DSCLaw
    from controllers.interface import LawError, Signal
    from controllers.registry import resolve

    sc = scenario
    specs = [sc.controller_of(i) for i in range(len(sc.followers))]  # type: ignore[attr-defined]
    source = sc.source  # type: ignore[attr-defined]
    base_dir = Path(source).parent if source and Path(source).is_file() else None  # where the loop looks too
    classes: dict[str, type | None] = {}

    def law(kind: str) -> type | None:
        if kind not in classes:
            try:
                classes[kind] = resolve(kind, base_dir=base_dir)
            except LawError:
                classes[kind] = None
        return classes[kind]

    first = specs[0] if specs else None
    if first is not None and all(s.kind == first.kind and s.gains == first.gains and s.neural == first.neural
                                 and s.initial == first.initial for s in specs):
        cls = law(first.kind)
        if cls is not None and issubclass(cls, DSCLaw) and cls.batchable:
            return None, {}
    shapes: dict[str, tuple[int, ...]] = {}
    owner: dict[str, str] = {}
    for i, spec in enumerate(specs):
        cls = law(spec.kind)
        try:
            declared = tuple(getattr(cls, "signals", ()) or ())
        except TypeError:
            continue
        for s in declared:
            if isinstance(s, Signal) and s.name not in RESERVED and s.name not in shapes:
                shapes[s.name] = tuple(s.shape)
                owner[s.name] = _law_key(sc, i)
    return shapes, owner


def built_signals(scenario: object, laws: Sequence[object]) -> tuple[dict[str, tuple[int, ...]],
                                                                      dict[str, str]]:
    """What :func:`record_signals` gives, from the built laws (follower order) instead of their classes: a law
    may set ``signals`` on the instance in ``__init__``, from its parameters."""
    shapes: dict[str, tuple[int, ...]] = {}
    owner: dict[str, str] = {}
    for i, law in enumerate(laws):
        for s in law.signals:  # type: ignore[attr-defined]
            if s.name not in shapes:
                shapes[s.name] = tuple(s.shape)
                owner[s.name] = _law_key(scenario, i)
    return shapes, owner


def graph_bytes(n_followers: int, n_leaders: int) -> float:
    """The ``graph`` part: GRAPH_COPIES dense (M, M + L) float64 adjacencies, bytes."""
    return GRAPH_COPIES * _size(8 * n_followers * (n_followers + n_leaders))


def _size(n_bytes: int) -> float:
    """An exact integer size as a float (inf beyond float64)."""
    try:
        return float(n_bytes)
    except OverflowError:
        return math.inf


def _bytes(shapes: dict[str, tuple[int, ...]]) -> float:
    return _size(sum(8 * math.prod(s) for s in shapes.values()))


def _channel_parts(sc: object, n: float, duration_s: float, dt: float) -> tuple[float, float, float]:
    """(E, rows of the delivery log at most, bytes of the per-edge state) of the scenario's channel."""
    from controllers.messages import MSG_SIZE

    net = sc.network  # type: ignore[attr-defined]
    names = list(sc.follower_names) + list(sc.leader_names)  # type: ignore[attr-defined]
    tops = [tuple(sc.edges)] + [tp.edges for tp in net.topologies]  # type: ignore[attr-defined]
    pairs = sorted({(r, s) for es in tops for r, s, *_ in es})
    e = float(len(pairs))
    c = net.channel
    own = dict(net.senders)

    def period(name: str) -> float:
        p = own[name].broadcast_period_s if name in own and own[name].broadcast_period_s is not None else None
        return _f(c.broadcast_period_s if p is None else p)

    def broadcasts(name: str) -> float:
        t = period(name)
        return n if t <= 0 else min(n, math.floor(duration_s / t) + 1)

    rows = float(sum(broadcasts(s) for _, s in pairs))
    lats = [(c.latency, c.max_range_m)] + [(lk.latency or c.latency, c.max_range_m if lk.max_range_m is None
                                            else lk.max_range_m) for lk in net.links]

    def latency_s(lat: object, max_range_m: float) -> float:
        kind = lat.kind  # type: ignore[attr-defined]
        if kind == "fixed":
            return _f(lat.value_s)  # type: ignore[attr-defined]
        if kind == "uniform":
            return _f(lat.max_s)  # type: ignore[attr-defined]
        if kind == "range":
            dist = max_range_m if math.isfinite(max_range_m) else RANGE_NOMINAL_M
            return dist / _f(lat.sound_speed_mps) + _f(lat.processing_s)  # type: ignore[attr-defined]
        return 0.0

    lat_max = max(latency_s(lat, _f(r)) for lat, r in lats)
    step = max(dt, min((period(nm) for nm in names), default=0.0))
    on_way = min(n, math.ceil(lat_max / step) + 1) if step > 0 else n
    cap = 4.0
    while cap <= on_way and cap < math.inf:
        cap = cap * 2 if cap < 2.0**62 else math.inf
    width = min(4096.0, max(256.0, 2.0**20 / max(1.0, e)))  # world.channel.stream_width
    width_tx = min(4096.0, max(256.0, 2.0**20 / max(1.0, len(names))))
    log_cap = max(1024.0, 4 * e * (cap + 1))
    state = _FLOAT * (e * width + len(names) * width_tx  # the streams' uniforms
                      + 1.5 * e * cap * (MSG_SIZE + 1)  # the messages on the way (old and new while it grows)
                      + e * (MSG_SIZE + 24))  # the held messages and the per-edge parameters
    state += 24.0 * log_cap  # the log being filled
    return e, rows, state


def estimate_run(scenario: object, *, recording: bool = False,
                 signals: tuple[dict[str, tuple[int, ...]] | None, dict[str, str]] | None = None) -> Estimate:
    """The memory one run of ``scenario`` (a :class:`~auv_mujoco.scenario.model.Scenario`) will use, bytes;
    ``signals``: the laws' declared signals and their keys (:func:`built_signals`), default
    :func:`record_signals`."""
    from auv_mujoco.loop.recorder import derived_shapes, layout, record_shapes

    sc = scenario
    sim = sc.simulation  # type: ignore[attr-defined]
    m_i = len(sc.followers)  # type: ignore[attr-defined]
    nl_i = len(sc.leaders)  # type: ignore[attr-defined]
    m, n_l = float(m_i), float(nl_i)
    dt = _f(sim.control_period_s)
    duration = _f(sim.duration_s)
    ratio = duration / dt if dt > 0 else math.inf
    every_i = sc.logging.every  # type: ignore[attr-defined]
    n_thr = max((len(f.vehicle.thrusters) for f in sc.followers), default=0)  # type: ignore[attr-defined]
    signals, owner = record_signals(sc) if signals is None else signals
    channel = not sc.network.ideal  # type: ignore[attr-defined]
    keys = {
        "record": "simulation.duration_s",
        "derived": "simulation.duration_s",
        "analysis": "simulation.duration_s",
        "channel": "network.broadcast_period_s",
        "leaders": "leaders",
        "network": "controller.neural.n_hidden",
        "delay": "controller.neural.t_d_s",
        "thrusters": "vehicle.thrusters",
        "writing": "simulation.duration_s",
        "graph": "followers",
        "base": "simulation.duration_s",
    }
    every_hint = "keep fewer samples with [logging] every (--every N) or shorten simulation.duration_s"
    hints = {
        "record": every_hint,
        "derived": every_hint,
        "analysis": every_hint,
        "channel": "broadcast less often (network.broadcast_period_s) or shorten simulation.duration_s: the "
                   "channel logs every message a receiver keeps",
        "leaders": "use fewer leaders",
        "graph": "use fewer followers (the graph's adjacency is dense: M (M + L) floats)",
        "network": "use fewer hidden neurons",
        "delay": "shorten the delay",
        "thrusters": "use fewer thrusters per vehicle",
        "writing": "free memory or raise AUV_MUJOCO_MEMORY_LIMIT",
        "base": "free memory or raise AUV_MUJOCO_MEMORY_LIMIT",
    }
    if math.isfinite(ratio) and isinstance(every_i, int):
        n_steps = round(ratio)  # Simulation.n_control_steps, as the loop sizes the recorder
        n = _size(n_steps)
        shapes = record_shapes(n_steps, m_i, nl_i, every_i, signals, n_thr,
                               sc.current.active and sc.current.spatial)  # type: ignore[attr-defined]
        k = shapes["t_s"][0]
        record = _size(layout(shapes)[1])
        derived_arr = derived_shapes(k, m_i, z1=channel or signals is not None, forces=sc.records_forces)  # type: ignore[attr-defined]
        derived = _bytes(derived_arr)
        own_signals = _bytes({s: shapes[s] for s in (signals or {})})
        if owner:
            big = max(owner, key=lambda s: math.prod(shapes[s]))
            if 2 * own_signals > record:  # the declared signals are most of the record: name the largest
                keys["record"] = owner[big]
                hints["record"] = (f"its declared signal {big!r} (shape {signals[big]} per follower and sample) "  # type: ignore[index]
                                   f"takes {human(_size(8 * math.prod(shapes[big])))} of it: declare a smaller "
                                   "signal, or keep fewer samples with [logging] every (--every N)")
    else:
        n = k = math.inf
        record = derived = own_signals = math.inf
    parts = {"record": record, "derived": derived}
    if channel:
        e, rows, state = _channel_parts(sc, n, duration, dt)
        parts["derived"] += _FLOAT * (2 * k * e + k + 2 * e)  # msg_age_s, link_up, topology, edge_sent/delivered
        parts["channel"] = CHANNEL_LOG_BYTES * rows + state
    rest = record - own_signals if math.isfinite(record) else math.inf  # the testbed's own arrays of the record
    parts["analysis"] = ANALYSIS_OVERHEAD * (rest + parts["derived"])
    parts["writing"] = WRITING_BYTES
    neural = sc.controller.neural  # type: ignore[attr-defined]
    s = _f(neural.n_hidden)
    delay = _f(neural.t_d_s) / dt if dt > 0 else math.inf
    parts.update({
        "leaders": min(n, LEADERS_STEPS) * (9 * n_l + 1) * _FLOAT,
        "network": (m * (s + 1) * 3 * 3 + 2 * s * NEURAL_INPUTS) * _FLOAT,
        "delay": (delay + 1) * m * 3 * _FLOAT,
    })
    if n_thr:
        parts["thrusters"] = m * 2.0**n_thr * n_thr * _DOF * _FLOAT
    parts["graph"] = graph_bytes(m_i, nl_i)
    cur = sc.current  # type: ignore[attr-defined]
    if cur.active and cur.kind == "grid":
        from auv_mujoco.world.current_grid import window_bytes_bound

        parts["current"] = window_bytes_bound(cur)
        keys["current"] = "current.file"
        hints["current"] = "use a file with fewer points per layer (its window is read over the fleet's box)"
    parts["base"] = BASE_BYTES
    if recording:
        rate = _f(sc.logging.rerun_rate_hz)  # type: ignore[attr-defined]
        frames = min(n, duration * rate)
        encoded = frames * (m + n_l) * RRD_BYTES_PER_VEHICLE_FRAME + m * RRD_BYTES_PER_FOLLOWER
        parts["recording"] = RRD_MEMORY_FACTOR * encoded
        keys["recording"] = "logging.rerun_rate_hz"
        hints["recording"] = "lower [logging] rerun_rate_hz or pass --no-rrd"
    return Estimate(parts, {p: keys[p] for p in parts}, {p: hints[p] for p in parts})


def _parse_bytes(text: str) -> float | None:
    t = text.strip().upper().removesuffix("B")
    mult = {"K": 2.0**10, "M": 2.0**20, "G": 2.0**30, "T": 2.0**40}.get(t[-1:], 1.0)
    try:
        v = float(t[:-1] if mult != 1.0 else t) * mult
    except ValueError:
        return None
    return v if v > 0 and math.isfinite(v) else None


def memory_limit_bytes() -> tuple[float, str]:
    """What this process may use, bytes, and where that figure comes from."""
    env = os.environ.get("AUV_MUJOCO_MEMORY_LIMIT")
    if env:
        v = _parse_bytes(env)
        if v is None:
            raise ConfigError(f"AUV_MUJOCO_MEMORY_LIMIT: expected bytes such as 4G or 512M, got {env!r}")
        return v, "AUV_MUJOCO_MEMORY_LIMIT"
    found: list[tuple[float, str]] = []
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    found.append((0.9 * float(line.split()[1]) * 1024, "available memory"))
    except OSError:
        pass
    try:
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as f:
            text = f.read().strip()
        if text.isdigit():
            found.append((float(text), "the cgroup's memory.max"))
    except OSError:
        pass
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            found.append((float(soft), "ulimit -v"))
    except (ImportError, OSError, ValueError):
        pass
    if not found:
        return math.inf, "no known limit"
    return min(found)


def human(n_bytes: float) -> str:
    """1.2 GB, 340 MB, ... (inf for an estimate that overflows)."""
    if not math.isfinite(n_bytes):
        return "more than can be counted"
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= size:
            return f"{n_bytes / size:.3g} {unit}"
    return f"{n_bytes:.0f} B"


def check_part_fits(part: str, n_bytes: float, *, key: str, hint: str, what: str) -> None:
    """:func:`check_fits` for what is not a run (bench's fleet, example1): one part of ``n_bytes`` beside the
    fixed base; a refusal names ``key`` and gives ``hint``."""
    check_fits(Estimate({part: n_bytes, "base": BASE_BYTES}, {part: key, "base": key},
                        {part: hint, "base": "free memory or raise AUV_MUJOCO_MEMORY_LIMIT"}), what=what)


def check_fits(estimate: Estimate, *, what: str = "the run", copies: float = 1.0, extra_bytes: float = 0.0,
               extra_key: str | None = None, extra_hint: str | None = None, key: str | None = None) -> None:
    """Refuse (ConfigError, exit 2) an estimate beyond :func:`memory_limit_bytes`.

    Args:
        estimate: one run's estimate.
        what: what is estimated, for the message ("the run", "the sweep", "an episode").
        copies: runs in memory at once (a sweep's parallel workers).
        extra_bytes: memory besides the runs (a sweep's table of runs).
        extra_key, extra_hint: the key and the advice when extra_bytes is the largest part.
        key: the key to name instead of the estimate's own (a sweep's axis that makes its largest run).
    """
    limit, source = memory_limit_bytes()
    total = copies * estimate.total + extra_bytes
    if total <= limit:
        return
    part = estimate.to_blame(limit)
    name, hint = estimate.keys[part], estimate.hints[part]
    share = estimate.parts[part] if part == "base" else estimate.by_key()[name]
    if extra_key is not None and extra_bytes > copies * share:
        name, hint = extra_key, extra_hint or hint
    elif key is not None and part != "base":
        name = key
    raise ConfigError(
        f"{name}: {what} would need about {human(total)} of memory, more than the {human(limit)} allowed "
        f"({source}); {hint}"
    )


MAX_STEPS = 2.0**53
"""Most control steps a run may have: beyond 2^53 a step's index k, and so its time k dt, is no longer exact in
float64 (the memory no longer bounds the length, since a thinned record and the leaders' window are small)."""


def check_steps(scenario: object) -> None:
    """Refuse (ConfigError, exit 2) a run of more than MAX_STEPS control steps."""
    sim = scenario.simulation  # type: ignore[attr-defined]
    dt = _f(sim.control_period_s)
    n = _f(sim.duration_s) / dt if dt > 0 else math.inf
    if not n <= MAX_STEPS:
        raise ConfigError(f"simulation.duration_s: {n:.3g} control steps, more than the 2^53 a run can count "
                          "exactly; shorten simulation.duration_s")


def check_run(scenario: object, *, recording: bool = False, what: str = "the run",
              signals: tuple[dict[str, tuple[int, ...]] | None, dict[str, str]] | None = None) -> None:
    """:func:`check_steps`, then :func:`check_fits` for one run of ``scenario`` (ClosedLoop calls it before
    allocating anything, and again with the built laws' ``signals`` when they differ from their classes')."""
    check_steps(scenario)
    check_fits(estimate_run(scenario, recording=recording, signals=signals), what=what)


MAX_RUNS = 100_000
"""Most runs one sweep invocation may hold: the parent builds every run's scenario dict before the first run
(about 1.6 ms and 7 kB each, measured on the shipped sweeps), so 1e6 runs would spend half an hour and ~10 GB
before starting. Larger campaigns are several sweeps (each with its --out)."""


PROBE_VALUES = 32
"""Values of a non-numeric sweep axis tried for the largest run (beyond that, the ones of the longest TOML text)."""


def _probes(group: list) -> list[int]:
    """The indices of a group's values (a zip group varies as one axis) among which its largest run is looked
    for: both ends of every numeric axis (a run's size is monotonic in each number that sets it: duration,
    period, every, counts), and the values of any other axis."""
    import json

    n = len(group[0].values)
    out: set[int] = set()
    for ax in group:
        vals = ax.values
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            out.update((min(range(n), key=lambda i: _f(vals[i])), max(range(n), key=lambda i: _f(vals[i]))))
        elif n <= PROBE_VALUES:
            out.update(range(n))
        else:
            by_size = sorted(range(n), key=lambda i: -len(json.dumps(vals[i], default=str)))
            out.update(by_size[:PROBE_VALUES])
    return sorted(out)


def _steps_of(scenario: object) -> float:
    sim = scenario.simulation  # type: ignore[attr-defined]
    dt = _f(sim.control_period_s)
    return _f(sim.duration_s) / dt if dt > 0 else math.inf


def check_sweep(sweep: object, *, workers: int, duration_s: float | None = None) -> None:
    """Refuse a sweep with more than MAX_RUNS runs, or whose largest run (``workers`` at once) and table do not
    fit, naming the axis that makes that run large.

    The largest run is looked for without expanding the design: each group of axes is tried alone at its
    :func:`_probes` values (the others at the base's), and the values that give each group its largest estimate
    are then combined (``2 + the probes`` scenarios parsed, not the product: 0.03-0.4 s for the shipped sweeps).
    Called before any run's scenario dict is built.
    """
    from auv_mujoco.scenario.load import parse_scenario

    n = sweep.n_runs  # type: ignore[attr-defined]
    groups = sweep.groups()  # type: ignore[attr-defined]
    key = max(groups, key=lambda g: len(g[0].values))[0].key if groups else "axis"
    if n > MAX_RUNS:
        raise ConfigError(f"{key}: the sweep has {n} runs, more than the {MAX_RUNS} one sweep may hold; split it "
                          f"into several sweeps (fewer values of {key}), each with its own --out")

    def scenario_of(choice: dict[int, int]) -> object | None:
        data = sweep.cell_data(choice, duration_s=duration_s)  # type: ignore[attr-defined]
        try:
            return parse_scenario(data, source=sweep.base_label)  # type: ignore[attr-defined]
        except ConfigError:
            return None  # the runs are validated one by one (a bad combination is a row with status "failed")

    base = scenario_of({})
    if base is None:
        return
    base_total = estimate_run(base).total
    best: dict[int, tuple[int, float, object]] = {}
    for g, group in enumerate(groups):
        for i in _probes(group):
            sc = scenario_of({g: i})
            if sc is None:
                continue
            steps = _steps_of(sc)
            if not steps <= MAX_STEPS:
                ax = group[0]
                raise ConfigError(f"{ax.key}: the sweep's run with {ax.key} = {ax.label(i)} has {steps:.3g} "
                                  "control steps, more than the 2^53 a run can count exactly; take smaller values")
            total = estimate_run(sc).total
            if g not in best or total > best[g][1]:
                best[g] = (i, total, sc)
    largest = scenario_of({g: i for g, (i, _, _) in best.items()}) if best else base
    if largest is None:  # the combination is not a valid run: the largest of the valid ones tried
        largest = max((b[2] for b in best.values()), key=lambda sc: estimate_run(sc).total)
    check_steps(largest)
    what = f"the sweep ({n} runs, {workers} at a time)"
    grown = {g: t - base_total for g, (_, t, _) in best.items() if t > base_total}
    axis_key = None
    if grown:
        g = max(grown, key=lambda k: grown[k])
        ax, i = groups[g][0], best[g][0]
        axis_key = ax.key
        what = f"the sweep ({n} runs, {workers} at a time; its largest with {ax.key} = {ax.label(i)})"
    check_fits(estimate_run(largest), what=what, copies=workers, extra_bytes=n * ROW_BYTES, extra_key=key,
               extra_hint=f"split it into several sweeps (fewer values of {key})", key=axis_key)
