# SPDX-License-Identifier: Apache-2.0
"""The agent daemon build/host/bin/tbm-agent as a user runs it: options, config file, exit codes.

Everything except the tests marked ``hil`` runs on any machine: configuration errors are found
before the CAN interface is opened, and ``--print-config`` resolves the configuration without
opening it. Where the kernel has no SocketCAN (``socket(AF_CAN)`` fails with EAFNOSUPPORT) the
daemon must exit 3 with that reason; the tests ask Python's socket module what this kernel does.

The ``hil`` tests need a real CAN interface (vcan0 up): they are skipped elsewhere; run them in
the VM, e.g. ``.venv/bin/python -m tbmhil.bus.vm -- .venv/bin/python -m pytest -m hil tests/test_agent_cli.py``.
Environment: TBM_AGENT overrides the daemon's path, TBM_LIB the library's (the Makefile sets it).
"""

from __future__ import annotations

import errno
import os
import signal
import socket
import struct
import subprocess
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
AGENT = Path(os.environ.get("TBM_AGENT", REPO_ROOT / "build" / "host" / "bin" / "tbm-agent"))
VCAN = "vcan0"

EXIT_CLEAN, EXIT_SYSTEM, EXIT_CONFIG, EXIT_CAN_OPEN, EXIT_CAN_IO, EXIT_LIBRARY = 0, 1, 2, 3, 4, 5

BASE = ["--id", "1", "--motors", "1,2", "--bus", VCAN]


def run(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    if not AGENT.exists():
        pytest.fail(f"{AGENT} is missing: build it with `make`")
    return subprocess.run([str(AGENT), *args], capture_output=True, text=True, timeout=timeout)


def one_line_error(r: subprocess.CompletedProcess[str]) -> str:
    """The daemon's message: exactly one line on stderr, prefixed with the program name."""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("tbm-agent: "), r.stderr
    return lines[0]


def af_can_error() -> int | None:
    """None if this kernel can create a raw CAN socket, else the errno (EAFNOSUPPORT, ...)."""
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as e:
        return e.errno
    s.close()
    return None


def parse_config(text: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            key, value = line.split("=", 1)
            out[key.strip()] = value.strip()
    return out


# ---- help, version, configuration ------------------------------------------------------------


def test_help_lists_options_and_exit_codes() -> None:
    r = run("--help")
    assert r.returncode == EXIT_CLEAN, r.stderr
    assert r.stdout.startswith("usage: tbm-agent")
    for opt in ("--id", "--motors", "--bus", "--fd", "--config", "--agents", "--n-motors", "--mode",
                "--iterations", "--partition", "--meas-timeout-ms", "--step-timeout-ms", "--set",
                "--verbose", "--ready-file", "--print-config", "--version"):
        assert opt in r.stdout, opt
    for setting in ("horizon", "r_du", "w_share", "w_sync", "terminal_cost", "qp_iterations",
                    "qp_accuracy", "conv_tol_Nm", "Ts_s"):
        assert setting in r.stdout, setting
    assert "exit codes" in r.stdout
    assert r.stderr == ""


def test_version() -> None:
    r = run("--version")
    assert r.returncode == EXIT_CLEAN
    assert r.stdout.startswith("tbm-agent ") and "libtbm" in r.stdout


def test_print_config_defaults() -> None:
    r = run(*BASE, "--print-config")
    assert r.returncode == EXIT_CLEAN, r.stderr
    c = parse_config(r.stdout)
    assert c["id"] == "1" and c["motors"] == "1,2" and c["bus"] == VCAN
    assert c["agents"] == "2" and c["n_motors"] == "4" and c["mode"] == "sequential"
    assert c["partition"] == "1,1,2,2" and c["fd"] == "no"


def test_horizon_alone_sets_its_default_blocks() -> None:
    # the library's rule (tbm_settings_default_blocks): the default blocks while they fit, the
    # remainder 37 >= 32 / 2 a block of its own
    r = run(*BASE, "--set", "horizon=100", "--print-config")
    assert r.returncode == EXIT_CLEAN, r.stderr
    c = parse_config(r.stdout)
    assert c["horizon"] == "100" and c["block_len"] == "1,2,4,8,16,32,37"


def test_config_file_then_command_line_wins(tmp_path: Path) -> None:
    cfg = tmp_path / "agent.conf"
    cfg.write_text("# a controller of 6 motors\n"
                   "agents = 3\n"
                   "partition = 1,1,2,2,3,3   # owners\n"
                   "mode = parallel\n"
                   "horizon = 200\n"
                   "block_len = 1,2,4,8,16,32\n"
                   "r_du = 5\n"
                   "fd = yes\n"
                   "\n"
                   "iterations = 4\n")
    r = run("--config", str(cfg), "--id", "2", "--motors", "3,4", "--bus", VCAN,
            "--set", "horizon=150", "--iterations", "6", "--step-timeout-ms", "35", "--sync-period-ms", "1000",
            "--print-config")
    assert r.returncode == EXIT_CLEAN, r.stderr
    c = parse_config(r.stdout)
    assert c["agents"] == "3" and c["n_motors"] == "6" and c["partition"] == "1,1,2,2,3,3"
    assert c["mode"] == "parallel" and c["fd"] == "yes" and c["motors"] == "3,4"
    assert c["horizon"] == "150"          # command line over config
    assert c["iterations"] == "6"
    assert c["r_du"] == "5" and c["block_len"] == "1,2,4,8,16,32"
    assert c["step_timeout_ms"] == "35"
    assert c["sync_period_ms"] == "1000" and c["meas_timeout_ms"] == "250"   # derived: P / 4
    assert c["sync_watchdog"] == "3" and c["stop_time_ms"] == "1000"
    # The printed configuration is itself a valid config file.
    again = tmp_path / "again.conf"
    again.write_text(r.stdout)
    r2 = run("--config", str(again), "--print-config")
    assert r2.returncode == EXIT_CLEAN, r2.stderr
    assert parse_config(r2.stdout) == c


def test_partition_and_centralized() -> None:
    r = run("--id", "1", "--motors", "2,3", "--bus", VCAN, "--partition", "2,1,1,2", "--print-config")
    assert r.returncode == EXIT_CLEAN, r.stderr
    assert parse_config(r.stdout)["motors"] == "2,3"
    r = run("--id", "1", "--motors", "1,2,3,4", "--bus", VCAN, "--mode", "centralized", "--print-config")
    assert r.returncode == EXIT_CLEAN, r.stderr
    c = parse_config(r.stdout)
    assert c["agents"] == "1" and c["partition"] == "1,1,1,1"


BAD_OPTIONS: list[tuple[list[str], str]] = [
    (["--bogus"], "unknown option '--bogus'"),
    ([*BASE, "stray"], "unexpected argument 'stray'"),
    (["--id", "0", "--motors", "1,2", "--bus", VCAN], "1-based"),
    (["--id", "3", "--motors", "1,2", "--bus", VCAN], "there are 2 agents"),
    (["--id", "5", "--motors", "4", "--bus", VCAN, "--agents", "4"], "there are 4 agents"),
    (["--id", "1", "--motors", "1,3", "--bus", VCAN], "does not match the partition"),
    (["--id", "2", "--motors", "1,2", "--bus", VCAN], "agent 2 owns motors 3,4"),
    (["--id", "1", "--motors", "1", "--bus", VCAN, "--n-motors", "4", "--partition", "1,2,2"],
     "--partition has 3 entries but there are 4 motors"),
    (["--id", "1", "--motors", "1,2", "--bus", VCAN, "--partition", "1,1,3,3"], "there are 2 agents"),
    ([*BASE, "--set", "no_such_key=1"], "unknown setting 'no_such_key'"),
    ([*BASE, "--set", "horizon"], "expected KEY=VALUE"),
    ([*BASE, "--set", "horizon=abc"], "not an integer: 'abc'"),
    ([*BASE, "--set", "r_du=1e999"], "not a number"),
    ([*BASE, "--set", "r_du=-1"], "out of range"),
    ([*BASE, "--agents", "two"], "--agents: not an integer: 'two'"),
    ([*BASE, "--meas-timeout-ms", "fast"], "--meas-timeout-ms: not a number: 'fast'"),
    ([*BASE, "--iterations", "16"], "out of range"),
    ([*BASE, "--mode", "anarchic"], "unknown mode 'anarchic'"),
    ([*BASE, "--mode", "centralized"], "does not match the partition"),
    ([*BASE, "--mode", "centralized", "--agents", "2"], "centralized runs one agent"),
    ([*BASE, "--set", "block_len=1,2,4,8,16,32,64", "--set", "horizon=100"], "more than the horizon 100"),
    ([*BASE, "--fd=1"], "takes no value"),
    (["--id", "1", "--motors", "1,2"], "missing --bus"),
    (["--id", "1", "--bus", VCAN], "missing --motors"),
    (["--motors", "1,2", "--bus", VCAN], "missing --id"),
    ([*BASE, "--iterations"], "needs a value"),
    (["--id", "1", "--motors", "1,2", "--bus", "a_very_long_interface_name"], "interface name"),
    (["--id", "1", "--motors", "2,1", "--bus", VCAN], "ascending order (motor 1 after motor 2)"),
]


@pytest.mark.parametrize("args,expected", BAD_OPTIONS, ids=[" ".join(a) for a, _ in BAD_OPTIONS])
def test_bad_options_exit_2(args: list[str], expected: str) -> None:
    r = run(*args)
    assert r.returncode == EXIT_CONFIG, (r.returncode, r.stderr)
    assert expected in one_line_error(r)
    assert r.stdout == ""


def test_unreadable_config_file(tmp_path: Path) -> None:
    r = run(*BASE, "--config", str(tmp_path / "missing.conf"))
    assert r.returncode == EXIT_CONFIG
    line = one_line_error(r)
    assert "missing.conf" in line and os.strerror(errno.ENOENT) in line


@pytest.mark.parametrize("kind", ["fifo", "directory", "device"])
def test_config_that_is_not_a_regular_file(tmp_path: Path, kind: str) -> None:
    """A FIFO (no writer: opening it would block for ever), a directory or a device is refused at
    once with one line (the timeout of run() turns a hang into a failure)."""
    path = tmp_path / "cfg"
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    else:
        path = Path("/dev/null")
    r = run(*BASE, "--config", str(path), timeout=20.0)
    assert r.returncode == EXIT_CONFIG, r.stderr
    assert "is not a regular file" in one_line_error(r)


@pytest.mark.parametrize("text,lineno,expected", [
    ("agents = 2\n# fine\nhorizon 300\n", 3, "expected 'key = value'"),
    ("\n\nno_such_key = 1\n", 3, "unknown key 'no_such_key'"),
    ("agents = 2\nhorizon = 1.5\n", 2, "horizon: not an integer: '1.5'"),
    ("= 4\n", 1, "no key"),
    ("fd = maybe\n", 1, "expected yes/no"),
    ("config = other.conf\n", 1, "unknown key 'config'"),
])
def test_bad_config_line_names_its_line(tmp_path: Path, text: str, lineno: int, expected: str) -> None:
    cfg = tmp_path / "bad.conf"
    cfg.write_text(text)
    r = run(*BASE, "--config", str(cfg))
    assert r.returncode == EXIT_CONFIG, r.stderr
    line = one_line_error(r)
    assert f"{cfg}:{lineno}:" in line and expected in line


# ---- opening the CAN interface -----------------------------------------------------------------


def test_missing_interface_exit_3() -> None:
    """An interface that does not exist: exit 3 with the reason this kernel gives."""
    r = run("--id", "1", "--motors", "1,2", "--bus", "tbmnone0", timeout=120.0)
    assert r.returncode == EXIT_CAN_OPEN, r.stderr
    line = one_line_error(r)
    err = af_can_error()
    if err is None:
        assert os.strerror(errno.ENODEV) in line, line      # the kernel has SocketCAN: no such device
        assert "vcan_up.sh" in line
    else:
        assert os.strerror(err) in line, line


def test_no_socketcan_exit_3_with_reason() -> None:
    """Where this kernel has no AF_CAN, the daemon says so (and where to go) and exits 3."""
    err = af_can_error()
    if err is None:
        pytest.skip("this kernel has SocketCAN")
    r = run(*BASE)
    assert r.returncode == EXIT_CAN_OPEN, r.stderr
    line = one_line_error(r)
    assert os.strerror(err) in line
    if err == errno.EAFNOSUPPORT:
        assert "no SocketCAN" in line and "tools/vcan_up.sh" in line and "VM" in line


# ---- with a CAN interface (hil) ----------------------------------------------------------------

needs_vcan = pytest.mark.usefixtures("vcan")  # fails, never skips, without SocketCAN (tests/conftest.py)


def start_agent(tmp_path: Path, *args: str, name: str = "agent") -> tuple[subprocess.Popen[str], Path]:
    if not AGENT.exists():
        pytest.fail(f"{AGENT} is missing: build it with `make`")
    ready = tmp_path / f"{name}.ready"
    log = open(tmp_path / f"{name}.log", "w")
    proc = subprocess.Popen([str(AGENT), *args, "--ready-file", str(ready)], stdout=log, stderr=log, text=True)
    log.close()
    deadline = time.monotonic() + 60.0   # hang guard: agent initialisation in a software-emulated VM
    while not ready.exists():
        if proc.poll() is not None:
            pytest.fail(f"{name} exited {proc.returncode}: {(tmp_path / f'{name}.log').read_text()}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"{name}: no ready file after 60 s")
        time.sleep(0.02)
    assert int(ready.read_text()) == proc.pid
    return proc, ready


@pytest.mark.hil
@needs_vcan
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_clean_shutdown_on_signal(tmp_path: Path, sig: signal.Signals) -> None:
    proc, ready = start_agent(tmp_path, *BASE)
    proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=10.0)  # a hang guard, not a timing claim
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail(f"no exit within 10 s of {sig.name}")
    assert rc == EXIT_CLEAN, (tmp_path / "agent.log").read_text()
    assert not ready.exists()    # removed at exit


@pytest.mark.hil
@needs_vcan
def test_fd_needs_fd_interface(tmp_path: Path) -> None:
    mtu = int(Path(f"/sys/class/net/{VCAN}/mtu").read_text())
    if mtu >= 72:
        proc, _ = start_agent(tmp_path, *BASE, "--fd")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10.0) == EXIT_CLEAN
    else:
        r = run(*BASE, "--fd")
        assert r.returncode == EXIT_CAN_OPEN and "CAN FD" in one_line_error(r)


class _Supervisor:
    """The supervisor's frames of one sample (NMT start and CONFIG first, the CiA 301 SYNC, SYNC, MEAS),
    packed by the library through the binding, as raw struct can_frame bytes for a SocketCAN socket. The
    NMT start, as the harness sends it before every CONFIG: under the CANopen plan (the default) a node
    takes part only while operational (tbm_bus.h)."""

    def __init__(self, n: int, agents: int) -> None:
        from tbmhil.control import native
        self.native = native
        self.proto = native.Proto()
        settings = native.default_settings(n, agents, "sequential")
        self.config_hash = native.config_hash(native.default_params(n), settings)
        self.n = n

    def setpoint_id(self, agent: int) -> int:
        return self.proto.frame_id("setpoint", "classic", agent)

    def frames(self, sample: int, omega_p: float, omega_m: float, load: float, ref: float,
               config: bool = False) -> list[bytes]:
        nat = self.native
        raw = [nat.pack_nmt(nat.NMT_START, 0), *self.proto.pack_config(sample, self.config_hash)] if config else []
        raw.append(nat.pack_co_sync(nat.co_sync_counter(sample)))
        raw += self.proto.pack_sync(sample, reset=config)   # the first SYNC resets (a node joins at once)
        raw += self.proto.pack_meas("classic", sample, omega_m, ref, load, [omega_p] * self.n)
        return [struct.pack("=IB3x8s", f.id, len(f.data), f.data) for f in raw]


@pytest.mark.hil
@needs_vcan
def test_two_agents_answer_sync_with_setpoints(tmp_path: Path) -> None:
    """Two daemons on vcan0 (sequential, classic CAN): every SYNC + MEAS gets a SETPOINT from each."""
    sup = _Supervisor(4, 2)
    # a software-emulated VM is slow; the timeouts must fit in the SYNC period (tbm_bus.h)
    slow = ["--meas-timeout-ms", "500", "--step-timeout-ms", "500", "--sync-period-ms", "60000"]
    a1, _ = start_agent(tmp_path, *BASE, *slow, name="a1")
    a2, _ = start_agent(tmp_path, "--id", "2", "--motors", "3,4", "--bus", VCAN, *slow, name="a2")
    setpoint_ids = {sup.setpoint_id(a): a for a in (0, 1)}
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    try:
        s.bind((VCAN,))
        s.settimeout(0.05)
        got: dict[int, set[int]] = {0: set(), 1: set()}
        samples = range(1, 6)
        for k in samples:
            for frame in sup.frames(k, 20.0, 4.0, 90000.0, 4.2, config=k == samples[0]):
                s.send(frame)
            end = time.monotonic() + 5.0   # hang guard per sample
            while time.monotonic() < end and not all(k in g for g in got.values()):
                try:
                    data = s.recv(16)
                except socket.timeout:
                    continue
                can_id, length, payload = struct.unpack("=IB3x8s", data)
                if can_id in setpoint_ids and length >= 3 and payload[2] == (k & 0xFF):
                    got[setpoint_ids[can_id]].add(k)
        assert got == {0: set(samples), 1: set(samples)}, ((tmp_path / "a1.log").read_text(),
                                                          (tmp_path / "a2.log").read_text())
    finally:
        s.close()
        for p in (a1, a2):
            p.send_signal(signal.SIGTERM)
        codes = [p.wait(timeout=5.0) for p in (a1, a2)]
    assert codes == [EXIT_CLEAN, EXIT_CLEAN]


def test_timeouts_that_do_not_fit_in_the_sync_period_are_refused() -> None:
    """meas + 2 p_max step > P: the node cannot end a sample before the next SYNC (exit 2)."""
    r = run(*BASE, "--step-timeout-ms", "20", "--print-config")
    assert r.returncode == 2
    assert "the bus timeouts do not fit in the SYNC period" in r.stderr
    r = run(*BASE, "--print-config")   # derived from Ts = 10 ms, M = 2, p_max = 3
    assert r.returncode == EXIT_CLEAN, r.stderr
    c = parse_config(r.stdout)
    assert c["meas_timeout_ms"] == "2.5" and c["step_timeout_ms"] == "0.833" and c["sync_period_ms"] == "10"
    r = run(*BASE, "--sync-watchdog", "0", "--print-config")
    assert r.returncode == 2 and "--sync-watchdog" in r.stderr
