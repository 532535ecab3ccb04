"""Reading a finished .rrd back: one screen about what it holds (``auv-mujoco replay`` without a viewer).

One screen at any fleet size: at most ``SCREEN_LINES`` lines with replay's own last line of at most ``SCREEN_COLUMNS`` characters. Entities
that differ only by a follower's name (``/world/followers/F1``, ``/signals/s/F1``, ...) are one line, ``<name>``
standing for the names (the first few, then how many); past the last line, how many groups were left out.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from auv_mujoco.errors import ConfigError
from auv_mujoco.sinks.rerun_layout import PER_FOLLOWER_PARENTS, TIMELINE

__all__ = ["SCREEN_COLUMNS", "SCREEN_LINES", "summarize_rrd"]

SCREEN_LINES = 24
SCREEN_COLUMNS = 120


def _fit(line: str) -> str:
    return line if len(line) <= SCREEN_COLUMNS else line[: SCREEN_COLUMNS - 3] + "..."


def _names_text(names: list[str], room: int) -> str:
    """``names`` comma-separated in at most ``room`` characters (the first ones, then "... (N in all)")."""
    full = ", ".join(names)
    if len(full) <= room:
        return full
    shown: list[str] = []
    for n in names:
        tail = f", ... ({len(names)} in all)"
        if len(", ".join([*shown, n])) + len(tail) > room:
            break
        shown.append(n)
    return ", ".join(shown) + f", ... ({len(names)} in all)"


def _merge_siblings(items: list[tuple[str, dict[str, Any]]], room: int,
                    followers: set[str]) -> list[tuple[str, dict[str, Any]]]:
    """While there are more than ``room`` groups: the largest set of leaves of one parent becomes one line,
    ``/parent/{a, b, c}`` (their rows, static flags, archetypes and names joined); sets of follower names
    (a law's signals, ``/signals/<signal>/F1``) last."""
    while len(items) > room:
        parents: dict[str, list[int]] = {}
        for i, (k, _) in enumerate(items):
            head, _, leaf = k.rpartition("/")
            if head and not leaf.startswith("{"):
                parents.setdefault(head, []).append(i)
        best = max(parents.items(), default=None, key=lambda kv: (
            not all(items[i][0].rpartition("/")[2] in followers for i in kv[1]), len(kv[1])))
        if best is None or len(best[1]) < 2:
            break
        head, members = best
        g = {"rows": set(), "static": False, "archetypes": set(), "names": []}
        for i in members:
            gi = items[i][1]
            g["rows"] |= gi["rows"]
            g["static"] |= gi["static"]
            g["archetypes"] |= gi["archetypes"]
            g["names"] += [n for n in gi["names"] if n not in g["names"]]
        key = head + "/{" + ", ".join(items[i][0].rpartition("/")[2] for i in members) + "}"
        keep = [it for i, it in enumerate(items) if i not in set(members)]
        keep.insert(members[0], (key, g))
        items = keep
    return items


def _verdict(text: str) -> str:
    """The /summary document's heading and its checks line, in one line."""
    lines = [x.strip() for x in text.splitlines()]
    head = next((x.lstrip("# ") for x in lines if x.startswith("# ")), "")
    checks = next((x.lstrip("# ") for x in lines if x.startswith("## Checks")), "")
    return f"summary: {head}" + (f"; {checks}" if checks else "")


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
        summary_text = ""
        t_min, t_max = math.inf, -math.inf
        for ch in reader.stream():
            e = entities.setdefault(ch.entity_path, {"rows": 0, "static": False, "archetypes": set()})
            rb = ch.to_record_batch()
            e["archetypes"].update(name.split(":")[0] for name in rb.schema.names if ":" in name)
            if ch.is_static:
                e["static"] = True
                if ch.entity_path == "/summary" and "TextDocument:text" in rb.schema.names:
                    summary_text = str(rb.column("TextDocument:text").to_pylist()[-1][0])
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
    lines += [f"application {app!r}, recording {rid!r}, blueprints: {n_blueprints}" for app, rid in recs] or [
        f"no recording, blueprints: {n_blueprints}"]
    if math.isfinite(t_min):
        lines.append(f"{TIMELINE}: {t_min:.3f} s .. {t_max:.3f} s")
    if summary_text:
        lines.append(_verdict(summary_text))
    prefix = f"/world/{PER_FOLLOWER_PARENTS[0]}/"
    followers = {k[len(prefix):].split("/")[0] for k in entities if k.startswith(prefix)}
    groups: dict[str, dict[str, Any]] = {}
    for k in sorted(entities):
        if k.startswith("/__"):
            continue
        parts = k.split("/")
        name = None
        for i in range(1, len(parts)):
            if parts[1] == "signals" and parts[i] in followers:  # a law's own signals keep their paths
                break
            if parts[i] in followers or (i < len(parts) - 1 and parts[i] in PER_FOLLOWER_PARENTS):
                j = i if parts[i] in followers else i + 1
                name, parts[j] = parts[j], "<name>"
                break
        g = groups.setdefault("/".join(parts),
                              {"rows": set(), "static": False, "archetypes": set(), "names": []})
        g["rows"].add(entities[k]["rows"])
        g["static"] |= entities[k]["static"]
        g["archetypes"] |= entities[k]["archetypes"]
        if name is not None and name not in g["names"]:
            g["names"].append(name)
    width = 36
    lines.append(f"{'entity':<{width}}  {'samples':>9}  {'static':>6}  archetypes")
    room = SCREEN_LINES - 1 - len(lines)  # and the line that replay adds (how to open it in a browser)
    items = _merge_siblings(list(groups.items()), room, followers)
    if len(items) > room:
        items, left_out = items[: room - 1], len(items) - (room - 1)
    else:
        left_out = 0
    for k, g in items:
        lo, hi = min(g["rows"]), max(g["rows"])
        rows = "-" if hi == 0 else f"{lo}" if lo == hi else f"{lo}..{hi}"
        line = f"{k:<{width}}  {rows:>9}  {'yes' if g['static'] else '':>6}  {', '.join(sorted(g['archetypes']))}"
        if len(k) > width:  # a merged line: the paths first, whole, then the figures
            line = f"{k}  {rows}{'  static' if g['static'] else ''}  {', '.join(sorted(g['archetypes']))}"
        if g["names"]:
            line += "  <name> in " + _names_text(g["names"], SCREEN_COLUMNS - len(line) - 12)
        lines.append(line)
    if left_out:
        lines.append(f"... and {left_out} more entity groups")
    return "\n".join(_fit(x) for x in lines)
