# SPDX-License-Identifier: Apache-2.0
"""Where the package finds its files: the C library, the DBC, the drives' EDS, the agent daemon,
tools/vcan_up.sh.

Each is looked up in this order, the first that exists wins:

=======================  ======================  ================================  ===============================
file                     override (environment)  the package's own copy            the checkout's
=======================  ======================  ================================  ===============================
C library, float build   ``$TBM_LIB``            ``tbmhil/_lib/libtbm.so``         ``build/host/libtbm.so``
C library, double build  ``$TBM_LIB_DOUBLE``     ``tbmhil/_lib/libtbm_double.so``  ``build/host-double/libtbm.so``
protocol DBC             ``$TBM_DBC``            ``tbmhil/_data/tbm.dbc``          ``firmware/proto/tbm.dbc``
CiA 402 drive EDS        ``$TBM_DRIVE_EDS``      ``tbmhil/_data/tbm_drive.eds``    ``firmware/proto/tbm_drive.eds``
agent daemon             ``$TBM_AGENT``          ``tbmhil/_lib/tbm-agent``         ``build/host/bin/tbm-agent``
vcan0 setup script       (none)                  ``tbmhil/_data/vcan_up.sh``       ``tools/vcan_up.sh``
=======================  ======================  ================================  ===============================

The package's copies are put there by the wheel build (hil/CMakeLists.txt); the checkout's are
what ``make`` builds, used when the package runs from hil/src (an editable install or PYTHONPATH).
An override is used as given (a missing file is the caller's error, never skipped).
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def checkout_root() -> Path | None:
    """The repository root when this package runs from its checkout (hil/src/tbmhil), else None."""
    root = PACKAGE_DIR.parents[2] if len(PACKAGE_DIR.parents) > 2 else None
    if root is not None and (root / "firmware" / "include" / "tbm").is_dir() and (root / "hil" / "src").is_dir():
        return root
    return None


def _locate(env: str, packaged: Path, in_checkout: str) -> Path:
    """$env if set; else the package's copy or the checkout's file, whichever exists first. When none
    exists, the one a user would expect (the checkout's in a checkout, else the package's): the
    caller's error message names it."""
    override = os.environ.get(env)
    if override:
        return Path(override)
    if packaged.exists():
        return packaged
    root = checkout_root()
    return root / in_checkout if root is not None else packaged


def library_path(double: bool = False) -> Path:
    """The float (default) or double build of the C library."""
    if double:
        return _locate("TBM_LIB_DOUBLE", PACKAGE_DIR / "_lib" / "libtbm_double.so", "build/host-double/libtbm.so")
    return _locate("TBM_LIB", PACKAGE_DIR / "_lib" / "libtbm.so", "build/host/libtbm.so")


def drive_eds_path() -> Path:
    """The EDS of the CiA 402 drives (firmware/proto/tbm_drive.eds): the HIL's simulated drives load it."""
    return _locate("TBM_DRIVE_EDS", PACKAGE_DIR / "_data" / "tbm_drive.eds", "firmware/proto/tbm_drive.eds")


def dbc_path() -> Path:
    """The protocol's DBC (generated into firmware/proto/tbm.dbc by tools/gen_dbc.py)."""
    return _locate("TBM_DBC", PACKAGE_DIR / "_data" / "tbm.dbc", "firmware/proto/tbm.dbc")


def canopen_dbc_path(fd: bool) -> Path:
    """The DBC of the CANopen default plan on one bus kind (firmware/proto/tbm_canopen{,_fd}.dbc, by
    tools/gen_dbc.py): what a log of a default run decodes with."""
    name = "tbm_canopen_fd.dbc" if fd else "tbm_canopen.dbc"
    return _locate("TBM_CANOPEN_FD_DBC" if fd else "TBM_CANOPEN_DBC", PACKAGE_DIR / "_data" / name,
                   f"firmware/proto/{name}")


def agent_path() -> Path:
    """The agent daemon tbm-agent (firmware/app/tbm-agent.c)."""
    return _locate("TBM_AGENT", PACKAGE_DIR / "_lib" / "tbm-agent", "build/host/bin/tbm-agent")


def vcan_up_path() -> Path:
    """tools/vcan_up.sh, which brings vcan0 up (as root)."""
    packaged = PACKAGE_DIR / "_data" / "vcan_up.sh"
    if packaged.exists():
        return packaged
    root = checkout_root()
    return root / "tools" / "vcan_up.sh" if root is not None else packaged


_HEX = frozenset("0123456789abcdef")


def _object_name(text: str) -> str | None:
    """text if it is a full git object name (40 or 64 lowercase hex digits), else None."""
    s = text.strip()
    return s if len(s) in (40, 64) and set(s) <= _HEX else None


def git_commit(root: Path | None = None) -> str | None:
    """The commit checked out in the repository this package runs from (HEAD), read from the .git files
    (no git command: it need not be installed); None outside a checkout (an installed wheel) or when
    HEAD cannot be resolved. Worktrees (.git a file naming the git directory) and packed refs are
    followed. Uncommitted changes are not detected."""
    root = root if root is not None else checkout_root()
    if root is None:
        return None
    try:
        dotgit = root / ".git"
        if dotgit.is_file():
            text = dotgit.read_text(encoding="utf-8").strip()
            if not text.startswith("gitdir:"):
                return None
            gitdir = (root / text.removeprefix("gitdir:").strip()).resolve()
        elif dotgit.is_dir():
            gitdir = dotgit
        else:
            return None
        common = gitdir
        if (gitdir / "commondir").is_file():
            common = (gitdir / (gitdir / "commondir").read_text(encoding="utf-8").strip()).resolve()
        head = (gitdir / "HEAD").read_text(encoding="utf-8").strip()
        if not head.startswith("ref:"):
            return _object_name(head)               # a detached HEAD
        ref = head.removeprefix("ref:").strip()
        for base in (gitdir, common):
            if (base / ref).is_file():
                return _object_name((base / ref).read_text(encoding="utf-8"))
        packed = common / "packed-refs"
        if packed.is_file():
            for line in packed.read_text(encoding="utf-8").splitlines():
                name, _, where = line.partition(" ")
                if where.strip() == ref and not line.startswith(("#", "^")):
                    return _object_name(name)
    except (OSError, UnicodeDecodeError):
        return None
    return None
