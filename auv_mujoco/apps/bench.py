"""`auv-mujoco bench`: what one control step of the closed loop costs, where the time goes, and how it scales.

For a scenario (default ``paper``) it runs the closed loop at the scenario's settings (recording on, as ``run``
does) and reports per control step: the total wall time, its split into plant forces (the force callback),
controller (leaders, measurement, law), MuJoCo step (mj_step without the callback), recording and drawing the
disturbances, the real-time factor, the peak memory of the process (``resource.getrusage().ru_maxrss``: the
resident-set high-water mark, imports included), and, measured in the same process on the same compiled scene
and integrator, the cost of a bare ``mj_step`` and the ratio of the two.

Options add: the fleet-size scaling (``--followers 100 1000``: layered graphs with 1-3 in-neighbours each and a
square of 4 leaders along a sine path, generated as for a large scenario, logged every FLEET_EVERY steps; with the
start-up figures also the whole process of a FLEET_PROCESS_S run of the largest fleet, in a fresh process, against
its loop time, and that process's peak memory), the three implementations of the loop side by side (``--paths``:
Python reference, native forces only, native loop), the Rerun sink (``--rerun``) and the start-up figures, each
from fresh processes: import to the end of the first control step, ``auv-mujoco --help``, and the whole process
of ``auv-mujoco run SCENARIO --no-rrd`` against the loop's own wall time (``--no-startup`` skips them).

The split comes from timers in the loop (C ``clock_gettime`` in the native loop, ``perf_counter`` in Python);
the force callback is timed only in bench runs (``ClosedLoop.profile``), which costs about 2 x 4 clock reads
per step; with ``--rerun`` the sink's update() calls are timed as "observers". What the timers do not cover
(the Python driver between native blocks) is printed as "unaccounted": 2-5 % of the total on an idle machine,
more on a loaded one.
"""

from __future__ import annotations

import argparse
import dataclasses
import ast
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from auv_mujoco.errors import ConfigError

# The CLI imports this module to build its parser for every command: numpy, MuJoCo and the simulation stack are
# imported only when bench runs.
if TYPE_CHECKING:
    from auv_mujoco.scenario.model import Scenario

PARTS = ("forces", "controller", "law", "mujoco", "recording", "disturbances", "observers")
"""The measured parts of a control step, in print order."""

LABELS = {
    "forces": "plant forces (eq. 3 callback, 4 RK4 stages)",
    "controller": "controller (leaders, measure, law)",
    "law": "per-vehicle laws (step(), signals_now())",
    "mujoco": "MuJoCo step (mj_step minus forces)",
    "recording": "recording (Recorder arrays)",
    "disturbances": "disturbances (and current)",
    "observers": "observers (Rerun sink updates)",
    "unaccounted": "unaccounted (Python driver)",
    "total": "total",
}

PATH_LABELS = {"off": "Python reference (numpy law, Python callback)",
               "forces": "native force callback, numpy law",
               "all": "native loop (C law + callback, blocks)"}

REFERENCE_PATH_MAX_S = 10.0
"""--paths: the slower implementations run at most this much simulated time (their cost per step is steady)."""

FLEET_EVERY = 10
"""--followers: the fleets keep one control step in this many (unless --every): a 10 s run of 1000 followers logged
every step would record 2.8 GB."""

FLEET_PROCESS_S = 10.0
"""--followers: simulated time of the fresh-process run of the largest fleet (at most 2 x its loop time as
a whole process, under 2 GB)."""


CHANNEL_RUNS = 3
"""--channels: each channel runs this many times and the fastest counts (the others carry the machine's noise)."""

CHANNEL_MAX_S = 10.0
"""--channels: at most this much simulated time per run (the cost per step is steady)."""

CHANNEL_TARGET = 1.3
"""With a non-ideal channel the paper scenario's control step costs at most this many times the ideal."""


def channel_presets() -> dict[str, Any]:
    """The non-ideal channels --channels times (NetworkSpec each, on the scenario's own edges): the costliest kinds
    (a broadcast at every control step, messages reordered on the way, losses) and an acoustic modem's rate."""
    from auv_mujoco.world.network_params import ChannelParams, LatencyParams, LossParams, NetworkSpec

    return {
        "every control step, fixed 50 ms latency": NetworkSpec(channel=ChannelParams(
            latency=LatencyParams(kind="fixed", value_s=0.05))),
        "every control step, U(0, 0.2) s latency, 30 % loss": NetworkSpec(channel=ChannelParams(
            latency=LatencyParams(kind="uniform", max_s=0.2), loss=LossParams(kind="bernoulli", p=0.3))),
        "10 Hz + 20 ms jitter, range latency, Gilbert-Elliott": NetworkSpec(channel=ChannelParams(
            broadcast_period_s=0.1, broadcast_jitter_s=0.02, latency=LatencyParams(kind="range", processing_s=0.01),
            loss=LossParams(kind="gilbert_elliott", p_good_to_bad=0.2, p_bad_to_good=0.5))),
    }


def channel_cost(base: Scenario) -> list[dict[str, Any]]:
    """Per-step cost of the scenario over the ideal channel, its own channel (when it has one) and the presets:
    the fastest of CHANNEL_RUNS runs each, and its ratio to the ideal one."""
    from auv_mujoco.world.network_params import NetworkSpec

    short = base.with_overrides(duration_s=min(base.simulation.duration_s, CHANNEL_MAX_S))
    runs = {"ideal channel": NetworkSpec()}
    if not base.network.ideal:
        runs["the scenario's own channel"] = base.network
    runs.update(channel_presets())
    rows = []
    for label, spec in runs.items():
        sc = dataclasses.replace(short, network=spec)
        best = min((measure(sc) for _ in range(CHANNEL_RUNS)), key=lambda r: r["per_step_us"]["total"])
        rows.append({"channel": label, "per_step_us": best["per_step_us"]["total"], "native": best["native"],
                     "simulated_s": best["simulated_s"]})
    ideal = rows[0]["per_step_us"]
    for r in rows:
        r["ratio_to_ideal"] = r["per_step_us"] / ideal
    return rows


def format_channels(rows: list[dict[str, Any]]) -> list[str]:
    worst = max(r["ratio_to_ideal"] for r in rows[1:])
    head = (f"channel cost (native: {rows[0]['native']}, {rows[0]['simulated_s']:g} s simulated, fastest of "
            f"{CHANNEL_RUNS} runs each; target <= {CHANNEL_TARGET:g} x the ideal channel):")
    lines = [head]
    for r in rows:
        ratio = "" if r is rows[0] else f"  {r['ratio_to_ideal']:.2f} x"
        lines.append(f"  {r['channel']:<54s} {r['per_step_us']:7.2f} us per control step{ratio}")
    lines.append(f"  worst non-ideal channel: {worst:.2f} x the ideal ({'meets' if worst <= CHANNEL_TARGET else 'misses'}"
                 " the target)")
    return lines


# ---------------------------------------------------------------------------------------------- scenarios
def fleet_scenario(base: Scenario, n_followers: int, *, seed: int = 0) -> Scenario:
    """A fleet of `n_followers` with 4 leaders in a square along a sine path and a layered graph.

    The graph is `graph.layered_graph(n, 4, rng)` (1 to 3 in-neighbours each, drawn from the leaders and the
    followers just before); the leaders' square grows with the fleet (side max(6, 2.1 sqrt(n)) m), the followers
    start on a grid behind it. Controller, simulation, logging and channel settings are the base scenario's (its
    per-edge, per-sender, event and topology entries name its own vehicles and are dropped).
    """
    import numpy as np

    from auv_mujoco.loop import budget
    from auv_mujoco.scenario.model import FollowerSpec, LeaderSpec, Scenario
    from auv_mujoco.world.graph import layered_graph
    from auv_mujoco.world.leaders import Offset, Sine

    if isinstance(n_followers, bool) or not isinstance(n_followers, int) or n_followers < 1:
        raise ConfigError(f"bench: --followers must be integers >= 1, got {n_followers!r}")
    rng = np.random.default_rng(seed)
    budget.check_part_fits("graph", budget.graph_bytes(n_followers, 4), key="--followers",
                           hint="use fewer followers (the graph's adjacency is dense: M (M + 4) floats)",
                           what=f"a fleet of {n_followers} followers")
    graph = layered_graph(n_followers, 4, rng, max_in_degree=3)
    half = 0.5 * max(6.0, 2.1 * math.sqrt(n_followers))  # m
    path = Sine(start=(0.0, 0.0), velocity=(0.7, 0.0), amplitude_m=6.0, period_s=80.0)
    corners = ((half, half), (-half, half), (-half, -half), (half, -half))
    leaders = tuple(LeaderSpec(name=name, trajectory=Offset(base=path, offset_body=c))
                    for name, c in zip(graph.leader_names, corners, strict=True))
    cols = math.ceil(math.sqrt(n_followers))
    spacing = 2.0 * half / max(cols, 1)
    followers = []
    for i, name in enumerate(graph.follower_names):
        r, c = divmod(i, cols)
        x = -half - 2.0 - spacing * r
        y = -half + spacing * (c + 0.5)
        followers.append(FollowerSpec(name=name, eta0=(x, y, float(rng.uniform(-0.3, 0.3)))))
    return Scenario(
        name=f"fleet{n_followers}", followers=tuple(followers), leaders=leaders, edges=graph.edges(),
        description=f"bench fleet: {n_followers} followers, 4 leaders, layered graph (1-3 in-neighbours)",
        controller=base.controller, simulation=base.simulation, logging=base.logging, current=base.current,
        # the base scenario's channel (bench paper_acoustic --followers ...), without what names its own vehicles
        network=dataclasses.replace(base.network, links=(), senders=(), events=(), topologies=()),
    )


# ---------------------------------------------------------------------------------------------- measuring
class _Timed:
    """An observer wrapper that times its update() and finish() calls."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.interval_s = inner.interval_s
        self.update_s = self.finish_s = 0.0

    def update(self, arrays: dict[str, Any], n_recorded: int) -> None:
        t0 = time.perf_counter()
        self.inner.update(arrays, n_recorded)
        self.update_s += time.perf_counter() - t0

    def finish(self, result: Any) -> None:
        t0 = time.perf_counter()
        self.inner.finish(result)
        self.finish_s += time.perf_counter() - t0


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far, MB (ru_maxrss is KiB on Linux, bytes on macOS)."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 2**20 if sys.platform == "darwin" else r / 2**10


def bare_step_us(loop: Any, *, steps: int = 2000, repeats: int = 5) -> float:
    """Median wall time of one bare mj_step (no callback) of the loop's own model from its initial state, us."""
    import mujoco
    import numpy as np

    m = loop.plant.model
    d = mujoco.MjData(m)
    sc = loop.scenario
    eta0 = np.array([f.eta0 for f in sc.followers], dtype=float)
    times = []
    for _ in range(repeats):
        mujoco.mj_resetData(m, d)
        d.qpos[loop.scene.qpos_adr] = eta0
        mujoco.mj_forward(m, d)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, steps)
        times.append((time.perf_counter() - t0) / steps * 1e6)
    return float(np.median(times))


def measure(scenario: Scenario, *, mode: str | None = None, rerun: bool = False) -> dict[str, Any]:
    """Run `scenario` once with the loop implementation `mode` ("all", "forces", "off"; default: what
    AUV_MUJOCO_NATIVE selects) and return the per-step numbers (us)."""
    from auv_mujoco import native
    from auv_mujoco.loop.closed_loop import ClosedLoop

    mode = native.native_mode() if mode is None else mode
    observers = []
    tmp = None
    with native.override(mode):
        loop = ClosedLoop(scenario)
        loop.profile = True
        if rerun:
            from auv_mujoco.sinks.rerun_sink import RerunSink

            tmp = tempfile.TemporaryDirectory(prefix="auv-bench-")
            observers.append(_Timed(RerunSink(scenario, loop.graph, rrd_path=Path(tmp.name) / "bench.rrd",
                                              close_on_finish=True)))
        bare_before = bare_step_us(loop)
        t0 = time.perf_counter()
        result = loop.run(observers=observers)  # its wall time excludes start() (leaders' table, resets)
        setup = time.perf_counter() - t0 - result.wall_time_s - sum(o.finish_s for o in observers)
        bare = min(bare_before, bare_step_us(loop))
    if tmp is not None:
        tmp.cleanup()
    if result.status != "ok":
        raise ConfigError(f"bench: scenario {scenario.name!r} did not run to the end: {result.error}")
    clearance_us = clearance_per_sample_us(result.arrays, loop.hull_semi_axes)
    k = result.steps
    wall = result.wall_time_s
    t = result.timings_s
    # (.get: a loop without some timer, e.g. an older ClosedLoop, leaves that part in "unaccounted")
    per = {
        "forces": t.get("forces", 0.0), "controller": t.get("controller", 0.0), "law": t.get("law", 0.0),
        "mujoco": t.get("plant", 0.0) - t.get("forces", 0.0), "recording": t.get("recording", 0.0),
        "disturbances": t.get("disturbances", 0.0), "observers": sum(o.update_s for o in observers),
    }
    per = {key: v / k * 1e6 for key, v in per.items()}
    total = wall / k * 1e6
    per["unaccounted"] = total - sum(per[p] for p in PARTS)
    substeps = scenario.simulation.substeps
    rec_mb = sum(a.nbytes for a in loop.recorder.arrays.values()) / 2**20
    return {
        "scenario": scenario.name, "mode": mode, "native": getattr(loop, "native", "none"), "followers": len(scenario.followers),
        "leaders": len(scenario.leaders), "controller": scenario.controller.kind,
        "integrator": scenario.simulation.integrator, "timestep_s": scenario.simulation.timestep_s,
        "control_period_s": scenario.simulation.control_period_s, "substeps": substeps,
        "logging_every": scenario.logging.every, "simulated_s": result.simulated_s, "steps": k,
        "wall_s": wall, "start_s": setup, "rerun": rerun,
        "observers_finish_s": sum(o.finish_s for o in observers),
        "timers": sorted(t),
        "per_step_us": {**per, "total": total},
        "real_time_factor": result.simulated_s / wall,
        "bare_mj_step_us": bare, "bare_control_step_us": bare * substeps,
        "ratio_to_bare": total / (bare * substeps),
        "split_sum_us": sum(per[p] for p in PARTS),
        "peak_rss_mb": peak_rss_mb(), "recorded_mb": rec_mb,
        "clearance_per_sample_us": clearance_us, "clearance_over_step": clearance_us / total,
    }


def clearance_per_sample_us(arrays: dict[str, Any], hull_semi_axes: tuple[Any, Any]) -> float:
    """Wall time of the hull clearance (auv_mujoco.analysis.clearance, computed from the record after the run)
    per recorded sample, us: timed again here, on the run's own record."""
    from auv_mujoco.analysis.clearance import clearance_record

    t0 = time.perf_counter()
    clearance_record(arrays["eta"], arrays["leaders_eta"], *hull_semi_axes)
    return (time.perf_counter() - t0) / max(len(arrays["t_s"]), 1) * 1e6


_STARTUP = r"""
import time
t0 = time.perf_counter()
from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.loop.closed_loop import ClosedLoop
loop = ClosedLoop(load_scenario({scenario!r}))
loop.start()
loop.step()
t1 = time.perf_counter()
print(repr((t1 - t0, getattr(loop, "native", "none"))))
"""


def startup_s(scenario: str, *, mode: str = "all") -> tuple[float, str, float]:
    """(import -> end of the first control step, s; what is native; whole process wall time, s), measured in
    a fresh interpreter with the given native mode."""
    from auv_mujoco import native

    env = {**os.environ, native.ENV: {"all": "1", "forces": "forces", "off": "0"}[mode]}
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _STARTUP.format(scenario=scenario)], capture_output=True,
                         text=True, env=env, timeout=300, check=False)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"start-up probe failed: {out.stderr.strip().splitlines()[-1:]}")
    s, what = ast.literal_eval(out.stdout.strip().splitlines()[-1])  # the (float, str) printed by the probe
    return float(s), str(what), wall


_MAIN = "import sys; from auv_mujoco.apps.cli import main; sys.exit(main())"
"""What the `auv-mujoco` console script runs (the same interpreter, so the same installation)."""


def whole_process_s(scenario: str, *, duration_s: float | None = None, mode: str = "all") -> dict[str, float]:
    """The fast-start figures, each in a fresh process: wall time of ``auv-mujoco --help``, and of the whole
    process of ``auv-mujoco run SCENARIO --no-rrd --quiet`` against the loop's own wall time (the "wall time"
    the run prints, wall_time_s of its metrics.json)."""
    from auv_mujoco import native

    env = {**os.environ, native.ENV: {"all": "1", "forces": "forces", "off": "0"}[mode]}

    def timed(*argv: str) -> float:
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", _MAIN, *argv], capture_output=True, text=True, env=env,
                             timeout=600, check=False)
        wall = time.perf_counter() - t0
        if out.returncode != 0:
            raise RuntimeError(f"auv-mujoco {' '.join(argv)} failed: {out.stderr.strip().splitlines()[-1:]}")
        return wall

    help_s = timed("--help")
    with tempfile.TemporaryDirectory(prefix="auv-bench-run-") as tmp:
        extra = () if duration_s is None else ("--duration", repr(float(duration_s)))
        run_s = timed("run", scenario, "--no-rrd", "--quiet", *extra, "--out", tmp)
        loop_s = float(json.loads((Path(tmp) / "metrics.json").read_text())["wall_time_s"])
    return {"help_s": help_s, "run_process_s": run_s, "run_loop_s": loop_s, "run_ratio": run_s / loop_s}


def fleet_process(scenario: Scenario, *, mode: str = "all") -> dict[str, float]:
    """The whole process of ``auv-mujoco run FILE --no-rrd --quiet`` for ``scenario`` (written to a temporary
    scenario file), in a fresh process: its wall time, the loop's own (metrics.json wall_time_s), their ratio and
    the process's peak resident memory (its own ``ru_maxrss``, from ``os.wait4``)."""
    from auv_mujoco import native
    from auv_mujoco.scenario.write import dump_scenario

    env = {**os.environ, native.ENV: {"all": "1", "forces": "forces", "off": "0"}[mode]}
    with tempfile.TemporaryDirectory(prefix="auv-bench-fleet-") as tmp:
        path = Path(tmp) / f"{scenario.name}.toml"
        path.write_text(dump_scenario(scenario))
        argv = [sys.executable, "-c", _MAIN, "run", str(path), "--no-rrd", "--quiet", "--out", str(Path(tmp) / "o")]
        err_path = Path(tmp) / "stderr.txt"
        with open(err_path, "wb") as err:  # a file, not a pipe: nothing can block the child while we wait
            t0 = time.perf_counter()
            proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=err)
            _, status, usage = os.wait4(proc.pid, 0)  # the child's own rusage (RUSAGE_CHILDREN would add all)
            wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            last = err_path.read_text(errors="replace").strip().splitlines()[-1:]
            raise RuntimeError(f"auv-mujoco run {scenario.name} failed: {last}")
        loop_s = float(json.loads((Path(tmp) / "o" / "metrics.json").read_text())["wall_time_s"])
    rss = usage.ru_maxrss / 2**20 if sys.platform == "darwin" else usage.ru_maxrss / 2**10
    return {"followers": len(scenario.followers), "simulated_s": scenario.simulation.duration_s,
            "logging_every": scenario.logging.every, "process_s": wall, "loop_s": loop_s,
            "ratio": wall / loop_s, "peak_rss_mb": rss}


# ---------------------------------------------------------------------------------------------- report
def _fmt_row(label: str, us: float, total: float) -> str:
    return f"  {label:<46}{us:9.2f} us {100.0 * us / total:6.1f} %"


def format_main(r: dict[str, Any]) -> list[str]:
    p = r["per_step_us"]
    law = r["controller"]
    law = law if ":" in law else law.upper()  # a built-in's name in capitals; a user's law as it was given
    head = (f"{r['scenario']}: {r['followers']} followers, {r['leaders']} leaders, {law}, "
            f"{r['integrator']} dt {r['timestep_s'] * 1e3:g} ms, control every {r['control_period_s'] * 1e3:g} ms, "
            f"{r['simulated_s']:g} s = {r['steps']} control steps, recording every {r['logging_every']}")
    lines = [
        head + (", Rerun sink on" if r["rerun"] else ""),
        f"loop implementation: "
        f"{PATH_LABELS.get(r['mode'], r['mode']) if not p.get('law') else 'native loop around per-vehicle Python laws'}"
        f" [native: {r['native']}]",
        "per control step:",
    ]
    timers = set(r.get("timers", ()))
    for key in (*PARTS, "unaccounted"):
        if key == "observers" and not r["rerun"]:
            continue
        if key == "law" and not p.get("law"):
            continue
        if key == "controller" and p.get("law"):
            lines.append(_fmt_row("measurement and inboxes (leaders, C fan-out)", p[key], p["total"]))
            continue
        label = LABELS[key]
        if key == "mujoco" and "forces" not in timers:  # a loop without a force timer (older code)
            label = "plant step (mj_step with the forces)"
        elif key != "mujoco" and key in ("forces", "recording", "disturbances") and key not in timers:
            label = label.split(" (")[0] + " (no timer here)"
        lines.append(_fmt_row(label, p[key], p["total"]))
    lines.append(_fmt_row(LABELS["total"], p["total"], p["total"]))
    rtf = (f"{r['real_time_factor']:9.1f} x ({r['wall_s']:.2f} s wall for {r['simulated_s']:g} s, "
           f"plus {r['start_s']:.2f} s in start())")
    bare = f"{r['bare_mj_step_us']:9.2f} us per physics step ({r['substeps']} per control step)"
    mem = f"{r['peak_rss_mb']:9.0f} MB  (recorded arrays {r['recorded_mb']:.1f} MB)"
    clear = (f"{r['clearance_per_sample_us']:9.2f} us = {r['clearance_over_step']:.2f} x the control step "
             "(target <= 1.2 x)")
    rows = (
        ("  split (measured parts) / total", f"{r['split_sum_us'] / p['total']:9.3f}"),
        ("real-time factor", rtf),
        ("bare mj_step, same scene and integrator", bare),
        ("closed loop / bare mj_step", f"{r['ratio_to_bare']:9.2f} x   (target <= 6 x)"),
        ("peak memory (ru_maxrss of this process)", mem),
        ("hull clearance after the run, per sample", clear),
    )
    if p.get("law"):  # per-vehicle laws: what the loop costs around them (issue target: <= 20 us for 5 followers)
        plant = p["forces"] + p["mujoco"]
        rows += (("per-vehicle laws' own time", f"{p['law']:9.2f} us per control step"),
                 ("loop around them (total - laws - plant)",
                  f"{p['total'] - p['law'] - plant:9.2f} us per control step ({r['followers']} followers)"),)
    lines += [f"{label:<47}{value}" for label, value in rows]
    return lines


def format_paths(rows: list[dict[str, Any]]) -> list[str]:
    ref = next((r for r in rows if r["mode"] == "off"), rows[0])
    header = f"  {'':<48}{'us/step':>9}{'x bare':>8}{'speed-up':>10}{'sim s':>7}"
    lines = ["implementations of the loop (same scenario, same process):", header]
    for r in rows:
        t = r["per_step_us"]["total"]
        lines.append(f"  {PATH_LABELS[r['mode']]:<48}{t:9.1f}{r['ratio_to_bare']:8.1f}"
                     f"{ref['per_step_us']['total'] / t:9.1f}x{r['simulated_s']:7g}")
    return lines


def format_fleet(rows: list[dict[str, Any]]) -> list[str]:
    base = rows[0]
    header = (f"  {'followers':>9}{'us/step':>10}{'forces':>8}{'ctrl':>8}{'mujoco':>8}{'rec':>7}{'x bare':>8}"
              f"{'us/foll.':>9}{'x first':>9}{'RTF':>8}{'rss MB':>8}{'rec MB':>8}{'clear.':>9}{'x step':>7}")
    lines = [f"fleet scaling (layered graph, 1-3 in-neighbours, 4 leaders, recording every {base['logging_every']}):",
             header]
    for r in rows:
        p = r["per_step_us"]
        lines.append(
            f"  {r['followers']:>9}{p['total']:10.1f}{p['forces']:8.1f}{p['controller']:8.1f}{p['mujoco']:8.1f}"
            f"{p['recording']:7.1f}{r['ratio_to_bare']:8.2f}{p['total'] / r['followers']:9.2f}"
            f"{p['total'] / base['per_step_us']['total']:9.2f}{r['real_time_factor']:8.1f}"
            f"{r['peak_rss_mb']:8.0f}{r['recorded_mb']:8.0f}{r['clearance_per_sample_us']:9.0f}"
            f"{r['clearance_over_step']:7.2f}")
    if len(rows) > 1:
        last = rows[-1]
        growth = last["per_step_us"]["total"] / base["per_step_us"]["total"]
        size = last["followers"] / base["followers"]
        lines.append(f"  cost per control step x{growth:.2f} for x{size:g} followers (linear would be x{size:g}; "
                     f"target <= x{1.2 * size:g}, e.g. 1000 followers <= 12 x the cost of 100)")
    lines.append("  clear.: the hull clearance per recorded sample, us (after the run); x step: that over the control "
                 "step (target <= 1.2 x)")
    return lines


def format_fleet_process(r: dict[str, Any]) -> str:
    return (f"whole process, fresh: a {r['simulated_s']:g} s run of {r['followers']} followers recorded every "
            f"{r['logging_every']} steps ('auv-mujoco run FILE --no-rrd') took {r['process_s']:.2f} s for "
            f"{r['loop_s']:.2f} s of loop = {r['ratio']:.2f} x (target <= 2 x); peak memory {r['peak_rss_mb']:.0f} MB "
            "(its ru_maxrss; target < 2 GB)")


# ---------------------------------------------------------------------------------------------- command
def run_bench(args: argparse.Namespace) -> dict[str, Any]:
    """Everything the command measures, as a JSON-able dict (also used by the tests)."""
    import mujoco
    import numpy as np

    from auv_mujoco import native
    from auv_mujoco.scenario.load import load_scenario

    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise ConfigError(f"bench: --duration must be a number > 0, got {args.duration}")
    if args.every is not None and args.every < 1:
        raise ConfigError(f"bench: --every must be an integer >= 1, got {args.every}")
    for n in args.followers or ():
        if n < 1:
            raise ConfigError(f"bench: --followers must be integers >= 1, got {n}")
    base = load_scenario(args.scenario, controller=args.controller).with_overrides(
        duration_s=args.duration, logging_every=args.every)
    out: dict[str, Any] = {"native": native.info(), "python": sys.version.split()[0],
                           "mujoco": mujoco.__version__, "numpy": np.__version__}
    out["main"] = measure(base, rerun=False)
    if args.rerun:
        if not _has_rerun_sink():
            raise ConfigError("bench: --rerun needs auv_mujoco.sinks.rerun_sink.RerunSink, which is not available")
        out["rerun"] = measure(base, rerun=True)
    if args.paths:
        short = base.with_overrides(duration_s=min(base.simulation.duration_s, REFERENCE_PATH_MAX_S))
        out["paths"] = [measure(short, mode="off"), measure(short, mode="forces"), measure(short, mode="all")]
    if args.channels:
        out["channels"] = channel_cost(base)
    if args.followers:
        dur = args.duration if args.duration is not None else REFERENCE_PATH_MAX_S
        every = args.every if args.every is not None else FLEET_EVERY
        fleet_base = base.with_overrides(duration_s=dur, logging_every=every)
        out["fleet"] = [measure(fleet_scenario(fleet_base, n)) for n in args.followers]
        if not args.no_startup:
            big = fleet_scenario(base.with_overrides(duration_s=FLEET_PROCESS_S, logging_every=every),
                                 max(args.followers))
            out["fleet_process"] = fleet_process(big, mode=native.native_mode())
    if not args.no_startup:
        s, what, wall = startup_s(str(args.scenario), mode=native.native_mode())
        out["startup"] = {"import_to_first_step_s": s, "native": what, "process_wall_s": wall,
                          **whole_process_s(str(args.scenario), duration_s=args.duration,
                                            mode=native.native_mode())}
    return out


def format_report(out: dict[str, Any]) -> str:
    from auv_mujoco import native

    info = out["native"]
    lines = [f"auv-mujoco bench (Python {out['python']}, MuJoCo {out['mujoco']}, numpy {out['numpy']})"]
    if info.get("available"):
        if info.get("bitwise"):
            fn = "bit for bit with the numpy reference"
        else:
            fn = "libm for " + ", ".join(k for k, v in info["numpy_math"].items() if not v)
        lines.append(f"native library: {info['path']} (numpy's float64 loops: {fn})")
    else:
        lines.append(f"native code: off ({info.get('reason', native.ENV + '=0')})")
    lines += ["", *format_main(out["main"])]
    if "rerun" in out:
        r, m = out["rerun"], out["main"]
        t, dt = r["per_step_us"]["total"], r["per_step_us"]["total"] - m["per_step_us"]["total"]
        summary = (f"  total {t:.2f} us per control step (+{dt:.2f} us), {r['ratio_to_bare']:.2f} x bare, "
                   f"real-time factor {r['real_time_factor']:.1f} x; of which sink updates "
                   f"{r['per_step_us']['observers']:.2f} us; its finish() {r['observers_finish_s']:.2f} s at the end")
        lines += ["", *format_main(r), "with the Rerun sink (recording to a temporary .rrd):", summary]
    if "paths" in out:
        lines += ["", *format_paths(out["paths"])]
    if "channels" in out:
        lines += ["", *format_channels(out["channels"])]
    if "fleet" in out:
        lines += ["", *format_fleet(out["fleet"])]
    if "fleet_process" in out:
        lines.append(format_fleet_process(out["fleet_process"]))
    if "startup" in out:
        s = out["startup"]
        startup = (f"start-up, fresh process (import -> first control step): {s['import_to_first_step_s']:.2f} s "
                   f"(native: {s['native']}; whole process {s['process_wall_s']:.2f} s; target < 2 s)")
        whole = (f"fast start, fresh processes: 'auv-mujoco --help' {s['help_s']:.2f} s (target < 0.3 s); "
                 f"'auv-mujoco run {out['main']['scenario']} --no-rrd' {s['run_process_s']:.2f} s whole for "
                 f"{s['run_loop_s']:.2f} s of loop = {s['run_ratio']:.2f} x (target <= 1.5 x)")
        lines += ["", startup, whole]
    return "\n".join(lines)


def _has_rerun_sink() -> bool:
    try:
        from auv_mujoco.sinks.rerun_sink import RerunSink  # noqa: F401
    except ImportError:
        return False
    return True


def cmd_bench(args: argparse.Namespace) -> int:
    from auv_mujoco.sinks.run_dir import check_writable_file, guarded_output, write_file_atomic

    path = Path(args.json) if args.json else None
    if path is not None:  # refused now, not after minutes of measuring
        check_writable_file(path, "--json")
    out = run_bench(args)
    print(format_report(out), flush=True)
    if path is not None:
        with guarded_output(f"--json {path}"):
            path.parent.mkdir(parents=True, exist_ok=True)
            write_file_atomic(path, json.dumps(out, indent=2) + "\n")
        print(f"wrote {path}")
    return 0


def build_args(argv: list[str]) -> argparse.Namespace:
    """Parse bench's own arguments, as ``auv-mujoco bench ARGV`` would (for scripts and tests)."""
    p = argparse.ArgumentParser(prog="auv-mujoco")
    register(p.add_subparsers(dest="command"))
    return p.parse_args(["bench", *argv])


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `bench` subcommand to the auv-mujoco parser."""
    b = subparsers.add_parser(
        "bench", help="time the closed loop per control step and compare with a bare mj_step",
        description="Run the closed loop at the scenario's settings (recording on) and print, per control step, "
                    "the total wall time and its split into plant forces, controller, MuJoCo step and recording; "
                    "the real-time factor; the peak memory (ru_maxrss); and the cost of a bare mj_step of the "
                    "same scene and integrator, measured in the same process, with the ratio of the two.",
        epilog="Native code: AUV_MUJOCO_NATIVE=0 runs the Python reference, AUV_MUJOCO_NATIVE=forces only the "
               "compiled force callback (--paths shows all three).",
    )
    b.add_argument("scenario", nargs="?", default="paper", help="scenario file or shipped name (default: paper)")
    b.add_argument("--followers", type=int, nargs="+", metavar="N",
                   help="also time generated fleets of N followers (4 leaders, 1-3 in-neighbours each, recorded every "
                        f"{FLEET_EVERY} steps unless --every), e.g. 100 1000; with the start-up figures also the whole "
                        f"process of a {FLEET_PROCESS_S:g} s run of the largest fleet and its peak memory")
    b.add_argument("--duration", type=float, metavar="S",
                   help="simulated time of each run (default: the scenario's; 10 s for --followers)")
    b.add_argument("--controller", metavar="KIND",
                   help="override the scenario's law (pndsc, ndsc, another built-in, pkg.mod:Class or file.py:Class); "
                        "for a per-vehicle law the split shows the law's own time and the loop around it")
    b.add_argument("--every", type=int, metavar="K", help="record one control step in K (default: the scenario's)")
    b.add_argument("--paths", action="store_true",
                   help=f"also time the Python reference and the forces-only path (at most "
                        f"{REFERENCE_PATH_MAX_S:g} s simulated each): what each native step gains")
    b.add_argument("--channels", action="store_true",
                   help=f"also time the scenario over the ideal channel, its own [network] channel and "
                        f"three costly non-ideal ones (every-step broadcasts, "
                        f"reordering latencies, losses; at most {CHANNEL_MAX_S:g} s simulated, fastest of "
                        f"{CHANNEL_RUNS} runs), with each one's cost over the ideal's (target <= {CHANNEL_TARGET:g} x)")
    b.add_argument("--rerun", action="store_true", help="also time the run with the Rerun sink recording a .rrd")
    b.add_argument("--no-startup", action="store_true",
                   help="skip the fresh-process start-up measurements (first step, --help, whole run)")
    b.add_argument("--json", metavar="PATH", help="also write every number to PATH as JSON")
    b.set_defaults(func=cmd_bench)


__all__ = ["build_args", "channel_cost", "channel_presets", "fleet_process", "fleet_scenario", "format_report", "measure", "register", "run_bench",
           "whole_process_s"]
