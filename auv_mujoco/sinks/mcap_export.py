"""A run directory as one MCAP file of ROS 2 messages (``auv-mujoco export RUN_DIR --mcap PATH``; docs/mcap.md).

What it holds, for every kept sample of ``trajectory.npz`` (all of them, or one in ``every``), stamped with the
simulation time (t = 0 is the Unix epoch, so a viewer's clock reads the simulated seconds):

| topic | type | frame |
|---|---|---|
| ``/fleet/<vehicle>/pose`` | geometry_msgs/msg/PoseStamped | ``map`` (ENU) |
| ``/fleet/<vehicle>/odom`` | nav_msgs/msg/Odometry | pose in ``map``, twist in ``<vehicle>/base_link`` (FLU) |
| ``/fleet/<follower>/wrench`` | geometry_msgs/msg/WrenchStamped | ``<follower>/base_link``: tau |
| ``/fleet/<follower>/wrench/<part>`` | geometry_msgs/msg/WrenchStamped | the same: ``force_<part>`` when recorded |
| ``/fleet/markers`` | visualization_msgs/msg/MarkerArray | ``map``: leaders, hull (outline, area), followers |
| ``/tf`` | tf2_msgs/msg/TFMessage | each vehicle's ``<vehicle>/base_link`` in ``map`` |
| ``/rosout`` | rcl_interfaces/msg/Log | the run's events (those of its recording's ``/events``) |

The frames are converted as :mod:`auv_mujoco.sinks.ros_frames` says; the messages are encoded by
:mod:`auv_mujoco.sinks.cdr` and described by :mod:`auv_mujoco.sinks.ros2_schemas`; the file is written by the
``mcap`` library (chunked, zstd). It is written beside PATH as ``.PATH.incomplete-<pid>``, synced and renamed
into place, so PATH is never a half-written file.
"""

from __future__ import annotations

import json
import os
import re
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from auv_mujoco.analysis.metrics import hull_polygons
from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import world_to_body
from auv_mujoco.plant.hydrodynamics import WRENCH_COMPONENTS
from auv_mujoco.sinks.cdr import CdrWriter, batch
from auv_mujoco.sinks.rerun_events import derived_events
from auv_mujoco.sinks.rerun_layout import HULL_TOL_M
from auv_mujoco.sinks.ros2_schemas import schema_name, schema_text
from auv_mujoco.sinks.ros_frames import body_to_flu, position_enu, quaternion_enu
from auv_mujoco.sinks.run_dir import fsync_dir, guarded_output, naming

__all__ = [
    "LOGGER_NAME",
    "LOG_LEVELS",
    "LOG_TOPIC",
    "MARKER_TOPIC",
    "MESSAGES_PER_BLOCK",
    "TF_TOPIC",
    "WORLD_FRAME",
    "ExportData",
    "ExportSummary",
    "export_mcap",
    "read_run_dir",
    "topic_token",
]

WORLD_FRAME = "map"
"""The frame of every pose and marker: ENU, its origin the testbed's (north, east) = (0, 0)."""
MARKER_TOPIC = "/fleet/markers"
TF_TOPIC = "/tf"
LOG_TOPIC = "/rosout"
LOGGER_NAME = "auv_mujoco"
LOG_LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "ERROR": 40, "FATAL": 50}
"""rcl_interfaces/msg/Log's levels by the events' level names."""

MESSAGES_PER_BLOCK = 1 << 16
"""About this many messages are encoded at once: each channel's messages of a block of samples are built with
numpy, then written in time order, and progress is reported after each block. It bounds the memory the encoded
messages take (about 20 MB for the paper's 23 channels, 2849 samples a block; 45 MB for the swarm's 3011, 21
samples a block)."""

NEEDED = ("t_s", "eta", "nu", "tau", "leaders_eta", "leaders_eta_dot", "follower_names", "leader_names")
"""The arrays of trajectory.npz the export reads (besides ``z1``, ``hull_distance_m`` and ``force_<part>``)."""

ODOM_COVARIANCE = 36
"""Doubles of each covariance of nav_msgs/Odometry (6 x 6 row major): zeros, the poses are the simulation's own."""

# visualization_msgs/Marker constants (ros2_schemas.DEFINITIONS)
_LINE_STRIP, _SPHERE_LIST, _TRIANGLE_LIST = 4, 7, 11
# colours (r, g, b, a) from Okabe and Ito's palette, told apart with the common colour blindnesses: inside and
# outside the hull are sky blue and orange, not green and red
_LEADER_RGBA = (0.835, 0.369, 0.0, 1.0)  # vermilion
_HULL_RGBA = (0.0, 0.447, 0.698, 1.0)  # blue
_HULL_AREA_RGBA = (0.0, 0.447, 0.698, 0.15)
_INSIDE_RGBA = (0.337, 0.706, 0.914, 1.0)  # sky blue
_OUTSIDE_RGBA = (0.902, 0.624, 0.0, 1.0)  # orange
_LEADER_DIAMETER_M, _FOLLOWER_DIAMETER_M, _HULL_LINE_M = 1.0, 0.6, 0.1


@dataclass(frozen=True)
class ExportData:
    """What the export reads from a run directory (SI, the testbed's frames: docs/run-directory.md)."""

    t_s: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    tau: np.ndarray
    leaders_eta: np.ndarray
    leaders_eta_dot: np.ndarray
    hull_distance_m: np.ndarray
    follower_names: list[str]
    leader_names: list[str]
    parts: dict[str, np.ndarray]
    """``force_<part>`` (K, M, 3) by part, those the run recorded (``[logging] forces``)."""
    metrics: dict
    events: list[tuple[float, str, str]]
    """(t_s, text, level) sorted by time: :func:`auv_mujoco.sinks.rerun_events.derived_events` of the run."""


@dataclass(frozen=True)
class ExportSummary:
    path: Path
    n_messages: int
    n_channels: int
    n_samples: int
    size_bytes: int
    wall_s: float


def topic_token(name: str) -> str:
    """A vehicle name as a ROS topic name token: letters, digits and ``_``, not starting with a digit."""
    token = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return token if token and not token[0].isdigit() else f"v{token}"


def read_run_dir(run_dir: Path) -> ExportData:
    """The arrays, metrics and events of ``run_dir``; ConfigError (one line naming the path) when it is not a
    complete run directory or its files cannot be read."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ConfigError(f"{run_dir}: not a run directory ({'not a folder' if run_dir.exists() else 'no such folder'})")
    npz_path, metrics_path = run_dir / "trajectory.npz", run_dir / "metrics.json"
    for p in (npz_path, metrics_path):
        if not p.is_file():
            note = ""
            if (run_dir / "INCOMPLETE").exists():
                note = " (it is marked INCOMPLETE: a run that did not finish writing)"
            elif (run_dir / "comparison.json").exists():
                note = f" (a compare folder: export one of its runs, {run_dir / '<law>'})"
            raise ConfigError(f"{run_dir}: not a run directory: it has no {p.name}{note}")
    try:
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ConfigError(f"{metrics_path}: cannot be read: {e}") from None
    if not isinstance(metrics, dict):
        raise ConfigError(f"{metrics_path}: cannot be read: not a JSON object")
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            missing = [k for k in NEEDED if k not in z.files]
            if missing:
                raise ConfigError(f"{npz_path}: not a run's trajectory: it has no {', '.join(missing)}")
            a = {k: z[k] for k in z.files if k in NEEDED or k in ("z1", "hull_distance_m") or k.startswith("force_")}
    except ConfigError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ConfigError(f"{npz_path}: cannot be read: {e}") from None
    k, m = a["eta"].shape[:2]
    hull = a.get("hull_distance_m", np.full((k, m), np.nan))
    parts = {p: a[f"force_{p}"] for p in WRENCH_COMPONENTS if f"force_{p}" in a}
    result = SimpleNamespace(arrays={"t_s": a["t_s"], "z1": a.get("z1", np.full((k, m, 3), np.nan)),
                                     "hull_distance_m": hull},
                             network=metrics.get("network"), status=str(metrics.get("status", "unknown")),
                             error=metrics.get("error"), steps=int(metrics.get("steps", k)),
                             wall_time_s=float(metrics.get("wall_time_s") or 0.0))
    settle = SimpleNamespace(metrics=SimpleNamespace(settle_fraction=float(metrics.get("settle_fraction", 0.01))))
    return ExportData(t_s=a["t_s"], eta=a["eta"], nu=a["nu"], tau=a["tau"], leaders_eta=a["leaders_eta"],
                      leaders_eta_dot=a["leaders_eta_dot"], hull_distance_m=hull,
                      follower_names=[str(n) for n in a["follower_names"]],
                      leader_names=[str(n) for n in a["leader_names"]], parts=parts, metrics=metrics,
                      events=derived_events(result, settle))


def check_output(path: Path, *, overwrite: bool) -> None:
    """Refuse (ConfigError naming ``--mcap PATH``) a folder, a missing or unwritable parent, an existing file
    without ``overwrite``."""
    where = f"--mcap {path}"
    if path.is_dir():
        raise ConfigError(f"{where}: is a folder; name a file")
    if path.exists() and not overwrite:
        raise ConfigError(f"{where}: the file exists; pass --overwrite to replace it")
    parent = path.parent
    if not parent.is_dir():
        raise ConfigError(f"{where}: its folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{where}: cannot write in {parent}: permission denied")


def _pose_values(eta: np.ndarray) -> np.ndarray:
    """(..., 3) eta -> (..., 7) geometry_msgs/Pose [position xyz, orientation xyzw], ENU."""
    return np.concatenate((position_enu(eta), quaternion_enu(eta[..., 2])), axis=-1)


def _odom_values(eta: np.ndarray, nu_body: np.ndarray) -> np.ndarray:
    """(K, 3) eta and body velocities -> (K, 85) nav_msgs/Odometry's doubles: pose, its covariance, the FLU twist,
    its covariance."""
    k = eta.shape[0]
    cov = np.zeros((k, ODOM_COVARIANCE))
    return np.concatenate((_pose_values(eta), cov, body_to_flu(nu_body), cov), axis=1)


def _marker(w: CdrWriter, ns: str, kind: int, scale: tuple[float, float, float], rgba: tuple[float, ...],
            points: str, n_points: int, colors: str | None = None) -> None:
    """One visualization_msgs/Marker (ADD, identity pose, no lifetime) in ``map``, its fields in order, with the
    slots ``stamp``, ``points`` (n_points x 3) and ``colors`` (n_points x 4) for :func:`auv_mujoco.sinks.cdr.batch`."""
    w.time(0, slot="stamp")
    w.string(WORLD_FRAME)
    w.string(ns)
    w.int32(0)  # id
    w.int32(kind)
    w.int32(0)  # ADD
    w.float64s(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]))  # pose: identity
    w.float64s(np.asarray(scale))
    w.float32s(np.asarray(rgba))
    w.time(0)  # lifetime 0: until replaced
    w.uint8(0)  # frame_locked
    w.uint32(n_points)
    w.float64s(np.zeros((n_points, 3)), slot=points)
    w.uint32(0 if colors is None else n_points)
    if colors is not None:
        w.float32s(np.zeros((n_points, 4)), slot=colors)
    w.string("")  # texture_resource
    w.time(0)  # texture: an empty sensor_msgs/CompressedImage
    w.string("")
    w.string("")
    w.uint32(0)
    w.uint32(0)  # uv_coordinates
    w.string("")  # text
    w.string("")  # mesh_resource
    w.string("")  # mesh_file: filename, data
    w.uint32(0)
    w.uint8(0)  # mesh_use_embedded_materials


def marker_template(n_leaders: int, n_followers: int) -> CdrWriter:
    """The layout of every visualization_msgs/MarkerArray of a run: the leaders (ns ``leaders``), the hull's
    outline (``hull``, a closed LINE_STRIP of n_leaders + 1 points) and area (``hull_area``, a TRIANGLE_LIST, the
    fan of n_leaders - 2 triangles), the followers (``followers``, sky blue inside the hull, orange outside).
    Slots: ``stamp``, ``leaders``, ``ring``, ``fan``, ``followers``, ``follower_colors``."""
    w = CdrWriter()
    w.uint32(4)
    _marker(w, "leaders", _SPHERE_LIST, (_LEADER_DIAMETER_M,) * 3, _LEADER_RGBA, "leaders", n_leaders)
    _marker(w, "hull", _LINE_STRIP, (_HULL_LINE_M, 0.0, 0.0), _HULL_RGBA, "ring", n_leaders + 1 if n_leaders else 0)
    _marker(w, "hull_area", _TRIANGLE_LIST, (1.0, 1.0, 1.0), _HULL_AREA_RGBA, "fan", 3 * max(n_leaders - 2, 0))
    _marker(w, "followers", _SPHERE_LIST, (_FOLLOWER_DIAMETER_M,) * 3, (1.0, 1.0, 1.0, 1.0), "followers",
            n_followers, "follower_colors")
    return w


def hull_fan(ring_enu: np.ndarray) -> np.ndarray:
    """(K, n + 1, 3) closed rings -> (K, 3 (n - 2), 3) the triangles (v0, v_i, v_i+1), i = 1 .. n - 2."""
    k, n = ring_enu.shape[0], ring_enu.shape[1] - 1
    if n < 3:
        return np.zeros((k, 0, 3))
    first = np.repeat(ring_enu[:, :1], n - 2, axis=1)
    return np.stack([first, ring_enu[:, 1 : n - 1], ring_enu[:, 2:n]], axis=2).reshape(k, -1, 3)


def log_message(stamp_ns: int, level: int, text: str) -> bytes:
    """One rcl_interfaces/msg/Log from the logger ``auv_mujoco`` (no file, function or line)."""
    w = CdrWriter()
    w.time(stamp_ns)
    w.uint8(level)
    w.string(LOGGER_NAME)
    w.string(text)
    w.string("")
    w.string("")
    w.uint32(0)
    return bytes(w)


def stamps_ns(t_s: np.ndarray) -> np.ndarray:
    """Simulation times as nanoseconds since the epoch t = 0 (rounded to the nearest nanosecond)."""
    return np.rint(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64)


def hull_rings_enu(leaders_eta: np.ndarray) -> np.ndarray:
    """(K, L, 3) leaders -> (K, L + 1, 3) the closed hull rings in ENU (z = 0), counter-clockwise seen from up."""
    rings = hull_polygons(leaders_eta[..., :2])  # (north, east), counter-clockwise in those axes
    enu = np.zeros(rings.shape[:2] + (3,))
    enu[..., 0], enu[..., 1] = rings[..., 1], rings[..., 0]
    return enu[:, ::-1]  # swapping the axes mirrors the ring: reversed, it turns counter-clockwise again


def stamped_template(strings: tuple[str, ...], n_values: int) -> CdrWriter:
    """The layout of a stamped message whose only variable-length fields are its frame ids: a Time (slot
    ``stamp``), the ``strings``, then ``n_values`` float64 (slot ``values``). geometry_msgs/PoseStamped (frame_id;
    7 values), geometry_msgs/WrenchStamped (frame_id; 6), nav_msgs/Odometry (frame_id, child_frame_id;
    7 + 36 + 6 + 36)."""
    w = CdrWriter()
    w.time(0, slot="stamp")
    for text in strings:
        w.string(text)
    w.float64s(np.zeros(n_values), slot="values")
    return w


@dataclass
class _Channel:
    topic: str
    schema: str
    encode: Callable[[np.ndarray, np.ndarray], list[bytes]]
    """(the block's rows of trajectory.npz, their stamps) -> one message per row."""


def _channels(d: ExportData) -> list[_Channel]:
    """Every per-sample channel, in the order they are registered: per vehicle pose, odom and (followers) the
    wrenches, then the markers and the transforms."""
    out: list[_Channel] = []
    tokens: dict[str, str] = {}
    for name in d.follower_names + d.leader_names:
        token = topic_token(name)
        while token in tokens.values():
            token += "_"
        tokens[name] = token
    pose_t = stamped_template((WORLD_FRAME,), 7)

    def vehicle(name: str, eta: np.ndarray, nu_body: Callable[[np.ndarray], np.ndarray], wrenches: dict) -> None:
        base, frame = f"/fleet/{tokens[name]}", f"{name}/base_link"
        odom_t, wrench_t = stamped_template((WORLD_FRAME, frame), 85), stamped_template((frame,), 6)
        out.append(_Channel(f"{base}/pose", "geometry_msgs/PoseStamped",
                            lambda r, ns: batch(pose_t, {"stamp": ns, "values": _pose_values(eta[r])})))
        out.append(_Channel(f"{base}/odom", "nav_msgs/Odometry",
                            lambda r, ns: batch(odom_t, {"stamp": ns, "values": _odom_values(eta[r], nu_body(r))})))
        for suffix, w in wrenches.items():
            out.append(_Channel(f"{base}/{suffix}", "geometry_msgs/WrenchStamped",
                                lambda r, ns, w=w: batch(wrench_t, {"stamp": ns, "values": body_to_flu(w[r])})))

    for j, name in enumerate(d.follower_names):
        wrenches = {"wrench": d.tau[:, j]} | {f"wrench/{p}": v[:, j] for p, v in d.parts.items()}
        vehicle(name, d.eta[:, j], lambda r, j=j: d.nu[r, j], wrenches)
    for j, name in enumerate(d.leader_names):
        le, led = d.leaders_eta[:, j], d.leaders_eta_dot[:, j]
        vehicle(name, le, lambda r, le=le, led=led: world_to_body(le[r, 2], led[r]), {})

    n_leaders = d.leaders_eta.shape[1]
    marker_t = marker_template(n_leaders, len(d.follower_names))
    inside_rgba, outside_rgba = np.array(_INSIDE_RGBA), np.array(_OUTSIDE_RGBA)

    def markers(r: np.ndarray, ns: np.ndarray) -> list[bytes]:
        ring = hull_rings_enu(d.leaders_eta[r]) if n_leaders else np.zeros((len(r), 0, 3))
        inside = d.hull_distance_m[r] <= HULL_TOL_M
        return batch(marker_t, {"stamp": ns, "leaders": position_enu(d.leaders_eta[r]), "ring": ring,
                                "fan": hull_fan(ring), "followers": position_enu(d.eta[r]),
                                "follower_colors": np.where(inside[..., None], inside_rgba, outside_rgba)})

    out.append(_Channel(MARKER_TOPIC, "visualization_msgs/MarkerArray", markers))

    names = d.follower_names + d.leader_names
    tf_t = CdrWriter()
    tf_t.uint32(len(names))
    for i, name in enumerate(names):  # geometry_msgs/TransformStamped: header, child_frame_id, transform
        tf_t.time(0, slot="stamp")
        tf_t.string(WORLD_FRAME)
        tf_t.string(f"{name}/base_link")
        tf_t.float64s(np.zeros(7), slot=f"pose{i}")

    def transforms(r: np.ndarray, ns: np.ndarray) -> list[bytes]:
        poses = _pose_values(np.concatenate((d.eta[r], d.leaders_eta[r]), axis=1))  # (B, M + L, 7)
        return batch(tf_t, {"stamp": ns} | {f"pose{i}": poses[:, i] for i in range(len(names))})

    out.append(_Channel(TF_TOPIC, "tf2_msgs/TFMessage", transforms))
    return out


def export_mcap(run_dir: Path, path: Path, *, every: int = 1, overwrite: bool = False,
                progress: Callable[[int, int, float], None] | None = None) -> ExportSummary:
    """Write ``run_dir`` as the MCAP file ``path`` (module docstring), keeping one sample in ``every``.

    ``progress(samples_done, n_samples, wall_s)`` is called after each block of samples. Bad input raises
    ConfigError naming the path; an OSError writing the file, an OutputError (exit 2); either way, and on
    Ctrl-C, nothing is left under ``path`` (an earlier file there stays as it was).
    """
    from mcap.writer import CompressionType, Writer

    if every < 1:
        raise ConfigError(f"--every {every}: must be an integer >= 1")
    path = Path(path)
    check_output(path, overwrite=overwrite)
    d = read_run_dir(Path(run_dir))
    t0 = time.perf_counter()
    idx = np.arange(0, len(d.t_s), every)
    ns_all = stamps_ns(d.t_s[idx])
    channels = _channels(d)
    events = [(int(stamps_ns(t)), LOG_LEVELS.get(level, 20), text) for t, text, level in d.events]
    tmp = path.parent / f".{path.name}.incomplete-{os.getpid()}"
    n_messages = 0
    try:
        with guarded_output(f"--mcap {path}", within=[tmp, path]), naming(tmp), open(tmp, "wb") as f:
            writer = Writer(f, compression=CompressionType.ZSTD)
            writer.start(profile="ros2", library="auv-mujoco")
            schema_ids: dict[str, int] = {}
            for name in sorted({c.schema for c in channels} | {"rcl_interfaces/Log"}):
                schema_ids[name] = writer.register_schema(schema_name(name), "ros2msg", schema_text(name).encode())
            ids = [writer.register_channel(c.topic, "cdr", schema_ids[c.schema]) for c in channels]
            log_id = writer.register_channel(LOG_TOPIC, "cdr", schema_ids["rcl_interfaces/Log"])
            writer.add_metadata("auv-mujoco", {k: str(d.metrics.get(k)) for k in
                                               ("scenario", "controller", "seed", "status", "duration_s")}
                                | {"world_frame": f"{WORLD_FRAME}: ENU, x east, y north, z up",
                                   "epoch": "t = 0 of the simulation is the Unix epoch",
                                   "every": str(every)})
            n_ev, seq = 0, 0
            per_block = max(1, MESSAGES_PER_BLOCK // len(channels))
            for b0 in range(0, len(idx), per_block):
                s = slice(b0, min(b0 + per_block, len(idx)))
                ns = ns_all[s]
                block = [c.encode(idx[s], ns) for c in channels]
                for i, t_ns in enumerate(ns.tolist()):
                    while n_ev < len(events) and events[n_ev][0] <= t_ns:
                        ev_ns, level, text = events[n_ev]
                        writer.add_message(log_id, ev_ns, log_message(ev_ns, level, text), ev_ns, n_ev)
                        n_ev += 1
                    for cid, msgs in zip(ids, block):
                        writer.add_message(cid, t_ns, msgs[i], t_ns, seq)
                    seq += 1
                n_messages += len(block) * (s.stop - s.start)
                if progress is not None:
                    progress(s.stop, len(idx), time.perf_counter() - t0)
            for ev_ns, level, text in events[n_ev:]:
                writer.add_message(log_id, ev_ns, log_message(ev_ns, level, text), ev_ns, n_ev)
                n_ev += 1
            n_messages += n_ev
            writer.finish()
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return ExportSummary(path=path, n_messages=n_messages, n_channels=len(channels) + 1, n_samples=len(idx),
                         size_bytes=path.stat().st_size, wall_s=time.perf_counter() - t0)
