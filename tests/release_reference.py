"""Results of the shipped scenarios across dependency releases: a recorded reference and a comparison.

The reference (``tests/fixtures/release_reference.npz``) is recorded once with the **lowest** versions the
project declares (``constraints/lowest.txt``) and compared with whatever versions are installed. For each case
(a shipped scenario, a duration, the native or the numpy path) and each array of the run's result it keeps

* the sha256 of the whole array (float64, C order): equal digests mean bit-identical results;
* the array at ``THIN`` time samples spread over the run (first and last included), and as many vehicles or
  edges: when the digests differ, the comparison says which arrays changed and by how much there.

Record (only when the reference itself has to change, with the lowest versions installed)::

    PIP_CONSTRAINT=constraints/lowest.txt PIP_BUILD_CONSTRAINT=constraints/lowest.txt pip install .
    python tests/release_reference.py record

or, when only arrays computed after the loop from the record change (``clearance_m``: its kernel), with any
versions whose other arrays are bit-identical to the reference::

    python tests/release_reference.py record --only clearance_m

Compare without pytest (prints one line per case)::

    python tests/release_reference.py compare [--full]

``--full`` runs every shipped scenario over its whole duration instead of the short test cases (minutes).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "disable")

REFERENCE = Path(__file__).resolve().parent / "fixtures" / "release_reference.npz"
THIN = 41
"""Time samples kept per array (the first and the last included), and at most as many vehicles or edges."""
REL_TOL = 1e-9
"""Largest |difference| / max(1, max |reference|) accepted as "the same physics, other rounding" (the
reasoning is in tests/test_release_results.py)."""


@dataclasses.dataclass(frozen=True)
class Case:
    scenario: str
    duration_s: float
    native: bool

    @property
    def name(self) -> str:
        return f"{self.scenario}-{self.duration_s:g}s-{'native' if self.native else 'numpy'}"


CASES = (Case("paper", 4.0, True), Case("paper", 2.0, False), Case("paper_acoustic", 4.0, True),
         Case("paper_thrusters", 4.0, True), Case("current", 4.0, True), Case("turning", 4.0, True),
         Case("mixed", 1.0, True), Case("mixed", 1.0, False), Case("large", 1.0, True), Case("swarm", 0.3, True))
"""The test cases: every shipped scenario, long enough for every stage to act (leaders, the 2 Hz channel,
thrusters, the neural weights), short enough for the default suite; the numpy path for a batched and a
per-vehicle law."""
SCENARIOS = tuple(dict.fromkeys(c.scenario for c in CASES))


def run_arrays(case: Case, *, full: bool = False, edit=None) -> dict[str, np.ndarray]:
    """The result arrays of one case, as float64 (what trajectory.npz holds); ``edit`` maps the case's scenario
    to the one to run (a deliberately changed one, in the tests)."""
    from auv_mujoco import native
    from auv_mujoco.loop.closed_loop import ClosedLoop
    from auv_mujoco.scenario.load import load_scenario

    sc = load_scenario(case.scenario)
    if not full:
        sc = sc.with_overrides(duration_s=case.duration_s)
    if edit is not None:
        sc = edit(sc)
    with native.override("all" if case.native else "off"):
        loop = ClosedLoop(sc)
        if case.native and not loop.native:
            raise RuntimeError(f"{case.name}: the native core is unavailable ({native.info().get('reason')})")
        result = loop.run()
    if result.status != "ok":
        raise RuntimeError(f"{case.name}: the run ended {result.status!r}")
    return {k: np.ascontiguousarray(np.asarray(v, dtype=float)) for k, v in sorted(result.arrays.items())}


def digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=float).tobytes()).hexdigest()


def _spread(n: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, THIN)).round().astype(int))


def thin(a: np.ndarray) -> np.ndarray:
    """``THIN`` samples spread along time (axis 0) and along the vehicles or edges (axis 1)."""
    if a.ndim == 0:
        return a
    a = a[_spread(a.shape[0])]
    return a[:, _spread(a.shape[1])] if a.ndim >= 2 else a


def versions() -> dict[str, str]:
    from importlib import metadata

    return {p: metadata.version(p) for p in ("mujoco", "numpy", "dm-control", "scipy")}


def record(path: Path = REFERENCE, only: tuple[str, ...] = ()) -> None:
    """Record every case's arrays; with ``only``, just those arrays, keeping the rest of the reference (refused
    unless every other array of every case is bit-identical to it: the entries stay those of the versions the
    reference was recorded with)."""
    out: dict[str, np.ndarray] = {"versions": np.array(json.dumps(versions()))}
    if only:
        out = load_reference(path)
    for case in CASES:
        arrays = run_arrays(case)
        if only:
            other = [c for c in compare(case, load_reference(path), arrays) if c.key not in only]
            if other:
                raise RuntimeError(f"{case.name}: other arrays differ from the reference: "
                                   + "; ".join(c.line() for c in other))
            arrays = {k: v for k, v in arrays.items() if k in only}
        for key, a in arrays.items():
            out[f"{case.name}/{key}/sha256"] = np.array(digest(a))
            out[f"{case.name}/{key}/shape"] = np.array(a.shape, dtype=np.int64)
            out[f"{case.name}/{key}/thin"] = thin(a)
        print(f"recorded {case.name}", flush=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **out)
    tmp.replace(path)


@dataclasses.dataclass(frozen=True)
class ArrayChange:
    key: str
    what: str
    max_abs: float = 0.0
    max_rel: float = 0.0

    def line(self) -> str:
        if self.what != "values":
            return f"{self.key}: {self.what}"
        return f"{self.key}: max |diff| {self.max_abs:.3g} (relative {self.max_rel:.3g}) at the kept samples"


def compare(case: Case, ref: dict[str, np.ndarray], arrays: dict[str, np.ndarray]) -> list[ArrayChange]:
    """What differs between a case's run and its reference; empty when every array is bit-identical."""
    prefix = f"{case.name}/"
    ref_keys = sorted({k[len(prefix):].rsplit("/", 1)[0] for k in ref if k.startswith(prefix)})
    if not ref_keys:
        raise KeyError(f"{REFERENCE.name} has no case {case.name!r}: record the reference again")
    changes = [ArrayChange(k, "missing in this run") for k in ref_keys if k not in arrays]
    changes += [ArrayChange(k, "not in the reference") for k in arrays if k not in ref_keys]
    for key in ref_keys:
        if key not in arrays:
            continue
        a = arrays[key]
        if str(ref[f"{prefix}{key}/sha256"]) == digest(a):
            continue
        shape = tuple(int(x) for x in ref[f"{prefix}{key}/shape"])
        if a.shape != shape:
            changes.append(ArrayChange(key, f"shape {a.shape} instead of {shape}"))
            continue
        r, x = ref[f"{prefix}{key}/thin"], thin(a)
        with np.errstate(invalid="ignore"):
            d = np.abs(x - r)
        d = np.where(np.isnan(x) & np.isnan(r), 0.0, d)
        d = np.where(np.isnan(d), np.inf, d)
        scale = max(1.0, float(np.nanmax(np.abs(r))) if r.size and np.isfinite(r).any() else 1.0)
        m = float(d.max()) if d.size else 0.0
        changes.append(ArrayChange(key, "values", m, m / scale))
    return changes


def load_reference(path: Path = REFERENCE) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("record", "compare"))
    ap.add_argument("--full", action="store_true", help="compare: digests of the whole shipped runs, printed")
    ap.add_argument("--only", action="append", default=[], metavar="ARRAY",
                    help="record: only this array of every case (repeatable); the others must be unchanged")
    args = ap.parse_args(argv)
    if args.what == "record":
        record(only=tuple(args.only))
        return 0
    if args.full:  # the full-length runs: their digests, to compare between two environments by eye or diff
        for name in SCENARIOS:
            case = Case(name, 0.0, True)
            arrays = run_arrays(case, full=True)
            joined = hashlib.sha256("".join(digest(arrays[k]) for k in sorted(arrays)).encode()).hexdigest()
            print(f"{name} full length, native: {len(arrays)} arrays, digest of digests {joined[:16]}", flush=True)
        return 0
    ref, bad = load_reference(), 0
    print(f"reference recorded with {ref['versions']}; installed {json.dumps(versions())}")
    for case in CASES:
        changes = compare(case, ref, run_arrays(case))
        bad += bool(changes)
        print(f"{case.name}: " + ("bit-identical" if not changes else "; ".join(c.line() for c in changes)))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
