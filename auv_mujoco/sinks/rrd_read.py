"""Reading a finished .rrd back: one screen about what it holds (``auv-mujoco replay`` without a viewer)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.rerun_layout import PER_FOLLOWER_PARENTS, TIMELINE

__all__ = ["summarize_rrd"]


def summarize_rrd(path: Path | str) -> str:
    """One screen about an .rrd file: application and recording ids, time range, rows per entity.

    Raises:
        ConfigError: if the file does not exist or cannot be read as an .rrd.
    """
    import pyarrow as pa  # comes with rerun-sdk
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"summarize_rrd: no such file {p}")
    try:
        reader = RrdReader(p)
        recs = [(r.application_id, r.recording_id) for r in reader.recordings()]
        n_blueprints = len(reader.blueprints())
        entities: dict[str, dict[str, Any]] = {}
        t_min, t_max = math.inf, -math.inf
        for ch in reader.stream():
            e = entities.setdefault(ch.entity_path, {"rows": 0, "static": False, "archetypes": set()})
            rb = ch.to_record_batch()
            e["archetypes"].update(name.split(":")[0] for name in rb.schema.names if ":" in name)
            if ch.is_static:
                e["static"] = True
                continue
            e["rows"] += ch.num_rows
            if TIMELINE in rb.schema.names and ch.num_rows:
                ns = np.asarray(rb.column(TIMELINE).cast(pa.int64()).drop_null())
                if ns.size:
                    t_min, t_max = min(t_min, ns.min() * 1e-9), max(t_max, ns.max() * 1e-9)
    except ConfigError:
        raise
    except Exception as e:
        raise ConfigError(f"summarize_rrd: cannot read {p} as a Rerun recording: {e}") from e
    lines = [f"{p} ({p.stat().st_size / 1e6:.2f} MB)"]
    lines += [f"application {app!r}, recording {rid!r}" for app, rid in recs] or ["no recording"]
    lines.append(f"blueprints: {n_blueprints}")
    if math.isfinite(t_min):
        lines.append(f"{TIMELINE}: {t_min:.3f} s .. {t_max:.3f} s")
    groups: dict[str, dict[str, Any]] = {}
    for k in sorted(entities):
        if k.startswith("/__"):
            continue
        parts = k.split("/")
        name = None
        for i in range(1, len(parts) - 1):
            if parts[i] in PER_FOLLOWER_PARENTS:
                name, parts[i + 1] = parts[i + 1], "<name>"
                break
        g = groups.setdefault("/".join(parts),
                              {"rows": set(), "static": False, "archetypes": set(), "names": []})
        g["rows"].add(entities[k]["rows"])
        g["static"] |= entities[k]["static"]
        g["archetypes"] |= entities[k]["archetypes"]
        if name is not None:
            g["names"].append(name)
    width = max((len(k) for k in groups), default=10)
    lines.append(f"{'entity':<{width}}  {'samples':>9}  {'static':>6}  archetypes")
    for k, g in groups.items():
        lo, hi = min(g["rows"]), max(g["rows"])
        rows = "-" if hi == 0 else f"{lo}" if lo == hi else f"{lo}..{hi}"
        names = f"  <name> in {', '.join(g['names'])}" if g["names"] else ""
        lines.append(f"{k:<{width}}  {rows:>9}  {'yes' if g['static'] else '':>6}  "
                     f"{', '.join(sorted(g['archetypes']))}{names}")
    return "\n".join(lines)
