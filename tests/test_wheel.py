# SPDX-License-Identifier: Apache-2.0
"""The wheel: `pip wheel ./hil` (pip's isolated build, in the checkout), then the wheel installed
into a fresh venv outside the repository, used from a directory outside it with none of the
TBM_* overrides: `tbm-hil --version`, `tbm-hil sim`, the packaged DBC and library.

Slow (a minute or two: the C build and the runtime dependencies' install; pip's cache helps);
needs PyPI or a pip cache that has the versions of hil/constraints.txt.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import REPO_ROOT
from tbmhil import __version__
from tbmhil.control import native

HIL = REPO_ROOT / "hil"
CONSTRAINTS = HIL / "constraints.txt"
OVERRIDES = ("TBM_LIB", "TBM_LIB_DOUBLE", "TBM_DBC", "TBM_AGENT", "PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in OVERRIDES}
    env.update(extra)
    return env


def _run(argv: list[str], cwd: Path, timeout: float, env: dict[str, str] | None = None) -> str:
    r = subprocess.run(argv, cwd=cwd, env=env or _env(), capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(argv)} exited {r.returncode}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r.stdout


def _git_status() -> str | None:
    if shutil.which("git") is None or not (REPO_ROOT / ".git").exists():
        return None
    return subprocess.run(["git", "status", "--porcelain", "--ignored", "--untracked-files=all", "--", "hil"],
                          cwd=REPO_ROOT, capture_output=True, text=True, check=True).stdout


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`pip wheel --no-deps ./hil`, as a user would, with the build backend pinned by the constraints."""
    out = tmp_path_factory.mktemp("wheelhouse")
    before = _git_status()
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--disable-pip-version-check", "-q", "-w", str(out),
          str(HIL)], cwd=out, timeout=900, env=_env(PIP_CONSTRAINT=str(CONSTRAINTS)))
    # the in-tree build leaves nothing behind in hil/ (no build directory, no egg-info, no copied files)
    assert _git_status() == before
    wheels = list(out.glob("tbmhil-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_the_wheel_carries_the_library_the_dbc_and_the_profile(wheel: Path) -> None:
    assert wheel.name == f"tbmhil-{__version__}-py3-none-linux_{os.uname().machine}.whl"
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        dbc = z.read("tbmhil/_data/tbm.dbc")
        vcan_up = z.read("tbmhil/_data/vcan_up.sh")
        profile = z.read("tbmhil/simulation/profiles/set1.csv")
        schema = z.read("tbmhil/schemas/summary.schema.json")
        meta = z.read(f"tbmhil-{__version__}.dist-info/METADATA").decode()
    for f in ("tbmhil/_lib/libtbm.so", "tbmhil/_lib/libtbm_double.so", "tbmhil/_lib/tbm-agent", "tbmhil/py.typed",
              "tbmhil/cli/__main__.py", "tbmhil/bus/harness.py"):
        assert f in names, f
    assert dbc == (REPO_ROOT / "firmware" / "proto" / "tbm.dbc").read_bytes()
    assert vcan_up == (REPO_ROOT / "tools" / "vcan_up.sh").read_bytes()
    assert profile == (HIL / "src" / "tbmhil" / "simulation" / "profiles" / "set1.csv").read_bytes()
    assert schema == (HIL / "src" / "tbmhil" / "schemas" / "summary.schema.json").read_bytes()
    assert not any(n.startswith(("tests/", "firmware/", "tools/")) or "__pycache__" in n for n in names)
    # the licence, as PEP 639 metadata, and its text
    assert "License-Expression: Apache-2.0" in meta.splitlines(), meta[:2000]
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names), sorted(names)
    requires = [ln.split(":", 1)[1].strip() for ln in meta.splitlines() if ln.startswith("Requires-Dist:")]
    runtime = [r for r in requires if "extra ==" not in r]
    # ranges, not pins; test/dev/vm tools only as extras
    assert runtime and all("==" not in r for r in runtime), runtime
    for tool in ("pytest", "virtme-ng", "ruff", "mypy", "scipy"):
        assert not any(r.startswith(tool) for r in runtime), (tool, runtime)
        assert any(r.startswith(tool) for r in requires), (tool, requires)


@pytest.fixture(scope="module")
def fresh(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A new venv outside the repository with the wheel installed (dependencies at the constraints'
    versions, so that pip's cache serves them); returns its bin/."""
    root = tmp_path_factory.mktemp("fresh")
    assert REPO_ROOT not in root.parents
    _run([sys.executable, "-m", "venv", str(root / "venv")], cwd=root, timeout=300)
    py = root / "venv" / "bin" / "python"
    _run([str(py), "-m", "pip", "install", "--disable-pip-version-check", "-q", "-c", str(CONSTRAINTS), str(wheel)],
         cwd=root, timeout=900)
    return root / "venv" / "bin"


@pytest.fixture
def outside(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("elsewhere")
    assert REPO_ROOT not in d.parents
    return d


def test_version_outside_the_repository(fresh: Path, outside: Path) -> None:
    out = _run([str(fresh / "tbm-hil"), "--version"], cwd=outside, timeout=120)
    lines = out.splitlines()
    assert lines[0] == f"tbm-hil {__version__}"
    site = fresh.parent / "lib"
    lib = Path(lines[1].rsplit(", ", 1)[1])
    assert site in lib.parents and lib.name == "libtbm.so", lines
    assert lines[1].startswith(f"C library: version {native.load().limits['version']} (float)")


def test_sim_outside_the_repository(fresh: Path, outside: Path) -> None:
    _run([str(fresh / "tbm-hil"), "sim", "--duration", "1", "--quiet", "--summary", "s.json"], cwd=outside,
         timeout=600)
    s = json.loads((outside / "s.json").read_text())
    assert s["steps"] == 100 and s["scenario"] == "set3" and s["constraint_violations"] == 0
    assert s["precision"] == "float"
    # outside a git checkout the summary says so, and the run does not fail
    assert s["schema_version"] == 1 and s["tool"] == {"name": "tbmhil", "version": __version__, "git_commit": None}
    # set1 reads the packaged profile
    _run([str(fresh / "tbm-hil"), "sim", "--scenario", "set1", "--duration", "0.5", "--double", "--quiet",
          "--summary", "s1.json"], cwd=outside, timeout=600)
    s1 = json.loads((outside / "s1.json").read_text())
    assert s1["steps"] == 50 and s1["precision"] == "double"


def test_packaged_files_are_the_ones_used(fresh: Path, outside: Path) -> None:
    """The installed package finds its own library builds, DBC and agent, and the libraries were built
    with the same compile-time limits as the Makefile's (HOST_DEFS)."""
    code = ("import json; from tbmhil import _resources as r; from tbmhil.control import native; "
            "from tbmhil.bus import protocol; "
            "print(json.dumps({'float': native.load().limits, 'double': native.load(True).limits, "
            "'paths': [str(r.library_path()), str(r.library_path(True)), str(protocol.dbc_path()), "
            "str(r.agent_path()), str(r.vcan_up_path())], 'messages': len(protocol.database().messages), "
            "'checkout': r.checkout_root() is not None}))")
    got = json.loads(_run([str(fresh / "python"), "-c", code], cwd=outside, timeout=120))
    site = fresh.parent / "lib"
    for p in got["paths"]:
        assert site in Path(p).parents, p
    assert not got["checkout"]
    assert got["messages"] == len(__import__("tbmhil.bus.protocol", fromlist=["database"]).database().messages)
    assert got["float"] == native.load().limits
    assert got["double"] == native.load(double=True).limits
