# SPDX-License-Identifier: Apache-2.0
"""The CiA 301 identifier rules a CANopen frame stream of the controller must keep (tests/test_canopen.py,
tests/hil/test_canopen_master.py)."""

from __future__ import annotations

from typing import Any

from tbmhil.bus import protocol
from tbmhil.control import native

PDO_FUNCTION_CODES = {0x180, 0x200, 0x280, 0x300, 0x380, 0x400, 0x480, 0x500}   # TPDO1..RPDO4


def check_canopen_stream(frames: list[protocol.Frame], plan: Any, n_agents: int) -> dict[str, int]:
    """Every frame of a run against the CANopen rules; returns the count per kind. The sender of a
    PDO is the plan's (tbm_proto_plan_find): its identifier must carry the sender's own node-ID."""
    sup = int(plan.supervisor_node_id)
    agents = {native.canopen_node_id(plan, a) for a in range(n_agents)}
    assert len(agents) == n_agents and sup not in agents and 0 not in agents
    # the CiA 402 drives (setting drives = cia402): the agents' RPDO1 to them and their TPDO1, both in the
    # drive's own range (CiA 301's predefined connection set of the drive's node-ID)
    drive_pdo = {native.plan_drive_id(plan, m, tpdo): int(plan.drive_node_id) + m
                 for m in range(int(plan.n_drives)) for tpdo in (False, True)}
    assert not set(drive_pdo.values()) & (agents | {sup})
    counts = {"nmt": 0, "sync": 0, "emcy": 0, "heartbeat": 0, "bootup": 0, "pdo": 0, "drive_pdo": 0}
    for f in frames:
        assert not f.extended
        kind, node = protocol.service(f)
        if kind == "nmt":
            assert len(f.data) == 2 and not f.fd and f.data[0] in (1, 2, 0x80, 0x81, 0x82)
            counts["nmt"] += 1
        elif kind == "sync":
            assert len(f.data) in (0, 1) and not f.fd and (not f.data or 1 <= f.data[0] <= 240)
            counts["sync"] += 1
        elif kind == "emcy":
            assert node in agents and len(f.data) == 8 and not f.fd
            counts["emcy"] += 1
        elif kind == "heartbeat":
            assert node in agents and len(f.data) == 1 and not f.fd
            assert f.data[0] in (0x00, 0x04, 0x05, 0x7F)
            counts["bootup" if f.data[0] == 0 else "heartbeat"] += 1
        elif f.id in drive_pdo:
            assert f.id & 0x7F == drive_pdo[f.id] and f.id & 0x780 in (0x180, 0x200) and not f.fd
            counts["drive_pdo"] += 1
        else:
            hit = native.plan_find(plan, f.id, f.fd)
            assert hit is not None, f"0x{f.id:03X} is neither a CiA 301 service frame nor in the plan"
            _t, src, _fd = hit
            owner = sup if src == native.SUPERVISOR else native.canopen_node_id(plan, src)
            assert f.id & 0x7F == owner, f"0x{f.id:03X} outside its sender's (node {owner}) range"
            assert f.id & 0x780 in PDO_FUNCTION_CODES, f"0x{f.id:03X} is not a PDO identifier"
            counts["pdo"] += 1
    return counts
