"""Limits of what a scenario (or sweep) document may hold, checked before anything is built from it.

A TOML document is walked iteratively (no recursion, so a document nested thousands of levels deep is an
error, not a RecursionError) and refused, naming the key, when it holds

* tables or arrays nested deeper than ``MAX_DEPTH``;
* arrays longer than ``MAX_ITEMS`` or strings longer than ``MAX_STRING``;
* an integer outside int64 (``seed``, ``every``, ``n_hidden`` reach numpy and C as 64-bit or smaller);
* a finite number of magnitude beyond ``MAX_MAGNITUDE`` = sqrt(float64 max) / 10: its square (every norm,
  every quadratic damping term, eq. (2)) overflows to inf, so such a run can only diverge;
* a control character (ESC, BEL, NUL, ...; tab and newline only in ``description``) or a Unicode format
  character (bidirectional overrides) in a string: they would reach the terminal and file names.

Non-finite numbers are left to the loader, which names them in its own words. What a run will need in
memory is estimated separately (:mod:`auv_mujoco.loop.budget`).
"""

from __future__ import annotations

import math
import sys
import tomllib
import unicodedata
from collections.abc import Mapping
from typing import Any

from auv_mujoco.errors import ConfigError

MAX_DEPTH = 32
"""Deepest nesting of tables and arrays (the deepest shipped key, controller.gains.k1[2], has depth 4)."""

MAX_ITEMS = 100_000
"""Longest array (followers, edges, waypoints, sweep values)."""

MAX_STRING = 100_000
"""Longest string, characters."""

MAX_MAGNITUDE = 1e153
"""Largest magnitude of a number: 10x below sqrt(1.8e308), so that its square and sums of squares fit."""

INT64_MAX = 2**63 - 1

C_INT_MAX = 2**31 - 1
"""Largest count the native core holds in a C int (``logging.every``, ``n_hidden``, physics steps per control
period)."""

MIN_STEP_S = 1e-6
"""Shortest physics timestep (and so control period), s."""

MAX_SECONDS = 1e12
"""Largest magnitude of a time (a period, a delay, an event time), s: about 31,700 years, so that a time over
the shortest control period (MIN_STEP_S) is at most 1e18 steps, within a 64-bit step count with room for the
run's own steps (at most 2^53)."""

MAX_STEPS = 2**53
"""Most control steps of one run: float64 counts every step exactly up to there."""


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """``tomllib.loads(text)`` with a nesting too deep for the parser turned into a ConfigError.

    Raises:
        tomllib.TOMLDecodeError: a syntax error (the caller reports it with its line and column).
        ConfigError: a document nested too deep (RecursionError inside tomllib).
    """
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"{source}: nested too deep (at most {MAX_DEPTH} levels of tables and arrays)") from None


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _bad_char(s: str, allow: str) -> str | None:
    for ch in s:
        if ch in allow:
            continue
        if unicodedata.category(ch) in ("Cc", "Cf"):
            return ch
    return None


def check_document(data: Any, source: str) -> None:
    """Refuse (ConfigError naming ``source`` and the key) a document beyond the module's limits."""
    stack: list[tuple[str, Any, int]] = [("", data, 0)]
    while stack:
        path, v, depth = stack.pop()
        where = f"{source}: {path}: " if path else f"{source}: "
        if isinstance(v, (Mapping, list, tuple)):
            if depth >= MAX_DEPTH:
                raise ConfigError(f"{where}nested deeper than {MAX_DEPTH} levels of tables and arrays")
            if isinstance(v, Mapping):
                if len(v) > MAX_ITEMS:
                    raise ConfigError(f"{where}more than {MAX_ITEMS} keys")
                for k, x in v.items():
                    ks = str(k)
                    bad = _bad_char(ks, "")
                    if bad is not None or len(ks) > MAX_STRING:
                        raise ConfigError(f"{where}a key holds a control character {bad!r} or is too long"
                                          if bad else f"{where}a key longer than {MAX_STRING} characters")
                    stack.append((_join(path, ks), x, depth + 1))
            else:
                if len(v) > MAX_ITEMS:
                    raise ConfigError(f"{where}{len(v)} items, more than the {MAX_ITEMS} allowed")
                for i, x in enumerate(v):
                    stack.append((f"{path}[{i}]", x, depth + 1))
        elif isinstance(v, bool):
            continue
        elif isinstance(v, int):
            if abs(v) > INT64_MAX:
                raise ConfigError(f"{where}the integer is beyond the 64-bit range (|x| <= {INT64_MAX})")
        elif isinstance(v, float):
            if math.isfinite(v) and abs(v) > MAX_MAGNITUDE:
                raise ConfigError(
                    f"{where}{v:.3g} is too large in magnitude (at most {MAX_MAGNITUDE:g}: its square must fit "
                    f"in a float64, else the run can only diverge)"
                )
        elif isinstance(v, str):
            if len(v) > MAX_STRING:
                raise ConfigError(f"{where}a string of {len(v)} characters, more than the {MAX_STRING} allowed")
            bad = _bad_char(v, "\t\n\r" if path == "description" else "")
            if bad is not None:
                raise ConfigError(f"{where}holds the control character {bad!r}; use printable characters only")


def terminal_safe(text: str) -> str:
    """``text`` with control and format characters shown as escapes (``\\x1b``), safe to print."""
    if _bad_char(text, "\t") is None:
        return text
    return "".join(ch.encode("unicode_escape").decode("ascii") if unicodedata.category(ch) in ("Cc", "Cf")
                   and ch != "\t" else ch for ch in text)


assert sys.float_info.max ** 0.5 > 10 * MAX_MAGNITUDE  # the documented margin


HEADING_RAD = 1e6
"""The largest |psi| an initial pose may hold, rad: the yaw is a hinge of MuJoCo's, whose positions beyond 1e10
are "bad" (a divergence at t = 0), and at 1e6 rad a double still holds the heading to 1.2e-10 rad."""

