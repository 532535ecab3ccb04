#!/usr/bin/env python3
"""A small mutation tester: one mutation at a time, the mapped tests run with -x and a timeout, a report.

Usage (see docs/mutation-testing.md)::

    python tools/mutation/mutate.py --config tools/mutation/config.toml --sample 200 --seed 0 \
        --out mutation-report.md [--only controllers/pndsc.py] [--list]

How it works: the project tree (without .git) is copied once to a scratch directory; for each mutant the
target file there is rewritten, the mapped test files are run with ``python -m pytest -x -q`` (PYTHONPATH =
the scratch tree, AUV_MUJOCO_CACHE = a scratch cache so the C library of a mutated auv_native.c is compiled
there), and the file is restored. Exit status 0 = survived; anything else (a failing test, a crash, a
timeout) = killed. The original tree is never written.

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
    return cfg


def mutants_of(root: Path, target: dict) -> list[Mutant]:
    rel = target["path"]
    src = (root / rel).read_text()
    ms = c_mutants(rel, src) if rel.endswith(".c") else python_mutants(rel, src)
    lines = src.splitlines()
    skip_lines = set()
    for i, text in enumerate(lines, start=1):
        s = text.strip()
        if s.startswith(("raise ", "f\"", "\"")) or "Error(" in s or "pragma: no mutate" in s:
            skip_lines.add(i)  # error messages and their conditions' text are not physics
    return [m for m in ms if m.line not in skip_lines]


NATIVE_PROBE = "from auv_mujoco import native; import sys; sys.exit(0 if native.library() is not None else 1)"


def run_one(m: Mutant, scratch: Path, tests: list[str], timeout: int, env: dict,
            native: bool = False) -> tuple[str, float, str]:
    path = scratch / m.path
    original = path.read_bytes()
    src = original.decode()
    mutated = src[: m.start] + m.replacement + src[m.end:]
    path.write_text(mutated)
    t0 = time.time()
    try:
        if native:  # a mutated C file that does not compile (or load) is stillborn, not killed
            probe = subprocess.run([sys.executable, "-W", "ignore", "-c", NATIVE_PROBE], cwd=scratch, env=env,
                                   capture_output=True, text=True, timeout=timeout, check=False)
            if probe.returncode != 0:
                return "stillborn", time.time() - t0, "does not compile or load"
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                               "-m", "not slow", *tests], cwd=scratch, env=env, capture_output=True, text=True,
                              timeout=timeout, check=False)
        status = "survived" if proc.returncode == 0 else ("error" if proc.returncode in (4, 5) else "killed")
        tail = (proc.stdout.strip().splitlines() or [""])[-1]
        if status == "killed":
            failed = [ln for ln in proc.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))]
            tail = failed[0] if failed else tail
    except subprocess.TimeoutExpired:
        status, tail = "killed", "timeout"
    finally:
        path.write_bytes(original)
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
    args = ap.parse_args()
    root = Path(args.root).resolve()
    cfg = load_config(Path(args.config))
    targets = [t for t in cfg["target"] if not args.only or t["path"] in args.only]
    pool = [(m, t) for t in targets for m in mutants_of(root, t)]
    if args.grep:
        pat = re.compile(args.grep)
        pool = [(m, t) for m, t in pool if pat.search(m.describe((root / m.path).read_text()))]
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
            print(m.describe((root / m.path).read_text()))
        return 0
    scratch_parent = Path(tempfile.mkdtemp(prefix="mutation-"))
    scratch = scratch_parent / "tree"
    shutil.copytree(root, scratch, ignore=shutil.ignore_patterns(".git", ".venv", "__pycache__", "runs",
                                                                 "*.egg-info"))
    env = {**os.environ, "PYTHONPATH": str(scratch), "MUJOCO_GL": "disable", "PYTHONDONTWRITEBYTECODE": "1",
           "AUV_MUJOCO_CACHE": str(scratch_parent / "cache")}
    results = []
    try:
        for n, (m, t) in enumerate(pool, start=1):
            src = (root / m.path).read_text()
            status, dt, tail = run_one(m, scratch, t["tests"], cfg["timeout_s"], env, t.get("native", False))
            results.append((m, status, dt, tail, m.describe(src)))
            print(f"[{n}/{len(pool)}] {status:8s} {dt:5.1f}s {m.describe(src)} :: {tail}", file=sys.stderr,
                  flush=True)
    finally:
        shutil.rmtree(scratch_parent, ignore_errors=True)
    counts = {s: sum(1 for r in results if r[1] == s) for s in ("killed", "survived", "error", "stillborn")}
    lines = ["# Mutation report", "", f"config: {args.config}, sample {args.sample or 'all'}, seed {args.seed}", "",
             (f"killed {counts['killed']}, survived {counts['survived']}, error {counts['error']}, "
              f"stillborn {counts['stillborn']} (of {len(results)})"), "", "## Survivors", ""]
    lines += [f"- {r[4]}" for r in results if r[1] == "survived"] or ["(none)"]
    lines += ["", "## All", ""]
    lines += [f"- {r[1]} ({r[2]:.1f} s) {r[4]} :: {r[3]}" for r in results]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"killed {counts['killed']}, survived {counts['survived']}, error {counts['error']} -> {args.out}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
