# SPDX-License-Identifier: Apache-2.0
"""The summary JSON against its JSON Schema (hil/src/tbmhil/schemas/summary.schema.json): real summaries of
`tbm-hil sim` and `tbm-hil run --loopback` as the commands write them, the provenance fields (schema
version, tool version, git commit) and the schema's teeth (a broken summary is rejected)."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from conftest import REPO_ROOT
from tbmhil import __version__
from tbmhil._resources import git_commit
from tbmhil.control import native
from tbmhil.output import trace as tr

SCHEMA_PATH = REPO_ROOT / "hil" / "src" / "tbmhil" / "schemas" / "summary.schema.json"


@pytest.fixture(scope="module")
def validator() -> jsonschema.protocols.Validator:
    schema = json.loads(SCHEMA_PATH.read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)          # the schema itself is valid Draft 2020-12
    return cls(schema)


def _errors(validator: Any, summary: dict[str, Any]) -> list[str]:
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in validator.iter_errors(summary)]


RUNS = {
    "sim": ["sim", "--duration", "0.5"],
    "sim-openloop": ["sim", "--scenario", "openloop", "--duration", "0.3"],
    "sim-fault": ["sim", "--duration", "0.5", "--fault", "drive-fail:1@0.2"],
    "run-loopback": ["run", "--loopback", "--timing", "realtime", "--duration", "0.3", "--fd"],
    "run-loopback-realtime-faults": ["run", "--loopback", "--duration", "0.3", "--fault", "drop:0.05",
                                     "--log", "r.asc"],
}


@pytest.fixture(scope="module")
def summaries(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    from conftest import CliRun
    out: dict[str, dict[str, Any]] = {}
    for name, argv in RUNS.items():
        d = tmp_path_factory.mktemp(name)
        r = CliRun(d)(*argv, "--quiet", "--summary", "s.json", timeout=600)
        assert r.returncode == 0, (name, r.stderr[-2000:])
        out[name] = json.loads((d / "s.json").read_text())
    return out


@pytest.mark.parametrize("name", list(RUNS))
def test_real_summaries_validate(validator: Any, summaries: dict[str, dict[str, Any]], name: str) -> None:
    s = summaries[name]
    assert _errors(validator, s) == []
    assert s["schema_version"] == tr.SUMMARY_SCHEMA_VERSION == 1
    assert s["tool"] == {"name": "tbmhil", "version": __version__, "git_commit": git_commit()}


def test_bus_fields_are_checked_where_present(validator: Any, summaries: dict[str, dict[str, Any]]) -> None:
    s = summaries["run-loopback-realtime-faults"]
    assert s["timing"] == "realtime" and s["can_logs"][0]["format"] == ".asc"
    assert s["can_logs"][0]["frames"] == s["frames_tx"] + s["frames_rx"]
    for key, bad in (("can_logs", [{"path": "x", "format": ".pcap", "frames": 1}]), ("timing", "fast"),
                     ("deadline_misses", -1), ("round_trip_us", {"p50": "1"}), ("frames_tx", 1.5)):
        broken = copy.deepcopy(s)
        broken[key] = bad
        assert _errors(validator, broken), key


def test_schema_rejects_broken_summaries(validator: Any, summaries: dict[str, dict[str, Any]]) -> None:
    s = summaries["sim"]
    for key in ("schema_version", "tool", "steps", "rmse_omega_m", "solve_time_us"):
        broken = copy.deepcopy(s)
        del broken[key]
        assert any(key in e for e in _errors(validator, broken)), key
    for path, bad in ((("schema_version",), 2), (("tool", "git_commit"), "HEAD"), (("tool", "version"), 3),
                      (("coordination",), "ring"), (("omega_p_final",), []), (("precision",), "half"),
                      (("trips",), [{"motor": 1}]), (("solve_time_us", "p99"), None)):
        broken = copy.deepcopy(s)
        node = broken
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = bad
        assert _errors(validator, broken), path
    # a diverged run's NaN still validates as a number, as Python's json writes and reads it
    nan = copy.deepcopy(s)
    nan["rmse_omega_m"] = float("nan")
    assert _errors(validator, nan) == []


def test_schema_coordinations_are_the_librarys() -> None:
    schema = json.loads(SCHEMA_PATH.read_text())
    assert schema["properties"]["coordination"]["enum"] == ["none", *native.COORDINATIONS]


def test_summary_schema_path_is_the_packaged_file() -> None:
    assert tr.summary_schema_path() == SCHEMA_PATH


def _repo(tmp_path: Path) -> Path:
    """A directory that looks like the checkout (what checkout_root() requires does not matter here)."""
    root = tmp_path / "repo"
    root.mkdir()
    return root


SHA = "0123456789abcdef0123456789abcdef01234567"


def test_git_commit_reads_head_ref_packed_refs_and_worktrees(tmp_path: Path) -> None:
    root = _repo(tmp_path)
    assert git_commit(root) is None                               # no .git: not a checkout, no error
    g = root / ".git"
    (g / "refs" / "heads").mkdir(parents=True)
    (g / "HEAD").write_text("ref: refs/heads/main\n")
    assert git_commit(root) is None                               # an unborn branch
    (g / "packed-refs").write_text(f"# pack-refs with: peeled\n{SHA} refs/heads/main\n^{'f' * 40}\n")
    assert git_commit(root) == SHA
    other = SHA[::-1]
    (g / "refs" / "heads" / "main").write_text(other + "\n")     # a loose ref wins over the packed one
    assert git_commit(root) == other
    (g / "HEAD").write_text(SHA + "\n")                           # detached
    assert git_commit(root) == SHA
    (g / "HEAD").write_text("garbage\n")
    assert git_commit(root) is None
    # a worktree: .git is a file naming its git directory, whose commondir holds the refs
    wt = tmp_path / "wt"
    wt.mkdir()
    wdir = g / "worktrees" / "wt"
    wdir.mkdir(parents=True)
    (wdir / "HEAD").write_text("ref: refs/heads/feature\n")
    (wdir / "commondir").write_text("../..\n")
    (g / "refs" / "heads" / "feature").write_text(SHA + "\n")
    (wt / ".git").write_text(f"gitdir: {wdir}\n")
    assert git_commit(wt) == SHA
    (wt / ".git").write_text("not a gitdir line\n")
    assert git_commit(wt) is None


def test_git_commit_of_this_checkout() -> None:
    """Running from the checkout: HEAD's commit when it is a git checkout (CI's fresh clone is one), else None."""
    c = git_commit()
    if (REPO_ROOT / ".git").exists():
        assert c is not None and len(c) in (40, 64)
    else:
        assert c is None
