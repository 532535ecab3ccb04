"""The documentation matches the code it describes."""

import dataclasses
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco.plant.contacts import PhysicsSpec
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.plant.thrusters import ThrusterParams
from auv_mujoco.scenario import load
from auv_mujoco.scenario.fields import field_specs
from auv_mujoco.scenario.model import (
    CHECK_KEYS,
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
from auv_mujoco.scenario.reference import reference_table, sections
from auv_mujoco.world.currents import CurrentParams
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.leaders import TRAJECTORY_KINDS, Offset
from auv_mujoco.world.network_params import (
    ChannelParams,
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
from controllers.safety import SafetyParams

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_reference_page_is_generated_from_the_code():
    page = (ROOT / "docs" / "scenario-reference.md").read_text()
    assert page.strip() == reference_table().strip(), (
        "docs/scenario-reference.md is stale: regenerate it with `auv-mujoco scenarios --reference > "
        "docs/scenario-reference.md`"
    )


def test_scenario_reference_page_is_exactly_the_generator_output():
    """Byte for byte (the command prints the table and one newline), not only up to surrounding blanks."""
    page = (ROOT / "docs" / "scenario-reference.md").read_text()
    assert page == reference_table() + "\n"


SECTION_TABLES = {
    "simulation": SimulationSpec,
    "physics": PhysicsSpec,
    "vehicle": VehicleParams,
    "vehicle.thrusters": ThrusterParams,
    "disturbance": DisturbanceParams,
    "current": CurrentParams,
    "controller.gains": Gains,
    "controller.neural": NeuralConfig,
    "controller.initial": InitialState,
    "controller.safety": SafetyParams,
    "agent": AgentSpec,
    "agent.reward": RewardSpec,
    "logging": LoggingSpec,
    "metrics": MetricsSpec,
}
"""The tables the loader reads with the unknown-key check of one dataclass's fields (load._section)."""


def _accepted_keys() -> dict[str, set[str]]:
    """Every key the loader accepts, per table, from the very lists its unknown-key checks use."""
    sub_tables = {"controller": {"gains", "neural", "initial", "safety"}, "agent": {"reward"}}
    accepted = {table: set(field_specs(cls)) - sub_tables.get(table, set()) for table, cls in SECTION_TABLES.items()}
    accepted[""] = {"name", "description"}  # the other top-level keys are tables, checked below
    accepted["followers"] = set(load.FOLLOWER_KEYS)
    own_path = {k for cls in TRAJECTORY_KINDS.values() for k in field_specs(cls)}
    accepted["leaders"] = set(load.SHARED_LEADER_KEYS) | {"kind"} | own_path
    accepted["paths.<name>"] = {"kind"}
    for kind, cls in TRAJECTORY_KINDS.items():
        accepted[f"paths.<name>:{kind}"] = set(field_specs(cls))
    accepted["network"] = set(load.NETWORK_KEYS)
    from auv_mujoco.world.network_params import LatencyParams, LossParams, QuantizationParams

    for table, cls in (("network.latency", LatencyParams), ("network.loss", LossParams),
                       ("network.quantization", QuantizationParams), ("network.medium", MediumParams)):
        accepted[table] = set(field_specs(cls))
    accepted["network.senders.<name>"] = {"broadcast_period_s", "broadcast_jitter_s"}
    accepted["network.links"] = set(load.LINK_KEYS)
    accepted["network.events"] = set(load.EVENT_KEYS)
    accepted["network.topologies"] = set(load.TOPOLOGY_KEYS)
    accepted["controller"] = set(load.CONTROLLER_KEYS) - sub_tables["controller"]
    accepted["checks"] = set(CHECK_KEYS)
    return accepted


def _documented() -> tuple[dict[str, dict[str, str]], dict[str, str]]:
    """(meaning of every documented key, per table; intro of every documented table)."""
    keys: dict[str, dict[str, str]] = {}
    intros: dict[str, str] = {}
    for s in sections():
        table = f"{s.table}:{s.kind}" if s.kind else s.table
        intros[s.table] = intros.get(s.table) or s.intro
        for r in s.rows:
            keys.setdefault(table, {})[r.key] = r.meaning
    # a leader's own path takes the keys of its kind (documented in the path-kind sections)
    for kind in TRAJECTORY_KINDS:
        for k, meaning in keys[f"paths.<name>:{kind}"].items():
            keys["leaders"].setdefault(k, meaning)
    return keys, intros


def test_every_key_the_loader_accepts_has_a_meaning_and_no_other_key_is_documented():
    keys, intros = _documented()
    accepted = _accepted_keys()
    assert set(keys) == set(accepted)
    for table, names in accepted.items():
        assert set(keys[table]) == names, table
        for k in names:
            assert keys[table][k].strip(), f"{table}.{k} has no meaning"
    for table in load.TOP_KEYS:  # every top-level table has a section with an introduction
        if table in ("name", "description"):
            continue
        name = "paths.<name>" if table == "paths" else table
        assert intros.get(name, "").strip(), f"[{table}] has no section"


NETWORK_CLASSES = [NetworkSpec, ChannelParams, LatencyParams, LossParams, QuantizationParams, SenderParams, LinkParams,
                   NetworkEvent, TopologySpec, MediumParams]

DOCUMENTED_CLASSES = [
    Scenario,
    FollowerSpec,
    LeaderSpec,
    ControllerSpec,
    Offset,
    *TRAJECTORY_KINDS.values(),
    *SECTION_TABLES.values(),
    *NETWORK_CLASSES,
]


@pytest.mark.parametrize("cls", DOCUMENTED_CLASSES, ids=lambda c: c.__name__)
def test_every_scenario_field_carries_its_meaning_beside_it(cls):
    """The meaning lives in the field's metadata (not in a table elsewhere); a unit, when given, is a string."""
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        assert isinstance(f.metadata.get("doc"), str) and f.metadata["doc"].strip(), f"{cls.__name__}.{f.name}"
        assert isinstance(f.metadata.get("unit", ""), str), f"{cls.__name__}.{f.name}"


PAGE_SECTIONS = [
    ("Top level", Scenario, ("followers", "leaders", "current", "controller", "network", "simulation", "physics",
                             "logging", "metrics", "checks", "agent")),
    ("`[simulation]`", SimulationSpec, ()),
    ("`[physics]`", PhysicsSpec, ()),
    ("`[vehicle]`", VehicleParams, ()),
    ("`[[vehicle.thrusters]]`", ThrusterParams, ()),
    ("`[disturbance]`", DisturbanceParams, ()),
    ("`[current]`", CurrentParams, ()),
    ("`[[followers]]`", FollowerSpec, ()),
    *((f'Path kind `"{kind}"`', cls, ()) for kind, cls in TRAJECTORY_KINDS.items()),
    ("`[[leaders]]`", Offset, ()),
    ("`[network]`", NetworkSpec, ()),
    ("`[network.latency]` (also in `[[network.links]]`)", LatencyParams, ()),
    ("`[network.loss]` (also in `[[network.links]]`)", LossParams, ()),
    ("`[network.quantization]`", QuantizationParams, ()),
    ("`[network.senders.<name>]`", SenderParams, ()),
    ("`[[network.links]]`", LinkParams, ()),
    ("`[[network.events]]`", NetworkEvent, ()),
    ("`[[network.topologies]]`", TopologySpec, ()),
    ("`[network.medium]`", MediumParams, ()),
    ("`[controller]`", ControllerSpec, ("gains", "neural", "initial", "safety")),
    ("`[controller.gains]`", Gains, ()),
    ("`[controller.neural]`", NeuralConfig, ()),
    ("`[controller.initial]`", InitialState, ()),
    ("`[controller.safety]`", SafetyParams, ()),
    ("`[agent]`", AgentSpec, ("reward",)),
    ("`[agent.reward]`", RewardSpec, ()),
    ("`[logging]`", LoggingSpec, ()),
    ("`[metrics]`", MetricsSpec, ()),
]
"""Each table of the reference page (its heading) and the dataclass whose fields are its keys, but the fields
that are tables of their own (their sections are checked on their own)."""


def _page_defaults() -> dict[str, dict[str, str]]:
    """heading -> key -> the default cell, read off docs/scenario-reference.md."""
    out: dict[str, dict[str, str]] = {}
    heading = None
    for line in (ROOT / "docs" / "scenario-reference.md").read_text().splitlines():
        if line.startswith("#### "):
            heading = line[5:]
            out[heading] = {}
        elif line.startswith("| `") and heading is not None:
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            out[heading][cells[0].strip("`")] = cells[2]
    return out


def _file_fields(cls):
    """(file key, field) of cls's table, read off the dataclass fields' metadata (key, inline)."""
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.metadata.get("inline"):
            yield from _file_fields(f.default_factory)
        elif f.metadata.get("key", f.name) is not None:
            yield f.metadata.get("key", f.name), f


def _toml_form(v):
    if dataclasses.is_dataclass(v):
        return {}  # a sub-table: every key at its own default (an empty table)
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, (list, tuple)):
        return [_toml_form(x) for x in v]
    return v


def test_every_default_on_the_reference_page_is_the_dataclass_default():
    """The default column states what the dataclass field defaults to: "required" for a field without one,
    "absent" for None, else a TOML value (read back with tomllib) equal to the default; an empty array may be
    written as an empty table (a table of named entries, e.g. network.senders)."""
    page = _page_defaults()
    others = {"`[[leaders]]`": {"name", "kind"}, "`[network]`": {"edges"}}  # keys that are not the class's fields
    for heading, cls, tables in PAGE_SECTIONS:
        rows = page[heading]
        checked = {key for key, _ in _file_fields(cls) if key not in tables}
        assert set(rows) == checked | others.get(heading, set()), heading  # every row is checked below
        for key, f in _file_fields(cls):
            if key in tables:
                continue
            cell = rows[key]
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                assert cell.startswith("required"), (heading, key, cell)
                continue
            want = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            if want is None:
                assert cell == "absent", (heading, key, cell)
                continue
            m = re.match(r"`([^`]*)`", cell)
            assert m, (heading, key, cell)
            got = tomllib.loads(f"v = {m.group(1)}")["v"]
            want = _toml_form(want)
            assert got == want or (want == [] and got == {}), (heading, key, cell, want)
            assert type(got) is type(want) or (want == [] and got == {}), (heading, key, cell, want)
    assert page["`[network]`"]["edges"] == "required"  # Scenario.edges, read from [network]


def test_units_appear_in_the_reference():
    text = reference_table()
    assert "| `duration_s` | number (s) |" in text
    assert "| `d_lin` | 3 numbers [u, v, r] (N s/m, N s/m, N m s/rad) |" in text
    assert "| `eta0` | 3 numbers [x, y, psi] (m, m, rad) |" in text


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    block = re.search(r"Run the tests[^\n]*\n+```bash\n(.+?)\n```", readme, re.DOTALL)
    assert block, "README.md must show the test command in a bash block after 'Run the tests'"
    command = block.group(1).strip()
    setup, _, test = command.rpartition("&& ")
    assert test.strip() in ci, f"{test!r} not in .ci/run"
    assert "pip install" in setup and "pip install" in ci
    slow = re.search(r"second test command:\n+```bash\n(.+?)\n```", readme, re.DOTALL)
    assert slow, "README.md must show the slow tests' command in a bash block after 'the second test command:'"
    assert "-m slow" in slow.group(1) and slow.group(1).strip() in ci, f"{slow.group(1)!r} not in .ci/run"


def test_readme_images_exist():
    readme = (ROOT / "README.md").read_text()
    for img in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", readme):
        assert (ROOT / img).is_file(), img
