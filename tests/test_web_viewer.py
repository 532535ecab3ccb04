"""Serving recordings to a browser: replay --web, run --serve, ports, Ctrl-C; replay by run id;
sweep --record-failures.

No browser here (tests/test_browser.py opens the page in Chromium): these check the server Rerun's CLI
runs for us, through sockets and the command line.
"""

from __future__ import annotations

import json
import queue
import signal
import socket
import subprocess
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco.apps.cli import main
from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.replay_target import recording_path
from auv_mujoco.sinks.web_viewer import PortInUse, serve


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("web") / "run"
    assert main(["run", "paper", "--duration", "0.5", "--out", str(out), "--quiet"]) == 0
    return out


def test_serves_the_page_on_loopback_only(run_dir):
    web, grpc = _free_port(), _free_port()
    with serve(run_dir / "recording.rrd", web_port=web, grpc_port=grpc) as v:
        page = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=5).read().decode()
        assert "Rerun" in page  # the SDK-bundled web viewer's index.html
        assert _accepts("127.0.0.1", grpc)
        # every 127/8 address reaches the loopback device: a server bound to 127.0.0.1 refuses 127.0.0.2,
        # one bound to every interface (Rerun's own default, 0.0.0.0) would accept it
        assert not _accepts("127.0.0.2", web) and not _accepts("127.0.0.2", grpc)
        assert v.url == (f"http://localhost:{web}/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Fproxy")
    assert not _accepts("127.0.0.1", web) and not _accepts("127.0.0.1", grpc)  # stopped, nothing left


def test_host_every_interface(run_dir):
    web, grpc = _free_port(), _free_port()
    with serve(run_dir / "recording.rrd", host="0.0.0.0", web_port=web, grpc_port=grpc) as v:
        assert _accepts("127.0.0.2", web)
        assert v.url.startswith(f"http://{socket.gethostname()}:{web}/?url=")  # reachable from elsewhere


def test_a_port_in_use(run_dir):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(PortInUse, match=f"--port: port {port} on 127.0.0.1 is already in use"):
            serve(run_dir / "recording.rrd", web_port=port)
        with serve(run_dir / "recording.rrd", web_port=_free_port(), grpc_port=None) as v:  # 9876 if free
            assert v.grpc_port != port
        # a default port that is taken is replaced by a free one, and the notes say so
        from auv_mujoco.sinks import web_viewer

        old = web_viewer.DEFAULT_WEB_PORT
        web_viewer.DEFAULT_WEB_PORT = port
        try:
            with serve(run_dir / "recording.rrd", grpc_port=_free_port()) as v:
                assert v.web_port != port
                assert v.notes == [f"port {port} (--port) is in use: using {v.web_port} instead"]
        finally:
            web_viewer.DEFAULT_WEB_PORT = old


@pytest.mark.parametrize("host", ["no-such-host.invalid", "192.0.2.1"])  # unresolvable; not this machine's
def test_a_host_one_cannot_listen_on(run_dir, host, capsys):
    assert main(["replay", str(run_dir), "--web", "--host", host]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--host: cannot listen on {host!r} here" in err


def test_cli_port_in_use_is_exit_2_one_line(run_dir, capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["replay", str(run_dir / "recording.rrd"), "--web", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already in use" in err


def _rest(proc: subprocess.Popen[str], got: queue.Queue[str | None], timeout: float) -> str:
    proc.wait(timeout=timeout)
    out = []
    while (line := got.get(timeout=timeout)) is not None:
        out.append(line)
    return "".join(out)


def _start_cli(cli, args: list[str]) -> tuple[subprocess.Popen[str], list[str]]:
    """Starts ``auv-mujoco *args`` and reads its output up to the "press Ctrl-C" line (the cli fixture stops the
    process after the test if it still runs)."""
    # PYTHONUNBUFFERED unset: the command itself must flush what it prints before it blocks
    env = {"PYTHONPATH": str(Path(__file__).resolve().parents[1]), "PYTHONUNBUFFERED": ""}
    proc = cli.popen(*args, stderr=subprocess.STDOUT, env=env)
    lines: list[str] = []
    got: queue.Queue[str | None] = queue.Queue()

    def read() -> None:  # readline blocks: the deadline below must not depend on the command printing
        for x in iter(proc.stdout.readline, ""):
            got.put(x)
        got.put(None)

    threading.Thread(target=read, daemon=True).start()
    proc.rest = lambda timeout: _rest(proc, got, timeout)  # what it prints after these lines, once it ended
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            line = got.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            break
        if line is None:
            break
        lines.append(line.rstrip())
        if line.startswith("press Ctrl-C") and any("finished run" in x or "rrd in Rerun" in x for x in lines):
            return proc, lines
    raise AssertionError("no 'press Ctrl-C' line within 60 s:\n" + "\n".join(lines))


def test_replay_web_stops_cleanly_on_ctrl_c(run_dir, cli):
    web, grpc = _free_port(), _free_port()
    proc, lines = _start_cli(cli, ["replay", str(run_dir), "--web", "--port", str(web), "--grpc-port", str(grpc)])
    assert lines[0].startswith(f"serving {run_dir / 'recording.rrd'} in Rerun's web viewer: open "
                               f"http://localhost:{web}/?url=")
    assert lines[1].startswith(f"from another machine: ssh -N -L {web}:127.0.0.1:{web} -L {grpc}:127.0.0.1:{grpc} ")
    assert _accepts("127.0.0.1", web)
    proc.send_signal(signal.SIGINT)
    out = proc.rest(20)
    assert proc.returncode == 0, out
    assert "stopped serving" in out and "Traceback" not in out
    assert not _accepts("127.0.0.1", web) and not _accepts("127.0.0.1", grpc)  # the server went with it


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_replay_web_stops_its_server_on_sigterm_and_sighup(run_dir, cli, sig):
    """A dropped SSH session (SIGHUP) or a service manager (SIGTERM): the server goes too, and the command ends
    by the signal (exit status 128 + N), not leaving a `rerun --serve-web` holding both ports."""
    web, grpc = _free_port(), _free_port()
    proc, _ = _start_cli(cli, ["replay", str(run_dir), "--web", "--port", str(web), "--grpc-port", str(grpc)])
    assert _accepts("127.0.0.1", web)
    proc.send_signal(sig)
    out = proc.rest(20)
    assert proc.returncode == -sig, out
    assert f"stopped serving ({sig.name})" in out and "Traceback" not in out
    assert not _accepts("127.0.0.1", web) and not _accepts("127.0.0.1", grpc)


@pytest.mark.parametrize("content, why", [(b"", "file too small to be an RRD"),
                                          (b"not a recording at all", 'expected FourCC header "RRF2"')])
def test_replay_web_refuses_an_empty_or_foreign_file(tmp_path, cli, content, why):
    bad = tmp_path / "recording.rrd"
    bad.write_bytes(content)
    r = cli("replay", bad, "--web", "--port", str(_free_port()), "--grpc-port", str(_free_port()))
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and f"{bad}: not a readable Rerun recording (" in line and why in line, line


def test_run_serve_streams_then_serves_until_ctrl_c(tmp_path, cli):
    web, grpc = _free_port(), _free_port()
    out_dir = tmp_path / "live"
    proc, lines = _start_cli(cli, ["run", "paper", "--duration", "0.3", "--out", str(out_dir), "--quiet", "--serve",
                              "--port", str(web), "--grpc-port", str(grpc)])
    assert lines[0].startswith("serving the run live in Rerun's web viewer: open http://localhost:")
    assert (out_dir / "recording.rrd").is_file() and (out_dir / "trajectory.npz").is_file()
    assert _accepts("127.0.0.1", web)
    proc.send_signal(signal.SIGINT)
    text = proc.rest(20)
    assert proc.returncode == 0, text
    assert not _accepts("127.0.0.1", web) and not _accepts("127.0.0.1", grpc)


def test_recording_path(tmp_path, run_dir):
    rrd = run_dir / "recording.rrd"
    assert recording_path(rrd) == rrd
    assert recording_path(run_dir) == rrd
    with pytest.raises(ConfigError, match="no such recording"):
        recording_path(tmp_path / "nothing.rrd")
    with pytest.raises(ConfigError, match="not a sweep folder"):
        recording_path(run_dir, "abc")
    sweep = tmp_path / "sweep"
    (sweep / "runs" / "r1").mkdir(parents=True)
    (sweep / "runs" / "r1" / "recording.rrd").write_bytes(rrd.read_bytes())
    (sweep / "rows.jsonl").write_text("\n".join(json.dumps(r) for r in (
        {"run_id": "r1", "status": "ok", "recorded": "x", "failure": "checks failed: max_tau_norm_N"},
        {"run_id": "r2", "status": "ok"})) + "\n")
    assert recording_path(sweep, "r1") == sweep / "runs" / "r1" / "recording.rrd"
    with pytest.raises(ConfigError, match=r"a sweep folder: give the run id to open \(recorded runs: r1\)"):
        recording_path(sweep)
    with pytest.raises(ConfigError, match="r2: run of .* not recorded .*status is 'ok'"):
        recording_path(sweep, "r2")
    with pytest.raises(ConfigError, match=r"r3: no such run in .* \(recorded runs: r1\)"):
        recording_path(sweep, "r3")


RECORD_SWEEP = """
[sweep]
name = "rec"
base = "base.toml"
metrics = ["tau_peak_N"]

[set]
"simulation.duration_s" = 0.3

[[axis]]
key = "simulation.seed"
values = [1, 2]

[[axis]]            # a peak thrust of a few hundred N breaks the 1 N bound, never the 1e9 N one
key = "checks.max_tau_norm_N"
values = [1.0, 1e9]
"""


def test_sweep_record_failures_keeps_the_capped_failures_and_replay_opens_one(tmp_path, capsys):
    # the paper scenario with one bound only (its own bounds need a run long enough to settle)
    paper = (Path(__file__).resolve().parents[1] / "scenarios" / "paper.toml").read_text()
    head, _, tail = paper.partition("[checks]")
    rest = tail.split("\n[", 1)
    (tmp_path / "base.toml").write_text(head + "[checks]\nmax_tau_norm_N = 1e9\n"
                                        + ("\n[" + rest[1] if len(rest) > 1 else ""))
    (tmp_path / "rec.toml").write_text(RECORD_SWEEP)
    out = tmp_path / "out"
    code = main(["sweep", str(tmp_path / "rec.toml"), "--out", str(out), "--workers", "1",
                     "--record-failures", "1", "--no-plot"])
    text = capsys.readouterr().out
    assert code == 0
    rows = [json.loads(x) for x in (out / "rows.jsonl").read_text().splitlines()]
    failing = [r for r in rows if r.get("failure")]
    kept = [r for r in rows if r.get("recorded")]
    assert len(rows) == 4 and len(failing) >= 1  # 2 runs break the bound; once the cap is reached the
    assert len(kept) == 1                        # later tasks do not record (failure unset), so >= 1
    assert kept[0]["failure"] == "checks failed: max_tau_norm_N"
    run_id = kept[0]["run_id"]
    kept_dirs = sorted(p.name for p in (out / "runs").iterdir())
    assert kept_dirs == [run_id]  # the cap: one directory, the passing runs kept nothing
    assert {p.name for p in (out / "runs" / run_id).iterdir()} >= {"recording.rrd", "trajectory.npz",
                                                                    "metrics.json", "scenario.toml"}
    assert ("recorded failures: runs that diverged or broke a [checks] bound (1, at most 1; open one with: "
            f"auv-mujoco replay {out} RUN_ID [--web]):") in text
    assert f"  {run_id}  checks failed: max_tau_norm_N" in text
    assert f"  {run_id}  checks failed" in (out / "summary.txt").read_text()
    assert main(["replay", str(out), run_id]) == 0  # headless: the summary of that recording
    shown = capsys.readouterr().out
    assert "/events" in shown and "/world/followers/" in shown
    assert main(["replay", str(out), "--run-id", run_id]) == 0
    capsys.readouterr()
    from test_rerun_log import read_rrd

    events = read_rrd(out / "runs" / run_id / "recording.rrd")["/events"]["columns"]["TextLog:text"]
    assert any(e.startswith("FAIL  max_tau_norm_N") for e in events)
    assert f"sweep run {run_id}: checks failed: max_tau_norm_N" in events


DIVERGE_SWEEP = """
[sweep]
name = "div"
base = "paper"
metrics = ["steps"]

[set]               # NDSC's Euler weight update is unstable at a 10 ms control period (tests/test_cli.py)
"simulation.duration_s" = 20.0
"simulation.timestep_s" = 0.01
"simulation.control_period_s" = 0.01
"controller.kind" = "ndsc"

[[axis]]
key = "simulation.seed"
values = [1]
"""


def test_sweep_records_a_diverged_run(tmp_path, capsys):
    (tmp_path / "div.toml").write_text(DIVERGE_SWEEP)
    out = tmp_path / "out"
    # its only run diverged, so the sweep exits 1 ("no run ended ok"), and that run is kept for replay
    assert main(["sweep", str(tmp_path / "div.toml"), "--out", str(out), "--workers", "1",
                     "--record-failures", "--no-plot", "--quiet"]) == 1
    (row,) = [json.loads(x) for x in (out / "rows.jsonl").read_text().splitlines()]
    assert row["status"] == "diverged" and row["failure"] == "diverged"
    rrd = recording_path(out, row["run_id"])
    from test_rerun_log import read_rrd

    events = read_rrd(rrd)["/events"]["columns"]["TextLog:text"]
    assert f"sweep run {row['run_id']}: diverged" in events
    assert any(e.startswith("diverged at t =") or "diverged" in e for e in events[:-1])
    capsys.readouterr()


def test_pacer_sleeps_until_the_wall_clock_catches_up():
    """A fake clock: the sleeps bring wall time to simulated time / factor, never below it, never ahead."""
    from auv_mujoco.sinks.pacing import Pacer

    now = [100.0]
    slept: list[float] = []

    def sleep(s):
        slept.append(s)
        now[0] += s

    p = Pacer(2.0, clock=lambda: now[0], sleep=sleep)
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    now[0] += 0.1  # 0.1 s of computation for the first 3 samples (2 s simulated): sleep to 1 s of wall time
    p.update({"t_s": t}, 3)
    assert slept == [pytest.approx(0.9)] and now[0] == pytest.approx(101.0)
    now[0] += 5.0  # slower than real time: no sleep
    p.update({"t_s": t}, 5)
    assert len(slept) == 1 and p.slept_s == pytest.approx(0.9)
    p.update({"t_s": t}, 0)  # nothing recorded yet: nothing to do
    for bad in (0, -1, float("nan"), "x", True):
        with pytest.raises(ConfigError, match="--realtime"):
            Pacer(bad)


def test_realtime_paces_without_changing_the_numbers(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    base = ["run", "paper", "--duration", "0.6", "--no-rrd", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "fast")]) == 0
    t0 = time.monotonic()
    assert main([*base, "--out", str(tmp_path / "paced"), "--spawn", "--realtime", "1"]) == 0
    assert time.monotonic() - t0 >= 0.6  # 0.6 s simulated at 1 x: at least 0.6 s of wall time
    a, b = np.load(tmp_path / "fast" / "trajectory.npz"), np.load(tmp_path / "paced" / "trajectory.npz")
    assert a.files == b.files and all(np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f") for k in a.files)
    assert main([*base, "--out", str(tmp_path / "x"), "--realtime", "2"]) == 2  # nothing live to pace
    assert main([*base, "--out", str(tmp_path / "y"), "--spawn", "--realtime", "0"]) == 2
    err = capsys.readouterr().err
    assert "--realtime: paces a live view" in err and "--realtime: must be a finite number > 0" in err
