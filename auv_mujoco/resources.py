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


def shipped(folder: str) -> list[str]:
    """Names (file stems, sorted) of the shipped `*.toml` files in `scenarios/` or `sweeps/`."""
    try:
        d = _data_dir(folder)
    except FileNotFoundError:
        return []
    return sorted(p.stem for p in d.glob("*.toml") if p.is_file())


def find_shipped(source: str | Path, folder: str, what: str) -> tuple[Path, str]:
    """Resolve a file path or the name of a shipped file: (path, label for messages).

    Raises:
        ConfigError: neither a file nor a shipped name (the message lists the shipped ones).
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
    """Path of a shipped model: `auv` or `leader`."""
    return models_dir() / kind / f"{kind}.xml"
