"""Scenarios: the frozen data model (``model``), reading and validating TOML (``load``), writing it
(``write``) and the generated key reference (``reference``); ``fields`` reads keys, defaults and meanings
off the dataclasses for all three.

The public functions are re-exported here lazily, so that ``import auv_mujoco.scenario`` stays cheap and
imports a submodule only when one of its names is first used.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "load_scenario": "load",
    "loads_scenario": "load",
    "parse_scenario": "load",
    "shipped_scenarios": "load",
    "validate_document": "load",
    "dump_scenario": "write",
    "toml_dumps": "write",
    "reference_table": "reference",
    "Scenario": "model",
}

__all__ = [
    "Scenario",
    "dump_scenario",
    "load_scenario",
    "loads_scenario",
    "parse_scenario",
    "reference_table",
    "shipped_scenarios",
    "toml_dumps",
    "validate_document",
]


def __getattr__(name: str) -> object:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
