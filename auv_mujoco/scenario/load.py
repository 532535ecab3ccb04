"""Scenario files: TOML text (or the dict ``tomllib`` makes of it) -> a validated
:class:`auv_mujoco.scenario.model.Scenario`.

Every key, type and default comes from the dataclasses themselves (``Scenario``, ``SimulationSpec``,
``VehicleParams``, ``DisturbanceParams``, ``CurrentParams``, ``Gains``, ``NeuralConfig``, the trajectory
classes...) through :mod:`auv_mujoco.scenario.fields`, so the loader, the writer
(:mod:`auv_mujoco.scenario.write`) and the reference (:mod:`auv_mujoco.scenario.reference`) cannot drift.

Every document, from a file, a string, a dict or a sweep, is validated by one function,
:func:`validate_document`; every problem is reported as a :class:`ConfigError` with one line
``"<file>: <key.path>: <what is wrong>"``, e.g. ``paper.toml: controller.gains.k1: must be > 0 on every axis,
got (5, -1, 5)``; list entries are indexed from 0 (``followers[1].eta0``).

Shape of a file (see docs/scenario-reference.md for every key)::

    name = "paper"
    [simulation] [physics] [vehicle] [disturbance] [current] [logging] [metrics] [checks]
    [[followers]]  name, eta0, nu0, vehicle = {overrides of [vehicle]}, disturbance = {overrides}
    [paths.<name>] kind = "line" | "circle" | "sine" | "spline" + that kind's parameters
    [[leaders]]    name + EITHER kind + parameters (its own path)
                          OR path = "<name>", offset = [dx, dy]
                             (+ offset_end, morph_start_s, morph_duration_s, heading)
    [network]      edges = ["F1 <- L1", ["F2", "F1", 0.5], ...]
    [controller]   kind, nominal_mass_scale, [controller.gains], [controller.neural], [controller.initial]
    [agent]        followers, mode, action_limit, ... and [agent.reward] (only the learning environment,
                   auv_mujoco.envs.containment, reads them)
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import re
import tomllib
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.frames import DOF
from auv_mujoco.plant.contacts import PhysicsSpec
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.scene import check_name
from auv_mujoco.plant.thrusters import ThrusterParams
from auv_mujoco.resources import find_shipped, shipped
from auv_mujoco.scenario import limits
from auv_mujoco.scenario.fields import FieldSpec, field_specs, file_keys, labels, number_problem, plain
from auv_mujoco.scenario.model import (
    CHECK_KEYS,
    TOP_TABLES,
    AgentSpec,
    ControllerSpec,
    FollowerSpec,
    LeaderSpec,
    LoggingSpec,
    MetricsSpec,
    RewardSpec,
    Scenario,
    SimulationSpec,
)
from auv_mujoco.validation import Issue
from auv_mujoco.validation import as_string as _str
from auv_mujoco.validation import as_table as _table
from auv_mujoco.validation import check_unknown_keys as _unknown_keys
from auv_mujoco.validation import describe as _what
from auv_mujoco.validation import is_number as _is_num
from auv_mujoco.validation import join_key as _join
from auv_mujoco.validation import key_part as _key
from auv_mujoco.validation import one_line as _one_line
from auv_mujoco.world.connectivity import unreachable
from auv_mujoco.world.currents import CurrentParams, is_user_kind, make_current
from auv_mujoco.world.currents import kind_keys as current_kind_keys
from auv_mujoco.world.disturbance_kinds import KINDS as DISTURBANCE_KINDS
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.graph import build_graph
from auv_mujoco.world.leaders import TRAJECTORY_KINDS, Offset, Trajectory
from auv_mujoco.world.network_params import (
    ChannelParams,
    LinkParams,
    NetworkEvent,
    NetworkSpec,
    TopologySpec,
)
from controllers.dsc_law import DSCLaw
from controllers.gains import GainError, Gains, InitialState, NeuralConfig
from controllers.interface import LawError
from controllers.registry import is_file_kind, make_params, normalise_kind, resolve
from controllers.safety import SafetyParams

__all__ = [
    "load_scenario",
    "loads_scenario",
    "parse_scenario",
    "shipped_scenarios",
    "validate_document",
]

TOP_KEYS = tuple(dict.fromkeys((*file_keys(Scenario), *TOP_TABLES)))
"""The top-level keys: the Scenario fields read from the top level, then the tables that are not one."""
FOLLOWER_KEYS = file_keys(FollowerSpec)
SHARED_LEADER_KEYS = ("name", *file_keys(Offset))
"""Keys of a leader on a shared path: its name and the keys of :class:`Offset` (``path`` is its base)."""
OFFSET_KEYS = {name: f.key for name, f in field_specs(Offset).items() if f.key not in (None, name)}
"""The Offset fields read from a key of another name (offset_body -> offset, ...)."""
CONTROLLER_KEYS = file_keys(ControllerSpec)
NETWORK_KEYS = ("edges", *file_keys(NetworkSpec))
"""[network]: the edges in force from t = 0 (Scenario.edges), then the channel's keys."""
LINK_KEYS = file_keys(LinkParams)
EVENT_KEYS = file_keys(NetworkEvent)
TOPOLOGY_KEYS = file_keys(TopologySpec)


# ---------------------------------------------------------------------------------------------- public API
def shipped_scenarios() -> list[str]:
    """Names of the shipped scenarios (``scenarios/*.toml``), sorted."""
    return shipped("scenarios")


def load_scenario(source: str | Path, *, controller: str | None = None) -> Scenario:
    """Load and validate a scenario.

    Args:
        source: a path to a ``.toml`` file, or the name of a shipped scenario (``scenarios/<name>.toml``).
        controller: a law that replaces every ``controller.kind`` of the file before anything is resolved
            (``--controller``; see :func:`with_controller`), so the file's own laws are never loaded.

    Raises:
        ConfigError: one line naming the file, the key and the problem; also for a missing file.
    """
    path, label = find_shipped(source, "scenarios", "scenario")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(_one_line(f"{label}: cannot read the file: {exc}")) from None
    return dataclasses.replace(loads_scenario(text, source=label, base_dir=Path(path).parent, controller=controller),
                               source=str(path))


def loads_scenario(text: str, *, source: str = "<string>", base_dir: Path | None = None,
                   controller: str | None = None) -> Scenario:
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
    return parse_scenario(data, source=source, base_dir=base_dir, controller=controller)


def parse_scenario(data: Mapping[str, Any], *, source: str = "<string>", base_dir: Path | None = None,
                   controller: str | None = None) -> Scenario:
    """Validate a scenario given as the dict ``tomllib`` returns (``source`` names it in error messages);
    ``controller``: see :func:`with_controller`."""
    limits.check_document(data, source)  # depth, sizes, magnitudes, control characters (exit 2)
    if controller is not None:
        data = with_controller(data, controller, base_dir=base_dir)
    try:
        return validate_document(data, source=source, base_dir=base_dir)
    except Issue as issue:
        where = f"{issue.path}: " if issue.path else ""
        raise ConfigError(_one_line(f"{source}: {where}{issue.what}")) from None


# ---------------------------------------------------------------------------------------------- errors
def _choice(value: Any, known: typing.Sequence[str], path: str, what: str) -> str:
    if not isinstance(value, str):
        raise Issue(path, f"expected a string (one of {', '.join(known)}), got {_what(value)}")
    if value not in known:
        close = difflib.get_close_matches(value, list(known), n=1, cutoff=0.6)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise Issue(path, f"unknown {what} {value!r} ({hint}known: {', '.join(known)})")
    return value


def _relocate(
    msg: str,
    path: str,
    names: typing.Iterable[str],
    strip: typing.Sequence[str] = (),
    rename: Mapping[str, str] | None = None,
) -> Issue:
    """Turn a dataclass's own message ("gains.k1: ...", "sine: period_s must ...") into an issue at path."""
    msg = _one_line(msg)
    for prefix in strip:
        if msg.startswith(prefix):
            msg = msg[len(prefix) :]
            break
    m = re.match(r"^([A-Za-z_]\w*)((?:\[[^\]]*\])*)(?::\s*|\s+(?=must\b))(.*)$", msg)
    if m and m.group(1) in set(names):
        key = (rename or {}).get(m.group(1), m.group(1))
        return Issue(_join(path, key) + m.group(2), m.group(3))
    return Issue(path, msg)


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
        raise _relocate(str(exc), path, field_specs(cls), strip, rename) from None


# ---------------------------------------------------------------------------------------------- coercion
# Every number of a document is converted here, once, and checked against its field's range
# (fields.number_problem; a number of no field, e.g. an edge weight or a [checks] bound: a float's range).
def _in_range(x: float, path: str, f: FieldSpec | None) -> None:
    problem = number_problem(x, f)
    if problem is not None:
        raise Issue(path, problem)


def _float(v: Any, path: str, f: FieldSpec | None = None) -> float:
    if not _is_num(v):
        raise Issue(path, f"expected a number, got {_what(v)}")
    try:
        x = float(v)
    except OverflowError:  # an integer beyond float64
        x = math.copysign(math.inf, v)
    if not math.isfinite(x):
        raise Issue(path, f"must be a finite number, got {x!r}")
    _in_range(x, path, f)
    return x


def _int(v: Any, path: str, f: FieldSpec | None = None) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
        raise Issue(path, f"expected an integer, got {_what(v)}")
    x = int(v)
    _in_range(x, path, f)
    return x


def _vec(v: Any, path: str, n: int, labels: str, f: FieldSpec | None = None) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)):
        raise Issue(path, f"expected {n} numbers {labels}, got {_what(v)}")
    if len(v) != n:
        raise Issue(path, f"expected {n} numbers {labels}, got {len(v)}")
    return tuple(_float(x, f"{path}[{i}]", f) for i, x in enumerate(v))


def _coerce(v: Any, f: FieldSpec, path: str) -> Any:
    if f.kind == "float":
        return _float(v, path, f)
    if f.kind == "int":
        return _int(v, path, f)
    if f.kind == "bool":
        if not isinstance(v, (bool, np.bool_)):
            raise Issue(path, f"expected true or false, got {_what(v)}")
        return bool(v)
    if f.kind == "str":
        return _choice(v, f.choices, path, f.name) if f.choices else _str(v, path)
    if f.kind == "vec":
        return _vec(v, path, f.n, labels(f.name, f.n), f)
    if f.kind in ("points", "floats"):
        if not isinstance(v, (list, tuple)):
            what = "[x, y] points" if f.kind == "points" else "numbers"
            raise Issue(path, f"expected an array of {what}, got {_what(v)}")
        if f.kind == "points":
            return tuple(_vec(p, f"{path}[{i}]", 2, "[x, y]", f) for i, p in enumerate(v))
        return tuple(_float(x, f"{path}[{i}]", f) for i, x in enumerate(v))
    return v


def _array_of_tables(data: Mapping[str, Any], key: str) -> list[Mapping[str, Any]]:
    if key not in data:
        raise Issue(key, f"required key missing (at least one [[{key}]] table)")
    v = data[key]
    if isinstance(v, Mapping):
        raise Issue(key, f"expected an array of tables ([[{key}]]), got a table")
    if not isinstance(v, (list, tuple)):
        raise Issue(key, f"expected an array of tables ([[{key}]]), got {_what(v)}")
    if not v:
        raise Issue(key, f"at least one [[{key}]] table is required")
    for i, t in enumerate(v):
        if not isinstance(t, Mapping):
            raise Issue(f"{key}[{i}]", f"expected a table, got {_what(t)}")
    return list(v)


def _coerce_table(cls: type, table: Mapping[str, Any], path: str) -> dict[str, Any]:
    spec = field_specs(cls)
    _unknown_keys(table, list(spec), path)
    out = {k: _coerce(v, spec[k], _join(path, k)) for k, v in table.items()}
    if cls is VehicleParams and "thrusters" in out:
        out["thrusters"] = _thrusters(out["thrusters"], _join(path, "thrusters"))
    return out


# ---------------------------------------------------------------------------------------------- thrusters
def _thrusters(value: Any, path: str) -> tuple[ThrusterParams, ...]:
    """[[vehicle.thrusters]] (or a follower's ``vehicle = { thrusters = [...] }``) -> ThrusterParams, each
    validated at its own key path (``vehicle.thrusters[1].max_reverse_N``); the set as a whole (it must
    produce every body-frame force direction) is checked by VehicleParams, at ``<path>``."""
    if isinstance(value, Mapping):
        raise Issue(path, "expected an array of tables ([[vehicle.thrusters]]), got a table")
    if not isinstance(value, (list, tuple)):
        raise Issue(path, f"expected an array of tables ([[vehicle.thrusters]]), got {_what(value)}")
    out = []
    for i, t in enumerate(value):
        tp = f"{path}[{i}]"
        kwargs = _coerce_table(ThrusterParams, _table(t, tp), tp)
        for f in field_specs(ThrusterParams).values():
            if f.required and f.name not in kwargs:
                raise Issue(_join(tp, f.name), "required key missing")
        out.append(_construct(ThrusterParams, kwargs, tp))
    return tuple(out)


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
        raise Issue(path, f"must be a finite number, got {float(v)!r}")


def valid_name(name: str) -> bool:
    """Whether ``name`` may name a vehicle or a shared path (a letter, then letters, digits, '_' or '-')."""
    try:
        check_name(name, "x")
    except ConfigError:
        return False
    return True


def _name(table: Mapping[str, Any], path: str, seen: dict[str, str]) -> str:
    if "name" not in table:
        raise Issue(_join(path, "name"), "required key missing")
    name = _str(table["name"], _join(path, "name"))
    if not valid_name(name):
        raise Issue(
            _join(path, "name"),
            f"{name!r} is not a valid name: it must start with a letter and use only letters, digits, "
            "'_' or '-'",
        )
    if name in seen:
        raise Issue(_join(path, "name"), f"duplicate name {name!r} (already used by {seen[name]})")
    seen[name] = path
    return name


# ---------------------------------------------------------------------------------------------- parsing
def validate_document(data: Mapping[str, Any], *, source: str = "<string>", base_dir: Path | None = None) -> Scenario:
    """The one validation of a scenario document: every file, string, dict and sweep variant passes here.

    Args:
        data: the document as ``tomllib`` returns it (tuples and numpy numbers are accepted too).
        source: where it came from (kept as ``Scenario.source``; the caller names it in messages).
        base_dir: the folder a ``file.py:Class`` law is relative to (the scenario file's; default: cwd).

    Raises:
        Issue: the first problem found, at its key path ("" for the whole document);
            :func:`parse_scenario` turns it into the one-line ConfigError.
    """
    if not isinstance(data, Mapping):
        raise Issue("", f"expected a table at the top level, got {_what(data)}")
    _refuse_non_finite(data, "")
    _unknown_keys(data, TOP_KEYS, "")
    if "name" not in data:
        raise Issue("name", "required key missing")
    name = _str(data["name"], "name")
    if not name.strip():
        raise Issue("name", "must not be empty")
    description = _str(data.get("description", field_specs(Scenario)["description"].default), "description")
    simulation = _section(SimulationSpec, data.get("simulation"), "simulation", ("simulation.",))
    physics = _section(PhysicsSpec, data.get("physics"), "physics", ("physics.",))

    vbase = _coerce_table(VehicleParams, _table(data.get("vehicle"), "vehicle"), "vehicle")
    _construct(VehicleParams, vbase, "vehicle")
    dbase = _coerce_table(DisturbanceParams, _table(data.get("disturbance"), "disturbance"), "disturbance")
    _disturbance_keys_of_its_kind(dbase, dbase, "disturbance")
    _construct(DisturbanceParams, dbase, "disturbance", ("disturbance.",))
    current = _current(data.get("current"), base_dir)

    seen: dict[str, str] = {}
    ctable = _table(data.get("controller"), "controller")
    controller = _controller(ctable, "controller", base_dir)
    followers = tuple(
        _follower(t, f"followers[{i}]", seen, vbase, dbase, ctable, controller, base_dir)
        for i, t in enumerate(_array_of_tables(data, "followers"))
    )
    paths = _paths(data.get("paths"))
    leaders = tuple(
        _leader(t, f"leaders[{i}]", seen, paths) for i, t in enumerate(_array_of_tables(data, "leaders"))
    )
    edges = _network(data.get("network"), [f.name for f in followers], [ld.name for ld in leaders])
    network = _channel_spec(data.get("network"), [f.name for f in followers], [ld.name for ld in leaders], edges,
                            simulation.duration_s)
    _check_medium(network, followers, [ld.name for ld in leaders], simulation.control_period_s)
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
        network=network,
        simulation=simulation,
        physics=physics,
        logging=logging,
        metrics=metrics,
        checks=checks,
        source=source,
        agent=agent,
    )


def _follower(
    t: Mapping[str, Any], path: str, seen: dict[str, str], vbase: dict[str, Any], dbase: dict[str, Any],
    ctable: Mapping[str, Any], fleet_controller: ControllerSpec, base_dir: Path | None,
) -> FollowerSpec:
    _unknown_keys(t, FOLLOWER_KEYS, path)
    name = _name(t, path, seen)
    if "eta0" not in t:
        raise Issue(f"{path}.eta0", "required key missing (the initial pose [x, y, psi])")
    spec = field_specs(FollowerSpec)
    eta0 = _coerce(t["eta0"], spec["eta0"], f"{path}.eta0")
    if abs(eta0[2]) > limits.HEADING_RAD:
        raise Issue(f"{path}.eta0[2]", f"a heading of {eta0[2]:g} rad is beyond +-{limits.HEADING_RAD:g} rad (give it "
                                      "in (-pi, pi]: MuJoCo refuses a joint position beyond 1e10)")
    nu0 = _coerce(t.get("nu0", spec["nu0"].default), spec["nu0"], f"{path}.nu0")
    vp, dp = f"{path}.vehicle", f"{path}.disturbance"
    vover = _coerce_table(VehicleParams, _table(t.get("vehicle"), vp), vp)
    vehicle = _construct(VehicleParams, {**vbase, **vover}, vp)
    dover = _coerce_table(DisturbanceParams, _table(t.get("disturbance"), dp), dp)
    merged = {**dbase, **dover}
    reads = _disturbance_keys_of_its_kind(dover, merged, dp)
    # keys of [disturbance] that this follower's kind does not read keep their defaults (a follower of another
    # kind than the table's does not carry the table's other keys)
    disturbance = _construct(DisturbanceParams, {k: v for k, v in merged.items() if k == "kind" or k in reads}, dp,
                             ("disturbance.",))
    controller = None
    if "controller" in t:
        cp = f"{path}.controller"
        own = _table(t["controller"], cp)
        _unknown_keys(own, CONTROLLER_KEYS, cp)
        merged = {k: v for k, v in ctable.items() if k != "params"}
        for key in ("gains", "neural", "initial"):  # sub-tables are merged key by key
            if key in own:
                merged[key] = {**_table(ctable.get(key), f"controller.{key}"), **_table(own[key], f"{cp}.{key}")}
        merged.update({k: v for k, v in own.items() if k not in ("gains", "neural", "initial")})
        same_kind = "kind" not in own or _kind_or_none(own["kind"], base_dir) == fleet_controller.kind
        if same_kind and "params" not in own and "params" in ctable:
            merged["params"] = ctable["params"]
        elif same_kind and "params" in own:
            merged["params"] = {**_table(ctable.get("params"), "controller.params"), **_table(own["params"], cp)}
        controller = _controller(merged, cp, base_dir)
    return FollowerSpec(name=name, eta0=eta0, nu0=nu0, vehicle=vehicle, disturbance=disturbance,
                        controller=controller)


def _disturbance_keys_of_its_kind(given: Mapping[str, Any], merged: Mapping[str, Any], path: str) -> tuple[str, ...]:
    """Every key written in a disturbance table is one its kind reads (``sigma`` under ``kind = "sinusoid"``
    would be silently ignored otherwise); returns the keys the kind reads."""
    kind = merged.get("kind", field_specs(DisturbanceParams)["kind"].default)
    _construct(DisturbanceParams, {"kind": kind}, path, ("disturbance.",))  # its own check of the kind
    reads = DISTURBANCE_KINDS[kind].keys
    for key in given:
        if key != "kind" and key not in reads:
            raise Issue(_join(path, key), f"not read by kind {kind!r} (its keys: {', '.join(reads) or 'none'})")
    return reads


def _current(value: Any, base_dir: Path | None) -> CurrentParams:
    """[current]: every key written is one its kind reads; a grid's file and a user's field file are made
    absolute (relative to the scenario's folder), and a user's field is loaded once to check it."""
    table = _coerce_table(CurrentParams, _table(value, "current"), "current")
    kind = table.get("kind", field_specs(CurrentParams)["kind"].default)
    _construct(CurrentParams, {"kind": kind}, "current", ("current.",))  # its own check of the kind
    reads = current_kind_keys(kind)
    for key in table:
        if key != "kind" and key not in reads:
            raise Issue(_join("current", key), f"not read by kind {kind!r} (its keys: {', '.join(reads) or 'none'})")
    if is_file_kind(kind):
        file_part, _, name = kind.rpartition(":")
        path = Path(file_part).expanduser()
        table["kind"] = f"{((base_dir or Path.cwd()) / path).resolve()}:{name}"
    if isinstance(table.get("file"), str) and table["file"]:
        table["file"] = str(((base_dir or Path.cwd()) / Path(table["file"]).expanduser()).resolve())
    current = _construct(CurrentParams, table, "current", ("current.",))
    if is_user_kind(current.kind) or current.kind == "grid":  # load it once: its errors are the file's
        model = make_current(current, dt_s=1.0, seed=0)
        if hasattr(model, "close"):
            model.close()
    return current


def resolve_law(kind: Any, *, key: str = "--controller") -> str:
    """A law named on the command line, resolved (relative to the working directory) and normalised.

    Raises:
        ConfigError: it names no law (one line starting with ``key``).
    """
    try:
        new = normalise_kind(kind, key=key)
        resolve(new, key=key)
    except LawError as e:
        raise ConfigError(_one_line(str(e))) from None
    return new


def with_controller(data: Mapping[str, Any], kind: str, *, base_dir: Path | None = None,
                    key: str = "--controller") -> dict[str, Any]:
    """The document with ``kind`` as every ``controller.kind`` (the fleet's and each follower's own), before
    any law is resolved: a law of the file that the run does not use is never imported. A table whose law
    changes loses its ``params`` (another law's parameters do not carry over); one that already names ``kind``
    keeps them: the semantics of ``Scenario.with_overrides(controller=)`` on a loaded scenario. ``kind`` is
    resolved first, relative to the working directory (a command-line path).

    Raises:
        ConfigError: ``kind`` names no law (one line starting with ``key`` and the law).
    """
    new = resolve_law(kind, key=f"{key} {kind}")
    old_fleet = field_specs(ControllerSpec)["kind"].default
    fleet = data.get("controller", {})
    if isinstance(fleet, Mapping):
        old_fleet = fleet.get("kind", old_fleet)

    def switched(table: Mapping[str, Any], old: Any) -> dict[str, Any]:
        out = dict(table)
        if _kind_or_none(old, base_dir) != new:
            out.pop("params", None)
        out["kind"] = new
        return out

    doc = dict(data)
    if isinstance(fleet, Mapping):  # anything else is left for the validation to name
        doc["controller"] = switched(fleet, old_fleet)
    followers = data.get("followers")
    if isinstance(followers, (list, tuple)):
        doc["followers"] = [
            {**f, "controller": switched(f["controller"], f["controller"].get("kind", old_fleet))}
            if isinstance(f, Mapping) and isinstance(f.get("controller"), Mapping) else f
            for f in followers
        ]
    return doc


def _kind_or_none(kind: Any, base_dir: Path | None) -> str | None:
    try:
        return normalise_kind(kind, base_dir=base_dir)
    except LawError:
        return None


def _own_path(
    t: Mapping[str, Any], path: str, extra_keys: tuple[str, ...]
) -> tuple[Trajectory, dict[str, Any]]:
    """A path given by kind + parameters; returns the trajectory and its resolved table."""
    known = tuple(sorted(TRAJECTORY_KINDS))
    if "kind" not in t:
        raise Issue(f"{path}.kind", f"required key missing (one of: {', '.join(known)})")
    kind = _choice(t["kind"], known, f"{path}.kind", "trajectory kind")
    cls = TRAJECTORY_KINDS[kind]
    spec = field_specs(cls)
    _unknown_keys(t, ("kind", *extra_keys, *spec), path)
    required = [f.name for f in spec.values() if f.required]
    params: dict[str, Any] = {}
    for fname, f in spec.items():
        if fname in t:
            params[fname] = _coerce(t[fname], f, _join(path, fname))
        elif f.required:
            raise Issue(
                _join(path, fname), f"required key missing (kind {kind!r} needs {', '.join(required)})"
            )
    traj = _construct(cls, params, path, (f"{kind}: ",))
    return traj, {"kind": kind, **{k: plain(v) for k, v in params.items()}}


def _paths(value: Any) -> dict[str, tuple[Trajectory, dict[str, Any]]]:
    out = {}
    for name, t in _table(value, "paths").items():
        p = _join("paths", name)
        if not valid_name(str(name)):
            raise Issue(p, "a path name must start with a letter and use only letters, digits, '_' or '-'")
        out[name] = _own_path(_table(t, p), p, ())
    return out


def _leader(
    t: Mapping[str, Any], path: str, seen: dict[str, str], paths: dict[str, tuple[Trajectory, dict[str, Any]]]
) -> LeaderSpec:
    if "kind" in t and "path" in t:
        raise Issue(
            path, "give either 'kind' (the leader's own path) or 'path' (a shared [paths.<name>]), not both"
        )
    if "kind" not in t and "path" not in t:
        for k in t:
            close = difflib.get_close_matches(str(k), ["kind", "path"], n=1, cutoff=0.6)
            if close:
                raise Issue(_join(path, k), f"unknown key (did you mean {close[0]!r}?)")
        raise Issue(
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
        raise Issue(f"{path}.path", f"unknown path {ref!r} ({hint})")
    base, base_table = paths[ref]
    ospec = field_specs(Offset)
    kwargs: dict[str, Any] = {"base": base}
    table: dict[str, Any] = {"name": name, "path": ref}
    for fname, f in ospec.items():
        if fname == "base":
            continue
        key = f.key
        kp = f"{path}.{key}"
        if key in t:
            value = _vec(t[key], kp, 2, labels(key, 2), f) if f.kind == "vec" else _coerce(t[key], f, kp)
            kwargs[fname] = value
            table[key] = plain(value)
        elif f.required:
            raise Issue(kp, "required key missing (the body-frame offset [dx, dy] from the path, m)")
    traj = _construct(Offset, kwargs, path, ("offset: ",), rename=OFFSET_KEYS)
    table["base"] = dict(base_table)
    return LeaderSpec(name=name, trajectory=traj, table=table)


def _network(value: Any, followers: list[str], leaders: list[str]) -> tuple[tuple[str, str, float], ...]:
    if value is None:
        raise Issue(
            "network.edges", 'required key missing (a [network] table with edges = ["F1 <- L1", ...])'
        )
    t = _table(value, "network")
    _unknown_keys(t, NETWORK_KEYS, "network")
    if "edges" not in t:
        raise Issue("network.edges", 'required key missing (edges = ["F1 <- L1", ...])')
    out = _edge_list(t["edges"], "network.edges", followers, leaders)
    try:
        build_graph(followers, leaders, out)
    except ConfigError as exc:
        msg = str(exc)
        raise Issue("network.edges", msg.removeprefix("graph: ")) from None
    return tuple(out)


def _edge(e: Any, q: str, nodes: list[str], leaders: list[str]) -> tuple[str, str, float]:
    """One edge, "receiver <- sender" or [receiver, sender(, weight)], checked against the nodes."""
    if isinstance(e, str):
        parts = e.split("<-")
        if len(parts) != 2 or not parts[0].strip() or not parts[1].strip():
            raise Issue(q, f"malformed edge {e!r}: expected 'receiver <- sender', e.g. 'F2 <- F1'")
        r, s, w = parts[0].strip(), parts[1].strip(), 1.0
    elif isinstance(e, (list, tuple)) and len(e) in (2, 3):
        r, s = (_str(x, f"{q}[{j}]") for j, x in enumerate(e[:2]))
        w = _float(e[2], f"{q}[2]") if len(e) == 3 else 1.0
        if w <= 0.0:
            raise Issue(f"{q}[2]", f"an edge weight must be > 0, got {w!r}")
    else:
        raise Issue(q, "expected 'receiver <- sender' or [receiver, sender] / [receiver, sender, weight], "
                    f"got {_what(e)}")
    label = f"'{r} <- {s}'"
    for node in (r, s):
        if node not in nodes:
            close = difflib.get_close_matches(node, nodes, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}?" if close else f"nodes: {', '.join(nodes)}"
            raise Issue(q, f"edge {label} names unknown node {node!r} ({hint})")
    if r == s:
        raise Issue(q, f"edge {label} is a self-loop")
    if r in leaders:
        raise Issue(q, f"edge {label} goes into leader {r!r}; leaders receive from nobody")
    return r, s, w


def _edge_list(raw: Any, path: str, followers: list[str], leaders: list[str]) -> list[tuple[str, str, float]]:
    if not isinstance(raw, (list, tuple)):
        raise Issue(path, f'expected an array of edges like "F2 <- F1", got {_what(raw)}')
    nodes = followers + leaders
    out: list[tuple[str, str, float]] = []
    where: dict[tuple[str, str], int] = {}
    for k, e in enumerate(raw):
        q = f"{path}[{k}]"
        r, snd, w = _edge(e, q, nodes, leaders)
        if (r, snd) in where:
            raise Issue(q, f"duplicate edge '{r} <- {snd}' (also {path}[{where[(r, snd)]}])")
        where[(r, snd)] = k
        out.append((r, snd, w))
    return out


def check_dwell(topologies: typing.Sequence[TopologySpec], dwell_s: float, followers: typing.Sequence[str],
                leaders: typing.Sequence[str], duration_s: float) -> None:
    """Assumption 1 for every topology in force longer than ``dwell_s`` in a run of ``duration_s``: each
    follower has a directed path from a leader. Also checked when ``--duration`` changes the run's length
    (``Scenario.with_overrides``), which changes how long the last topology is in force.

    Raises:
        Issue: at ``network.topologies[k].edges``, naming the followers cut off.
    """
    nodes = [*followers, *leaders]
    index = {nm: i for i, nm in enumerate(nodes)}
    for k, top in enumerate(topologies):
        end = topologies[k + 1].start_s if k + 1 < len(topologies) else duration_s
        if end - top.start_s <= dwell_s:
            continue
        rcv = np.array([index[r] for r, _, _ in top.edges])
        snd = np.array([index[x] for _, x, _ in top.edges])
        lost = unreachable(len(followers), len(nodes), rcv, snd, np.ones(len(rcv), dtype=bool))
        if lost.any():
            names = ", ".join(repr(followers[i]) for i in np.flatnonzero(lost))
            raise Issue(f"network.topologies[{k}].edges", f"followers {names} have no directed path from any "
                        f"leader (Assumption 1) while this topology is in force ({end - top.start_s:g} s > "
                        f"network.dwell_s = {dwell_s:g} s)")


def _channel_spec(value: Any, followers: list[str], leaders: list[str], edges: tuple[tuple[str, str, float], ...],
                  duration_s: float) -> NetworkSpec:
    """The [network] table's channel keys (everything but `edges`), validated; the defaults are the ideal channel.

    Keys, kinds and defaults are :class:`NetworkSpec`'s and its parts' fields (``field_specs``); what is checked
    here is what ties them to the rest of the scenario (vehicles, edges, times, Assumption 1)."""
    t = _table(value, "network")
    p = "network"
    nodes = followers + leaders
    net, chan = field_specs(NetworkSpec), field_specs(ChannelParams)
    ch: dict[str, Any] = {}
    for k, f in chan.items():  # the default channel's numbers, then its models (sub-tables)
        if f.table is None and k in t:
            ch[k] = _coerce(t[k], f, f"{p}.{k}")
    for k, f in chan.items():
        if f.table is not None:
            ch[k] = _section(f.table, t.get(k), f"{p}.{k}")
    channel = _construct(ChannelParams, ch, p)
    quant = _section(net["quantization"].table, t.get("quantization"), f"{p}.quantization")
    senders = []
    for name, sub in _table(t.get("senders"), f"{p}.senders").items():
        sp = f"{p}.senders.{name}"
        if name not in nodes:
            raise Issue(sp, f"unknown vehicle {name!r} (vehicles: {', '.join(nodes)})")
        senders.append((name, _section(net["senders"].table, sub, sp)))
    tops: list[TopologySpec] = []
    tspec = field_specs(TopologySpec)
    raw_tops = _tables_in(t, "topologies", p)
    last = 0.0
    for k, tt in enumerate(raw_tops):
        q = f"{p}.topologies[{k}]"
        tt = _table(tt, q)
        _unknown_keys(tt, TOPOLOGY_KEYS, q)
        for key in _required(TopologySpec):
            if key not in tt:
                raise Issue(f"{q}.{key}", "required key missing")
        start = _coerce(tt["start_s"], tspec["start_s"], f"{q}.start_s")
        if not last < start <= duration_s:
            raise Issue(f"{q}.start_s", f"topologies must start in time order after 0 and within the run "
                        f"({last:g} < start_s <= {duration_s:g} s), got {start:g}")
        last = start
        es = tuple(_edge_list(tt["edges"], f"{q}.edges", followers, leaders))
        indeg = {r for r, _, _ in es}
        lonely = [f for f in followers if f not in indeg]
        if lonely:
            raise Issue(f"{q}.edges", f"follower {lonely[0]!r} has no in-neighbour (d_i = 0: the laws divide by it)")
        tops.append(TopologySpec(start, es))
    dwell = _coerce(t["dwell_s"], net["dwell_s"], f"{p}.dwell_s") if "dwell_s" in t else net["dwell_s"].default
    if dwell < 0:
        raise Issue(f"{p}.dwell_s", f"must be >= 0, got {dwell}")
    check_dwell(tops, dwell, followers, leaders, duration_s)
    union = {(r, snd) for r, snd, _ in edges} | {(r, snd) for top in tops for r, snd, _ in top.edges}
    links = []
    lspec = field_specs(LinkParams)
    raw_links = _tables_in(t, "links", p)
    for k, lt in enumerate(raw_links):
        q = f"{p}.links[{k}]"
        lt = _table(lt, q)
        _unknown_keys(lt, LINK_KEYS, q)
        if "edge" not in lt:
            raise Issue(f"{q}.edge", "required key missing (edge = \"F1 <- L1\")")
        r, snd, _ = _edge(lt["edge"], f"{q}.edge", nodes, leaders)
        if (r, snd) not in union:
            raise Issue(f"{q}.edge", f"'{r} <- {snd}' is not an edge of any topology")
        rng = _coerce(lt["max_range_m"], lspec["max_range_m"], f"{q}.max_range_m") if "max_range_m" in lt else None
        if rng is not None and not rng > 0:
            raise Issue(f"{q}.max_range_m", f"must be > 0, got {rng}")
        models = {k: _section(lspec[k].table, lt[k], f"{q}.{k}") if k in lt else None for k in ("latency", "loss")}
        links.append(LinkParams(r, snd, max_range_m=rng, **models))
    events = []
    espec = field_specs(NetworkEvent)
    raw_ev = _tables_in(t, "events", p)
    for k, et in enumerate(raw_ev):
        q = f"{p}.events[{k}]"
        et = _table(et, q)
        _unknown_keys(et, EVENT_KEYS, q)
        for key in _required(NetworkEvent):
            if key not in et:
                raise Issue(f"{q}.{key}", "required key missing")
        ts = _coerce(et["t_s"], espec["t_s"], f"{q}.t_s")
        if not 0.0 <= ts <= duration_s:
            raise Issue(f"{q}.t_s", f"must be within the run (0 <= t_s <= {duration_s:g} s), got {ts:g}")
        kind = _choice(et["kind"], espec["kind"].choices, f"{q}.kind", "event kind")
        if kind.startswith("link"):
            if "edge" not in et or "vehicle" in et:
                raise Issue(q, f"a {kind} event names an `edge` (and no `vehicle`)")
            r, snd, _ = _edge(et["edge"], f"{q}.edge", nodes, leaders)
            if (r, snd) not in union:
                raise Issue(f"{q}.edge", f"'{r} <- {snd}' is not an edge of any topology")
            events.append(NetworkEvent(ts, kind, receiver=r, sender=snd))
        else:
            if "vehicle" not in et or "edge" in et:
                raise Issue(q, f"a {kind} event names a `vehicle` (and no `edge`)")
            v = _str(et["vehicle"], f"{q}.vehicle")
            if v not in nodes:
                close = difflib.get_close_matches(v, nodes, n=1, cutoff=0.6)
                hint = f"did you mean {close[0]!r}?" if close else f"vehicles: {', '.join(nodes)}"
                raise Issue(f"{q}.vehicle", f"unknown vehicle {v!r} ({hint})")
            events.append(NetworkEvent(ts, kind, vehicle=v))
    hold = _coerce(t["hold"], net["hold"], f"{p}.hold") if "hold" in t else net["hold"].default
    medium = _section(net["medium"].table, t.get("medium"), f"{p}.medium")
    return NetworkSpec(channel=channel, links=tuple(links), senders=tuple(senders), quantization=quant,
                       events=tuple(sorted(events, key=lambda e: e.t_s)), topologies=tuple(tops), dwell_s=dwell,
                       hold=hold, medium=medium)


def _check_medium(net: NetworkSpec, followers: typing.Sequence[FollowerSpec], leaders: list[str], dt_s: float) -> None:
    """What ties [network.medium] to the rest of the scenario: a modem sends one packet at a time (ALOHA: every
    broadcast period, less its jitter, holds a packet), TDMA's order names every vehicle once, its guard covers
    the fleet's diameter plus the rounding of a slot's start to a control step, and that diameter covers the
    followers' initial positions."""
    md, p = net.medium, "network.medium"
    if not md.active:
        return
    nodes = [f.name for f in followers] + leaders
    if md.mac == "aloha":
        own = dict(net.senders)
        for name in nodes:
            sp = own.get(name)
            period = sp.broadcast_period_s if sp and sp.broadcast_period_s is not None else net.channel.broadcast_period_s
            jitter = sp.broadcast_jitter_s if sp and sp.broadcast_jitter_s is not None else net.channel.broadcast_jitter_s
            key = (f"network.senders.{name}.broadcast_period_s" if sp and sp.broadcast_period_s is not None
                   else "network.broadcast_period_s")
            if period - jitter < md.packet_s:
                raise Issue(key, f"{name}'s broadcasts must be at least a packet ({md.packet_s:g} s at "
                            f"{md.bit_rate_bps:g} bit/s) plus the jitter ({jitter:g} s) apart with "
                            f"[network.medium], got {period:g} s")
        return
    if md.tdma_order and sorted(md.tdma_order) != sorted(nodes):
        missing = [n for n in nodes if n not in md.tdma_order]
        extra = [n for n in md.tdma_order if n not in nodes]
        raise Issue(f"{p}.tdma_order", f"must name every vehicle once (missing: {', '.join(missing) or 'none'}; "
                    f"unknown: {', '.join(extra) or 'none'})")
    need = md.fleet_diameter_m / md.sound_speed_mps + dt_s
    if md.tdma_guard_s < need - 1e-12:
        raise Issue(f"{p}.tdma_guard_s", f"must be >= fleet_diameter_m / sound_speed_mps + control_period_s = "
                    f"{need:g} s, got {md.tdma_guard_s:g}")
    xy = np.array([f.eta0[:2] for f in followers], dtype=float)
    span = float(np.max(np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)))) if len(xy) else 0.0
    if md.fleet_diameter_m < span:
        raise Issue(f"{p}.fleet_diameter_m", f"must cover the followers' initial positions ({span:g} m apart), "
                    f"got {md.fleet_diameter_m:g}")


def _required(cls: type) -> list[str]:
    """The file keys of the fields of cls without a default."""
    return list(dict.fromkeys(f.key for f in field_specs(cls).values() if f.required and f.key is not None))


def _tables_in(t: Mapping[str, Any], key: str, p: str) -> list[Any]:
    """t[key] as a list of tables ([[p.key]]), [] when absent."""
    v = t.get(key, [])
    if not isinstance(v, (list, tuple)):
        raise Issue(f"{p}.{key}", f"expected an array of tables ([[{p}.{key}]]), got {_what(v)}")
    return list(v)


def _controller(value: Any, p: str = "controller", base_dir: Path | None = None) -> ControllerSpec:
    t = _table(value, p)
    _unknown_keys(t, CONTROLLER_KEYS, p)
    spec = field_specs(ControllerSpec)
    kind_in = t.get("kind", spec["kind"].default)
    try:
        kind = normalise_kind(kind_in, base_dir=base_dir, key=f"{p}.kind")
        cls = resolve(kind, base_dir=base_dir, key=f"{p}.kind")
    except LawError as e:
        raise _issue_of(str(e)) from None
    sp = f"{p}.nominal_mass_scale"
    scale = _vec(t.get("nominal_mass_scale", spec["nominal_mass_scale"].default), sp, DOF, "[u, v, r]",
                 spec["nominal_mass_scale"])
    if not all(x > 0 for x in scale):
        raise Issue(sp, f"must be > 0 on every axis, got {list(scale)}")
    gains = _section(Gains, t.get("gains"), f"{p}.gains", ("gains.",))
    neural = _section(NeuralConfig, t.get("neural"), f"{p}.neural", ("neural.",))
    initial = _section(InitialState, t.get("initial"), f"{p}.initial", ("initial.",))
    params = dict(_table(t.get("params"), f"{p}.params"))
    safety = None if t.get("safety") is None else _section(SafetyParams, t.get("safety"), f"{p}.safety",
                                                           ("safety.",))
    if issubclass(cls, DSCLaw):
        if params and not dataclasses.fields(cls.Extra):
            raise Issue(f"{p}.params", f"{kind} takes no [controller.params]: its parameters are "
                        "[controller.gains], [controller.neural] and [controller.initial]")
        try:
            make_params(cls, params, key=f"{p}.params", params_cls=cls.Extra)
        except LawError as e:
            raise _issue_of(str(e)) from None
    else:
        try:
            make_params(cls, params, key=f"{p}.params")
        except LawError as e:
            raise _issue_of(str(e)) from None
    return ControllerSpec(kind=kind, params=params, gains=gains, neural=neural, nominal_mass_scale=scale,
                          initial=initial, safety=safety)


def _issue_of(msg: str) -> Issue:
    """An Issue from a controllers.registry message "key.path: what"."""
    key, sep, what = _one_line(msg).partition(": ")
    return Issue(key, what) if sep else Issue("", msg)


def _agent(value: Any, followers: list[str]) -> AgentSpec:
    p = "agent"
    t = _table(value, p)
    spec = field_specs(AgentSpec)
    _unknown_keys(t, list(spec), p)
    kwargs: dict[str, Any] = {}
    for k, v in t.items():
        kp = _join(p, k)
        if k == "followers":
            if not isinstance(v, (list, tuple)):
                raise Issue(kp, f"expected an array of follower names, got {_what(v)}")
            if not v:
                raise Issue(kp, "give at least one follower (or leave the key out: every follower)")
            names: list[str] = []
            for i, n in enumerate(v):
                n = _str(n, f"{kp}[{i}]")
                if n not in followers:
                    close = difflib.get_close_matches(n, followers, n=1, cutoff=0.6)
                    hint = f"did you mean {close[0]!r}?" if close else f"followers: {', '.join(followers)}"
                    raise Issue(f"{kp}[{i}]", f"unknown follower {n!r} ({hint})")
                if n in names:
                    raise Issue(f"{kp}[{i}]", f"follower {n!r} is listed twice")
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
            raise Issue(f"checks.{k}", f"a bound must be >= 0, got {x!r}")
        out[k] = x
    return out
