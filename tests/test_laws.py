"""Per-vehicle laws (controllers.interface): loading, isolation, mixed fleets, the example, parity with the fleet law.

The parity tests are bit for bit: a per-vehicle PNDSC object fed by its own inbox runs the same arithmetic as the
batched fleet law (the neighbour sums over the same nodes in the same order; controllers/dsc_law.py), so any
difference is a bug, not rounding.
"""

from __future__ import annotations

import dataclasses
import json
import os
import textwrap
from pathlib import Path

import numpy as np
import pytest

import auv_mujoco.loop.closed_loop as cl
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.fanout import Fanout
from auv_mujoco.scenario.load import load_scenario, loads_scenario
from auv_mujoco.world.graph import build_graph
from controllers.interface import Law, LawError, Measurement, Message
from controllers.registry import make_params, resolve

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "custom_law" / "paper_pd.toml"


def _short(sc, duration_s: float):
    return dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, duration_s=duration_s))


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> list[str]:
    """Names of the arrays that differ (shape, dtype or any bit)."""
    keys = set(a) | set(b)
    return sorted(k for k in keys if k not in a or k not in b or a[k].shape != b[k].shape
                  or a[k].tobytes() != b[k].tobytes())


@pytest.mark.parametrize("native", ["0", "all"])
def test_per_vehicle_pndsc_is_the_fleet_law_bit_for_bit(monkeypatch: pytest.MonkeyPatch, native: str) -> None:
    monkeypatch.setenv("AUV_MUJOCO_NATIVE", native)
    sc = _short(load_scenario("paper"), 1.0)
    fleet = cl.ClosedLoop(sc)
    assert fleet.laws is None and fleet.controller is not None
    a = fleet.run()
    monkeypatch.setattr(cl, "fleet_law", lambda *args: None)  # force one PNDSCLaw object per follower
    per = cl.ClosedLoop(sc)
    assert per.laws is not None and len(per.laws) == 5
    b = per.run()
    assert a.status == b.status == "ok"
    assert per.native == ("loop" if native == "all" else "none")
    assert _same(a.arrays, b.arrays) == []


def test_inbox_arrays_are_the_followers_own_and_read_only() -> None:
    sc = load_scenario("paper")
    g = build_graph(sc.follower_names, sc.leader_names, sc.edges)
    fan = Fanout(g)
    rng = np.random.default_rng(0)
    eta, nu, phi, phid = (rng.normal(size=s) for s in ((5, 3), (5, 3), (3, 3), (3, 3)))
    fan.update(2.0, eta, nu, phi, phid)
    for i, (own, inbox) in enumerate(zip(fan.own, fan.inbox, strict=True)):
        assert np.array_equal(own.eta, eta[i]) and own.t_s == 2.0
        assert own.eta.base.shape == (10,)  # the follower's own buffer: no view of the fleet's arrays
        for view in (own.eta, own.nu, own.tau_applied):
            with pytest.raises(ValueError):
                view[0] = 1.0
            with pytest.raises(ValueError):  # numpy refuses: the base is a read-only buffer
                view.flags.writeable = True
        for name in ("eta", "nu", "tau_applied", "t_s"):
            with pytest.raises(AttributeError):
                setattr(own, name, np.zeros(3))
        senders = {m.sender for m in inbox}
        assert senders == set(g.in_neighbours(sc.follower_names[i]))
        for m in inbox:
            assert m.eta.base.shape == (10,) and not m.eta.flags.writeable
            with pytest.raises(ValueError):
                m.nu.flags.writeable = True
            for name in ("eta", "eta_dot", "nu", "sent_s", "weight", "sender", "leader"):
                with pytest.raises(AttributeError):
                    setattr(m, name, 0.0)

    def seen(i: int) -> list[list[float]]:
        return ([[*m.eta, *m.eta_dot, *m.nu, m.sent_s, m.weight] for m in fan.inbox[i]]
                + [[*fan.own[i].eta, *fan.own[i].nu, fan.own[i].t_s, *fan.own[i].tau_applied]])

    # a non-neighbour's state does not reach follower F1's inbox (F1 hears L1 and F5 only)
    before = seen(0)
    eta2 = eta.copy()
    eta2[1:4] += 100.0  # F2, F3, F4
    fan.update(2.0, eta2, nu, phi, phid)
    assert seen(0) == before
    # a switching topology's weights reach the Messages (read-only for the law, live for the testbed)
    weights = np.arange(sum(len(b) for b in fan.inbox), dtype=float) + 0.5
    fan.set_weights(weights)
    assert [m.weight for box in fan.inbox for m in box] == weights.tolist()


def test_registry_forms_and_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "lawfile.py").write_text(textwrap.dedent("""
        import numpy as np
        from controllers.interface import Law
        class Zero(Law):
            def step(self, own, inbox):
                return np.zeros(3)
        class NotALaw:
            pass
    """))
    (tmp_path / "broken.py").write_text("def oops(:\n")
    assert resolve("lawfile.py:Zero", base_dir=tmp_path).__name__ == "Zero"
    monkeypatch.syspath_prepend(str(tmp_path))
    assert resolve("lawfile:Zero").__name__ == "Zero"  # import path
    assert resolve("pndsc").__name__ == "PNDSCLaw"
    for kind, fragment in (("nope", "unknown controller 'nope'"), ("lawfile.py:NotALaw", "not a controllers"),
                           ("broken.py:X", "cannot import broken.py: SyntaxError"), ("lawfile.py:Missing", "no 'Missing'"),
                           ("missing.py:X", "no such file")):
        with pytest.raises(LawError) as info:
            resolve(kind, base_dir=tmp_path)
        assert str(info.value).startswith("controller.kind: ") and fragment in str(info.value), str(info.value)
        assert "\n" not in str(info.value)
    os.chmod(tmp_path / "lawfile.py", 0o666)
    with pytest.raises(LawError, match="writable by every user"):
        resolve("lawfile.py:Zero", base_dir=tmp_path)


def test_a_law_file_is_refused_when_anyone_else_could_change_it_or_a_folder_above_it(tmp_path: Path) -> None:
    """Every folder from the file up to / counts: a world-writable one (without the sticky bit) or one writable by
    a group that is not the user's own private group lets another user swap the law."""
    import grp

    outer = tmp_path / "outer"
    inner = outer / "inner"
    inner.mkdir(parents=True)
    (inner / "law.py").write_text("import numpy as np\nfrom controllers.interface import Law\n\n\n"
                                  "class Zero(Law):\n    def step(self, own, inbox):\n        return np.zeros(3)\n")
    kind = f"{inner / 'law.py'}:Zero"
    assert resolve(kind).__name__ == "Zero"
    os.chmod(outer, 0o777)  # two levels up, world-writable
    with pytest.raises(LawError, match=f"refusing to run code from .*: {outer} is writable by every user"):
        resolve(kind)
    os.chmod(outer, 0o1777)  # the sticky bit, as /tmp has: others cannot rename what is yours
    assert resolve(kind).__name__ == "Zero"
    os.chmod(outer, 0o755)
    shared = [g.gr_gid for g in grp.getgrall() if g.gr_gid != os.getgid()]
    for gid in shared:  # a group that is not the user's own and that the user may give the folder to
        try:
            os.chown(inner, -1, gid)
            break
        except PermissionError:
            continue
    else:
        pytest.skip("no group other than the user's own to give the folder to (as root, every group works)")
    os.chmod(inner, 0o775)  # writable by another group
    with pytest.raises(LawError, match=f"{inner} is writable by its group"):
        resolve(kind)


def test_entry_points_are_found(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import importlib.metadata as md

    import controllers.registry as reg

    ep = md.EntryPoint(name="example-pd", value="pd_containment:PDContainment", group=reg.ENTRY_POINT_GROUP)
    monkeypatch.syspath_prepend(str(EXAMPLE.parent))
    monkeypatch.setattr(reg, "_entry_points", lambda: {ep.name: ep})
    assert resolve("example-pd").__name__ == "PDContainment"
    assert "example-pd" in {i.name for i in reg.available()}


def test_params_are_validated_with_the_key_named() -> None:
    cls = resolve(f"{EXAMPLE.parent / 'pd_containment.py'}:PDContainment")
    assert make_params(cls, {"k_pos": 2.0}).k_pos == 2.0
    with pytest.raises(LawError, match=r"^controller\.params\.k_vel: must be > 0"):
        make_params(cls, {"k_vel": -1.0})
    with pytest.raises(LawError, match=r"^controller\.params\.gain: unknown parameter"):
        make_params(cls, {"gain": 1.0})


def test_bad_law_input_is_exit_2_with_one_line(tmp_path: Path, cli) -> None:
    text = EXAMPLE.read_text().replace('kind = "pd_containment.py:PDContainment"',
                                       f'kind = "{EXAMPLE.parent / "pd_containment.py"}:PDContainment"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("k_vel = 20.0", "k_vel = -3.0"))
    r = cli("run", bad, "--out", tmp_path / "o", "--no-rrd")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "controller.params.k_vel: must be > 0" in r.stderr
    r = cli("run", "paper", "--controller", "no_such_module:Law", "--out", tmp_path / "o2")
    assert r.returncode == 2 and "cannot import 'no_such_module'" in r.stderr


def test_a_law_that_raises_is_reported_with_its_traceback_and_the_record_kept(tmp_path: Path, cli) -> None:
    (tmp_path / "flaky.py").write_text(textwrap.dedent("""
        import numpy as np
        from controllers.interface import Law
        class Flaky(Law):
            def step(self, own, inbox):
                if own.t_s >= 0.25:
                    raise RuntimeError("my law broke")
                return np.zeros(3)
    """))
    sc = tmp_path / "s.toml"
    sc.write_text((ROOT / "scenarios" / "paper.toml").read_text().replace('kind = "pndsc"', 'kind = "flaky.py:Flaky"'))
    out = tmp_path / "run"
    r = cli("run", sc, "--duration", "1", "--out", out, "--no-rrd")
    assert r.returncode == 5, r.stderr
    assert "the law of F1 raised RuntimeError" in r.stderr and "my law broke" in r.stderr
    assert "flaky.py" in r.stderr and "line 7" in r.stderr  # the user's own traceback
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "law-error"
    t = np.load(out / "trajectory.npz")["t_s"]
    assert len(t) == 250 and t[-1] == pytest.approx(0.249)  # every step before the failing one


MIXED = """
name = "mixed"
[simulation]
duration_s = 1.0
[[followers]]
name = "F1"
eta0 = [-1.0, 0.0, 0.0]
[[followers]]
name = "F2"
eta0 = [-1.0, 1.5, 0.0]
controller = {{ kind = "{law}", params = {{ k_vel = 15.0 }} }}
[[leaders]]
name = "L1"
kind = "line"
start = [0.0, 0.0]
velocity = [0.5, 0.0]
[[leaders]]
name = "L2"
kind = "line"
start = [0.0, 2.0]
velocity = [0.5, 0.0]
[network]
edges = ["F1 <- L1", "F1 <- F2", "F2 <- L2", "F2 <- F1"]
"""


def test_mixed_fleet_records_each_laws_signals_and_round_trips(tmp_path: Path, cli) -> None:
    law = f"{EXAMPLE.parent / 'pd_containment.py'}:PDContainment"
    path = tmp_path / "mixed.toml"
    path.write_text(MIXED.format(law=law))
    sc = load_scenario(path)
    assert sc.mixed and sc.controller_of(1).kind == law and sc.controller_of(1).params == {"k_vel": 15.0}
    r = cli("run", path, "--out", tmp_path / "a")
    assert r.returncode == 0, r.stderr
    a = np.load(tmp_path / "a" / "trajectory.npz")
    assert np.isfinite(a["f_hat"][:, 0]).all() and np.isnan(a["f_hat"][:, 1]).all()  # PNDSC on F1 only
    assert np.isfinite(a["alpha"][:, 1]).all() and np.isnan(a["alpha"][:, 0]).all()  # the example law on F2
    assert (tmp_path / "a" / "recording.rrd").stat().st_size > 0
    r = cli("run", tmp_path / "a" / "scenario.toml", "--out", tmp_path / "b", "--no-rrd")
    assert r.returncode == 0, r.stderr
    b = np.load(tmp_path / "b" / "trajectory.npz")
    assert _same(dict(a), dict(b)) == []


def test_a_follower_override_keeps_the_fleets_params_only_for_the_same_kind() -> None:
    law = f"{EXAMPLE.parent / 'pd_containment.py'}:PDContainment"
    text = MIXED.format(law=law).replace("[simulation]", f'[controller]\nkind = "{law}"\nparams = {{ k_pos = 2.0 }}\n'
                                         "[simulation]")
    sc = loads_scenario(text)
    assert sc.controller_of(1).params == {"k_pos": 2.0, "k_vel": 15.0}
    other = text.replace(f'controller = {{ kind = "{law}", params = {{ k_vel = 15.0 }} }}',
                         'controller = { kind = "pndsc" }')
    assert loads_scenario(other).controller_of(1).params == {}
    with pytest.raises(ConfigError, match=r"followers\[1\]\.controller\.params: pndsc takes no"):
        loads_scenario(other.replace('{ kind = "pndsc" }', '{ kind = "pndsc", params = { x = 1 } }'))


@pytest.mark.slow
def test_the_example_law_through_run_check_sweep_and_the_recording(tmp_path: Path, cli) -> None:
    """The worked example end to end (12 s: the settle time and the steady window after transient_s = 10 s)."""
    out = tmp_path / "run"
    r = cli("run", EXAMPLE, "--duration", "12", "--out", out)
    assert r.returncode == 0, r.stderr
    t = np.load(out / "trajectory.npz")
    assert t["alpha"].shape == (12000, 5, 3) and np.isfinite(t["alpha"]).all()
    from auv_mujoco.sinks.rrd_read import summarize_rrd

    summary = summarize_rrd(out / "recording.rrd")
    assert all(f"/signals/alpha/F{i}" in summary for i in range(1, 6)), summary
    r = cli("check", EXAMPLE, "--duration", "12", "--out", tmp_path / "check", "--no-rrd")
    assert r.returncode == 0 and "0 failed" in r.stdout, r.stdout + r.stderr
    sweep = tmp_path / "s.toml"
    sweep.write_text(textwrap.dedent(f"""
        [sweep]
        name = "pd"
        base = "{EXAMPLE}"
        metrics = ["settle_time_s", "max_hull_distance_m", "tau_peak_N"]
        [set]
        "simulation.duration_s" = 4.0
        [[axis]]
        key = "controller.params.k_vel"
        values = [15.0, 25.0]
    """))
    r = cli("sweep", sweep, "--out", tmp_path / "sw", "--workers", "1")
    assert r.returncode == 0, r.stdout + r.stderr
    rows = [json.loads(x) for x in (tmp_path / "sw" / "rows.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(row["status"] == "ok" for row in rows), rows
    assert rows[0]["metrics"]["tau_peak_N"] != rows[1]["metrics"]["tau_peak_N"]  # the parameter reached the law


def test_law_objects_see_only_their_context() -> None:
    sc = _short(load_scenario(EXAMPLE), 0.01)
    loop = cl.ClosedLoop(sc)
    assert loop.laws is not None
    law = loop.laws[0]
    assert isinstance(law, Law)
    ctx = law.context
    assert ctx.name == "F1" and ctx.neighbours == ("F5", "L1") and ctx.leaders == (False, True)
    # what a law holds refers to plain data only: no loop, plant, graph or fleet array
    for value in vars(law).values():
        assert not isinstance(value, (cl.ClosedLoop, np.ndarray)) or value.size <= 3
    assert isinstance(loop.fanout.own[0], Measurement) and all(isinstance(m, Message) for m in loop.fanout.inbox[0])


@pytest.mark.slow  # three laws compared over a run: the full-length pass (tests/test_controller_override.py runs compare --controllers by default)
def test_compare_runs_a_user_law_beside_the_built_ins(tmp_path: Path, cli) -> None:
    law = f"{EXAMPLE.parent / 'pd_containment.py'}:PDContainment"
    out = tmp_path / "cmp"
    r = cli("compare", "paper", "--controllers", "ndsc", "pndsc", law, "--reference", "pndsc", "--duration", "2",
            "--no-rrd", "--out", out)  # figures on: the laws' declared signals get theirs
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "comparison.json").read_text())
    assert [x["name"] for x in doc["laws"]] == ["ndsc", "pndsc", "pdcontainment"] and doc["reference"] == "pndsc"
    s = doc["summaries"]
    assert doc["ratios"]["pdcontainment"]["tau_peak_N"] == pytest.approx(s["pdcontainment"]["tau_peak_N"]
                                                                        / s["pndsc"]["tau_peak_N"])
    assert (out / "pdcontainment" / "trajectory.npz").is_file()
    assert "alpha" in np.load(out / "pdcontainment" / "trajectory.npz").files
    assert (out / "fig_signal_alpha.png").stat().st_size > 10_000  # the law's own signal, drawn like the others


def test_saturation_aware_pndsc_is_pndsc_when_nothing_saturates() -> None:
    """Without thrusters the applied force is the command (dtau = 0, e = 0): pndsc-sat's steps are PNDSC's."""
    sc = _short(load_scenario("paper"), 0.5)
    a = cl.ClosedLoop(sc.with_overrides(controller="pndsc")).run()
    loop = cl.ClosedLoop(sc.with_overrides(controller="pndsc-sat"))
    assert loop.laws is not None  # never batched: each step needs the vehicle's applied force
    b = loop.run()
    assert all(a.arrays[k].tobytes() == b.arrays[k].tobytes() for k in ("eta", "nu", "tau", "f_hat", "nu_hat"))
    assert np.all(b.arrays["sat_dtau"] == 0.0) and np.all(b.arrays["sat_aux"] == 0.0)


def test_saturation_aware_parameters_are_validated() -> None:
    text = (ROOT / "scenarios" / "paper.toml").read_text().replace('kind = "pndsc"', 'kind = "pndsc-sat"\nparams = { K_e = [5.0, -1.0, 5.0] }')
    with pytest.raises(ConfigError, match=r"controller\.params\.K_e: must be finite and > 0"):
        loads_scenario(text, source="s.toml")
    with pytest.raises(ConfigError, match=r"controller\.params\.k: unknown parameter"):
        loads_scenario(text.replace("K_e = [5.0, -1.0, 5.0]", "k = 1.0"), source="s.toml")
    with pytest.raises(ConfigError, match=r"controller\.params: pndsc takes no"):
        loads_scenario(text.replace('kind = "pndsc-sat"', 'kind = "pndsc"'), source="s.toml")
