"""The Rerun viewer: whether one can open here, spawning it (Rerun's own ``rr.spawn``), replaying an .rrd.

Without a display (neither DISPLAY nor WAYLAND_DISPLAY set) nothing is spawned: the caller gets a one-line
reason at once (a viewer started there would print a window-system error and exit after Rerun's own
bind timeout of several seconds).
"""

from __future__ import annotations

import os
import socket
import sys
from pathlib import Path

import rerun as rr
from rerun.chunk import RrdReader

from auv_mujoco.sinks.rerun_layout import PER_FOLLOWER_PARENTS, default_blueprint
from auv_mujoco.sinks.rrd_read import summarize_rrd

__all__ = ["VIEWER_PORT", "replay", "send_rrd", "start_viewer", "viewer_available"]

VIEWER_PORT = 9876
"""The gRPC port of a spawned viewer (Rerun's default)."""


def viewer_available() -> tuple[bool, str]:
    """Whether a Rerun viewer window can be opened here.

    Returns:
        (False, a one-line reason) when neither DISPLAY nor WAYLAND_DISPLAY is set (headless), else
        (True, "").
    """
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False, "no display (DISPLAY and WAYLAND_DISPLAY unset): the Rerun viewer cannot open a window"
    return True, ""


def _listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def start_viewer(rec: rr.RecordingStream, port: int = VIEWER_PORT) -> tuple[str | None, str]:
    """Start a Rerun viewer listening on ``port`` with ``rr.spawn`` (or use one that already listens there).

    ``rr.spawn`` looks for the ``rerun`` executable on PATH; the one that rerun-sdk installs beside this
    Python interpreter is preferred (it matches the SDK's version and is there when the environment is
    not activated). It blocks until the viewer listens or Rerun's own timeout passes.

    Args:
        rec: the recording the viewer is for (``rr.spawn`` ignores a disabled recording).
        port: the viewer's gRPC port.

    Returns:
        (the URL to stream to, or None if no viewer is listening, a one-line message). Never raises.
    """
    ok, why = viewer_available()
    if not ok:
        return None, why
    beside = Path(sys.executable).with_name("rerun")
    try:
        rr.spawn(port=port, connect=False, hide_welcome_screen=True, recording=rec,
                 executable_path=str(beside) if beside.is_file() else None)
    except RuntimeError as e:
        return None, f"the Rerun viewer could not be started: {str(e).strip().splitlines()[0]}"
    if not _listening(port):
        return None, f"the Rerun viewer did not open port {port} (see its messages above)"
    return f"rerun+http://127.0.0.1:{port}/proxy", f"streaming to the Rerun viewer on port {port}"


def send_rrd(path: Path | str, rec: rr.RecordingStream, *, timeout_s: float = 10.0) -> None:
    """Send every chunk of an .rrd file to a recording stream (which gives them its ids), and flush.

    Raises:
        RuntimeError: if the stream's sink stops receiving.
    """
    rec.send_chunks(RrdReader(Path(path)).stream())
    rec.flush(timeout_sec=timeout_s)


def replay(path: Path | str, *, spawn_viewer: bool | None = None, wait_s: float = 10.0) -> str:
    """Open an .rrd in the Rerun viewer when possible, else describe it.

    The file's chunks are streamed to a viewer spawned with ``rr.spawn`` (under the file's application and
    recording ids, with the default blueprint of its followers).

    Args:
        path: the .rrd file.
        spawn_viewer: True to try the viewer, False never; None (default) tries only if a display is
            available (see :func:`viewer_available`).
        wait_s: how long to wait for the viewer to take the data, s.

    Returns:
        A message: where the file was opened, or why it was not followed by :func:`summarize_rrd`. Never
        raises for a missing display.

    Raises:
        ConfigError: if the file does not exist or cannot be read as an .rrd.
    """
    summary = summarize_rrd(path)
    ok, why = viewer_available()
    if spawn_viewer is None:
        spawn_viewer = ok
    if not spawn_viewer:
        return summary
    if not ok:
        return f"{why}; showing a summary instead.\n{summary}"
    reader = RrdReader(Path(path))
    recs = reader.recordings()
    app_id, rec_id = (recs[0].application_id, recs[0].recording_id) if recs else ("auv_mujoco", None)
    prefix = f"/world/{PER_FOLLOWER_PARENTS[0]}/"  # /world/followers/<name>, in the recording's order
    paths = [ch.entity_path for ch in reader.stream()]
    names = list(dict.fromkeys(p[len(prefix):].split("/")[0] for p in paths if p.startswith(prefix)))
    fleet = any(p.startswith("/fleet/") for p in paths)  # a large fleet: fleet-level series, no names
    rec = rr.RecordingStream(app_id, recording_id=rec_id)
    url, message = start_viewer(rec)
    if url is None:
        return f"{message}; showing a summary instead.\n{summary}"
    rec.connect_grpc(url, default_blueprint=default_blueprint(names, fleet=fleet))
    try:
        send_rrd(path, rec, timeout_s=wait_s)
    except RuntimeError as e:
        return f"the Rerun viewer stopped receiving: {str(e).splitlines()[0]}\n{summary}"
    finally:
        rec.disconnect()
    return f"opened {path} in the Rerun viewer on port {VIEWER_PORT}"

