# SPDX-License-Identifier: Apache-2.0
"""Replace the generated block between a doc's BEGIN and END markers (make faults, make degraded)."""

from __future__ import annotations

import sys
from pathlib import Path


def write_block(doc: Path, begin: str, end: str, text: str, who: str) -> bool:
    """Put text between the markers of doc; False (and a message on stderr) when a marker is missing."""
    body = doc.read_text()
    if begin not in body or end not in body:
        print(f"{who}: {doc} has no {begin} ... {end} markers", file=sys.stderr)
        return False
    pre, rest = body.split(begin, 1)
    _, post = rest.split(end, 1)
    doc.write_text(f"{pre}{begin}\n{text}\n{end}{post}")
    return True
