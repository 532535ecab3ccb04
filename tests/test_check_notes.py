"""A failed [checks] line says why a measurement is undefined."""

from __future__ import annotations

import pytest


@pytest.mark.parametrize("summary, note", [
    ({"settle_time_s": 1.35, "simulated_s": 3.0, "transient_s": 10.0},
     "the run ends at 3 s, before metrics.transient_s = 10 s"),
    ({"settle_time_s": None, "simulated_s": 3.0, "transient_s": 10.0}, "never settled"),
    ({"settle_time_s": None, "simulated_s": 20.0, "transient_s": 10.0}, "never settled"),
])
def test_an_undefined_steady_state_says_why(summary, note):
    """A run that settled but ended before transient_s has no steady-state window: the check says so, instead of
    "never settled" beside a settle time."""
    from auv_mujoco.analysis.summary import evaluate_checks

    (res,) = evaluate_checks({"status": "ok", "max_z1_norm": None, **summary}, {"max_z1_norm": 0.02})
    assert not res.passed and res.note == note


def test_a_sweep_summary_counts_invalid_combinations_apart_from_errors():
    """The table's run statuses: "invalid" (status failed: the scenario refused the combination) and "error"; no
    column named "fail" beside a list of recorded [checks] failures."""
    from auv_mujoco.sweeps.results import summary_text
    from auv_mujoco.sweeps.spec import load_sweep

    sweep = load_sweep("claims_robustness")
    group = {"axis": "kappa", "value": "1", "split": None, "runs": 7, "ok": 4, "diverged": 1, "failed": 2,
             "error": 0, "metrics": {}}
    head, row = summary_text(sweep, [group]).splitlines()[:2]
    cols = head.split()
    assert cols[:7] == ["axis", "value", "runs", "ok", "div", "invalid", "error"]
    assert row.split()[:7] == ["kappa", "1", "7", "4", "1", "2", "0"]


@pytest.mark.parametrize("psi, ok", [(1e6, True), (-1e6, True), (1.5e6, False), (1e18, False)])
def test_an_initial_heading_beyond_a_million_radians_is_bad_input_naming_it(tmp_path, psi, ok):
    """MuJoCo calls a joint position beyond 1e10 bad (a divergence at t = 0): the loader refuses |psi| > 1e6 rad,
    naming the component; up to it, the run starts."""
    from fixtures.scenario_files import variant

    from auv_mujoco.errors import ConfigError
    from auv_mujoco.loop.closed_loop import ClosedLoop
    from auv_mujoco.scenario.load import load_scenario

    path = variant(tmp_path, "heading", ("eta0 = [-2.86, -0.62, 0.49]", f"eta0 = [-2.86, -0.62, {psi!r}]"))
    if ok:
        r = ClosedLoop(load_scenario(path).with_overrides(duration_s=0.01)).run()
        assert r.status == "ok", r.error
    else:
        with pytest.raises(ConfigError, match=r"followers\[0\]\.eta0\[2\]: a heading of .* rad is beyond \+-1e\+06"):
            load_scenario(path)


def test_a_longer_duration_is_checked_against_assumption_1_like_the_files(tmp_path):
    """The last topology cuts F4 and F5 off the leaders; in a 10 s file it is in force 0.5 s, within
    network.dwell_s = 1 s, so the file is accepted. --duration 20 keeps it for 10.5 s: refused as the file
    with duration_s = 20 is, naming the topology. A shorter --duration (nothing in force longer) is accepted."""
    from fixtures.scenario_files import variant

    from auv_mujoco.errors import ConfigError
    from auv_mujoco.scenario.load import load_scenario

    cut = ('[[network.topologies]]\nstart_s = 9.5\nedges = ["F1 <- L1", "F2 <- L2", "F3 <- L3", "F2 <- F1", '
           '"F4 <- F5", "F5 <- F4"]\n')
    sc = load_scenario(variant(tmp_path, "cut", ("duration_s = 80.0", "duration_s = 10.0"), ("\n[controller]\n",
                                                                                             f"\n{cut}\n[controller]\n")))
    with pytest.raises(ConfigError) as file_says:
        load_scenario(variant(tmp_path, "cut20", ("duration_s = 80.0", "duration_s = 20.0"),
                              ("\n[controller]\n", f"\n{cut}\n[controller]\n")))
    with pytest.raises(ConfigError) as override_says:
        sc.with_overrides(duration_s=20.0)
    why = "network.topologies[0].edges: followers 'F4', 'F5' have no directed path from any leader"
    assert why in str(file_says.value) and why in str(override_says.value)
    assert str(override_says.value).startswith("simulation.duration_s = 20: ")
    assert sc.with_overrides(duration_s=9.8).simulation.duration_s == 9.8
