"""Paired comparisons in sweeps ([sweep] pair, pair_reference, pair_metrics, pair_exclude, sample)."""

from __future__ import annotations

import csv
import json

import pyarrow.parquet as pq
import pytest

from auv_mujoco.analysis.summary import compute_summary
from auv_mujoco.errors import ConfigError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import parse_scenario
from auv_mujoco.studies.pairs import pair_summary
from auv_mujoco.sweeps.campaign import run_sweep
from auv_mujoco.sweeps.spec import loads_sweep

TINY = """
[sweep]
base = "paper"
metrics = ["tau_l2", "w_hat_dot_l2", "tau_peak_N", "tau_turns_transient"]
pair = "controller.kind"
pair_reference = "ndsc"
pair_metrics = ["tau_l2", "w_hat_dot_l2"]
sample = { n = 3, seed = 0 }
[set]
"simulation.duration_s" = 0.3
[[axis]]
key = "controller.initial.nu_d"
values = ["alpha", "zero"]
[[axis]]
key = "controller.kind"
values = ["pndsc", "ndsc"]
[[axis]]
key = "simulation.seed"
values = [1, 2]
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("pairs")
    sweep = loads_sweep(TINY)
    outcome = run_sweep(sweep, out, workers=2, progress=False)
    return sweep, outcome, out


def test_sample_keeps_whole_pairs_that_differ_only_in_the_paired_key():
    sweep = loads_sweep(TINY)
    runs = sweep.runs()
    assert sweep.n_runs == len(runs) == 6  # 3 of the 4 (nu_d, seed) cells, each with both laws
    by_pair: dict[str, list] = {}
    for r in runs:
        by_pair.setdefault(r.pair_id, []).append(r)
    assert len(by_pair) == 3
    for pid, members in by_pair.items():
        assert sorted(m.params["controller.kind"] for m in members) == ["ndsc", "pndsc"]
        ref = next(m for m in members if m.params["controller.kind"] == "ndsc")
        assert ref.run_id == pid  # the pair id is the reference run's id
        other = next(m for m in members if m is not ref)
        a, b = json.loads(json.dumps(ref.data)), json.loads(json.dumps(other.data))
        a["controller"]["kind"] = b["controller"]["kind"]
        assert a == b  # nothing else differs, seed included
    # the same sample whatever the run: seeded
    assert [r.run_id for r in loads_sweep(TINY).runs()] == [r.run_id for r in runs]
    other = {r.run_id for r in loads_sweep(TINY.replace("n = 3, seed = 0", "n = 3, seed = 1")).runs()}
    assert other != {
        r.run_id for r in runs
    }  # another seed, another sample (3 of 4 cells: 4 possible samples)


def test_a_pairs_ratio_is_the_ratio_of_the_two_direct_runs(tiny):
    sweep, outcome, out = tiny
    assert outcome.counts == {"ok": 6}
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert {"pair_id", "tau_l2_ratio", "w_hat_dot_l2_ratio"} <= set(table[0])
    with (out / "results.csv").open() as f:
        assert {"pair_id", "tau_l2_ratio"} <= set(next(csv.reader(f)))
    runs = {r.run_id: r for r in sweep.runs()}
    checked = 0
    for row in table:
        if row["controller.kind"] != "pndsc":
            assert row["tau_l2_ratio"] == 1.0 and row["run_id"] == row["pair_id"]
            continue
        direct = {}
        for rid in (row["run_id"], row["pair_id"]):
            result = ClosedLoop(parse_scenario(runs[rid].data, source="paper.toml")).run()
            direct[rid] = compute_summary(result)
        for m in ("tau_l2", "w_hat_dot_l2"):
            want = direct[row["run_id"]][m] / direct[row["pair_id"]][m]
            assert row[m + "_ratio"] == want  # the same deterministic runs: exactly equal
        checked += 1
    assert checked == 3


def test_pair_summary_counts_wins_and_is_written(tiny):
    sweep, outcome, out = tiny
    s = pair_summary(sweep, outcome.records)
    assert [e["metric"] for e in s] == ["tau_l2", "w_hat_dot_l2"]
    for e in s:
        ratios = [r[e["metric"] + "_ratio"] for r in outcome.records if r["controller.kind"] == "pndsc"]
        assert e["overall"]["n"] == 3
        assert e["overall"]["wins"] == pytest.approx(sum(x < 1 for x in ratios) / 3)
        assert e["overall"]["median"] == pytest.approx(sorted(ratios)[1])
    text = (out / "pairs.txt").read_text()
    assert "paired by controller.kind" in text and "tau_l2" in text
    assert (out / "pairs.png").stat().st_size > 10_000
    assert "paired by controller.kind" in (out / "summary.txt").read_text()


def test_pair_exclude_drops_the_ratio_of_a_blown_up_pair(tiny):
    sweep, outcome, _ = tiny
    from auv_mujoco.sweeps.results import results_table

    strict = loads_sweep(
        TINY.replace("sample = {", 'pair_exclude = { metric = "tau_peak_N", above = 1.0 }\nsample = {')
    )
    rows = {
        r["run_id"]: {"status": r["status"], "seed": r["seed"], "metrics": {m: r[m] for m in sweep.metrics}}
        for r in outcome.records
    }
    _, _, records = results_table(strict, strict.runs(), rows)
    assert all(r["tau_l2_ratio"] is None for r in records)  # every run's peak is above 1 N
    s = pair_summary(strict, records)
    assert s[0]["overall"] is None


@pytest.mark.parametrize(
    "change, message",
    [
        ('pair = "controller.kind"', None),
        ('pair = "kind"', "sweep.pair: not an axis name 'kind'"),
        ('pair_reference = "lqr"', "sweep.pair_reference: 'lqr' is not a value of axis 'controller.kind'"),
        ('pair_metrics = ["settle_time_s"]', "sweep.pair_metrics[0]: unknown metric (of sweep.metrics)"),
        ("sample = { n = 0, seed = 0 }", "sweep.sample.n: expected an integer >= 1"),
    ],
)
def test_bad_pairing_is_a_one_line_error(change, message):
    key = change.split(" = ")[0]
    lines = [ln for ln in TINY.splitlines() if not ln.startswith(key + " ")]
    text = "\n".join(lines).replace("[sweep]", "[sweep]\n" + change)
    if message is None:
        loads_sweep(text)
        return
    with pytest.raises(ConfigError) as exc:
        loads_sweep(text)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_zipped_pair_axis_and_missing_reference_are_refused():
    with pytest.raises(ConfigError, match="sweep.pair_reference: required with pair"):
        loads_sweep(TINY.replace('pair_reference = "ndsc"\n', ""))
    zipped = TINY.replace('values = ["pndsc", "ndsc"]', 'values = ["pndsc", "ndsc"]\nzip = "z"').replace(
        "values = [1, 2]", 'values = [1, 2]\nzip = "z"'
    )
    with pytest.raises(ConfigError, match="zip group"):
        loads_sweep(zipped)


@pytest.mark.slow
def test_the_shipped_claims_campaign_loads_with_its_size(expanded_sweep):
    sweep, runs = expanded_sweep("claims_robustness")
    assert sweep.n_runs == 192 and sweep.pair == "controller.kind"
    assert len(runs) == 192 and len({r.pair_id for r in runs}) == 96
