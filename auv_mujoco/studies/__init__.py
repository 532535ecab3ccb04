"""Studies made of a finished sweep's table: the paired-run ratios (:mod:`auv_mujoco.studies.pairs`, written for
every sweep with ``[sweep.pairs]``) and the extra figures a sweep file may ask for with ``[sweep] figure``
(:data:`FIGURES`). The sweep engine (:mod:`auv_mujoco.sweeps`) runs the runs and writes the table; it knows
these only through this module."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any


def _margins(out_dir: Path, sweep: Any, records: list[dict[str, Any]], *, plot: bool, drawings: Any = None
             ) -> tuple[str, list[Path]]:
    from auv_mujoco.studies.margins import write_margins

    return write_margins(out_dir, sweep, records, plot=plot, drawings=drawings)


def _medium_margins(out_dir: Path, sweep: Any, records: list[dict[str, Any]], *, plot: bool, drawings: Any = None
                    ) -> tuple[str, list[Path]]:
    from auv_mujoco.studies.margins import MEDIUM_KEYS, MEDIUM_LABELS, write_margins

    return write_margins(out_dir, sweep, records, plot=plot, drawings=drawings, keys=MEDIUM_KEYS,
                         labels=MEDIUM_LABELS)


FIGURES: dict[str, Callable[..., tuple[str, list[Path]]]] = {"margins": _margins, "medium_margins": _medium_margins}
"""``[sweep] figure`` names: ``write(out_dir, sweep, records, plot=..., drawings=...)`` -> (summary text, files
written); with ``drawings`` (:class:`auv_mujoco.sweeps.drawing.Drawings`) the figures are added to them."""
