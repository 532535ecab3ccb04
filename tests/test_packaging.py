"""The wheel the build backend makes: data folders, console script, py.typed and the native core, found and
loaded from the installed wheel (not from a checkout).

The wheel is built without build isolation when this environment has the build requirements of pyproject.toml
(setuptools at its declared floor, cffi, mujoco: the `test` extra and the runtime dependencies), else with it (pip fetches
them). With CI=true a wheel without the native core fails, elsewhere it is skipped loudly (tests/conftest.py).
"""

import configparser
import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from conftest import IN_CI, SKIP_TAG, release

ROOT = Path(__file__).resolve().parents[1]


def _has_build_requirements() -> bool:
    """setuptools at least the floor pyproject.toml's build requirements declare, cffi and mujoco."""
    requires = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["requires"]
    floor = next(r.split(">=", 1)[1] for r in requires if r.startswith("setuptools>="))
    try:
        have = importlib.metadata.version("setuptools")
    except importlib.metadata.PackageNotFoundError:
        return False
    return release(have) >= release(floor) and all(importlib.util.find_spec(m) for m in ("cffi", "mujoco"))


_TOP_LEVEL_JUNK = {".git", ".venv", "venv", "build", "dist", "runs", ".pytest_cache", ".ruff_cache"}


def _ignore(folder: str, names: list[str]) -> set[str]:
    """What a copy of the checkout leaves out: build products, virtual environments, run outputs."""
    top = Path(folder).resolve() == ROOT
    return {n for n in names if n == "__pycache__" or n.endswith((".so", ".pyd", ".egg-info"))
            or (top and n in _TOP_LEVEL_JUNK)}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """A wheel built from a copy of the checkout (the build writes build/ and *.egg-info beside the sources)."""
    out_dir = tmp_path_factory.mktemp("wheel")
    src = out_dir / "src"
    shutil.copytree(ROOT, src, ignore=_ignore)
    isolation = ["--no-build-isolation"] if _has_build_requirements() else []
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", *isolation, "-q", "-w", str(out_dir), str(src)],
        capture_output=True, text=True, check=False,
    )
    assert out.returncode == 0, out.stderr
    whl = next(out_dir.glob("auv_mujoco-*.whl"))
    site = out_dir / "site"
    with zipfile.ZipFile(whl) as z:
        names = z.namelist()
        z.extractall(site)
    return whl, names, site


def test_wheel_carries_models_scenarios_sweeps_and_finds_them(wheel, tmp_path):
    _, names, site = wheel
    assert "auv_mujoco/_data/models/auv/auv.xml" in names
    assert "auv_mujoco/_data/models/leader/leader.xml" in names
    for folder in ("scenarios", "sweeps"):
        shipped = sorted(p.name for p in (ROOT / folder).glob("*.toml"))
        assert shipped and all(f"auv_mujoco/_data/{folder}/{n}" in names for n in shipped), folder
    assert "auv_mujoco/py.typed" in names
    assert "controllers/dsc.py" in names and "auv_mujoco/native/loader.py" in names
    assert not [n for n in names if n.startswith(("tests/", "models/", "scenarios/", "sweeps/"))]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    probe = subprocess.run(
        [sys.executable, "-c",
         "import auv_mujoco.resources as r; print(r.models_dir()); print(r.scenarios_dir()); print(r.sweeps_dir())"],
        cwd=elsewhere, env=env, capture_output=True, text=True, check=False,
    )
    assert probe.returncode == 0, probe.stderr
    for found in probe.stdout.split():
        assert Path(found).is_relative_to(site), found


def test_wheel_declares_the_console_script(wheel):
    _, names, site = wheel
    ep = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    cp = configparser.ConfigParser()
    cp.read(site / ep)
    assert cp["console_scripts"]["auv-mujoco"] == "auv_mujoco.apps.cli:main"
    meta = (site / ep).parent.joinpath("METADATA").read_text()
    assert "Provides-Extra: gym" in meta and "Provides-Extra: ray" in meta and "Requires-Dist: cffi" in meta


def test_wheel_holds_the_native_core_and_loads_it_from_there(wheel, tmp_path):
    """The extension was built by the backend into the package; the installed copy is what runs, with no
    C source beside it, and it is not linked against libmujoco."""
    _, names, site = wheel
    cores = [n for n in names if n.startswith("auv_mujoco/native/_core.")]
    if not cores:
        msg = "the wheel has no auv_mujoco/native/_core.* (no C compiler at build time?)"
        pytest.fail(f"CI=true: {msg}") if IN_CI else pytest.skip(f"{SKIP_TAG}: {msg}")
    assert not [n for n in names if n.endswith((".c", ".h"))]
    if sys.platform.startswith("linux"):
        ldd = subprocess.run(["ldd", str(site / cores[0])], capture_output=True, text=True, check=False)
        assert "libmujoco" not in ldd.stdout, ldd.stdout
    env = {**os.environ, "PYTHONPATH": str(site), "AUV_MUJOCO_NATIVE": "1"}
    probe = subprocess.run(
        [sys.executable, "-c", ("from auv_mujoco import native; i = native.info(); print(i['available'], "
                                "i.get('path') or i.get('reason'))")],
        cwd=tmp_path, env=env, capture_output=True, text=True, check=False,
    )
    assert probe.returncode == 0, probe.stderr
    available, where = probe.stdout.split(" ", 1)
    assert available == "True", where
    assert Path(where.strip()) == site / cores[0]
