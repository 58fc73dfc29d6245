# SPDX-License-Identifier: Apache-2.0
"""`tbm-hil run` and the bus harness without CAN: options, the VM decision, the CAN log writers, the trace's
bus series, and BusController against an in-memory bus whose "agents" are the in-process controller.

The runs over vcan0 with real tbm-agent processes are in tests/hil (marked hil, `make hil`).
"""

from __future__ import annotations

import heapq
import itertools
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import can
import cantools
import numpy as np
import pytest

from tbmhil.bus import protocol, vm
from tbmhil.bus.canlog import LOG_FORMATS, CanLog, read_log
from tbmhil.bus.harness import (
    LOCKSTEP_AGENT_TIMEOUT_MS,
    LOCKSTEP_SYNC_PERIOD_MS,
    BusConfig,
    BusError,
    run_bus,
    validate_run,
)
from tbmhil.control import native
from tbmhil.output import trace as tr
from tbmhil.output.trace import summarize
from tbmhil.simulation.loop import SimConfig, run_sim

REPO_ROOT = Path(__file__).resolve().parents[1]


# ---- options ------------------------------------------------------------------------------------

BAD_RUN = [
    (["--iterations", "16"], "must be within 1..15"),
    (["--scenario", "openloop"], "no controller"),
    (["--double"], "float library"),
    (["--Ts", "0.2"], "0.001..0.1"),
    (["--set", "max_iterations=2"], "use --iterations"),
    (["--set", "Ts_s=0.02"], "use --Ts"),
    (["--set", "horizon=0"], "rejected by the library"),
    (["--agents", "5"], "agents must be within"),
    (["--agent", "/nonexistent/tbm-agent"], "missing or not executable"),
    (["--bus", "x" * 20], "not a network interface name"),
    (["--step-timeout-ms", "1e6"], "0.001..60000"),
]


@pytest.mark.parametrize("args,expected", BAD_RUN, ids=[" ".join(a) for a, _ in BAD_RUN])
def test_run_bad_options_exit_2(cli: Any, args: list[str], expected: str) -> None:
    r = cli("run", "--no-vm", *args)
    assert r.returncode == 2, r.stderr
    assert expected in r.stderr, r.stderr
    assert "tbm-hil: error:" in r.stderr or "error: argument" in r.stderr


@pytest.mark.parametrize("args", [["--timing", "later"], ["--mode", "later"], ["--Ts", "-1"], ["--wait", "0"]])
def test_run_argparse_errors_exit_2(cli: Any, args: list[str]) -> None:
    r = cli("run", *args)
    assert r.returncode == 2 and "usage: tbm-hil run" in r.stderr


def test_run_help_lists_the_bus_options(cli: Any) -> None:
    r = cli("run", "--help")
    assert r.returncode == 0
    for opt in ("--bus IFACE", "--fd", "--timing {lockstep,realtime}", "--mode {lockstep,realtime}", "--candump FILE",
                "--log FILE", "--attach", "--no-vm",
                "--scenario", "--summary", "--rrd", "--csv", "--plot"):
        assert opt in r.stdout, opt


no_can_here = pytest.mark.skipif(vm.can_support("vcan0")[0], reason="this machine has SocketCAN")


@no_can_here
def test_run_without_socketcan_and_no_vm_says_why(cli: Any) -> None:
    r = cli("run", "--no-vm", "--duration", "1")
    assert r.returncode == 3, r.stderr
    assert "no SocketCAN here" in r.stderr and "--no-vm" in r.stderr


@no_can_here
def test_attach_without_socketcan_exits_3(cli: Any) -> None:
    r = cli("run", "--attach", "--duration", "1")
    assert r.returncode == 3 and "--attach needs" in r.stderr


@no_can_here
def test_demo_without_socketcan_and_no_vm(cli: Any) -> None:
    r = cli("demo", "--no-vm", "--out", "o")
    assert r.returncode == 3 and "no SocketCAN here" in r.stderr


def test_realtime_agent_timeouts_fit_in_Ts() -> None:
    cfg = SimConfig(Ts_s=0.01, iterations=3, agents=2)
    meas, step = BusConfig(timing="realtime").timeouts_ms(cfg)
    assert step == pytest.approx(10.0 / 12) and meas == pytest.approx(2.5)
    assert BusConfig().timeouts_ms(cfg) == (LOCKSTEP_AGENT_TIMEOUT_MS, LOCKSTEP_AGENT_TIMEOUT_MS)
    # lockstep: the agents are told a SYNC period in which those timeouts fit for any p_max
    assert BusConfig().sync_period_ms() == LOCKSTEP_SYNC_PERIOD_MS
    assert LOCKSTEP_AGENT_TIMEOUT_MS * (1 + 2 * 15) <= LOCKSTEP_SYNC_PERIOD_MS
    assert BusConfig(timing="realtime").sync_period_ms() is None
    validate_run(cfg, BusConfig(timing="realtime"), check_daemon=False)


# ---- CAN logs ------------------------------------------------------------------------------------


def _one_frame_each() -> list[protocol.Frame]:
    enc = protocol.Encoder(native.default_plan("legacy"))   # the DBC's identifiers (cantools decodes by them)
    st = {"iterations_used": 2, "conv_residual_Nm": 0.5, "qp_residual": 1e-4, "compute_us": 120,
          "rejects": [0, 1, 2, 3, 4, 5, 6, 7], "timeouts": 1}
    out = [enc.sync(0, reset=True), enc.trip(1, 7), enc.fault(1, 2, 2, 1)]
    for kind in protocol.KINDS:
        out += enc.meas(kind, 3, 4.0, 4.1, 9e4, [20.0, 20.1, 19.9, 20.0, 20.2])
        out += enc.seq(kind, 1, 3, 2, [0.5] * 20, protocol.SEQ_FLAG_FINAL)
        out += enc.setpoint(kind, 1, 3, [800.0, 810.5, 799.95])
    out += [enc.status(1, 3, page, st) for page in range(protocol.STATUS_PAGES)]
    return out


def _filled_log(frames: list[protocol.Frame]) -> CanLog:
    log = CanLog("vcan0")
    t0 = 1.7e9
    for i, f in enumerate(frames):
        log.add(t0 + (len(frames) - i) * 1e-3, f, rx=i % 2 == 1)     # added out of order; odd ones received
    return log


@pytest.mark.parametrize("ext", sorted(LOG_FORMATS))
def test_log_round_trip_sorted_with_direction(tmp_path: Path, ext: str) -> None:
    """Every format, written by python-can's writer, reads back with python-can's reader: the frames in time
    order, FD flags, the direction, and every frame decodes with cantools from the DBC."""
    frames = _one_frame_each()
    p = tmp_path / f"x{ext}"
    assert _filled_log(frames).write(p) == len(frames)
    back = read_log(p)
    assert len(back) == len(frames)
    want = list(enumerate(frames))[::-1]                  # sorted by time: the last added first
    db = protocol.database()
    for m, (i, f) in zip(back, want):
        assert (m.arbitration_id, bytes(m.data), bool(m.is_fd)) == (f.id, f.data, f.fd)
        assert bool(m.bitrate_switch) == f.fd
        assert m.is_rx == (i % 2 == 1), (ext, i)
        # strict: raises on a wrong layout; a right-sized FD frame padded to the DBC length (docs/protocol.md)
        msg = db.get_message_by_frame_id(m.arbitration_id)
        db.decode_message(m.arbitration_id, protocol.padded(bytes(m.data), msg))
    times = [m.timestamp for m in back]
    assert times == sorted(times) and times[-1] - times[0] == pytest.approx((len(frames) - 1) * 1e-3, abs=1e-5)
    if ext == ".log":
        lines = p.read_text().splitlines()
        assert lines[0].startswith("(1700000000.") and " vcan0 " in lines[0]
        assert any("##1" in ln for ln in lines) and {ln.split()[-1] for ln in lines} == {"R", "T"}
    if ext == ".asc":
        text = p.read_text()
        assert "CANFD" in text and " Rx " in text and " Tx " in text


def test_log_unknown_extension_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown CAN log format '\.txt'.*\.log.*\.asc.*\.blf"):
        _filled_log(_one_frame_each()).write(tmp_path / "x.txt")
    with pytest.raises(ValueError, match="unknown CAN log format"):
        validate_run(_cfg(), BusConfig(logs=["run.trc"]), check_daemon=False)
    validate_run(_cfg(), BusConfig(logs=["run.asc", "run.blf"], candump="any.name"), check_daemon=False)


def test_cli_log_option_unknown_extension_exit_2(cli: Any, tmp_path: Path) -> None:
    r = cli("run", "--loopback", "--duration", "0.05", "--log", str(tmp_path / "x.pcap"))
    assert r.returncode == 2 and "unknown CAN log format '.pcap'" in r.stderr, r.stderr
    assert not (tmp_path / "x.pcap").exists()


def test_log_candump_decodes_with_cantools(tmp_path: Path) -> None:
    """Every message type, classic and FD, decodes with cantools' candump -l reader (what `cantools decode` uses),
    direction field included."""
    frames = _one_frame_each()
    log = CanLog("vcan0")
    for i, f in enumerate(frames):
        log.add(1.7e9 + i * 1e-3, f, rx=False)
    p = tmp_path / "x.log"
    log.write(p)
    db = protocol.database()
    parsed = list(cantools.logreader.Parser(p.open()).iterlines(keep_unknowns=True))
    assert len(parsed) == len(frames)
    for (line, frame), f in zip(parsed, frames):
        assert frame is not None, line
        assert frame.frame_id == f.id and frame.data == f.data
        m = db.get_message_by_frame_id(frame.frame_id)
        m.decode(protocol.padded(frame.data, m))


# ---- the trace's bus series ---------------------------------------------------------------------


def _bus_trace(K: int = 50) -> tr.Trace:
    t = tr.synthetic_trace(steps=K, motors=4)
    rt = np.linspace(1000, 3000, K)
    rt[3] = np.nan
    t.extra.update({"bus.frames.sync": np.ones(K), "bus.frames.seq": np.full(K, 6.0),
                    "bus.frames_per_sample": np.full(K, 12.0), "bus.load_pct": np.full(K, 18.9),
                    "bus.round_trip_us": rt, "bus.deadline_miss": (np.arange(K) == 3).astype(float),
                    "bus.compute_us.agent1": np.full(K, 80.0), "bus.compute_us.agent2": np.full(K, np.nan),
                    "conv_residual_Nm": np.zeros(K)})
    return t


def test_extra_entity_groups_bus_columns() -> None:
    assert tr.extra_entity("bus.compute_us.agent1") == "/bus/compute_us/agent1"
    assert tr.extra_entity("bus.round_trip_us") == "/bus/round_trip_us"
    assert tr.extra_entity("conv_residual_Nm") == "/extra/conv_residual_Nm"
    assert "/bus/frames/seq" in tr.entity_paths(_bus_trace())


def test_summary_bus_fields() -> None:
    s = summarize(_bus_trace())
    assert s["deadline_misses"] == 1 and s["round_trip_samples"] == 49
    assert s["round_trip_us"]["max"] == pytest.approx(3000.0)
    assert s["frames_per_sample"] == {"mean": 12.0, "max": 12.0}
    assert "round_trip_us" not in summarize(tr.synthetic_trace(steps=10))


def test_rrd_with_bus_series_verifies(tmp_path: Path) -> None:
    t = _bus_trace()
    p = tmp_path / "bus.rrd"
    tr.write_rrd(t, p, progress=False)
    rerun = Path(sys.executable).parent / "rerun"
    r = subprocess.run([str(rerun), "rrd", "verify", str(p)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    bp = tr._blueprint(t)
    assert bp is not None
    p2 = tmp_path / "bus.csv"
    tr.write_csv(t, p2)
    header = p2.read_text().splitlines()[0].split(",")
    assert "bus.round_trip_us" in header and "bus.compute_us.agent2" in header


# ---- BusController against an in-memory bus -----------------------------------------------------


class FakeBus:
    """A python-can-like bus whose agents are the in-process controller (decoding our MEAS frames, so
    the measurements are quantised as on the real bus), answering SYNC + MEAS with SETPOINT + STATUS.

    drop: {(agent, k)} setpoints never sent; delay_s: {(agent, k): s} setpoints (and status) sent late.
    """

    def __init__(self, cfg: SimConfig, fd: bool, drop: set[tuple[int, int]] | None = None,
                 delay_s: dict[tuple[int, int], float] | None = None, **settings: Any) -> None:
        self.cfg, self.kind = cfg, "fd" if fd else "classic"
        self.drive = native.default_params(cfg.motors)
        self.ctrl = native.Coordinator(self.drive, agents=cfg.agents, coordination=cfg.coordination, Ts_s=cfg.Ts_s,
                                      max_iterations=cfg.iterations, **settings)
        self.bus_hash = int(native.load().dll.tbm_proto_config_hash(self.ctrl.config_hash))
        self.off = False   # a CONFIG with another hash arrived: the agents stay off, as tbm_bus does
        self.owners = [[i for i in range(cfg.motors) if self.ctrl.settings.agent_of_motor[i] == a]
                       for a in range(self.ctrl.settings.n_agents)]
        self.rx = protocol.Receiver()
        self.proto = native.Proto()
        self.asm: native.MeasAssembler | None = None
        self.enc = [protocol.Encoder() for _ in self.owners]
        self.queue: list[tuple[float, int, can.Message]] = []
        self.seq = itertools.count()
        self.drop = drop or set()
        self.delay = delay_s or {}
        self.k = 0
        self.reset = False
        self.meas: list[protocol.Message] = []
        self.sent = 0
        self.configs: list[int] = []   # the hashes of the CONFIG frames the harness sent

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1
        if protocol.service(protocol.Frame.from_can(msg))[0] != "none":
            return   # NMT start, the CiA 301 SYNC: the fake agents are always operational
        verdict, m = self.rx.accept(protocol.Frame.from_can(msg), self.k)
        assert verdict == "ok" and m is not None, verdict
        if m.type == "config":
            self.configs.append(m.hash)
            self.off = m.hash != self.bus_hash
            if self.off:   # every agent says so, as a node does (tbm_bus.c on_config)
                for a in range(len(self.owners)):
                    f = self.enc[a].fault(a, m.sample, native.FAULT_CODES.index("config"), self.bus_hash & 0xFFFF)
                    heapq.heappush(self.queue, (time.monotonic(), next(self.seq), f.to_can()))
            return
        if self.off:
            return
        if m.type == "sync":
            self.k, self.reset, self.meas = m.sample, bool(m.flags & protocol.SYNC_FLAG_RESET), []
            self.asm = native.MeasAssembler(self.proto, self.k, self.cfg.motors)
            return
        self.meas.append(m)
        if self.asm is None or not self.asm.add(protocol.Frame.from_can(msg).raw(), self.k):
            return
        got = self.asm.meas
        args = (got["omega_p"], got["omega_m"], got["load_Nm"], got["ref"])
        if self.reset:
            self.ctrl.reset()
        u, info = self.ctrl.step(*args)
        now = time.monotonic()
        for a, motors in enumerate(self.owners):
            if (a, self.k) in self.drop:
                continue
            frames = self.enc[a].setpoint(self.kind, a, self.k, [float(u[i]) for i in motors])
            frames.append(self.enc[a].status(a, self.k, self.k % 5, {
                "iterations_used": info.iterations_used, "conv_residual_Nm": info.conv_residual_Nm,
                "qp_residual": info.qp_residual, "compute_us": 50 + a}))
            for f in frames:
                heapq.heappush(self.queue, (now + self.delay.get((a, self.k), 0.0), next(self.seq), f.to_can()))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        end = time.monotonic() + (timeout or 0.0)
        while True:
            now = time.monotonic()
            if self.queue and self.queue[0][0] <= now:
                msg = heapq.heappop(self.queue)[2]
                msg.timestamp = time.time()
                return msg
            nxt = self.queue[0][0] if self.queue else end
            if now >= end:
                return None
            time.sleep(max(0.0, min(nxt, end) - now))

    def shutdown(self) -> None:
        pass


def _cfg(**kw: Any) -> SimConfig:
    base: dict[str, Any] = dict(scenario="set3", duration_s=1.0, plant="linear", seed=2)
    base.update(kw)
    return SimConfig(**base)


@pytest.mark.parametrize("fd", [True, False], ids=["fd", "classic"])
def test_bus_controller_lockstep_matches_sim(fd: bool, tmp_path: Path) -> None:
    cfg = _cfg()
    fake = FakeBus(cfg, fd)
    log = tmp_path / "fake.log"
    r = run_bus(cfg, BusConfig(fd=fd, candump=str(log), logs=[str(tmp_path / "fake.asc"), str(tmp_path / "fake.blf")]),
                bus=fake)
    ref = run_sim(_cfg())
    t = r.trace
    # the fake's controller is the in-process engine on the harness's own (C-packed) frames: identical
    assert np.array_equal(t.torque_set, ref.torque_set)
    assert np.all(t.iterations_used >= 1)      # from STATUS page 0 (every 5th sample here, held between)
    # the harness announces the agents' configuration once (sample 0; the run is shorter than the period)
    assert fake.configs == [int(fake.proto.lib.dll.tbm_proto_config_hash(fake.ctrl.config_hash))]
    s = summarize(t)
    # per sample the CiA 301 SYNC, the sample's SYNC and MEAS (FD 1 frame, classic 2 + n = 6: per motor
    # its pinion speed and its drive's torque); NMT start and CONFIG at sample 0
    assert s["frames_tx"] == fake.sent == t.steps * (3 if fd else 8) + 2
    assert s["frames_rx"] == t.steps * 4       # per agent one SETPOINT (2 motors) and one STATUS page
    assert s["deadline_misses"] == 0 and s["frames_rejected"]["total"] == 0
    assert s["round_trip_samples"] == t.steps and s["transport"] == "vcan0"
    assert t.extra["bus.frames_per_sample"].tolist() == [9.0 if fd else 14.0] + [7.0 if fd else 12.0] * (t.steps - 1)
    assert np.all(t.extra["bus.compute_us.agent2"] == 51.0)   # page 1 of sample k: compute of sample k - 1
    assert np.all(t.qp_residual >= 0) and np.all(np.isfinite(t.extra["conv_residual_Nm"]))
    bus = "FD 1/5 Mbit/s" if fd else "classic 500 kbit/s"
    assert s["bus_load_bitrate"] == bus and s["bus_load_pct"] == pytest.approx(
        float(np.mean(t.extra["bus.load_pct"])))
    for p in (log, tmp_path / "fake.asc", tmp_path / "fake.blf"):
        back = read_log(p)
        assert len(back) == s["frames_tx"] + s["frames_rx"], p
        assert sum(1 for m in back if not m.is_rx) == s["frames_tx"], p
        assert {m.arbitration_id for m in back if not m.is_rx} >= {0x080}           # SYNC: sent by the harness
        assert all(m.arbitration_id >= 0x100 for m in back if m.is_rx)              # SETPOINT, STATUS: received
    assert [x["path"] for x in s["can_logs"]] == [str(tmp_path / "fake.asc"), str(tmp_path / "fake.blf"), str(log)]
    assert {x["frames"] for x in s["can_logs"]} == {s["frames_tx"] + s["frames_rx"]}


def test_agents_with_another_configuration_fail_the_run_at_once() -> None:
    """Agents built with another setting than the harness's refuse it (FAULT CONFIG): the run stops
    with a message saying so, instead of waiting for setpoints that never come."""
    cfg = _cfg(duration_s=0.2)
    fake = FakeBus(cfg, True, r_du=20.0)
    with pytest.raises(BusError, match=r"refuse the configuration \(FAULT CONFIG\): agent 1 has configuration hash"):
        run_bus(cfg, BusConfig(fd=True, wait_s=5.0), bus=fake)
    assert fake.sent <= 5   # NMT start, CONFIG, CiA 301 SYNC, SYNC, MEAS of sample 0: no wait for the 5 s


def test_bus_controller_lockstep_missing_setpoint_is_an_error() -> None:
    cfg = _cfg(duration_s=0.1)
    with pytest.raises(BusError, match=r"agent 2 sent no complete SETPOINT and no STATUS for sample 4"):
        run_bus(cfg, BusConfig(fd=True, wait_s=0.2), bus=FakeBus(cfg, True, drop={(1, 4)}))


def test_bus_controller_realtime_misses_keep_last_setpoint() -> None:
    """Agent 2 drops sample 5 and is late at sample 8: two deadline misses, the late frames counted, and
    the plant holds agent 2's previous setpoints for those samples."""
    cfg = _cfg(duration_s=0.3, Ts_s=0.02)
    fake = FakeBus(cfg, True, drop={(1, 5)}, delay_s={(1, 8): 0.025})
    r = run_bus(cfg, BusConfig(fd=True, timing="realtime"), bus=fake)
    t, s = r.trace, summarize(r.trace)
    assert s["deadline_misses"] == 2 and s["deadline_misses_by_agent"] == {"1": 0, "2": 2}
    assert t.extra["bus.deadline_miss"][[5, 8]].tolist() == [1.0, 1.0]
    assert np.isnan(t.extra["bus.round_trip_us"][[5, 8]]).all()
    assert t.torque_set[5, 2:].tolist() == t.torque_set[4, 2:].tolist()
    assert t.torque_set[8, 2:].tolist() == t.torque_set[7, 2:].tolist()
    assert s["late_frames"]["setpoint"] == 1 and s["late_frames"]["total"] >= 1
    json.dumps(s)    # plain JSON


# ---- output paths (issue 9, section 7) -----------------------------------------------------------

def _bad_output_cases(tmp: Path) -> list[tuple[list[str], str]]:
    (tmp / "adir").mkdir()
    (tmp / "afile").write_text("x")
    return [
        (["--summary", str(tmp / "adir")], "is a directory"),
        (["--csv", str(tmp / "adir")], "is a directory"),
        (["--summary", "/dev/full"], "not a regular file"),
        (["--plot", str(tmp / "afile" / "p.png")], "is not a directory"),
        (["--rrd", str(tmp / "afile" / "sub" / "t.rrd")], "is not a directory"),
        (["--summary", str(tmp / "same"), "--csv", str(tmp / "same")], "the same file"),
    ]


@pytest.mark.parametrize("case", range(6))
@pytest.mark.parametrize("command", ["sim", "run"])
def test_bad_output_paths_fail_before_the_run(cli: Any, tmp_path: Path, case: int, command: str) -> None:
    """A path that cannot become a regular file: one line, exit 1, no traceback, and nothing written
    (the other outputs of the same command line neither: the check runs before the run)."""
    args, expected = _bad_output_cases(tmp_path)[case]
    good = [str(tmp_path / "s.json"), str(tmp_path / "t.csv")]
    extra = ["--csv", good[1]] if "--csv" not in args else []
    extra += ["--summary", good[0]] if "--summary" not in args else []
    r = cli(command, "--duration", "0.2", "--quiet", "--no-vm" if command == "run" else "--quiet", *args, *extra)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert not any(Path(g).exists() for g in good)
    assert not list(tmp_path.glob(".*.tmp*"))


def test_outputs_are_written_atomically(tmp_path: Path) -> None:
    """A failing output removes every temporary file and leaves the earlier outputs untouched (none
    renamed into place), and an existing target is replaced only whole."""
    from tbmhil.output.atomic import AtomicOutputs
    old = tmp_path / "s.json"
    old.write_text("old\n")
    with pytest.raises(OSError), AtomicOutputs() as out:
        out.temp(old).write_text("new\n")
        out.temp(tmp_path / "t.csv").write_text("a,b\n")
        raise OSError(28, "No space left on device")
    assert old.read_text() == "old\n" and not (tmp_path / "t.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]
    with AtomicOutputs() as out:
        t = out.temp(old)
        assert t.parent == old.parent and t.suffix == ".json"
        t.write_text("new\n")
    assert old.read_text() == "new\n" and sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_sim_outputs_land_whole(cli: Any, tmp_path: Path) -> None:
    r = cli("sim", "--duration", "0.2", "--quiet", "--summary", str(tmp_path / "o" / "s.json"),
            "--csv", str(tmp_path / "o" / "t.csv"))
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "o" / "s.json").read_text())["steps"] == 20
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["s.json", "t.csv"]


def test_32_motors_on_8_agents_load_half_the_fd_bus() -> None:
    """Issue 10 item 3 through the partition: n = 32 over M = 8 agents of 4 motors, p_max = 3 with every
    iteration used (conv_tol_Nm = 0), seq_aggregate, status_period 5, on CAN FD 1/5 Mbit/s: the model's
    worst case and the load of the nodes' real frames on the loopback bus are both at most 50 %, the
    measurement within the model and close to it (every sample runs all three iterations), while M = 16
    stays above (docs/protocol.md, "Bus load")."""
    from tbmhil.bus import busload
    from tbmhil.bus.harness import BusConfig, run_bus
    from tbmhil.output.trace import summarize
    from tbmhil.simulation.loop import SimConfig
    bus = busload.FD_1M_5M
    model = busload.load_pct(32, busload.agents_of(32, 4), 10, 3, bus, 0.01, 5, True)
    assert busload.agents_of(32, 4) == 8 and model <= 50.0
    assert busload.load_pct(32, 16, 10, 3, bus, 0.01, 5, True) > 50.0
    ctl = {"seq_aggregate": 1, "status_period": 5, "conv_tol_Nm": 0.0}
    cfg = SimConfig(scenario="set2", duration_s=0.2, plant="linear", motors=32, agents=8, iterations=3, fd=True,
                    controller=ctl)
    s = summarize(run_bus(cfg, BusConfig(fd=True, loopback=True)).trace)
    assert s["frames_rejected"]["total"] == 0 and s["deadline_misses"] == 0
    assert s["mean_iterations_used"] == pytest.approx(3.0)
    assert 0.9 * model <= s["bus_load_pct"] <= model


def test_loopback_lockstep_with_the_compact_encoding_equals_sim() -> None:
    """seq_aggregate and status_period over the harness on the loopback bus (the nodes' real frames):
    lockstep waits for a STATUS page only from the agents due one, the nodes get the lockstep SYNC period
    (the realtime timeouts of M = 8 at p_max = 3 would not fit one SEQ frame), and the setpoints equal sim."""
    from tbmhil.bus import busload
    from tbmhil.bus.harness import BusConfig, run_bus
    from tbmhil.output.trace import summarize
    from tbmhil.simulation.loop import SimConfig, run_sim
    ctl = {"seq_aggregate": 1, "status_period": 5}
    kw: dict[str, Any] = dict(scenario="set3", duration_s=0.3, plant="linear", motors=16, agents=8, iterations=3,
                              fd=True, controller=ctl)
    r = run_bus(SimConfig(**kw), BusConfig(fd=True, loopback=True))
    ref = run_sim(SimConfig(**kw))
    assert np.array_equal(r.trace.torque_set, ref.torque_set)
    s = summarize(r.trace)
    assert s["faults"] == 0 and s["frames_rejected"]["total"] == 0
    model = busload.load_pct(16, 8, 10, 3, busload.FD_1M_5M, 0.01, 5, True)
    assert 0.0 < s["bus_load_pct"] <= model


def test_sigterm_ends_a_run_with_143_and_no_partial_output(tmp_path: Path) -> None:
    """SIGTERM unwinds `tbm-hil` (tbmhil._signals): the exit code is 143, as a shell reports a process ended by
    SIGTERM, and the atomic writers leave neither the output nor their temporary files behind."""
    import os
    import signal

    env = dict(os.environ)
    src = Path(__file__).resolve().parents[1] / "hil" / "src"
    env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.Popen([sys.executable, "-m", "tbmhil.cli", "sim", "--scenario", "set2", "--duration", "3600",
                          "--summary", str(tmp_path / "s.json"), "--csv", str(tmp_path / "t.csv")],
                         cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)   # past the imports and the controller's build: inside the loop
    assert p.poll() is None, p.communicate()[1]
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + signal.SIGTERM, err
    assert sorted(x.name for x in tmp_path.iterdir()) == [], err
