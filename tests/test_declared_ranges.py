"""The declared ranges are the tested ranges: every floor in pyproject.toml is pinned in constraints/lowest.txt.

.ci/run installs the project with that file (the lowest versions) and runs the parity, paper-check, claims and
release-results tests there; this test keeps the file and pyproject.toml from drifting apart, and keeps literal
versions of the dependencies out of the tests and the package (they must read versions at run time).
"""

import re
import tomllib
from pathlib import Path

from conftest import release

ROOT = Path(__file__).resolve().parents[1]
FLOOR = re.compile(r"^\s*([A-Za-z0-9_.\-]+)(?:\[[^\]]*\])?\s*(?:>=\s*([0-9][0-9.]*)|==\s*([0-9][0-9.]*)\.\*)")
TESTED_EXTRAS = ("gym", "pettingzoo", "ros", "ocean")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _floors() -> dict[str, str]:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    reqs = list(meta["build-system"]["requires"]) + list(meta["project"]["dependencies"])
    for extra in TESTED_EXTRAS:
        reqs += meta["project"]["optional-dependencies"][extra]
    out: dict[str, str] = {}
    for r in reqs:
        m = FLOOR.match(r)
        assert m, f"pyproject.toml: {r!r} declares no lower bound (>= X or == X.*)"
        name, floor = _norm(m.group(1)), m.group(2) or f"{m.group(3)}.0"
        assert out.get(name, floor) == floor, f"pyproject.toml: {name} has two floors ({out[name]}, {floor})"
        out[name] = floor
    return out


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints" / "lowest.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints/lowest.txt: {line!r} is not NAME==VERSION"
            pins[_norm(name)] = version.strip()
    return pins


def test_every_declared_floor_is_pinned_in_the_lowest_constraints():
    floors, pins = _floors(), _pins()
    missing = {n: f for n, f in floors.items() if n not in pins or release(pins[n]) != release(f)}
    assert not missing, f"constraints/lowest.txt must pin these floors of pyproject.toml: {missing} (has {pins})"


TEST_RUNNER = ("pytest", "pytest-xdist")
"""The test runner the lowest-versions pass installs beside the project (pinned at the test extra's floors)."""


def _test_extra_floors() -> dict[str, str]:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    out = {}
    for r in meta["project"]["optional-dependencies"]["test"]:
        m = FLOOR.match(r)
        if m and _norm(m.group(1)) in TEST_RUNNER:
            out[_norm(m.group(1))] = m.group(2) or f"{m.group(3)}.0"
    return out


def test_the_test_runner_is_pinned_at_the_test_extras_floors():
    floors, pins = _test_extra_floors(), _pins()
    assert set(floors) == set(TEST_RUNNER), f"pyproject.toml [test] must give floors for {TEST_RUNNER}: {floors}"
    wrong = {n: (f, pins.get(n)) for n, f in floors.items() if n not in pins or release(pins[n]) != release(f)}
    assert not wrong, f"constraints/lowest.txt must pin the test runner at the [test] floors (floor, pin): {wrong}"


def test_the_lowest_constraints_pin_only_declared_packages_and_pytest():
    extra = set(_pins()) - set(_floors()) - set(TEST_RUNNER)
    assert not extra, f"constraints/lowest.txt pins packages pyproject.toml does not declare: {sorted(extra)}"


def test_no_literal_dependency_version_in_the_package_or_the_tests():
    """A version of mujoco, numpy, ... written into code holds for one release only: read it at run time."""
    names = r"(?:MuJoCo|mujoco|numpy|NumPy|dm[-_ ]control|rerun(?:-sdk)?|Rerun|ray|Ray|gymnasium|Gymnasium|pettingzoo)"
    pattern = re.compile(rf"\b{names}\s*(?:==|>=|<=|version)?\s*[0-9]+\.[0-9]+\.[0-9]+")
    hits = []
    for folder in ("auv_mujoco", "controllers", "tests", "tools"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            if path.name == Path(__file__).name:
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if pattern.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not hits, "literal dependency versions (read them at run time):\n" + "\n".join(hits)
