# SPDX-License-Identifier: Apache-2.0
"""CAN traffic logs of a bus run, written and read by python-can (`tbm-hil run --log FILE`).

The format follows the file's extension (:data:`LOG_FORMATS`):

- ``.log``: can-utils' ``candump -l`` (python-can ``CanutilsLogWriter``): ``(1700000000.123456) vcan0
  080#2B100000 T``, FD ``1C0##1<data>`` (the digit after ``##`` is the FD flags nibble: 1 = bit-rate
  switch); the last field is the direction, ``R`` received, ``T`` sent by the harness;
- ``.asc``: Vector ASCII (``ASCWriter``), direction ``Rx``/``Tx``, FD frames as ``CANFD`` lines;
- ``.blf``: Vector binary logging format (``BLFWriter``), direction in the object's flags.

Timestamps are Unix time in seconds (under ``--loopback`` the loopback bus's virtual clock): for
received frames the receive time (python-can ``Message.timestamp``), for frames the harness sent the
time just before ``send``. The frames are written sorted by time (stable), so that the log reads as the
bus saw the traffic even though the harness reads its receive queue in batches (the ASC and BLF
writers also need non-decreasing times).

The log of a default (CANopen) run decodes with
``python -m cantools decode firmware/proto/tbm_canopen_fd.dbc < FILE.log`` (classic CAN: tbm_canopen.dbc;
the legacy plan: tbm.dbc); every format reads back with ``can.LogReader`` (:func:`read_log`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import can

from .protocol import Frame

__all__ = ["LOG_FORMATS", "CanLog", "check_log_path", "read_log"]

#: the log formats by file extension (python-can's writer of each)
LOG_FORMATS = {".log": "candump -l (CanutilsLogWriter)", ".asc": "Vector ASC (ASCWriter)",
               ".blf": "Vector BLF (BLFWriter)"}


def check_log_path(path: str | Path) -> str:
    """The log format (extension) of path; ValueError for an extension not in LOG_FORMATS."""
    suffix = Path(path).suffix.lower()
    if suffix not in LOG_FORMATS:
        known = ", ".join(f"{k} ({v})" for k, v in LOG_FORMATS.items())
        raise ValueError(f"--log {path}: unknown CAN log format {suffix or '(no extension)'!r}; the extension "
                         f"selects it: {known}")
    return suffix


class CanLog:
    """Collects the frames of a run with their time and direction and writes them with python-can's writers."""

    def __init__(self, channel: str) -> None:
        self.channel = channel
        self.entries: list[tuple[float, Frame, bool]] = []

    def add(self, t_s: float, frame: Frame, rx: bool) -> None:
        """A frame at t_s (Unix time, s): rx True for a frame received, False for one the harness sent."""
        self.entries.append((float(t_s), frame, bool(rx)))

    def __len__(self) -> int:
        return len(self.entries)

    def messages(self) -> list[can.Message]:
        """The frames as python-can messages (is_rx the direction), sorted by time (stable)."""
        out = []
        for t, f, rx in sorted(self.entries, key=lambda e: e[0]):
            m = f.to_can(timestamp=t, channel=self.channel)
            m.is_rx = rx
            out.append(m)
        return out

    def write(self, path: str | Path, fmt: str | None = None) -> int:
        """Write the log in the format fmt (a key of LOG_FORMATS; default: path's extension); returns the
        number of frames."""
        p = Path(path)
        fmt = fmt or check_log_path(p)
        p.parent.mkdir(parents=True, exist_ok=True)
        msgs = self.messages()
        # candump: the interface name as the channel; ASC/BLF number their channels from 1 (vcan0 -> 1)
        writer: Any
        if fmt == ".log":
            writer = can.CanutilsLogWriter(p, channel=self.channel)
        elif fmt == ".asc":
            writer = can.ASCWriter(p)
        elif fmt == ".blf":
            writer = can.BLFWriter(p)
        else:
            raise ValueError(f"unknown CAN log format {fmt!r}")
        try:
            for m in msgs:
                writer.on_message_received(m)
        finally:
            writer.stop()
        return len(msgs)


def read_log(path: str | Path) -> list[can.Message]:
    """Every frame of a log of any format in LOG_FORMATS, read by python-can's readers (can.LogReader)."""
    check_log_path(path)
    with can.LogReader(path) as reader:
        return list(reader)
