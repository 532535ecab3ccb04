"""Recording a run to Rerun (.rrd file and/or live viewer): the loop observer and the one-shot writer.

The simulation loop never calls Rerun. :class:`RerunSink` is an observer of
:func:`auv_mujoco.loop.closed_loop.simulate`: every ``interval_s`` of wall time it takes the samples recorded since
its last call, keeps those on a ``rate_hz`` grid of simulated time (default
``scenario.logging.rerun_rate_hz``, 50 Hz) and sends them as columns (``send_columns``, one chunk per entity
and call, never one call per sample), so a live viewer follows the run.
``finish(result)`` sends the rest and the derived events, :meth:`RerunSink.close` completes the file;
:func:`write_recording` does the same in one go after the fact, through the same code, so both produce the
same samples.

The recording's layout (entity paths, archetypes, units, the plan-view convention, the blueprint) is
in :mod:`auv_mujoco.sinks.rerun_layout`, the derived events in :mod:`auv_mujoco.sinks.rerun_events`;
the viewer (Rerun's own ``rr.spawn``) and replay in :mod:`auv_mujoco.sinks.rerun_viewer`, reading a
file back in :mod:`auv_mujoco.sinks.rrd_read`. This module and those are the only ones that import
``rerun``; nothing on the path of a run without a recording imports them.

The file: Rerun encodes into memory (``rr.binary_stream``, beside a live viewer's gRPC sink), and
:meth:`RerunSink.close` writes the encoded bytes with an ordinary write and ``fsync``. Rerun's own file sink is
not used: on a nearly full disk its writer thread stops and Rerun's next flush waits for it for ever, where an
ordinary write raises ENOSPC, which the caller reports naming the file (``auv_mujoco.sinks.run_dir``). Closing
waits at most ``FLUSH_TIMEOUT_S`` for the encoder.

Closing and late events (check results): ``finish(result)`` (called by ``simulate``) logs the remaining
samples and the derived events and flushes, but keeps the stream open, so that the caller can add check
results with :meth:`RerunSink.event` and then call :meth:`RerunSink.close`, which writes the file (with its
footer: an .rrd passes ``rerun rrd verify`` only once closed). Alternatively pass them as ``finish(result,
events=[(t_s, text, level), ...])`` to a sink built with ``close_on_finish=True``. A sink that is never closed
writes no file; :func:`write_recording` closes. ``event`` after ``close`` raises and leaves the file valid.

The summary: ``/summary`` (:mod:`auv_mujoco.sinks.rerun_summary`) says "running" from the start, the status
after ``finish``, and the run's summary with its ``[checks]`` results once the caller passes them
(``finish(result, summary=..., checks=...)`` or :meth:`RerunSink.log_summary` before :meth:`close`; the CLI's
run directory does, after metrics.json is written).

Cost: the hull's shade and the vehicles' hover labels are made on the trail grid (5 Hz), not at every
recorded sample: at 50 Hz they would double the 80-s paper recording's time; the labels are label-only rows
(the viewer joins them to the positions that follow), not copied into each 50 Hz row.
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np
import rerun as rr

from auv_mujoco.analysis import metrics
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.recorder import containment_error_record
from auv_mujoco.sinks.rerun_current import log_current
from auv_mujoco.sinks.rerun_events import derived_events
from auv_mujoco.sinks.rerun_fleet import log_fleet, log_fleet_static
from auv_mujoco.sinks.rerun_forces import has_forces, log_forces
from auv_mujoco.sinks.rerun_layout import (
    APPLICATION_ID,
    AXES,
    FLEET_HEADINGS,
    GREEN,
    HULL_TOL_M,
    LEADER_HEADINGS,
    LEARNING_SIGNALS,
    PER_FOLLOWER_MAX,
    RED,
    TIMELINE,
    default_blueprint,
    event_level,
    fleet_mode,
    follower_color,
    heading_vectors,
    hover_labels,
    legend_document,
    log_static,
    plan_xy,
    time_index,
)
from auv_mujoco.sinks.rerun_network import has_channel, log_network, log_network_static
from auv_mujoco.sinks.rerun_plan import hull_fill_strips, log_grid, log_start
from auv_mujoco.sinks.rerun_summary import provisional_document, summary_document
from auv_mujoco.sinks.rerun_viewer import replay, start_viewer, viewer_available
from auv_mujoco.sinks.rrd_read import summarize_rrd
from auv_mujoco.sinks.run_dir import OutputError, naming, write_bytes_durably

if TYPE_CHECKING:
    from auv_mujoco.loop.closed_loop import RunResult
    from auv_mujoco.scenario.model import Scenario
    from auv_mujoco.world.graph import Graph

__all__ = [  # the layout, viewer and reading names are re-exported for callers of this module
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


TRAIL_SEGMENT = 50
"""Points of a trail segment (10 s at 5 Hz): each trail row holds at most this many, the rest of the trail is in
the completed segments, logged once each."""

FLUSH_TIMEOUT_S = 10.0
"""How long closing waits for Rerun to encode what was logged (and a live viewer to take it), s."""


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
            (:meth:`event`) until :meth:`close`, which writes the file.
        trail_rate_hz: rate of the follower trail updates in simulated time, Hz.
        connect_url: also stream to this Rerun gRPC server (``rerun+http://host:port/proxy``), e.g. the web
            viewer of :func:`auv_mujoco.sinks.web_viewer.serve`.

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
        connect_url: str | None = None,
        signals: Mapping[str, Any] | None = None,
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
        self.fleet = fleet_mode(len(self.names))
        """More than PER_FOLLOWER_MAX followers: one batch in the plan view, fleet-level series, no follower
        trails (auv_mujoco.sinks.rerun_fleet)."""
        self.signals = {k: v for k, v in (signals or {}).items() if k not in LEARNING_SIGNALS and not self.fleet}
        """The laws' declared signals (name -> controllers.interface.Signal), drawn under /signals/<name>."""
        self.leader_names = tuple(scenario.leader_names)
        self.rrd_path = Path(rrd_path) if rrd_path is not None else None
        kind = scenario.controller.kind
        self.recording_id = recording_id or f"{scenario.name}-{kind}-{uuid.uuid4().hex[:8]}"
        self.viewer_message: str | None = None
        self.n_logged = 0
        self._scanned = 0  # recorder samples looked at so far
        self._last_tick = -1  # rate-grid tick of the last kept sample
        self._last_trail_tick = -1
        self._label_tick = -1  # trail-grid tick of the last hover labels sent
        self._trail_n = 0
        self._segments_done = 0  # complete trail segments logged to .../trail/done
        n_trail = math.ceil(scenario.simulation.duration_s * self.trail_rate_hz) + 2
        self._trail_m = 0 if self.fleet else len(self.names)  # followers with a trail (then the leaders)
        self._trail = np.full((n_trail, self._trail_m + len(self.leader_names), 2), np.nan)
        self._lo = np.full(2, np.inf)  # plan-coordinate box of what was drawn (the grid), m
        self._hi = np.full(2, -np.inf)
        self._grid_box: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self.grid_m: float | None = None
        """The grid's spacing, m (once the first sample is drawn)."""
        self._last_sent: int | None = None  # recorder index of the last kept sample
        self.network = has_channel(scenario)
        """The run has a non-ideal channel: its links and ages are drawn (auv_mujoco.sinks.rerun_network)."""
        self.forces = scenario.records_forces
        """The run records its forces: arrows and thruster saturation are drawn (auv_mujoco.sinks.rerun_forces)."""
        self._sent_idx: list[np.ndarray] = []  # recorder indices sent so far (the channel's samples, at finish)
        self._trail_idx_last: int | None = None  # recorder index of the last trail point
        self._finished = self._closed = False

        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=self.recording_id)
        sinks: list[Any] = []
        self._bytes: rr.BinaryStream | None = None
        if self.rrd_path is not None:
            with naming(self.rrd_path):
                self.rrd_path.parent.mkdir(parents=True, exist_ok=True)
            self._bytes = rr.binary_stream(self.rec)
            sinks.append(self._bytes)
        live = False
        if spawn:
            url = self._spawn_viewer()
            if url is not None:
                sinks.append(rr.GrpcSink(url))
                live = True
        if connect_url is not None:
            sinks.append(rr.GrpcSink(connect_url))
            live = True
        self.stream = live if stream is None else bool(stream)
        self._enabled = bool(sinks)
        if not self._enabled:
            self._closed = True  # nothing to write to: every call is a no-op
            return
        if live:  # the binary stream, already the stream's sink, joins the viewers' (a file alone needs no call)
            self.rec.set_sinks(*sinks)
        # sent, not set_sinks(default_blueprint=): that puts it after the stream's first records in the file, and
        # the viewer then lays the recording out by its own heuristics; active, so a viewer shows it at once
        self.rec.send_blueprint(default_blueprint(self.names, self.signals, network=self.network,
                                                  forces=self.forces, fleet=self.fleet,
                                                  duration_s=scenario.simulation.duration_s),
                                make_active=True, make_default=True)
        self.rec.send_recording_name(f"{scenario.name} ({scenario.controller.kind})")
        log_static(self.rec, scenario, scenario_text, network=self.network, forces=self.forces)
        if self.fleet:
            log_fleet_static(self.rec, network=self.network, forces=self.forces)
        for name, sig in self.signals.items():  # a series per component, in the follower's colour
            width = int(np.prod(getattr(sig, "shape", ()) or (1,)))
            for i, n in enumerate(self.names):
                self.rec.log(f"/signals/{name}/{n}", rr.SeriesLines(
                    names=[n] if width == 1 else [f"{n}[{c}]" for c in range(width)],
                    colors=[follower_color(i)] * width), static=True)
        self._log_document("/summary", provisional_document(
            scenario.name, kind, scenario.simulation.seed, "running", None))
        self.event(
            0.0,
            f"run start: scenario {scenario.name!r}, controller {scenario.controller.kind}, "
            f"{len(self.names)} followers, {len(self.leader_names)} leaders, "
            f"{scenario.simulation.duration_s:g} s simulated, recorded at {self.rate_hz:g} Hz",
        )

    # -- set-up -------------------------------------------------------------------------------------------
    def _spawn_viewer(self) -> str | None:
        url, self.viewer_message = start_viewer(self.rec)
        if url is None and not viewer_available()[0]:
            self.viewer_message += "; not spawning it" + (
                f" (open {self.rrd_path} later with `rerun {self.rrd_path}`)" if self.rrd_path else "")
        return url

    # -- observer interface -------------------------------------------------------------------------------
    def update(self, arrays: dict[str, np.ndarray], n_recorded: int) -> None:
        """Send the samples recorded since the last call that fall on the rate grid (observer hook; only when
        streaming, see ``stream``)."""
        if self.stream and not self._closed:
            self._ingest(arrays, int(n_recorded))

    def finish(self, result: RunResult, *, events: Iterable[tuple[float, str] | tuple[float, str, str]] = (),
               summary: Mapping[str, Any] | None = None, checks: Iterable[Any] = ()) -> None:
        """Log the remaining samples, the derived events and ``events``; flush (close if ``close_on_finish``).

        Works for complete, diverged and interrupted runs (and for runs with no sample at all).

        Args:
            result: the run's result (complete arrays, including target_eta and hull_distance_m).
            events: extra (t_s, text[, level]) entries for ``/events``, e.g. check results.
            summary: the run's summary (metrics.json) for ``/summary``; None: the status only, until
                :meth:`log_summary`.
            checks: the ``[checks]`` results (auv_mujoco.analysis.summary.CheckResult) for ``/summary``.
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
        if self.network and "msg_age_s" in a and self._sent_idx:
            edge_names = tuple(result.edge_names) or tuple(str(e) for e in a.get("edge_names", ()))
            log_network_static(self.rec, self.scenario, edge_names, fleet=self.fleet)
            log_network(self.rec, self.scenario, a, np.concatenate(self._sent_idx), edge_names, fleet=self.fleet)
        if self.forces and has_forces(a) and self._sent_idx:
            log_forces(self.rec, self.scenario, a, np.concatenate(self._sent_idx), fleet=self.fleet)
        log_current(self.rec, self.scenario, a)  # the current's arrows (auv_mujoco.sinks.rerun_current)
        self._log_grid()
        sc = self.scenario
        if summary is not None:
            self.log_summary(summary, checks)
        else:
            self._log_document("/summary", provisional_document(sc.name, sc.controller.kind, sc.simulation.seed,
                                                                result.status, result.error))
        for t, text, level in derived_events(result, self.scenario):
            self.event(t, text, level)
        for ev in events:
            self.event(*ev)
        self._finished = True
        if self.close_on_finish:
            self.close()
        else:
            self._flush()

    def log_summary(self, summary: Mapping[str, Any], checks: Iterable[Any] = ()) -> None:
        """Log ``/summary`` from the run's summary (metrics.json) and its ``[checks]`` results; before
        :meth:`close` only (a closed or disabled sink ignores it)."""
        self._log_document("/summary", summary_document(summary, list(checks)))

    def _log_document(self, path: str, text: str) -> None:
        if self._enabled and not self._closed:
            self.rec.log(path, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)

    def _log_grid(self) -> None:
        """The grid over everything drawn so far, and the legend that names its spacing (static: each call
        replaces the last); skipped when the box has not changed."""
        if not np.all(np.isfinite(self._lo)):
            return
        box = (tuple(self._lo), tuple(self._hi))
        if box == self._grid_box:
            return
        self._grid_box = box
        self.grid_m = log_grid(self.rec, self._lo, self._hi)
        self._log_document("/legend", legend_document(self.names, network=self.network, forces=self.forces,
                                                      fleet=self.fleet, grid_m=self.grid_m))

    def event(self, t_s: float, text: str, level: str = "INFO") -> None:
        """Log one line to ``/events`` at simulated time ``t_s`` (s); before :meth:`close` only.

        Raises:
            RuntimeError: if the file is already closed.
            ConfigError: for an unknown level.
        """
        lvl = event_level(level)
        if self._closed:
            if not self._enabled:
                return
            raise RuntimeError(
                "RerunSink.event: the recording is already closed; log events before close() "
                "(or pass them as finish(result, events=...))")
        t = float(t_s) if math.isfinite(float(t_s)) else 0.0
        self.rec.send_columns("/events", indexes=time_index(np.array([t])),
                              columns=rr.TextLog.columns(text=[str(text)], level=[lvl]))

    def close(self) -> None:
        """Flush the stream and write the file whole (idempotent).

        Raises:
            OSError: the file could not be written (a full disk), naming it; what was written stays in it.
            OutputError: Rerun did not finish encoding within ``FLUSH_TIMEOUT_S``; the file holds what it did.
        """
        if self._closed:
            return
        self._closed = True
        self._flush()
        self.rec.disconnect()
        if self._bytes is not None and self.rrd_path is not None:
            stream, self._bytes = self._bytes, None
            try:
                data, late = stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT_S), False
            except RuntimeError:  # Rerun's encoder did not finish in time: keep what it encoded, and say so
                data, late = stream.read(flush=False), True
            write_bytes_durably(self.rrd_path, data or b"")
            if late:
                raise OutputError(f"{self.rrd_path}: Rerun did not finish encoding the recording within "
                                  f"{FLUSH_TIMEOUT_S:g} s; the file holds what it encoded and is incomplete")

    def _flush(self) -> None:
        try:
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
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
        times = time_index(t)
        eta = a["eta"][idx]  # (k, M, 3)
        leaders = a["leaders_eta"][idx]  # (k, L, 3)
        target = target_eta[idx] if target_eta is not None else self.graph.targets(leaders)
        hull = hull_m[idx] if hull_m is not None else metrics.hull_distance(eta[..., :2], leaders[..., :2])
        inside = hull <= HULL_TOL_M  # NaN -> outside

        lxy = plan_xy(leaders[..., :2]).reshape(-1, 2)
        rec.send_columns("/world/leaders", indexes=times, columns=rr.Points2D.columns(positions=lxy).partition([nl] * k))
        rec.send_columns(LEADER_HEADINGS, indexes=times, columns=rr.Arrows2D.columns(
            origins=lxy, vectors=heading_vectors(leaders[..., 2]).reshape(-1, 2)).partition([nl] * k))
        strips = plan_xy(metrics.hull_polygons(leaders[..., :2]))  # (k, L + 1, 2): Rerun's numpy fast path
        rec.send_columns("/world/hull", indexes=times,
                         columns=rr.LineStrips2D.columns(strips=strips).partition([1] * k))
        rec.send_columns("/world/targets", indexes=times,
                         columns=rr.Points2D.columns(positions=plan_xy(target[..., :2]).reshape(-1, 2)
                                                     ).partition([m] * k))
        fxy = plan_xy(eta[..., :2])  # (k, M, 2)
        heading = heading_vectors(eta[..., 2])
        colors = np.where(inside[..., None], np.array(GREEN, np.uint8), np.array(RED, np.uint8))
        self._extend_box(fxy, lxy, idx, eta, leaders)
        self._send_labels(a, idx)
        ones = [1] * k
        if self.fleet:
            rec.send_columns("/world/followers", indexes=times, columns=rr.Points2D.columns(
                positions=fxy.reshape(-1, 2), colors=colors.reshape(-1, 4)).partition([m] * k))
            rec.send_columns(FLEET_HEADINGS, indexes=times, columns=rr.Arrows2D.columns(
                origins=fxy.reshape(-1, 2), vectors=heading.reshape(-1, 2), colors=colors.reshape(-1, 4)
            ).partition([m] * k))
            log_fleet(rec, a, idx, hull)
        f, f_hat = a["f"][idx], (a["f_hat"][idx] if "f_hat" in a else None)
        for i, n in enumerate(() if self.fleet else self.names):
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
                pair = [f[:, i, j]] if f_hat is None else [f[:, i, j], f_hat[:, i, j]]
                rec.send_columns(f"/learning/{n}/{ax}", indexes=times, columns=rr.Scalars.columns(
                    scalars=np.stack(pair, axis=1)))
        z1 = a["z1"][idx]
        if np.isnan(z1).all():  # a per-vehicle run fills z1 after the run: eq. (58) from the recorded states
            z1 = containment_error_record(eta, leaders, self.graph.adjacency)
        rec.send_columns("/metrics/z1_norm", indexes=times,
                         columns=rr.Scalars.columns(scalars=metrics.norm_per_sample(z1)))
        for name in self.signals:
            if name not in a:
                continue
            values = a[name][idx].reshape(k, m, -1)
            for i, n in enumerate(self.names):
                rec.send_columns(f"/signals/{name}/{n}", indexes=times,
                                 columns=rr.Scalars.columns(scalars=values[:, i]))
        rec.send_columns("/metrics/tau_norm", indexes=times,
                         columns=rr.Scalars.columns(scalars=metrics.norm_per_sample(a["tau"][idx])))
        self._send_trail(a, idx)
        self.n_logged += k
        self._last_sent = int(idx[-1])
        if self.network or self.forces:
            self._sent_idx.append(np.asarray(idx))

    def _send_labels(self, a: dict[str, np.ndarray], idx: np.ndarray) -> None:
        """The hover labels of the followers and leaders, "F1 (t = 12.20 s): north 3.21 m, east -1.00 m" (the plan
        view's coordinates are (east, -north)), on the trail grid only: label-only rows of the vehicles'
        Points2D, which the viewer joins to every later position until the next (formatting and storing a
        label per recorded sample would be most of the recording's cost)."""
        t = np.asarray(a["t_s"][idx], dtype=float)
        ticks = np.floor(t * self.trail_rate_hz + 1e-6).astype(np.int64)
        prev = np.concatenate([[self._label_tick], np.maximum.accumulate(ticks)[:-1]])
        rows = np.flatnonzero(ticks > prev)
        if ticks.size:
            self._label_tick = max(self._label_tick, int(ticks.max()))
        if rows.size == 0:
            return
        at, r = idx[rows], len(rows)
        times = time_index(t[rows])
        m, nl = len(self.names), len(self.leader_names)
        follower_text = hover_labels(self.names, a["eta"][at, :, :2], t[rows])  # r lists of M
        if self.fleet:
            self.rec.send_columns("/world/followers", indexes=times, columns=rr.Points2D.columns(
                labels=[x for row in follower_text for x in row]).partition([m] * r))
        for i, n in enumerate(() if self.fleet else self.names):
            self.rec.send_columns(f"/world/followers/{n}", indexes=times, columns=rr.Points2D.columns(
                labels=[row[i] for row in follower_text]).partition([1] * r))
        if nl:
            leader_text = hover_labels(self.leader_names, a["leaders_eta"][at, :, :2], t[rows])
            self.rec.send_columns("/world/leaders", indexes=times, columns=rr.Points2D.columns(
                labels=[x for row in leader_text for x in row]).partition([nl] * r))

    def _extend_box(self, fxy: np.ndarray, lxy: np.ndarray, idx: np.ndarray, eta: np.ndarray,
                    leaders: np.ndarray) -> None:
        """Grow the drawn box by these plan positions; at the first sample, log the start markers (hover: north
        and east, from the poses ``eta`` and ``leaders``) and a grid."""
        pts = np.concatenate([fxy.reshape(-1, 2), lxy.reshape(-1, 2)])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if pts.size:
            self._lo, self._hi = np.minimum(self._lo, pts.min(axis=0)), np.maximum(self._hi, pts.max(axis=0))
        if self._last_sent is None and int(idx[0]) == 0:
            m = len(self.names)
            names = [f"{n} start" for n in self.names + self.leader_names]
            log_start(self.rec, np.concatenate([fxy[0], lxy[: len(self.leader_names)]]),
                      hover_labels(names, np.concatenate([eta[0, :, :2], leaders[0, :, :2]])),
                      radius_ui=4.0 if m <= PER_FOLLOWER_MAX else 1.0)
            self._log_grid()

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
        pts = np.concatenate([a["eta"][idx[rows], : self._trail_m, :2], a["leaders_eta"][idx[rows], :, :2]],
                             axis=1)  # (r, followers with a trail + L, 2)
        need = self._trail_n + len(rows)
        if need > len(self._trail):  # longer than the scenario said (never in practice): grow
            grown = np.full((2 * need, *self._trail.shape[1:]), np.nan)
            grown[: self._trail_n] = self._trail[: self._trail_n]
            self._trail = grown
        self._trail[self._trail_n:need] = plan_xy(pts)
        ends = np.arange(self._trail_n, need) + 1
        self._trail_n = need
        self._trail_idx_last = int(idx[rows[-1]])
        times = time_index(t[rows])
        # row r is the open piece of the trail, from the start of its segment to point ends[r], padded with its
        # last point to one length (one numpy array); the completed segments of TRAIL_SEGMENT points are in
        # .../trail/done, a row each time one completes (so a row costs at most TRAIL_SEGMENT points, not the
        # whole trail)
        start = ((ends - 1) // TRAIL_SEGMENT) * TRAIL_SEGMENT
        width = int((ends - start).max())
        pick = np.minimum(start[:, None] + np.arange(width)[None, :], (ends - 1)[:, None])  # (rows, width)
        paths = [f"/world/followers/{n}/trail" for n in self.names[: self._trail_m]]
        for i, path in enumerate(paths):
            self.rec.send_columns(path, indexes=times, columns=rr.LineStrips2D.columns(
                strips=self._trail[pick, i]).partition([1] * len(rows)))
        nl = len(self.leader_names)
        if nl:
            strips = self._trail[pick][:, :, self._trail_m:].transpose(0, 2, 1, 3)  # (rows, L, width, 2)
            self.rec.send_columns("/world/leaders/trail", indexes=times, columns=rr.LineStrips2D.columns(
                strips=strips.reshape(-1, width, 2)).partition([nl] * len(rows)))
        done = (need - 1) // TRAIL_SEGMENT  # complete segments: j holds points j S .. (j + 1) S
        if done > self._segments_done:  # row r of .../trail/done: every segment complete at its time
            js = np.arange(self._segments_done, done)
            at = time_index(t[rows[[int(np.flatnonzero(ends > (j + 1) * TRAIL_SEGMENT)[0]) for j in js]]])
            seg = np.stack([self._trail[j * TRAIL_SEGMENT: (j + 1) * TRAIL_SEGMENT + 1] for j in range(done)])
            counts = (js + 1).tolist()  # (done, S + 1, V, 2) above; row of js[q] holds segments 0 .. js[q]
            for i, path in enumerate(paths):
                strips = np.concatenate([seg[: c, :, i] for c in counts])
                self.rec.send_columns(f"{path}/done", indexes=at, columns=rr.LineStrips2D.columns(
                    strips=strips).partition(counts))
            if nl:
                strips = np.concatenate([seg[: c, :, self._trail_m:].transpose(0, 2, 1, 3).reshape(-1, *seg.shape[1:2], 2)
                                         for c in counts])
                self.rec.send_columns("/world/leaders/trail/done", indexes=at, columns=rr.LineStrips2D.columns(
                    strips=strips).partition([c * nl for c in counts]))
            self._segments_done = done
        self._send_shade(a, idx[rows], times)

    def _send_shade(self, a: dict[str, np.ndarray], idx: np.ndarray, times: list[Any]) -> None:
        """The hull's shade, on the trail grid (cheap at any run length)."""
        k = len(idx)
        polygons = plan_xy(metrics.hull_polygons(a["leaders_eta"][idx][..., :2]))
        fill, fill_r = hull_fill_strips(polygons)  # (k, n, 2, 2): drawn as one zig-zag strip per sample
        fill[:, 1::2] = fill[:, 1::2, ::-1]
        self.rec.send_columns("/world/hull/fill", indexes=times, columns=rr.LineStrips2D.columns(
            strips=fill.reshape(k, -1, 2), radii=fill_r).partition([1] * k))


def write_recording(
    result: RunResult,
    path: Path | str,
    *,
    scenario_text: str = "",
    events: Iterable[tuple[float, str] | tuple[float, str, str]] = (),
    rate_hz: float | None = None,
    recording_id: str | None = None,
    summary: Mapping[str, Any] | None = None,
    checks: Iterable[Any] = (),
) -> Path:
    """Record a finished run to ``path`` in one go (same content as a :class:`RerunSink` during the run).

    Args:
        result: the run.
        path: the .rrd file to write.
        scenario_text: the resolved scenario (TOML) for ``/scenario``.
        events: extra (t_s, text[, level]) lines for ``/events`` (e.g. check results).
        rate_hz: recording rate, Hz (default ``scenario.logging.rerun_rate_hz``).
        recording_id: Rerun recording id.
        summary: the run's summary (metrics.json) and checks: its ``[checks]`` results, for ``/summary``.

    Returns:
        The path written.
    """
    sink = RerunSink(result.scenario, result.graph, rrd_path=path, rate_hz=rate_hz,
                     scenario_text=scenario_text, recording_id=recording_id, close_on_finish=True)
    sink.finish(result, events=events, summary=summary, checks=checks)
    return Path(path)
