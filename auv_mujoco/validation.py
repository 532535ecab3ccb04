"""Small validation helpers shared by the scenario and sweep loaders: a problem at a key path (`Issue`), how a
user's value is named in a message, and the checks for unknown keys, tables and strings."""

from __future__ import annotations

import difflib
import numbers
import re
import typing
from collections.abc import Mapping
from typing import Any

import numpy as np


class Issue(Exception):
    """A problem at a key path, turned into a one-line ConfigError by the loader that raised it."""

    def __init__(self, path: str, what: str) -> None:
        super().__init__(f"{path}: {what}")
        self.path = path
        self.what = what


def one_line(msg: object) -> str:
    """The message folded onto one line."""
    return " ".join(str(msg).split())


def key_part(k: object) -> str:
    k = str(k)
    return k if re.fullmatch(r"[A-Za-z0-9_\-]+", k) else toml_string(k)


def join_key(path: str, key: object) -> str:
    return key_part(key) if not path else f"{path}.{key_part(key)}"


def describe(v: Any) -> str:
    """How a user value is named in a message ("a string 'abc'", "a table", ...)."""
    if isinstance(v, (bool, np.bool_)):
        return f"a boolean ({'true' if v else 'false'})"
    if isinstance(v, str):
        r = repr(v)
        return f"a string {r if len(r) <= 40 else r[:37] + '...'}"
    if isinstance(v, Mapping):
        return "a table"
    if isinstance(v, (list, tuple)):
        return f"an array of {len(v)} item{'' if len(v) == 1 else 's'}"
    if isinstance(v, numbers.Integral):
        return f"the integer {int(v)}"
    if isinstance(v, numbers.Real):
        return repr(float(v))
    if v is None:
        return "nothing (None)"
    return f"a {type(v).__name__}"


def check_unknown_keys(table: Mapping[str, Any], allowed: typing.Sequence[str], path: str) -> None:
    for k in table:
        if k not in allowed:
            close = difflib.get_close_matches(str(k), list(allowed), n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(allowed)}"
            raise Issue(join_key(path, k), f"unknown key ({hint})")


def is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def as_string(v: Any, path: str) -> str:
    if not isinstance(v, str):
        raise Issue(path, f"expected a string, got {describe(v)}")
    return v


def as_table(v: Any, path: str) -> Mapping[str, Any]:
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise Issue(path, f"expected a table, got {describe(v)}")
    return v


def toml_string(s: str) -> str:
    escapes = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b", "\f": "\\f"}
    out = []
    for ch in s:
        if ch in escapes:
            out.append(escapes[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'
