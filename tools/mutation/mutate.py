#!/usr/bin/env python3
"""A small mutation tester: one mutation at a time, the mapped tests run with -x and a timeout, a report.

Usage (see docs/mutation-testing.md)::

    python tools/mutation/mutate.py --config tools/mutation/config.toml --sample 200 --seed 0 \
        --out mutation-report.md [--only controllers/pndsc.py] [--grep REGEX] [--no-baseline] [--list]

How it works: the project tree (without .git and without any built extension) is copied once to a scratch
directory, and the native core ``auv_mujoco.native._core`` is built there from the unmutated C sources with the
project's own cffi builder (``auv_mujoco/native/_build.py: make_builder().compile(tmpdir=<scratch>)``, the
compile the build backend runs at install time), by this Python with PYTHONPATH = the scratch tree. The mapped
tests of every chosen target are then run once on the unmutated scratch tree (the baseline: a failing baseline
stops the run, since a mutant "killed" by an already failing test means nothing). For each mutant the target
file there is rewritten; for a C target (``native = true``) the extension is rebuilt into the scratch tree from
the mutated sources (so its compiled-in source hash matches them and the loader accepts it), and a mutant that
does not compile or load is *stillborn*. The mapped test files are run with ``python -m pytest -x -q``
(PYTHONPATH = the scratch tree), the file is restored, and the unmutated build is put back. Exit status 0 =
survived; anything else (a failing test, a crash, a timeout) = killed. The original tree is never written.

Mutation operators (Python, via ``ast`` positions, so strings and comments are never touched):

* ``binop``: + <-> -, * <-> /, ** -> * ;  ``drop``: ``a + b`` / ``a - b`` -> ``a`` or ``b`` (drop a term)
* ``unary``: ``-x`` -> ``x``
* ``compare``: < <-> <=, > <-> >=, == <-> !=
* ``const``: a number c -> c + 1 (int) or c * 1.1 (float), 0 -> 1, 1 -> 0 (plain literals only)
* ``trig``: cos <-> sin, exp -> (dropped) ; ``index``: a constant subscript [k] / [..., k] -> (k + 1) mod 3
* ``bool``: True <-> False ; ``and`` <-> ``or``

C (a token scan that skips comments, strings and preprocessor lines): + <-> -, * <-> / between operands,
< <-> <=, > <-> >=, cos <-> sin, numeric literals c -> c * 1.1 / 0 <-> 1, constant indices [k] -> [k+1 mod 3].
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import itertools
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class Mutant:
    path: str
    start: int  # byte offsets into the file
    end: int
    replacement: str
    kind: str
    line: int

    def describe(self, source: str) -> str:
        return f"{self.path}:{self.line} [{self.kind}] {source[self.start:self.end]!r} -> {self.replacement!r}"


# ------------------------------------------------------------------------------------------- Python
def _offsets(source: str) -> list[int]:
    starts, pos = [0], 0
    for line in source.splitlines(keepends=True):
        pos += len(line)
        starts.append(pos)
    return starts


def _span(node: ast.AST, starts: list[int], lines: list[str]) -> tuple[int, int]:
    # ast columns are UTF-8 byte offsets; the project sources are ASCII in code
    return starts[node.lineno - 1] + node.col_offset, starts[node.end_lineno - 1] + node.end_col_offset


def _docstring_nodes(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = getattr(node, "body", [])
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                ids.add(id(body[0].value))
    return ids


BINOP_SWAP = {ast.Add: "-", ast.Sub: "+", ast.Mult: "/", ast.Div: "*", ast.Pow: "*"}
CMP_SWAP = {ast.Lt: "<=", ast.LtE: "<", ast.Gt: ">=", ast.GtE: ">", ast.Eq: "!=", ast.NotEq: "=="}
TRIG = {"cos": "sin", "sin": "cos"}


def python_mutants(path: str, source: str) -> list[Mutant]:
    tree = ast.parse(source)
    starts = _offsets(source)
    lines = source.splitlines(keepends=True)
    skip = _docstring_nodes(tree)
    out: list[Mutant] = []

    def seg(node):
        return _span(node, starts, lines)

    def add(a, b, rep, kind, line):
        out.append(Mutant(path, a, b, rep, kind, line))

    for node in ast.walk(tree):
        if isinstance(node, ast.BinOp) and type(node.op) in BINOP_SWAP:
            ls, le = seg(node.left)
            rs, _ = seg(node.right)
            gap = source[le:rs]
            sym = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}[type(node.op)]
            k = gap.find(sym)
            if k >= 0 and source[le:rs].count(sym) >= 1:
                add(le + k, le + k + len(sym), BINOP_SWAP[type(node.op)], "binop", node.lineno)
            if isinstance(node.op, (ast.Add, ast.Sub)):
                a, b = seg(node)
                add(a, b, "(" + source[ls:le] + ")", "drop-right", node.lineno)
                if isinstance(node.op, ast.Add):
                    add(a, b, "(" + source[rs:seg(node.right)[1]] + ")", "drop-left", node.lineno)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            a, b = seg(node)
            os_, _ = seg(node.operand)
            add(a, os_, "", "unary", node.lineno)
        elif isinstance(node, ast.Compare):
            prev_end = seg(node.left)[1]
            for op, comp in zip(node.ops, node.comparators):
                cs, ce = seg(comp)
                gap = source[prev_end:cs]
                if type(op) in CMP_SWAP:
                    sym = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}[
                        type(op)]
                    k = gap.find(sym)
                    if k >= 0:
                        add(prev_end + k, prev_end + k + len(sym), CMP_SWAP[type(op)], "compare", node.lineno)
                prev_end = ce
        elif isinstance(node, ast.Constant) and id(node) not in skip:
            v = node.value
            if isinstance(v, bool):
                a, b = seg(node)
                add(a, b, str(not v), "bool", node.lineno)
            elif isinstance(v, int) and not isinstance(v, bool):
                a, b = seg(node)
                add(a, b, "1" if v == 0 else ("0" if v == 1 else str(v + 1)), "const", node.lineno)
            elif isinstance(v, float):
                a, b = seg(node)
                add(a, b, "1.0" if v == 0.0 else repr(v * 1.1), "const", node.lineno)
        elif isinstance(node, ast.Attribute) and node.attr in TRIG:
            a, b = seg(node)
            add(b - len(node.attr), b, TRIG[node.attr], "trig", node.lineno)
        elif isinstance(node, ast.Name) and node.id in TRIG:
            a, b = seg(node)
            add(a, b, TRIG[node.id], "trig", node.lineno)
        elif isinstance(node, ast.Subscript):
            sl = node.slice
            elts = sl.elts if isinstance(sl, ast.Tuple) else [sl]
            for e in elts:
                if isinstance(e, ast.Constant) and isinstance(e.value, int) and not isinstance(e.value, bool) \
                        and 0 <= e.value <= 2:
                    a, b = seg(e)
                    add(a, b, str((e.value + 1) % 3), "index", node.lineno)
        elif isinstance(node, ast.BoolOp):
            vals = node.values
            for x, y in itertools.pairwise(vals):
                xe, ys = seg(x)[1], seg(y)[0]
                gap = source[xe:ys]
                sym = "and" if isinstance(node.op, ast.And) else "or"
                k = gap.find(sym)
                if k >= 0:
                    add(xe + k, xe + k + len(sym), "or" if sym == "and" else "and", "bool", node.lineno)
    # const mutants of index subscripts are duplicates of "index" ones: keep one per span/replacement
    seen, uniq = set(), []
    for m in out:
        key = (m.start, m.end, m.replacement)
        if key not in seen:
            seen.add(key)
            uniq.append(m)
    return uniq


# ------------------------------------------------------------------------------------------- C
_C_TOKEN = re.compile(r"""
    (?P<comment>/\*.*?\*/|//[^\n]*) | (?P<string>"(?:\\.|[^"\\])*"|'(?:\\.|[^'\\])*') |
    (?P<pre>^[ \t]*\#[^\n]*(?:\\\n[^\n]*)*) |
    (?P<number>\b\d+\.\d*(?:[eE][-+]?\d+)?\b|\b\d+(?:[eE][-+]?\d+)\b|\b\d+\b) |
    (?P<name>\b[A-Za-z_]\w*\b) | (?P<op>->|\+\+|--|<<|>>|<=|>=|==|!=|&&|\|\||[-+*/<>=!&|^%~?:;,.()\[\]{}])
""", re.VERBOSE | re.DOTALL | re.MULTILINE)


def c_mutants(path: str, source: str) -> list[Mutant]:
    toks = [(m.lastgroup, m.start(), m.end(), m.group()) for m in _C_TOKEN.finditer(source)]
    toks = [t for t in toks if t[0] not in ("comment", "string", "pre")]
    out = []

    def line(pos):
        return source.count("\n", 0, pos) + 1

    operand_end = {"number", "name"}
    for i, (kind, a, b, text) in enumerate(toks):
        prev = toks[i - 1] if i else None
        nxt = toks[i + 1] if i + 1 < len(toks) else None
        binary = prev is not None and (prev[0] in operand_end or prev[3] in (")", "]"))
        if kind == "op" and text in "+-*/" and len(text) == 1 and binary and nxt and nxt[3] not in ("=",):
            # skip pointer declarations / dereferences: "double *x" (prev is a type name)
            if text == "*" and prev[3] in ("double", "int", "float", "void", "char", "long", "const", "size_t",
                                             "mjModel", "mjData", "Plant", "Ctrl", "Loop", "Math", "Func",
                                             "int64_t", "uint64_t"):
                continue
            rep = {"+": "-", "-": "+", "*": "/", "/": "*"}[text]
            out.append(Mutant(path, a, b, rep, "binop", line(a)))
        elif kind == "op" and text in ("<", "<=", ">", ">=") and binary:
            out.append(Mutant(path, a, b, {"<": "<=", "<=": "<", ">": ">=", ">=": ">"}[text], "compare", line(a)))
        elif kind == "name" and text in ("cos", "sin"):
            out.append(Mutant(path, a, b, "sin" if text == "cos" else "cos", "trig", line(a)))
        elif kind == "number":
            if prev and prev[3] == "[" and nxt and nxt[3] == "]" and text in ("0", "1", "2"):
                out.append(Mutant(path, a, b, str((int(text) + 1) % 3), "index", line(a)))
            elif "." in text or "e" in text.lower():
                v = float(text)
                out.append(Mutant(path, a, b, "1.0" if v == 0 else repr(v * 1.1), "const", line(a)))
            elif text in ("0", "1"):
                out.append(Mutant(path, a, b, "1" if text == "0" else "0", "const", line(a)))
    return out


# ------------------------------------------------------------------------------------------- driver
def load_config(path: Path) -> dict:
    cfg = tomllib.loads(path.read_text())
    cfg.setdefault("timeout_s", 240)
    cfg.setdefault("baseline_timeout_s", 3600)
    for t in cfg["target"]:  # the pytest arguments of a target: its test files (or node ids) and its -k filter
        t["args"] = tuple(t["tests"]) + (("-k", t["k"]) if t.get("k") else ())
    return cfg


_SOURCES: dict[str, str] = {}


def scratch_source(root: Path, rel: str) -> str:
    """A target's text as first read: the mutants' offsets and descriptions stay those of the copied tree even
    when the checkout is edited while a run goes on."""
    if rel not in _SOURCES:
        _SOURCES[rel] = (root / rel).read_text()
    return _SOURCES[rel]


def mutants_of(root: Path, target: dict) -> list[Mutant]:
    rel = target["path"]
    src = scratch_source(root, rel)
    ms = c_mutants(rel, src) if rel.endswith(".c") else python_mutants(rel, src)
    lines = src.splitlines()
    skip_lines = set()
    for i, text in enumerate(lines, start=1):
        s = text.strip()
        if s.startswith(("raise ", "f\"", "\"")) or "Error(" in s or "pragma: no mutate" in s:
            skip_lines.add(i)  # error messages and their conditions' text are not physics
    return [m for m in ms if m.line not in skip_lines]


NATIVE_DIR = "auv_mujoco/native"
"""Where the extension auv_mujoco.native._core is built (in place, as an editable install builds it)."""
BUILD = "from auv_mujoco.native._build import make_builder; make_builder().compile(tmpdir='.', verbose=False)"
"""Run with cwd = PYTHONPATH = the scratch tree: _build.py resolves the sources (and their hash) beside itself."""
NATIVE_PROBE = "from auv_mujoco import native; import sys; r = native.unavailable_reason(); print(r or 'ok'); " \
               "sys.exit(0 if r is None else 1)"
"""The loader's own verdict: imports _core from the scratch package folder and checks hash, MuJoCo, numpy loops."""
BUILT = ("_core*.so", "_core*.pyd", "_core.c", "*.o")
"""Build products of the extension (never copied from the checkout: the scratch tree builds its own)."""


def _clean_build(scratch: Path) -> None:
    for pattern in BUILT:
        for f in (scratch / NATIVE_DIR).glob(pattern):
            f.unlink()


def build_native(scratch: Path, env: dict, timeout: int) -> tuple[bool, str]:
    """Build ``_core`` into the scratch tree from its current sources and load it; (ok, why not)."""
    _clean_build(scratch)  # also keeps distutils from skipping the build on file dates
    try:
        build = subprocess.run([sys.executable, "-W", "ignore", "-c", BUILD], cwd=scratch, env=env,
                               capture_output=True, text=True, timeout=timeout, check=False)
        built = list((scratch / NATIVE_DIR).glob("_core*.so")) + list((scratch / NATIVE_DIR).glob("_core*.pyd"))
        if build.returncode != 0 or not built:  # the extension is optional=True: a failed compile may exit 0
            err = [ln for ln in (build.stderr + build.stdout).splitlines() if "error" in ln.lower()]
            return False, "does not compile: " + (err[0].strip() if err else f"exit {build.returncode}")
        probe = subprocess.run([sys.executable, "-W", "ignore", "-c", NATIVE_PROBE], cwd=scratch, env=env,
                               capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return False, "build or load timed out"
    if probe.returncode != 0:
        return False, "does not load: " + ((probe.stdout + probe.stderr).strip().splitlines() or ["?"])[-1]
    return True, ""


class NativeBuild:
    """The unmutated build of the scratch tree, kept aside so it can be put back after each C mutant."""

    def __init__(self, scratch: Path, keep: Path, env: dict, timeout: int):
        self.scratch, self.keep = scratch, keep
        ok, why = build_native(scratch, env, timeout)
        if not ok:
            raise SystemExit(f"mutate.py: the unmutated native core does not build in the scratch tree ({why})")
        keep.mkdir()
        self.files = sorted((scratch / NATIVE_DIR).glob("_core*.so")) + sorted((scratch / NATIVE_DIR).glob(
            "_core*.pyd"))
        for f in self.files:
            shutil.copy2(f, keep / f.name)

    def restore(self) -> None:
        _clean_build(self.scratch)
        for f in self.files:
            shutil.copy2(self.keep / f.name, f)


def run_tests(scratch: Path, tests: list[str], timeout: int, env: dict, *,
              first_failure: bool = True) -> tuple[str, str]:
    """(status, what failed) of the mapped tests on the scratch tree as it is now.

    With ``first_failure`` pytest stops at the first failing test (-x: a mutant needs one); without it every
    failing test is named (the baseline, where each one is a thing to fix before mutants mean anything).
    """
    # -n 0: one process (the mapped tests are few; worker start-up would dominate and blur the timeouts)
    cmd = [sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", "-m", "not slow", "-rfE", *tests]
    try:
        proc = subprocess.run(cmd[:3] + (["-x"] if first_failure else []) + cmd[3:], cwd=scratch, env=env,
                              capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return "killed", f"timeout ({timeout} s)"
    status = "survived" if proc.returncode == 0 else ("error" if proc.returncode in (4, 5) else "killed")
    tail = (proc.stdout.strip().splitlines() or [""])[-1]
    if proc.returncode < 0:  # e.g. SIGSEGV / SIGFPE in a mutated C loop
        name = signal.Signals(-proc.returncode).name if -proc.returncode in signal.valid_signals() else "?"
        tail = f"pytest crashed ({name})"
    elif status != "survived":
        failed = [ln for ln in proc.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))]
        if failed:
            tail = failed[0] if first_failure else "; ".join(failed)
        elif status == "error":  # collection or usage error: pytest's own words
            tail = " | ".join((proc.stdout + proc.stderr).strip().splitlines()[-3:])
    return status, tail


def run_one(m: Mutant, scratch: Path, tests: list[str], timeout: int, env: dict,
            native: NativeBuild | None = None) -> tuple[str, float, str]:
    """Apply `m` in the scratch tree, (rebuild the extension,) run the tests, restore; (status, s, line)."""
    path = scratch / m.path
    original = path.read_bytes()
    src = original.decode()
    mutated = src[: m.start] + m.replacement + src[m.end:]
    path.write_text(mutated)
    t0 = time.time()
    try:
        if native is not None:  # a mutated C file that does not compile (or load) is stillborn, not killed
            ok, why = build_native(scratch, env, timeout)
            if not ok:
                return "stillborn", time.time() - t0, why
        status, tail = run_tests(scratch, tests, timeout, env)
    finally:
        path.write_bytes(original)
        if native is not None:
            native.restore()
    return status, time.time() - t0, tail


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="tools/mutation/config.toml")
    ap.add_argument("--root", default=".", help="the project tree (read only)")
    ap.add_argument("--sample", type=int, default=0, help="run a random sample of this many mutants (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", action="append", help="restrict to these target paths")
    ap.add_argument("--grep", help="keep only mutants whose description matches this regular expression")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--out", default="mutation-report.md")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip running the mapped tests on the unmutated tree first")
    args = ap.parse_args()
    root = Path(args.root).resolve()
    cfg = load_config(Path(args.config))
    targets = [t for t in cfg["target"] if not args.only or t["path"] in args.only]
    pool = [(m, t) for t in targets for m in mutants_of(root, t)]
    if args.grep:
        pat = re.compile(args.grep)
        pool = [(m, t) for m, t in pool if pat.search(m.describe(scratch_source(root, m.path)))]
    print(f"{len(pool)} mutants in {len(targets)} files", file=sys.stderr)
    rng = random.Random(args.seed)
    if args.sample and args.sample < len(pool):
        # stratified: every file gets a share proportional to its mutants, at least 1
        chosen = []
        for t in targets:
            mine = [p for p in pool if p[1] is t]
            k = max(1, round(args.sample * len(mine) / len(pool)))
            chosen += rng.sample(mine, min(k, len(mine)))
        pool = chosen
    if args.list:
        for m, _ in pool:
            print(m.describe(scratch_source(root, m.path)))
        return 0
    scratch_parent = Path(tempfile.mkdtemp(prefix="mutation-"))
    scratch = scratch_parent / "tree"
    results, baseline = [], []
    try:
        shutil.copytree(root, scratch, ignore=shutil.ignore_patterns(
            ".git", ".venv", "__pycache__", "runs", "*.egg-info", "build", ".pytest_cache", *BUILT))
        for rel, text in _SOURCES.items():  # the targets exactly as their mutants were made
            (scratch / rel).write_text(text)
        # CI=true: a test that cannot run (no native core, no browser) fails instead of skipping, so a mutant
        # is never counted as survived by tests that did not run
        env = {**os.environ, "PYTHONPATH": str(scratch), "MUJOCO_GL": "disable", "PYTHONDONTWRITEBYTECODE": "1",
               "CI": "true"}
        t0 = time.time()
        native = NativeBuild(scratch, scratch_parent / "core-unmutated", env, cfg["timeout_s"])
        print(f"native core built in the scratch tree ({time.time() - t0:.1f} s): "
              f"{', '.join(f.name for f in native.files)}", file=sys.stderr, flush=True)
        limit = {}  # per set of mapped tests: a mutant's timeout (timeout_s, or 3x the baseline's time)
        if not args.no_baseline:
            for tests in dict.fromkeys(t["args"] for _, t in pool):
                t0 = time.time()
                status, tail = run_tests(scratch, list(tests), cfg["baseline_timeout_s"], env,
                                         first_failure=False)
                limit[tests] = max(cfg["timeout_s"], round(3 * (time.time() - t0)))
                baseline.append((tests, status, time.time() - t0, tail))
                print(f"[baseline] {'passed' if status == 'survived' else status:8s} {time.time() - t0:5.1f}s "
                      f"{' '.join(tests)} :: {tail}", file=sys.stderr, flush=True)
                if status != "survived":
                    print(f"mutate.py: the unmutated tree fails its mapped tests ({' '.join(tests)}); fix "
                          f"these first (a mutant they 'kill' proves nothing):\n  " + tail.replace("; ", "\n  "),
                          file=sys.stderr)
                    return 2
        for n, (m, t) in enumerate(pool, start=1):
            src = scratch_source(root, m.path)
            timeout = limit.get(t["args"], cfg["timeout_s"])
            status, dt, tail = run_one(m, scratch, list(t["args"]), timeout, env,
                                       native if t.get("native", False) else None)
            results.append((m, status, dt, tail, m.describe(src)))
            print(f"[{n}/{len(pool)}] {status:8s} {dt:5.1f}s {m.describe(src)} :: {tail}", file=sys.stderr,
                  flush=True)
    finally:
        shutil.rmtree(scratch_parent, ignore_errors=True)
    counts = {s: sum(1 for r in results if r[1] == s) for s in ("killed", "survived", "error", "stillborn")}
    lines = ["# Mutation report", "", f"config: {args.config}, sample {args.sample or 'all'}, seed {args.seed}", "",
             (f"killed {counts['killed']}, survived {counts['survived']}, error {counts['error']}, "
              f"stillborn {counts['stillborn']} (of {len(results)})"), ""]
    if baseline:
        lines += ["baseline (unmutated tree, native core built in the scratch tree):", ""]
        lines += [f"- {'passed' if b[1] == 'survived' else b[1]} ({b[2]:.1f} s) {' '.join(b[0])} :: {b[3]}"
                  for b in baseline]
        lines += [""]
    lines += ["## Survivors", ""]
    lines += [f"- {r[4]}" for r in results if r[1] == "survived"] or ["(none)"]
    lines += ["", "## All", ""]
    lines += [f"- {r[1]} ({r[2]:.1f} s) {r[4]} :: {r[3]}" for r in results]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"killed {counts['killed']}, survived {counts['survived']}, error {counts['error']}, "
          f"stillborn {counts['stillborn']} -> {args.out}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
