"""A sweep's figures drawn side by side in spawned processes are the figures drawn one after the other."""

from __future__ import annotations

import multiprocessing
import os

import pytest
from fixtures.figures import broken, sine

from auv_mujoco.sweeps.drawing import Drawings


def test_figures_drawn_side_by_side_are_byte_identical_to_drawn_here(tmp_path):
    """The drawing processes started before the figures are added (as a sweep does); the sweep tests' own
    write_summary calls start theirs in draw()."""
    side, here = Drawings(cpus=2, processes=2), Drawings(cpus=1)
    for d, sub in ((side, "side"), (here, "here")):
        (tmp_path / sub).mkdir()
        for periods in (1.0, 2.5, 4.0):
            d.add(sine, tmp_path / sub / f"sine{periods:g}.png", periods)
    paths = side.draw()
    assert [p.name for p in paths] == ["sine1.png", "sine2.5.png", "sine4.png"]
    assert here.draw() == [tmp_path / "here" / p.name for p in paths]
    for p in paths:
        assert p.read_bytes() == (tmp_path / "here" / p.name).read_bytes()
    assert {int(p.with_suffix(".pid").read_text()) for p in paths}.isdisjoint({os.getpid()})  # other processes
    assert {int((tmp_path / "here" / p.with_suffix(".pid").name).read_text()) for p in paths} == {os.getpid()}
    side.close()
    assert not multiprocessing.active_children()


def test_a_figure_that_raises_raises_in_the_caller(tmp_path):
    d = Drawings(cpus=2)
    d.add(sine, tmp_path / "ok.png", 1.0)
    d.add(broken, tmp_path / "bad.png", "no data for this axis")
    with pytest.raises(ValueError, match="no data for this axis"):
        d.draw()
    assert not multiprocessing.active_children()
