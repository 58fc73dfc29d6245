# SPDX-License-Identifier: Apache-2.0
"""Shared fixtures of the pytest suite.

The C library is the one `make` builds (build/host/libtbm.so, or $TBM_LIB / $TBM_LIB_DOUBLE);
parameters come from it (Table 1 of the design lives in the C library only).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tbmhil.control import native
from tbmhil.params import PlantParams

REPO_ROOT = Path(__file__).resolve().parents[1]


def table1(n: int = 4) -> PlantParams:
    """Table 1 of the design for n motors, from the C library's defaults."""
    return native.default_params(n).plant


@pytest.fixture(scope="session")
def lib() -> native.Lib:
    return native.load()


@pytest.fixture(scope="session")
def lib_double() -> native.Lib:
    return native.load(double=True)


@pytest.fixture
def drive4() -> native.DriveParams:
    return native.default_params(4)


@pytest.fixture
def p4() -> PlantParams:
    return table1(4)


class CliRun:
    """Runs `tbm-hil` as a user would (a subprocess with the repository's Python)."""

    def __init__(self, cwd: Path) -> None:
        self.cwd = cwd

    def __call__(self, *args: str, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
        env = dict(os.environ)
        env["PYTHONPATH"] = str(REPO_ROOT / "hil" / "src") + os.pathsep + env.get("PYTHONPATH", "")
        return subprocess.run([sys.executable, "-m", "tbmhil.cli", *args], cwd=self.cwd, env=env,
                              capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def cli(tmp_path: Path) -> CliRun:
    return CliRun(tmp_path)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "vm: boots a virtme-ng VM from the host (~30 s per boot)")
    config.addinivalue_line("markers", "hil: needs SocketCAN (vcan0): `make hil` runs these natively or in one VM")
    config.addinivalue_line("markers", "pil: starts qemu-system-arm with the PIL images: `make pil-test` runs these")
    config.addinivalue_line("markers", "long: a HIL test of more than 30 min in the VM: `make hil-long` runs these, "
                                       "`make hil` not")


@pytest.fixture(scope="session")
def vcan() -> str:
    """vcan0, up. HIL tests fail (never skip) where there is none: `make hil` runs them natively or in a VM."""
    from tbmhil.bus import vm
    ok, why = vm.can_support("vcan0")
    if not ok:
        pytest.fail(f"no SocketCAN here ({why}): run the HIL tests with `make hil`, which uses a VM if needed")
    return "vcan0"
