"""Scenario files: every refusal (one line, file and key path), the TOML round trip and the key reference."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib

import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.plant.params import VehicleParams
from auv_mujoco.scenario.load import load_scenario, loads_scenario, parse_scenario, shipped_scenarios
from auv_mujoco.scenario.model import (
    CHECK_KEYS,
    ControllerSpec,
    FollowerSpec,
    LeaderSpec,
    LoggingSpec,
    MetricsSpec,
    Scenario,
    SimulationSpec,
)
from auv_mujoco.scenario.reference import reference_table
from auv_mujoco.scenario.write import dump_scenario, toml_dumps
from auv_mujoco.world.currents import CurrentParams
from auv_mujoco.world.disturbance_kinds import DisturbanceParams
from auv_mujoco.world.leaders import TRAJECTORY_KINDS, Circle, Offset, Sine, StraightLine, WaypointSpline
from controllers.gains import Gains, InitialState, NeuralConfig

BASE = """\
name = "t"

[simulation]
duration_s = 1.0
timestep_s = 0.001
control_period_s = 0.002

[[followers]]
name = "F1"
eta0 = [0.0, 1.0, 0.0]

[[followers]]
name = "F2"
eta0 = [1.0, 0.0, 0.1]

[paths.base]
kind = "sine"
start = [0.0, 0.0]
velocity = [0.5, 0.0]
amplitude_m = 2.0
period_s = 40.0

[[leaders]]
name = "L1"
path = "base"
offset = [3.0, 0.0]

[[leaders]]
name = "L2"
kind = "line"
start = [0.0, 5.0]
velocity = [0.5, 0.0]

[network]
edges = ["F1 <- L1", "F2 <- F1", "F2 <- L2"]

[controller.gains]
k1 = [5.0, 5.0, 5.0]

[checks]
max_hull_distance_m = 0.5
"""

FILE = "bad.toml"


def edit(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


# (id, scenario text, a key path the message must contain, another fragment it must contain)
BAD = [
    ("unknown top-level key", edit('name = "t"\n', 'name = "t"\nbogus = 1\n'), "bogus", "unknown key"),
    (
        "unknown nested key, did you mean",
        edit("duration_s = 1.0", "duraton_s = 1.0"),
        "simulation.duraton_s",
        "did you mean 'duration_s'?",
    ),
    (
        "string for a number",
        edit("duration_s = 1.0", 'duration_s = "long"'),
        "simulation.duration_s",
        "number",
    ),
    ("missing name", edit('name = "t"\n', ""), "name", "required"),
    ("missing follower name", edit('name = "F2"\n', ""), "followers[1].name", "required"),
    ("missing eta0", edit("eta0 = [1.0, 0.0, 0.1]\n", ""), "followers[1].eta0", "required"),
    (
        "eta0 of length 2",
        edit("eta0 = [1.0, 0.0, 0.1]", "eta0 = [1.0, 0.0]"),
        "followers[1].eta0",
        "expected 3 numbers [x, y, psi], got 2",
    ),
    ("nan gain", edit("k1 = [5.0, 5.0, 5.0]", "k1 = [5.0, nan, 5.0]"), "controller.gains.k1", "finite"),
    (
        "inf in a list",
        edit("eta0 = [1.0, 0.0, 0.1]", "eta0 = [1.0, inf, 0.1]"),
        "followers[1].eta0",
        "finite",
    ),
    ("negative gain", edit("k1 = [5.0, 5.0, 5.0]", "k1 = [5, -1, 5]"), "controller.gains.k1", "(5, -1, 5)"),
    (
        "negative mass",
        edit("[[followers]]", "[vehicle]\nm11_kg = -200.0\n\n[[followers]]"),
        "vehicle.m11_kg",
        "> 0",
    ),
    (
        "negative mass override",
        edit('name = "F1"\n', 'name = "F1"\nvehicle = { m22_kg = -1.0 }\n'),
        "followers[0].vehicle.m22_kg",
        "> 0",
    ),
    (
        "unknown override key, did you mean",
        edit('name = "F1"\n', 'name = "F1"\nvehicle = { m22 = 260.0 }\n'),
        "followers[0].vehicle.m22",
        "did you mean 'm22_kg'?",
    ),
    (
        "zero gamma_w",
        edit("[[followers]]", "[disturbance]\ngamma_w = [0.5, 0.0, 0.5]\n\n[[followers]]"),
        "disturbance.gamma_w",
        "> 0",
    ),
    ("zero Gamma", edit("k1 = [5.0, 5.0, 5.0]", "Gamma = 0"), "controller.gains.Gamma", "> 0"),
    (
        "bool instead of number",
        edit("amplitude_m = 2.0", "amplitude_m = true"),
        "paths.base.amplitude_m",
        "boolean",
    ),
    ("negative period", edit("period_s = 40.0", "period_s = -1"), "paths.base.period_s", "> 0"),
    (
        "unknown trajectory kind",
        edit('kind = "line"', 'kind = "zigzag"'),
        "leaders[1].kind",
        "unknown trajectory kind 'zigzag' (known: circle, line, sine, spline)",
    ),
    ("missing trajectory parameter", edit("period_s = 40.0\n", ""), "paths.base.period_s", "required"),
    (
        "unknown trajectory parameter",
        edit("velocity = [0.5, 0.0]\n\n[network]", "velocity = [0.5, 0.0]\nspeed = 2.0\n\n[network]"),
        "leaders[1].speed",
        "unknown key",
    ),
    (
        "unknown path reference",
        edit('path = "base"', 'path = "bsae"'),
        "leaders[0].path",
        "did you mean 'base'?",
    ),
    ("kind and path", edit('path = "base"', 'path = "base"\nkind = "line"'), "leaders[0]", "not both"),
    ("offset as a string", edit("offset = [3.0, 0.0]", 'offset = "3, 0"'), "leaders[0].offset", "2 numbers"),
    (
        "morph without a duration",
        edit("offset = [3.0, 0.0]", "offset = [3.0, 0.0]\noffset_end = [1.0, 0.0]"),
        "leaders[0].morph_duration_s",
        "> 0",
    ),
    ("duplicate follower name", edit('name = "F2"', 'name = "F1"'), "followers[1].name", "duplicate"),
    ("leader named like a follower", edit('name = "L2"', 'name = "F2"'), "leaders[1].name", "duplicate"),
    (
        "name not an identifier",
        edit('name = "F1"', 'name = "F 1"'),
        "followers[0].name",
        "must start with a letter",
    ),
    ("unknown node in an edge", edit('"F2 <- F1"', '"F2 <- F3"'), "network.edges[1]", "unknown node 'F3'"),
    (
        "follower with no path from a leader",
        edit('edges = ["F1 <- L1", "F2 <- F1", "F2 <- L2"]', 'edges = ["F1 <- L1", "F1 <- F2"]'),
        "network.edges",
        "'F2' has no directed path from any leader (Assumption 1)",
    ),
    ("edge into a leader", edit('"F2 <- F1"', '"L1 <- F1"'), "network.edges[1]", "leader 'L1'"),
    ("self-loop", edit('"F2 <- F1"', '"F2 <- F2"'), "network.edges[1]", "self-loop"),
    ("duplicate edge", edit('"F2 <- F1"', '"F1 <- L1"'), "network.edges[1]", "duplicate edge"),
    ("zero edge weight", edit('"F2 <- F1"', '["F2", "F1", 0.0]'), "network.edges[1][2]", "> 0"),
    ("malformed edge", edit('"F2 <- F1"', '"F2 -> F1"'), "network.edges[1]", "malformed"),
    (
        "missing network",
        edit('[network]\nedges = ["F1 <- L1", "F2 <- F1", "F2 <- L2"]\n', ""),
        "network.edges",
        "required",
    ),
    (
        "control period not a multiple of the timestep",
        edit("control_period_s = 0.002", "control_period_s = 0.0015"),
        "simulation.control_period_s",
        "multiple",
    ),
    (
        "unknown integrator",
        edit("duration_s = 1.0", 'duration_s = 1.0\nintegrator = "RK5"'),
        "simulation.integrator",
        "did you mean 'RK4'?",
    ),
    (
        "integer seed as float",
        edit("duration_s = 1.0", "duration_s = 1.0\nseed = 1.5"),
        "simulation.seed",
        "integer",
    ),
    (
        "unknown controller kind",
        edit("[controller.gains]", '[controller]\nkind = "pid"\n\n[controller.gains]'),
        "controller.kind",
        "unknown controller 'pid'",
    ),
    (
        "a table array where a table is expected",
        edit("[controller.gains]", "[[controller.gains]]"),
        "controller.gains",
        "expected a table",
    ),
    (
        "a table where an array of tables is expected",
        'name = "t"\n[followers]\nname = "F1"\n',
        "followers",
        "array of tables",
    ),
    (
        "zero hidden neurons",
        edit("[checks]", "[controller.neural]\nn_hidden = 0\n\n[checks]"),
        "controller.neural.n_hidden",
        ">= 1",
    ),
    (
        "unknown check key",
        edit("max_hull_distance_m = 0.5", "max_hull_distanse_m = 0.5"),
        "checks.max_hull_distanse_m",
        "did you mean 'max_hull_distance_m'?",
    ),
    (
        "negative check bound",
        edit("max_hull_distance_m = 0.5", "max_hull_distance_m = -0.5"),
        "checks.max_hull_distance_m",
        ">= 0",
    ),
    ("logging every 0", edit("[checks]", "[logging]\nevery = 0\n\n[checks]"), "logging.every", ">= 1"),
    (
        "negative current",
        edit("[checks]", "[current]\nspeed_mps = -0.2\n\n[checks]"),
        "current.speed_mps",
        ">= 0",
    ),
    (
        "no leaders",
        BASE[: BASE.index("[[leaders]]")] + BASE[BASE.index("[network]") :],
        "leaders",
        "at least one [[leaders]]",
    ),
]


def test_base_is_valid() -> None:
    sc = loads_scenario(BASE, source=FILE)
    assert sc.follower_names == ("F1", "F2")
    assert sc.leader_names == ("L1", "L2")
    assert sc.simulation.substeps == 2
    assert sc.edges == (("F1", "L1", 1.0), ("F2", "F1", 1.0), ("F2", "L2", 1.0))
    assert sc.checks == {"max_hull_distance_m": 0.5}
    assert isinstance(sc.leaders[0].trajectory, Offset) and isinstance(sc.leaders[1].trajectory, StraightLine)


def test_enough_malformed_cases() -> None:
    assert len({case[0] for case in BAD}) == len(BAD) >= 20


@pytest.mark.parametrize(("text", "key", "fragment"), [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_malformed(text: str, key: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        loads_scenario(text, source=FILE)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{FILE}: ")
    path = msg[len(FILE) + 2 :].split(": ")[0]
    assert path == key or path.startswith((key + "[", key + ".")), msg
    assert fragment in msg, msg


def test_key_path_not_duplicated() -> None:
    with pytest.raises(ConfigError) as info:
        loads_scenario(edit("k1 = [5.0, 5.0, 5.0]", "k1 = [5, -1, 5]"), source="paper.toml")
    assert str(info.value) == "paper.toml: controller.gains.k1: must be > 0 on every axis, got (5, -1, 5)"
    with pytest.raises(ConfigError) as info:
        loads_scenario(edit("[[followers]]", "[current]\ngamma_speed = 0\n\n[[followers]]"), source=FILE)
    assert str(info.value).startswith(f"{FILE}: current.gamma_speed: ")


def test_exact_messages() -> None:
    def msg(text: str) -> str:
        with pytest.raises(ConfigError) as info:
            loads_scenario(text, source="x.toml")
        return str(info.value)

    assert msg(edit("eta0 = [1.0, 0.0, 0.1]", "eta0 = [1.0, 0.0]")) == (
        "x.toml: followers[1].eta0: expected 3 numbers [x, y, psi], got 2"
    )
    assert msg(edit('kind = "line"', 'kind = "zigzag"')) == (
        "x.toml: leaders[1].kind: unknown trajectory kind 'zigzag' (known: circle, line, sine, spline)"
    )
    assert msg(edit("duration_s = 1.0", "duraton_s = 1.0")) == (
        "x.toml: simulation.duraton_s: unknown key (did you mean 'duration_s'?)"
    )


def test_toml_syntax_error_names_the_line() -> None:
    text = BASE.replace("period_s = 40.0", "period_s = = 40.0")
    line = text.splitlines().index("period_s = = 40.0") + 1
    with pytest.raises(ConfigError) as info:
        loads_scenario(text, source=FILE)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(f"{FILE}: line {line}, column ")
    assert "TOML syntax error" in msg


def test_missing_file() -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario("no_such_scenario_xyz")
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(
        "scenario 'no_such_scenario_xyz' not found: not a file, and not a shipped scenario (shipped: "
    )


def test_load_from_file_names_the_file(tmp_path) -> None:
    good = tmp_path / "good.toml"
    good.write_text(BASE)
    sc = load_scenario(good)
    assert sc.source == str(good) and sc.name == "t"
    bad = tmp_path / "bad.toml"
    bad.write_text(edit("period_s = 40.0", "period_s = 0"))
    with pytest.raises(ConfigError) as info:
        load_scenario(str(bad))
    assert str(info.value).startswith(f"{bad}: paths.base.period_s: ")


def test_load_shipped_by_name(tmp_path, monkeypatch) -> None:
    (tmp_path / "demo.toml").write_text(BASE)
    from auv_mujoco import resources

    monkeypatch.setattr(resources, "_data_dir", lambda folder: tmp_path)
    assert shipped_scenarios() == ["demo"]
    assert load_scenario("demo").name == "t"
    (tmp_path / "broken.toml").write_text(edit("period_s = 40.0", "period_s = -2"))
    with pytest.raises(ConfigError, match=r"^broken\.toml: paths\.base\.period_s: "):
        load_scenario("broken")
    with pytest.raises(ConfigError, match=r"\(shipped: broken, demo\)$"):
        load_scenario("nope")


def test_integers_accepted_for_floats_and_defaults_filled() -> None:
    sc = loads_scenario(edit("duration_s = 1.0", "duration_s = 2"))
    assert sc.simulation.duration_s == 2.0 and isinstance(sc.simulation.duration_s, float)
    assert sc.followers[0].nu0 == (0.0, 0.0, 0.0)
    assert sc.followers[0].vehicle == VehicleParams()
    assert sc.controller == ControllerSpec()
    assert sc.logging == LoggingSpec() and sc.metrics == MetricsSpec()


def test_parse_dict_directly() -> None:
    data = tomllib.loads(BASE)
    assert parse_scenario(data) == loads_scenario(BASE)
    data["followers"][0]["eta0"] = (0, 1, 0.0)  # tuples and ints are fine from Python
    assert parse_scenario(data).followers[0].eta0 == (0.0, 1.0, 0.0)
    data["followers"][0]["eta0"] = [0.0, np.inf, 0.0]
    with pytest.raises(ConfigError, match=r"^<string>: followers\[0\]\.eta0\[1\]: must be a finite number"):
        parse_scenario(data)


RICH = """\
name = "rich"
description = "A \\"rich\\" scenario:\\nüberall — tabs\\there"

[simulation]
duration_s = 30
timestep_s = 0.002
control_period_s = 0.01
integrator = "Euler"
seed = 7

[vehicle]
m22_kg = 260.0
d_lin = [60, 90, 40]

[disturbance]
sigma = [10.0, 10.0, 2.0]

[current]
speed_mps = 0.3
direction_rad = 1.2
speed_sigma_mps = 0.05
gamma_speed = 0.1

[[followers]]
name = "F1"
eta0 = [-3.0, 2.0, 0.3]
nu0 = [0.1, 0.0, 0.0]
vehicle = { m11_kg = 210.0, d_quad = [90.0, 190.0, 95.0] }

[[followers]]
name = "F2"
eta0 = [2.0, -3.0, -0.2]
disturbance = { enabled = false, mean = [1.0, 2.0, 3.0] }

[[followers]]
name = "F_3"
eta0 = [0.0, 0.0, 1e-7]

[paths.ring]
kind = "circle"
center = [0.0, 0.0]
radius_m = 20.0
angular_rate_rad_s = 0.05
phase_rad = 0.25

[paths.snake]
kind = "sine"
start = [0.0, 0.0]
velocity = [0.6, 0.1]
amplitude_m = -4.0
period_s = 50.0

[[leaders]]
name = "L1"
path = "ring"
offset = [5.0, 0.0]
offset_end = [8.0, 1.0]
morph_start_s = 10.0
morph_duration_s = 5.0

[[leaders]]
name = "L2"
path = "ring"
offset = [-4.0, 6.0]

[[leaders]]
name = "L3"
path = "snake"
offset = [0.0, -3.0]
heading = 0.5

[[leaders]]
name = "L4"
kind = "spline"
waypoints = [[0.0, 0.0], [10.0, 5.0], [20.0, 0.0]]
times_s = [0.0, 15.0, 30.0]

[[leaders]]
name = "L5"
kind = "line"
start = [1.0, 2.0]
velocity = [0.0, 0.0]
heading = 0.1

[network]
edges = ["F1 <- L1", ["F1", "F2", 0.5], "F2 <- L2", ["F2", "L4", 2], "F_3 <- F2", "F_3 <- L3", "F_3 <- L5"]

[controller]
kind = "ndsc"
nominal_mass_scale = [0.8, 1.2, 1.0]

[controller.gains]
k1 = [4.0, 4.0, 3.0]
Gamma = 5000
k_W = 0

[controller.neural]
n_hidden = 12
activation = "rbf"
nu_scale = [2.0, 2.0, 1.0]

[logging]
every = 5
rerun_rate_hz = 25

[metrics]
settle_fraction = 0.05
transient_s = 5

[checks]
settle_time_s = 20
max_hull_distance_m = 0.25
max_tau_norm_N = 5000.0
"""


def test_rich_scenario_resolves() -> None:
    sc = loads_scenario(RICH)
    f1, f2, f3 = sc.followers
    assert f1.vehicle == VehicleParams(m11_kg=210.0, m22_kg=260.0, d_lin=(60, 90, 40), d_quad=(90, 190, 95))
    assert f3.vehicle == VehicleParams(m22_kg=260.0, d_lin=(60, 90, 40))
    assert f2.disturbance == DisturbanceParams(sigma=(10, 10, 2), mean=(1, 2, 3), enabled=False)
    assert f1.disturbance == DisturbanceParams(sigma=(10, 10, 2))
    assert sc.current == CurrentParams(
        speed_mps=0.3, direction_rad=1.2, speed_sigma_mps=0.05, gamma_speed=0.1
    )
    l1, l2, l3, l4, l5 = (ld.trajectory for ld in sc.leaders)
    assert isinstance(l1, Offset) and l1.base is l2.base and isinstance(l1.base, Circle)
    assert l1.offset_end_body == (8.0, 1.0) and l1.morph_duration_s == 5.0
    assert isinstance(l3.base, Sine) and l3.heading == 0.5
    assert isinstance(l4, WaypointSpline) and isinstance(l5, StraightLine)
    assert sc.edges[1] == ("F1", "F2", 0.5) and sc.edges[3] == ("F2", "L4", 2.0)
    assert sc.controller.kind == "ndsc" and sc.controller.gains.Gamma == 5000.0
    assert sc.controller.neural.activation == "rbf"
    assert sc.checks == {"settle_time_s": 20.0, "max_hull_distance_m": 0.25, "max_tau_norm_N": 5000.0}
    assert sc.leaders[0].table["path"] == "ring" and sc.leaders[0].table["base"]["kind"] == "circle"
    assert sc.description == 'A "rich" scenario:\nüberall — tabs\there'


def test_round_trip_rich() -> None:
    sc = loads_scenario(RICH)
    text = dump_scenario(sc)
    back = loads_scenario(text)
    assert back == sc
    assert dump_scenario(back) == text
    t = 12.3
    for a, b in zip(sc.leaders, back.leaders, strict=True):
        for x, y in zip(a.trajectory.evaluate(t), b.trajectory.evaluate(t), strict=True):
            np.testing.assert_array_equal(x, y)
    doc = tomllib.loads(text)
    assert set(doc["paths"]) == {"ring", "snake"}
    assert "vehicle" in doc["followers"][0] and "vehicle" not in doc["followers"][2]


def test_round_trip_python_built() -> None:
    """A scenario built in Python (no TOML table kept) writes out and reads back equal."""
    base = Sine(start=(0.0, 0.0), velocity=(0.7, 0.0), amplitude_m=8.0, period_s=80.0)
    spline = WaypointSpline(
        waypoints=np.array([[0.0, 0.0], [5.0, 1.0], [9.0, 4.0]]), times_s=np.array([0, 7, 15.0])
    )
    morphing = Offset(base=spline, offset_body=(-4.0, -6.0), offset_end_body=(0.0, 0.0), morph_duration_s=3)
    leaders = (
        LeaderSpec("L1", Offset(base=base, offset_body=(6.0, 0.0))),
        LeaderSpec("L2", Offset(base=Sine((0.0, 0.0), (0.7, 0.0), 8.0, 80.0), offset_body=(-4.0, 6.0))),
        LeaderSpec("L3", morphing),
    )
    followers = (
        FollowerSpec("F1", (-3.0, 2.0, 0.3)),
        FollowerSpec("F2", (2.0, -3.0, -0.2), vehicle=VehicleParams(m33_kgm2=90.0)),
    )
    edges = (("F1", "L1", 1.0), ("F1", "F2", 1.0), ("F2", "L2", 1.0), ("F2", "L3", 0.25))
    sc = Scenario(
        "py",
        followers,
        leaders,
        edges,
        controller=ControllerSpec(kind="ndsc", gains=Gains(k1=(1.0, 2.0, 3.0)), neural=NeuralConfig(seed=3)),
        simulation=SimulationSpec(duration_s=20.0, seed=1),
        checks={"max_z1_norm": 1.0},
    )
    text = dump_scenario(sc)
    assert loads_scenario(text) == sc
    assert len(tomllib.loads(text)["paths"]) == 2  # the two equal sines share one path


def test_dump_refuses_unwritable_trajectory() -> None:
    nested = Offset(base=Offset(base=StraightLine((0, 0), (1, 0)), offset_body=(1, 0)), offset_body=(1, 0))
    sc = Scenario(
        "x", (FollowerSpec("F1", (0.0, 0.0, 0.0)),), (LeaderSpec("L1", nested),), (("F1", "L1", 1.0),)
    )
    with pytest.raises(ConfigError, match="no scenario-file form"):
        dump_scenario(sc)


def test_toml_writer_reads_back() -> None:
    doc = {
        "s": 'q"uote\\back\nnl\x01\x7f',
        "key with space": 1,
        "f": [1e-05, -0.0, 1e300, 5e-324, 0.1 + 0.2],
        "b": [True, False],
        "mixed": ["a <- b", ["c", "d", 0.5]],
        "t": {"u": {"v": 1}, "w": [[1, 2], [3]]},
        "aot": [{"x": 1, "inline": {"y": [1.0, 2.0]}}, {"x": 2}],
        "empty": {},
    }
    assert tomllib.loads(toml_dumps(doc)) == doc


def _reference_rows(text: str) -> list[list[str]]:
    rows = []
    for line in text.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            rows.append(cells)
    return rows


REFERENCED = [
    (SimulationSpec, {}, ()),
    (VehicleParams, {}, ()),
    (DisturbanceParams, {}, ()),
    (CurrentParams, {}, ()),
    (Gains, {}, ()),
    (NeuralConfig, {}, ()),
    (InitialState, {}, ()),
    (LoggingSpec, {}, ()),
    (MetricsSpec, {}, ()),
    (ControllerSpec, {}, ("gains", "neural", "initial", "safety")),  # sections of their own, checked above
    (FollowerSpec, {}, ("vehicle", "disturbance")),  # inline overrides (test_reference_table_other_keys)
    (Offset, {"offset_body": "offset", "offset_end_body": "offset_end"}, ("base",)),  # base: the `path` key
    *((cls, {}, ()) for cls in TRAJECTORY_KINDS.values()),
]


@pytest.mark.parametrize(("cls", "rename", "skip"), REFERENCED, ids=[c[0].__name__ for c in REFERENCED])
def test_reference_table_lists_every_field_with_its_default(cls: type, rename: dict, skip: tuple) -> None:
    rows = _reference_rows(reference_table())
    by_key: dict[str, list[list[str]]] = {}
    for r in rows:
        by_key.setdefault(r[0].strip("`"), []).append(r)
    for f in dataclasses.fields(cls):
        if not f.init or f.name in skip:
            continue
        candidates = by_key.get(rename.get(f.name, f.name))
        assert candidates, f"{cls.__name__}.{f.name} missing from the reference"
        assert all(r[3] for r in candidates), f"{cls.__name__}.{f.name} has no meaning"
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            assert any(r[2].startswith("required") for r in candidates)
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if default is None:
            assert any(r[2] == "absent" for r in candidates)
            continue
        expected = list(default) if isinstance(default, tuple) else default
        documented = []
        for r in candidates:
            if r[2].startswith("`"):
                documented.append(tomllib.loads("x = " + r[2].strip("`"))["x"])
        assert expected in documented, (cls.__name__, f.name, documented)


def test_reference_table_other_keys() -> None:
    text = reference_table()
    keys = {r[0].strip("`") for r in _reference_rows(text)}
    for k in ("name", "description", "eta0", "nu0", "vehicle", "disturbance", "path", "offset", "offset_end",
              "morph_start_s", "morph_duration_s", "edges", "kind", "nominal_mass_scale", *CHECK_KEYS):
        assert k in keys, k
    assert all(r[3] for r in _reference_rows(text))


@pytest.mark.parametrize("name", shipped_scenarios())
def test_shipped_scenario_loads_and_round_trips(name: str) -> None:
    sc = load_scenario(name)
    assert loads_scenario(dump_scenario(sc)) == sc
    assert all(math.isfinite(v) for v in sc.checks.values())


def test_the_tables_derived_from_the_dataclasses_accept_the_file_format_keys():
    """The key lists the loader derives from the dataclasses (field names, renamed or inlined through their
    metadata) are the keys of the file format, stated here by hand."""
    from auv_mujoco.scenario import load

    assert set(load.TOP_KEYS) == {"name", "description", "simulation", "vehicle", "disturbance", "current",
                                  "followers", "paths", "leaders", "network", "controller", "logging", "metrics",
                                  "checks", "agent", "physics"}
    assert load.FOLLOWER_KEYS == ("name", "eta0", "nu0", "vehicle", "disturbance", "controller")
    assert load.SHARED_LEADER_KEYS == ("name", "path", "offset", "offset_end", "morph_start_s", "morph_duration_s",
                                       "heading")
    assert load.CONTROLLER_KEYS == ("kind", "params", "nominal_mass_scale", "safety", "gains", "neural", "initial")
    assert load.NETWORK_KEYS == ("edges", "broadcast_period_s", "broadcast_jitter_s", "max_range_m", "latency", "loss",
                                 "quantization", "dwell_s", "hold", "senders", "links", "events", "topologies",
                                 "medium")
    assert load.LINK_KEYS == ("edge", "latency", "loss", "max_range_m")
    assert load.EVENT_KEYS == ("t_s", "kind", "edge", "vehicle")
    assert load.TOPOLOGY_KEYS == ("start_s", "edges")


def test_an_absent_network_key_takes_the_dataclass_default():
    """dwell_s and hold absent from [network] are NetworkSpec's defaults; given, they are read as given."""
    from auv_mujoco.world.network_params import NetworkSpec

    d = tomllib.loads(BASE)
    sc = parse_scenario(d, source="x.toml")
    assert sc.network == NetworkSpec()
    d["network"].update(dwell_s=2.5, hold="dead_reckoning")
    sc = parse_scenario(d, source="x.toml")
    assert (sc.network.dwell_s, sc.network.hold) == (2.5, "dead_reckoning")
    assert dataclasses.replace(sc.network, dwell_s=1.0, hold="zoh") == NetworkSpec()


def test_the_network_writer_has_one_entry_per_network_key_in_field_order():
    """write.py writes [network] from NetworkSpec's file keys: every key has its writer, in the fields' order."""
    from auv_mujoco.scenario import write
    from auv_mujoco.scenario.fields import file_keys
    from auv_mujoco.world.network_params import NetworkSpec

    assert tuple(write._NETWORK_VALUE) == file_keys(NetworkSpec)  # noqa: SLF001


def test_a_scenario_of_the_default_disturbance_is_written_without_its_kind():
    """The paper's disturbance (kind gauss_markov, the default) is written as before kinds existed; a follower of
    another kind names its kind, and one back on the default kind under a table of another names it too."""
    from auv_mujoco.scenario.write import dump_scenario

    text = dump_scenario(load_scenario("paper"))
    assert "[disturbance]\nmean = " in text and 'kind = "gauss_markov"' not in text
    sc = load_scenario("paper")
    wave = DisturbanceParams(kind="sinusoid")
    fol = [dataclasses.replace(f, disturbance=wave) for f in sc.followers]
    fol[0] = dataclasses.replace(fol[0], disturbance=DisturbanceParams())
    mixed = dataclasses.replace(sc, followers=tuple(fol))
    again = loads_scenario(dump_scenario(mixed), source="again.toml")
    assert [f.disturbance for f in again.followers] == [f.disturbance for f in mixed.followers]
