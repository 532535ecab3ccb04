"""Where `models/` and `scenarios/` live: inside the installed wheel (`auv_mujoco/_data/`, placed there by the
build) or, from a checkout or an editable install, at the repository root beside the package."""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def _data_dir(name: str) -> Path:
    for candidate in (_PKG / "_data" / name, _PKG.parent / name):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"cannot find the {name}/ folder (looked in {_PKG / '_data'} and {_PKG.parent})")


def models_dir() -> Path:
    return _data_dir("models")


def scenarios_dir() -> Path:
    return _data_dir("scenarios")


def sweeps_dir() -> Path:
    return _data_dir("sweeps")


def model_path(kind: str) -> Path:
    """Path of a shipped model: `auv` or `leader`."""
    return models_dir() / kind / f"{kind}.xml"
