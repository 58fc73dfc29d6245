# SPDX-License-Identifier: Apache-2.0
"""A CANopen master (the `canopen` package) on vcan0 beside two tbm-agent processes and the harness.

The master sees well-formed CANopen nodes (node-IDs 2 and 3, the default plan): boot-up after its NMT
reset communication, heartbeats in every NMT state, EMCYs that canopen's EmcyConsumer decodes to the
schema's CiA 301 code with the project's fault code in the manufacturer bytes, NMT stop obeyed, no
SDO answer (no SDO server), and no frame of anyone in another node's SDO, PDO or heartbeat range
(tests/canopen_rules.py over every frame on the bus). The lockstep run between stays bit-identical
to `tbm-hil sim`.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from canopen_rules import check_canopen_stream
from tbmhil.bus import protocol
from tbmhil.bus.agents import agent_path
from tbmhil.bus.harness import BusConfig, run_bus
from tbmhil.control import native
from tbmhil.simulation.loop import SimConfig, run_sim

pytestmark = pytest.mark.hil


def _cfg() -> SimConfig:
    return SimConfig(scenario="set3", duration_s=0.5, plant="linear", motors=4, agents=2, iterations=3, seed=3,
                     fd=True)


def _start(tmp_path: Path, i: int, motors: str) -> subprocess.Popen[bytes]:
    ready = tmp_path / f"a{i}.ready"
    log = (tmp_path / f"a{i}.log").open("wb")
    p = subprocess.Popen([str(agent_path()), "--id", str(i), "--motors", motors, "--bus", "vcan0", "--fd",
                          "--agents", "2", "--n-motors", "4", "--iterations", "3", "--meas-timeout-ms", "2000",
                          "--step-timeout-ms", "2000", "--sync-period-ms", "60000", "--ready-file", str(ready)],
                         stdout=log, stderr=log)
    log.close()
    end = time.monotonic() + 60.0      # hang guard (agent start-up in an emulated VM)
    while not ready.exists():
        assert p.poll() is None, (tmp_path / f"a{i}.log").read_text()
        assert time.monotonic() < end, "no ready file"
        time.sleep(0.02)
    return p


def _wait(cond: Any, timeout_s: float = 20.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return bool(cond())


def test_canopen_master_sees_well_formed_nodes(tmp_path: Path, report: dict[str, Any]) -> None:
    canopen = pytest.importorskip("canopen")
    plan = native.default_plan("canopen", "fd")
    plan.n_agents = 2
    procs = [_start(tmp_path, 1, "1,2"), _start(tmp_path, 2, "3,4")]
    sniffer = can.Bus(interface="socketcan", channel="vcan0", fd=True)     # every frame on the bus
    reader = can.BufferedReader()
    notifier = can.Notifier(sniffer, [reader])
    net = canopen.Network()
    net.connect(interface="socketcan", channel="vcan0", fd=True)
    codes = None
    try:
        ids = [native.canopen_node_id(plan, a) for a in range(2)]
        assert ids == [2, 3]
        nodes = [net.add_node(canopen.RemoteNode(n, canopen.ObjectDictionary())) for n in ids]
        beats: dict[int, list[int]] = {n: [] for n in ids}
        for nd in nodes:
            nd.nmt.add_heartbeat_callback(lambda st, n=nd.id: beats[n].append(int(st)))
        # NMT reset communication of all nodes: boot-up, then pre-operational heartbeats. The nodes beat
        # since their start: a heartbeat sent before the reset may still arrive after it (the third VM
        # run saw node 2's pre-operational beat first), so the boot-up is looked for, then a beat after it
        for b in beats.values():
            b.clear()
        net.nmt.state = "RESET COMMUNICATION"
        assert _wait(lambda: all(0 in b and 0x7F in b[b.index(0):] for b in beats.values())), beats
        # no SDO server: an SDO upload request is not answered. One attempt: canopen's SdoClient counts
        # MAX_RETRIES down before it tests it, so 0 would retry forever (the hang of the first VM run);
        # with 1 it sends the request once, then an SDO abort, and raises
        nodes[0].sdo.RESPONSE_TIMEOUT = 0.5
        nodes[0].sdo.MAX_RETRIES = 1
        with pytest.raises(canopen.SdoCommunicationError):
            nodes[0].sdo.upload(0x1000, 0)
        # the harness attaches: NMT start, then the lockstep run, bit-identical to the in-process sim
        r = run_bus(_cfg(), BusConfig(fd=True, attach=True))
        ref = run_sim(_cfg())
        assert np.array_equal(r.trace.torque_set, ref.torque_set)
        assert _wait(lambda: all(nd.nmt.state == "OPERATIONAL" for nd in nodes)), [nd.nmt.state for nd in nodes]
        co = r.trace.meta.get("canopen", {})
        # a CONFIG with another hash (the test plays a second supervisor): FAULT CONFIG and its EMCY. The
        # second supervisor takes the harness's alive counter of CONFIG over: with a fresh one its first
        # CONFIG would be a stale counter to the nodes (tbm_proto.h check 6: rejected, resynchronised;
        # the failure of the second VM run)
        enc = protocol.Encoder(plan)
        for _ in range(int(r.trace.meta["frames_by_type"]["tx"]["config"])):
            enc.config(0, 0)                 # the counter values of the harness's CONFIG frames
        sniffer.send(enc.config(0, 0x12345678).to_can())
        config = native.FAULT_CODES.index("config")
        assert _wait(lambda: all(any(e.data[0] == config for e in nd.emcy.log) for nd in nodes)), \
            [[str(e) for e in nd.emcy.log] for nd in nodes]
        want = native.fault_emcy(config)
        for nd in nodes:
            e = next(e for e in nd.emcy.log if e.data[0] == config)
            assert (e.code, e.register) == want == (0x6300, 0x01)
        # NMT stop of node 3: it beats "stopped" and sends nothing else (a second CONFIG: node 2 answers)
        nodes[1].nmt.state = "STOPPED"
        assert _wait(lambda: 0x04 in beats[3]), beats[3]
        n_emcy = [len(nd.emcy.log) for nd in nodes]
        sniffer.send(enc.config(0, 0x12345678).to_can())
        assert _wait(lambda: len(nodes[0].emcy.log) > n_emcy[0])
        time.sleep(0.5)
        assert len(nodes[1].emcy.log) == n_emcy[1]
    finally:
        for p in procs:
            p.send_signal(signal.SIGTERM)
        codes = [p.wait(timeout=20.0) for p in procs]
        notifier.stop()
        net.disconnect()
        sniffer.shutdown()
    assert codes == [0, 0], [(tmp_path / f"a{i}.log").read_text() for i in (1, 2)]
    frames = []
    while (m := reader.get_message(timeout=0.0)) is not None:
        if not m.is_error_frame:
            frames.append(protocol.Frame.from_can(m))
    # the master's own SDO upload request to node 2 (0x600 + 2, command 0x40) and its abort after the
    # timeout (0x80) aside; no SDO response (0x580 + n) from anyone
    sdo_requests = [f for f in frames if 0x601 <= f.id <= 0x67F]
    assert [(f.id, f.data[0]) for f in sdo_requests] == [(0x602, 0x40), (0x602, 0x80)]
    assert not [f for f in frames if 0x581 <= f.id <= 0x5FF]
    counts = check_canopen_stream([f for f in frames if f not in sdo_requests], plan, 2)
    assert counts["bootup"] >= 2 and counts["heartbeat"] >= 4 and counts["emcy"] >= 3
    stopped_after = [f for f in frames if f.id & 0x7F == 3 and protocol.service(f)[0] != "heartbeat"]
    assert stopped_after   # node 3 spoke before it was stopped
    report.update(frames=len(frames), **counts, harness_canopen=co)
