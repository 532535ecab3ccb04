"""The documentation matches the code it describes."""

import re
from pathlib import Path

from auv_mujoco.scenario.io import reference_table

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_reference_page_is_generated_from_the_code():
    page = (ROOT / "docs" / "scenario-reference.md").read_text()
    assert page.strip() == reference_table().strip(), (
        "docs/scenario-reference.md is stale: regenerate it with `auv-mujoco scenarios --reference > "
        "docs/scenario-reference.md`"
    )


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    block = re.search(r"Run the tests[^\n]*\n+```bash\n(.+?)\n```", readme, re.S)
    assert block, "README.md must show the test command in a bash block after 'Run the tests'"
    command = block.group(1).strip()
    setup, _, test = command.rpartition("&& ")
    assert test.strip() in ci, f"{test!r} not in .ci/run"
    assert "pip install" in setup and "pip install" in ci


def test_readme_images_exist():
    readme = (ROOT / "README.md").read_text()
    for img in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", readme):
        assert (ROOT / img).is_file(), img
