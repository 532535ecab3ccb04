"""The scenario-file reference (docs/scenario-reference.md): every key, its type, unit, default and meaning.

Keys, types and defaults are read from the dataclasses (:func:`auv_mujoco.scenario.fields.field_specs`),
meanings and units from each field's ``metadata`` (``{"doc": ..., "unit": ...}``) beside its declaration, so
the page cannot drift from what the loader accepts. Regenerate it with
``auv-mujoco scenarios --reference > docs/scenario-reference.md`` (a test compares the two).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

from auv_mujoco.plant.contacts import PhysicsSpec
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.thrusters import ThrusterParams
from auv_mujoco.scenario.fields import FieldSpec, field_specs, labels, plain, table_fields
from auv_mujoco.scenario.model import (
    CHECK_KEYS,
    LEADER_PATH_KEYS,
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
from auv_mujoco.world.currents import CurrentParams
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.leaders import TRAJECTORY_KINDS, Offset
from auv_mujoco.world.network_params import (
    LatencyParams,
    LinkParams,
    LossParams,
    MediumParams,
    NetworkEvent,
    NetworkSpec,
    QuantizationParams,
    SenderParams,
    TopologySpec,
)
from controllers.gains import Gains, InitialState, NeuralConfig
from controllers.registry import BUILTIN
from controllers.safety import SafetyParams

__all__ = ["Row", "Section", "reference_table", "sections"]


@dataclasses.dataclass(frozen=True)
class Row:
    """One key of a table: its name, the kind of value (with its unit), its default and its meaning."""

    key: str
    type: str
    default: str
    meaning: str


@dataclasses.dataclass(frozen=True)
class Section:
    """One table of a scenario file.

    Attributes:
        table: its key path ("" for the top level, "paths.<name>" for every path kind, "followers", ...).
        title: the heading.
        intro: what the table is.
        rows: its keys.
        kind: for the section of one path kind, that kind ("line", ...); else "".
    """

    table: str
    title: str
    intro: str
    rows: tuple[Row, ...]
    kind: str = ""


def inline_value(v: Any) -> str:
    """A default as an inline TOML value, e.g. ``[70.0, 100.0, 50.0]``.

    For what a default can be (strings, booleans, integers, finite floats and arrays of them) the JSON
    text ``json`` writes is also the TOML text (floats by their shortest repr, so they read back exactly);
    tomli-w would spread an array over several lines, which a table cell cannot hold. An infinite float is
    TOML's ``inf``.
    """
    v = plain(v)
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return json.dumps(v, ensure_ascii=False)


def _type_text(f: FieldSpec, key: str) -> str:
    if f.choices:
        return "string: " + " | ".join(f"`{inline_value(c)}`" for c in f.choices)
    text = {
        "float": "number",
        "int": "integer",
        "bool": "boolean",
        "str": "string",
        "vec": f"{f.n} numbers {labels(key, f.n)}",
        "points": "array of [x, y]",
        "floats": "array of numbers",
        "tables": "array of tables",
        "named": "table of tables",
        "edges": "array of edges",
    }.get(f.kind, "table")
    return f"{text} ({f.unit})" if f.unit else text


def _default_text(f: FieldSpec) -> str:
    if f.required:
        return "required"
    if f.default is None:
        return "absent"
    if f.kind in ("table", "named"):  # every key of it at its default
        return "`{}`"
    return f"`{inline_value(f.default)}`"


def _row(f: FieldSpec, key: str | None = None) -> Row:
    key = key or f.key or f.name
    return Row(key, _type_text(f, key), _default_text(f), f.doc)


def _rows(cls: type, *, skip: tuple[str, ...] = ()) -> tuple[Row, ...]:
    """The rows of the keys of the table cls is read from (:func:`table_fields`), but the keys in skip."""
    return tuple(_row(f, key) for key, f in table_fields(cls).items() if key not in skip)


def sections() -> tuple[Section, ...]:
    """Every table of a scenario file with its keys, in the order of the reference page."""
    sc, ctl, agent = field_specs(Scenario), field_specs(ControllerSpec), field_specs(AgentSpec)
    out = [
        Section(
            "",
            "Top level",
            "Required: `name`, at least one `[[followers]]`, at least one `[[leaders]]` and `[network]` "
            "`edges`. Every other table is optional; a missing key takes the default below. Unknown keys are "
            "errors.",
            (_row(sc["name"]), _row(sc["description"])),
        ),
        Section("simulation", "`[simulation]`", sc["simulation"].doc, _rows(SimulationSpec)),
        Section("physics", "`[physics]`", sc["physics"].doc, _rows(PhysicsSpec)),
        Section("vehicle", "`[vehicle]`", TOP_TABLES["vehicle"], _rows(VehicleParams)),
        Section(
            "vehicle.thrusters",
            "`[[vehicle.thrusters]]`",
            "One table per thruster of the vehicle (docs/thrusters.md: allocation, dynamics, the cited "
            "numbers). Absent: the ideal actuator.",
            _rows(ThrusterParams),
        ),
        Section("disturbance", "`[disturbance]`", TOP_TABLES["disturbance"], _rows(DisturbanceParams)),
        Section("current", "`[current]`", sc["current"].doc, _rows(CurrentParams)),
    ]
    fol = field_specs(FollowerSpec)
    frows = [_row(f) for name, f in fol.items() if name not in ("vehicle", "disturbance")]
    frows += [
        Row(k, "inline table", f"`{{}}` (the [{k}] table)", fol[k].doc) for k in ("vehicle", "disturbance")
    ]
    out.append(Section("followers", "`[[followers]]`", sc["followers"].doc, tuple(frows)))
    kinds = sorted(TRAJECTORY_KINDS)
    kind_type = "string: " + " | ".join(f"`{inline_value(k)}`" for k in kinds)
    out.append(
        Section(
            "paths.<name>",
            "`[paths.<name>]`",
            TOP_TABLES["paths"],
            (
                Row(
                    "kind",
                    kind_type,
                    "required",
                    "The path kind; the table's other keys are that kind's (below).",
                ),
            ),
        )
    )
    for kind in kinds:
        out.append(
            Section(
                "paths.<name>",
                f'Path kind `"{kind}"`',
                f'In a `[paths.<name>]` table or a leader\'s own path, with `kind = "{kind}"`.',
                _rows(TRAJECTORY_KINDS[kind]),
                kind,
            )
        )
    offset_rows = tuple(
        dataclasses.replace(r, default="required with `path`") if r.default == "required" else r
        for r in _rows(Offset, skip=("path",))
    )
    lrows = (
        _row(field_specs(LeaderSpec)["name"]),
        Row("kind", kind_type, "required unless `path`", LEADER_PATH_KEYS["kind"]),
        Row("path", "string", "required unless `kind`", LEADER_PATH_KEYS["path"]),
        *offset_rows,
    )
    out.append(Section("leaders", "`[[leaders]]`", sc["leaders"].doc, lrows))
    out.append(
        Section(
            "network",
            "`[network]`",
            TOP_TABLES["network"] + " The other keys are the acoustic channel (docs/network.md); all absent: the "
            "ideal network (every message delivered at once at every control step), today's runs bit for bit.",
            (_row(sc["edges"], "edges"), *_rows(NetworkSpec)),
        )
    )
    out.append(Section("network.latency", "`[network.latency]` (also in `[[network.links]]`)",
                       "The latency of a message, rounded up to whole control periods.", _rows(LatencyParams)))
    out.append(Section("network.loss", "`[network.loss]` (also in `[[network.links]]`)",
                       "Which messages are lost, drawn from each edge's own seeded stream.", _rows(LossParams)))
    out.append(Section("network.quantization", "`[network.quantization]`",
                       "Each transmitted value is rounded to a multiple of its step.", _rows(QuantizationParams)))
    out.append(Section("network.senders.<name>", "`[network.senders.<name>]`",
                       "One vehicle's broadcasts (a follower or a leader), overriding [network].", _rows(SenderParams)))
    out.append(Section("network.links", "`[[network.links]]`", "One edge's own channel.", _rows(LinkParams)))
    out.append(Section("network.events", "`[[network.events]]`", "A scheduled change, in force from the control "
                       "step at or after t_s.", _rows(NetworkEvent)))
    out.append(Section("network.topologies", "`[[network.topologies]]`", "A graph in force from start_s until the "
                       "next one; in time order.", _rows(TopologySpec)))
    out.append(Section("network.medium", "`[network.medium]`", "The shared acoustic medium: packet durations, "
                       "half-duplex modems, collisions, medium access (docs/network.md).", _rows(MediumParams)))
    crows = []
    for name, f in ctl.items():
        if name in ("gains", "neural", "initial", "safety"):
            continue
        if name == "kind":
            crows.append(
                dataclasses.replace(
                    _row(f), type="string: " + " | ".join(f"`{inline_value(k)}`" for k in BUILTIN)
                    + " | a law name"
                )
            )
        else:
            crows.append(_row(f))
    out += [
        Section("controller", "`[controller]`", sc["controller"].doc, tuple(crows)),
        Section("controller.gains", "`[controller.gains]`", ctl["gains"].doc, _rows(Gains)),
        Section("controller.neural", "`[controller.neural]`", ctl["neural"].doc, _rows(NeuralConfig)),
        Section("controller.safety", "`[controller.safety]`", ctl["safety"].doc, _rows(SafetyParams)),
        Section("controller.initial", "`[controller.initial]`", ctl["initial"].doc, _rows(InitialState)),
    ]
    arows = [
        dataclasses.replace(_row(f), type="array of strings") if name == "followers" else _row(f)
        for name, f in agent.items()
        if name != "reward"
    ]
    out += [
        Section("agent", "`[agent]`", sc["agent"].doc, tuple(arows)),
        Section("agent.reward", "`[agent.reward]`", agent["reward"].doc, _rows(RewardSpec)),
        Section("logging", "`[logging]`", sc["logging"].doc, _rows(LoggingSpec)),
        Section("metrics", "`[metrics]`", sc["metrics"].doc, _rows(MetricsSpec)),
        Section(
            "checks",
            "`[checks]`",
            sc["checks"].doc,
            tuple(Row(k, "number", "absent", v) for k, v in CHECK_KEYS.items()),
        ),
    ]
    return tuple(out)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def reference_table() -> str:
    """Markdown reference of every scenario-file key: type (and unit), default and meaning."""
    lines: list[str] = []
    for s in sections():
        lines += [
            f"#### {s.title}",
            "",
            s.intro,
            "",
            "| key | type | default | meaning |",
            "|---|---|---|---|",
        ]
        lines += [
            f"| `{r.key}` | {_cell(r.type)} | {_cell(r.default)} | {_cell(r.meaning)} |" for r in s.rows
        ]
        lines.append("")
    return "\n".join(lines).rstrip("\n") + "\n"
