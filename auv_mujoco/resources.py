"""Where the shipped data lives: the MuJoCo models (``models/``), scenarios (``scenarios/``) and sweeps
(``sweeps/``), found with :mod:`importlib.resources`.

In an installed wheel they are package data at ``auv_mujoco/_data/<folder>`` (placed there by the build); in a
source checkout or an editable install they are the repository's top-level folders beside the package. The
installed copy wins when both exist. If neither exists the installation is incomplete, and every function here
says so with a :class:`MissingDataError` naming both places.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

__all__ = [
    "FOLDERS",
    "MissingDataError",
    "data_dir",
    "find_shipped",
    "model_path",
    "models_dir",
    "scenarios_dir",
    "shipped",
    "sweeps_dir",
]

FOLDERS = ("models", "scenarios", "sweeps")
"""The shipped data folders."""


class MissingDataError(FileNotFoundError):
    """A shipped data folder is neither in the installed package nor in the source checkout."""


def _candidates(name: str) -> tuple[Traversable, Traversable]:
    """(the installed package data folder, the checkout's top-level folder) for ``name``."""
    from importlib.resources import files  # here, not at the top: it costs ~10 ms to import

    package = files("auv_mujoco")
    installed = package / "_data" / name
    if isinstance(package, Path):
        return installed, package.parent / name
    return installed, installed  # not a plain folder (e.g. a zip): only package data can exist there


def _data_dir(name: str) -> Path:
    if name not in FOLDERS:
        raise ValueError(f"unknown data folder {name!r} (known: {', '.join(FOLDERS)})")
    installed, checkout = _candidates(name)
    for candidate in (installed, checkout):
        if candidate.is_dir():
            if not isinstance(candidate, Path):
                raise MissingDataError(
                    f"the shipped {name}/ folder is inside {candidate}, which is not a folder on disk: "
                    "install auv-mujoco as files (pip install .), not as a zip"
                )
            return candidate
    raise MissingDataError(
        f"cannot find the shipped {name}/ folder: looked in {installed} (installed package) and {checkout} "
        "(source checkout); reinstall auv-mujoco (pip install .)"
    )


def data_dir(name: str) -> Path:
    """The folder of shipped data ``name`` ("models", "scenarios" or "sweeps") on disk.

    Raises:
        MissingDataError: the folder is neither installed nor in the checkout (the message names both places).
    """
    return _data_dir(name)


def models_dir() -> Path:
    return _data_dir("models")


def scenarios_dir() -> Path:
    return _data_dir("scenarios")


def sweeps_dir() -> Path:
    return _data_dir("sweeps")


def shipped(folder: str) -> list[str]:
    """Names (file stems, sorted) of the shipped ``*.toml`` files in ``scenarios/`` or ``sweeps/``.

    Raises:
        MissingDataError: the folder is missing.
    """
    return sorted(p.stem for p in _data_dir(folder).glob("*.toml") if p.is_file())


def find_shipped(source: str | Path, folder: str, what: str) -> tuple[Path, str]:
    """Resolve a file path or the name of a shipped file: (path, label for messages).

    Raises:
        ConfigError: neither a file nor a shipped name (the message lists the shipped ones).
        MissingDataError: ``source`` is not a file and the shipped folder is missing.
    """
    from auv_mujoco.errors import ConfigError

    path = Path(source)
    if path.is_file():
        return path, str(source)
    names = shipped(folder)
    if str(source) not in names:
        raise ConfigError(
            f"{what} {str(source)!r} not found: not a file, and not a shipped {what} "
            f"(shipped: {', '.join(names) if names else 'none'})"
        )
    return _data_dir(folder) / f"{source}.toml", f"{source}.toml"


def model_path(kind: str) -> Path:
    """Path of a shipped model: ``auv`` or ``leader``."""
    return models_dir() / kind / f"{kind}.xml"
