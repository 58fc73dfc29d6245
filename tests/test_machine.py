# SPDX-License-Identifier: Apache-2.0
"""One machine file drives `tbm-hil sim|run --machine`, `tbm-agent --machine` and the cache generator
(hil/src/tbmhil/control/machine.py; the daemon's own TOML reader firmware/app/tbm-agent/
tbm_agentd_machine.c): all of them build the same controller, i.e. the same tbm_agent_config_hash,
for the shipped machines and for a file that sets every kind of key. An option that differs from
the file is an error in both programs, and the daemon names the file's line of a bad key."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tbmhil.bus.agents import AgentSpec, agent_argv, partition
from tbmhil.cli import main as tbm_hil
from tbmhil.cli.common import sim_config
from tbmhil.control import machine

REPO = Path(__file__).resolve().parents[1]
AGENT = Path(os.environ.get("TBM_AGENT", REPO / "build" / "host" / "bin" / "tbm-agent"))
MACHINES = sorted((REPO / "firmware" / "machines").glob("*.toml"))

#: every kind of key: drive, all motors, one motor, a non-contiguous partition over several lines,
#: FD, a mode other than the default, settings of each type (float, list by its alias, bool), '_'
RICH = """\
# a machine that sets every kind of key
[machine]
name = "six motors, three agents"
motors = 6
Ts_s = 0.02            # s

[drive]
J_m = 1.5e5

[motor]
k_t = 2.1e8

[[motors]]
index = 3
T_max_Nm = 1_400

[partition]
agents = 3
agent_of_motor = [
  1, 2, 3,   # first ring
  1, 2, 3,
]

[bus]
kind = "fd"
bitrate = 1_000_000

[controller]
coordination = "parallel"
iterations = 4
r_du = 3.5
blocks = [1, 2, 4, 8, 16, 32, 48, 64, 64, 61]
qp_online = true
"""


def agent(*args: str) -> subprocess.CompletedProcess[str]:
    if not AGENT.exists():
        pytest.fail(f"{AGENT} is missing: build it with `make`")
    return subprocess.run([str(AGENT), *args], capture_output=True, text=True, timeout=120)


def daemon_hash(path: Path, agent_id: int, *extra: str) -> int:
    r = agent("--machine", str(path), "--id", str(agent_id), "--print-config", *extra)
    assert r.returncode == 0, r.stderr
    m = re.search(r"^# config_hash = 0x([0-9A-F]{8})", r.stdout, re.M)
    assert m, r.stdout
    return int(m.group(1), 16)


def sim_hash(path: Path, tmp_path: Path, *extra: str) -> dict:
    out = tmp_path / "summary.json"
    rc = tbm_hil(["sim", "--machine", str(path), "--scenario", "set2", "--duration", "0.05", "--quiet",
                  "--summary", str(out), *extra])
    assert rc == 0
    return json.loads(out.read_text())


@pytest.fixture
def rich(tmp_path: Path) -> Path:
    p = tmp_path / "rich.toml"
    p.write_text(RICH)
    return p


@pytest.mark.parametrize("path", MACHINES + [None], ids=[p.name for p in MACHINES] + ["rich"])
def test_sim_daemon_and_generator_agree_on_the_config_hash(path: Path | None, rich: Path, tmp_path: Path) -> None:
    path = path or rich
    m = machine.load(path)
    want = m.config_hash()
    # The 32-motor machine: a sim builds its 16 agents in about 40 s here, and each daemon 2 s; the
    # generator's hash (the same machine.py values the sim uses) and the first and last agent suffice.
    big = m.agents > 4
    if not big:
        summary = sim_hash(path, tmp_path)
        assert int(summary["config_hash"], 16) == want
        assert summary["agents"] == m.agents and summary["motors"] == m.motors
    for i in ((1, m.agents) if big else range(1, m.agents + 1)):
        assert daemon_hash(path, i) == want, f"agent {i}"


def test_the_rich_file_is_not_the_defaults(rich: Path) -> None:
    """The test above could pass by everyone ignoring the file: the file's keys change the hash."""
    m = machine.load(rich)
    assert m.agent_of_motor == [0, 1, 2, 0, 1, 2] and m.coordination == "parallel" and m.bus_kind == "fd"
    assert m.drive.plant.J_m == 1.5e5 and m.drive.T_max_Nm[2] == 1400.0 and m.drive.T_max_Nm[0] != 1400.0
    plain = rich.with_name("plain.toml")
    plain.write_text("[machine]\nmotors = 6\nTs_s = 0.02\n[partition]\nagents = 3\n"
                     "[controller]\ncoordination = \"parallel\"\niterations = 4\n")
    assert daemon_hash(plain, 1) != daemon_hash(rich, 1)
    r = agent("--machine", str(rich), "--id", "2", "--print-config")
    cfg = dict(line.split(" = ", 1) for line in r.stdout.splitlines() if " = " in line and not line.startswith("#"))
    assert (cfg["motors"], cfg["fd"], cfg["mode"], cfg["iterations"], cfg["Ts_s"], cfg["r_du"], cfg["qp_online"]) == \
        ("2,5", "yes", "parallel", "4", "0.02", "3.5", "1")


def test_run_passes_the_machine_to_its_agents(rich: Path) -> None:
    """`tbm-hil run --machine` starts each agent with the file and the options it derived from it; the
    daemon accepts them (none conflicts) and builds the rig's controller."""
    from tbmhil.bus.harness import LOCKSTEP_AGENT_TIMEOUT_MS, LOCKSTEP_SYNC_PERIOD_MS
    from tbmhil.cli import build_parser
    args = build_parser().parse_args(["run", "--machine", str(rich)])
    cfg = sim_config(args)
    owners = partition(cfg.motors, cfg.agents, cfg.coordination, cfg.partition)
    want = machine.load(rich).config_hash()
    for i, own in enumerate(owners, start=1):
        argv = agent_argv(AGENT, AgentSpec(i, tuple(m + 1 for m in own)), iface="vcan0", fd=cfg.fd, agents=cfg.agents,
                          n_motors=cfg.motors, coordination=cfg.coordination, iterations=cfg.iterations,
                          meas_timeout_ms=LOCKSTEP_AGENT_TIMEOUT_MS, step_timeout_ms=LOCKSTEP_AGENT_TIMEOUT_MS,
                          ready_file=None, Ts_s=cfg.Ts_s, controller=cfg.controller, partition=cfg.partition,
                          machine=cfg.machine, sync_period_ms=LOCKSTEP_SYNC_PERIOD_MS)
        assert "--machine" in argv
        assert daemon_hash(rich, i, *argv[1:]) == want


@pytest.mark.parametrize("extra,expected", [
    (["--motors", "4"], "--motors 4 conflicts with the machine file"),
    (["--agents", "2"], "--agents 2 conflicts"),
    (["--coordination", "sequential"], "--coordination sequential conflicts"),
    (["--iterations", "3"], "--iterations 3 conflicts"),
    (["--Ts", "0.01"], "--Ts 0.01 conflicts"),
    (["--set", "r_du=4"], "--set r_du=4.0 conflicts"),
    (["--set", "horizon=400"], "--set horizon=400 conflicts"),
])
def test_sim_refuses_an_option_that_differs_from_the_file(rich: Path, extra: list[str], expected: str,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert tbm_hil(["sim", "--machine", str(rich), "--duration", "0.05", "--quiet", *extra]) == 2
    assert expected in capsys.readouterr().err


def test_sim_accepts_the_files_own_values(rich: Path, tmp_path: Path) -> None:
    s = sim_hash(rich, tmp_path, "--motors", "6", "--agents", "3", "--fd", "--Ts", "0.02", "--iterations", "4",
                 "--set", "r_du=3.5", "--coordination", "parallel")
    assert int(s["config_hash"], 16) == machine.load(rich).config_hash()


def test_sim_classic_file_refuses_fd(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert tbm_hil(["sim", "--machine", str(REPO / "firmware/machines/n4_m2.toml"), "--fd", "--quiet"]) == 2
    assert "--fd conflicts" in capsys.readouterr().err


def test_sim_bad_machine_file_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[machine]\nmotors = 4\n[controller]\nhorizon_x = 3\n")
    assert tbm_hil(["sim", "--machine", str(p), "--quiet"]) == 2
    assert "bad.toml" in capsys.readouterr().err


@pytest.mark.parametrize("extra,expected", [
    (["--agents", "2"], "--agents: 2 conflicts with the machine file"),
    (["--n-motors", "4"], "--n-motors: 4 conflicts"),
    (["--mode", "sequential"], "--mode: sequential conflicts"),
    (["--partition", "1,1,2,2,3,3"], "--partition: 1,1,2,2,3,3 conflicts"),
    (["--no-fd"], "(kind = fd)"),
    (["--iterations", "3"], "--iterations: 3 conflicts"),
    (["--set", "r_du=4"], "--set r_du: 4 conflicts with the machine file"),
    (["--set", "Ts_s=0.01"], "--set Ts_s: 0.01 conflicts"),
    (["--motors", "1,2"], "does not match the partition 1,2,3,1,2,3"),
])
def test_daemon_refuses_an_option_that_differs_from_the_file(rich: Path, extra: list[str], expected: str) -> None:
    r = agent("--machine", str(rich), "--id", "1", "--print-config", *extra)
    assert r.returncode == 2 and expected in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_daemon_config_file_may_not_contradict_the_machine(rich: Path, tmp_path: Path) -> None:
    conf = tmp_path / "agent.conf"
    conf.write_text("verbose = yes\nhorizon = 200\n")
    r = agent("--machine", str(rich), "--id", "1", "--config", str(conf), "--print-config")
    assert r.returncode == 2 and f"{conf}:2: horizon: 200 conflicts" in r.stderr, r.stderr
    conf.write_text("verbose = yes\nhorizon = 300\n")
    assert daemon_hash(rich, 1, "--config", str(conf)) == machine.load(rich).config_hash()


@pytest.mark.parametrize("text,line,expected", [
    ("[machine]\nmotors = 4\nfoo = 1\n", 3, "unknown key 'foo' in [machine]"),
    ("[machine]\nmotors = 4\n[engine]\n", 3, "unknown table [engine]"),
    ("[machine]\nmotors = 4\nmotors = 5\n", 3, "motors defined twice in [machine] (first on line 2)"),
    ("[machine]\nmotors = 4\n[machine]\n", 3, "table [machine] defined twice"),
    ("motors = 4\n", 1, "outside a table"),
    ("[machine]\nmotors = 4.5\n", 2, "must be an integer"),
    ("[machine]\nmotors = 4\nTs_s = \"fast\"\n", 3, "must be a number"),
    ("[machine]\nmotors = 4\n[controller]\nhorizon_x = 3\n", 4, "not a controller setting"),
    ("[machine]\nmotors = 4\n[controller]\nr_du = -1\n", 4, "r_du: -1 is out of range"),
    ("[machine]\nmotors = 4\n[controller]\ncoordination = \"jacobi\"\n", 4, "unknown mode"),
    ("[machine]\nmotors = 4\n[partition]\nagent_of_motor = [1, 2]\n", 4, "needs 4 integers"),
    ("[machine]\nmotors = 4\n[partition]\nagent_of_motor = [1, 2,\n 1, 2\n", 4, "not closed"),
    ("[machine]\nmotors = 4\n[bus]\nkind = \"flexray\"\n", 4, "kind must be one of classic, fd"),
    ("[machine]\nmotors = 4\n[motor]\nk_tt = 1\n", 4, "unknown key 'k_tt' in [motor]"),
    ("[machine]\nmotors = 4\n[[motors]]\nindex = 9\n", 4, "index must be an integer within 1..4"),
    ("[machine]\nmotors = 4\nname = \"a\\\"b\"\n", 3, "escapes are not supported"),
    ("[machine]\nmotors = 4\nnot a key\n", 3, "expected 'key = value'"),
])
def test_daemon_bad_machine_file_names_the_line(tmp_path: Path, text: str, line: int, expected: str) -> None:
    p = tmp_path / "m.toml"
    p.write_text(text)
    r = agent("--machine", str(p), "--id", "1", "--print-config")
    assert r.returncode == 2, r.stderr
    assert f"tbm-agent: {p}:{line}: " in r.stderr and expected in r.stderr, r.stderr
    # machine.py refuses the same files (its messages differ; both stop before anything is built)
    if "escapes" not in expected:   # TOML allows escapes; the daemon's subset does not
        with pytest.raises(machine.MachineError):
            machine.load(p)


def test_daemon_machine_without_motors_or_params_out_of_range(tmp_path: Path) -> None:
    p = tmp_path / "m.toml"
    p.write_text("[machine]\nname = \"x\"\n")
    r = agent("--machine", str(p), "--id", "1", "--print-config")
    assert r.returncode == 2 and "[machine] motors is required" in r.stderr
    p.write_text("[machine]\nmotors = 4\n[motor]\nk_t = -1\n")
    r = agent("--machine", str(p), "--id", "1", "--print-config")
    assert r.returncode == 2 and "rejected by the library" in r.stderr
    r = agent("--machine", str(tmp_path / "none.toml"), "--id", "1", "--print-config")
    assert r.returncode == 2 and "cannot read the machine file" in r.stderr


def test_rated_torque_per_motor(tmp_path: Path) -> None:
    """[motor] / [[motors]] T_N_Nm: the trip rule's rated torque, per motor, in both readers; not part
    of the configuration hash (each node checks only its own motors); T_N below T_max is refused by
    the daemon's node (tbm_bus_set_rated), a non-positive one by machine.py as well."""
    p = tmp_path / "m.toml"
    p.write_text("[machine]\nmotors = 4\n[motor]\nT_N_Nm = 1800\n[[motors]]\nindex = 3\nT_N_Nm = 1600\n")
    m = machine.load(p)
    assert m.drive.T_N_Nm is not None and list(m.drive.T_N_Nm) == [1800.0, 1800.0, 1600.0, 1800.0]
    assert machine.load(MACHINES[0]).drive.T_N_Nm is None
    assert daemon_hash(p, 2) == m.config_hash()
    p.write_text("[machine]\nmotors = 4\n[[motors]]\nindex = 2\nT_N_Nm = 1400\n")
    r = agent("--machine", str(p), "--id", "1", "--print-config")
    assert r.returncode == 2 and "motor 2: T_N_Nm = 1400 N m" in r.stderr and "T_max = 1500" in r.stderr, r.stderr
    assert agent("--machine", str(p), "--id", "2", "--print-config").returncode == 0   # not agent 2's motor
    p.write_text("[machine]\nmotors = 4\n[motor]\nT_N_Nm = -5\n")
    with pytest.raises(machine.MachineError, match="T_N_Nm"):
        machine.load(p)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__]))
