"""The memory estimate (auv_mujoco.loop.budget) against what a run really allocates and peaks at.

* the ``record`` part is the recorder's memory map, byte for byte, and ``derived`` the arrays the result adds,
  for the shipped layouts: the batched DSC fleet, a channel, thrusters, per-vehicle laws with declared signals;
* the peak memory of a run (VmHWM, reset once the loop is built) stays between 0.5x and 1x of the estimate above
  the fixed base, for the three parts the estimate once left out: the channel's delivery log, thrusters (their
  record and the wrench parts), a law's declared signal;
* a law declaring a signal too large for the machine, and a sweep axis whose values make one run enormous, are
  refused at once (exit 2, one line) instead of being allocated.
"""

from __future__ import annotations

import json
import mmap
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.loop import budget
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.resources import scenarios_dir
from auv_mujoco.scenario.load import load_scenario

ROOT = Path(__file__).resolve().parents[1]
CUSTOM = ROOT / "examples" / "custom_law" / "paper_pd.toml"

LAW = '''
from dataclasses import dataclass

import numpy as np

from controllers.interface import Law, Signal


@dataclass(frozen=True)
class Params:
    k_pos: float = 1.0
    k_vel: float = 20.0


class Wide(Law):
    """A PD containment law that records a wide signal (a spectrum of BINS bins)."""

    Params = Params
    signals = (Signal("spectrum", (BINS,), "1", "a wide declared signal"), Signal("gain", (), "1", "a scalar"))

    def step(self, own, inbox):
        err = np.zeros(3)
        for msg in inbox:
            d = own.eta - msg.eta
            d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
            err += msg.weight * d
        return -200.0 * err - 100.0 * np.asarray(own.nu)

    def signals_now(self):
        return {"spectrum": np.zeros(BINS), "gain": 1.0}
'''


def wide_law(tmp_path: Path, bins: int) -> Path:
    """A scenario file (the custom-law example) whose law declares a signal of ``bins`` floats per follower."""
    (tmp_path / "wide.py").write_text(LAW.replace("BINS", str(bins)))
    text = CUSTOM.read_text().replace('"pd_containment.py:PDContainment"', '"wide.py:Wide"')
    assert "wide.py:Wide" in text
    path = tmp_path / f"wide{bins}.toml"
    path.write_text(text)
    return path


def dense_channel(tmp_path: Path) -> Path:
    """paper_acoustic with every follower hearing all 7 other vehicles (35 edges), every control step, after a
    fixed 50 ms, nothing lost: the delivery log keeps one row per edge and step."""
    text = (scenarios_dir() / "paper_acoustic.toml").read_text()
    fs, nodes = ["F1", "F2", "F3", "F4", "F5"], ["F1", "F2", "F3", "F4", "F5", "L1", "L2", "L3"]
    edges = ", ".join(f'"{r} <- {s}"' for r in fs for s in nodes if s != r)
    for pattern, new in ((r"edges = \[.*?\]", f"edges = [{edges}]"),
                         (r"broadcast_period_s = 0\.5", "broadcast_period_s = 0.0"),
                         (r"broadcast_jitter_s = 0\.05", "broadcast_jitter_s = 0.0"),
                         (r"latency = \{.*?\}", 'latency = { kind = "fixed", value_s = 0.05 }'),
                         (r"loss = \{.*?\}\n", 'loss = { kind = "none" }\n')):
        text, n = re.subn(pattern, new, text, count=1, flags=re.DOTALL)
        assert n == 1, pattern
    path = tmp_path / "dense.toml"
    path.write_text(text)
    return path


def _map_of(arrays: dict[str, np.ndarray]) -> mmap.mmap:
    base = next(iter(arrays.values()))
    while isinstance(base, np.ndarray):
        base = base.base
    base = base.obj if isinstance(base, memoryview) else base
    assert isinstance(base, mmap.mmap)
    return base


@pytest.mark.parametrize("name", ["paper", "paper_acoustic", "paper_thrusters", "mixed", "custom", "wide"])
def test_the_record_part_is_what_the_recorder_allocates(name, tmp_path):
    source = {"custom": CUSTOM, "wide": None}.get(name, name)
    if name == "wide":
        source = wide_law(tmp_path, 50)
    sc = load_scenario(source).with_overrides(duration_s=0.1, logging_every=3)  # 100 steps: 34 samples
    est = budget.estimate_run(sc)
    loop = ClosedLoop(sc)
    res = loop.run()
    assert res.status == "ok", res.error
    arrays = loop.recorder.arrays
    buf = _map_of(arrays)
    allocated = sum(a.nbytes for a in arrays.values())
    # the map is every array, each padded to a cache line (and at least one page): the estimate is its size
    assert est.parts["record"] == len(buf)
    assert allocated <= len(buf) <= max(allocated + 64 * len(arrays), mmap.PAGESIZE)
    if name == "wide":
        assert arrays["spectrum"].shape == (34, 5, 50) and arrays["gain"].shape == (34, 5)
    # what the result adds after the run: every array not in the map
    in_map = np.frombuffer(buf, dtype=np.uint8)
    added = sum(v.nbytes for v in res.arrays.values() if not np.may_share_memory(v, in_map))
    assert est.parts["derived"] == added
    if loop.channel is not None:  # the log holds at most one row per broadcast of each edge's sender
        rows = len(loop.channel.deliveries()["step"])
        assert budget.CHANNEL_LOG_BYTES * rows <= est.parts["channel"]
    else:
        assert "channel" not in est.parts


_PEAK = """
import json, sys
from pathlib import Path

def status():
    with open("/proc/self/status") as f:
        d = dict(ln.split(":", 1) for ln in f)
    return int(d["VmRSS"].split()[0]) * 1024, int(d["VmHWM"].split()[0]) * 1024

from auv_mujoco.loop import budget
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.loop.run_once import RunDirSink, run_once
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.scenario.write import dump_scenario

sc = load_scenario(sys.argv[1]).with_overrides(duration_s=float(sys.argv[2]), logging_every=int(sys.argv[3]))
est = budget.estimate_run(sc)
loop = ClosedLoop(sc)  # MuJoCo, the plant and the laws: the fixed base
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # VmHWM := VmRSS: the peak from here on
rss0 = status()[0]
out = run_once(sc, [RunDirSink(Path(sys.argv[4]), dump_scenario(sc))], loop=loop)
print(json.dumps({"grown": status()[1] - rss0, "parts": est.parts, "status": out.result.status}))
"""

def test_the_writing_part_is_the_trajectory_writers_chunk():
    from auv_mujoco.sinks.run_dir import WRITE_BACK_BYTES

    assert budget.WRITING_BYTES == WRITE_BACK_BYTES


SLACK_BYTES = 8e6
"""What a run allocates besides its arrays (modules the summary and the writer import, Python objects, the writer's
thread, the allocator's rounding), which the estimate's base covers: measured 3 MB, the same for 0.5 s and 20 s."""


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="needs Linux's /proc/self/clear_refs")
@pytest.mark.parametrize("case", ["channel", "thrusters", "signal"])
def test_the_peak_of_a_run_stays_within_its_estimate(case, tmp_path):
    """The growth of the peak RSS over a run (loop built, then run, summary and trajectory.npz as `run` writes
    them) against the estimate without the base, for the parts once missing: 1e6 rows of delivery log (50 MB),
    the thrusters' record and wrench parts (66 MB), a declared signal of 1000 floats (100 MB).

    Tolerance: the estimate must not be below the peak (an accepted run could then fail), with SLACK_BYTES for
    what is not an array; nor more than 2x above it (it would refuse runs that fit). The record and the derived
    arrays are exact; the log counts every broadcast as kept and the temporaries are ANALYSIS_OVERHEAD of the
    arrays, an upper bound of the 0.17-0.31 measured: 0.88-1.03 of the estimate here."""
    source, duration, every = {
        "channel": (dense_channel(tmp_path), 30.0, 1000),
        "thrusters": ("paper_thrusters", 25.0, 1),
        "signal": (None, 2.5, 1),
    }[case]
    if case == "signal":
        source = wide_law(tmp_path, 1000)
    proc = subprocess.run([sys.executable, "-c", _PEAK, str(source), str(duration), str(every), str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["status"] == "ok"
    parts = got["parts"]
    # the estimate above the fixed base, less what ClosedLoop() allocated before the peak was reset
    estimate = sum(v for k, v in parts.items() if k not in ("base", "network", "thrusters"))
    grown = got["grown"]
    assert grown <= estimate + SLACK_BYTES, (grown, parts)
    assert grown >= 0.5 * estimate, (grown, parts)
    big = {"channel": "channel", "thrusters": "record", "signal": "record"}[case]
    assert parts[big] > 40e6  # the part under test dominates the noise of the process


def one_line(proc) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_a_law_declaring_a_huge_signal_is_refused_naming_it(tmp_path, cli):
    """A declared signal of 1e9 floats per follower and sample (40 TB for 1 s): exit 2 before any allocation,
    naming the law's key, the signal and the estimate, with nothing written."""
    scenario = wide_law(tmp_path, 10**9)
    t0 = time.monotonic()
    proc = cli("run", scenario, "--duration", 1, "--no-rrd", "--out", tmp_path / "run", timeout=60)
    assert time.monotonic() - t0 < 10
    assert proc.returncode == 2, proc.stderr
    line = one_line(proc)
    assert "controller.kind" in line and "'spectrum'" in line and "(1000000000,)" in line, line
    assert re.search(r"would need about [\d.]+ TB of memory", line), line
    assert not (tmp_path / "run").exists()
    # the same estimate as the library's: the loop refuses it before building anything
    with pytest.raises(Exception, match="spectrum"):
        ClosedLoop(load_scenario(scenario).with_overrides(duration_s=1.0))


def test_signals_a_law_declares_in_its_constructor_are_counted(tmp_path):
    """The class declares none; ``__init__`` sets a signal of 1e9 floats on the instance. The estimate before
    any law is built sees the class; the loop checks again with the built laws, before the record exists."""
    decl = '    signals = (Signal("spectrum", (BINS,), "1", "a wide declared signal"), Signal("gain", (), "1", "a scalar"))'
    assert decl in LAW
    law = LAW.replace(decl, "    signals = ()\n\n    def __init__(self, params, context):\n"
                            "        super().__init__(params, context)\n"
                            "        self.signals = (Signal('spectrum', (BINS,), '1'), Signal('gain', (), '1'))")
    (tmp_path / "wide.py").write_text(law.replace("BINS", str(10**9)))
    path = tmp_path / "late.toml"
    path.write_text(CUSTOM.read_text().replace('"pd_containment.py:PDContainment"', '"wide.py:Wide"'))
    sc = load_scenario(path).with_overrides(duration_s=1.0)
    assert budget.record_signals(sc)[0] == {}  # what the class says
    with pytest.raises(ConfigError, match=r"controller.kind.*'spectrum'.*\(1000000000,\)"):
        ClosedLoop(sc)
    (tmp_path / "narrow.py").write_text(law.replace("BINS", "4"))  # a small one is accepted and recorded
    path.write_text(CUSTOM.read_text().replace('"pd_containment.py:PDContainment"', '"narrow.py:Wide"'))
    r = ClosedLoop(load_scenario(path).with_overrides(duration_s=0.02)).run()
    assert r.status == "ok" and r.arrays["spectrum"].shape[1:] == (5, 4)


def test_a_fleet_whose_dense_graph_cannot_fit_is_refused_before_it_is_built(cli):
    """The adjacency is M (M + L) floats: 100 000 followers are 80 GB of it. bench --followers refused it with a
    MemoryError (exit 4), 1e11 followers hung; a scenario's followers are counted the same way."""
    for n in ("100000", "100000000000"):
        t0 = time.monotonic()
        proc = cli("bench", "--followers", n, "--duration", "0.1", "--no-startup", timeout=60)
        assert time.monotonic() - t0 < 20 and proc.returncode == 2, proc.stderr
        line = one_line(proc)
        assert line.startswith(f"auv-mujoco: error: --followers: a fleet of {n} followers would need about "), line
    est = budget.estimate_run(load_scenario("paper"))
    assert est.parts["graph"] == budget.GRAPH_COPIES * 8 * 5 * (5 + 3)


def test_the_estimate_counts_the_laws_declared_signals_and_thrusters():
    """What each part scales with (the estimate from the scenario alone, without running anything)."""
    paper = load_scenario("paper")
    thr = load_scenario("paper_thrusters")
    e_paper, e_thr = budget.estimate_run(paper), budget.estimate_run(thr)
    k, m = paper.simulation.n_control_steps, len(paper.followers)
    n_thr = len(thr.followers[0].vehicle.thrusters)
    # tau_cmd (3) and 2 arrays of n thrusters per follower and sample in the record, 6 wrench parts derived
    assert e_thr.parts["record"] - e_paper.parts["record"] == pytest.approx(8 * k * m * (3 + 2 * n_thr), abs=512)
    assert e_thr.parts["derived"] - e_paper.parts["derived"] == 8 * k * m * 3 * 6
    assert e_thr.parts["thrusters"] == 8 * m * 2**n_thr * n_thr * 3


def test_a_sweep_axis_of_huge_random_integers_is_refused_at_once(tmp_path, cli):
    """`random = {dist = "integers", high = 4e9}` on simulation.duration_s: drawn without an array of the range,
    then refused (exit 2, one line naming the axis) by the estimate of the sweep's largest run."""
    sw = tmp_path / "huge.toml"
    sw.write_text('[sweep]\nbase = "paper"\n[[axis]]\nkey = "simulation.duration_s"\n'
                  'random = { dist = "integers", low = 1, high = 4000000000, n = 3 }\n')
    t0 = time.monotonic()
    proc = cli("sweep", sw, "--out", tmp_path / "s", "--quiet", timeout=60)
    assert time.monotonic() - t0 < 10
    assert proc.returncode == 2, proc.stderr
    line = one_line(proc)
    assert line.count("simulation.duration_s") >= 2 and "its largest with simulation.duration_s = " in line, line
    assert "memory" in line and "TB" in line
    assert not list((tmp_path / "s").glob("runs/*"))


def test_random_integers_are_drawn_without_an_array_of_the_range():
    from auv_mujoco.sweeps.axis_values import random_values

    t0 = time.perf_counter()
    big = random_values({"dist": "integers", "low": 5, "high": 2**62, "n": 3, "seed": 7}, "axis[0].random")
    assert time.perf_counter() - t0 < 1 and len(set(big)) == 3 and all(5 <= v < 2**62 for v in big)
    for low, high, n, seed in ((0, 10, 3, 0), (1, 1001, 40, 3), (-50, 30000, 200, 11)):  # the same draws as before
        old = np.random.default_rng(seed).choice(np.arange(low, high), size=n, replace=False).tolist()
        assert random_values({"dist": "integers", "low": low, "high": high, "n": n, "seed": seed}, "a") == old


@pytest.mark.parametrize("key", ["logging.every", "controller.kind"])
def test_a_sweep_whose_largest_run_cannot_fit_names_the_axis(tmp_path, key, monkeypatch):
    """The largest run combines the worst value of each axis (not the base's): 1e5 s kept 1 in 1000 fits in 4 GB,
    every sample does not; a law declaring a signal of 1e9 floats does not either."""
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.sweeps.spec import load_sweep

    monkeypatch.setenv("AUV_MUJOCO_MEMORY_LIMIT", "4G")
    wide_law(tmp_path, 10**9)
    (tmp_path / "pd_containment.py").write_text((CUSTOM.parent / "pd_containment.py").read_text())
    base = CUSTOM.read_text().replace("every = 1 ", "every = 1000 ")
    assert "every = 1000 " in base
    (tmp_path / "base.toml").write_text(base)
    values = {"logging.every": ("1000", "1"),
              "controller.kind": (f'"{tmp_path}/pd_containment.py:PDContainment"', f'"{tmp_path}/wide.py:Wide"')}[key]

    def sweep(*vals: str):
        path = tmp_path / f"s{len(vals)}.toml"
        path.write_text(f'[sweep]\nbase = "base.toml"\n[set]\n"simulation.duration_s" = 1e5\n[[axis]]\n'
                        f'key = "{key}"\nvalues = [{", ".join(vals)}]\n')
        return load_sweep(path)

    budget.check_sweep(sweep(values[0]), workers=1)  # the base's value alone fits
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        budget.check_sweep(sweep(*values), workers=1)
    assert time.perf_counter() - t0 < 2
    msg = str(err.value)
    largest = values[1].strip('"')
    assert msg.startswith(f"{key}: the sweep (2 runs, 1 at a time; its largest with {key} = {largest}) would "
                          "need about "), msg
    assert "\n" not in msg and "more than the 4.29 GB allowed (AUV_MUJOCO_MEMORY_LIMIT)" in msg, msg
    if key == "controller.kind":
        assert "'spectrum'" in msg, msg
