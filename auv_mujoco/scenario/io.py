"""Scenario files: TOML text <-> a validated :class:`auv_mujoco.scenario.model.Scenario`.

Reading uses the standard library's ``tomllib``; writing uses the small TOML writer at the end of this module
(only the types a scenario needs: strings, booleans, integers, finite floats, arrays, tables and arrays of
tables). Every key, type and default comes from the dataclasses themselves (``Scenario``, ``SimulationSpec``,
``VehicleParams``, ``GaussMarkovParams``, ``CurrentParams``, ``Gains``, ``NeuralConfig``, the trajectory
classes...), so the loader, the writer and :func:`reference_table` cannot drift from them.

Every problem is reported as a :class:`ConfigError` with one line ``"<file>: <key.path>: <what is wrong>"``,
e.g. ``paper.toml: controller.gains.k1: must be > 0 on every axis, got (5, -1, 5)``; list entries are
indexed from 0 (``followers[1].eta0``).

Shape of a file (see :func:`reference_table` for every key)::

    name = "paper"
    [simulation] [vehicle] [disturbance] [current] [logging] [metrics] [checks]
    [[followers]]  name, eta0, nu0, vehicle = {overrides of [vehicle]}, disturbance = {overrides}
    [paths.<name>] kind = "line" | "circle" | "sine" | "spline" + that kind's parameters
    [[leaders]]    name + EITHER kind + parameters (its own path)
                          OR path = "<name>", offset = [dx, dy]
                             (+ offset_end, morph_start_s, morph_duration_s, heading)
    [network]      edges = ["F1 <- L1", ["F2", "F1", 0.5], ...]
    [controller]   kind, nominal_mass_scale, [controller.gains], [controller.neural]
    [agent]        followers, mode, action_limit, ... and [agent.reward] (only the learning environment,
                   auv_mujoco.envs.containment, reads them)
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import numbers
import re
import tomllib
import types
import typing
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from controllers.gains import ACTIVATIONS, GainError, Gains, NeuralConfig

from auv_mujoco.world.currents import CurrentParams
from auv_mujoco.world.disturbances import GaussMarkovParams
from auv_mujoco.errors import ConfigError
from auv_mujoco.world.graph import build_graph
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.resources import find_shipped, shipped
from auv_mujoco.scenario import limits
from auv_mujoco.validation import Issue as _Issue
from auv_mujoco.validation import as_string as _str
from auv_mujoco.validation import as_table as _table
from auv_mujoco.validation import check_unknown_keys as _unknown_keys
from auv_mujoco.validation import describe as _what
from auv_mujoco.validation import is_number as _is_num
from auv_mujoco.validation import join_key as _join
from auv_mujoco.validation import key_part as _key
from auv_mujoco.validation import one_line as _one_line
from auv_mujoco.validation import toml_string as _toml_str
from auv_mujoco.scenario.model import (
    AGENT_MODES,
    CHECK_KEYS,
    OUT_OF_BOUNDS_POLICIES,
    AgentSpec,
    CONTROLLER_KINDS,
    ControllerSpec,
    FollowerSpec,
    LeaderSpec,
    LoggingSpec,
    MetricsSpec,
    RewardSpec,
    Scenario,
    SimulationSpec,
)
from auv_mujoco.plant.scene import INTEGRATORS, check_name
from auv_mujoco.world.leaders import TRAJECTORY_KINDS, Offset, Trajectory

__all__ = [
    "dump_scenario",
    "load_scenario",
    "loads_scenario",
    "parse_scenario",
    "reference_table",
    "shipped_scenarios",
    "toml_dumps",
    "toml_value",
]

TOP_KEYS = (
    "name",
    "description",
    "simulation",
    "vehicle",
    "disturbance",
    "current",
    "followers",
    "paths",
    "leaders",
    "network",
    "controller",
    "logging",
    "metrics",
    "checks",
    "agent",
)
FOLLOWER_KEYS = ("name", "eta0", "nu0", "vehicle", "disturbance")
SHARED_LEADER_KEYS = ("name", "path", "offset", "offset_end", "morph_start_s", "morph_duration_s", "heading")
"""Keys of a leader on a shared path; they map onto :class:`Offset` (offset -> offset_body, offset_end ->
offset_end_body, the others by name)."""
_OFFSET_KEYS = {"offset_body": "offset", "offset_end_body": "offset_end"}
CONTROLLER_KEYS = ("kind", "nominal_mass_scale", "gains", "neural")
NETWORK_KEYS = ("edges",)


# ---------------------------------------------------------------------------------------------- public API
def shipped_scenarios() -> list[str]:
    """Names of the shipped scenarios (``scenarios/*.toml``), sorted."""
    return shipped("scenarios")


def load_scenario(source: str | Path) -> Scenario:
    """Load and validate a scenario.

    Args:
        source: a path to a ``.toml`` file, or the name of a shipped scenario (``scenarios/<name>.toml``).

    Raises:
        ConfigError: one line naming the file, the key and the problem; also for a missing file.
    """
    path, label = find_shipped(source, "scenarios", "scenario")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(_one_line(f"{label}: cannot read the file: {exc}")) from None
    return dataclasses.replace(loads_scenario(text, source=label), source=str(path))


def loads_scenario(text: str, *, source: str = "<string>") -> Scenario:
    """Parse TOML text and validate it (``source`` names it in error messages)."""
    try:
        data = limits.parse_toml(text, source)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)\s*$", msg)
        if m:
            where, what = f"line {m[1]}, column {m[2]}", msg[: m.start()]
        else:
            m = re.search(r"\s*\(at end of document\)\s*$", msg)
            where, what = ("end of file", msg[: m.start()]) if m else ("", msg)
        where = f" {where}:" if where else ""
        raise ConfigError(_one_line(f"{source}:{where} TOML syntax error: {what}")) from None
    return parse_scenario(data, source=source)


def parse_scenario(data: Mapping[str, Any], *, source: str = "<string>") -> Scenario:
    """Validate a scenario given as the dict ``tomllib`` returns (``source`` names it in error messages)."""
    limits.check_document(data, source)  # depth, sizes, magnitudes, control characters (exit 2)
    try:
        return _parse(data, source)
    except _Issue as issue:
        where = f"{issue.path}: " if issue.path else ""
        raise ConfigError(_one_line(f"{source}: {where}{issue.what}")) from None


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario (every default written out) as TOML; ``loads_scenario`` reads it back.

    [vehicle] and [disturbance] hold the parameters most followers share; a follower whose parameters differ
    gets only the differing keys as overrides. Leaders on an :class:`Offset` of a common base path share a
    [paths.<name>] table (named after the leader table's ``path`` when known, else ``base``, ``base2``...).
    """
    s = scenario
    doc: dict[str, Any] = {"name": s.name, "description": s.description}
    doc["simulation"] = _dc_table(s.simulation)
    vbase = _most_common([f.vehicle for f in s.followers], VehicleParams())
    dbase = _most_common([f.disturbance for f in s.followers], GaussMarkovParams())
    doc["vehicle"] = _dc_table(vbase)
    doc["disturbance"] = _dc_table(dbase)
    doc["current"] = _dc_table(s.current)
    followers = []
    for f in s.followers:
        entry: dict[str, Any] = {"name": f.name, "eta0": _plain(f.eta0), "nu0": _plain(f.nu0)}
        for key, value, base in (("vehicle", f.vehicle, vbase), ("disturbance", f.disturbance, dbase)):
            full, ref = _dc_table(value), _dc_table(base)
            diff = {k: v for k, v in full.items() if ref.get(k) != v}
            if diff:
                entry[key] = diff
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
                name = hint if isinstance(hint, str) and _valid_name(hint) and hint not in used else None
                name = name or _fresh_name("base", used)
                paths.append((name, traj.base, _path_table(traj.base, ld.name)))
            entry = {"name": ld.name, "path": name, "offset": _plain(traj.offset_body)}
            if traj.offset_end_body is not None:
                entry["offset_end"] = _plain(traj.offset_end_body)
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
    doc["network"] = {"edges": edges}
    c = s.controller
    doc["controller"] = {
        "kind": c.kind,
        "nominal_mass_scale": _plain(c.nominal_mass_scale),
        "gains": _dc_table(c.gains),
        "neural": _dc_table(c.neural),
    }
    doc["logging"] = _dc_table(s.logging)
    doc["metrics"] = _dc_table(s.metrics)
    if s.checks:
        doc["checks"] = {k: float(v) for k, v in s.checks.items()}
    if s.agent != AgentSpec():  # only the learning environment reads it: written only when set
        agent = {k: v for k, v in _dc_table(s.agent).items() if k != "reward"}
        agent["reward"] = _dc_table(s.agent.reward)
        doc["agent"] = agent
    return toml_dumps(doc)


# ---------------------------------------------------------------------------------------------- errors
def _choice(value: Any, known: typing.Sequence[str], path: str, what: str) -> str:
    if not isinstance(value, str):
        raise _Issue(path, f"expected a string (one of {', '.join(known)}), got {_what(value)}")
    if value not in known:
        close = difflib.get_close_matches(value, list(known), n=1, cutoff=0.6)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise _Issue(path, f"unknown {what} {value!r} ({hint}known: {', '.join(known)})")
    return value


def _relocate(
    msg: str,
    path: str,
    names: typing.Iterable[str],
    strip: typing.Sequence[str] = (),
    rename: Mapping[str, str] | None = None,
) -> _Issue:
    """Turn a dataclass's own message ("gains.k1: ...", "sine: period_s must ...") into an issue at path."""
    msg = _one_line(msg)
    for prefix in strip:
        if msg.startswith(prefix):
            msg = msg[len(prefix) :]
            break
    m = re.match(r"^([A-Za-z_]\w*)((?:\[[^\]]*\])*)(?::\s*|\s+(?=must\b))(.*)$", msg)
    if m and m.group(1) in set(names):
        key = (rename or {}).get(m.group(1), m.group(1))
        return _Issue(_join(path, key) + m.group(2), m.group(3))
    return _Issue(path, msg)


def _construct(
    cls: type,
    kwargs: dict[str, Any],
    path: str,
    strip: typing.Sequence[str] = (),
    rename: Mapping[str, str] | None = None,
) -> Any:
    """cls(**kwargs), its own ConfigError/GainError moved to the key path."""
    try:
        return cls(**kwargs)
    except (ConfigError, GainError) as exc:
        raise _relocate(str(exc), path, _fields(cls), strip, rename) from None


# ---------------------------------------------------------------------------------------------- coercion
@dataclasses.dataclass(frozen=True)
class _Field:
    name: str
    kind: str  # float, int, bool, str, vec, points, floats, object
    n: int = 0
    optional: bool = False
    required: bool = False
    default: Any = None
    choices: tuple[str, ...] = ()


_CHOICES: dict[tuple[type, str], tuple[str, ...]] = {
    (SimulationSpec, "integrator"): tuple(INTEGRATORS),
    (NeuralConfig, "activation"): tuple(ACTIVATIONS),
    (AgentSpec, "mode"): AGENT_MODES,
    (AgentSpec, "out_of_bounds"): OUT_OF_BOUNDS_POLICIES,
    (RewardSpec, "average_over"): ("agent", "all"),
}
_LABELS = {
    "eta0": "[x, y, psi]",
    "nu0": "[u, v, r]",
    "offset": "[dx, dy]",
    "offset_end": "[dx, dy]",
    "offset_body": "[dx, dy]",
    "offset_end_body": "[dx, dy]",
    "velocity": "[vx, vy]",
    "action_limit": "[surge N, sway N, yaw N m]",
}


def _labels(name: str, n: int) -> str:
    return _LABELS.get(name, {2: "[x, y]", 3: "[u, v, r]"}.get(n, f"of {n}"))


def _hint_kind(hint: Any) -> tuple[str, int, bool]:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union) and type(None) in args:
        inner = [a for a in args if a is not type(None)]
        kind, n, _ = _hint_kind(inner[0]) if len(inner) == 1 else ("object", 0, False)
        return kind, n, True
    simple = {float: "float", int: "int", bool: "bool", str: "str"}
    if hint in simple:
        return simple[hint], 0, False
    if origin is tuple and args and all(a is float for a in args):
        return "vec", len(args), False
    if hint is np.ndarray:
        return "array", 0, False
    return "object", 0, False


@functools.cache
def _fields(cls: type) -> dict[str, _Field]:
    """The init fields of a dataclass, with the kind of value each takes and its default."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        kind, n, optional = _hint_kind(hints[f.name])
        if kind == "array":
            kind = "points" if f.name == "waypoints" else "floats"
        if f.default is not dataclasses.MISSING:
            default, required = f.default, False
        elif f.default_factory is not dataclasses.MISSING:
            default, required = f.default_factory(), False
        else:
            default, required = None, True
        out[f.name] = _Field(f.name, kind, n, optional, required, default, _CHOICES.get((cls, f.name), ()))
    return out


def _float(v: Any, path: str) -> float:
    if not _is_num(v):
        raise _Issue(path, f"expected a number, got {_what(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise _Issue(path, f"must be a finite number, got {x!r}")
    return x


def _int(v: Any, path: str) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise _Issue(path, f"expected an integer, got {_what(v)}")
    return int(v)


def _vec(v: Any, path: str, n: int, labels: str) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)):
        raise _Issue(path, f"expected {n} numbers {labels}, got {_what(v)}")
    if len(v) != n:
        raise _Issue(path, f"expected {n} numbers {labels}, got {len(v)}")
    return tuple(_float(x, f"{path}[{i}]") for i, x in enumerate(v))


def _coerce(v: Any, f: _Field, path: str) -> Any:
    if f.kind == "float":
        return _float(v, path)
    if f.kind == "int":
        return _int(v, path)
    if f.kind == "bool":
        if not isinstance(v, (bool, np.bool_)):
            raise _Issue(path, f"expected true or false, got {_what(v)}")
        return bool(v)
    if f.kind == "str":
        return _choice(v, f.choices, path, f.name) if f.choices else _str(v, path)
    if f.kind == "vec":
        return _vec(v, path, f.n, _labels(f.name, f.n))
    if f.kind in ("points", "floats"):
        if not isinstance(v, (list, tuple)):
            what = "[x, y] points" if f.kind == "points" else "numbers"
            raise _Issue(path, f"expected an array of {what}, got {_what(v)}")
        if f.kind == "points":
            return tuple(_vec(p, f"{path}[{i}]", 2, "[x, y]") for i, p in enumerate(v))
        return tuple(_float(x, f"{path}[{i}]") for i, x in enumerate(v))
    return v


def _array_of_tables(data: Mapping[str, Any], key: str) -> list[Mapping[str, Any]]:
    if key not in data:
        raise _Issue(key, f"required key missing (at least one [[{key}]] table)")
    v = data[key]
    if isinstance(v, Mapping):
        raise _Issue(key, f"expected an array of tables ([[{key}]]), got a table")
    if not isinstance(v, (list, tuple)):
        raise _Issue(key, f"expected an array of tables ([[{key}]]), got {_what(v)}")
    if not v:
        raise _Issue(key, f"at least one [[{key}]] table is required")
    for i, t in enumerate(v):
        if not isinstance(t, Mapping):
            raise _Issue(f"{key}[{i}]", f"expected a table, got {_what(t)}")
    return list(v)


def _coerce_table(cls: type, table: Mapping[str, Any], path: str) -> dict[str, Any]:
    spec = _fields(cls)
    _unknown_keys(table, list(spec), path)
    return {k: _coerce(v, spec[k], _join(path, k)) for k, v in table.items()}


def _section(cls: type, value: Any, path: str, strip: typing.Sequence[str] = ()) -> Any:
    return _construct(cls, _coerce_table(cls, _table(value, path), path), path, strip)


def _refuse_non_finite(v: Any, path: str) -> None:
    if isinstance(v, Mapping):
        for k, x in v.items():
            _refuse_non_finite(x, _join(path, k))
    elif isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            _refuse_non_finite(x, f"{path}[{i}]")
    elif _is_num(v) and not math.isfinite(float(v)):
        raise _Issue(path, f"must be a finite number, got {float(v)!r}")


def _valid_name(name: str) -> bool:
    try:
        check_name(name, "x")
    except ConfigError:
        return False
    return True


def _name(table: Mapping[str, Any], path: str, seen: dict[str, str]) -> str:
    if "name" not in table:
        raise _Issue(_join(path, "name"), "required key missing")
    name = _str(table["name"], _join(path, "name"))
    if not _valid_name(name):
        raise _Issue(
            _join(path, "name"),
            f"{name!r} is not a valid name: it must start with a letter and use only letters, digits, "
            "'_' or '-'",
        )
    if name in seen:
        raise _Issue(_join(path, "name"), f"duplicate name {name!r} (already used by {seen[name]})")
    seen[name] = path
    return name


# ---------------------------------------------------------------------------------------------- parsing
def _parse(data: Mapping[str, Any], source: str) -> Scenario:
    if not isinstance(data, Mapping):
        raise _Issue("", f"expected a table at the top level, got {_what(data)}")
    _refuse_non_finite(data, "")
    _unknown_keys(data, TOP_KEYS, "")
    if "name" not in data:
        raise _Issue("name", "required key missing")
    name = _str(data["name"], "name")
    if not name.strip():
        raise _Issue("name", "must not be empty")
    description = _str(data.get("description", ""), "description")
    simulation = _section(SimulationSpec, data.get("simulation"), "simulation", ("simulation.",))

    vbase = _coerce_table(VehicleParams, _table(data.get("vehicle"), "vehicle"), "vehicle")
    _construct(VehicleParams, vbase, "vehicle")
    dbase = _coerce_table(GaussMarkovParams, _table(data.get("disturbance"), "disturbance"), "disturbance")
    _construct(GaussMarkovParams, dbase, "disturbance", ("disturbance.",))
    current = _section(CurrentParams, data.get("current"), "current", ("current.",))

    seen: dict[str, str] = {}
    followers = tuple(
        _follower(t, f"followers[{i}]", seen, vbase, dbase)
        for i, t in enumerate(_array_of_tables(data, "followers"))
    )
    paths = _paths(data.get("paths"))
    leaders = tuple(
        _leader(t, f"leaders[{i}]", seen, paths) for i, t in enumerate(_array_of_tables(data, "leaders"))
    )
    edges = _network(data.get("network"), [f.name for f in followers], [ld.name for ld in leaders])
    controller = _controller(data.get("controller"))
    logging = _section(LoggingSpec, data.get("logging"), "logging", ("logging.",))
    metrics = _section(MetricsSpec, data.get("metrics"), "metrics", ("metrics.",))
    checks = _checks(data.get("checks"))
    agent = _agent(data.get("agent"), [f.name for f in followers])
    return Scenario(
        name=name,
        followers=followers,
        leaders=leaders,
        edges=edges,
        description=description,
        current=current,
        controller=controller,
        simulation=simulation,
        logging=logging,
        metrics=metrics,
        checks=checks,
        source=source,
        agent=agent,
    )


def _follower(
    t: Mapping[str, Any], path: str, seen: dict[str, str], vbase: dict[str, Any], dbase: dict[str, Any]
) -> FollowerSpec:
    _unknown_keys(t, FOLLOWER_KEYS, path)
    name = _name(t, path, seen)
    if "eta0" not in t:
        raise _Issue(f"{path}.eta0", "required key missing (the initial pose [x, y, psi])")
    eta0 = _vec(t["eta0"], f"{path}.eta0", 3, _labels("eta0", 3))
    nu0 = _vec(t.get("nu0", _fields(FollowerSpec)["nu0"].default), f"{path}.nu0", 3, _labels("nu0", 3))
    vp, dp = f"{path}.vehicle", f"{path}.disturbance"
    vover = _coerce_table(VehicleParams, _table(t.get("vehicle"), vp), vp)
    vehicle = _construct(VehicleParams, {**vbase, **vover}, vp)
    dover = _coerce_table(GaussMarkovParams, _table(t.get("disturbance"), dp), dp)
    disturbance = _construct(GaussMarkovParams, {**dbase, **dover}, dp, ("disturbance.",))
    return FollowerSpec(name=name, eta0=eta0, nu0=nu0, vehicle=vehicle, disturbance=disturbance)


def _own_path(
    t: Mapping[str, Any], path: str, extra_keys: tuple[str, ...]
) -> tuple[Trajectory, dict[str, Any]]:
    """A path given by kind + parameters; returns the trajectory and its resolved table."""
    known = tuple(sorted(TRAJECTORY_KINDS))
    if "kind" not in t:
        raise _Issue(f"{path}.kind", f"required key missing (one of: {', '.join(known)})")
    kind = _choice(t["kind"], known, f"{path}.kind", "trajectory kind")
    cls = TRAJECTORY_KINDS[kind]
    spec = _fields(cls)
    _unknown_keys(t, ("kind", *extra_keys, *spec), path)
    required = [f.name for f in spec.values() if f.required]
    params: dict[str, Any] = {}
    for fname, f in spec.items():
        if fname in t:
            params[fname] = _coerce(t[fname], f, _join(path, fname))
        elif f.required:
            raise _Issue(
                _join(path, fname), f"required key missing (kind {kind!r} needs {', '.join(required)})"
            )
    traj = _construct(cls, params, path, (f"{kind}: ",))
    return traj, {"kind": kind, **{k: _plain(v) for k, v in params.items()}}


def _paths(value: Any) -> dict[str, tuple[Trajectory, dict[str, Any]]]:
    out = {}
    for name, t in _table(value, "paths").items():
        p = _join("paths", name)
        if not _valid_name(str(name)):
            raise _Issue(p, "a path name must start with a letter and use only letters, digits, '_' or '-'")
        out[name] = _own_path(_table(t, p), p, ())
    return out


def _leader(
    t: Mapping[str, Any], path: str, seen: dict[str, str], paths: dict[str, tuple[Trajectory, dict[str, Any]]]
) -> LeaderSpec:
    if "kind" in t and "path" in t:
        raise _Issue(
            path, "give either 'kind' (the leader's own path) or 'path' (a shared [paths.<name>]), not both"
        )
    if "kind" not in t and "path" not in t:
        for k in t:
            close = difflib.get_close_matches(str(k), ["kind", "path"], n=1, cutoff=0.6)
            if close:
                raise _Issue(_join(path, k), f"unknown key (did you mean {close[0]!r}?)")
        raise _Issue(
            f"{path}.kind",
            "required key missing: give 'kind' (the leader's own path) or 'path' (a shared [paths.<name>])",
        )
    if "kind" in t:
        name = _name(t, path, seen)
        traj, table = _own_path(t, path, ("name",))
        return LeaderSpec(name=name, trajectory=traj, table={"name": name, **table})
    _unknown_keys(t, SHARED_LEADER_KEYS, path)
    name = _name(t, path, seen)
    ref = _str(t["path"], f"{path}.path")
    if ref not in paths:
        defined = list(paths)
        close = difflib.get_close_matches(ref, defined, n=1, cutoff=0.6)
        if close:
            hint = f"did you mean {close[0]!r}?"
        elif defined:
            hint = f"defined paths: {', '.join(defined)}"
        else:
            hint = f"no [paths.<name>] table is defined; add [paths.{_key(ref)}]"
        raise _Issue(f"{path}.path", f"unknown path {ref!r} ({hint})")
    base, base_table = paths[ref]
    ospec = _fields(Offset)
    kwargs: dict[str, Any] = {"base": base}
    table: dict[str, Any] = {"name": name, "path": ref}
    for fname, f in ospec.items():
        if fname == "base":
            continue
        key = _OFFSET_KEYS.get(fname, fname)
        kp = f"{path}.{key}"
        if key in t:
            value = _vec(t[key], kp, 2, _labels(key, 2)) if f.kind == "vec" else _coerce(t[key], f, kp)
            kwargs[fname] = value
            table[key] = _plain(value)
        elif f.required:
            raise _Issue(kp, "required key missing (the body-frame offset [dx, dy] from the path, m)")
    traj = _construct(Offset, kwargs, path, ("offset: ",), rename=_OFFSET_KEYS)
    table["base"] = dict(base_table)
    return LeaderSpec(name=name, trajectory=traj, table=table)


def _network(value: Any, followers: list[str], leaders: list[str]) -> tuple[tuple[str, str, float], ...]:
    if value is None:
        raise _Issue(
            "network.edges", 'required key missing (a [network] table with edges = ["F1 <- L1", ...])'
        )
    t = _table(value, "network")
    _unknown_keys(t, NETWORK_KEYS, "network")
    if "edges" not in t:
        raise _Issue("network.edges", 'required key missing (edges = ["F1 <- L1", ...])')
    raw = t["edges"]
    if not isinstance(raw, (list, tuple)):
        raise _Issue("network.edges", f"expected an array of edges like \"F2 <- F1\", got {_what(raw)}")
    nodes = followers + leaders
    out: list[tuple[str, str, float]] = []
    where: dict[tuple[str, str], int] = {}
    for k, e in enumerate(raw):
        q = f"network.edges[{k}]"
        if isinstance(e, str):
            parts = e.split("<-")
            if len(parts) != 2 or not parts[0].strip() or not parts[1].strip():
                raise _Issue(q, f"malformed edge {e!r}: expected 'receiver <- sender', e.g. 'F2 <- F1'")
            r, s, w = parts[0].strip(), parts[1].strip(), 1.0
        elif isinstance(e, (list, tuple)) and len(e) in (2, 3):
            r, s = (_str(x, f"{q}[{j}]") for j, x in enumerate(e[:2]))
            w = _float(e[2], f"{q}[2]") if len(e) == 3 else 1.0
            if w <= 0.0:
                raise _Issue(f"{q}[2]", f"an edge weight must be > 0, got {w!r}")
        else:
            raise _Issue(
                q,
                "expected 'receiver <- sender' or [receiver, sender] / [receiver, sender, weight], "
                f"got {_what(e)}",
            )
        label = f"'{r} <- {s}'"
        for node in (r, s):
            if node not in nodes:
                close = difflib.get_close_matches(node, nodes, n=1, cutoff=0.6)
                hint = f"did you mean {close[0]!r}?" if close else f"nodes: {', '.join(nodes)}"
                raise _Issue(q, f"edge {label} names unknown node {node!r} ({hint})")
        if r == s:
            raise _Issue(q, f"edge {label} is a self-loop")
        if r in leaders:
            raise _Issue(q, f"edge {label} goes into leader {r!r}; leaders receive from nobody")
        if (r, s) in where:
            raise _Issue(q, f"duplicate edge {label} (also network.edges[{where[(r, s)]}])")
        where[(r, s)] = k
        out.append((r, s, w))
    try:
        build_graph(followers, leaders, out)
    except ConfigError as exc:
        msg = str(exc)
        raise _Issue("network.edges", msg[len("graph: ") :] if msg.startswith("graph: ") else msg) from None
    return tuple(out)


def _controller(value: Any) -> ControllerSpec:
    p = "controller"
    t = _table(value, p)
    _unknown_keys(t, CONTROLLER_KEYS, p)
    spec = _fields(ControllerSpec)
    kind = _choice(t.get("kind", spec["kind"].default), CONTROLLER_KINDS, f"{p}.kind", "controller kind")
    sp = f"{p}.nominal_mass_scale"
    scale = _vec(t.get("nominal_mass_scale", spec["nominal_mass_scale"].default), sp, 3, "[u, v, r]")
    if not all(x > 0 for x in scale):
        raise _Issue(sp, f"must be > 0 on every axis, got {list(scale)}")
    gains = _section(Gains, t.get("gains"), f"{p}.gains", ("gains.",))
    neural = _section(NeuralConfig, t.get("neural"), f"{p}.neural", ("neural.",))
    return ControllerSpec(kind=kind, gains=gains, neural=neural, nominal_mass_scale=scale)


def _agent(value: Any, followers: list[str]) -> AgentSpec:
    p = "agent"
    t = _table(value, p)
    spec = _fields(AgentSpec)
    _unknown_keys(t, list(spec), p)
    kwargs: dict[str, Any] = {}
    for k, v in t.items():
        kp = _join(p, k)
        if k == "followers":
            if not isinstance(v, (list, tuple)):
                raise _Issue(kp, f"expected an array of follower names, got {_what(v)}")
            if not v:
                raise _Issue(kp, "give at least one follower (or leave the key out: every follower)")
            names: list[str] = []
            for i, n in enumerate(v):
                n = _str(n, f"{kp}[{i}]")
                if n not in followers:
                    close = difflib.get_close_matches(n, followers, n=1, cutoff=0.6)
                    hint = f"did you mean {close[0]!r}?" if close else f"followers: {', '.join(followers)}"
                    raise _Issue(f"{kp}[{i}]", f"unknown follower {n!r} ({hint})")
                if n in names:
                    raise _Issue(f"{kp}[{i}]", f"follower {n!r} is listed twice")
                names.append(n)
            kwargs[k] = tuple(names)
        elif k == "reward":
            kwargs[k] = _section(RewardSpec, v, f"{p}.reward", ("agent.reward.",))
        else:
            kwargs[k] = _coerce(v, spec[k], kp)
    return _construct(AgentSpec, kwargs, p, ("agent.",))


def _checks(value: Any) -> dict[str, float]:
    t = _table(value, "checks")
    _unknown_keys(t, list(CHECK_KEYS), "checks")
    out = {}
    for k, v in t.items():
        x = _float(v, f"checks.{k}")
        if x < 0:
            raise _Issue(f"checks.{k}", f"a bound must be >= 0, got {x!r}")
        out[k] = x
    return out


# ---------------------------------------------------------------------------------------------- writing
def _plain(v: Any) -> Any:
    """A dataclass value as TOML-ready Python: tuples and arrays become lists, numpy scalars Python ones."""
    if isinstance(v, np.ndarray):
        return _plain(v.tolist())
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        return float(v)
    return v


def _dc_table(obj: Any) -> dict[str, Any]:
    """Every init field of a dataclass instance (None, i.e. "not given", is left out)."""
    return {
        f.name: _plain(getattr(obj, f.name))
        for f in dataclasses.fields(obj)
        if f.init and getattr(obj, f.name) is not None
    }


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
            return {"kind": kind, **_dc_table(traj)}
    raise ConfigError(
        f"leader {leader!r}: a {type(traj).__name__} trajectory has no scenario-file form "
        f"(writable: {', '.join(sorted(TRAJECTORY_KINDS))}, or an Offset of one of them)"
    )


def toml_value(v: Any) -> str:
    """One TOML value (inline): string, boolean, integer, finite float, array or inline table."""
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"cannot write the non-finite number {x!r}")
        return repr(x)  # shortest repr that reads back to the same double; always has '.', 'e'
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        if not v:
            return "{}"
        return "{ " + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write a {type(v).__name__} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], path: tuple[str, ...], lines: list[str]) -> None:
    plain = [(k, v) for k, v in table.items() if not isinstance(v, Mapping) and not _is_table_array(v)]
    nested = [(k, v) for k, v in table.items() if isinstance(v, Mapping) or _is_table_array(v)]
    if path and (plain or not nested):
        lines += ["", "[" + ".".join(_key(k) for k in path) + "]"]
    lines += [f"{_key(k)} = {toml_value(v)}" for k, v in plain]
    for k, v in nested:
        if isinstance(v, Mapping):
            _emit(v, (*path, k), lines)
            continue
        for item in v:  # an array of tables; its own sub-tables are written inline
            lines += ["", "[[" + ".".join(_key(x) for x in (*path, k)) + "]]"]
            lines += [f"{_key(kk)} = {toml_value(vv)}" for kk, vv in item.items()]


def toml_dumps(doc: Mapping[str, Any]) -> str:
    """Write a document of plain Python values (str, bool, int, finite float, list, dict) as TOML.

    Tables become ``[a.b]`` sections, lists of tables ``[[a]]`` sections (their nested tables inline); the
    text reads back with ``tomllib`` to an equal document.
    """
    lines: list[str] = []
    _emit(doc, (), lines)
    return "\n".join(lines).strip("\n") + "\n"


# ---------------------------------------------------------------------------------------------- reference
_DOC: dict[str, dict[str, str]] = {
    "scenario": {
        "name": "Name of the scenario (used for the run folder and in reports).",
        "description": "Free text.",
    },
    "simulation": {
        "duration_s": "Simulated duration, s.",
        "timestep_s": "MuJoCo physics timestep, s.",
        "control_period_s": "Control period, s; a whole multiple of `timestep_s` (thrust and disturbances "
        "are held over it).",
        "integrator": "MuJoCo integrator (RK4 is fourth order with the force evaluated at every stage).",
        "seed": "Seed of every random stream (disturbances, current), integer >= 0.",
    },
    "vehicle": {
        "m11_kg": "Surge mass m11 of M = diag(m11, m22, m33), kg.",
        "m22_kg": "Sway mass m22, kg.",
        "m33_kgm2": "Yaw inertia m33, kg m^2.",
        "d_lin": "Linear damping [surge, sway, yaw]: N s/m, N s/m, N m s/rad; "
        "D(nu) = diag(d_lin + d_quad |nu|).",
        "d_quad": "Quadratic damping [surge, sway, yaw]: N s^2/m^2, N s^2/m^2, N m s^2/rad^2.",
        "rigid_mass_kg": "Rigid-body mass (the rest of m11, m22 is added mass; matters only with a current), "
        "kg, <= m11_kg and m22_kg.",
        "rigid_inertia_kgm2": "Rigid-body yaw inertia, kg m^2, <= m33_kgm2.",
    },
    "disturbance": {
        "mean": "Stationary mean of the Gauss-Markov disturbance tau_w [u, v, r]: N, N, N m.",
        "sigma": "Stationary standard deviation [u, v, r] (0 switches an axis off).",
        "gamma_w": "Inverse correlation time [u, v, r], 1/s, > 0.",
        "enabled": "false: no disturbance (tau_w = 0).",
    },
    "current": {
        "speed_mps": "Mean speed of the uniform world-frame current, m/s (0: no current).",
        "direction_rad": "Mean direction the water flows towards, from north towards east, rad.",
        "speed_sigma_mps": "Stationary standard deviation of the speed (Gauss-Markov), m/s; 0: constant.",
        "direction_sigma_rad": "Stationary standard deviation of the direction, rad; 0: constant.",
        "gamma_speed": "Inverse correlation time of the speed, 1/s.",
        "gamma_direction": "Inverse correlation time of the direction, 1/s.",
    },
    "followers": {
        "name": "Follower name (a letter, then letters, digits, '_' or '-'); unique among all vehicles.",
        "eta0": "Initial pose [x north m, y east m, psi rad].",
        "nu0": "Initial body velocity [u m/s, v m/s, r rad/s].",
        "vehicle": "Inline table overriding keys of [vehicle] for this follower.",
        "disturbance": "Inline table overriding keys of [disturbance] for this follower.",
    },
    "line": {
        "start": "Position [x, y] at t = 0, m.",
        "velocity": "Constant velocity [vx, vy], m/s.",
        "heading": "Fixed yaw, rad; absent: the path heading.",
    },
    "circle": {
        "center": "Centre [x, y], m.",
        "radius_m": "Radius, m, > 0.",
        "angular_rate_rad_s": "Angular rate w, rad/s (> 0 turns from north towards east).",
        "phase_rad": "Polar angle of the position at t = 0, rad.",
        "heading": "Fixed yaw, rad; absent: the path heading.",
    },
    "sine": {
        "start": "Position [x, y] at t = 0, m.",
        "velocity": "Along-track velocity [vx, vy], m/s, non-zero.",
        "amplitude_m": "Lateral amplitude, m (negative flips the side).",
        "period_s": "Period of the lateral oscillation, s, > 0.",
        "heading": "Fixed yaw, rad; absent: the path heading.",
    },
    "spline": {
        "waypoints": "Positions [[x, y], ...] passed in turn, m (at least 2); a natural C2 cubic spline, "
        "continued as a straight line outside its time span.",
        "times_s": "Strictly increasing times at which the waypoints are passed, s (one per waypoint).",
        "heading": "Fixed yaw, rad; absent: the path heading.",
    },
    "leaders": {
        "name": "Leader name (like a follower name); unique among all vehicles.",
        "kind": "The leader's own path: line, circle, sine or spline, with that kind's keys in the same "
        "table.",
        "path": "Instead of `kind`: the name of a shared [paths.<name>] table.",
        "offset_body": "Body-frame offset [dx forward, dy starboard] from the shared path, m; the formation "
        "turns with the path.",
        "offset_end_body": "Morph the offset smoothly (quintic smoothstep, C2) to this one, m.",
        "morph_start_s": "When the morph starts, s.",
        "morph_duration_s": "How long the morph lasts, s (> 0 with `offset_end`).",
        "heading": "Fixed yaw, rad; absent: the shared path's yaw.",
    },
    "network": {
        "edges": 'Communication edges "receiver <- sender" (weight 1), or [receiver, sender, weight] with a '
        "weight > 0. Every follower needs a directed path from a leader (Assumption 1); leaders receive "
        "from nobody.",
    },
    "controller": {
        "kind": "Containment law: pndsc (predictor-based neural DSC, eqs. 58-65) or ndsc (the baseline).",
        "nominal_mass_scale": "The controller's nominal mass is scale * diag(M) of each follower (1: exact).",
        "gains": "The [controller.gains] table.",
        "neural": "The [controller.neural] table.",
    },
    "gains": {
        "k1": "Kinematic gain of eq. (60') [u, v, r], 1/s.",
        "k2": "Velocity-error gain of eq. (63) [u, v, r]: N s/m, N s/m, N m s/rad.",
        "kappa": "Extra predictor damping of eq. (64) [u, v, r], units of k2.",
        "Gamma": "Adaptation gain of the weight update (eq. 65).",
        "k_W": "Leakage (sigma-modification) of the weight update; Gamma * k_W is the decay rate, 1/s "
        "(>= 0).",
        "gamma_s": "Time constant of the first-order command filter of eq. (61), s.",
    },
    "neural": {
        "n_hidden": "Number of hidden neurons s.",
        "activation": "Hidden-layer kind.",
        "sigmoid_a": "Slope a of the sigmoid 1/(1 + exp(-a x)).",
        "bias": "Constant b, first entry of phi.",
        "t_d_s": "Delay of the nu(t - t_d) input, s (rounded to whole control periods).",
        "nu_scale": "Divisors of (u, v, r) in the network input: m/s, m/s, rad/s.",
        "tau_scale": "Divisors of (tau_u, tau_v, tau_r) in the network input: N, N, N m.",
        "weight_scale": "Standard deviation of the fixed random hidden-layer input weights.",
        "rbf_width": "Width of the Gaussian units (rbf), in scaled input units.",
        "seed": "Seed of the fixed random hidden layer.",
    },
    "logging": {
        "every": "Keep one control step in `every` in trajectory.npz (1: all, so the run can be "
        "re-simulated).",
        "rerun_rate_hz": "Rate of the Rerun recording, in simulated time, Hz.",
    },
    "agent": {
        "followers": "Names of the followers a learning agent drives; absent: every follower. The others "
        "keep the [controller] law.",
        "mode": "direct: the action is the follower's body-frame thrust; residual: it is added to the "
        "law's command.",
        "action_limit": "Action bound |a| <= limit per axis [surge N, sway N, yaw N m], > 0.",
        "out_of_bounds": "An action beyond the limits: error (refused with a message) or clip (clipped); "
        "a non-finite action is always refused.",
        "observe_target": "true: each agent follower also observes its containment target phi_d (eq. 8).",
        "action_period_s": "How long an action is held, s; a whole multiple of `control_period_s` that "
        "divides `duration_s`; absent: one control period.",
        "terminate_distance_m": "End the episode (discount 0) once a rewarded follower is farther than "
        "this from the leaders' hull, m; absent: never.",
    },
    "reward": {
        "hull_distance": "Weight of the mean distance to the leaders' convex hull, 1/m.",
        "target_error": "Weight of the mean planar distance to the containment target phi_d, 1/m.",
        "effort": "Weight of the mean squared applied thrust ||tau / action_limit||^2 (dimensionless).",
        "termination": "Penalty when the episode is terminated (divergence or `terminate_distance_m`).",
        "average_over": "Whose errors enter the means: agent (the agent's followers) or all (the fleet).",
    },
    "metrics": {
        "settle_fraction": "Settled once ||z1|| stays below settle_fraction * ||z1(0)|| for the rest of "
        "the run.",
        "transient_s": "Window [0, transient_s] over which transient learning is measured, s.",
    },
}


def _attribute_docs(cls: type) -> dict[str, str]:
    """Fallback meanings from a Google-style "Attributes:" section of the class docstring."""
    out: dict[str, str] = {}
    doc = cls.__doc__ or ""
    if "Attributes:" not in doc:
        return out
    for line in doc.split("Attributes:", 1)[1].splitlines():
        m = re.match(r"^\s+([\w, ]+):\s+(.*)$", line)
        if m:
            for name in m.group(1).split(","):
                out.setdefault(name.strip(), m.group(2).strip())
    return out


def _type_text(f: _Field, key: str) -> str:
    if f.choices:
        text = "string: " + " \\| ".join(f"`{toml_value(c)}`" for c in f.choices)
    else:
        text = {
            "float": "number",
            "int": "integer",
            "bool": "boolean",
            "str": "string",
            "vec": f"{f.n} numbers {_labels(key, f.n)}",
            "points": "array of [x, y]",
            "floats": "array of numbers",
        }.get(f.kind, "table")
    return text


def _default_text(f: _Field) -> str:
    if f.required:
        return "required"
    if f.default is None:
        return "absent"
    return f"`{toml_value(_plain(f.default))}`"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _row(key: str, type_text: str, default: str, meaning: str) -> str:
    return f"| `{key}` | {type_text} | {default} | {_cell(meaning)} |"


def _rows(
    cls: type, section: str, *, rename: Mapping[str, str] | None = None, skip: tuple[str, ...] = ()
) -> list[str]:
    docs, fallback = _DOC.get(section, {}), _attribute_docs(cls)
    rows = []
    for name, f in _fields(cls).items():
        if name in skip:
            continue
        key = (rename or {}).get(name, name)
        meaning = docs.get(name) or docs.get(key) or fallback.get(name, "")
        rows.append(_row(key, _type_text(f, key), _default_text(f), meaning))
    return rows


_HEAD = ["| key | type | default | meaning |", "|---|---|---|---|"]


def reference_table() -> str:
    """Markdown reference of every scenario-file key: type, default and meaning.

    Keys, types and defaults are read from the dataclasses, so this cannot drift from what the loader accepts.
    """
    out: list[str] = []

    def section(title: str, intro: str, rows: list[str]) -> None:
        out.extend([f"#### {title}", "", intro, "", *_HEAD, *rows, ""])

    sc = _fields(Scenario)
    top = [_row(k, "string", _default_text(sc[k]), _DOC["scenario"][k]) for k in ("name", "description")]
    section(
        "Top level",
        "Required: `name`, at least one `[[followers]]`, at least one `[[leaders]]` and `[network]` `edges`. "
        "Every other table is optional; a missing key takes the default below. Unknown keys are errors.",
        top,
    )
    section("`[simulation]`", "Time settings.", _rows(SimulationSpec, "simulation"))
    section(
        "`[vehicle]`",
        "True plant parameters (Table 1) of every follower; a follower's `vehicle = { ... }` overrides "
        "single keys. The table must be valid on its own.",
        _rows(VehicleParams, "vehicle"),
    )
    section(
        "`[disturbance]`",
        "Gauss-Markov disturbance of every follower; a follower's `disturbance = { ... }` overrides "
        "single keys. The table must be valid on its own.",
        _rows(GaussMarkovParams, "disturbance"),
    )
    section("`[current]`", "Ocean current acting on every follower.", _rows(CurrentParams, "current"))
    fol = _fields(FollowerSpec)
    frows = []
    for name, f in fol.items():
        if name in ("vehicle", "disturbance"):
            frows.append(_row(name, "inline table", f"`{{}}` (the [{name}] table)", _DOC["followers"][name]))
        else:
            frows.append(_row(name, _type_text(f, name), _default_text(f), _DOC["followers"][name]))
    section("`[[followers]]`", "One table per follower AUV (at least one).", frows)
    for kind in sorted(TRAJECTORY_KINDS):
        section(
            f'Path kind `"{kind}"`',
            f'In a `[paths.<name>]` table or a leader\'s own path, with `kind = "{kind}"`.',
            _rows(TRAJECTORY_KINDS[kind], kind),
        )
    lrows = [
        f"| `name` | string | required | {_cell(_DOC['leaders']['name'])} |",
        f"| `kind` | string | required unless `path` | {_cell(_DOC['leaders']['kind'])} |",
        f"| `path` | string | required unless `kind` | {_cell(_DOC['leaders']['path'])} |",
        *(
            r.replace("| required |", "| required with `path` |")
            for r in _rows(Offset, "leaders", rename=_OFFSET_KEYS, skip=("base",))
        ),
    ]
    section(
        "`[[leaders]]`",
        "One table per leader (at least one): EITHER its own path (`kind` plus that kind's keys) OR a shared "
        "path `path = \"<name>\"` of `[paths.<name>]` with a body-frame `offset` (the keys below `path`).",
        lrows,
    )
    section(
        "`[network]`",
        "The communication graph.",
        [f"| `edges` | array | required | {_cell(_DOC['network']['edges'])} |"],
    )
    cspec = _fields(ControllerSpec)
    crows = []
    for name, f in cspec.items():
        if name in ("gains", "neural"):
            continue
        if name == "kind":
            t = "string: " + " \\| ".join(f"`{toml_value(k)}`" for k in CONTROLLER_KINDS)
        else:
            t = _type_text(f, name)
        crows.append(f"| `{name}` | {t} | {_default_text(f)} | {_cell(_DOC['controller'][name])} |")
    section("`[controller]`", "The containment law every follower runs.", crows)
    section(
        "`[controller.gains]`", "Gains of eqs. (58)-(65) (paper Section 5 values).", _rows(Gains, "gains")
    )
    section(
        "`[controller.neural]`",
        "The single-hidden-layer network (reconstructed defaults: the paper gives none).",
        _rows(NeuralConfig, "neural"),
    )
    arows = []
    for name, f in _fields(AgentSpec).items():
        if name == "reward":
            continue
        if name == "followers":
            arows.append(_row(name, "array of strings", "absent", _DOC["agent"][name]))
        else:
            arows.append(_row(name, _type_text(f, name), _default_text(f), _DOC["agent"][name]))
    section(
        "`[agent]`",
        "The learning environment (`auv_mujoco.envs.containment`): which followers an agent drives and how. `run` "
        "ignores this table.",
        arows,
    )
    section(
        "`[agent.reward]`",
        "reward = -(hull_distance * mean d_hull + target_error * mean e_target + effort * mean "
        "||tau / action_limit||^2) - termination * [terminated]; every weight finite and >= 0.",
        _rows(RewardSpec, "reward"),
    )
    section("`[logging]`", "What is recorded.", _rows(LoggingSpec, "logging"))
    section("`[metrics]`", "How the summary metrics are defined.", _rows(MetricsSpec, "metrics"))
    section(
        "`[checks]`",
        "Pass/fail bounds on the run's metrics; each key is optional (absent: not checked), a finite "
        "number >= 0.",
        [f"| `{k}` | number | absent | {_cell(v)} |" for k, v in CHECK_KEYS.items()],
    )
    return "\n".join(out).rstrip("\n") + "\n"
