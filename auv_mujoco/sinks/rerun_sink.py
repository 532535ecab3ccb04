"""Rerun recordings (.rrd) of runs: the only module of the project that imports ``rerun``.

The simulation loop never calls Rerun. :class:`RerunSink` is an observer of
:func:`auv_mujoco.loop.closed_loop.simulate`: every ``interval_s`` of wall time it takes the samples recorded since
its last call, keeps those on a ``rate_hz`` grid of simulated time (default
``scenario.logging.rerun_rate_hz``, 50 Hz) and sends them as columns (``send_columns``, one chunk per entity
and call, never one call per sample), so a live viewer follows the run and the file grows as it goes.
``finish(result)`` sends the rest and the derived events, :meth:`RerunSink.close` completes the file;
:func:`write_recording` does the same in one go after the fact, through the same code, so both produce the
same samples.

Entity layout (timeline ``sim_time``: simulated time, a duration in seconds; SI units):

| entity | archetype | content (SI units) |
|---|---|---|
| `/scenario` | TextDocument, static | the resolved scenario (TOML when given, else its repr) |
| `/world/leaders` | Points2D + Arrows2D | leader positions (labels static), 1 m heading arrows |
| `/world/hull` | LineStrips2D | the leaders' convex hull as a closed polygon |
| `/world/targets` | Points2D | containment targets phi_d (eq. 8), one per follower |
| `/world/followers/<name>` | Points2D + Arrows2D | position, 1 m heading arrow; green in the hull, red out |
| `/world/followers/<name>/trail` | LineStrips2D | path so far, updated at `trail_rate_hz` (5 Hz) |
| `/metrics/z1_norm` | Scalars | ‖z1(t)‖, all followers stacked (m and rad mixed, as in Fig. 4) |
| `/metrics/tau_norm` | Scalars | ‖tau(t)‖, all followers stacked (N and N m, as in Fig. 7) |
| `/metrics/hull_distance/<name>` | Scalars | planar distance to the leaders' hull, m (0 inside) |
| `/metrics/inside_hull/<name>` | Scalars | 1 if hull_distance <= `HULL_TOL_M` = 1e-6 m, else 0 |
| `/learning/<name>/{u,v,r}` | Scalars, 2 series | `f` (true unknown dynamics), `f_hat` (network); N or N m |
| `/events` | TextLog | run start, settle time, all inside the hull, divergence, run end, checks |

Series styles (``SeriesLines`` names and colours) and the leaders' labels are logged once, static.

Plan-view convention: **north up, east right.** Rerun's 2-D view uses image coordinates (y points *down*,
rerun-io/rerun#1387), so a pose eta = [x north, y east, psi] is logged at the 2-D position
``(east, -north) = (y, -x)``; a heading psi (from north, clockwise towards east) is the arrow
``(sin psi, -cos psi)``. Read on screen, right is east and up is north.

Closing and late events (check results): ``finish(result)`` (called by ``simulate``) logs the remaining
samples and the derived events and flushes, but keeps the stream open, so that the caller can add check
results with :meth:`RerunSink.event` and then call :meth:`RerunSink.close`, which writes the file's footer
(an .rrd passes ``rerun rrd verify`` only once closed). Alternatively pass them as ``finish(result,
events=[(t_s, text, level), ...])`` to a sink built with ``close_on_finish=True``. A sink that is garbage
collected closes its file too; :func:`write_recording` closes. ``event`` after ``close`` raises and leaves
the file valid.
"""

from __future__ import annotations

import math
import os
import pprint
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from auv_mujoco.analysis import metrics
from auv_mujoco.errors import ConfigError

if TYPE_CHECKING:
    from auv_mujoco.world.graph import Graph
    from auv_mujoco.scenario.model import Scenario
    from auv_mujoco.loop.closed_loop import RunResult

__all__ = [
    "APPLICATION_ID",
    "HULL_TOL_M",
    "TIMELINE",
    "RerunSink",
    "default_blueprint",
    "plan_xy",
    "replay",
    "summarize_rrd",
    "viewer_available",
    "write_recording",
]

APPLICATION_ID = "auv_mujoco"
TIMELINE = "sim_time"
HULL_TOL_M = 1e-6
"""A follower counts as inside the leaders' hull when its hull distance is at most this, m."""

AXES = ("u", "v", "r")
_LEVELS = {n: getattr(rr.TextLogLevel, n) for n in ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")}
_LEVELS["WARNING"] = rr.TextLogLevel.WARN

_GREEN = (30, 170, 60, 255)
_RED = (220, 40, 40, 255)
_LEADER = (40, 90, 220, 255)
_TARGET = (250, 160, 20, 255)
_HULL = (90, 130, 255, 255)
_F_COLOR = (30, 30, 30)
_FHAT_COLOR = (230, 110, 0)
_PALETTE = (  # matplotlib tab10, so that the figures and the viewer agree
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
)
_ARROW_M = 1.0
_PER_FOLLOWER_PARENTS = ("followers", "hull_distance", "inside_hull", "learning")
_VIEWER_PORT = 9876


def plan_xy(xy_north_east: np.ndarray) -> np.ndarray:
    """North-east positions [..., (x north, y east)] to Rerun 2-D coordinates (east, -north), m."""
    p = np.asarray(xy_north_east, dtype=float)
    return np.stack([p[..., 1], -p[..., 0]], axis=-1)


def _heading_vectors(psi: np.ndarray, length_m: float = _ARROW_M) -> np.ndarray:
    """Heading psi (rad, from north towards east) as a 2-D arrow in the plan coordinates of ``plan_xy``."""
    psi = np.asarray(psi, dtype=float)
    return length_m * np.stack([np.sin(psi), -np.cos(psi)], axis=-1)


def _time_index(t_s: np.ndarray) -> list[Any]:
    """The ``sim_time`` index column; seconds rounded to whole nanoseconds (Rerun would truncate 4.1 s to
    4.099999999 s)."""
    ns = np.rint(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return [rr.TimeColumn(TIMELINE, duration=ns)]


def _level(level: str) -> Any:
    try:
        return _LEVELS[str(level).upper()]
    except KeyError:
        raise ConfigError(f"rerun event level: must be one of {', '.join(_LEVELS)}, got {level!r}") from None


def viewer_available() -> tuple[str | None, str]:
    """Whether a Rerun viewer window can be opened here.

    Returns:
        (path of the ``rerun`` executable or None, a one-line explanation). None when neither DISPLAY nor
        WAYLAND_DISPLAY is set (headless) or no ``rerun`` executable is found (on PATH or next to the Python
        interpreter).
    """
    exe = shutil.which("rerun") or shutil.which("rerun", path=str(Path(sys.executable).parent))
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return None, "no display (DISPLAY and WAYLAND_DISPLAY unset): the Rerun viewer cannot open a window"
    if exe is None:
        return None, "the Rerun viewer executable `rerun` was not found (rerun-sdk installs it in bin/)"
    return exe, f"Rerun viewer: {exe}"


def _port_open(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def _launch_viewer(exe: str, port: int, *, timeout_s: float = 8.0, settle_s: float = 1.5) -> tuple[bool, str]:
    """Start the Rerun viewer listening on ``port`` (or use one that already listens there).

    The viewer opens its gRPC port before its window, so it counts as started once the port is open and
    the process is still alive ``settle_s`` later. Never blocks longer than ``timeout_s + settle_s``.

    Returns:
        (whether a viewer is listening, a one-line message).
    """
    if _port_open(port):
        return True, f"streaming to the Rerun viewer already listening on port {port}"
    with tempfile.TemporaryFile() as err:  # a file, not a pipe: a long-lived viewer must never block on it
        proc = subprocess.Popen([exe, "--port", str(port), "--hide-welcome-screen", "--expect-data-soon"],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                start_new_session=True, env={**os.environ, "RERUN_APP_ONLY": "true"})
        deadline, opened = time.monotonic() + timeout_s, None
        while proc.poll() is None:
            now = time.monotonic()
            if opened is None and _port_open(port):
                opened = now
            if (opened is not None and now - opened >= settle_s) or (opened is None and now > deadline):
                break
            time.sleep(0.1)
        if proc.poll() is not None:
            err.seek(0)
            text = err.read().decode(errors="replace").strip().splitlines()
            tail = next((ln for ln in reversed(text) if "rror" in ln), text[-1] if text else "")
            return False, f"the Rerun viewer exited with code {proc.returncode}: {tail.strip()}"
    if opened is None:
        return False, f"the Rerun viewer (pid {proc.pid}) did not open port {port} within {timeout_s:g} s"
    return True, f"streaming to the Rerun viewer (pid {proc.pid}) on port {port}"


def default_blueprint(follower_names: Sequence[str] = ()) -> rrb.Blueprint:
    """Plan view on the left, time series (metrics, learning per follower) and the event log on the right.

    Args:
        follower_names: one learning tab per follower when given; otherwise a single view of ``/learning``.
    """
    if follower_names:
        learning: rrb.Container | rrb.View = rrb.Tabs(
            *[rrb.TimeSeriesView(name=f"f vs f_hat: {n}", origin=f"/learning/{n}") for n in follower_names]
        )
    else:
        learning = rrb.TimeSeriesView(name="f vs f_hat", origin="/learning")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="Plan view (north up, east right; m)", origin="/world"),
            rrb.Vertical(
                rrb.Tabs(
                    rrb.TimeSeriesView(name="||z1||", origin="/metrics/z1_norm"),
                    rrb.TimeSeriesView(name="||tau||", origin="/metrics/tau_norm"),
                    rrb.TimeSeriesView(name="Hull distance (m)", origin="/metrics/hull_distance"),
                    rrb.TimeSeriesView(name="Inside hull (0/1)", origin="/metrics/inside_hull"),
                ),
                learning,
                rrb.Tabs(
                    rrb.TextLogView(name="Events", origin="/events"),
                    rrb.TextDocumentView(name="Scenario", origin="/scenario"),
                ),
                row_shares=[2, 2, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _scenario_document(scenario: Scenario, scenario_text: str) -> str:
    if scenario_text:
        return f"# Scenario `{scenario.name}`\n\n```toml\n{scenario_text.rstrip()}\n```\n"
    return f"# Scenario `{scenario.name}`\n\n```\n{pprint.pformat(scenario, width=100)}\n```\n"


class RerunSink:
    """Observer of :func:`auv_mujoco.loop.closed_loop.simulate` that records the run to Rerun (file and/or viewer).

    Args:
        scenario: the scenario being run (names, rates, settle fraction).
        graph: its communication graph (targets phi_d of new samples); None builds it from the scenario.
        rrd_path: the .rrd file to write (parent directories are created); None for no file.
        spawn: also stream to a Rerun viewer spawned now. Without a display (or a ``rerun`` executable)
            nothing is spawned and ``viewer_message`` says why; this never raises.
        rate_hz: recording rate in simulated time, Hz; default ``scenario.logging.rerun_rate_hz``. The first
            recorded sample at or after each tick ``j / rate_hz`` is kept (and, for a diverged or interrupted
            run, the last recorded sample, to show where it stopped).
        scenario_text: the resolved scenario as TOML, logged as the static ``/scenario`` document.
        recording_id: Rerun recording id; default ``<scenario>-<controller>-<random hex>``.
        interval_s: wall time between two ``update`` calls of the loop, s.
        stream: send samples while the run goes on (each ``update``). Default: only when a live viewer is
            attached; a file-only recording is sent in one batch at ``finish`` (also after a divergence or
            Ctrl-C), which costs a fraction of streaming (per-call overhead dominates).
        close_on_finish: close the file at the end of ``finish``. By default it stays open for late events
            (:meth:`event`) until :meth:`close` (or until the sink is garbage collected).
        trail_rate_hz: rate of the follower trail updates in simulated time, Hz.

    Attributes:
        viewer_message: why no viewer was spawned (or which one was), None if ``spawn`` was False.
        n_logged: number of samples sent so far per time series.
    """

    def __init__(
        self,
        scenario: Scenario,
        graph: Graph | None = None,
        *,
        rrd_path: Path | str | None,
        spawn: bool = False,
        rate_hz: float | None = None,
        scenario_text: str = "",
        recording_id: str | None = None,
        interval_s: float = 1.0,
        close_on_finish: bool = False,
        trail_rate_hz: float = 5.0,
        stream: bool | None = None,
    ) -> None:
        rate = scenario.logging.rerun_rate_hz if rate_hz is None else rate_hz
        for name, v in (("rate_hz", rate), ("interval_s", interval_s), ("trail_rate_hz", trail_rate_hz)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"RerunSink: {name} must be a finite number > 0, got {v!r}")
        if graph is None:
            from auv_mujoco.world.graph import build_graph

            graph = build_graph(scenario.follower_names, scenario.leader_names, scenario.edges)
        self.scenario, self.graph = scenario, graph
        self.rate_hz = float(rate)
        self.trail_rate_hz = float(min(trail_rate_hz, self.rate_hz))
        self.interval_s = float(interval_s)
        self.close_on_finish = close_on_finish
        self.names = tuple(scenario.follower_names)
        self.leader_names = tuple(scenario.leader_names)
        self.rrd_path = Path(rrd_path) if rrd_path is not None else None
        kind = scenario.controller.kind
        self.recording_id = recording_id or f"{scenario.name}-{kind}-{uuid.uuid4().hex[:8]}"
        self.viewer_message: str | None = None
        self.n_logged = 0
        self._scanned = 0  # recorder samples looked at so far
        self._last_tick = -1  # rate-grid tick of the last kept sample
        self._last_trail_tick = -1
        self._trail_n = 0
        n_trail = math.ceil(scenario.simulation.duration_s * self.trail_rate_hz) + 2
        self._trail = np.full((n_trail, len(self.names), 2), np.nan)
        self._last_sent: int | None = None  # recorder index of the last kept sample
        self._trail_idx_last: int | None = None  # recorder index of the last trail point
        self._finished = self._closed = False

        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=self.recording_id)
        sinks: list[Any] = []
        if self.rrd_path is not None:
            self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.rrd_path)))
        live = False
        if spawn:
            url = self._spawn_viewer()
            if url is not None:
                sinks.append(rr.GrpcSink(url))
                live = True
        self.stream = live if stream is None else bool(stream)
        self._enabled = bool(sinks)
        if not self._enabled:
            self._closed = True  # nothing to write to: every call is a no-op
            return
        self.rec.set_sinks(*sinks, default_blueprint=default_blueprint(self.names))
        self.rec.send_recording_name(f"{scenario.name} ({scenario.controller.kind})")
        self._log_static(scenario_text)
        self.event(
            0.0,
            f"run start: scenario {scenario.name!r}, controller {scenario.controller.kind}, "
            f"{len(self.names)} followers, {len(self.leader_names)} leaders, "
            f"{scenario.simulation.duration_s:g} s simulated, recorded at {self.rate_hz:g} Hz",
        )

    # -- set-up -------------------------------------------------------------------------------------------
    def _spawn_viewer(self) -> str | None:
        exe, why = viewer_available()
        if exe is None:
            self.viewer_message = why + "; not spawning it" + (
                f" (open {self.rrd_path} later with `rerun {self.rrd_path}`)" if self.rrd_path else "")
            return None
        ok, self.viewer_message = _launch_viewer(exe, _VIEWER_PORT)
        return f"rerun+http://127.0.0.1:{_VIEWER_PORT}/proxy" if ok else None

    def _log_static(self, scenario_text: str) -> None:
        rec = self.rec
        rec.log("/scenario", rr.TextDocument(_scenario_document(self.scenario, scenario_text),
                                             media_type=rr.MediaType.MARKDOWN), static=True)
        nl = len(self.leader_names)
        rec.log("/world/leaders", rr.Points2D.from_fields(labels=list(self.leader_names), radii=[0.35],
                                                          colors=[_LEADER], show_labels=True), static=True)
        rec.log("/world/leaders", rr.Arrows2D.from_fields(colors=[_LEADER] * max(nl, 1)), static=True)
        rec.log("/world/hull", rr.LineStrips2D.from_fields(colors=[_HULL], radii=[0.04],
                                                           labels=["leaders' hull"]), static=True)
        rec.log("/world/targets", rr.Points2D.from_fields(radii=[0.15], colors=[_TARGET]), static=True)
        for i, n in enumerate(self.names):
            col = _PALETTE[i % len(_PALETTE)]
            rec.log(f"/world/followers/{n}",
                    rr.Points2D.from_fields(labels=[n], radii=[0.3], show_labels=True), static=True)
            rec.log(f"/world/followers/{n}/trail", rr.LineStrips2D.from_fields(colors=[col], radii=[0.03]),
                    static=True)
            rec.log(f"/metrics/hull_distance/{n}", rr.SeriesLines(names=n, colors=col), static=True)
            rec.log(f"/metrics/inside_hull/{n}", rr.SeriesLines(names=f"{n} inside", colors=col), static=True)
            for ax in AXES:
                rec.log(f"/learning/{n}/{ax}", rr.SeriesLines(names=[f"f_{ax}", f"f_hat_{ax}"],
                                                              colors=[_F_COLOR, _FHAT_COLOR]), static=True)
        rec.log("/metrics/z1_norm", rr.SeriesLines(names="||z1||", colors=(31, 119, 180)), static=True)
        rec.log("/metrics/tau_norm", rr.SeriesLines(names="||tau||", colors=(214, 39, 40)), static=True)

    # -- observer interface -------------------------------------------------------------------------------
    def update(self, arrays: dict[str, np.ndarray], n_recorded: int) -> None:
        """Send the samples recorded since the last call that fall on the rate grid (observer hook; only when
        streaming, see ``stream``)."""
        if self.stream and not self._closed:
            self._ingest(arrays, int(n_recorded))

    def finish(self, result: RunResult, *, events: Iterable[tuple[float, str] | tuple[float, str, str]] = ()
               ) -> None:
        """Log the remaining samples, the derived events and ``events``; flush (close if ``close_on_finish``).

        Works for complete, diverged and interrupted runs (and for runs with no sample at all).

        Args:
            result: the run's result (complete arrays, including target_eta and hull_distance_m).
            events: extra (t_s, text[, level]) entries for ``/events``, e.g. check results.
        """
        if self._finished or not self._enabled:
            self._finished = True
            return
        a = result.arrays
        n = len(a["t_s"])
        target, hull = a.get("target_eta"), a.get("hull_distance_m")
        self._ingest(a, n, target_eta=target, hull_m=hull)
        if result.status != "ok" and n and self._last_sent != n - 1:
            self._send(a, np.array([n - 1]), target, hull)  # off the grid: show where the run stopped
        if self._last_sent is not None and self._trail_idx_last != self._last_sent:
            self._send_trail(a, np.array([self._last_sent]), force=True)  # the trail ends at the last point
        for t, text, level in self._derived_events(result):
            self.event(t, text, level)
        for ev in events:
            self.event(*ev)
        self._finished = True
        if self.close_on_finish:
            self.close()
        else:
            self._flush()

    def event(self, t_s: float, text: str, level: str = "INFO") -> None:
        """Log one line to ``/events`` at simulated time ``t_s`` (s); before :meth:`close` only.

        Raises:
            RuntimeError: if the file is already closed.
            ConfigError: for an unknown level.
        """
        lvl = _level(level)
        if self._closed:
            if not self._enabled:
                return
            raise RuntimeError(
                "RerunSink.event: the recording is already closed; log events before close() "
                "(or pass them as finish(result, events=...))")
        t = float(t_s) if math.isfinite(float(t_s)) else 0.0
        self.rec.send_columns("/events", indexes=_time_index(np.array([t])),
                              columns=rr.TextLog.columns(text=[str(text)], level=[lvl]))

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._flush()
        self.rec.disconnect()

    def _flush(self) -> None:
        try:
            self.rec.flush(timeout_sec=10.0)
        except RuntimeError as e:  # a gRPC sink to a viewer that went away; the file sink is flushed anyway
            self.viewer_message = f"the Rerun viewer stopped receiving: {e}".splitlines()[0]

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ----------------------------------------------------------------------------------------
    def _ingest(self, arrays: dict[str, np.ndarray], n: int, *, target_eta: np.ndarray | None = None,
                hull_m: np.ndarray | None = None) -> None:
        a0 = self._scanned
        if n > a0:
            t = np.asarray(arrays["t_s"][a0:n], dtype=float)
            ticks = np.floor(t * self.rate_hz + 1e-6).astype(np.int64)
            prev = np.concatenate([[self._last_tick], np.maximum.accumulate(ticks)[:-1]])
            keep = np.flatnonzero(ticks > prev) + a0
            self._scanned = n
            self._last_tick = max(self._last_tick, int(ticks.max()))
            if keep.size:
                self._send(arrays, keep, target_eta, hull_m)

    def _send(self, a: dict[str, np.ndarray], idx: np.ndarray, target_eta: np.ndarray | None,
              hull_m: np.ndarray | None) -> None:
        rec, k = self.rec, len(idx)
        m, nl = len(self.names), len(self.leader_names)
        t = a["t_s"][idx]
        times = _time_index(t)
        eta = a["eta"][idx]  # (k, M, 3)
        leaders = a["leaders_eta"][idx]  # (k, L, 3)
        target = target_eta[idx] if target_eta is not None else self.graph.targets(leaders)
        hull = hull_m[idx] if hull_m is not None else metrics.hull_distance(eta[..., :2], leaders[..., :2])
        inside = hull <= HULL_TOL_M  # NaN -> outside

        lxy = plan_xy(leaders[..., :2]).reshape(-1, 2)
        rec.send_columns("/world/leaders", indexes=times, columns=[
            *rr.Points2D.columns(positions=lxy).partition([nl] * k),
            *rr.Arrows2D.columns(origins=lxy, vectors=_heading_vectors(leaders[..., 2]).reshape(-1, 2)
                                 ).partition([nl] * k),
        ])
        strips = plan_xy(metrics.hull_polygons(leaders[..., :2]))  # (k, L + 1, 2): Rerun's numpy fast path
        rec.send_columns("/world/hull", indexes=times,
                         columns=rr.LineStrips2D.columns(strips=strips).partition([1] * k))
        rec.send_columns("/world/targets", indexes=times,
                         columns=rr.Points2D.columns(positions=plan_xy(target[..., :2]).reshape(-1, 2)
                                                     ).partition([m] * k))
        fxy = plan_xy(eta[..., :2])  # (k, M, 2)
        heading = _heading_vectors(eta[..., 2])
        colors = np.where(inside[..., None], np.array(_GREEN, np.uint8), np.array(_RED, np.uint8))
        ones = [1] * k
        f, f_hat = a["f"][idx], a["f_hat"][idx]
        for i, n in enumerate(self.names):
            rec.send_columns(f"/world/followers/{n}", indexes=times, columns=[
                *rr.Points2D.columns(positions=fxy[:, i], colors=colors[:, i]).partition(ones),
                *rr.Arrows2D.columns(origins=fxy[:, i], vectors=heading[:, i], colors=colors[:, i]
                                     ).partition(ones),
            ])
            rec.send_columns(f"/metrics/hull_distance/{n}", indexes=times,
                             columns=rr.Scalars.columns(scalars=hull[:, i]))
            rec.send_columns(f"/metrics/inside_hull/{n}", indexes=times,
                             columns=rr.Scalars.columns(scalars=inside[:, i].astype(float)))
            for j, ax in enumerate(AXES):
                rec.send_columns(f"/learning/{n}/{ax}", indexes=times, columns=rr.Scalars.columns(
                    scalars=np.stack([f[:, i, j], f_hat[:, i, j]], axis=1)))
        rec.send_columns("/metrics/z1_norm", indexes=times,
                         columns=rr.Scalars.columns(scalars=metrics.norm_per_sample(a["z1"][idx])))
        rec.send_columns("/metrics/tau_norm", indexes=times,
                         columns=rr.Scalars.columns(scalars=metrics.norm_per_sample(a["tau"][idx])))
        self._send_trail(a, idx)
        self.n_logged += k
        self._last_sent = int(idx[-1])

    def _send_trail(self, a: dict[str, np.ndarray], idx: np.ndarray, *, force: bool = False) -> None:
        """Append the samples of ``idx`` on the trail grid to the trail and log one strip per new point."""
        t = a["t_s"][idx]
        if force:
            rows = np.arange(len(idx))
        else:
            ticks = np.floor(t * self.trail_rate_hz + 1e-6).astype(np.int64)
            prev = np.concatenate([[self._last_trail_tick], np.maximum.accumulate(ticks)[:-1]])
            rows = np.flatnonzero(ticks > prev)
            self._last_trail_tick = max(self._last_trail_tick, int(ticks.max()))
        if rows.size == 0:
            return
        pts = a["eta"][idx[rows], :, :2]  # (r, M, 2)
        need = self._trail_n + len(rows)
        if need > len(self._trail):  # longer than the scenario said (never in practice): grow
            grown = np.full((2 * need, *self._trail.shape[1:]), np.nan)
            grown[: self._trail_n] = self._trail[: self._trail_n]
            self._trail = grown
        self._trail[self._trail_n:need] = plan_xy(pts)
        ends = np.arange(self._trail_n, need) + 1
        self._trail_n = need
        self._trail_idx_last = int(idx[rows[-1]])
        times = _time_index(t[rows])
        # row r is the trail up to point ends[r], padded with its last point to one length (one numpy array)
        pick = np.minimum(np.arange(need)[None, :], (ends - 1)[:, None])  # (rows, need)
        for i, n in enumerate(self.names):
            strips = self._trail[pick, i]  # (rows, need, 2)
            self.rec.send_columns(f"/world/followers/{n}/trail", indexes=times,
                                  columns=rr.LineStrips2D.columns(strips=strips).partition([1] * len(rows)))

    def _derived_events(self, result: RunResult) -> list[tuple[float, str, str]]:
        a, sc = result.arrays, self.scenario
        t = np.asarray(a["t_s"], dtype=float)
        out: list[tuple[float, str, str]] = []
        t_end = float(t[-1]) if len(t) else 0.0
        if len(t):
            z1n = metrics.norm_per_sample(a["z1"])
            frac = sc.metrics.settle_fraction
            ts = metrics.settle_time(z1n, t, frac * z1n[0])
            if math.isfinite(ts):
                text = (f"settled: ||z1|| < {frac:g} ||z1(0)|| = {frac * z1n[0]:.4g} from t = {ts:.3f} s "
                        "to the end")
                out.append((ts, text, "INFO"))
            else:
                text = (f"not settled: ||z1|| did not stay below {frac:g} ||z1(0)|| = {frac * z1n[0]:.4g} "
                        f"(final ||z1|| = {z1n[-1]:.4g})")
                out.append((t_end, text, "WARN"))
            hull = a.get("hull_distance_m")
            if hull is not None and hull.size:
                worst = np.max(np.where(np.isfinite(hull), hull, np.inf), axis=1)
                th = metrics.settle_time(worst, t, float(np.nextafter(HULL_TOL_M, np.inf)))  # <= HULL_TOL_M
                if math.isfinite(th):
                    text = (f"all followers inside the leaders' hull from t = {th:.3f} s to the end "
                            f"(distance <= {HULL_TOL_M:g} m)")
                    out.append((th, text, "INFO"))
                else:
                    text = (f"not all followers inside the leaders' hull at the end (max distance "
                            f"{worst[-1]:.4g} m)")
                    out.append((t_end, text, "WARN"))
        if result.status == "diverged":
            out.append((t_end, f"diverged: {result.error}", "ERROR"))
        elif result.status == "interrupted":
            out.append((t_end, f"interrupted: {result.error}", "WARN"))
        text = (f"run end: status {result.status}, {result.steps} control steps, "
                f"wall time {result.wall_time_s:.2f} s")
        out.append((t_end, text, "INFO"))
        return sorted(out, key=lambda e: e[0])


def write_recording(
    result: RunResult,
    path: Path | str,
    *,
    scenario_text: str = "",
    events: Iterable[tuple[float, str] | tuple[float, str, str]] = (),
    rate_hz: float | None = None,
    recording_id: str | None = None,
) -> Path:
    """Record a finished run to ``path`` in one go (same content as a :class:`RerunSink` during the run).

    Args:
        result: the run.
        path: the .rrd file to write.
        scenario_text: the resolved scenario (TOML) for ``/scenario``.
        events: extra (t_s, text[, level]) lines for ``/events`` (e.g. check results).
        rate_hz: recording rate, Hz (default ``scenario.logging.rerun_rate_hz``).
        recording_id: Rerun recording id.

    Returns:
        The path written.
    """
    sink = RerunSink(result.scenario, result.graph, rrd_path=path, rate_hz=rate_hz,
                     scenario_text=scenario_text, recording_id=recording_id, close_on_finish=True)
    sink.finish(result, events=events)
    return Path(path)


def summarize_rrd(path: Path | str) -> str:
    """One screen about an .rrd file: application and recording ids, time range, rows per entity.

    Raises:
        ConfigError: if the file does not exist or cannot be read as an .rrd.
    """
    import pyarrow as pa  # comes with rerun-sdk
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"summarize_rrd: no such file {p}")
    try:
        reader = RrdReader(p)
        recs = [(r.application_id, r.recording_id) for r in reader.recordings()]
        n_blueprints = len(reader.blueprints())
        entities: dict[str, dict[str, Any]] = {}
        t_min, t_max = math.inf, -math.inf
        for ch in reader.stream():
            e = entities.setdefault(ch.entity_path, {"rows": 0, "static": False, "archetypes": set()})
            rb = ch.to_record_batch()
            e["archetypes"].update(name.split(":")[0] for name in rb.schema.names if ":" in name)
            if ch.is_static:
                e["static"] = True
                continue
            e["rows"] += ch.num_rows
            if TIMELINE in rb.schema.names and ch.num_rows:
                ns = np.asarray(rb.column(TIMELINE).cast(pa.int64()).drop_null())
                if ns.size:
                    t_min, t_max = min(t_min, ns.min() * 1e-9), max(t_max, ns.max() * 1e-9)
    except ConfigError:
        raise
    except Exception as e:
        raise ConfigError(f"summarize_rrd: cannot read {p} as a Rerun recording: {e}") from e
    lines = [f"{p} ({p.stat().st_size / 1e6:.2f} MB)"]
    lines += [f"application {app!r}, recording {rid!r}" for app, rid in recs] or ["no recording"]
    lines.append(f"blueprints: {n_blueprints}")
    if math.isfinite(t_min):
        lines.append(f"{TIMELINE}: {t_min:.3f} s .. {t_max:.3f} s")
    groups: dict[str, dict[str, Any]] = {}
    for k in sorted(entities):
        if k.startswith("/__"):
            continue
        parts = k.split("/")
        name = None
        for i in range(1, len(parts) - 1):
            if parts[i] in _PER_FOLLOWER_PARENTS:
                name, parts[i + 1] = parts[i + 1], "<name>"
                break
        g = groups.setdefault("/".join(parts),
                              {"rows": set(), "static": False, "archetypes": set(), "names": []})
        g["rows"].add(entities[k]["rows"])
        g["static"] |= entities[k]["static"]
        g["archetypes"] |= entities[k]["archetypes"]
        if name is not None:
            g["names"].append(name)
    width = max((len(k) for k in groups), default=10)
    lines.append(f"{'entity':<{width}}  {'samples':>9}  {'static':>6}  archetypes")
    for k, g in groups.items():
        lo, hi = min(g["rows"]), max(g["rows"])
        rows = "-" if hi == 0 else f"{lo}" if lo == hi else f"{lo}..{hi}"
        names = f"  <name> in {', '.join(g['names'])}" if g["names"] else ""
        lines.append(f"{k:<{width}}  {rows:>9}  {'yes' if g['static'] else '':>6}  "
                     f"{', '.join(sorted(g['archetypes']))}{names}")
    return "\n".join(lines)


def replay(path: Path | str, *, spawn_viewer: bool | None = None, wait_s: float = 3.0) -> str:
    """Open an .rrd in the Rerun viewer when possible, else describe it.

    Args:
        path: the .rrd file.
        spawn_viewer: True to try the viewer, False never; None (default) tries only if a display and the
            ``rerun`` executable are available (see :func:`viewer_available`).
        wait_s: how long to watch the viewer for an immediate failure before returning, s.

    Returns:
        A message: the viewer's pid, or why it did not open followed by :func:`summarize_rrd`. Never blocks
        longer than ``wait_s`` and never raises for a missing display.
    """
    summary = summarize_rrd(path)
    exe, why = viewer_available()
    if spawn_viewer is None:
        spawn_viewer = exe is not None
    if not spawn_viewer:
        return summary
    if exe is None:
        return f"{why}; showing a summary instead.\n{summary}"
    with tempfile.TemporaryFile() as err:  # a file, not a pipe: a long-lived viewer must never block on it
        proc = subprocess.Popen([exe, str(path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=err, start_new_session=True)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                err.seek(0)
                text = err.read().decode(errors="replace").strip().splitlines()
                tail = next((ln for ln in reversed(text) if "rror" in ln), text[-1] if text else "")
                return f"the Rerun viewer exited with code {proc.returncode}: {tail.strip()}\n{summary}"
            time.sleep(0.1)
    return f"opened {path} in the Rerun viewer (pid {proc.pid})"
