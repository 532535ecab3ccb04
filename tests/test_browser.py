"""A real browser opens a served recording: Rerun's web viewer in headless Chromium.

A run is recorded, served with ``serve`` (what ``replay --web`` does), opened in the system Chromium through
Playwright, and screenshots are taken every POLL_S until the recording is drawn and still (or WAIT_S). The
last one is judged on what the recording draws, not on the viewer's chrome, so that neither a blank page, nor
the welcome screen, nor a page still loading the recording can pass:

* the console shows the WebAssembly viewer started;
* the plan views (left 3/5, below the top bar) hold at least MIN_PIXELS of the start markers' magenta
  (``START_COLOR``, used by no other entity) and of the membership green (the followers inside the hull at
  the time cursor, the end of the run); measured on the loaded page of this 10-s run: 222 and 1358 px;
* the plot panes (right 2/5) hold at least MIN_PIXELS of the ||z1|| violet (``Z1_COLOR``, used by no other
  entity): the metric plots were drawn with data (measured: 622 px);
* the summary pane (the lower right, shown first in its tab group) holds the checks table of the run's final
  summary: its striped row background, egui's (238, 238, 237) in the light theme headless Chromium uses, at
  least MIN_TABLE_PIXELS (measured: 12500 px on this run's, 5700 on the 80-s run's; 0 on the provisional
  summary a recording holds until the run's summary is written, as on a page that has not received it yet);
* the page has stopped changing: two screenshots POLL_S apart differ in fewer than MAX_CHANGED of the plan
  views' pixels.

The swarm figure (a slow sibling): ``scenarios/swarm.toml`` run for 10 s, its recording at most
SWARM_MAX_MB, its fleet drawn (start markers and membership colours in the plan view) within SWARM_DRAWN_S of
opening the page on an idle 2-core machine. The viewer renders in software and shares the machine: the bound
is scaled by the load the test sees (``max(1, load average / cores)``), and both figures are printed.

Requirements: Debian's ``chromium`` and the ``playwright`` Python package (the ``test`` extra); no
``playwright install``. In CI (CI=true) a missing browser fails the test; elsewhere it is skipped, loudly.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from auv_mujoco.apps import cli
from auv_mujoco.apps.screenshots import chromium_path, launch_browser, open_viewer
from auv_mujoco.sinks.rerun_layout import GREEN, Z1_COLOR
from auv_mujoco.sinks.rerun_plan import START_COLOR
from auv_mujoco.sinks.web_viewer import serve

WAIT_S = 300.0
"""Longest wall time given to the viewer to load and draw, s (30-45 s measured with SwiftShader on an idle
2-core machine, 130-200 s with a load average of 11 there); the test stops as soon as the recording is drawn."""
POLL_S = 5.0
MIN_PIXELS = 30
TOL = 40
"""Colour tolerance per channel (Rerun shades dots and anti-aliases lines)."""
TABLE_BG = (238, 238, 237)
MIN_TABLE_PIXELS = 1500
MAX_CHANGED = 0.001
"""Fraction of the plan views' pixels that may differ between the last two screenshots of a loaded page."""
SWARM_MAX_MB = 25.0
SWARM_DRAWN_S = 60.0


def _missing() -> str | None:
    if chromium_path() is None:
        return "no Chromium on PATH (apt-get install chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install playwright)"
    return None


def _need_browser() -> None:
    why = _missing()
    if why:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"CI: the browser test needs a browser: {why}")
        import warnings

        warnings.warn(f"test_browser SKIPPED: {why}", stacklevel=2)
        pytest.skip(f"SKIPPED (not in CI): {why}")


def _near(img: np.ndarray, rgb: tuple[int, ...], tol: int = TOL) -> int:
    return int(np.sum(np.all(np.abs(img[..., :3].astype(int) - np.array(rgb[:3])) <= tol, axis=-1)))


def _panes(img: np.ndarray) -> dict[str, np.ndarray]:
    """The regions of the default blueprint at 1600x1000: plan views (left 3/5), plots and summary (right)."""
    h, w = img.shape[:2]
    split = w * 3 // 5
    return {"plan": img[40: h - 140, :split], "plots": img[40: int(0.7 * h), split:],
            "summary": img[int(0.7 * h): h - 40, split:]}


def _look(img: np.ndarray) -> dict[str, int]:
    p = _panes(img)
    return {"start": _near(p["plan"], START_COLOR), "green": _near(p["plan"], GREEN),
            "z1": _near(p["plots"], Z1_COLOR), "table": _near(p["summary"], TABLE_BG, tol=2)}


def _watch(rrd: Path, shot: Path, *, loaded) -> tuple[dict[str, int], float, float | None, float, list[str]]:
    """Serve ``rrd``, open it, screenshot every POLL_S until ``loaded(counts)`` holds on two still screenshots.

    Returns:
        (the last counts, the plan views' changed fraction, seconds until ``loaded`` first held (None: never),
        seconds in all, the console).
    """
    from PIL import Image

    console: list[str] = []
    t0 = time.monotonic()
    previous, changed, first = None, 1.0, None
    with serve(rrd, web_port=None, grpc_port=None) as viewer, launch_browser() as browser:
        page = open_viewer(browser, viewer.url, wait_s=POLL_S, console=console)
        while True:
            page.screenshot(path=str(shot), timeout=120_000)
            img = np.asarray(Image.open(shot).convert("RGB"))
            counts = _look(img)
            plan = _panes(img)["plan"]
            if previous is not None:
                changed = float(np.mean(np.any(plan != previous, axis=-1)))
            previous = plan
            ok = loaded(counts)
            if ok and first is None:
                first = time.monotonic() - t0
            if (ok and changed < MAX_CHANGED) or time.monotonic() - t0 > WAIT_S:
                break
            page.wait_for_timeout(POLL_S * 1000)
    return counts, changed, first, time.monotonic() - t0, console


def _load_factor() -> float:
    """How many times the machine is oversubscribed now (1 when idle): the 1-minute load average per core."""
    return max(1.0, os.getloadavg()[0] / (os.cpu_count() or 1))


@pytest.mark.slow
def test_web_viewer_shows_the_recording(tmp_path):
    _need_browser()
    run = tmp_path / "run"
    assert cli.main(["run", "paper", "--duration", "10", "--out", str(run), "--quiet"]) == 0
    shot = tmp_path / "viewer.png"

    def loaded(c):
        return c["start"] >= MIN_PIXELS and c["green"] >= MIN_PIXELS and c["z1"] >= MIN_PIXELS and (
            c["table"] >= MIN_TABLE_PIXELS)

    counts, changed, first, elapsed, console = _watch(run / "recording.rrd", shot, loaded=loaded)
    text = "\n".join(console)
    assert "App started" in text, text[-2000:]  # the WebAssembly viewer ran
    assert loaded(counts), (counts, f"after {elapsed:.0f} s; see {shot}")
    assert changed < MAX_CHANGED, f"the page was still changing after {elapsed:.0f} s ({changed:.2%}); see {shot}"
    print(f"browser test: loaded at {first:.1f} s, {counts}, changed {changed:.4%}")
    shot.unlink()


@pytest.mark.slow
def test_web_viewer_draws_the_swarm(tmp_path):
    """The shipped 1000-follower swarm, 10 s: the file's size and the time until the fleet is drawn."""
    _need_browser()
    run = tmp_path / "swarm"
    assert cli.main(["run", "swarm", "--duration", "10", "--out", str(run), "--quiet"]) == 0
    rrd = run / "recording.rrd"
    size_mb = rrd.stat().st_size / 1e6
    shot = tmp_path / "swarm.png"

    def drawn(c):  # the 1000 start markers and the followers' membership colours in the plan views
        return c["start"] >= 10 * MIN_PIXELS and c["green"] >= 10 * MIN_PIXELS

    load = _load_factor()
    counts, _, first, elapsed, _ = _watch(rrd, shot, loaded=drawn)
    print(f"swarm figure: recording {size_mb:.2f} MB; fleet drawn {first} s after opening the page "
          f"(load {load:.1f} x the cores; bound {SWARM_DRAWN_S * load:.0f} s); {counts}")
    assert size_mb <= SWARM_MAX_MB
    assert first is not None, (counts, f"not drawn after {elapsed:.0f} s; see {shot}")
    assert first <= SWARM_DRAWN_S * load, f"drawn after {first:.0f} s; see {shot}"
    shot.unlink()
