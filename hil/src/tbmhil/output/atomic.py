# SPDX-License-Identifier: Apache-2.0
"""Atomic outputs: write to a temporary file in the target's directory, then rename it over the
target (os.replace, atomic on POSIX within one file system). A set of outputs is committed
together: if any write fails, every temporary file is removed and no target is touched."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import TracebackType


class AtomicOutputs:
    """Context manager: `temp(path)` gives the temporary file to write instead of `path`; on a
    clean exit each one is renamed to its target, on an exception all are removed."""

    def __init__(self) -> None:
        self._pending: list[tuple[Path, Path]] = []

    def temp(self, target: str | Path) -> Path:
        t = Path(target)
        t.parent.mkdir(parents=True, exist_ok=True)
        # Same directory (same file system: the rename is atomic) and same suffix (matplotlib
        # chooses the format by it).
        fd, name = tempfile.mkstemp(prefix=f".{t.name}.", suffix=f".tmp{t.suffix}", dir=t.parent)
        os.close(fd)
        tmp = Path(name)
        self._pending.append((tmp, t))
        return tmp

    def __enter__(self) -> AtomicOutputs:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if exc_type is None:
                for tmp, target in self._pending:
                    os.replace(tmp, target)
        finally:
            for tmp, _ in self._pending:
                tmp.unlink(missing_ok=True)
