"""A :class:`auv_mujoco.scenario.model.Scenario` -> TOML text that
:func:`auv_mujoco.scenario.load.loads_scenario` reads back to an equal scenario (every default written out).
The TOML itself is written by tomli-w."""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Mapping
from typing import Any

import tomli_w

from auv_mujoco.errors import ConfigError
from auv_mujoco.plant.contacts import PhysicsSpec
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.scenario.fields import dataclass_table, file_keys, plain
from auv_mujoco.scenario.load import valid_name
from auv_mujoco.scenario.model import AgentSpec, ControllerSpec, Scenario
from auv_mujoco.world.currents import CurrentParams
from auv_mujoco.world.currents import kind_keys as current_kind_keys
from auv_mujoco.world.disturbance_kinds import KINDS as DISTURBANCE_KINDS
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.leaders import TRAJECTORY_KINDS, Offset, Trajectory
from auv_mujoco.world.network_params import NetworkSpec

__all__ = ["HEADER", "dump_scenario", "toml_dumps"]

HEADER = (
    "# The fully resolved scenario: every default is written out, so this file alone repeats the run\n"
    "# (auv-mujoco run <this file>). Every key is described in docs/scenario-reference.md.\n"
)
"""The comment that opens every file :func:`dump_scenario` writes."""


_SCALAR_ARRAY = re.compile(r"\[\n((?:[ ]+[-+0-9.a-z_]+,\n)+)[ ]*\]")
"""An array tomli-w spread over lines whose items are all numbers or booleans (no string, table or array:
those contain quotes, ``=`` or brackets). Strings are written on one line (no multi-line strings), so only
array bodies can match."""


def _join_scalar_array(m: re.Match[str]) -> str:
    return "[" + ", ".join(item.strip().rstrip(",") for item in m.group(1).splitlines()) + "]"


def toml_dumps(doc: Mapping[str, Any]) -> str:
    """Write a document of plain Python values (str, bool, int, float, list, dict) as TOML (with tomli-w).

    Tables become ``[a.b]`` sections, lists of tables ``[[a]]`` sections (or an inline array of inline tables
    when short); the text reads back with ``tomllib`` to an equal document. tomli-w puts every array item on
    its own line; an array of numbers (a pose, a gain per axis, a waypoint) is joined back onto one line,
    ``eta0 = [-2.86, -0.62, 0.49]``, so that a written scenario stays as short as a hand-written one.
    """
    return _SCALAR_ARRAY.sub(_join_scalar_array, tomli_w.dumps(doc, multiline_strings=False))


def _disturbance_table(p: DisturbanceParams) -> dict[str, Any]:
    """A disturbance table: its kind and the keys that kind reads (the loader refuses the others)."""
    full = dataclass_table(p)
    return {k: v for k, v in full.items() if k == "kind" or k in DISTURBANCE_KINDS[p.kind].keys}


def _top_disturbance_table(p: DisturbanceParams) -> dict[str, Any]:
    """[disturbance]: as :func:`_disturbance_table`, without ``kind`` when it is the default (so a scenario of
    the paper's disturbance is written as it was before kinds existed)."""
    out = _disturbance_table(p)
    if out["kind"] == DisturbanceParams().kind:
        del out["kind"]
    return out


def _current_table(p: CurrentParams) -> dict[str, Any]:
    """[current]: the keys its kind reads, and ``kind`` unless it is the default (a uniform current is written
    as it was before kinds existed)."""
    full = dataclass_table(p)
    out = {k: v for k, v in full.items() if k in current_kind_keys(p.kind)}
    if p.kind != CurrentParams().kind:
        out = {"kind": p.kind, **out}
    return out


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario (every default written out) as TOML; ``loads_scenario`` reads it back.

    [vehicle] and [disturbance] hold the parameters most followers share; a follower whose parameters differ
    gets only the differing keys as overrides. Leaders on an :class:`Offset` of a common base path share a
    [paths.<name>] table (named after the leader table's ``path`` when known, else ``base``, ``base2``...).

    Raises:
        ConfigError: a leader's trajectory has no scenario-file form (e.g. an Offset of an Offset).
    """
    return HEADER + "\n" + toml_dumps(scenario_document(scenario))


def scenario_document(scenario: Scenario) -> dict[str, Any]:
    """The scenario as the plain dict its TOML file holds (what ``tomllib`` would read from it)."""
    s = scenario
    doc: dict[str, Any] = {"name": s.name, "description": s.description}
    doc["simulation"] = dataclass_table(s.simulation)
    if s.physics != PhysicsSpec():  # files without contacts unchanged
        doc["physics"] = dataclass_table(s.physics)
    vbase = _most_common([f.vehicle for f in s.followers], VehicleParams())
    dbase = _most_common([f.disturbance for f in s.followers], DisturbanceParams())
    doc["vehicle"] = dataclass_table(vbase)
    if not vbase.thrusters:  # the ideal actuator: no [[vehicle.thrusters]] (files without thrusters unchanged)
        del doc["vehicle"]["thrusters"]
    doc["disturbance"] = _top_disturbance_table(dbase)
    doc["current"] = _current_table(s.current)
    followers = []
    for f in s.followers:
        entry: dict[str, Any] = {"name": f.name, "eta0": plain(f.eta0), "nu0": plain(f.nu0)}
        for key, value, base, table in (("vehicle", f.vehicle, vbase, dataclass_table),
                                        ("disturbance", f.disturbance, dbase, _disturbance_table)):
            full, ref = table(value), table(base)
            diff = {k: v for k, v in full.items() if ref.get(k) != v}
            if diff:
                entry[key] = diff
        if f.controller is not None:
            entry["controller"] = _controller_table(f.controller)
        followers.append(entry)
    doc["followers"] = followers
    paths: list[tuple[str, Trajectory, dict[str, Any]]] = []
    leaders = []
    for ld in s.leaders:
        traj = ld.trajectory
        if type(traj) is Offset:
            name = None
            for pname, base, _ in paths:
                if base is traj.base or (type(base) is type(traj.base) and base == traj.base):
                    name = pname
                    break
            if name is None:
                used = {p[0] for p in paths}
                hint = ld.table.get("path") if isinstance(ld.table, Mapping) else None
                name = hint if isinstance(hint, str) and valid_name(hint) and hint not in used else None
                name = name or _fresh_name("base", used)
                paths.append((name, traj.base, _path_table(traj.base, ld.name)))
            entry = {"name": ld.name, "path": name, "offset": plain(traj.offset_body)}
            if traj.offset_end_body is not None:
                entry["offset_end"] = plain(traj.offset_end_body)
            entry["morph_start_s"] = float(traj.morph_start_s)
            entry["morph_duration_s"] = float(traj.morph_duration_s)
            if traj.heading is not None:
                entry["heading"] = float(traj.heading)
        else:
            entry = {"name": ld.name, **_path_table(traj, ld.name)}
        leaders.append(entry)
    if paths:
        doc["paths"] = {name: table for name, _, table in paths}
    doc["leaders"] = leaders
    edges: list[Any] = []
    for r, snd, w in s.edges:
        edges.append(f"{r} <- {snd}" if float(w) == 1.0 else [r, snd, float(w)])
    doc["network"] = {"edges": edges, **_network_table(s.network)}
    doc["controller"] = _controller_table(s.controller)
    doc["logging"] = dataclass_table(s.logging)
    doc["metrics"] = dataclass_table(s.metrics)
    if s.checks:
        doc["checks"] = {k: float(v) for k, v in s.checks.items()}
    if s.agent != AgentSpec():  # only the learning environment reads it: written only when set
        agent = {k: v for k, v in dataclass_table(s.agent).items() if k != "reward"}
        agent["reward"] = dataclass_table(s.agent.reward)
        doc["agent"] = agent
    return doc


def _edge_str(r: str, snd: str, w: float = 1.0) -> Any:
    return f"{r} <- {snd}" if float(w) == 1.0 else [r, snd, float(w)]


def _links_table(n: NetworkSpec) -> list[dict[str, Any]]:
    links = []
    for lk in n.links:
        t: dict[str, Any] = {"edge": _edge_str(lk.receiver, lk.sender)}
        if lk.latency is not None:
            t["latency"] = dataclass_table(lk.latency)
        if lk.loss is not None:
            t["loss"] = dataclass_table(lk.loss)
        if lk.max_range_m is not None and math.isfinite(lk.max_range_m):
            t["max_range_m"] = lk.max_range_m
        links.append(t)
    return links


_NETWORK_VALUE: dict[str, Any] = {
    # key of [network] -> its value in the written table (None: not written); one entry per file key of NetworkSpec,
    # written in the order of its fields (tests/test_scenario_io.py checks both)
    "broadcast_period_s": lambda n: n.channel.broadcast_period_s,
    "broadcast_jitter_s": lambda n: n.channel.broadcast_jitter_s,
    "max_range_m": lambda n: n.channel.max_range_m if math.isfinite(n.channel.max_range_m) else None,
    "latency": lambda n: dataclass_table(n.channel.latency),
    "loss": lambda n: dataclass_table(n.channel.loss),
    "quantization": lambda n: dataclass_table(n.quantization),
    "dwell_s": lambda n: n.dwell_s,
    "hold": lambda n: n.hold,
    "senders": lambda n: {name: {k: v for k, v in dataclass_table(sp).items() if v is not None}
                          for name, sp in n.senders} or None,
    "links": lambda n: _links_table(n) or None,
    "events": lambda n: [{"t_s": e.t_s, "kind": e.kind,
                          **({"edge": _edge_str(e.receiver, e.sender)} if e.receiver else {"vehicle": e.vehicle})}
                         for e in n.events] or None,
    "topologies": lambda n: [{"start_s": tp.start_s, "edges": [_edge_str(*e) for e in tp.edges]}
                             for tp in n.topologies] or None,
    "medium": lambda n: ({k: (list(v) if isinstance(v, tuple) else v)
                          for k, v in dataclass_table(n.medium).items() if v is not None}
                         if n.medium.active else None),
}


def _network_table(n: NetworkSpec) -> dict[str, Any]:
    """The [network] keys besides `edges` (none when every one is at its default: the ideal channel), in the order
    of NetworkSpec's file keys."""
    if n == NetworkSpec():
        return {}
    out = {key: _NETWORK_VALUE[key](n) for key in file_keys(NetworkSpec)}
    return {k: v for k, v in out.items() if v is not None}


def _controller_table(c: ControllerSpec) -> dict[str, Any]:
    """A [controller] table (or a follower's whole override of it)."""
    out: dict[str, Any] = {"kind": c.kind}
    if c.params:
        out["params"] = {k: plain(v) for k, v in c.params.items()}
    out.update({"nominal_mass_scale": plain(c.nominal_mass_scale), "gains": dataclass_table(c.gains),
                "neural": dataclass_table(c.neural), "initial": dataclass_table(c.initial)})
    if c.safety is not None:
        out["safety"] = dataclass_table(c.safety)
    return out


def _fresh_name(stem: str, used: set[str]) -> str:
    k = 1
    while (name := stem if k == 1 else f"{stem}{k}") in used:
        k += 1
    return name


def _most_common(items: list[Any], fallback: Any) -> Any:
    return Counter(items).most_common(1)[0][0] if items else fallback


def _path_table(traj: Trajectory, leader: str) -> dict[str, Any]:
    for kind, cls in TRAJECTORY_KINDS.items():
        if type(traj) is cls:
            return {"kind": kind, **dataclass_table(traj)}
    raise ConfigError(
        f"leader {leader!r}: a {type(traj).__name__} trajectory has no scenario-file form "
        f"(writable: {', '.join(sorted(TRAJECTORY_KINDS))}, or an Offset of one of them)"
    )
