"""What a scenario-file key is, read from the dataclass field behind it: the kind of value it takes, its
default, its allowed strings, and its meaning and unit (the field's ``metadata``,
``{"doc": ..., "unit": ...}``).

Two more metadata keys say how a dataclass maps onto its TOML table when the two differ: ``"key"``, the file
key of a field whose name is not its key (None: the field is not a key of this table, e.g. where the scenario
was read from), and ``"inline": True``, a dataclass-valued field whose own keys sit in the enclosing table
(the default channel's keys are keys of [network] itself). :func:`table_fields` applies both.

The loader coerces values with it, the writer turns dataclasses back into plain TOML-ready values with it,
and the reference generator documents every key from it, so the three cannot drift apart.

Every number field also has the range its type can hold (``FieldSpec.low`` .. ``FieldSpec.high``, checked by
:func:`number_problem` wherever a value is converted: the loader and the command line's overrides): a 64-bit
integer, or a finite float whose square fits (``limits.MAX_MAGNITUDE``), or a time of at most
``limits.MAX_SECONDS`` (divided by the smallest control period it must still fit a 64-bit step count), unless
:data:`RANGES` names the field's own (a count the native core holds in a C int).
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
import types
import typing
from typing import Any

import numpy as np

from auv_mujoco.frames import DOF
from auv_mujoco.plant.scene import INTEGRATORS
from auv_mujoco.plant.thrusters import PROPELLER_MAPS, ThrusterParams
from auv_mujoco.scenario import limits
from auv_mujoco.scenario.model import (
    AGENT_MODES,
    FORCES_LOGGING,
    OUT_OF_BOUNDS_POLICIES,
    AgentSpec,
    LoggingSpec,
    RewardSpec,
    SimulationSpec,
)
from auv_mujoco.world.network_params import (
    EVENT_KINDS,
    HOLD_KINDS,
    LATENCY_KINDS,
    LOSS_KINDS,
    MAC_KINDS,
    MODULATIONS,
    SPREADING_KINDS,
    LatencyParams,
    LossParams,
    MediumParams,
    NetworkEvent,
    NetworkSpec,
)
from controllers.gains import (
    ACTIVATIONS,
    NU_D_INITIAL,
    NU_HAT_INITIAL,
    WEIGHTS_INITIAL,
    InitialState,
    NeuralConfig,
)

__all__ = ["FieldSpec", "dataclass_table", "field_specs", "file_keys", "labels", "number_problem", "plain",
           "table_fields"]

DOC, UNIT = "doc", "unit"
"""The metadata keys of a documented field: its meaning (one or more sentences) and its unit (SI, per axis
for a vector, e.g. "N s/m, N s/m, N m s/rad"; absent for a dimensionless value, a string or a table)."""
KEY, INLINE = "key", "inline"
"""The metadata keys of a field whose file form differs from its name: its file key (None: not a key of the
table), and whether a dataclass-valued field's keys are keys of the enclosing table."""


@dataclasses.dataclass(frozen=True)
class FieldSpec:
    """One init field of a dataclass, as a scenario-file key.

    Attributes:
        name: the field name.
        kind: "float", "int", "bool", "str", "vec" (n numbers), "points" ([x, y] pairs), "floats" (an array of
            numbers), "table" (a dataclass), "tables" (an array of them), "named" (a table of them by name),
            "edges" (an array of "receiver <- sender" edges) or "object" (anything else the loader handles
            itself).
        n: the length of a "vec".
        optional: whether None ("absent") is allowed.
        required: whether the field has no default.
        default: the default value (None when required).
        choices: the allowed strings of a "str" field (empty: any string).
        doc: the field's meaning ("" when undocumented).
        unit: the field's unit ("" when dimensionless or not a number).
        key: the file key (the name unless its metadata says otherwise; None: not a key of the table).
        table: the dataclass of a "table", "tables" or "named" field (None otherwise).
        inline: whether the keys of ``table`` are keys of the enclosing table.
        low, high: the range a number (each number of a "vec", "points" or "floats") must lie in, both
            included (None for a field that holds no number).
        limit: why the range is what it is, for messages.
    """

    name: str
    kind: str
    n: int = 0
    optional: bool = False
    required: bool = False
    default: Any = None
    choices: tuple[str, ...] = ()
    doc: str = ""
    unit: str = ""
    key: str | None = None
    table: type | None = None
    inline: bool = False
    low: float | None = None
    high: float | None = None
    limit: str = ""


NUMBER_KINDS = ("float", "int", "vec", "points", "floats")
"""The kinds whose values are numbers (checked against FieldSpec.low .. high)."""

C_INT = (-limits.C_INT_MAX - 1, limits.C_INT_MAX, "the native core holds it in a C int")
INT_RANGE = (-limits.INT64_MAX, limits.INT64_MAX, "a scenario file holds 64-bit integers")
FLOAT_RANGE = (-limits.MAX_MAGNITUDE, limits.MAX_MAGNITUDE,
               "its square must fit in a float64, else the run can only diverge")
TIME_RANGE = (-limits.MAX_SECONDS, limits.MAX_SECONDS,
              f"over the shortest control period, {limits.MIN_STEP_S:g} s, a time must fit a 64-bit step count")
"""The ranges of a number field by default: an integer, a float, a float in seconds (unit "s")."""

RANGES: dict[tuple[type, str], tuple[float, float, str]] = {
    (LoggingSpec, "every"): C_INT,
    (NeuralConfig, "n_hidden"): C_INT,
    (SimulationSpec, "duration_s"): FLOAT_RANGE,  # its step count is bounded by SimulationSpec (2^53)
}
"""The number fields whose range is not their kind's default: a count the native core holds in a C int, and the
duration, whose step count SimulationSpec bounds. (A seed is any 64-bit integer >= 0: numpy takes any, and a
scenario file that holds it reads back; each dataclass refuses a negative one.) The lower bounds are the
types': what a value must be for its meaning (>= 1, > 0) is its dataclass's to say."""


def _range(cls: type, name: str, kind: str, unit: str) -> tuple[float | None, float | None, str]:
    if kind not in NUMBER_KINDS:
        return None, None, ""
    if (cls, name) in RANGES:
        return RANGES[(cls, name)]
    if kind == "int":
        return INT_RANGE
    return TIME_RANGE if unit == "s" else FLOAT_RANGE


def _shown(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def number_problem(x: float, f: FieldSpec | None = None) -> str | None:
    """What is wrong with ``x`` as a number of field ``f`` (None: a float of no field), or None when it lies in
    the field's range; ``x`` is already an int or a finite float."""
    low, high, why = (f.low, f.high, f.limit) if f is not None and f.high is not None else FLOAT_RANGE
    unit = f" {f.unit}" if f is not None and f.unit == "s" else ""
    if x > high:
        return f"must be at most {_shown(high)}{unit} ({why}), got {_shown(x)}"
    if x < low:
        return f"must be at least {_shown(low)}{unit} ({why}), got {_shown(x)}"
    return None


CHOICES: dict[tuple[type, str], tuple[str, ...]] = {
    (SimulationSpec, "integrator"): tuple(INTEGRATORS),
    (NeuralConfig, "activation"): tuple(ACTIVATIONS),
    (InitialState, "nu_d"): NU_D_INITIAL,
    (InitialState, "nu_hat"): NU_HAT_INITIAL,
    (InitialState, "weights"): WEIGHTS_INITIAL,
    (AgentSpec, "mode"): AGENT_MODES,
    (AgentSpec, "out_of_bounds"): OUT_OF_BOUNDS_POLICIES,
    (RewardSpec, "average_over"): ("agent", "all"),
    (ThrusterParams, "propeller"): PROPELLER_MAPS,
    (LoggingSpec, "forces"): FORCES_LOGGING,
    (LatencyParams, "kind"): LATENCY_KINDS,
    (LossParams, "kind"): LOSS_KINDS,
    (NetworkSpec, "hold"): HOLD_KINDS,
    (NetworkEvent, "kind"): EVENT_KINDS,
    (MediumParams, "mac"): MAC_KINDS,
    (MediumParams, "spreading"): SPREADING_KINDS,
    (LossParams, "spreading"): SPREADING_KINDS,
    (LossParams, "modulation"): MODULATIONS,
}
"""The string fields limited to a set of names, with the constant that defines the set."""

LABELS = {
    "eta0": "[x, y, psi]",
    "nu0": "[u, v, r]",
    "offset": "[dx, dy]",
    "offset_end": "[dx, dy]",
    "offset_body": "[dx, dy]",
    "offset_end_body": "[dx, dy]",
    "velocity": "[vx, vy]",
    "action_limit": "[surge N, sway N, yaw N m]",
}
"""How the entries of a vector key are named in messages and in the reference (default by length below)."""


def labels(name: str, n: int) -> str:
    """The names of the n entries of vector key ``name``, e.g. "[x, y, psi]"."""
    return LABELS.get(name, {2: "[x, y]", DOF: "[u, v, r]"}.get(n, f"of {n}"))


def _dataclass(hint: Any) -> bool:
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def _hint_kind(hint: Any) -> tuple[str, int, bool, type | None]:
    """(kind, length of a vector, optional, the dataclass of a table kind) of a type hint."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (types.UnionType, typing.Union) and type(None) in args:
        inner = [a for a in args if a is not type(None)]
        kind, n, _, table = _hint_kind(inner[0]) if len(inner) == 1 else ("object", 0, False, None)
        return kind, n, True, table
    simple = {float: "float", int: "int", bool: "bool", str: "str"}
    if hint in simple:
        return simple[hint], 0, False, None
    if _dataclass(hint):
        return "table", 0, False, hint
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        item, item_args = args[0], typing.get_args(args[0])
        if _dataclass(item):
            return "tables", 0, False, item
        if typing.get_origin(item) is tuple and len(item_args) == 2 and item_args[0] is str and _dataclass(item_args[1]):
            return "named", 0, False, item_args[1]
        if item_args == (str, str, float):
            return "edges", 0, False, None
    if origin is tuple and args and all(a is float for a in args):
        return "vec", len(args), False, None
    if hint is np.ndarray:
        return "array", 0, False, None
    return "object", 0, False, None


@functools.cache
def field_specs(cls: type) -> dict[str, FieldSpec]:
    """The init fields of a dataclass, by name, with the kind of value each takes, its default and its doc."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        kind, n, optional, table = _hint_kind(hints[f.name])
        if kind == "array":
            kind = "points" if f.name == "waypoints" else "floats"
        unit = str(f.metadata.get(UNIT, ""))
        low, high, limit = _range(cls, f.name, kind, unit)
        if f.default is not dataclasses.MISSING:
            default, required = f.default, False
        elif f.default_factory is not dataclasses.MISSING:
            default, required = f.default_factory(), False
        else:
            default, required = None, True
        out[f.name] = FieldSpec(
            name=f.name,
            kind=kind,
            n=n,
            optional=optional,
            required=required,
            default=default,
            choices=CHOICES.get((cls, f.name), ()),
            doc=str(f.metadata.get(DOC, "")),
            unit=unit,
            key=f.metadata.get(KEY, f.name),
            table=table,
            inline=bool(f.metadata.get(INLINE, False)),
            low=low,
            high=high,
            limit=limit,
        )
    return out


@functools.cache
def table_fields(cls: type) -> dict[str, FieldSpec]:
    """The keys of the TOML table a dataclass is read from, in field order: each field under its file key
    (a key shared by several fields, e.g. an edge's receiver and sender, under the first), the keys of an
    inline field in its place, and no entry for a field that is not a key."""
    out: dict[str, FieldSpec] = {}
    for f in field_specs(cls).values():
        if f.inline and f.table is not None:
            for key, g in table_fields(f.table).items():
                out.setdefault(key, g)
        elif f.key is not None:
            out.setdefault(f.key, f)
    return out


def file_keys(cls: type) -> tuple[str, ...]:
    """The keys of the TOML table a dataclass is read from (:func:`table_fields`)."""
    return tuple(table_fields(cls))


def plain(v: Any) -> Any:
    """A dataclass value as TOML-ready Python: tuples and arrays become lists, numpy scalars Python ones."""
    if isinstance(v, np.ndarray):
        return plain(v.tolist())
    if dataclasses.is_dataclass(v) and not isinstance(v, type):  # e.g. a vehicle's ThrusterParams
        return dataclass_table(v)
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, numbers.Integral):
        return int(v)
    if isinstance(v, numbers.Real):
        return float(v)
    return v


def dataclass_table(obj: Any) -> dict[str, Any]:
    """Every init field of a dataclass instance as plain values (None, i.e. "not given", is left out)."""
    return {
        f.name: plain(getattr(obj, f.name))
        for f in dataclasses.fields(obj)
        if f.init and getattr(obj, f.name) is not None
    }
