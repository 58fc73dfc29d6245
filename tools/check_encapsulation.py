#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Check that the agent's private state stays private (tbm/tbm_agent.h, firmware/src/tbm_agent_impl.h).

The agent's cache and workspace are declared opaque in the public header and defined in
firmware/src/tbm_agent_impl.h. Only tbm_agent.c may include that header, plus the white-box unit
tests named below (each says why). Nothing else may reach into the agent's storage through its
opaque members (`work.bytes`, a cast of `cache`). Exit 1 with one line per violation.

    python3 tools/check_encapsulation.py            # the repository
    python3 tools/check_encapsulation.py --root DIR # another tree (the checker's own test)
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

PRIVATE_HEADER = "tbm_agent_impl.h"
# Files allowed to include the private header, relative to the root.
ALLOWED = {
    "firmware/src/tbm_agent.c": "the module itself",
    "tests/unit/test_agent.c": "the agent's own white-box test (the QP against the documented objective)",
    "tests/unit/test_node.c": "one test changes an agent's limits behind its node's back",
    "tests/unit/test_safety.c": "one test puts a NaN into an agent's model: its node must send FAULT QP_NONFINITE",
}
SCANNED = ("firmware", "tests/unit", "tools")
INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^">]+)[">]', re.M)
# The opaque members of tbm_agent_t are never dereferenced outside tbm_agent.c: work.bytes is the
# workspace's storage, and the cache pointer only ever reaches tbm_agent.c's functions.
REACH_IN = re.compile(r"(\.|->)work\.bytes|\(\s*(const\s+)?tbm_agent_(cache|work)_t\s*\*\s*\)")


def violations(root: Path) -> list[str]:
    out = []
    for top in SCANNED:
        for path in sorted((root / top).rglob("*")):
            if path.suffix not in (".c", ".h") or not path.is_file():
                continue
            rel = path.relative_to(root).as_posix()
            text = path.read_text(encoding="utf-8", errors="replace")
            for m in INCLUDE.finditer(text):
                if Path(m.group(1)).name == PRIVATE_HEADER and rel not in ALLOWED and rel != f"firmware/src/{PRIVATE_HEADER}":
                    line = text.count("\n", 0, m.start()) + 1
                    out.append(f"{rel}:{line}: includes the agent's private header {PRIVATE_HEADER}")
            if rel not in ALLOWED:
                for m in REACH_IN.finditer(text):
                    line = text.count("\n", 0, m.start()) + 1
                    out.append(f"{rel}:{line}: reaches into the agent's private storage ({m.group(0).strip()})")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1], help="tree to check")
    args = ap.parse_args(argv)
    bad = violations(args.root)
    for b in bad:
        print(b, file=sys.stderr)
    if bad:
        print(f"check_encapsulation: {len(bad)} violation(s)", file=sys.stderr)
        return 1
    print(f"check_encapsulation: OK (only {', '.join(sorted(ALLOWED))} include {PRIVATE_HEADER})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
