"""Screenshots of Rerun's web viewer in headless Chromium: what a user sees of a recording.

    python -m auv_mujoco.apps.screenshots [SCENARIO] [--out docs/img] [--wait 45]

runs the scenario (default ``paper``, its full duration) into a fresh run directory, serves its recording
with :func:`auv_mujoco.sinks.web_viewer.serve`, opens the page in the system's Chromium (Debian's
``chromium`` package, driven by Playwright's Python package with ``executable_path``; ``playwright install``
is never needed) and writes ``viewer.png`` (the whole viewer, at the end of the run: plan view with the
hull and trails, learning plots, events). The viewer renders with SwiftShader (software WebGL): on 2 cores
it needs 30-45 s before the recording is drawn, hence the wait.

:func:`launch_browser` and :func:`open_viewer` are shared with ``tests/test_browser.py``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["BROWSER_ARGS", "VIEWPORT", "chromium_path", "launch_browser", "main", "open_viewer"]

VIEWPORT = {"width": 1600, "height": 1000}
BROWSER_ARGS = ("--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--ignore-gpu-blocklist")
"""Software WebGL (SwiftShader) in a headless browser without a GPU; no sandbox (root in CI containers)."""


def chromium_path() -> str | None:
    """The system Chromium (``chromium``, ``chromium-browser``, ``google-chrome``), or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


@contextmanager
def launch_browser() -> Iterator[Any]:
    """A headless Chromium (Playwright's ``Browser``) started from the system's executable.

    Raises:
        RuntimeError: no system Chromium, or Playwright is not installed (one line each).
    """
    exe = chromium_path()
    if exe is None:
        raise RuntimeError("no Chromium on PATH (Debian: apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise RuntimeError("playwright is not installed (pip install playwright; no `playwright install` "
                           "needed: the system Chromium is used)") from None
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=list(BROWSER_ARGS))
        try:
            yield browser
        finally:
            browser.close()


def open_viewer(browser: Any, url: str, *, wait_s: float, console: list[str] | None = None) -> Any:
    """Open the viewer's page and wait ``wait_s`` seconds of wall time from the start of loading.

    Args:
        browser: from :func:`launch_browser`.
        url: the page (:attr:`auv_mujoco.sinks.web_viewer.WebViewer.url`; ``localhost`` is replaced by
            127.0.0.1, the address the server listens on).
        wait_s: how long to let the viewer load and draw, s.
        console: if given, the page's console messages are appended to it as they come.

    Returns:
        The Playwright page (take screenshots with ``page.screenshot(path=...)``).
    """
    page = browser.new_page(viewport=VIEWPORT)
    if console is not None:
        page.on("console", lambda m: console.append(m.text))
    t0 = time.monotonic()
    page.goto(url.replace("//localhost:", "//127.0.0.1:").replace("%2F%2Flocalhost%3A", "%2F%2F127.0.0.1%3A"),
              timeout=120_000)
    page.wait_for_timeout(max(0.0, wait_s - (time.monotonic() - t0)) * 1000)
    return page


def main(argv: list[str] | None = None) -> int:
    """``python -m auv_mujoco.apps.screenshots``: a fresh run, then the viewer's screenshot in OUT."""
    ap = argparse.ArgumentParser(prog="python -m auv_mujoco.apps.screenshots", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="paper", help="scenario file or shipped name (default paper)")
    ap.add_argument("--out", default="docs/img", help="where to write viewer.png (default docs/img)")
    ap.add_argument("--wait", type=float, default=60.0, metavar="S",
                    help="seconds to let the software-rendered viewer draw (default 60)")
    ap.add_argument("--duration", type=float, metavar="S", help="override simulation.duration_s")
    args = ap.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "disable")
    from auv_mujoco.apps import cli
    from auv_mujoco.sinks.web_viewer import serve

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="auv-mujoco-shot-") as tmp:
        run = Path(tmp) / "run"
        code = cli.main(["run", args.scenario, "--out", str(run), "--quiet"]
                        + (["--duration", str(args.duration)] if args.duration is not None else []))
        if code != 0:
            return code
        try:
            with serve(run / "recording.rrd") as viewer, launch_browser() as browser:
                page = open_viewer(browser, viewer.url, wait_s=args.wait)
                page.screenshot(path=str(out / "viewer.png"))
        except RuntimeError as e:
            print(f"screenshots: {e}", file=sys.stderr)
            return 2
    print(f"wrote {out / 'viewer.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
