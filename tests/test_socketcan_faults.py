# SPDX-License-Identifier: Apache-2.0
"""The bus faults of a SocketCAN run (bus/harness.py SocketCanFaults, bus/agents.py kill/restart) without a
bus: what validate_run refuses and with which message, the schedule, the agent processes' kill and restart,
the foreign node's spoof and babble frames (over python-can's virtual interface), and the loopback bus's
fault indices next to the harness's own faults. The run on vcan0 is tests/hil/test_socketcan_faults.py."""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Any

import can
import pytest

from tbmhil.bus import busload, protocol
from tbmhil.bus.agents import AgentError, AgentProcesses
from tbmhil.bus.harness import SOCKETCAN_FAULTS, BusConfig, SocketCanFaults, run_bus, validate_run
from tbmhil.control import native
from tbmhil.output.trace import summarize
from tbmhil.simulation.faults import parse_fault
from tbmhil.simulation.loop import SimConfig

RT = BusConfig(timing="realtime")


def _cfg(*specs: str, **kw: Any) -> SimConfig:
    base: dict[str, Any] = dict(scenario="step", duration_s=1.0, faults=[parse_fault(s) for s in specs])
    base.update(kw)
    return SimConfig(**base)


@pytest.mark.parametrize("spec", ["kill-agent:2@0.5", "kill-agent:2@0.5+0.2", "restart-agent:1@0.3",
                                  "babble:0x001@0.2", "spoof:0x080@0.2+0.1", "sync-loss@0.5", "sync-jump:5@0.5"])
def test_socketcan_accepts_what_the_harness_can_inject(spec: str) -> None:
    validate_run(_cfg(spec), RT, check_daemon=False)
    assert parse_fault(spec).kind in SOCKETCAN_FAULTS


@pytest.mark.parametrize("spec", ["drop:0.1", "drop:1:SETPOINT@0.3", "delay:3", "corrupt:0.01", "replay:0.1@0.2"])
def test_socketcan_refuses_faults_on_frames_between_agents(spec: str) -> None:
    with pytest.raises(ValueError, match=r"acts on every frame on the wire or on an agent, which needs --loopback "
                                         r"\(on SocketCAN the agents talk to each other directly\)"):
        validate_run(_cfg(spec), RT, check_daemon=False)
    validate_run(_cfg(spec), BusConfig(timing="realtime", loopback=True), check_daemon=False)


@pytest.mark.parametrize("spec", ["kill-agent:2@0.5", "babble:0x001@0.2", "sync-loss@0.5"])
def test_bus_faults_on_socketcan_still_need_realtime(spec: str) -> None:
    with pytest.raises(ValueError, match="bus faults need --timing realtime"):
        validate_run(_cfg(spec), BusConfig(), check_daemon=False)


def test_process_faults_refuse_attach_and_a_given_bus() -> None:
    with pytest.raises(ValueError, match=r"kills and restarts the agent processes it started itself: not with "
                                         r"--attach"):
        validate_run(_cfg("kill-agent:2@0.5"), BusConfig(timing="realtime", attach=True), check_daemon=False)
    validate_run(_cfg("spoof:0x080@0.2"), BusConfig(timing="realtime", attach=True), check_daemon=False)
    from test_hil_cli import FakeBus
    cfg = _cfg("kill-agent:2@0.1", duration_s=0.2, fd=True)
    with pytest.raises(ValueError, match="needs the SocketCAN bus and the agents tbm-hil run starts"):
        run_bus(cfg, BusConfig(fd=True, timing="realtime"), bus=FakeBus(cfg, True))


class _Procs:
    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []

    def kill(self, i: int) -> None:
        self.calls.append(("kill", i))

    def restart(self, i: int) -> None:
        self.calls.append(("restart", i))


def _injector(specs: list[str], procs: Any = None, node_bus: Any = None, steps: int = 100) -> SocketCanFaults:
    drive = native.default_params(4)
    return SocketCanFaults([parse_fault(s) for s in specs], 0.01, steps, procs, node_bus, drive, True, 0,
                           busload.FD_1M_5M)


def test_schedule_acts_at_the_first_sample_at_or_after_T() -> None:
    procs = _Procs()
    inj = _injector(["kill-agent:2@0.05+0.1", "restart-agent:1@0.123", "kill-agent:1@5"], procs)
    for k in range(100):
        inj.at_sample(k)
        if k == 5:
            assert procs.calls == [("kill", 2)]
    # 0.123 s -> sample 13; the kill at 5 s is beyond the run: never
    assert procs.calls == [("kill", 2), ("restart", 1), ("restart", 2)]
    assert [(a["action"], a["sample"]) for a in inj.actions] == [("kill", 5), ("restart", 13), ("restart", 15)]
    assert inj.injected == {0: pytest.approx(0.05), 1: pytest.approx(0.13)}
    assert inj.counts == {"killed": 1, "restarted": 2, "babbled": 0, "spoofed": 0}


def test_spoof_and_babble_come_from_a_second_node_the_harness_hears() -> None:
    proto = native.Proto()
    sp2 = proto.frame_id("setpoint", "fd", 1)
    node = can.Bus(interface="virtual", channel="tbm-sock-faults", fd=True, receive_own_messages=False)
    harness = can.Bus(interface="virtual", channel="tbm-sock-faults", fd=True, receive_own_messages=False)
    try:
        inj = _injector([f"spoof:{sp2}@0.02+0.03", "babble:0x001@0.05+0.02"], node_bus=node)
        rx = protocol.Receiver()
        for k in range(5):
            inj.at_sample(k)
        got: list[can.Message] = []
        for _ in range(3):
            m = harness.recv(1.0)
            assert m is not None and m.arbitration_id == sp2
            got.append(m)
        verdicts = [rx.accept(protocol.Frame.from_can(m), current_sample=2 + i) for i, m in enumerate(got)]
        assert [v for v, _ in verdicts] == ["ok"] * 3   # well-formed: CRC, counter, the sample of its time
        msg = verdicts[0][1]
        assert msg is not None and msg.type == "setpoint" and msg.source == 1
        assert inj.counts["spoofed"] == 3 and inj.injected[0] == pytest.approx(0.02)
        inj.at_sample(5)                                  # the babble starts
        assert 1 in inj.babbling and inj.injected[1] == pytest.approx(0.05)
        t_end = time.monotonic() + 1.0
        while inj.counts["babbled"] < 5 and time.monotonic() < t_end:
            m = harness.recv(0.1)
            if m is not None:
                f = protocol.Frame.from_can(m)
                inj.on_frame(f)
                if m.arbitration_id == 1:
                    assert len(m.data) == 64 and rx.accept(f, current_sample=5)[0] != "ok"
        assert inj.counts["babbled"] >= 5
        inj.at_sample(7)                                  # ... and ends after +D = 2 samples
        assert not inj.babbling and not inj.tasks
        inj.on_frame(protocol.Frame(1, b"\0" * 64, True))   # not the babbler's: not counted
    finally:
        inj.close()
        node.shutdown()
        harness.shutdown()


def _sleeper(tmp: Path) -> AgentProcesses:
    """Two stand-ins for tbm-agent: write the ready file given as argument, wait, exit 0 at SIGTERM."""
    procs = AgentProcesses([], [1, 2], log_dir=tmp, ready_timeout_s=20.0)
    body = ("import pathlib, signal, sys, time; signal.signal(signal.SIGTERM, lambda *a: sys.exit(0)); "
            "pathlib.Path(sys.argv[1]).touch(); time.sleep(60)")
    procs.argvs = [[sys.executable, "-c", body, str(procs.ready_file(i))] for i in procs.ids]
    return procs


def test_agent_processes_kill_and_restart(tmp_path: Path) -> None:
    with _sleeper(tmp_path) as procs:
        procs.start()
        pid = procs.procs[2].pid
        procs.kill(2)
        assert procs.procs[2].returncode == -signal.SIGKILL
        procs.check_alive()                   # a killed agent is not a failure
        procs.restart(2)
        assert procs.procs[2].pid != pid and procs.restarts == {2: 1} and 2 not in procs.fault_killed
        t_end = time.monotonic() + 20.0
        while not procs.ready_file(2).exists() and time.monotonic() < t_end:
            time.sleep(0.02)
        assert procs.ready_file(2).exists()
        procs.procs[1].kill()                 # not by a fault: that is a failure
        procs.procs[1].wait()
        with pytest.raises(AgentError, match="agent 1 exited -9"):
            procs.check_alive()
        procs.stop()
        fails = procs.failures()
        assert len(fails) == 1 and fails[0].startswith("agent 1 exited -9")   # agent 2 (restarted): exit 0


def test_a_killed_agent_that_stays_dead_is_no_failure(tmp_path: Path) -> None:
    with _sleeper(tmp_path) as procs:
        procs.start()
        procs.kill(1)
        codes = procs.stop()
        assert codes == {1: -signal.SIGKILL, 2: 0}
        assert procs.failures() == []


def test_loopback_fault_indices_next_to_the_harness_faults() -> None:
    """The loopback bus numbers its own faults (the bus faults but sync-loss and sync-jump): each entry of
    fault_injection gets its own fault's time."""
    cfg = SimConfig(scenario="step", plant="linear", duration_s=0.4, fd=True,
                    faults=[parse_fault("sync-jump:3@0.3"), parse_fault("kill-agent:2@0.1")])
    s = summarize(run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime")).trace)
    got = {e["spec"]: e["injected_at_s"] for e in s["fault_injection"]}
    assert got == {"sync-jump:3@0.3": pytest.approx(0.3), "kill-agent:2@0.1": pytest.approx(0.1)}
