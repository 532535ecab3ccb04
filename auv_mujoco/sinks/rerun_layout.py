"""The layout of a run's Rerun recording: entity paths, plan-view convention, styles, blueprint.

Entity layout (timeline ``sim_time``: simulated time, a duration in seconds; SI units):

| entity | archetype | content (SI units) |
|---|---|---|
| `/scenario` | TextDocument, static | the resolved scenario (TOML when given, else its repr) |
| `/summary` | TextDocument, static | scenario, law, seed, status, each `[checks]` bound PASS/FAIL, key metrics (:mod:`auv_mujoco.sinks.rerun_summary`) |
| `/legend` | TextDocument, static | what the plan view's colours and marks mean, the grid's spacing (shown under it) |
| `/world/leaders` | Points2D | leader positions; hover label with the name and north/east (5 Hz) |
| `/world/headings/leaders` | Arrows2D | the leaders' 1 m heading arrows, labelled with their names (drawn) |
| `/world/leaders/trail` | LineStrips2D | the leaders' paths so far, updated at `trail_rate_hz` (5 Hz), segmented as the followers' |
| `/world/hull` | LineStrips2D | the leaders' convex hull as a closed polygon |
| `/world/hull/fill`, `/world/grid`, `/world/start` | LineStrips2D, Points2D | the hull's shade, the metric grid, the start markers: :mod:`auv_mujoco.sinks.rerun_plan` |
| `/world/targets` | Points2D | containment targets phi_d (eq. 8), one per follower |
| `/world/followers/<name>` | Points2D + Arrows2D | position, 1 m heading arrow; green in the hull, red out; a label with the name and north/east (5 Hz; Rerun 0.41's tooltip does not list it for a one-point entity) |
| `/world/followers/<name>/trail` | LineStrips2D | path so far, updated at `trail_rate_hz` (5 Hz): the open segment of up to `TRAIL_SEGMENT` points; the completed ones in `.../trail/done` (a row each time one completes) |
| `/metrics/z1_norm` | Scalars | ‖z1(t)‖, all followers stacked (m and rad mixed, as in Fig. 4) |
| `/metrics/tau_norm` | Scalars | ‖tau(t)‖, all followers stacked (N and N m, as in Fig. 7) |
| `/metrics/hull_distance/<name>` | Scalars | planar distance to the leaders' hull, m (0 inside) |
| `/metrics/inside_hull/<name>` | Scalars | 1 if hull_distance <= `HULL_TOL_M` = 1e-6 m, else 0 |
| `/learning/<name>/{u,v,r}` | Scalars, 2 series | `f` (true unknown dynamics, grey), `f_hat` (network, the follower's colour); N or N m |
| `/events` | TextLog | run start, settle time, all inside the hull, divergence, run end, checks; with a channel its events (links and modems down/up, topology switches) and the isolation warnings |
| `/world/links`, `/world/links/down`, `/network/age/<name>` | LineStrips2D, Scalars | with a non-ideal channel only: see :mod:`auv_mujoco.sinks.rerun_network` |

A fleet of more than ``PER_FOLLOWER_MAX`` (20) followers has no ``<name>`` entity: ``/world/followers`` draws
them all as one batch (no trails; hover labels in north/east; heading arrows in ``/world/headings/followers``) and ``/fleet/...`` holds fleet-level series instead of the per-follower ones
(:mod:`auv_mujoco.sinks.rerun_fleet`).

Series styles (``SeriesLines`` names and colours) and the leaders' names (on their heading arrows) are logged once, static
(:func:`log_static`). Each follower has one colour (``FOLLOWER_PALETTE``) in its trail and in every series.

Readability of the plan view (checked on screenshots of the web viewer in headless Chromium): the plan views
have a white background whatever the viewer's theme, and the colours are chosen against it. Once the followers
are inside the leaders' hull they are about 1 m apart, closer than a label is wide, so their names are not drawn
(``show_labels=False``; their labels hold the name and north/east) and each follower is
known by its trail's colour, listed in the legend under the plan views; the dot and heading arrow stay green
(inside the hull) or red (outside). The leaders, several metres apart, keep their names drawn (by their heading
arrows; hovering a leader's dot shows its name and north/east). Two plan views:
"paths" shows everything (the whole trails, the grid, the start markers, so the formation is small after a
long run) and "formation now" the same without those, so that Rerun's automatic bounds frame the leaders' hull
and the followers at the time cursor. The learning plots show a window of the last ``LEARNING_WINDOW_S``
seconds before the time cursor (the first second's transient of f, thousands of N, would otherwise flatten
the rest of the run), one plot per axis u, v, r (N, N, N m); each metric plot shows the whole run beside its
first ``TRANSIENT_VIEW_S`` seconds.

Plan-view convention: **north up, east right.** Rerun's 2-D view uses image coordinates (y points *down*,
rerun-io/rerun#1387), so a pose eta = [x north, y east, psi] is logged at the 2-D position
``(east, -north) = (y, -x)``; a heading psi (from north, clockwise towards east) is the arrow
``(sin psi, -cos psi)``. Read on screen, right is east and up is north; Rerun's own hover shows the logged
(east, -north), so each vehicle's label gives its north and east in metres, with the time it refers to: sent
on the trail grid (5 Hz) as rows of labels only, which the viewer joins to the positions that follow (a label
in every 50 Hz row would be a tenth of the recording's bytes). Rerun 0.41's hover tooltip lists the labels of a
point of an entity of one archetype and several points (the leaders, a fleet, the start markers); for a
follower's own entity (one point) it lists no values.
"""

from __future__ import annotations

import pprint
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.rerun_plan import FILL_DRAW_ORDER, HULL_FILL_COLOR
from controllers.dsc_law import DSC_SIGNALS

if TYPE_CHECKING:
    from auv_mujoco.scenario.model import Scenario

__all__ = [
    "AGE_STALE_S",
    "APPLICATION_ID",
    "AXES",
    "FLEET_HEADINGS",
    "FOLLOWER_PALETTE",
    "HULL_TOL_M",
    "LEADER_HEADINGS",
    "LEARNING_WINDOW_S",
    "PER_FOLLOWER_MAX",
    "PER_FOLLOWER_PARENTS",
    "TIMELINE",
    "TRANSIENT_VIEW_S",
    "Z1_COLOR",
    "default_blueprint",
    "event_level",
    "fleet_mode",
    "follower_color",
    "heading_vectors",
    "hover_labels",
    "legend_document",
    "log_static",
    "plan_xy",
    "scenario_document",
    "time_index",
]

APPLICATION_ID = "auv_mujoco"
TIMELINE = "sim_time"
HULL_TOL_M = 1e-6
"""A follower counts as inside the leaders' hull when its hull distance is at most this, m."""

AXES = ("u", "v", "r")
LEARNING_WINDOW_S = 20.0
"""The learning plots' default time window: the last this many seconds before the time cursor, s."""
PER_FOLLOWER_PARENTS = ("followers", "hull_distance", "inside_hull", "learning", "age")
LEARNING_SIGNALS = frozenset(s.name for s in DSC_SIGNALS)
"""The DSC laws' signals: the learning tabs show f_hat; these get no tab of their own."""
"""Entity path segments followed by a follower's name (``/world/followers/<name>``, ...)."""

_LEVELS = {n: getattr(rr.TextLogLevel, n) for n in ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")}
_LEVELS["WARNING"] = rr.TextLogLevel.WARN

GREEN = (30, 170, 60, 255)
"""Colour of a follower inside the leaders' hull (RGBA)."""
RED = (220, 40, 40, 255)
"""Colour of a follower outside the leaders' hull (RGBA)."""
_LEADER = (0, 0, 0, 255)
_LEADER_TRAIL = (110, 110, 110, 255)
_TARGET = (150, 150, 150, 255)
_HULL = (90, 100, 130, 255)
_F_COLOR = (120, 120, 120)
Z1_COLOR = (140, 0, 255)
"""The ||z1|| series' colour (violet): no other entity uses it (the browser test looks for it in the plots)."""
_TAU_COLOR = (100, 100, 100)
PLAN_BACKGROUND = (255, 255, 255)
"""The plan views' background (white, whatever the viewer's theme): the colours are chosen against it."""
FOLLOWER_PALETTE = ((230, 159, 0), (86, 180, 233), (0, 114, 178), (204, 121, 167), (51, 34, 136))
"""Per-follower colours (trails, hull distance, membership, age, saturation, signals): Okabe-Ito's orange,
sky blue, blue and reddish purple and Tol's indigo, which readers with the common colour blindness tell apart;
not Okabe-Ito's bluish green and vermillion (the membership colours are green and red), black (the leaders)
or yellow (unreadable on the white plan view)."""
_COLOR_NAMES = ("orange", "sky blue", "blue", "pink", "indigo")
"""Names of the FOLLOWER_PALETTE colours, for the legend."""
LEADER_HEADINGS = "/world/headings/leaders"
FLEET_HEADINGS = "/world/headings/followers"
"""The heading arrows of the leaders and of a fleet's followers: entities of their own, so that the dots'
entities hold one archetype, whose hover tooltip (Rerun 0.41) lists the labels (north/east); an entity of
two archetypes lists none."""
PER_FOLLOWER_MAX = 20
"""Fleets of at most this many followers get per-follower entities (a trail, series and learning tab each);
larger ones are drawn as one batch with fleet-level series (:mod:`auv_mujoco.sinks.rerun_fleet`). See
docs/viewer.md for the measurement behind the number."""
TRANSIENT_VIEW_S = 5.0
"""The metric plots show the whole run beside its first this many seconds (the transient), s."""


def follower_color(i: int) -> tuple[int, int, int]:
    """The colour of the i-th follower (0-based) in every series and its trail."""
    return FOLLOWER_PALETTE[i % len(FOLLOWER_PALETTE)]


def fleet_mode(n_followers: int) -> bool:
    """True when a fleet this large is recorded with fleet-level series (more than PER_FOLLOWER_MAX)."""
    return n_followers > PER_FOLLOWER_MAX


_ARROW_M = 1.0
AGE_STALE_S = 2.0
"""Age of information drawn red on the links (and beyond), s; 0 s is green, AGE_STALE_S / 2 yellow."""


def plan_xy(xy_north_east: np.ndarray) -> np.ndarray:
    """North-east positions [..., (x north, y east)] to Rerun 2-D coordinates (east, -north), m."""
    p = np.asarray(xy_north_east, dtype=float)
    return np.stack([p[..., 1], -p[..., 0]], axis=-1)


def hover_labels(names: Sequence[str], xy_north_east: np.ndarray, t_s: np.ndarray | None = None) -> list[Any]:
    """Hover labels in north/east (the plan view's own coordinates are (east, -north)).

    Args:
        names: one name per vehicle.
        xy_north_east: (n, 2) positions, or (r, n, 2) with ``t_s``; [x north, y east], m.
        t_s: (r,) the times of the rows, s; the label says which time it refers to.

    Returns:
        n labels "F1: north 3.21 m, east -1.00 m", or with ``t_s`` r lists of n labels
        "F1 (t = 12.20 s): north 3.21 m, east -1.00 m".
    """
    p = np.asarray(xy_north_east, dtype=float)
    if t_s is None:
        return [f"{n}: north {x:.2f} m, east {y:.2f} m" for n, (x, y) in zip(names, p.tolist(), strict=True)]
    return [[f"{n} (t = {t:.2f} s): north {x:.2f} m, east {y:.2f} m" for n, (x, y) in zip(names, row, strict=True)]
            for t, row in zip(np.asarray(t_s, dtype=float).tolist(), p.tolist(), strict=True)]


def heading_vectors(psi: np.ndarray, length_m: float = _ARROW_M) -> np.ndarray:
    """Heading psi (rad, from north towards east) as a 2-D arrow in the plan coordinates of ``plan_xy``."""
    psi = np.asarray(psi, dtype=float)
    return length_m * np.stack([np.sin(psi), -np.cos(psi)], axis=-1)


def time_index(t_s: np.ndarray) -> list[Any]:
    """The ``sim_time`` index column; seconds rounded to whole nanoseconds (Rerun would truncate 4.1 s to
    4.099999999 s)."""
    ns = np.rint(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return [rr.TimeColumn(TIMELINE, duration=ns)]


def event_level(level: str) -> Any:
    """The Rerun text-log level of a name (TRACE, DEBUG, INFO, WARN or WARNING, ERROR, CRITICAL; any case).

    Raises:
        ConfigError: for an unknown level.
    """
    try:
        return _LEVELS[str(level).upper()]
    except KeyError:
        raise ConfigError(f"rerun event level: must be one of {', '.join(_LEVELS)}, got {level!r}") from None


def _series_pair(name: str, origin: str, transient_s: float | None) -> rrb.Container | rrb.View:
    """One time series over the whole run, and beside it (``transient_s``) the same over its first seconds."""
    whole = rrb.TimeSeriesView(
        name=f"{name}: whole run", origin=origin,
        time_ranges=rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                         end=rrb.TimeRangeBoundary.infinite()),
        axis_x=rrb.TimeAxis(link=rrb.components.LinkAxis.Independent,
                            view_range=rr.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                                                    end=rrb.TimeRangeBoundary.infinite())))
    if transient_s is None:
        return whole
    first = rrb.TimeSeriesView(
        name=f"first {transient_s:g} s", origin=origin,
        time_ranges=rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                         end=rrb.TimeRangeBoundary.absolute(seconds=transient_s)),
        axis_x=rrb.TimeAxis(link=rrb.components.LinkAxis.Independent,
                            view_range=rr.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
                                                    end=rrb.TimeRangeBoundary.absolute(seconds=transient_s))))
    return rrb.Horizontal(whole, first, column_shares=[3, 2], name=name)


def default_blueprint(follower_names: Sequence[str] = (), signals: Mapping[str, Any] | None = None, *,
                      network: bool = False, forces: bool = False, fleet: bool | None = None,
                      duration_s: float | None = None, clearance: bool = False) -> rrb.Blueprint:
    """Plan views (paths; formation now) and the legend on the left, time series (metrics, learning per
    follower, the laws' own signals) and the summary, event log and scenario on the right.

    Each metric tab shows the whole run beside its first ``TRANSIENT_VIEW_S`` seconds (when the run is longer
    than twice that). With ``network`` (a run with a non-ideal channel) the formation-now view shares a tab
    group with a plan view of the links coloured by age (``/world/links``, the tab shown first; the other plan
    views leave the links out), and an age-of-information tab follows the ||z1|| tab.

    Args:
        follower_names: one learning tab per follower when given; otherwise a single view of ``/learning``.
        signals: the laws' declared signals (name -> controllers.interface.Signal): one tab each, of
            ``/signals/<name>`` (a series per follower and component); none for a fleet.
        network: add the channel's views (links, age of information); a run without a channel has none.
        forces: add a plan view of the forces on each vehicle (``/world/forces/<part>``, each part its own
            entity to switch on and off; the other plan views leave them out) and a thruster-saturation tab.
        fleet: fleet-level series instead of per-follower tabs (:mod:`auv_mujoco.sinks.rerun_fleet`); default:
            more than ``PER_FOLLOWER_MAX`` followers.
        duration_s: the run's duration, s (the transient views; None: none).
        clearance: a fleet's run records clearance (``/fleet/clearance`` gets a tab).
    """
    if fleet is None:
        fleet = fleet_mode(len(follower_names))
    transient = TRANSIENT_VIEW_S if duration_s is not None and duration_s > 2 * TRANSIENT_VIEW_S else None
    window = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-LEARNING_WINDOW_S),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    whole = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.infinite())
    if fleet:
        learning: rrb.Container | rrb.View = rrb.Vertical(*[
            rrb.TimeSeriesView(name=f"fleet: abs(f_{ax} - f_hat_{ax}), worst and median ({'N m' if ax == 'r' else 'N'})",
                               origin=f"/fleet/f_error/{ax}", time_ranges=whole) for ax in AXES])
    elif follower_names:
        learning = rrb.Tabs(*[
            rrb.Vertical(*[rrb.TimeSeriesView(name=f"{n}: f_{ax} vs f_hat_{ax} ({'N m' if ax == 'r' else 'N'})",
                                              origin=f"/learning/{n}/{ax}", time_ranges=window,
                                              plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop))
                           for ax in AXES], name=f"f vs f_hat: {n}")
            for n in follower_names
        ])
    else:
        learning = rrb.TimeSeriesView(name="f vs f_hat (N; r: N m)", origin="/learning", time_ranges=window)
    no_forces = ["- $origin/forces/**"] if forces else []
    no_links = ["- $origin/links/**"] if network else []
    bg = rrb.Background(kind=rrb.components.BackgroundKind.SolidColor, color=PLAN_BACKGROUND)
    paths = rrb.Spatial2DView(name="Plan view: paths (north up, east right; m; hover: north, east)", origin="/world",
                              contents=["+ $origin/**", *no_links, *no_forces], background=bg)
    # "formation now" frames the hull at the time cursor: the trails, the grid and the start markers, which span
    # the whole run, are in the paths view only (its grid is the scale)
    no_trails = ["- $origin/leaders/trail/**", "- $origin/grid", "- $origin/start",
                 *(f"- $origin/followers/{n}/trail/**" for n in follower_names if not fleet)]
    now = rrb.Spatial2DView(name="Plan view: formation now (north up, east right; m)", origin="/world",
                            contents=["+ $origin/**", *no_trails, *no_links, *no_forces], background=bg)
    tabs = [now]
    if network:
        tabs.insert(0, rrb.Spatial2DView(name="Plan view: links, coloured by age (north up, east right; m)",
                                         origin="/world", contents=["+ $origin/**", *no_trails, *no_forces],
                                         background=bg))
    if forces:
        tabs.insert(0, rrb.Spatial2DView(
            name="Plan view: forces on each vehicle, 1 m per 200 N (switch each part in the blueprint)",
            origin="/world", contents=["+ $origin/**", *no_trails, *no_links], background=bg))
    legend = rrb.TextDocumentView(name="Legend", origin="/legend")
    if len(tabs) > 1:
        left = rrb.Vertical(paths, rrb.Tabs(*tabs), legend, row_shares=[4, 4, 1.5])
    else:
        left = rrb.Vertical(paths, now, legend, row_shares=[4, 4, 1])
    if fleet:
        series = [("Inside hull: fraction of the fleet (0-1)", "/fleet/inside_fraction"),
                  ("Hull distance: worst, median (m)", "/fleet/hull_distance"),
                  ("||z1|| (m; rad)", "/metrics/z1_norm"), ("||tau|| (N; N m)", "/metrics/tau_norm")]
        if network:
            series.insert(2, ("Age of information: worst, median (s)", "/fleet/age"))
        if forces:
            series.append(("Thrusters saturated: fraction of the fleet's (0-1)", "/fleet/saturated"))
        if clearance:
            series.append(("Clearance: worst, median (m)", "/fleet/clearance"))
    else:
        series = [("||z1|| (m; rad)", "/metrics/z1_norm"), ("||tau|| (N; N m)", "/metrics/tau_norm"),
                  ("Hull distance (m)", "/metrics/hull_distance"), ("Inside hull (0/1)", "/metrics/inside_hull")]
        if network:
            series.insert(1, ("Age of information (s)", "/network/age"))
        if forces:
            series.append(("Thruster saturation (fraction of each interval, 0-1)", "/thrusters/saturated"))
    own = [] if fleet else [rrb.TimeSeriesView(name=f"{name} ({getattr(sig, 'unit', '') or '-'})",
                                               origin=f"/signals/{name}", time_ranges=whole)
                            for name, sig in (signals or {}).items() if name not in LEARNING_SIGNALS]
    return rrb.Blueprint(
        rrb.Horizontal(
            left,
            rrb.Vertical(
                rrb.Tabs(*[_series_pair(name, origin, transient) for name, origin in series]),
                learning,
                rrb.Tabs(rrb.TextDocumentView(name="Summary", origin="/summary"), *own,
                         rrb.TextLogView(name="Events", origin="/events"),
                         rrb.TextDocumentView(name="Scenario", origin="/scenario"), active_tab="Summary"),
                row_shares=[2, 2, 1.6],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def legend_document(follower_names: Sequence[str], *, network: bool = False, forces: bool = False,
                    fleet: bool | None = None, grid_m: float | None = None) -> str:
    """The Markdown of ``/legend``: what the plan view's marks and colours mean (and the links' age scale)."""
    if fleet is None:
        fleet = fleet_mode(len(follower_names))
    if fleet:
        who = (f"**{len(follower_names)} followers** (one batch; hover for the name and north/east): dot and "
               "heading arrow green inside the leaders' hull, red outside; no trails at this fleet size. ")
    else:
        trails = ", ".join(f"{n} {_COLOR_NAMES[i % len(_COLOR_NAMES)]}" for i, n in enumerate(follower_names))
        who = ("**Followers**: dot and heading arrow green inside the leaders' hull, red outside; trails and "
               f"series {trails}. ")
    grid = f"**grid** every {grid_m:g} m" if grid_m else "**grid** lines (hover for north/east)"
    text = (who + "**Leaders**: black, labelled, grey trails (hover for north/east); **hull**: shaded; **targets** "
            f"phi_d: grey dots; **start**: magenta dots (hover for north/east); {grid}.\n")
    if network:
        text += ("\n**Links** (sender -> receiver, drawn just right of the line between them; hover for the edge and "
                 "age): colour = age of the message the receiver holds on it, **green 0 s -> yellow "
                 f"{AGE_STALE_S / 2:g} s -> red >= {AGE_STALE_S:g} s**; dashed grey: link or modem down; absent: "
                 "not in the topology in force.\n")
    if forces:
        text += ("\n**Forces** (1 m per 200 N, from each vehicle; the forces view, one entity per part): thrust blue "
                 "(and per thruster from its mount), damping orange, added-mass Coriolis purple, added-mass reaction "
                 "magenta-red, current teal, disturbance grey.\n")
    return text


def scenario_document(scenario: Scenario, scenario_text: str) -> str:
    """The Markdown of ``/scenario``: the resolved TOML when given, else the scenario's repr."""
    if scenario_text:
        return f"# Scenario `{scenario.name}`\n\n```toml\n{scenario_text.rstrip()}\n```\n"
    return f"# Scenario `{scenario.name}`\n\n```\n{pprint.pformat(scenario, width=100)}\n```\n"


def log_static(rec: rr.RecordingStream, scenario: Scenario, scenario_text: str, *, network: bool = False,
               forces: bool = False) -> None:
    """Log what never changes: the scenario document, labels, radii, colours and series styles (``network``: the
    legend explains the links too)."""
    names, leader_names = tuple(scenario.follower_names), tuple(scenario.leader_names)
    fleet = fleet_mode(len(names))
    rec.log("/scenario", rr.TextDocument(scenario_document(scenario, scenario_text),
                                         media_type=rr.MediaType.MARKDOWN), static=True)
    nl = len(leader_names)
    rec.log("/legend", rr.TextDocument(legend_document(names, network=network, forces=forces),
                                       media_type=rr.MediaType.MARKDOWN), static=True)
    # the dots' labels are the hover labels in north/east, sent with the samples (not drawn); the names are
    # the heading arrows' labels, drawn
    rec.log("/world/leaders", rr.Points2D.from_fields(radii=[0.2], colors=[_LEADER], show_labels=False), static=True)
    rec.log(LEADER_HEADINGS, rr.Arrows2D.from_fields(colors=[_LEADER] * max(nl, 1), labels=list(leader_names),
                                                     show_labels=True), static=True)
    for path in ("/world/leaders/trail", "/world/leaders/trail/done"):
        rec.log(path, rr.LineStrips2D.from_fields(colors=[_LEADER_TRAIL], radii=[0.03]), static=True)
    rec.log("/world/hull", rr.LineStrips2D.from_fields(colors=[_HULL], radii=[0.04], labels=["leaders' hull"],
                                                       show_labels=False), static=True)
    rec.log("/world/hull/fill", rr.LineStrips2D.from_fields(colors=[HULL_FILL_COLOR], draw_order=FILL_DRAW_ORDER,
                                                            labels=["leaders' hull"], show_labels=False), static=True)
    rec.log("/world/targets", rr.Points2D.from_fields(radii=[0.12], colors=[_TARGET]), static=True)
    if fleet:
        rec.log("/world/followers", rr.Points2D.from_fields(radii=[0.2], show_labels=False), static=True)
    for i, n in enumerate(() if fleet else names):
        col = follower_color(i)
        rec.log(f"/world/followers/{n}", rr.Points2D.from_fields(radii=[0.2], show_labels=False), static=True)
        for path in (f"/world/followers/{n}/trail", f"/world/followers/{n}/trail/done"):
            rec.log(path, rr.LineStrips2D.from_fields(colors=[col], radii=[0.03]), static=True)
        rec.log(f"/metrics/hull_distance/{n}", rr.SeriesLines(names=n, colors=col), static=True)
        rec.log(f"/metrics/inside_hull/{n}", rr.SeriesLines(names=f"{n} inside", colors=col), static=True)
        for ax in AXES:
            rec.log(f"/learning/{n}/{ax}", rr.SeriesLines(names=[f"f_{ax}", f"f_hat_{ax}"],
                                                          colors=[_F_COLOR, col]), static=True)
    rec.log("/metrics/z1_norm", rr.SeriesLines(names="||z1||", colors=Z1_COLOR), static=True)
    rec.log("/metrics/tau_norm", rr.SeriesLines(names="||tau||", colors=_TAU_COLOR), static=True)
