#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Check that every source file of the repository carries the SPDX licence tag (Apache-2.0).

    python3 tools/check_spdx.py [--root DIR]     # list the files without it; exit 1 if any
    python3 tools/check_spdx.py --add FILE...    # insert the tag line into hand-written files

The files are those of the working tree, without what .gitignore keeps out of it (build/, out/,
.venv/, caches). Each file falls under exactly one rule, by its path; a file no rule covers is an
error too (a new kind of file needs a rule here, or an exemption with its reason):

* C sources, headers and linker scripts: the line ``/* SPDX-License-Identifier: Apache-2.0 */``
  among the first three lines.
* Python, shell, Makefile, TOML, pip requirements, .gitignore, scripts with a shebang and the
  test vectors tests/data/*.txt (whose format has '#' comments): the line
  ``# SPDX-License-Identifier: Apache-2.0`` among the first three lines (after a shebang, or after
  the vector files' first line ``tbmvec KIND``).
* The DBC (firmware/proto/tbm.dbc): DBC has no free comment syntax; its network comment
  ``CM_ "... SPDX-License-Identifier: Apache-2.0";`` carries the tag (written by tools/gen_dbc.py).
* Exempt: documentation (*.md), figures and data (*.png, *.json, *.csv) and the licence text.

Generated files get the tag from their generators (tools/gen_dbc.py, tools/gen_codec.py,
tools/gen_vectors.py); ``--add`` refuses them.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import sys
from dataclasses import dataclass
from pathlib import Path

TAG = "SPDX-License-Identifier: Apache-2.0"
HEAD_LINES = 3

#: Directories never checked: what .gitignore keeps out of the repository, and git's own.
IGNORED_DIRS = {".git", "build", "out", ".venv", "__pycache__", ".pytest_cache", ".mypy_cache", ".ruff_cache"}
IGNORED_DIR_SUFFIXES = (".egg-info",)


@dataclass(frozen=True)
class Rule:
    """How the files matching ``patterns`` carry the tag (``style``), or why they need not."""

    patterns: tuple[str, ...]
    style: str            # "c" | "hash" | "dbc" | "eds" | "exempt"
    why: str = ""


#: The first rule whose pattern matches a file's path (relative, '/'-separated) or its name applies.
RULES: tuple[Rule, ...] = (
    Rule(("LICENSE", "*/LICENSE"), "exempt", "the licence text itself"),
    Rule(("*.md",), "exempt", "documentation"),
    Rule(("*.png", "*.json", "*.csv"), "exempt", "figures and data"),
    Rule(("*/py.typed",), "exempt", "the empty PEP 561 marker"),
    Rule(("*.c", "*.h", "*.ld"), "c"),
    Rule(("*.py", "*.sh", "*.toml", "Makefile", "*.mk", ".gitignore", "*requirements*.txt", "*constraints*.txt",
          "CMakeLists.txt", "*/CMakeLists.txt", "tests/data/*.txt", "tools/misra_deviations.txt"), "hash"),
    Rule(("*.dbc",), "dbc"),
    Rule(("*.eds",), "eds"),
)

LINE = {"c": f"/* {TAG} */", "hash": f"# {TAG}", "eds": f"; {TAG}"}   # eds: CiA 306 comment lines

#: Generated files (path patterns) and their generators, which write the tag.
GENERATED = {
    "firmware/proto/tbm.dbc": "tools/gen_dbc.py",
    "firmware/src/tbm_codec.[ch]": "tools/gen_codec.py",
    "tests/data/*.txt": "tools/gen_vectors.py",
    "firmware/include/tbm/tbm_schema.h": "tools/gen_schema.py",
    "firmware/src/tbm_schema.c": "tools/gen_schema.py",
    "firmware/src/tbm_abi.c": "tools/gen_schema.py",
    "hil/src/tbmhil/_schema.py": "tools/gen_schema.py",
}


def rule_for(rel: str, head: bytes = b"") -> Rule | None:
    """The rule for the file at ``rel`` (its first bytes ``head`` tell a shebang script)."""
    name = rel.rsplit("/", 1)[-1]
    for rule in RULES:
        if any(fnmatch.fnmatchcase(rel, p) or fnmatch.fnmatchcase(name, p) for p in rule.patterns):
            return rule
    if head.startswith(b"#!"):
        return Rule(("#!",), "hash")
    return None


def has_tag(text: str, style: str) -> bool:
    """Whether ``text`` carries the tag as ``style`` requires."""
    if style == "exempt":
        return True
    lines = text.splitlines()
    if style == "dbc":
        return any(ln.startswith("CM_ \"") and TAG in ln for ln in lines)
    return LINE[style] in (ln.rstrip() for ln in lines[:HEAD_LINES])


def source_files(root: Path) -> list[Path]:
    """The files of the working tree under ``root``, without the ignored directories; sorted."""
    out: list[Path] = []
    for d, dirs, files in os.walk(root):
        dirs[:] = sorted(x for x in dirs if x not in IGNORED_DIRS and not x.endswith(IGNORED_DIR_SUFFIXES))
        for f in files:
            if f in IGNORED_DIRS:     # .git is a file in a worktree
                continue
            p = Path(d) / f
            if p.is_file() and not p.is_symlink():
                out.append(p)
    return sorted(out)


def problems(root: Path) -> list[str]:
    """One line per file without the tag, or with no rule."""
    out: list[str] = []
    for p in source_files(root):
        rel = p.relative_to(root).as_posix()
        with p.open("rb") as f:
            head = f.read(4096)
        rule = rule_for(rel, head)
        if rule is None:
            out.append(f"{rel}: no rule in tools/check_spdx.py covers this file (add one, or an exemption)")
            continue
        if rule.style == "exempt":
            continue
        text = p.read_text(encoding="utf-8", errors="replace")
        if not has_tag(text, rule.style):
            want = LINE.get(rule.style, f'CM_ "... {TAG}";')
            out.append(f"{rel}: no '{want}' (see tools/check_spdx.py)")
    return out


def add_tag(path: Path, rel: str) -> str:
    """Inserts the tag line into a hand-written file; returns what was done."""
    text = path.read_text(encoding="utf-8")
    rule = rule_for(rel, text[:2].encode())
    if rule is None or rule.style not in LINE:
        return f"{rel}: not done (rule: {rule.style if rule else 'none'}; see tools/check_spdx.py)"
    if has_tag(text, rule.style):
        return f"{rel}: has the tag already"
    gen = next((g for pat, g in GENERATED.items() if fnmatch.fnmatchcase(rel, pat)), None)
    if gen:
        return f"{rel}: not done: generated by {gen}, which writes the tag"
    lines = text.splitlines(keepends=True)
    at = 1 if lines and lines[0].startswith("#!") else 0
    lines.insert(at, LINE[rule.style] + "\n")
    path.write_text("".join(lines), encoding="utf-8")
    return f"{rel}: tag added"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1],
                    help="repository root (default: this script's)")
    ap.add_argument("--add", nargs="+", type=Path, metavar="FILE", help="insert the tag into these files")
    args = ap.parse_args(argv)
    root = args.root.resolve()
    if args.add:
        for p in args.add:
            print(add_tag(p, p.resolve().relative_to(root).as_posix()))
        return 0
    bad = problems(root)
    for line in bad:
        print(line, file=sys.stderr)
    if bad:
        print(f"check_spdx: {len(bad)} file(s) without '{TAG}'", file=sys.stderr)
        return 1
    print(f"check_spdx: every source file carries '{TAG}'")
    return 0


if __name__ == "__main__":
    sys.exit(main())
