#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""cppcheck with the MISRA C:2012 addon over the firmware, against the deviation list.

Runs cppcheck (warnings, portability and the misra addon) over the given source directories and
checks every finding against tools/misra_deviations.txt. Fails (exit 1) on:

- a finding that no deviation covers ("unexplained");
- a deviation that covers no finding (stale: the code changed, the justification no longer
  applies, so it must go);
- a deviation without a justification;
- cppcheck or the addon not running properly (an error line, or a finding cppcheck itself marks as
  an error: syntax, internal, configuration).

The deviation list has one deviation per line, four fields separated by " | ":

    RULE | FILES | LINE | JUSTIFICATION

RULE is the cppcheck id (misra-c2012-15.5, or a cppcheck check such as uninitvar); FILES a
comma-separated list of glob patterns relative to the repository root; LINE a regular expression
the source line of the finding must match (re.search; "*" for any line); JUSTIFICATION why the
code keeps the deviation. '#' starts a comment line. The MISRA rule texts are not public, so the
addon reports rule numbers only (docs/quality.md).
"""

from __future__ import annotations

import argparse
import fnmatch
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TEMPLATE = "{file}\t{line}\t{severity}\t{id}\t{message}"
# cppcheck ids that mean the analysis itself failed: never deviable
FATAL_IDS = {"syntaxError", "internalAstError", "internalError", "cppcheckError", "preprocessorErrorDirective",
             "misra-config", "unknownMacro", "bailoutUninitVar"}


@dataclass
class Finding:
    file: str
    line: int
    severity: str
    rule: str
    message: str
    text: str  # the source line

    def where(self) -> str:
        return f"{self.file}:{self.line}"


@dataclass
class Deviation:
    rule: str
    files: list[str]
    line_re: re.Pattern[str] | None
    justification: str
    lineno: int
    hits: list[Finding] = field(default_factory=list)

    def covers(self, f: Finding) -> bool:
        if f.rule != self.rule:
            return False
        if not any(fnmatch.fnmatch(f.file, g) for g in self.files):
            return False
        return self.line_re is None or self.line_re.search(f.text) is not None


def load_deviations(path: Path) -> tuple[list[Deviation], list[str]]:
    devs: list[Deviation] = []
    errors: list[str] = []
    for n, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = [p.strip() for p in line.split(" | ")]
        if len(parts) != 4:
            errors.append(f"{path.name}:{n}: expected 'RULE | FILES | LINE | JUSTIFICATION', got {len(parts)} fields")
            continue
        rule, files, pattern, why = parts
        if len(why) < 20:
            errors.append(f"{path.name}:{n}: {rule}: the justification is missing or too short")
            continue
        try:
            line_re = None if pattern == "*" else re.compile(pattern)
        except re.error as e:
            errors.append(f"{path.name}:{n}: bad LINE regex {pattern!r}: {e}")
            continue
        devs.append(Deviation(rule, [g.strip() for g in files.split(",") if g.strip()], line_re, why, n))
    return devs, errors


def source_line(cache: dict[str, list[str]], file: str, line: int) -> str:
    if file not in cache:
        try:
            cache[file] = (ROOT / file).read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            cache[file] = []
    lines = cache[file]
    return lines[line - 1] if 0 < line <= len(lines) else ""


def run_cppcheck(sources: list[str], includes: list[str], build_dir: Path,
                 platform: str) -> tuple[list[Finding], list[str]]:
    build_dir.mkdir(parents=True, exist_ok=True)
    cmd = ["cppcheck", "--addon=misra", "--std=c99", "--language=c", f"--platform={platform}",
           "--enable=warning,portability", "--suppress=missingIncludeSystem", "--quiet",
           f"--cppcheck-build-dir={build_dir}", f"--template={TEMPLATE}"]
    cmd += [f"-I{i}" for i in includes] + sources
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    findings: list[Finding] = []
    errors: list[str] = []
    cache: dict[str, list[str]] = {}
    for raw in (proc.stderr + proc.stdout).splitlines():
        parts = raw.split("\t")
        if len(parts) == 5 and parts[1].isdigit():
            file, line, sev, rule, msg = parts
            file = str(Path(file)) if not Path(file).is_absolute() else str(Path(file).relative_to(ROOT))
            findings.append(Finding(file, int(line), sev, rule, msg, source_line(cache, file, int(line))))
        elif raw.strip():
            errors.append(raw)
    if proc.returncode != 0:
        errors.append(f"cppcheck exited with status {proc.returncode}")
    return findings, errors


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sources", nargs="+", help="files or directories to check (relative to the repository)")
    ap.add_argument("-I", dest="includes", action="append", default=[], help="include directory")
    ap.add_argument("--deviations", type=Path, default=ROOT / "tools" / "misra_deviations.txt")
    ap.add_argument("--build-dir", type=Path, default=ROOT / "build" / "misra")
    ap.add_argument("--platform", default="unix32", help="cppcheck platform (default unix32: ILP32 like Cortex-M)")
    ap.add_argument("--list", action="store_true", help="print every finding with the deviation that covers it")
    args = ap.parse_args()

    if shutil.which("cppcheck") is None:
        print("check_misra: cppcheck not found (make misra installs it)", file=sys.stderr)
        return 1
    devs, problems = load_deviations(args.deviations)
    findings, errors = run_cppcheck(args.sources, args.includes, args.build_dir, args.platform)
    problems += [f"cppcheck: {e}" for e in errors]

    unexplained: list[Finding] = []
    for f in findings:
        if f.rule in FATAL_IDS:
            problems.append(f"{f.where()}: {f.rule}: {f.message} (the analysis failed; not deviable)")
            continue
        dev = next((d for d in devs if d.covers(f)), None)
        if dev is None:
            unexplained.append(f)
        else:
            dev.hits.append(f)
        if args.list:
            print(f"{f.where()}: {f.rule}: {'deviation line ' + str(dev.lineno) if dev else 'UNEXPLAINED'}: "
                  f"{f.text.strip()}")
    stale = [d for d in devs if not d.hits]

    by_rule: dict[str, int] = {}
    for f in findings:
        by_rule[f.rule] = by_rule.get(f.rule, 0) + 1
    misra = sum(n for r, n in by_rule.items() if r.startswith("misra-"))
    print(f"check_misra: cppcheck {' '.join(args.sources)}: {len(findings)} findings ({misra} MISRA C:2012, "
          f"{len(findings) - misra} other) over {len(by_rule)} rules; {len(devs)} deviations "
          f"({args.deviations.relative_to(ROOT)})")
    for rule in sorted(by_rule, key=lambda r: (-by_rule[r], r)):
        print(f"  {rule:<22} {by_rule[rule]:5d}")
    for f in unexplained:
        print(f"UNEXPLAINED {f.where()}: {f.rule} ({f.severity}): {f.message}\n    {f.text.strip()}", file=sys.stderr)
    for d in stale:
        print(f"STALE deviation {args.deviations.name}:{d.lineno}: {d.rule} covers no finding: remove it",
              file=sys.stderr)
    for p in problems:
        print(f"ERROR {p}", file=sys.stderr)
    print(f"check_misra: {len(findings) - len(unexplained)} findings covered by justified deviations, "
          f"{len(unexplained)} unexplained, {len(stale)} stale deviations, {len(problems)} errors")
    return 1 if unexplained or stale or problems else 0


if __name__ == "__main__":
    sys.exit(main())
