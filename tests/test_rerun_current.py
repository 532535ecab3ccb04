"""The current's arrows in the Rerun recording (auv_mujoco.sinks.rerun_current): where they are and what they
show, against the closed form of the field."""

from __future__ import annotations

from pathlib import Path

import fleet_fixtures as ff
import numpy as np
import pytest
from test_current_fields import VORTEX, vortex_hand

from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.sinks import rerun_current as rc
from auv_mujoco.world.currents import make_current


def test_the_arrows_are_the_field_on_a_grid_over_the_fleet():
    sc = ff.scenario(current=VORTEX, **{"simulation.duration_s": 1.2})
    a = ClosedLoop(sc).run().arrays
    idx = rc._samples(a["t_s"])  # noqa: SLF001 -- the sample grid
    np.testing.assert_allclose(a["t_s"][idx], [0.0, 0.5, 1.0, 1.199], atol=1e-9)
    where, vel = rc.current_grid_arrows(sc, a, idx, make_current(sc.current, dt_s=0.001, seed=0))
    assert where.shape == (4, rc.GRID_N**2, 2)
    kw = {"c": (8.0, 1.0), "gamma": 14.0, "rc": 4.0, "drift": (0.05, -0.03)}
    for j, k in enumerate(idx):
        want = np.array([vortex_hand(x, y, a["t_s"][k], **kw) for x, y in where[j]])
        np.testing.assert_allclose(vel[j], want, rtol=1e-12, atol=1e-15)
        for p in np.concatenate([a["eta"][k, :, :2], a["leaders_eta"][k, :, :2]]):  # the grid covers them all
            assert (where[j].min(axis=0) + rc.MARGIN_M - 1e-9 <= p).all()
            assert (p <= where[j].max(axis=0) - rc.MARGIN_M + 1e-9).all()


def test_a_uniform_current_is_drawn_as_recorded():
    sc = ff.scenario(current=ff.CURRENT, **{"simulation.duration_s": 0.6})
    a = ClosedLoop(sc).run().arrays
    idx = rc._samples(a["t_s"])  # noqa: SLF001
    _, vel = rc.current_grid_arrows(sc, a, idx)
    np.testing.assert_array_equal(vel, np.broadcast_to(a["current_world"][idx, None, :2], vel.shape))


@pytest.mark.slow
def test_the_recording_has_the_current(tmp_path: Path, cli) -> None:
    r = cli("run", "paper_eddy", "--duration", "0.6", "--out", tmp_path / "e")
    assert r.returncode == 0, r.stderr
    assert "/world/current" in _entities(tmp_path / "e" / "recording.rrd")
    r = cli("run", "paper", "--duration", "0.3", "--out", tmp_path / "p")
    assert r.returncode == 0, r.stderr
    assert "/world/current" not in _entities(tmp_path / "p" / "recording.rrd")


def _entities(path: Path) -> set[str]:
    """Every entity path of a recording, read with Rerun's own reader (the one-screen summary folds them)."""
    from rerun.chunk import RrdReader

    return {ch.entity_path for ch in RrdReader(path).stream()}
