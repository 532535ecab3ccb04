"""A real browser opens a served recording: Rerun's web viewer in headless Chromium.

One test (the software-rendered viewer needs 30-45 s on 2 cores; the test stops as soon as it has drawn): a short run is recorded, served with
``serve`` (what ``replay --web`` does), opened in the system Chromium through Playwright, and the screenshot
is checked for what the recording draws, not for the viewer's chrome:

* the page's console shows the web viewer started and loaded data from our gRPC proxy;
* the screenshot is not blank nor Rerun's welcome screen: the standard deviation of its grey levels is
  above 24 (of 255); measured at 1600x1000: the welcome screen (served with no recording) 20.0, its loading
  page 20.8, this test's loaded viewer 27.9-28.5 (three layouts tried);
* the plan view (left half, below the top bar) holds pixels of the followers' green (inside the hull, the
  membership colour) and of every trail colour that no other entity of the plan view is drawn in (within 40
  per channel: Rerun shades the dots; of the five followers' tab10 colours only F5's purple is: blue is near the
  leaders', orange near the targets', green and red near the membership colours), at least 30 each. Their
  absence would mean the recording was not drawn, or the membership colours were lost. Measured on the loaded
  page of this 10-s run: 1500 green and 215 purple pixels. A recording whose blueprint the viewer did not apply
  (its own grid layout, the plan view a small tile at the bottom right) gave 144 green and 0 purple;
* the page has stopped changing: the plan view of two screenshots POLL_S apart differs in fewer than
  MAX_CHANGED of its pixels, so a page still loading the recording (trails still growing) is not judged
  (measured: 0.002 % between the last two screenshots of the loaded page).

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
from auv_mujoco.sinks.rerun_layout import _HULL, _LEADER, _PALETTE, _TARGET, GREEN, RED
from auv_mujoco.sinks.web_viewer import serve

WAIT_S = 120.0
"""Longest wall time given to the viewer to load and draw, s (30-45 s measured with SwiftShader on 2 cores,
more when the other core is busy); the test looks every POLL_S and stops as soon as the recording is drawn."""
POLL_S = 3.0
MIN_STD = 24.0
MIN_PIXELS = 30
TOL = 40
MAX_CHANGED = 0.001
"""Fraction of the plan view's pixels that may differ between the last two screenshots of a loaded page."""
FOLLOWERS = 5  # the paper scenario's


def _distinct_trail_colours() -> list[tuple[int, ...]]:
    """The followers' trail colours farther than TOL, on some channel, from every other plan-view colour."""
    trails = [_PALETTE[i % len(_PALETTE)] for i in range(FOLLOWERS)]
    others = [GREEN, RED, _LEADER, _TARGET, _HULL]

    def far(a: tuple[int, ...], b: tuple[int, ...]) -> bool:
        return max(abs(x - y) for x, y in zip(a[:3], b[:3], strict=True)) > TOL

    return [c for c in trails if all(far(c, o) for o in others + [t for t in trails if t != c])]


def _missing() -> str | None:
    if chromium_path() is None:
        return "no Chromium on PATH (apt-get install chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install playwright)"
    return None


def _near(img: np.ndarray, rgb: tuple[int, ...]) -> int:
    return int(np.sum(np.all(np.abs(img[..., :3].astype(int) - np.array(rgb[:3])) <= TOL, axis=-1)))


@pytest.mark.slow
def test_web_viewer_shows_the_recording(tmp_path):
    why = _missing()
    if why:
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"CI: the browser test needs a browser: {why}")
        import warnings

        warnings.warn(f"test_browser SKIPPED: {why}", stacklevel=1)
        pytest.skip(f"SKIPPED (not in CI): {why}")
    from PIL import Image

    run = tmp_path / "run"
    assert cli.main(["run", "paper", "--duration", "10", "--out", str(run), "--quiet"]) == 0
    console: list[str] = []
    shot = tmp_path / "viewer.png"
    trail_colours = _distinct_trail_colours()
    assert trail_colours, "no trail colour is distinct from the other plan-view colours"
    t0 = time.monotonic()
    previous, changed = None, 1.0
    with serve(run / "recording.rrd", web_port=None, grpc_port=None) as viewer, launch_browser() as browser:
        page = open_viewer(browser, viewer.url, wait_s=POLL_S, console=console)
        while True:  # until the recording is drawn and still, or WAIT_S: the last screenshot is the one judged
            page.screenshot(path=str(shot))
            img = np.asarray(Image.open(shot).convert("RGB"))
            grey = img.mean(axis=-1)
            plan = img[40:, : img.shape[1] // 2]
            n_green, n_trail = _near(plan, GREEN), [_near(plan, c) for c in trail_colours]
            if previous is not None:
                changed = float(np.mean(np.any(plan != previous, axis=-1)))
            previous = plan
            drawn = grey.std() > MIN_STD and n_green >= MIN_PIXELS and min(n_trail) >= MIN_PIXELS
            if (drawn and changed < MAX_CHANGED) or time.monotonic() - t0 > WAIT_S:
                break
            page.wait_for_timeout(POLL_S * 1000)
    elapsed = time.monotonic() - t0
    text = "\n".join(console)
    assert "App started" in text, text[-2000:]  # the WebAssembly viewer ran
    assert grey.std() > MIN_STD, f"blank screenshot after {elapsed:.0f} s: std {grey.std():.1f}"
    assert n_green >= MIN_PIXELS and min(n_trail) >= MIN_PIXELS, (n_green, n_trail, f"see {shot}")
    assert changed < MAX_CHANGED, f"the page was still changing after {elapsed:.0f} s ({changed:.2%}); see {shot}"
    print(f"browser test: {elapsed:.1f} s, grey std {grey.std():.1f}, green px {n_green}, trail px {n_trail}, "
          f"changed {changed:.4%}")
    Path(shot).unlink()
