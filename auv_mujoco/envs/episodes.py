"""An environment's episodes as runs: each episode is one :class:`~auv_mujoco.loop.run_once.RunSession`, so the
sinks ``run`` and sweeps use (a run directory, a recording, a sink of your own) see an episode as they see a run.

``ContainmentEnv(..., sinks=...)`` (and through it the Gymnasium and PettingZoo adapters) takes either

* a sequence of sinks, which see every episode: each episode starts, finishes and closes them again (a
  :class:`~auv_mujoco.loop.run_once.RunDirSink` given this way writes every episode into the same folder, so
  the last episode's files are what remains), or
* an :data:`EpisodeSinks` factory, called once per episode with the episode's index (0, 1, ... in the order
  the environment starts them) and its scenario (with the episode's seed), which returns that episode's
  sinks: :func:`episode_run_dirs` gives each episode a run directory of its own.

Lifecycle: ``reset()`` starts the session (after finishing the previous episode's, if it was still open) and
the sinks' ``start(loop)`` sees the loop before ``ClosedLoop.start``, as in :func:`~auv_mujoco.loop.run_once.run_once`.
The observers the sinks return are fed through a :class:`~auv_mujoco.loop.closed_loop.ObserverFeed` after
every control step. The episode's end (termination or the time limit: dm_env's ``LAST``) finishes the
session with ``episode_result()``: the observers' ``finish``, then every sink's ``ran`` and ``finish`` with
``compute_summary``'s summary, then ``close``. An episode cut short by ``reset()`` or ``close()`` is finished
then, with status "interrupted". A sink that raises is closed with the others and the error propagates from
the ``reset``, ``step`` or ``close`` that called it. An environment that is never closed leaves the sinks
of an episode it did not finish open.

Cost: without sinks the environment builds none of this and steps ``ClosedLoop.step`` as before. With sinks a
control period also reads the clock twice (``episode_result().wall_time_s`` is the wall time of the episode's
control periods, observers included) and asks the feed whether an observer is due.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from auv_mujoco.loop.closed_loop import ClosedLoop, ObserverFeed, RunResult
from auv_mujoco.loop.run_once import Outcome, RunDirSink, RunSession, Sink
from auv_mujoco.loop.stages import TauFn
from auv_mujoco.scenario.model import Scenario
from auv_mujoco.scenario.write import dump_scenario

__all__ = ["EPISODE_DIR", "EpisodeSinks", "Episodes", "FedStep", "episode_run_dirs", "episodes_of"]

EpisodeSinks = Callable[[int, Scenario], Sequence[Sink]]
"""``sinks(episode, scenario)``: the sinks of the environment's episode number ``episode`` (from 0), run on
``scenario`` (the episode's, with its seed)."""

EPISODE_DIR = "episode-{:05d}"
"""The folder name of episode i under :func:`episode_run_dirs`' root."""


def episode_run_dirs(root: Path | str) -> EpisodeSinks:
    """Sinks giving each episode its run directory ``root / EPISODE_DIR.format(i)`` (trajectory.npz,
    metrics.json and the episode's scenario.toml, docs/run-directory.md), written when the episode ends."""
    root = Path(root)

    def sinks(episode: int, scenario: Scenario) -> Sequence[Sink]:
        return [RunDirSink(root / EPISODE_DIR.format(episode), dump_scenario(scenario))]

    return sinks


def episodes_of(sinks: Sequence[Sink] | EpisodeSinks | None) -> Episodes | None:
    """The episodes' sessions of an environment given ``sinks`` (module docstring); None for no sinks."""
    if sinks is None or (not callable(sinks) and len(sinks) == 0):
        return None
    return Episodes(sinks)


class FedStep:
    """One control period, ``loop.step(tau_fn)``, followed by feeding the episode's observers; it also sums the
    wall time of the periods (the episode's ``wall_time_s``).

    Args:
        loop: the episode's loop, already started.
        observers: what the sinks' start returned.
    """

    def __init__(self, loop: ClosedLoop, observers: Sequence) -> None:
        self._loop = loop
        self.feed = ObserverFeed(observers, loop.n_steps, time.perf_counter())
        self.wall_s = 0.0
        """Wall time spent in the episode's control periods so far, s."""

    def __call__(self, tau_fn: TauFn) -> None:
        loop = self._loop
        t0 = time.perf_counter()
        try:
            loop.step(tau_fn)
            self.feed.after(loop.k, time.perf_counter(), loop.recorder)
        finally:
            self.wall_s += time.perf_counter() - t0


class Episodes:
    """The run sessions of an environment's episodes, one at a time (module docstring).

    Args:
        sinks: a sequence of sinks that see every episode, or an :data:`EpisodeSinks` factory.
    """

    def __init__(self, sinks: Sequence[Sink] | EpisodeSinks) -> None:
        if callable(sinks):
            self._make: EpisodeSinks = sinks
        else:
            fixed = tuple(sinks)
            self._make = lambda episode, scenario: fixed
        self.started = 0
        """Episodes whose session was started so far (the next episode's index)."""
        self._session: RunSession | None = None
        self._fed: FedStep | None = None

    @property
    def open(self) -> bool:
        """Whether an episode's session is started and not yet finished."""
        return self._session is not None

    @property
    def wall_s(self) -> float:
        """Wall time of the present (or last) episode's control periods, s (0 before the first)."""
        return 0.0 if self._fed is None else self._fed.wall_s

    def begin(self, loop: ClosedLoop) -> None:
        """Start the next episode's session on ``loop``, before the loop is started: its sinks' ``start``.

        Raises:
            RuntimeError: the previous episode's session is still open (``end`` it first).
        """
        if self._session is not None:
            raise RuntimeError("Episodes.begin: the previous episode's session is still open")
        index = self.started
        self.started += 1
        self._fed = None
        session = RunSession(loop.scenario, self._make(index, loop.scenario), loop=loop)
        session.start()  # a sink that raises: the ones started are closed, and no session is kept
        self._session = session

    def fed_step(self) -> FedStep:
        """Once the loop is started: what runs each control period of the episode (``loop.step`` and the
        observers' feed)."""
        if self._session is None:
            raise RuntimeError("Episodes.fed_step: no episode's session is open")
        self._fed = FedStep(self._session.loop, self._session.observers)
        return self._fed

    def end(self, result: RunResult) -> Outcome | None:
        """Finish the open session with ``result``: the observers' finish, the sinks' ran, finish and close
        (close also when one raised); None if no session is open.

        The sinks are given ``result`` of the scenario the session started with: a seed set on the
        environment since then (``env.seed``, or the Gymnasium adapter's ``reset(seed=...)``) is the next
        episode's.
        """
        session, self._session = self._session, None
        if session is None:
            return None
        if result.scenario is not session.scenario:
            result = dataclasses.replace(result, scenario=session.scenario)
        with session:
            if self._fed is not None:
                self._fed.feed.finish(result)
            return session.finish(result)
