"""Key paths into a scenario's TOML dict: ``followers[0].eta0[2]`` parsed, looked up and written."""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from typing import Any

__all__ = ["KeyPathError", "format_path", "get_path", "parse_path", "set_path"]


class KeyPathError(ValueError):
    """A key path that cannot be followed in a scenario dict."""


_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)")


def parse_path(path: str) -> list[str | int]:
    """``"followers[0].eta0[2]"`` -> ``["followers", 0, "eta0", 2]``.

    Raises:
        KeyPathError: not a dotted key path.
    """
    if not isinstance(path, str) or not path:
        raise KeyPathError("expected a dotted key path like 'disturbance.sigma'")
    out: list[str | int] = []
    for seg in path.split("."):
        m = _SEGMENT.fullmatch(seg)
        if not m:
            raise KeyPathError(
                f"{path!r} is not a key path: use names joined by '.', with [i] to pick an array entry "
                "(e.g. 'followers[0].eta0')"
            )
        out.append(m.group(1))
        out.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return out


def _lookup(data: Any, tokens: list[str | int]) -> tuple[bool, Any]:
    node = data
    for t in tokens:
        if isinstance(t, int):
            if not isinstance(node, list) or t >= len(node):
                return False, None
        elif not isinstance(node, Mapping) or t not in node:
            return False, None
        node = node[t]
    return True, node


def get_path(
    data: Mapping[str, Any], path: str, resolved: Mapping[str, Any] | None = None
) -> tuple[bool, Any]:
    """(found, value) at a key path, looked up in data, then in the resolved (every default) dict."""
    tokens = parse_path(path)
    found, value = _lookup(data, tokens)
    if not found and resolved is not None:
        found, value = _lookup(resolved, tokens)
    return found, value


def set_path(data: dict[str, Any], path: str, value: Any, resolved: Mapping[str, Any] | None = None) -> None:
    """Write value at a key path of a TOML dict, in place.

    A missing table on the way is created; a missing array that an index needs is copied from ``resolved``
    (the base scenario with every default written out), so ``vehicle.d_lin[0]`` works when the file leaves
    ``d_lin`` at its default.

    Raises:
        KeyPathError: the path cannot be followed (an index past the end of an array, a key under a value).
    """
    tokens = parse_path(path)
    node: Any = data
    rnode: Any = resolved
    done: list[str | int] = []
    for j, t in enumerate(tokens):
        last = j == len(tokens) - 1
        nxt = None if last else tokens[j + 1]
        where = format_path(done) or "the top level"
        rchild = None
        if isinstance(t, int):
            if not isinstance(node, list):
                raise KeyPathError(f"{where} is not an array, cannot take entry [{t}]")
            if t >= len(node):
                raise KeyPathError(f"{where} has {len(node)} entries, there is no [{t}]")
            if isinstance(rnode, list) and t < len(rnode):
                rchild = rnode[t]
            if last:
                node[t] = value
                return
        else:
            if not isinstance(node, dict):
                raise KeyPathError(f"{where} is a value, not a table: it has no key {t!r}")
            if isinstance(rnode, Mapping):
                rchild = rnode.get(t)
            if last:
                node[t] = value
                return
            if t not in node:
                if isinstance(nxt, int):
                    if not isinstance(rchild, list):
                        raise KeyPathError(
                            f"{format_path([*done, t])} is not set in the base scenario: give the whole "
                            "array instead of one entry"
                        )
                    node[t] = copy.deepcopy(rchild)
                else:
                    node[t] = {}
        node = node[t]
        rnode = rchild
        done.append(t)


def format_path(tokens: list[str | int]) -> str:
    """``["followers", 0, "eta0"]`` -> ``"followers[0].eta0"`` (the inverse of :func:`parse_path`)."""
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out
