"""Which native parts are used: ``AUV_MUJOCO_NATIVE`` (read at each call) or a temporary override."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

ENV = "AUV_MUJOCO_NATIVE"
MODES = ("all", "forces", "off")

_override: str | None = None


def native_mode() -> str:
    """"all" (default), "forces" (force callback only) or "off", from AUV_MUJOCO_NATIVE (read at each call)."""
    if _override is not None:
        return _override
    v = os.environ.get(ENV, "1").strip().lower()
    if v in ("0", "off", "false", "no", "python"):
        return "off"
    if v == "forces":
        return "forces"
    return "all"


@contextlib.contextmanager
def override(mode: str) -> Iterator[None]:
    """Use `mode` ("all", "forces", "off") for objects built inside the block (bench, tests)."""
    global _override
    if mode not in MODES:
        raise ValueError(f"native mode must be one of {MODES}, got {mode!r}")
    old, _override = _override, mode
    try:
        yield
    finally:
        _override = old
