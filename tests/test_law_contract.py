"""The law contract, checked where a per-vehicle law's output enters the loop: a command is a float array of
shape (3,) (anything else stops the run as a divergence, exit 3, naming what came back), and whatever a law
raises, SystemExit included, is the law's failure (exit 5), with the run directory kept."""

from __future__ import annotations

import json

import numpy as np
import pytest

from auv_mujoco import native
from auv_mujoco.errors import CommandError
from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario

LAWS = '''
import sys

import numpy as np
from controllers.interface import Law

RETURNS = {
    "none": None,
    "scalar": 50.0,
    "one": np.array([50.0]),
    "column": np.zeros((3, 1)),
    "two": [1.0, 2.0],
    "text": "forward",
    "flags": np.array([True, False, True]),
}


class Returns(Law):
    """Zero command, except at the third step: RETURNS[params.what]."""

    def step(self, own, inbox):
        self.k = getattr(self, "k", -1) + 1
        return RETURNS[WHAT] if self.k == 2 else np.zeros(3)


class Ints(Law):
    """The list [1, 2, 3] of ints every step."""

    def step(self, own, inbox):
        return [1, 2, 3]


class Floats(Law):
    """The float array [1, 2, 3] every step."""

    def step(self, own, inbox):
        return np.array([1.0, 2.0, 3.0])


class Exits(Law):
    """sys.exit(0) at the third step."""

    def step(self, own, inbox):
        self.k = getattr(self, "k", -1) + 1
        if self.k == 2:
            sys.exit(0)
        return np.zeros(3)


class Hangs(Law):
    """At the third step: writes the file MARK, then sleeps (or spins) for ever."""

    def step(self, own, inbox):
        self.k = getattr(self, "k", -1) + 1
        if self.k == 2:
            import pathlib, time
            pathlib.Path(MARK).write_text("in step")
            while True:
                time.sleep(1000) if HOW == "sleeps" else None
        return np.zeros(3)


class ExitsWhenBuilt(Law):
    def __init__(self, params, context):
        super().__init__(params, context)
        sys.exit(0)

    def step(self, own, inbox):
        return np.zeros(3)
'''


@pytest.fixture
def laws(tmp_path):
    def path(what: str = "none"):
        p = tmp_path / f"laws_{what}.py"
        p.write_text(LAWS.replace("RETURNS[WHAT]", f"RETURNS[{what!r}]"))
        return p
    return path


WANT = {"none": "got None", "scalar": "got a single number (50.0), which is not spread over the axes",
        "one": "got shape (1,)", "column": "got shape (3, 1)", "two": "got shape (2,)", "text": "got a str",
        "flags": "got ndarray of booleans"}


@pytest.mark.parametrize("mode", ["all", "off"])
@pytest.mark.parametrize("what", list(WANT))
def test_a_command_that_is_not_three_real_numbers_stops_the_run_naming_it(laws, what, mode):
    sc = load_scenario("paper").with_overrides(controller=f"{laws(what)}:Returns", duration_s=0.01)
    with native.override(mode):
        loop = ClosedLoop(sc)
        r = loop.run()
    assert r.status == "diverged"
    assert r.error.startswith("the law of F1 at t = 0.002 s: step() must return a body-frame command")
    assert r.error.endswith(WANT[what])
    assert r.steps == 2  # the two good steps are kept
    with native.override(mode), pytest.raises(CommandError):
        loop.start()
        for _ in range(3):
            loop.step()


def test_three_ints_are_a_command_like_three_floats(laws):
    path = laws()
    sc = load_scenario("paper").with_overrides(duration_s=0.02)
    a = ClosedLoop(sc.with_overrides(controller=f"{path}:Ints")).run()
    b = ClosedLoop(sc.with_overrides(controller=f"{path}:Floats")).run()
    assert a.status == b.status == "ok"
    for key in ("eta", "nu", "tau"):
        assert np.array_equal(a.arrays[key], b.arrays[key])


def test_a_bad_command_exits_3_with_one_line_and_keeps_the_run(laws, cli, tmp_path):
    r = cli("run", "paper", "--controller", f"{laws('scalar')}:Returns", "--duration", "0.01", "--no-rrd",
            "--out", tmp_path / "o")
    assert r.returncode == 3, r.stderr
    assert "step() must return a body-frame command" in r.stderr and "Traceback" not in r.stderr
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["status"] == "diverged"


@pytest.mark.parametrize("law", ["Exits", "ExitsWhenBuilt"])
def test_a_law_calling_sys_exit_is_a_law_error_not_a_pass(laws, cli, tmp_path, law):
    r = cli("check", "paper", "--controller", f"{laws()}:{law}", "--duration", "0.01", "--no-rrd",
            "--out", tmp_path / "o")
    assert r.returncode == 5, (r.returncode, r.stderr)
    assert "raised SystemExit" in r.stderr
    if law == "Exits":  # the run had begun: its directory is kept
        assert json.loads((tmp_path / "o" / "metrics.json").read_text())["status"] == "law-error"


EXAMPLE = __import__("pathlib").Path(__file__).resolve().parents[1] / "examples" / "custom_law" / "paper_pd.toml"


@pytest.mark.parametrize("value, says", [
    ('"fast"', "controller.params.k_pos: expected a number, got 'fast'"),
    ("true", "controller.params.k_pos: expected a number, got True"),
    ("[1.0, 2.0]", "controller.params.k_pos: expected a number, got (1.0, 2.0)"),
])
def test_a_law_parameter_of_the_wrong_type_names_its_key(tmp_path, value, says):
    from auv_mujoco.errors import ConfigError

    text = EXAMPLE.read_text().replace("k_pos = 1.0", f"k_pos = {value}")
    text = text.replace('kind = "pd_containment.py:PDContainment"',
                        f'kind = "{EXAMPLE.parent / "pd_containment.py"}:PDContainment"')
    path = tmp_path / "pd.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        ClosedLoop(load_scenario(path))
    assert says in str(e.value)


def test_an_integer_is_a_number_for_a_float_parameter(tmp_path):
    text = EXAMPLE.read_text().replace("k_pos = 1.0", "k_pos = 1")
    text = text.replace('kind = "pd_containment.py:PDContainment"',
                        f'kind = "{EXAMPLE.parent / "pd_containment.py"}:PDContainment"')
    path = tmp_path / "pd.toml"
    path.write_text(text)
    a = ClosedLoop(load_scenario(path).with_overrides(duration_s=0.01)).run()
    b = ClosedLoop(load_scenario(EXAMPLE).with_overrides(duration_s=0.01)).run()
    assert a.status == b.status == "ok" and np.array_equal(a.arrays["tau"], b.arrays["tau"])


def test_metrics_name_each_laws_code_and_a_file_law_imports_its_own_helpers(tmp_path):
    """metrics.json's "laws": a file law's sha256 is that of the file's bytes (hashed here, independently);
    a built-in names its module and auv-mujoco. The file law imports a module that sits beside it."""
    import hashlib

    from auv_mujoco.analysis.summary import compute_summary

    (tmp_path / "gain_table.py").write_text("K = 0.0\n")
    law = tmp_path / "helped.py"
    law.write_text("import numpy as np\nfrom controllers.interface import Law\nimport gain_table\n\n\n"
                   "class Helped(Law):\n    def step(self, own, inbox):\n        return gain_table.K * np.ones(3)\n")
    sc = load_scenario("mixed").with_overrides(duration_s=0.01)
    r = ClosedLoop(sc.with_overrides(controller=f"{law}:Helped")).run()
    assert r.status == "ok", r.error
    assert compute_summary(r)["laws"] == [{"kind": f"{law}:Helped", "file": str(law),
                                           "sha256": hashlib.sha256(law.read_bytes()).hexdigest()}]
    laws = compute_summary(ClosedLoop(sc).run())["laws"]
    assert [d["kind"] for d in laws] == ["pndsc", "ndsc"]
    assert all(d["package"] == "auv-mujoco" and d["module"].startswith("controllers.") for d in laws)



@pytest.mark.parametrize("how", ["sleeps", "spins"])
def test_a_second_ctrl_c_stops_a_law_that_never_returns(how, tmp_path, cli):
    """The first signal is noted between steps, which a law stuck in step() never reaches; the second raises
    KeyboardInterrupt where the law is: exit 130, the run written as interrupted (kill -9 was the only way out)."""
    import signal
    import time

    mark = tmp_path / "mark"
    law = tmp_path / "hangs.py"
    law.write_text(LAWS.replace("MARK", repr(str(mark))).replace("HOW", repr(how)))
    out = tmp_path / "run"
    proc = cli.popen("run", "paper", "--controller", f"{law}:Hangs", "--duration", "1", "--no-rrd", "--quiet",
                     "--out", out)
    t0 = time.monotonic()
    while not mark.exists():
        assert proc.poll() is None and time.monotonic() - t0 < 60, proc.stderr.read() if proc.stderr else ""
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.5)
    assert proc.poll() is None  # one signal does not reach the law
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted by Ctrl-C" in err and "Traceback" not in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["steps"] == 2
