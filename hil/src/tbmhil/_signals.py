# SPDX-License-Identifier: Apache-2.0
"""SIGTERM as an exit that unwinds: the entry points call :func:`exit_on_sigterm` first.

Python's default SIGTERM ends the process without running ``finally`` blocks or context managers, so
what a run started in its own process group or session is left running: the virtme-ng VM (QEMU) of
:func:`tbmhil.bus.vm.run_in_vm`, the QEMU images of a PIL run, the tbm-agent processes of a bus run.
Raising :class:`SystemExit` instead runs their clean-up, and the exit code is 128 + 15 = 143, as a
shell reports a process ended by SIGTERM.
"""

from __future__ import annotations

import signal
import sys
import threading
from types import FrameType


def _exit(signum: int, frame: FrameType | None) -> None:
    sys.exit(128 + signum)


def exit_on_sigterm() -> None:
    """Make SIGTERM raise SystemExit(143) in the main thread (a no-op in any other thread)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _exit)
