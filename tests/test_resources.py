"""Shipped data (models/, scenarios/, sweeps/) is found with importlib.resources in both layouts: the
installed wheel's auv_mujoco/_data/<folder> and a source checkout's top-level folders; a clear error names
both places when neither exists."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from auv_mujoco import resources

ROOT = Path(__file__).resolve().parents[1]


def test_the_package_under_test_finds_its_shipped_folders():
    """The copy under test finds its own data: auv_mujoco/_data/<folder> when installed from a wheel (as in
    CI), the checkout's top-level folders otherwise (both layouts are also built from scratch below)."""
    package = Path(resources.__file__).resolve().parent
    installed = (package / "_data").is_dir()
    for folder in resources.FOLDERS:
        want = package / "_data" / folder if installed else package.parent / folder
        assert resources.data_dir(folder) == want
    assert resources.model_path("auv").is_file() and resources.model_path("leader").is_file()
    assert {"paper", "current", "turning", "large"} <= set(resources.shipped("scenarios"))
    assert resources.shipped("sweeps")


def _fake_package(root: Path) -> Path:
    """A copy of just the package's resources module at root/auv_mujoco (no data anywhere yet)."""
    pkg = root / "auv_mujoco"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    shutil.copy(resources.__file__, pkg / "resources.py")
    return pkg


def _probe(root: Path, code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([sys.executable, "-c", "import auv_mujoco.resources as r\n" + code],
                          cwd=root, env=env, capture_output=True, text=True)


def test_installed_data_is_preferred_and_checkout_data_is_the_fallback(tmp_path):
    pkg = _fake_package(tmp_path / "site")
    (pkg / "_data" / "scenarios").mkdir(parents=True)
    (pkg / "_data" / "scenarios" / "installed.toml").write_text("")
    (tmp_path / "site" / "scenarios").mkdir()
    (tmp_path / "site" / "scenarios" / "checkout.toml").write_text("")
    (tmp_path / "site" / "sweeps").mkdir()
    (tmp_path / "site" / "sweeps" / "only_here.toml").write_text("")
    proc = _probe(tmp_path / "site", "print(r.shipped('scenarios'), r.shipped('sweeps'), r.scenarios_dir())")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[:2] == ["['installed']", "['only_here']"]
    assert Path(proc.stdout.split()[2]) == pkg / "_data" / "scenarios"


def test_missing_data_is_a_clear_error_naming_both_places(tmp_path):
    pkg = _fake_package(tmp_path / "site")
    proc = _probe(tmp_path / "site", "r.models_dir()")
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("auv_mujoco.resources.MissingDataError: cannot find the shipped models/ folder")
    assert str(pkg / "_data" / "models") in last and str(tmp_path / "site" / "models") in last
    assert "pip install ." in last
    proc = _probe(tmp_path / "site", "r.shipped('scenarios')")
    assert "MissingDataError: cannot find the shipped scenarios/ folder" in proc.stderr


def test_unknown_folder_is_refused():
    with pytest.raises(ValueError, match="unknown data folder 'model'"):
        resources.data_dir("model")
