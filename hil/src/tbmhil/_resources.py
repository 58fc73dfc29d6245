# SPDX-License-Identifier: Apache-2.0
"""Where the package finds its files: the C library, the DBC, the agent daemon, tools/vcan_up.sh.

Each is looked up in this order, the first that exists wins:

=======================  ======================  ================================  ===============================
file                     override (environment)  the package's own copy            the checkout's
=======================  ======================  ================================  ===============================
C library, float build   ``$TBM_LIB``            ``tbmhil/_lib/libtbm.so``         ``build/host/libtbm.so``
C library, double build  ``$TBM_LIB_DOUBLE``     ``tbmhil/_lib/libtbm_double.so``  ``build/host-double/libtbm.so``
protocol DBC             ``$TBM_DBC``            ``tbmhil/_data/tbm.dbc``          ``firmware/proto/tbm.dbc``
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
