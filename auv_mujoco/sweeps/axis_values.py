"""The values of one sweep axis from its ``values``, ``range`` or ``random`` table.

Each function raises :class:`auv_mujoco.validation.Issue` (path, what) for a bad table; the sweep parser
(:mod:`auv_mujoco.sweeps.spec`) turns it into the one-line ``"<file>: <key.path>: <what>"`` error.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

from auv_mujoco.scenario import limits
from auv_mujoco.sweeps.design import format_value
from auv_mujoco.validation import Issue as _Issue
from auv_mujoco.validation import check_unknown_keys as _unknown
from auv_mujoco.validation import describe as _what
from auv_mujoco.validation import is_number as _is_num

__all__ = ["DISTRIBUTIONS", "RANDOM_KEYS", "RANGE_KEYS", "listed_values", "random_values", "range_values"]

RANGE_KEYS = ("start", "stop", "step", "num")
RANDOM_KEYS = ("dist", "low", "high", "mean", "std", "n", "seed")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "integers")
_INT64_MAX = 2**63 - 1


def listed_values(v: Any, path: str) -> list[Any]:
    """``values = [...]``: the listed values, in order."""
    if not isinstance(v, list):
        raise _Issue(path, f"expected an array of values, got {_what(v)}")
    return list(v)


def _number(t: Mapping[str, Any], key: str, path: str) -> float | int:
    if key not in t:
        raise _Issue(f"{path}.{key}", "required key missing")
    v = t[key]
    if not _is_num(v) or not math.isfinite(float(v)):
        raise _Issue(f"{path}.{key}", f"expected a finite number, got {_what(v)}")
    return v


def _clean(x: float) -> float:
    """Round away the last-bit noise of start + i * step (0.30000000000000004 -> 0.3)."""
    return float(f"{x:.12g}")


def range_values(t: Mapping[str, Any], path: str) -> list[Any]:
    """``range = {start, stop, step | num}``: as Python's range (step, stop excluded) or numpy's linspace
    (num, stop included)."""
    _unknown(t, RANGE_KEYS, path)
    start, stop = _number(t, "start", path), _number(t, "stop", path)
    if "step" in t and "num" in t:
        raise _Issue(path, "give step or num, not both")
    if "num" in t:
        num = t["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 0:
            raise _Issue(f"{path}.num", f"expected an integer >= 0, got {_what(num)}")
        _at_most(num, f"{path}.num")
        if num == 1:
            return [_clean(float(start))]
        return [_clean(start + (stop - start) * i / (num - 1)) for i in range(num)]
    step = _number(t, "step", path) if "step" in t else 1
    if step == 0:
        raise _Issue(f"{path}.step", "must not be 0")
    if all(isinstance(x, int) for x in (start, stop, step)):
        _at_most(len(range(start, stop, step)), path)
        return list(range(start, stop, step))
    n = max(0, math.ceil((stop - start) / step - 1e-9))
    _at_most(n, path)
    return [_clean(start + i * step) for i in range(n)]


def _at_most(n: int, path: str) -> None:
    """Refuse an axis of more values than one sweep may hold (limits.MAX_ITEMS), before building it."""
    if n > limits.MAX_ITEMS:
        raise _Issue(path, f"gives {n} values, more than the {limits.MAX_ITEMS} one axis may hold; split the sweep")


def random_values(t: Mapping[str, Any], path: str) -> list[Any]:
    """``random = {dist, low, high | mean, std, n, seed}``: n samples of a seeded distribution (distinct for
    scalar ``integers``)."""
    import numpy as np

    _unknown(t, RANDOM_KEYS, path)
    dist = t.get("dist", "uniform")
    if dist not in DISTRIBUTIONS:
        close = difflib.get_close_matches(str(dist), list(DISTRIBUTIONS), n=1, cutoff=0.6)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise _Issue(
            f"{path}.dist", f"unknown distribution {dist!r} ({hint}known: {', '.join(DISTRIBUTIONS)})"
        )
    if "n" not in t:
        raise _Issue(f"{path}.n", "required key missing (the number of samples)")
    n = t["n"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise _Issue(f"{path}.n", f"expected an integer >= 0, got {_what(n)}")
    _at_most(n, f"{path}.n")
    seed = t.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _Issue(f"{path}.seed", f"expected an integer >= 0, got {_what(seed)}")
    pair = ("mean", "std") if dist == "normal" else ("low", "high")
    for k in ("low", "high", "mean", "std"):
        if k in t and k not in pair:
            raise _Issue(f"{path}.{k}", f"not a parameter of {dist!r} (it takes {pair[0]} and {pair[1]})")
    a, b = (_param(t, k, path) for k in pair)
    shape = None
    if isinstance(a, list) or isinstance(b, list):
        la = len(a) if isinstance(a, list) else None
        lb = len(b) if isinstance(b, list) else None
        if la is not None and lb is not None and la != lb:
            raise _Issue(path, f"{pair[0]} and {pair[1]} have different lengths ({la} and {lb})")
        shape = la or lb
    a_arr, b_arr = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if dist == "normal":
        if np.any(b_arr < 0):
            raise _Issue(f"{path}.std", "must be >= 0")
    elif np.any(b_arr <= a_arr):
        raise _Issue(f"{path}.high", f"must be > low, got low {format_value(a)}, high {format_value(b)}")
    if dist == "loguniform" and np.any(a_arr <= 0):
        raise _Issue(f"{path}.low", "must be > 0 for a loguniform distribution")
    if dist == "integers":
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in _flat([a, b])):
            raise _Issue(path, "low and high of 'integers' must be integers")
        if shape is None and n > b - a:
            raise _Issue(f"{path}.n", f"{n} distinct integers do not fit in [{a}, {b})")
        if shape is None and b - a > _INT64_MAX:
            raise _Issue(path, f"[{a}, {b}) holds more than 2^63 - 1 integers, more than one draw can index")
    rng = np.random.default_rng(seed)
    size = (n,) if shape is None else (n, shape)
    if dist == "uniform":
        x = rng.uniform(a_arr, b_arr, size=size)
    elif dist == "loguniform":
        x = np.exp(rng.uniform(np.log(a_arr), np.log(b_arr), size=size))
    elif dist == "normal":
        x = rng.normal(a_arr, b_arr, size=size)
    else:
        if shape is None:  # distinct draws, so that e.g. random seeds never repeat a run
            # offsets into [a, b) drawn from the range's size, not from an array of it: the same draws as
            # choice(arange(a, b)), in memory of n values, whatever b - a
            return [a + int(v) for v in rng.choice(b - a, size=n, replace=False)]
        x = rng.integers(a_arr.astype(np.int64), b_arr.astype(np.int64), size=size)
        return [v.tolist() for v in x]
    return [v.tolist() for v in x] if shape else [float(v) for v in x]


def _flat(v: Any) -> list[Any]:
    return [y for x in v for y in _flat(x)] if isinstance(v, list) else [v]


def _param(t: Mapping[str, Any], key: str, path: str) -> Any:
    if key not in t:
        raise _Issue(f"{path}.{key}", "required key missing")
    v = t[key]
    if _is_num(v) and math.isfinite(float(v)):
        return v
    if isinstance(v, list) and v and all(_is_num(x) and math.isfinite(float(x)) for x in v):
        return list(v)
    raise _Issue(f"{path}.{key}", f"expected a finite number or an array of them, got {_what(v)}")
