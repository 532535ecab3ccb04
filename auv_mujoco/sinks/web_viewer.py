"""Rerun's web viewer served from this machine, for a recording or a live run, to open in a browser.

The server is the ``rerun`` command-line tool that rerun-sdk ships (``rerun --serve-web``): it hosts the
web viewer's page over HTTP and a gRPC proxy that holds the recording; the page loads the viewer
(WebAssembly) and then streams the recording from the proxy. Rerun's Python ``rr.serve_grpc`` and
``rr.serve_web_viewer`` cannot choose the address they listen on (always every interface); the CLI's
``--bind`` can, so this module starts the CLI, by default on 127.0.0.1 only.

Two ports: the page (``web_port``, default 9090, Rerun's) and the gRPC proxy (``grpc_port``, default 9876,
Rerun's). A port given by the caller that is in use is an error (:class:`PortInUse`); a default port that
is in use is replaced by a free one and the returned notes say so.

From another machine, an SSH tunnel forwards both ports (:func:`tunnel_hint`); the page's URL names the
proxy as ``localhost``, which then reaches the tunnel's end.

This module does not import ``rerun`` (the server is a separate process).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Self

from auv_mujoco.errors import ConfigError

__all__ = [
    "DEFAULT_GRPC_PORT",
    "DEFAULT_HOST",
    "DEFAULT_WEB_PORT",
    "PortInUse",
    "WebViewer",
    "announce",
    "rerun_executable",
    "serve",
    "serve_until_interrupted",
    "tunnel_hint",
]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_WEB_PORT = 9090
"""The web viewer's HTTP port when none is given (Rerun's default)."""
DEFAULT_GRPC_PORT = 9876
"""The gRPC proxy's port when none is given (Rerun's default)."""
START_TIMEOUT_S = 20.0
"""How long the server may take to listen on both ports, s (about 0.1 s measured; loading a large file
into the proxy happens after it listens)."""


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


class PortInUse(ConfigError):
    """A port the caller asked for is already in use (a user mistake: exit 2)."""


def rerun_executable() -> str:
    """The ``rerun`` CLI that matches this rerun-sdk: the binary in rerun-sdk's ``rerun_cli`` package, else the
    launcher beside this Python, else the one on PATH.

    Raises:
        ConfigError: if there is none.
    """
    spec = importlib.util.find_spec("rerun_cli")  # the binary itself, not the Python launcher on PATH
    if spec is not None and spec.origin:
        binary = Path(spec.origin).with_name("rerun")
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return str(beside)
    found = shutil.which("rerun")
    if found:
        return found
    raise ConfigError("rerun: the `rerun` executable of rerun-sdk is not installed (pip install rerun-sdk)")


def _free(host: str, port: int) -> bool:
    """Whether a server could listen on (host, port) now: SO_REUSEADDR as servers set it (on Linux it still
    refuses a port with a listener, but not one whose last connections are in TIME_WAIT)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _check_host(host: str) -> None:
    """Raises ConfigError (one line) unless this machine can listen on ``host``."""
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind((host, 0))
    except (OSError, UnicodeError) as e:
        raise ConfigError(f"--host: cannot listen on {host!r} here ({getattr(e, 'strerror', None) or e})") from None


def _pick_port(host: str, port: int | None, default: int, what: str, avoid: set[int], notes: list[str]) -> int:
    if port is not None:
        if not 0 < port < 65536:
            raise ConfigError(f"{what}: must be a port number 1-65535, got {port}")
        if port in avoid or not _free(host, port):
            raise PortInUse(f"{what}: port {port} on {host} is already in use (choose another one)")
        return port
    if default not in avoid and _free(host, default):
        return default
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        chosen = int(s.getsockname()[1])
    notes.append(f"port {default} ({what}) is in use: using {chosen} instead")
    return chosen


def _listening(host: str, port: int) -> bool:
    target = "127.0.0.1" if host in ("0.0.0.0", "") else ("::1" if host == "::" else host)
    try:
        with socket.create_connection((target, port), timeout=0.2):
            return True
    except OSError:
        return False


def _wait_group_gone(pgid: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    raise subprocess.TimeoutExpired(f"process group {pgid}", timeout_s)


def tunnel_hint(web_port: int, grpc_port: int, host: str = DEFAULT_HOST) -> str:
    """The one-line SSH command that makes the viewer reachable from another machine."""
    target = "127.0.0.1" if host in (DEFAULT_HOST, "localhost", "0.0.0.0", "::") else host
    return (f"from another machine: ssh -N -L {web_port}:{target}:{web_port} -L {grpc_port}:{target}:{grpc_port} "
            f"{_user_at_host()} and open the same URL there")


def _user_at_host() -> str:
    user = os.environ.get("USER") or os.environ.get("LOGNAME") or "you"
    return f"{user}@{socket.gethostname()}"


@dataclass
class WebViewer:
    """A running ``rerun --serve-web`` server (see :func:`serve`).

    Attributes:
        host: the address it listens on; web_port, grpc_port: the page's and the proxy's ports.
        notes: what the caller should be told (ports that were replaced by free ones).
        process: the server process.
    """

    host: str
    web_port: int
    grpc_port: int
    process: subprocess.Popen[bytes]
    log_path: Path
    notes: list[str] = field(default_factory=list)

    @property
    def grpc_url(self) -> str:
        """Where an SDK sends data (this machine's side of the proxy)."""
        target = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        return f"rerun+http://{target}:{self.grpc_port}/proxy"

    @property
    def url(self) -> str:
        """The page to open in a browser (the proxy as the browser reaches it): ``localhost`` for a loopback
        server (through a tunnel from elsewhere), this machine's host name for one on every interface."""
        if self.host in (DEFAULT_HOST, "localhost", "::1"):
            page = "localhost"
        elif self.host in ("0.0.0.0", "::", ""):
            page = socket.gethostname()
        else:
            page = self.host
        proxy = urllib.parse.quote(f"rerun+http://{page}:{self.grpc_port}/proxy", safe="")
        return f"http://{page}:{self.web_port}/?url={proxy}"

    def running(self) -> bool:
        """True while the server process is alive."""
        return self.process.poll() is None

    def wait(self) -> int:
        """Block until the server exits (Ctrl-C raises KeyboardInterrupt here); its exit code."""
        return self.process.wait()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the server (SIGTERM, then SIGKILL after ``timeout_s``) and remove its log; idempotent."""
        # the whole process group: the `rerun` on PATH is a Python launcher whose child is the server
        for sig in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(self.process.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.process.wait(timeout=timeout_s)
                if sig == signal.SIGTERM:
                    _wait_group_gone(self.process.pid, timeout_s)
                break
            except subprocess.TimeoutExpired:
                continue
        self.log_path.unlink(missing_ok=True)

    def last_message(self) -> str:
        """The server's last warning or error line (its log), or ""."""
        try:
            lines = self.log_path.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            return ""
        lines = [_ANSI.sub("", line) for line in lines]
        for line in reversed(lines):
            if " WARN " in line or " ERROR " in line or "error" in line.lower():
                return line.split(": ", 1)[-1].strip()
        return lines[-1].strip() if lines else ""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _check_recording(path: Path) -> None:
    """Refuse what the viewer would serve as a blank page: a missing, empty, truncated or foreign file, or one
    holding no recording (rerun's own reader decides; one line naming the file and why)."""
    if not path.is_file():
        raise ConfigError(f"{path}: no such recording")
    from rerun.chunk import RrdReader

    try:
        n = len(RrdReader(path).recordings())
    except Exception as e:  # noqa: BLE001 -- rerun's reader raises RuntimeError with its reason, or worse
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise ConfigError(f"{path}: not a readable Rerun recording ({why.split(': ', 1)[-1]})") from None
    if n == 0:
        raise ConfigError(f"{path}: holds no recording")


def serve(rrd_path: Path | str | None = None, *, host: str = DEFAULT_HOST, web_port: int | None = None,
          grpc_port: int | None = None, memory_limit: str = "1GiB") -> WebViewer:
    """Start Rerun's web viewer server, holding an .rrd file or waiting for a live run's data.

    Args:
        rrd_path: a recording to serve; None serves an empty proxy that an SDK streams into (``grpc_url``).
        host: the address to listen on (both ports): 127.0.0.1 by default, 0.0.0.0 for every interface.
        web_port: the page's port; None: 9090, or a free one if that is in use.
        grpc_port: the proxy's port; None: 9876, or a free one if that is in use.
        memory_limit: the proxy's buffer for late viewers (Rerun's ``--server-memory-limit``).

    Returns:
        The running server (stop it with :meth:`WebViewer.stop` or use it as a context manager).

    Raises:
        PortInUse: a port given is in use. ConfigError: no ``rerun`` executable, a missing file, or the
            server did not start (its one-line reason).
    """
    exe = rerun_executable()
    if rrd_path is not None:
        _check_recording(Path(rrd_path))
    _check_host(host)
    notes: list[str] = []
    web = _pick_port(host, web_port, DEFAULT_WEB_PORT, "--port", set(), notes)
    grpc = _pick_port(host, grpc_port, DEFAULT_GRPC_PORT, "--grpc-port", {web}, notes)
    cmd = [exe, "--serve-web", "--bind", host, "--web-viewer-port", str(web), "--port", str(grpc),
           "--server-memory-limit", memory_limit]
    if rrd_path is not None:
        cmd.append(str(rrd_path))
    fd, log_name = tempfile.mkstemp(prefix="auv-mujoco-rerun-web-", suffix=".log")
    env = {**os.environ, "RUST_LOG_STYLE": "never", "NO_COLOR": "1"}
    with os.fdopen(fd, "wb") as log:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)  # Ctrl-C reaches us, and we stop it
    viewer = WebViewer(host, web, grpc, proc, Path(log_name), notes)
    deadline = time.monotonic() + START_TIMEOUT_S
    while not (_listening(host, web) and _listening(host, grpc)):
        if not viewer.running() or time.monotonic() > deadline:
            why = viewer.last_message() or f"exit code {proc.poll()}"
            viewer.stop()
            if "in use" in why.lower():
                raise PortInUse(f"rerun web viewer: {why} (port {web} or {grpc} on {host})")
            raise ConfigError(f"rerun web viewer did not start on {host}: {why}")
        time.sleep(0.05)
    return viewer


def announce(viewer: WebViewer, what: str) -> str:
    """The lines to print once serving: notes, the URL, the SSH tunnel hint, how to stop."""
    lines = [*viewer.notes, f"serving {what} in Rerun's web viewer: open {viewer.url}"]
    if viewer.host in (DEFAULT_HOST, "localhost", "::1"):
        lines.append(tunnel_hint(viewer.web_port, viewer.grpc_port, viewer.host))
    else:
        lines.append(f"listening on {viewer.host} (ports {viewer.web_port} and {viewer.grpc_port}): anyone who "
                     "can reach them can see the recording")
    lines.append("press Ctrl-C to stop")
    return "\n".join(lines)


def _say_now(text: str) -> None:
    """Print and flush: the URL must reach a pipe (``| tee``, a test, a CI log) before serving blocks."""
    print(text, flush=True)


class _Terminated(BaseException):
    """SIGTERM or SIGHUP while serving (a dropped SSH session, a service manager): stop the server, then die of it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum: int, frame: object) -> None:
    raise _Terminated(signum)


def serve_until_interrupted(viewer: WebViewer, what: str, *, say=_say_now) -> int:
    """Print where the viewer is, then block until Ctrl-C (or the server exits); always stops the server.

    SIGTERM and SIGHUP stop the server too (its whole process group), and then end this process by the same
    signal, as it would have ended without a handler (exit status 128 + N).

    Returns:
        0 when stopped by Ctrl-C (the normal end of serving), the server's exit code if it stopped by itself.
    """
    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP):
            old[sig] = signal.signal(sig, _raise_terminated)
    terminated = None
    try:
        say(announce(viewer, what))
        code = viewer.wait()
        say(f"rerun web viewer stopped by itself (exit code {code}): {viewer.last_message()}")
        return code or 1
    except KeyboardInterrupt:
        say("stopped serving")
        return 0
    except _Terminated as e:
        terminated = e.signum
        say(f"stopped serving ({signal.Signals(e.signum).name})")
        return 128 + e.signum
    finally:
        viewer.stop()
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if terminated is not None:  # the server is gone: now end as the signal would have
            signal.signal(terminated, signal.SIG_DFL)
            os.kill(os.getpid(), terminated)
