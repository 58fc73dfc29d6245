# SPDX-License-Identifier: Apache-2.0
"""`make help` lists every target of the Makefile, with what it really does: each .PHONY target has
one line; a line names the target's phony prerequisites (test = check + unit + pytest + hil) and
the packages its own setup list installs. And no documentation points at a file that is not there."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

from check_spdx import source_files  # noqa: E402
from cmdscan import makefile  # noqa: E402

#: .PHONY names that are no target to run
NOT_TARGETS = {"FORCE"}     # the prerequisite that forces a rule to run
_LINE = re.compile(r"make \[?([a-z][a-z0-9-]*)\]?\s{2,}(\S.*)")


def help_lines(root: Path = REPO) -> dict[str, str]:
    r = subprocess.run(["make", "--no-print-directory", "-C", str(root), "help"], capture_output=True, text=True,
                       env=makefile.make_env(), timeout=60)
    assert r.returncode == 0, r.stderr
    out: dict[str, str] = {}
    for line in r.stdout.splitlines():
        m = _LINE.fullmatch(line)
        assert m, f"make help: not 'make TARGET  what it does': {line!r}"
        assert m.group(1) not in out, f"make help: {m.group(1)} twice"
        out[m.group(1)] = m.group(2)
    return out


def test_help_has_one_line_per_target_and_no_other() -> None:
    db = makefile.database(REPO)
    targets = set(db.phony) - NOT_TARGETS
    lines = help_lines()
    assert set(lines) == targets, (f"missing from make help: {sorted(targets - set(lines))}; "
                                   f"not targets: {sorted(set(lines) - targets)}")


def test_help_names_the_phony_prerequisites() -> None:
    db = makefile.database(REPO)
    lines = help_lines()
    for target, prereqs in db.prerequisites.items():
        if target in NOT_TARGETS:
            continue
        words = set(re.findall(r"[a-z][a-z0-9-]*", lines[target]))
        missing = [p for p in prereqs if p in db.phony and p not in NOT_TARGETS and p not in words]
        assert not missing, f"make help {target}: does not say it runs {missing}: {lines[target]!r}"


def test_help_names_the_packages_a_setup_target_installs() -> None:
    lines = help_lines()
    for target in ("apt-setup", "hil-setup", "vm-setup", "cross-toolchain"):
        pkgs = makefile.scan_target(REPO, target).packages
        assert pkgs, target
        words = set(lines[target].replace("(", " ").replace(")", " ").split())
        assert pkgs <= words, f"make help {target}: does not name {sorted(pkgs - words)}"


def test_test_line_is_what_the_rule_runs() -> None:
    # the issue: help said "check + unit + pytest" while the rule also runs hil
    db = makefile.database(REPO)
    prereqs = db.prerequisites["test"]
    assert prereqs[:3] == ("check", "unit", "lint") and prereqs[-1] == "hil" and "pytest" in prereqs, prereqs
    assert "count-gate" in prereqs   # the instruction-count regression gate (tools/count_gate.py)
    assert help_lines()["test"].startswith("= " + " + ".join(prereqs) + " ")


_DOC_REF = re.compile(r"(?<![\w./-])((?:[\w.-]+/)*[\w.-]+\.md)\b")
_TEXT_SUFFIXES = {".md", ".py", ".c", ".h", ".sh", ".ld", ".toml", ".txt", ".dbc", ""}


def test_no_reference_to_a_missing_markdown_file() -> None:
    """A path to a .md file is relative to the repository or the referring file; a bare name must
    be some file's name in the repository (tbmhil writes metrics.md into an output directory)."""
    files = source_files(REPO)
    names = {p.name for p in files}
    bad: list[str] = []
    for p in files:
        if p.suffix not in _TEXT_SUFFIXES:
            continue
        text = p.read_text(encoding="utf-8", errors="replace")
        for m in _DOC_REF.finditer(text):
            ref = m.group(1)
            if "/" in ref:
                ok = (REPO / ref).is_file() or (p.parent / ref).is_file()
            else:
                ok = ref in names
            if not ok:
                line = text.count("\n", 0, m.start()) + 1
                bad.append(f"{p.relative_to(REPO)}:{line}: {ref}")
    assert bad == []
