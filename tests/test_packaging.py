"""models/ and scenarios/ are found from an installed wheel, not only from a checkout."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_carries_models_and_scenarios_and_finds_them(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path),
         str(ROOT)],
        capture_output=True, text=True,
    )
    assert out.returncode == 0, out.stderr
    wheel = next(tmp_path.glob("auv_mujoco-*.whl"))
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        z.extractall(site)
    assert "auv_mujoco/_data/models/auv/auv.xml" in names
    assert "auv_mujoco/_data/models/leader/leader.xml" in names
    assert any(n.startswith("auv_mujoco/_data/scenarios/") and n.endswith(".toml") for n in names)
    assert any(n.startswith("controllers/") for n in names)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    probe = subprocess.run(
        [sys.executable, "-c",
         "import auv_mujoco.resources as r; print(r.models_dir()); print(r.scenarios_dir())"],
        cwd=elsewhere, env=env, capture_output=True, text=True,
    )
    assert probe.returncode == 0, probe.stderr
    models, scenarios = probe.stdout.split()
    assert Path(models).is_relative_to(site) and Path(scenarios).is_relative_to(site)
