"""Package code keeps to its seams: no module reaches into another object's private attributes (ruff SLF001)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_no_private_member_access_in_package_code():
    """``ruff check --select SLF001`` over auv_mujoco/ and controllers/ (ruff is in the test extra, so this runs
    in CI; a missing ruff is an error, not a skip)."""
    out = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", "--select", "SLF001", "--output-format", "concise",
         "auv_mujoco", "controllers"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert "No module named ruff" not in out.stderr, "ruff is not installed: pip install '.[test]'"
    assert out.returncode == 0, out.stdout + out.stderr
