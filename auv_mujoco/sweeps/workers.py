"""Running a sweep's tasks: one run in a worker (:func:`run_task`), and the backends that spread them.

* ``local``: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` context, one process per
  core. Processes, not threads: MuJoCo's ``mjcb_*`` callbacks are process-global and the plant installs its
  force callback around every ``mj_step``, so two simulations must never share a process.
* ``ray``: the same :func:`run_task` as a Ray task (one CPU each) on a cluster (``ray.init(address=...)``)
  or a local Ray instance.

A backend yields one row per task as each finishes (any order); a KeyboardInterrupt stops the workers and
propagates, so the caller keeps the rows it already has.

Why not ``mujoco.batch`` lock-step (measured on this project's 2-core machine, paper scene):

* ``Batch.step`` refuses a Python ``mjcb_control`` (ValueError "a batch accepts only C callbacks"); the
  native loop's C callback finds its plant (tau, tau_w, masses) through one thread-local pointer, while a
  batch thread steps many simulations in turn. Lock-step would need a callback keyed by ``mjData`` and the
  law run for all copies between two batch steps (one step per call: the law runs every 1 ms): another
  loop, in files this module does not own.
* Even the raw physics does not gain: 8 copies x 5000 steps of the scene without any callback cost
  13.4 us per simulation-step with ``Batch(nthread=1)``, 19.5-22.7 us with ``nthread=2`` (the per-step thread
  hand-off outweighs a 12 us step), against 12.1-15 us for ``mj_step`` on one ``MjData``. A whole native
  closed-loop control step costs 14-21 us, of which the plant is ~70 %.
* Processes run whole runs with no per-step synchronisation: two independent processes each keep their
  single-process speed (1.27-1.30 s per 80 s paper run, against 1.29 s alone, when the host is quiet).

Throughput (runs per minute, paper scenario, best of 3 on a quiet host; the host is shared, so single tries
vary by up to 30 %), 8 runs per sweep, the wall time of the whole ``run_sweep`` call:

    runs of     in one process   sequential (workers=1)   local, 2 workers   ray, local instance, 2
    5 s         620              256                      327 (x1.28)        89
    80 s        44               39.7                     68.7 (x1.73)       43.9

A sequential sweep pays ~1 s to spawn its worker and import MuJoCo; a local Ray instance pays 4-6 s for
``ray.init`` and ~1.4 s to shut down, so Ray pays off on a cluster, not on one machine.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

__all__ = ["RAY_MISSING", "default_workers", "run_local", "run_ray", "run_task"]

RAY_MISSING = "ray is not installed: pip install 'auv-mujoco[ray]'"
FINAL_STATUSES = ("ok", "diverged", "failed")
"""Statuses of a run that is done; "error" (a crash or a bug) is retried when the sweep is resumed."""

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_WORKER_CRASH_RETRIES = 1
_DIED = (
    "the worker process died while running it, twice (a crash, out of memory, or a calling script "
    "without an `if __name__ == '__main__':` guard, which spawned workers need)"
)


def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _one_line(msg: str) -> str:
    return " ".join(str(msg).split())


# ---------------------------------------------------------------------------------------------- one run
def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Validate, simulate and summarise one run; never raises.

    Args:
        task: ``run_id``, ``index``, ``data`` (the scenario TOML dict), ``source`` (its label in error
            messages), ``keep_dir`` (a run directory to write, or None) and ``failure_dir`` (optional: where
            to write the run directory and recording.rrd if the run diverges or breaks a ``[checks]`` bound).

    Returns:
        The row: run_id, index, status ("ok", "diverged", "failed": an invalid combination, "error": an
        unexpected exception, "interrupted"), error (one line or None), seed, wall_time_s (the whole task,
        s) and metrics (every numeric key of compute_summary, None where undefined); for a recorded
        failure also ``recorded`` (its directory) and ``failure`` (diverged / checks failed: names).
    """
    from auv_mujoco.errors import ConfigError
    from auv_mujoco.loop.closed_loop import ClosedLoop
    from auv_mujoco.loop.run_once import run_once
    from auv_mujoco.scenario.load import parse_scenario

    t0 = time.perf_counter()  # after the imports: the first run of a worker is timed like the others
    row: dict[str, Any] = {
        "run_id": task["run_id"],
        "index": task["index"],
        "status": "error",
        "error": None,
        "seed": _seed_of(task["data"]),
        "metrics": {},
    }
    try:
        try:
            scenario = parse_scenario(task["data"], source=task["source"])
            loop = ClosedLoop(scenario)
        except ConfigError as exc:
            row.update(status="failed", error=_one_line(str(exc)))
            return row
        row["seed"] = scenario.simulation.seed
        outputs = _Outputs(task, scenario)
        out = run_once(scenario, [outputs], loop=loop)
        result, summary = out.result, out.summary
        row["status"], row["error"] = result.status, (_one_line(result.error) if result.error else None)
        row["loop_wall_s"] = result.wall_time_s  # the loop alone, for the sweep's efficiency
        row["metrics"] = {
            k: v for k, v in summary.items() if _metric_value(v) and k not in ("seed", "wall_time_s")
        }
        if outputs.failure is not None and task.get("failure_dir"):
            row["recorded"], row["failure"] = task["failure_dir"], outputs.failure["why"]
    except Exception as exc:  # noqa: BLE001  (a bug, a MuJoCo error: a row, not the end of the sweep)
        row.update(status="error", error=_one_line(f"{type(exc).__name__}: {exc}"))
    finally:
        row["wall_time_s"] = time.perf_counter() - t0
    return row


class _Outputs:
    """A sweep run's sink: its run directory (``task["keep_dir"]``, or ``task["failure_dir"]`` for a failure
    worth recording; never for an interrupted run), then the failure's recording."""

    def __init__(self, task: dict[str, Any], scenario: Any) -> None:
        self.task, self.scenario = task, scenario
        self.failure: dict[str, Any] | None = None

    def start(self, loop: Any) -> list[Any]:
        return []

    def ran(self, result: Any) -> None:
        pass

    def finish(self, result: Any, summary: dict[str, Any]) -> None:
        from auv_mujoco.scenario.write import dump_scenario
        from auv_mujoco.sinks.run_dir import write_run_dir

        self.failure = _failure(self.task, self.scenario, result, summary)
        keep = self.task.get("keep_dir") or (self.task.get("failure_dir") if self.failure else None)
        if keep and result.status != "interrupted":
            write_run_dir(result, Path(keep), summary=summary, scenario_toml=dump_scenario(self.scenario))
        if self.failure is not None and self.task.get("failure_dir"):
            _record_failure(self.task, self.scenario, result, self.failure)

    def close(self) -> None:
        pass


def _failure(task: dict[str, Any], scenario: Any, result: Any, summary: dict[str, Any]) -> dict[str, Any] | None:
    """Why a run is a failure worth recording (``task["failure_dir"]`` set): it diverged, or broke a bound
    of the scenario's ``[checks]``; None otherwise (or when not recording failures)."""
    if not task.get("failure_dir") or result.status == "interrupted":
        return None
    from auv_mujoco.analysis.summary import evaluate_checks

    checks = evaluate_checks(summary, scenario.checks) if scenario.checks else []
    broken = [c for c in checks if not c.passed]
    if result.status == "diverged":
        return {"why": "diverged", "checks": checks}
    if broken:
        return {"why": "checks failed: " + ", ".join(c.name for c in broken), "checks": checks}
    return None


def _record_failure(task: dict[str, Any], scenario: Any, result: Any, failure: dict[str, Any]) -> None:
    """Write the failing run's Rerun recording (with its check results as events) into its run directory."""
    from auv_mujoco.scenario.write import dump_scenario
    from auv_mujoco.sinks.rerun_sink import write_recording  # rerun is imported only for a failure

    events = [(result.simulated_s, c.line(), "INFO" if c.passed else "ERROR") for c in failure["checks"]]
    events.append((result.simulated_s, f"sweep run {task['run_id']}: {failure['why']}", "ERROR"))
    write_recording(result, Path(task["failure_dir"]) / "recording.rrd", scenario_text=dump_scenario(scenario),
                    events=events, recording_id=f"{scenario.name}-{task['run_id']}")


def _metric_value(v: Any) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))


def _seed_of(data: Any) -> int | None:
    try:
        seed = data["simulation"]["seed"]
    except (KeyError, TypeError):
        return 0  # the SimulationSpec default
    return seed if isinstance(seed, int) and not isinstance(seed, bool) else None


def _exit_when_orphaned(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    os._exit(1)


def _init_worker(parent_pid: int) -> None:
    """Start a worker process.

    Ctrl-C is the sweep process's to handle; one BLAS thread per process; exit when the sweep process is gone
    (after a SIGKILL nothing else would stop a worker blocked on the pool's queue).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_when_orphaned, args=(parent_pid,), daemon=True, name="orphan-watch").start()
    for var in _THREAD_VARS:
        os.environ.setdefault(var, "1")
    os.environ.setdefault("MUJOCO_GL", "disable")
    # the heavy imports once, as the worker starts (so its first run is timed like the others)
    import auv_mujoco.analysis.summary  # noqa: F401
    import auv_mujoco.loop.closed_loop  # noqa: F401
    import auv_mujoco.scenario.load  # noqa: F401
    import auv_mujoco.scenario.write  # noqa: F401
    import auv_mujoco.sinks.run_dir  # noqa: F401


# ---------------------------------------------------------------------------------------------- local
def run_local(tasks: Sequence[dict[str, Any]], *, workers: int) -> Iterator[dict[str, Any]]:
    """Run the tasks on a pool of spawned processes; yields each row as it finishes.

    With workers == 1 the tasks still run in one worker process (the same code path as in parallel), so
    the rows do not depend on the worker count.

    A worker that dies (a segfault, the OOM killer) breaks the pool: the pool is rebuilt and the tasks that
    were in flight are tried once more; a task in flight at two such deaths is an "error" row.
    """
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("spawn")
    pending = deque(tasks)
    crashes: dict[str, int] = {}
    window = 2 * workers
    while pending:
        pool = ProcessPoolExecutor(
            max_workers=min(workers, len(pending)),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )
        inflight: dict[Any, dict[str, Any]] = {}
        broken = False
        try:
            while (pending or inflight) and not broken:
                while pending and len(inflight) < window:
                    task = pending.popleft()
                    inflight[pool.submit(run_task, task)] = task
                done, _ = wait(list(inflight), timeout=0.5, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = inflight.pop(fut)
                    try:
                        yield fut.result()
                    except BrokenProcessPool:
                        broken = True
                        inflight[fut] = task  # retried below with the others that died with the pool
            if broken:  # every task in flight died with the pool: run each again, once
                for task in inflight.values():
                    crashes[task["run_id"]] = crashes.get(task["run_id"], 0) + 1
                    if crashes[task["run_id"]] > _WORKER_CRASH_RETRIES:
                        yield _error_row(task, _DIED)
                    else:
                        pending.appendleft(task)
                inflight.clear()
        finally:
            if inflight or broken:
                _stop_pool(pool)
            else:
                pool.shutdown(wait=True)


def _stop_pool(pool: Any) -> None:
    """Stop a pool now: drop queued tasks and terminate its processes (a run may take minutes)."""
    procs = list(getattr(pool, "_processes", {}).values())  # no public API for this in concurrent.futures
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


def _error_row(task: dict[str, Any], what: str) -> dict[str, Any]:
    return {
        "run_id": task["run_id"],
        "index": task["index"],
        "status": "error",
        "error": what,
        "seed": _seed_of(task["data"]),
        "metrics": {},
        "wall_time_s": None,
    }


# ---------------------------------------------------------------------------------------------- ray
def _import_ray():
    from auv_mujoco.errors import ConfigError

    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    return ray


def run_ray(
    tasks: Sequence[dict[str, Any]], *, workers: int | None, address: str | None
) -> Iterator[dict[str, Any]]:
    """Run the tasks as Ray tasks (one CPU each); yields each row as it finishes.

    Args:
        tasks: as for :func:`run_task`.
        address: a cluster to join (``ray.init(address=...)``; "auto" finds a local one); None starts a
            local Ray instance for this sweep (with ``workers`` CPUs, default all), shut down at the end.
        workers: at most this many tasks in flight (default: the cluster's CPUs).

    Every node needs the same ``auv-mujoco`` installed; ``--keep-runs`` writes run directories on the
    node that ran each task, so on a multi-node cluster the output folder must be on a shared file system.
    """
    ray = _import_ray()
    import logging

    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False}
        if address:
            kwargs["address"] = address
        else:
            kwargs.update(include_dashboard=False, num_cpus=workers or default_workers())
        ray.init(**kwargs)
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        limit = max(1, min(workers or cpus, cpus))
        remote = ray.remote(num_cpus=1, max_retries=2)(run_task)
        pending = deque(tasks)
        inflight: dict[Any, dict[str, Any]] = {}
        try:
            while pending or inflight:
                while pending and len(inflight) < 2 * limit:
                    task = pending.popleft()
                    inflight[remote.remote(task)] = task
                done, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
                for ref in done:
                    task = inflight.pop(ref)
                    try:
                        yield ray.get(ref)
                    except Exception as exc:  # noqa: BLE001  (its worker died max_retries + 1 times)
                        yield _error_row(task, _one_line(f"ray task failed: {type(exc).__name__}: {exc}"))
        finally:
            for ref in inflight:
                ray.cancel(ref, force=True)
    finally:
        if started_here:
            ray.shutdown()
