"""Long runs that fit thanks to ``[logging] every``: the leaders' table is held per window.

ClosedLoop used to evaluate phi, phi_dot and t for every control step at start (n (6 L + 1) floats, 23 GB for
1e5 s at 1 ms with 4 leaders), whatever ``[logging] every`` kept. It now holds a window of two chunks
(closed_loop.LeadersTable); these tests check that the window's values are the one-pass table's bit for bit,
that the memory estimate no longer grows with n for the table, and that a run refused before for its table
alone now runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from auv_mujoco.loop import budget, closed_loop
from auv_mujoco.loop.closed_loop import TABLE_CHUNK, ClosedLoop, LeadersTable
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.world import leaders as leaders_mod
from auv_mujoco.world.leaders import evaluate_all


def test_chunk_sizes_keep_the_one_pass_evaluation_and_the_native_blocks():
    # chunks start at multiples of world.leaders' own piece, so each time goes through the same instructions as in
    # evaluate_all over the whole grid; a native block (<= _BLOCK_MAX) always fits in the window after ensure()
    assert TABLE_CHUNK % leaders_mod._CHUNK_SAMPLES == 0
    assert LeadersTable.capacity >= closed_loop._BLOCK_MAX
    assert budget.LEADERS_STEPS >= 3 * TABLE_CHUNK  # window (2 chunks) + one chunk's evaluation


@pytest.mark.parametrize("dt", [1e-3, 0.01, 0.05, 1e-6, 0.1 + 0.2])
def test_block_time_grid_equals_the_whole_grid_sliced(dt):
    """np.arange(k0, k1) * dt is (np.arange(n) * dt)[k0:k1] element for element (each is float(k) * dt)."""
    n = 3_000_000
    whole = np.arange(n) * dt
    rng = np.random.default_rng(0)
    for k0 in [0, 1, TABLE_CHUNK - 1, TABLE_CHUNK, 2 * TABLE_CHUNK + 17, *rng.integers(0, n - 5000, 20)]:
        k1 = min(n, int(k0) + int(rng.integers(1, 2 * TABLE_CHUNK)))
        np.testing.assert_array_equal(np.arange(k0, k1) * dt, whole[k0:k1])
        assert (np.arange(k0, k1) * dt).tobytes() == whole[k0:k1].tobytes()


def _table_scenario():
    # the shipped 'turning' scenario has leaders that turn (sin/cos of time); paper's leaders are used too
    return [load_scenario(name) for name in ("paper", "turning")]


@pytest.mark.parametrize("scenario", _table_scenario(), ids=lambda s: s.name)
def test_window_equals_the_one_pass_table_bit_for_bit(scenario):
    trajectories = [ld.trajectory for ld in scenario.leaders]
    dt = scenario.simulation.control_period_s
    n = 5 * TABLE_CHUNK + 123  # several window moves and a short last chunk
    t_all = np.arange(n) * dt
    phi_all, phi_dot_all, _ = evaluate_all(trajectories, t_all)
    table = LeadersTable(trajectories, n, dt)
    rng = np.random.default_rng(1)
    k = 0
    seen = np.zeros(n, dtype=bool)
    while k < n:  # forward in blocks of every size the loop uses (1 .. capacity)
        k1 = min(n, k + int(rng.choice([1, 16, 64, 1000, 4096])))
        table.ensure(k, k1)
        rows = slice(k - table.k_base, k1 - table.k_base)
        assert table.phi[rows].tobytes() == phi_all[k:k1].tobytes()
        assert table.phi_dot[rows].tobytes() == phi_dot_all[k:k1].tobytes()
        assert table.t[rows].tobytes() == t_all[k:k1].tobytes()
        seen[k:k1] = True
        k = k1
    assert seen.all()
    assert table.chunks_evaluated == -(-n // TABLE_CHUNK)  # forward: every chunk evaluated exactly once
    for k in (0, n - 1, 3 * TABLE_CHUNK, 17):  # random access (a restart) moves the window back
        phi, phi_dot, t = table.at(k)
        assert phi.tobytes() == phi_all[k].tobytes() and phi_dot.tobytes() == phi_dot_all[k].tobytes()
        assert t == t_all[k]
    with pytest.raises(IndexError):
        table.ensure(0, TABLE_CHUNK + 1)
    with pytest.raises(IndexError):
        table.ensure(n - 1, n + 1)


@pytest.mark.parametrize("mode", ["all", pytest.param("off", marks=pytest.mark.slow)])  # off: 9 s on numpy
def test_recorded_leaders_and_time_are_the_one_pass_table(mode):
    """A run longer than the window records exactly the one-pass table (native loop and numpy reference)."""
    from auv_mujoco import native

    duration = 30.0 if mode == "all" else 9.0  # 30000 / 9000 steps: past two chunks of 4096
    sc = load_scenario("turning").with_overrides(duration_s=duration, logging_every=7)
    with native.override(mode):
        loop = ClosedLoop(sc)
        res = loop.run()
        assert loop.native == ("loop" if mode == "all" else "none") or not native.info()["available"]
    assert res.status == "ok" and res.steps == loop.n_steps > 2 * TABLE_CHUNK
    t_all, phi_all, phi_dot_all = loop.full_leaders_table()
    a = res.arrays
    assert a["t_s"].tobytes() == t_all[::7].tobytes()
    assert a["leaders_eta"].tobytes() == phi_all[::7].tobytes()
    assert a["leaders_eta_dot"].tobytes() == phi_dot_all[::7].tobytes()
    k = loop.n_steps - 1
    assert all(x.tobytes() == y[k].tobytes() for x, y in zip(loop.leaders_step(k), (phi_all, phi_dot_all)))


def test_the_table_estimate_no_longer_grows_with_the_duration(monkeypatch):
    sc = load_scenario("paper")
    parts = {d: budget.estimate_run(sc.with_overrides(duration_s=d, logging_every=1000)).parts for d in (20, 1e5)}
    assert parts[20]["leaders"] == parts[1e5]["leaders"] < 10e6  # bytes; the old table of 1e5 s: ~30 GB
    # the brief's case: 1e5 s at 1 ms kept 1 in 1000 (1e5 samples) fits in 1 GB; all samples do not
    monkeypatch.setenv("AUV_MUJOCO_MEMORY_LIMIT", "1G")
    long = sc.with_overrides(duration_s=1e5, logging_every=1000)
    budget.check_run(long)
    with pytest.raises(Exception, match=r"simulation\.duration_s.*logging\] every") as err:
        budget.check_run(sc.with_overrides(duration_s=1e5))
    assert "control_period_s" not in str(err.value)


def test_a_long_run_that_fits_only_thinned_runs(tmp_path, cli):
    """Through the CLI: a limit the old whole-run table would exceed, which the thinned record fits, now runs."""
    sc = load_scenario("paper")
    duration, every = 40.0, 100  # 40000 steps: the old table held 40000 rows, the window holds 8192
    thin = budget.estimate_run(sc.with_overrides(duration_s=duration, logging_every=every))
    n, n_l = sc.with_overrides(duration_s=duration).simulation.n_control_steps, len(sc.leaders)
    old_total = thin.total - thin.parts["leaders"] + n * (9 * n_l + 1) * 8.0  # the old estimate (its table: n rows)
    full = budget.estimate_run(sc.with_overrides(duration_s=duration)).total
    limit = (thin.total + old_total) / 2
    assert thin.total < limit < old_total < full  # refused before by the table alone; all samples do not fit
    env = {"AUV_MUJOCO_MEMORY_LIMIT": str(int(limit))}
    run = ["run", "paper", "--duration", duration, "--no-rrd", "--quiet"]
    ok = cli(*run, "--every", every, "--out", tmp_path / "thin", env=env, timeout=300)
    assert ok.returncode == 0, ok.stderr
    with np.load(tmp_path / "thin" / "trajectory.npz") as z:
        assert z["t_s"].shape == (n // every,)
        assert z["t_s"][-1] == (n - every) * sc.simulation.control_period_s
    refused = cli(*run, "--out", tmp_path / "full", env=env, timeout=300)
    assert refused.returncode == 2
    lines = [ln for ln in refused.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--every" in lines[0] and "simulation.duration_s" in lines[0], refused.stderr
    assert "control_period_s" not in lines[0]
    assert not (tmp_path / "full").exists()


def test_more_steps_than_float64_counts_is_refused_with_the_key(tmp_path, cli):
    """The memory no longer bounds a thinned run's length; 1e16 steps (> 2^53) are refused up front (exit 2)."""
    proc = cli("run", "paper", "--duration", "1e13", "--every", 10**15, "--no-rrd", "--out", tmp_path / "m", timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "simulation.duration_s" in lines[0] and "2^53" in lines[0], proc.stderr
    budget.check_steps(load_scenario("paper").with_overrides(duration_s=9e12))  # 9e15 steps: still countable
