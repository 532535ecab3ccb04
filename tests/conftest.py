"""Shared test set-up: headless MuJoCo, and the native core's policy.

The native core (the extension built at install, auv_mujoco.native._core) is what the parity tests check
against the numpy reference. With CI=true (as CI runs) a core that cannot be loaded FAILS every test that needs
it; elsewhere those tests are skipped, but loudly: the report header says why, each skip reason starts with
"NATIVE CORE NOT TESTED" (shown by -ra), and the terminal summary ends with a line counting them.

Which copy is tested: the checkout when it has an in-tree build (``pip install -e .``) or is named in PYTHONPATH;
otherwise, when ``python -m pytest`` from the checkout would shadow an installed copy that has the native core
(a plain ``pip install .``, as CI does), the installed copy. The report header names the copy.
"""

import os
import re
import signal
import subprocess
import sys
import uuid
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "disable")  # before anything imports dm_control

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _has_core(folder: Path) -> bool:
    return any((folder / "auv_mujoco" / "native").glob("_core.*"))


def _installed_copy_shadowed_by_the_checkout() -> bool:
    if _has_core(ROOT):
        return False  # an editable / in-place build: test the checkout
    explicit = {Path(p).resolve() for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p}
    if ROOT in explicit:
        return False  # asked for by name
    return any(Path(e or ".").resolve() != ROOT and _has_core(Path(e or ".").resolve()) for e in sys.path)


if _installed_copy_shadowed_by_the_checkout():
    sys.path[:] = [e for e in sys.path if Path(e or ".").resolve() != ROOT]

IN_CI = os.environ.get("CI", "").strip().lower() == "true"
SKIP_TAG = "NATIVE CORE NOT TESTED"


def release(version: str) -> tuple[int, ...]:
    """A version's release numbers for comparing floors: "1.0" and "1.0.0" are equal, "84.2.1.post1" is (84, 2, 1)."""
    parts = [int(x) for x in re.findall(r"\d+", version)[:3]]
    while parts and parts[-1] == 0:
        parts.pop()
    return tuple(parts)


def tool_module(name: str):
    """A script of tools/ (not a package) loaded as a module, e.g. ``tool_module("make_swarm")``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def native_reason() -> str | None:
    """Why the native core cannot be loaded here (whatever AUV_MUJOCO_NATIVE says), or None."""
    from auv_mujoco import native

    return native.unavailable_reason()


@pytest.fixture(scope="session")
def native_lib():
    """The loaded native core; fails with CI=true, else skips (loudly), when it cannot be loaded."""
    from auv_mujoco import native

    reason = native_reason()
    if reason is not None:
        if IN_CI:
            pytest.fail(f"CI=true and the native core cannot be loaded: {reason}", pytrace=False)
        pytest.skip(f"{SKIP_TAG}: {reason}")
    return native.load()


class Cli:
    """The ``auv-mujoco`` command as a subprocess: the console script next to this interpreter when it is installed
    there, else ``python -m auv_mujoco.apps.cli``.

    ``cli(*args)`` runs it to the end and returns the CompletedProcess (text, stdout and stderr captured, never
    raising on a non-zero exit); ``cli.popen(*args)`` starts it and returns the Popen (stdout and stderr piped
    unless given), which is stopped after the test if it is still running; ``cli.argv`` is the command itself.
    The environment is this process's with ``MUJOCO_GL=disable``, updated with ``env``.
    """

    def __init__(self) -> None:
        script = Path(sys.executable).parent / "auv-mujoco"
        self.argv: list[str] = [str(script)] if script.exists() else [sys.executable, "-m", "auv_mujoco.apps.cli"]

    @staticmethod
    def env(env: dict[str, str] | None = None) -> dict[str, str]:
        return {**os.environ, "MUJOCO_GL": "disable", **(env or {})}

    def __call__(self, *args: object, cwd: Path | str | None = None, env: dict[str, str] | None = None,
                 prefix: tuple[str, ...] | list[str] = (), timeout: float = 600) -> subprocess.CompletedProcess:
        return subprocess.run([*prefix, *self.argv, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                              env=self.env(env), timeout=timeout, check=False)

    def popen(self, *args: object, cwd: Path | str | None = None, env: dict[str, str] | None = None,
              **kwargs) -> subprocess.Popen:
        kwargs = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, **kwargs}
        tag = uuid.uuid4().hex
        proc = subprocess.Popen([*self.argv, *map(str, args)], cwd=cwd, env={**self.env(env), _TAG: tag}, **kwargs)
        _STARTED.append((proc, tag))
        return proc


_STARTED: list[tuple[subprocess.Popen, str]] = []
"""Every process ``cli.popen`` started during the current test, with the tag in its environment."""
_TAG = "AUV_MUJOCO_TEST_PROCESS"
"""An environment variable every process ``cli.popen`` starts carries, and so every process those start (a server
in its own session included): after the test, whatever still carries its value is stopped (:func:`_tagged`)."""


def _tagged(tag: str) -> list[int]:
    """The processes whose environment holds ``_TAG=tag`` (empty where there is no /proc)."""
    needle = f"{_TAG}={tag}".encode()
    found = []
    for environ in Path("/proc").glob("[0-9]*/environ"):
        try:
            if needle in environ.read_bytes().split(b"\0"):
                found.append(int(environ.parent.name))
        except OSError:  # gone, or not ours to read
            continue
    return found


def _descendants(pid: int) -> list[int]:
    """The processes below ``pid`` (children first found through /proc's parent ids; empty where there is no
    /proc)."""
    parents: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        parents.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = [], [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        found += kids
        todo += kids
    return found


def _stop(proc: subprocess.Popen) -> None:
    """Ctrl-C, then (after 10 s) SIGKILL for ``proc`` and whatever it started (a server in its own session)."""
    below = _descendants(proc.pid)
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)
    for pid in below:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.fixture(autouse=True)
def _stop_started_processes():
    """After each test, stop every ``cli.popen`` process still running (a test that failed half-way), then every
    process it started that is still there (a server in its own session, orphaned when its parent died), and close
    its pipes."""
    yield
    while _STARTED:
        proc, tag = _STARTED.pop()
        if proc.poll() is None:
            _stop(proc)
        for pid in _tagged(tag):  # what it started and left behind, even after it ended (orphans)
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for pipe in (proc.stdin, proc.stdout, proc.stderr):
            if pipe is not None:
                pipe.close()


@pytest.fixture(scope="session")
def cli() -> Cli:
    """The ``auv-mujoco`` command (see :class:`Cli`)."""
    return Cli()


@pytest.fixture(scope="session")
def expanded_sweep():
    """``expanded_sweep(name)``: the shipped sweep ``name`` loaded and its runs() expanded, once per session (the
    192 runs of claims_robustness take seconds to expand; two test modules check them)."""
    from functools import cache

    from auv_mujoco.sweeps.spec import load_sweep

    @cache
    def expand(name: str):
        sweep = load_sweep(name)
        return sweep, tuple(sweep.runs())

    return expand


SHORT_RUN_PERIODS = {"swarm": 5}
"""Control periods of :func:`short_run` per shipped scenario (20 unless named: the 1000-follower swarm's
environments take seconds per period)."""


@pytest.fixture(scope="session")
def short_run():
    """``short_run(name)``: shipped scenario ``name`` shortened to SHORT_RUN_PERIODS (default 20) control periods,
    and its ``ClosedLoop(...).run()``, once per session (the environment tests of two modules compare against
    it)."""
    from functools import cache

    from auv_mujoco.loop.closed_loop import ClosedLoop
    from auv_mujoco.scenario.load import load_scenario

    @cache
    def run(name: str):
        sc = load_scenario(name)
        sc = sc.with_overrides(duration_s=SHORT_RUN_PERIODS.get(name, 20) * sc.simulation.control_period_s)
        return sc, ClosedLoop(sc).run()

    return run


def pytest_report_header(config):
    import auv_mujoco

    lines = [f"auv-mujoco under test: {Path(auv_mujoco.__file__).parent}"]
    reason = native_reason()
    if reason is None:
        from auv_mujoco import native

        lib = native.load()
        fn = "numpy's loops, bit for bit" if lib.bitwise else "libm for some functions"
        headers = native.info()["mujoco_headers"]
        return [*lines, f"auv-mujoco native core: {lib.path} (MuJoCo headers {headers}; {fn})"]
    policy = "native tests will FAIL (CI=true)" if IN_CI else "native tests will be SKIPPED"
    return [*lines, f"auv-mujoco native core: UNAVAILABLE ({reason}); {policy}"]


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    skipped = [r for r in terminalreporter.stats.get("skipped", []) if SKIP_TAG in str(r.longrepr)]
    if skipped:
        terminalreporter.write_line(
            f"{len(skipped)} tests SKIPPED because the native core could not be loaded ({SKIP_TAG}); "
            "the C code was not checked against the numpy reference. Build it: pip install -e .",
            red=True, bold=True)
