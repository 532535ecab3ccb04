"""The shipped scenarios give the same numbers with every release the project's ranges allow.

The reference (tests/fixtures/release_reference.npz, see tests/release_reference.py) was recorded with the
lowest declared versions (constraints/lowest.txt). Each case runs with the installed versions and compares:

* every array bit-identical (equal sha256): passes silently;
* an array missing, added or of another shape, or values beyond ``REL_TOL``: fails, naming each array that
  changed and its largest difference;
* values differing only within ``REL_TOL``: passes with a ``ReleaseDrift`` warning (shown in pytest's warnings
  summary) naming the arrays, so a release that changes the rounding is seen without failing CI.

Why ``REL_TOL = 1e-9`` of max(1, max |array|): a release that only reorders floating-point operations changes
each step's results in the last bits (2.2e-16 relative). The closed loop does not amplify that: a perturbation
of 1e-12 m in one follower's initial pose is at most 1.0001 times as large anywhere in a 4 s paper run
(``test_a_tiny_perturbation_does_not_grow`` bounds it by 10), so rounding accumulated over the at most 8000
steps of a case stays below 8000 * 2.2e-16 * 10 = 2e-11. A change in the physics does not hide below the
tolerance: 1e-6 of one follower's surge mass moves the paper run's poses by 9.5e-8 of their scale
(``test_a_change_in_the_physics_is_beyond_the_tolerance``).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import numpy as np
import pytest
from release_reference import (
    CASES,
    REFERENCE,
    REL_TOL,
    Case,
    compare,
    digest,
    load_reference,
    run_arrays,
    versions,
)

from auv_mujoco.loop.closed_loop import ClosedLoop
from auv_mujoco.scenario.load import load_scenario


class ReleaseDrift(UserWarning):
    """The installed releases round differently from the lowest ones, within the tolerance."""


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    assert REFERENCE.is_file(), f"{REFERENCE} is missing: record it (tests/release_reference.py record)"
    return load_reference()


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_results_match_the_reference_recorded_with_the_lowest_releases(case: Case, reference):
    changes = compare(case, reference, run_arrays(case))
    if not changes:
        return
    recorded = json.loads(str(reference["versions"]))
    text = "\n  ".join(c.line() for c in changes)
    header = f"{case.name} with {versions()} differs from the reference recorded with {recorded}:\n  {text}"
    beyond = [c for c in changes if c.what != "values" or not c.max_rel <= REL_TOL]
    assert not beyond, header
    warnings.warn(ReleaseDrift(f"{header}\n  (within the relative tolerance {REL_TOL:g}: not bit-identical)"),
                  stacklevel=1)


def test_the_comparison_names_the_array_that_changed_and_by_how_much(reference):
    """The comparison itself: one array nudged, one dropped, one reshaped; the rest stay bit-identical."""
    case = CASES[0]
    prefix = f"{case.name}/"
    arrays = {k[len(prefix):-len("/thin")]: reference[k] for k in reference if k.startswith(prefix)
              and k.endswith("/thin")}
    # the reference's own thinned arrays are not the full ones: compare them with a reference made of them
    ref = {}
    for key, a in arrays.items():
        ref[f"{prefix}{key}/sha256"] = np.array(digest(a))
        ref[f"{prefix}{key}/shape"] = np.array(a.shape)
        ref[f"{prefix}{key}/thin"] = a
    assert compare(case, ref, dict(arrays)) == []
    changed = dict(arrays)
    changed["eta"] = arrays["eta"].copy()
    changed["eta"][-1, 0, 0] += 2.5e-3
    del changed["tau"]
    changed["z1"] = arrays["z1"][:-1]
    lines = {c.key: c for c in compare(case, ref, changed)}
    assert set(lines) == {"eta", "tau", "z1"}
    assert lines["eta"].what == "values" and lines["eta"].max_abs == pytest.approx(2.5e-3, rel=1e-9)
    assert lines["tau"].what == "missing in this run" and lines["z1"].what.startswith("shape")


def _paper(duration_s: float):
    return load_scenario("paper").with_overrides(duration_s=duration_s)


def _eta(sc) -> np.ndarray:
    return np.asarray(ClosedLoop(sc).run().arrays["eta"], dtype=float)


def test_a_tiny_perturbation_does_not_grow():
    """The sensitivity behind REL_TOL: 1e-12 m on one follower's initial x stays below 10x that in 4 s."""
    sc = _paper(4.0)
    f0 = sc.followers[0]
    moved = replace(sc, followers=(replace(f0, eta0=(f0.eta0[0] + 1e-12, *f0.eta0[1:])), *sc.followers[1:]))
    growth = float(np.max(np.abs(_eta(sc) - _eta(moved)))) / 1e-12
    assert 0.5 < growth < 10.0, growth


def test_a_change_in_the_physics_is_beyond_the_tolerance(reference):
    """1e-6 of one follower's surge mass: compare() reports the poses as changed beyond REL_TOL."""
    case = Case("paper", 4.0, True)
    assert case in CASES

    def heavier(sc):
        f0 = sc.followers[0]
        f0 = replace(f0, vehicle=replace(f0.vehicle, m11_kg=f0.vehicle.m11_kg * (1 + 1e-6)))
        return replace(sc, followers=(f0, *sc.followers[1:]))

    arrays = run_arrays(case, edit=heavier)
    eta = {c.key: c for c in compare(case, reference, arrays)}["eta"]
    assert eta.what == "values" and eta.max_rel > 10 * REL_TOL, eta
