#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Mutation check of the safety-relevant code: every mutant in tools/mutants.toml must be killed.

Each mutant replaces one exact snippet of one source file. `mutants.py` applies each one alone to a
scratch copy of the tree (build/mutants/tree; the working tree is never touched), builds the Unity
tests (float), and runs them: the mutant is killed when a test fails, crashes or hangs, and
survives when every test passes. A surviving mutant means a missing test. Exit status 1 if any
mutant survives or does not apply.

    tools/mutants.py --check          every snippet occurs exactly once (fast; part of make check)
    tools/mutants.py [--only NAME...] run them (make mutants)

docs/quality.md says how to add mutants.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIST = ROOT / "tools" / "mutants.toml"
# What `make unit` needs from the tree (the scratch copy gets these, and nothing else).
COPY = ["Makefile", "quality.mk", "firmware", "tests/unit", "tests/data", "tools"]
UNITY_RE = re.compile(r"^(\d+) Tests (\d+) Failures (\d+) Ignored", re.M)


@dataclass
class Mutant:
    name: str
    file: str
    find: str
    replace: str
    why: str
    tests: list[str]


def load(path: Path) -> tuple[list[Mutant], list[str]]:
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    errors: list[str] = []
    mutants: list[Mutant] = []
    seen: set[str] = set()
    for i, m in enumerate(data.get("mutant", [])):
        where = f"{path.name}: mutant {i + 1} ({m.get('name', '?')})"
        missing = [k for k in ("name", "file", "find", "replace", "why") if not isinstance(m.get(k), str)]
        if missing:
            errors.append(f"{where}: missing {', '.join(missing)}")
            continue
        unknown = sorted(set(m) - {"name", "file", "find", "replace", "why", "tests"})
        if unknown:
            errors.append(f"{where}: unknown keys {', '.join(unknown)}")
        if m["name"] in seen:
            errors.append(f"{where}: duplicate name")
        seen.add(m["name"])
        if m["find"] == m["replace"]:
            errors.append(f"{where}: find and replace are the same")
        if len(m["why"].strip()) < 10:
            errors.append(f"{where}: say why this mutant matters")
        tests = m.get("tests", [])
        if not isinstance(tests, list) or not all(isinstance(t, str) for t in tests):
            errors.append(f"{where}: tests must be a list of test program names")
            tests = []
        mutants.append(Mutant(m["name"], m["file"], m["find"], m["replace"], m["why"].strip(), tests))
    if not mutants and not errors:
        errors.append(f"{path.name}: no mutants")
    return mutants, errors


def check_applies(mutants: list[Mutant], root: Path) -> list[str]:
    errors: list[str] = []
    for m in mutants:
        src = root / m.file
        if not src.is_file():
            errors.append(f"{m.name}: {m.file} does not exist")
            continue
        n = src.read_text(encoding="utf-8").count(m.find)
        if n != 1:
            errors.append(f"{m.name}: the snippet occurs {n} times in {m.file} (must be exactly once)")
    return errors


def unit_names() -> list[str]:
    return sorted(p.stem for p in (ROOT / "tests" / "unit").glob("test_*.c"))


def sync_tree(tree: Path) -> None:
    """Make tree a copy of COPY: a file is rewritten (with a fresh mtime, so that make rebuilds what
    depends on it) only when its content differs; files gone from the source are removed."""
    wanted: set[Path] = set()
    for entry in COPY:
        src = ROOT / entry
        files = [src] if src.is_file() else [p for p in src.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
        for f in files:
            rel = f.relative_to(ROOT)
            dst = tree / rel
            wanted.add(dst)
            data = f.read_bytes()
            if not dst.is_file() or dst.read_bytes() != data:
                dst.parent.mkdir(parents=True, exist_ok=True)
                dst.write_bytes(data)
                shutil.copymode(f, dst)
    for entry in COPY:
        d = tree / entry
        if d.is_dir():
            for p in d.rglob("*"):
                if p.is_file() and p not in wanted:
                    p.unlink()
    # Unity is fetched once for the real tree (build/third_party); the copy links to it.
    tp = tree / "build" / "third_party"
    if not tp.exists():
        tp.parent.mkdir(parents=True, exist_ok=True)
        tp.symlink_to(ROOT / "build" / "third_party", target_is_directory=True)


def build(tree: Path, prec: str, test: str) -> tuple[bool, str]:
    # a make of its own (one job at a time), not a part of the caller's make and its jobserver
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEOVERRIDES")}
    proc = subprocess.run(["make", "-C", str(tree), "--no-print-directory", "-s", f"build/tests/{prec}/{test}"],
                          capture_output=True, text=True, check=False, env=env)
    return proc.returncode == 0, proc.stdout + proc.stderr


def run_test(tree: Path, prec: str, test: str, timeout: float) -> tuple[str, str]:
    """'pass', 'fail' (a Unity failure, a crash, no summary) or 'timeout'."""
    try:
        proc = subprocess.run([str(tree / "build" / "tests" / prec / test)], cwd=tree, capture_output=True,
                              text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return "timeout", ""
    out = proc.stdout + proc.stderr
    summary = UNITY_RE.findall(out)
    if proc.returncode != 0 or not summary or int(summary[-1][1]) != 0:
        return "fail", out
    return "pass", out


def first_failure(out: str) -> str:
    for line in out.splitlines():
        if ":FAIL" in line:
            return line.strip()
    return out.strip().splitlines()[-1] if out.strip() else "no output"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="only check that the list applies to the working tree")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    ap.add_argument("--precision", choices=["float", "double"], default="float")
    ap.add_argument("--tree", type=Path, default=ROOT / "build" / "mutants" / "tree")
    ap.add_argument("--list", type=Path, default=LIST)
    args = ap.parse_args()

    mutants, errors = load(args.list)
    errors += check_applies(mutants, ROOT)
    tests = unit_names()
    for m in mutants:
        errors += [f"{m.name}: no unit test program {t}" for t in m.tests if t not in tests]
    if errors:
        for e in errors:
            print(f"mutants: {e}", file=sys.stderr)
        return 1
    if args.check:
        print(f"mutants: {len(mutants)} mutants in {args.list.relative_to(ROOT)}, each snippet found exactly once")
        return 0
    if args.only:
        unknown = set(args.only) - {m.name for m in mutants}
        if unknown:
            print(f"mutants: unknown mutants {', '.join(sorted(unknown))}", file=sys.stderr)
            return 1
        mutants = [m for m in mutants if m.name in args.only]

    tree: Path = args.tree.resolve()
    prec: str = args.precision
    tree.mkdir(parents=True, exist_ok=True)
    sync_tree(tree)
    # The unmutated tree must build and pass, else every mutant would look killed.
    t0 = time.monotonic()
    base: dict[str, float] = {}
    for t in tests:
        ok, log = build(tree, prec, t)
        if not ok:
            print(log, file=sys.stderr)
            print(f"mutants: the unmutated tree does not build {t}", file=sys.stderr)
            return 1
        s = time.monotonic()
        verdict, out = run_test(tree, prec, t, 3600.0)
        base[t] = time.monotonic() - s
        if verdict != "pass":
            print(out, file=sys.stderr)
            print(f"mutants: the unmutated tree fails {t}", file=sys.stderr)
            return 1
    print(f"mutants: baseline ({prec}): {len(tests)} test programs pass ({time.monotonic() - t0:.0f} s incl. build)")

    killed = 0
    survivors: list[Mutant] = []
    broken: list[str] = []
    for m in mutants:
        src = tree / m.file
        original = src.read_text(encoding="utf-8")
        src.write_text(original.replace(m.find, m.replace, 1), encoding="utf-8")
        s = time.monotonic()
        result, detail = "survived", ""
        try:
            order = m.tests + [t for t in tests if t not in m.tests]
            for t in order:
                ok, log = build(tree, prec, t)
                if not ok:
                    result, detail = "does not build", log.strip().splitlines()[-1] if log.strip() else ""
                    break
                # generous: a hang is a kill, a slow machine must not be one
                verdict, out = run_test(tree, prec, t, 60.0 + 30.0 * base[t])
                if verdict != "pass":
                    result = "killed"
                    detail = f"{t}: " + ("timeout" if verdict == "timeout" else first_failure(out))
                    break
        finally:
            src.write_text(original, encoding="utf-8")
        dt = time.monotonic() - s
        print(f"  {result:<14} {m.name:<40} {Path(m.file).name:<12} {dt:5.1f} s  {detail[:110]}", flush=True)
        if result == "killed":
            killed += 1
        elif result == "survived":
            survivors.append(m)
        else:
            broken.append(m.name)
    n = len(mutants)
    print(f"mutants: {killed} of {n} killed ({100.0 * killed / n:.1f} %), {len(survivors)} survived, "
          f"{len(broken)} do not build ({prec}, {time.monotonic() - t0:.0f} s)")
    for m in survivors:
        print(f"SURVIVED {m.name} ({m.file}): {m.why}", file=sys.stderr)
    for b in broken:
        print(f"DOES NOT BUILD {b}: fix the mutant (it must compile with the project's -Werror flags)",
              file=sys.stderr)
    return 0 if not survivors and not broken else 1


if __name__ == "__main__":
    os.environ.setdefault("LC_ALL", "C")
    sys.exit(main())
