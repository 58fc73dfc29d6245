# SPDX-License-Identifier: Apache-2.0
"""CAN traffic log of a bus run in the format of can-utils' ``candump -l``.

One line per frame, classic ``(1700000000.123456) vcan0 123#11223344``, FD
``(1700000000.123456) vcan0 1C0##1<data>`` (the digit after ``##`` is the FD flags nibble:
1 = bit-rate switch; protocol.Frame.candump writes the line). Timestamps are Unix time in seconds:
for received frames the kernel's receive time (python-can ``Message.timestamp``), for frames the
harness sent the time just before ``send``. The lines are written sorted by time (stable), so the
log reads as the bus saw the traffic even though the harness reads its receive queue in batches.

The log of a default (CANopen) run decodes with ``python -m cantools decode firmware/proto/tbm_canopen_fd.dbc < FILE``
(classic CAN: tbm_canopen.dbc; the legacy plan: tbm.dbc).
"""

from __future__ import annotations

import re
from pathlib import Path

from .protocol import Frame

__all__ = ["CandumpLog", "parse_line", "read_candump"]

_LINE = re.compile(r"^\((?P<t>\d+\.\d{6})\) (?P<ch>\S+) (?P<id>[0-9A-F]{3}|[0-9A-F]{8})#"
                   r"(?:#(?P<flags>[0-9A-F]))?(?P<data>(?:[0-9A-F]{2})*)$")


class CandumpLog:
    """Collects (time, frame) entries and writes them as a ``candump -l`` log (sorted by time)."""

    def __init__(self, channel: str) -> None:
        self.channel = channel
        self.entries: list[tuple[float, Frame]] = []

    def add(self, t_s: float, frame: Frame) -> None:
        self.entries.append((float(t_s), frame))

    def __len__(self) -> int:
        return len(self.entries)

    def write(self, path: str | Path) -> int:
        """Write the log; returns the number of lines."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        order = sorted(range(len(self.entries)), key=lambda i: self.entries[i][0])
        with p.open("w", encoding="ascii", newline="\n") as fh:
            for i in order:
                t, f = self.entries[i]
                fh.write(f.candump(t, self.channel) + "\n")
        return len(order)


def parse_line(line: str) -> tuple[float, str, Frame]:
    """One ``candump -l`` line back into (time s, channel, Frame); ValueError if it is not one."""
    mo = _LINE.match(line.strip())
    if not mo:
        raise ValueError(f"not a candump -l line: {line!r}")
    ident = mo["id"]
    return (float(mo["t"]), mo["ch"],
            Frame(int(ident, 16), bytes.fromhex(mo["data"]), fd=mo["flags"] is not None, extended=len(ident) == 8))


def read_candump(path: str | Path) -> list[tuple[float, str, Frame]]:
    """Every line of a ``candump -l`` log (blank lines skipped)."""
    out = []
    for line in Path(path).read_text(encoding="ascii").splitlines():
        if line.strip():
            out.append(parse_line(line))
    return out
