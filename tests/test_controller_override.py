"""``--controller X`` (and each law of ``compare --controllers``) replaces the file's laws before anything is
resolved: a law of the file that the run does not use is never imported, so a broken or missing one does not
stop the run. The override's semantics are those of ``Scenario.with_overrides(controller=)`` on a loaded
scenario: a table whose law changes loses its params, one that already names the law keeps them."""

from __future__ import annotations

from pathlib import Path

import pytest

from auv_mujoco.errors import ConfigError
from auv_mujoco.scenario.load import load_scenario, shipped_scenarios

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "custom_law" / "paper_pd.toml"
PD = f"{EXAMPLE.parent / 'pd_containment.py'}:PDContainment"


def broken(tmp_path: Path) -> Path:
    """paper.toml whose fleet law is a missing file and whose first follower's own law raises on import."""
    (tmp_path / "raises.py").write_text("raise RuntimeError('this law must not be imported')\n")
    text = (ROOT / "scenarios" / "paper.toml").read_text()
    assert text.count('kind = "pndsc"') == 1
    text = text.replace('kind = "pndsc"', 'kind = "missing_law.py:Nope"')
    head, sep, rest = text.partition("[[followers]]")
    name_line = rest.index("\n", rest.index("name"))
    rest = rest[:name_line] + '\ncontroller = { kind = "raises.py:Law", params = { k = 1.0 } }' + rest[name_line:]
    path = tmp_path / "broken.toml"
    path.write_text(head + sep + rest)
    return path


def test_the_files_unused_laws_are_never_imported(tmp_path):
    path = broken(tmp_path)
    with pytest.raises(ConfigError, match="missing_law.py"):
        load_scenario(path)
    sc = load_scenario(path, controller="ndsc")
    assert sc.controller.kind == "ndsc" and sc.controller.params == {}
    assert sc.followers[0].controller is not None and sc.followers[0].controller.kind == "ndsc"
    assert sc.followers[0].controller.params == {}  # the law changed: its params do not carry over


@pytest.mark.parametrize("name", shipped_scenarios())
@pytest.mark.parametrize("law", ["pndsc", "ndsc", PD])
def test_overriding_in_the_file_is_overriding_the_loaded_scenario(name, law):
    """Two ways to the same scenario: the file with the law put in before loading, and the loaded file with
    ``with_overrides`` (which works on resolved dataclasses): equal, params and per-follower tables included."""
    before = load_scenario(name, controller=law)
    after = load_scenario(name).with_overrides(controller=law)
    assert before == after


def test_a_law_the_file_already_names_keeps_its_params():
    sc = load_scenario(EXAMPLE, controller=PD)
    assert sc.controller.params == load_scenario(EXAMPLE).controller.params != {}
    assert load_scenario(EXAMPLE, controller="pndsc").controller.params == {}


def test_run_and_compare_use_only_the_laws_given(tmp_path, cli):
    path = broken(tmp_path)
    r = cli("run", path, "--controller", "pndsc", "--duration", "0.05", "--no-rrd", "--quiet",
            "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    r = cli("compare", path, "--controllers", "pndsc", "ndsc", "--duration", "0.05", "--no-rrd", "--quiet",
            "--no-figures", "--out", tmp_path / "cmp")
    assert r.returncode == 0, r.stderr
    r = cli("run", path, "--duration", "0.05", "--no-rrd", "--quiet", "--out", tmp_path / "own")
    assert r.returncode == 2 and "controller.kind" in r.stderr and "missing_law.py" in r.stderr


def test_an_unknown_law_on_the_command_line_names_the_option_and_the_law(tmp_path, cli):
    r = cli("run", "paper", "--controller", "pid", "--duration", "0.05", "--no-rrd", "--out", tmp_path / "o")
    assert r.returncode == 2
    assert r.stderr.strip().startswith("auv-mujoco: error: --controller pid: unknown controller 'pid'"), r.stderr
