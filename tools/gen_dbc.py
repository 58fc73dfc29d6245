#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Write firmware/proto/tbm.dbc, the CAN database of the controller, from the schema and the layouts below.

The DBC is what the C codec (tools/gen_codec.py), the Python harness (hil/src/tbmhil/bus/protocol.py) and
every log viewer read. Its constants come from the schema firmware/schema/tbm.toml (read by
tools/tbm_schema.py): the identifiers, lengths and comments of the messages, the agents one bus
addresses, the values per frame, the motors a MEAS carries, the scalings, the value tables (fault
codes, modes), the STATUS pages and the protocol version. The signal layouts of the other
messages are built here. Edit the schema (or the layouts here), never the DBC by hand, and commit
both.

    .venv/bin/python tools/gen_dbc.py            # rewrite firmware/proto/tbm.dbc
    .venv/bin/python tools/gen_dbc.py --check    # exit 1 if the committed DBC is stale
    .venv/bin/python tools/gen_dbc.py --out F    # write elsewhere (the staleness test)

Frame layout common to every message (docs/protocol.md):
    byte 0     CRC-8 SAE J1850 over the identifier (2 bytes, little endian) and bytes 1..len-1
    byte 1     bits 0..3 alive counter (per identifier, mod 16), bits 4..7 frame specific
    byte 2     low 8 bits of the sample counter (SYNC: bytes 2..3, the full 16-bit counter)
    byte 3     chunk index / status page / fault code
    bytes 4..  values (classic: 2 x 16 bit, FD: 30 x 16 bit)
All signals are little endian (Intel). Lengths are fixed per identifier: SYNC 4, TRIP/FAULT 6,
other classic frames (CONFIG among them) 8, CAN FD frames 64 bytes (with bit-rate switch).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import tbm_schema

REPO = Path(__file__).resolve().parents[1]
DBC_PATH = REPO / "firmware" / "proto" / "tbm.dbc"

SCHEMA = tbm_schema.load()
PROTO: dict[str, Any] = SCHEMA.proto

AGENTS = SCHEMA.limit("TBM_BUS_MAX_AGENTS")
SUPERVISOR = "SUPERVISOR"
AGENT_NODES = [f"AGENT{a}" for a in range(AGENTS)]
NODES = [SUPERVISOR, *AGENT_NODES]

# Values per frame of the chunked messages (bytes 4..len-1, 16 bit each).
VALUES_CLASSIC = SCHEMA.limit("TBM_PROTO_VALUES_CLASSIC")
VALUES_FD = SCHEMA.limit("TBM_PROTO_VALUES_FD")
MAX_MOTORS = SCHEMA.limit("TBM_MAX_MOTORS")   # motors the MEAS layout can carry (the default maximum)
VERSION = SCHEMA.limit("TBM_PROTO_VERSION")
CONFIG_PERIOD = SCHEMA.limit("TBM_PROTO_CONFIG_PERIOD")   # samples between two CONFIG frames
# The cycle of the cyclic messages: the schema's default sample time Ts (a machine file may set another Ts;
# its frames then cycle at that Ts, which a DBC cannot know).
_TS_DEFAULT = next(s.default for s in SCHEMA.settings if s.name == "Ts_s")
assert isinstance(_TS_DEFAULT, float), "the schema's Ts_s default is a number"
TS_MS = 1e3 * _TS_DEFAULT

# How each layout is sent (GenMsgSendType, GenMsgCycleTime): the samples between two frames of the message
# (None: event-driven, no cycle time). SYNC, MEAS, SETPOINT and STATUS (one page per agent) go out every
# sample, CONFIG every TBM_PROTO_CONFIG_PERIOD samples. SEQ is sent on the upstream agent's sequence, 1..p_max
# times a sample and never in decentralized or centralized coordination: triggered, not periodic. TRIP, FAULT
# and RESET are events.
SEND_PERIOD_SAMPLES: dict[str, int | None] = {
    "sync": 1, "meas": 1, "setpoint": 1, "status": 1, "config": CONFIG_PERIOD,
    "seq": None, "fault": None, "reset": None,
}
SEND_TYPES = ("Cyclic", "Event")


def _factor(name: str) -> float:
    """Scaling of a physical value (offset 0); the schema's [proto.scaling] says why."""
    return tbm_schema.number(PROTO["scaling"][name]["factor"], f"proto.scaling.{name}")


OMEGA_M_FACTOR = _factor("omega_m")
OMEGA_P_FACTOR = _factor("omega_p")
LOAD_FACTOR = _factor("load")
Z_FACTOR = _factor("z")
SETPOINT_FACTOR = _factor("setpoint")
DRIVE_TORQUE_FACTOR = _factor("drive_torque")

# Value tables: the C enums, in their order (tbm_fault_t, tbm_mode_t)
FAULT_CODES = [v.name for v in SCHEMA.enum("fault").values]
RESET_REASONS = [v.name for v in SCHEMA.enum("reset_reason").values]
MODES = [v.name for v in SCHEMA.enum("mode").values]
SEVERITY = list(PROTO["severity"])


@dataclass(frozen=True)
class Sig:
    name: str
    start: int
    length: int
    signed: bool = False
    factor: float = 1.0
    offset: float = 0.0
    unit: str = ""
    mux: int | None = None         # multiplexed signal: present when the multiplexer has this value
    multiplexer: bool = False      # the multiplexer switch itself
    comment: str = ""
    choices: tuple[str, ...] = ()
    raw_max: int | None = None     # narrower than the bit field (the defined chunks / pages)
    values: tuple[tuple[int, str], ...] = ()   # a value table with gaps (raw value, name)

    def raw_range(self) -> tuple[int, int]:
        if self.signed:
            return -(1 << (self.length - 1)), (1 << (self.length - 1)) - 1
        hi = (1 << self.length) - 1
        return 0, hi if self.raw_max is None else min(hi, self.raw_max)

    def phys_range(self) -> tuple[float, float]:
        lo, hi = self.raw_range()
        return _clean(lo * self.factor + self.offset), _clean(hi * self.factor + self.offset)


@dataclass(frozen=True)
class Msg:
    name: str
    frame_id: int
    length: int
    fd: bool
    sender: str
    receivers: tuple[str, ...]
    signals: tuple[Sig, ...]
    comment: str
    cycle_ms: int | None = None    # GenMsgCycleTime; None: an event message (GenMsgSendType Event)


def _clean(x: float) -> float:
    """Round away binary noise (32767 * 0.001 -> 32.767)."""
    return float(f"{x:.12g}")


def _num(x: float) -> str:
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))


# -- signal groups -----------------------------------------------------------------------------

CRC_COMMENT = ("E2E CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xor-out 0xFF) over the 11-bit identifier "
               "(2 bytes, little endian) followed by bytes 1..len-1.")
ALIVE_COMMENT = ("E2E alive counter, incremented mod 16 per identifier for every frame sent; the receiver "
                 "rejects a repeated counter (delta 0) and a jump of more than 3, then resynchronises.")
SAMPLE8_COMMENT = ("Low 8 bits of the sample counter of the SYNC this frame belongs to; the receiver rejects "
                   "a sample older than its own (8-bit wrap-aware compare).")


def head(nibble: list[Sig] | None = None, sample16: bool = False) -> list[Sig]:
    sigs = [Sig("Crc", 0, 8, comment=CRC_COMMENT), Sig("Alive", 8, 4, comment=ALIVE_COMMENT)]
    sigs += nibble or []
    if sample16:
        sigs.append(Sig("Sample", 16, 16, comment="Sample counter k (16 bit, wraps); SYNC starts sample k."))
    else:
        sigs.append(Sig("Sample", 16, 8, comment=SAMPLE8_COMMENT))
    return sigs


def slots(prefix: str, count: int, first_bit: int, comment: str, **kw: object) -> list[Sig]:
    """count generic 16-bit value slots; the comment goes on slot 0 only (the file stays small)."""
    first = f"{comment} Slots {prefix}1..{prefix}{count - 1} likewise." if count > 1 else comment
    return [Sig(f"{prefix}{i}", first_bit + 16 * i, 16, comment=first if i == 0 else "", **kw)  # type: ignore[arg-type]
            for i in range(count)]


def sync_signals() -> list[Sig]:
    return head([Sig("Reset", 12, 1, comment="1: restart; agents re-initialise bumplessly from the next "
                                              "measurement. A SYNC with Reset is accepted whatever its sample.")],
                sample16=True)


def config_signals() -> list[Sig]:
    return head() + [
        Sig("Version", 24, 8, comment="Protocol version of the sender (tbm_proto.h TBM_PROTO_VERSION)."),
        Sig("Hash", 32, 32, comment=("Configuration hash the supervisor expects: tbm_proto_config_hash() of the "
                                     "agents' tbm_agent_config_hash (drive parameters and controller settings) "
                                     "and the protocol version. An agent whose own hash differs sends FAULT "
                                     "CONFIG and stays off until a CONFIG with its hash arrives.")),
    ]


def fault_signals() -> list[Sig]:
    return head([Sig("Severity", 12, 4, comment="0: fault (reported, the sender keeps running); 1: trip "
                                                 "(stop the drives now).", choices=tuple(SEVERITY))]) + [
        Sig("Code", 24, 8, comment="tbm_fault_t.", choices=tuple(FAULT_CODES)),
        Sig("Detail", 32, 16, comment="Code-specific detail (e.g. the agent that timed out)."),
    ]


def reset_signals() -> list[Sig]:
    return head() + [
        Sig("Reason", 24, 8, comment=("Why the trip is cleared (tbm_reset_reason_t); 0 (no reason) is ignored: "
                                      "a latched trip is only cleared with a reason."), choices=tuple(RESET_REASONS)),
        Sig("Detail", 32, 16, comment="Reason-specific detail (e.g. the operator's id), logged by the agents."),
    ]


def meas_signals(fd: bool) -> list[Sig]:
    """MEAS: omega_m, reference, T_L, then per motor i its pinion speed and its drive's measured
    torque (interleaved, so that the first values of any n sit where the DBC of TBM_MAX_MOTORS
    motors puts them: a right-sized last chunk just ends early)."""
    values = 3 + 2 * MAX_MOTORS
    chunks = (values + VALUES_FD - 1) // VALUES_FD if fd else 2 + MAX_MOTORS
    chunk = Sig("Chunk", 24, 8, multiplexer=True, raw_max=chunks - 1,
                comment=("Chunk index. Classic: 0 = omega_m, reference; 1 = T_L; 2 + i = omega_p[i], "
                         "drive torque[i]. FD: the values omega_m, reference, T_L, omega_p[0], "
                         "drive torque[0], omega_p[1], ... in this order, 30 per chunk."))
    wm = dict(signed=True, factor=OMEGA_M_FACTOR, unit="rad/s")
    wp = dict(signed=True, factor=OMEGA_P_FACTOR, unit="rad/s")
    tl = dict(signed=True, factor=LOAD_FACTOR, unit="N.m")
    td = dict(signed=True, factor=DRIVE_TORQUE_FACTOR, unit="N.m", values=((-32768, "NotMeasured"),))
    order: list[tuple[str, dict[str, object], str]] = [
        ("OmegaM", wm, "Measured cutterhead speed omega_m."),
        ("OmegaRef", wm, "Reference omega_m^r from the optimisation layer."),
        ("LoadTorque", tl, "Measured load torque T_L on the cutterhead (opposes the rotation)."),
    ]
    for i in range(MAX_MOTORS):
        order += [(f"OmegaP{i}", wp, f"Measured pinion speed omega_p,{i} (motor {i})."),
                  (f"DriveTorque{i}", td, f"Measured torque of motor {i}'s drive (its actual torque, what the "
                                          "nodes' trip rule checks); raw -32768: not measured.")]
    sigs = head() + [chunk]
    if fd:
        for g, (name, kw, com) in enumerate(order):
            c, j = divmod(g, VALUES_FD)
            sigs.append(Sig(name, 32 + 16 * j, 16, mux=c, comment=com, **kw))  # type: ignore[arg-type]
    else:
        placed = [(0, 0, order[0]), (0, 1, order[1]), (1, 0, order[2])]
        placed += [(2 + (g - 3) // 2, (g - 3) % 2, order[g]) for g in range(3, values)]
        for c, j, (name, kw, com) in placed:
            sigs.append(Sig(name, 32 + 16 * j, 16, mux=c, comment=com, **kw))  # type: ignore[arg-type]
    return sigs


def seq_signals(fd: bool) -> list[Sig]:
    n = VALUES_FD if fd else VALUES_CLASSIC
    return head([Sig("Iteration", 12, 4, comment="Coordination iteration p (1..15) of this sequence.")]) + [
        Sig("Chunk", 24, 5, comment=f"Chunk c: values [{n}c .. {n}c+{n - 1}] of the sequence (block-major)."),
        Sig("Converged", 29, 1, comment="Sender's ||u^p - u^(p-1)||_inf <= eps."),
        Sig("Substituted", 30, 1, comment="Sender used a substituted (shifted) upstream sequence."),
        Sig("Final", 31, 1, comment="Sender stops iterating after this sequence."),
    ] + slots("Z", n, 32, factor=Z_FACTOR,
              comment="Scaled torque z = T / T_max in [0, 1] (the QP variable); 1/65535 per bit.")


def setpoint_signals(fd: bool) -> list[Sig]:
    n = VALUES_FD if fd else VALUES_CLASSIC
    return head() + [
        Sig("Chunk", 24, 8, raw_max=(MAX_MOTORS + n - 1) // n - 1,
            comment=f"Chunk c: setpoints [{n}c .. {n}c+{n - 1}] of the agent's own motors in ascending motor order."),
    ] + slots("T", n, 32, signed=True, factor=SETPOINT_FACTOR, unit="N.m",
              comment="Applied torque setpoint to the motor drive.")


def status_signals() -> list[Sig]:
    """The STATUS pages of the schema ([[proto.status]]): page = the multiplexer value."""
    pages = max(int(d["page"]) for d in PROTO["status"]) + 1
    if pages != SCHEMA.limit("TBM_PROTO_STATUS_PAGES"):
        raise SystemExit(f"the schema's STATUS signals use {pages} pages, TBM_PROTO_STATUS_PAGES is "
                         f"{SCHEMA.limit('TBM_PROTO_STATUS_PAGES')}")
    sigs = head() + [Sig("Page", 24, 8, multiplexer=True, raw_max=pages - 1,
                         comment=f"Status page 0..{pages - 1} (one page per agent per sample).")]
    for d in PROTO["status"]:
        kw: dict[str, Any] = {}
        if "scaling" in d:
            sc = PROTO["scaling"][d["scaling"]]
            kw["factor"] = tbm_schema.number(sc["factor"], d["signal"])
            kw["unit"] = sc["unit"]
        if "unit" in d:
            kw["unit"] = d["unit"]
        if "choices" in d:
            kw["choices"] = tuple(v.name for v in SCHEMA.enum(d["choices"]).values)
        sigs.append(Sig(d["signal"], int(d["start"]), int(d["length"]), mux=int(d["page"]), comment=d["comment"], **kw))
    return sigs


# -- messages (identifier plan: lower = higher priority = more critical) ---------------------------

_LAYOUTS = {"fault": lambda fd: fault_signals(), "config": lambda fd: config_signals(),
            "sync": lambda fd: sync_signals(), "reset": lambda fd: reset_signals(), "meas": meas_signals, "seq": seq_signals,
            "setpoint": setpoint_signals, "status": lambda fd: status_signals()}


def cycle_ms(layout: str) -> int | None:
    """GenMsgCycleTime of a message of this layout, ms (None: an event message); a layout not classified in
    SEND_PERIOD_SAMPLES is an error, so that a new message cannot go out without a send type."""
    if layout not in SEND_PERIOD_SAMPLES:
        raise SystemExit(f"layout {layout!r} has no send type: add it to SEND_PERIOD_SAMPLES in tools/gen_dbc.py")
    period = SEND_PERIOD_SAMPLES[layout]
    return None if period is None else int(round(period * TS_MS))


# The CANopen DBCs (one per bus kind: the classic and the FD variants share their identifiers there)
# use the CANopen profile's default plan (the schema's TBM_CANOPEN_* limits; tbm_proto_plan_default):
# class base + the sender's node-ID. Other node-IDs or bases (the can_* settings) need other DBCs.
PLANS = ("legacy", "canopen-classic", "canopen-fd")
CANOPEN_DBC = {"canopen-classic": REPO / "firmware" / "proto" / "tbm_canopen.dbc",
               "canopen-fd": REPO / "firmware" / "proto" / "tbm_canopen_fd.dbc"}
CO_SUPERVISOR = SCHEMA.limit("TBM_CANOPEN_SUPERVISOR_NODE_DEFAULT")
CO_NODE0 = SCHEMA.limit("TBM_CANOPEN_NODE_DEFAULT")
CO_HEARTBEAT_MS = SCHEMA.limit("TBM_CANOPEN_HEARTBEAT_DEFAULT_MS")   # the heartbeats' GenMsgCycleTime
NMT_STATE_CODES = ((0x00, "BOOTUP"), (0x04, "STOPPED"), (0x05, "OPERATIONAL"), (0x7F, "PRE_OPERATIONAL"))
NMT_COMMANDS = ((0x01, "START"), (0x02, "STOP"), (0x80, "ENTER_PRE_OPERATIONAL"), (0x81, "RESET_NODE"),
                (0x82, "RESET_COMMUNICATION"))


def _class(name: str) -> str:
    """The message class (tbm_msg_type_t name) of a schema message: SEQ_FD -> SEQ."""
    return name.removesuffix("_FD")


def _canopen_services(agents: tuple[str, ...]) -> list[Msg]:
    """The CiA 301 frames: NMT and SYNC of the supervisor, EMCY and heartbeat of every agent node."""
    out = [Msg("NMT", 0x000, 2, False, SUPERVISOR, agents,
               (Sig("Command", 0, 8, comment="NMT command specifier.", values=NMT_COMMANDS),
                Sig("NodeId", 8, 8, comment="Addressed node-ID, 0: all nodes.")),
               "CiA 301 NMT node control (the supervisor starts the nodes before every CONFIG)."),
           Msg("CO_SYNC", 0x080, 1, False, SUPERVISOR, agents,
               (Sig("Counter", 0, 8, comment="Synchronous counter 1..240 (k mod 240 + 1)."),),
               "CiA 301 SYNC, 1 byte with the counter, before the sample's SYNC message.", cycle_ms("sync"))]
    for a in range(AGENTS):
        node = CO_NODE0 + a
        out.append(Msg(f"EMCY_{a}", 0x080 + node, 8, False, f"AGENT{a}", (SUPERVISOR,),
                       (Sig("ErrorCode", 0, 16, comment="CiA 301 emergency error code (the schema's emcy)."),
                        Sig("ErrorRegister", 16, 8, comment="Error register (object 0x1001)."),
                        Sig("FaultCode", 24, 8, comment="Manufacturer-specific: the project's fault code.",
                            choices=tuple(FAULT_CODES)),
                        Sig("Severity", 32, 8, comment="Manufacturer-specific: 1 trip, 0 fault.",
                            choices=tuple(SEVERITY)),
                        Sig("Detail", 40, 16, comment="Manufacturer-specific: the fault's detail.")),
                       f"CiA 301 EMCY of agent {a} (node-ID {node}) with each FAULT or TRIP it sends."))
        out.append(Msg(f"HEARTBEAT_{a}", 0x700 + node, 1, False, f"AGENT{a}", (SUPERVISOR,),
                       (Sig("State", 0, 8, comment="NMT state (0 boot-up).", values=NMT_STATE_CODES),),
                       f"CiA 301 heartbeat / boot-up of agent {a} (node-ID {node}).", CO_HEARTBEAT_MS))
    return out


# The CiA 402 drives (the schema's [[proto.cia402]], the one source of tbm_cia402.c's PDO layouts): RPDO1 and
# TPDO1 of every motor's drive at the default node-IDs drive_node_id_base + motor (0-based), in the CANopen
# DBCs (a drive is a CANopen device; the legacy DBC is the codec's source, whose frames all carry the E2E
# header). The RPDO's sender is the agent that owns the motor, which the partition decides: Vector__XXX.
CIA402: list[dict[str, Any]] = list(PROTO.get("cia402", []))
DRIVE_NODE0 = int(next(s.default for s in SCHEMA.settings if s.name == "drive_node_id_base"))
DRIVE_NODES = [f"DRIVE{m}" for m in range(MAX_MOTORS)]
NO_NODE = "Vector__XXX"   # the DBC convention for a sender no node of the file stands for
if DRIVE_NODE0 + MAX_MOTORS - 1 > 127:   # CiA 301 node-IDs are 1..127
    raise SystemExit("the drives' default node-IDs leave 1..127")


def cia402_signals(d: dict[str, Any]) -> tuple[Sig, ...]:
    """The signals of one [[proto.cia402]] PDO (bytes, CiA 301 data types; tools/tbm_schema.py checked them)."""
    out = []
    for sg in d["signal"]:
        bits, signed, _ = tbm_schema.CIA402_TYPES[sg["type"]]
        out.append(Sig(sg["name"], 8 * int(sg["byte"]), bits, signed=signed,
                       factor=_clean(1.0 / int(sg["per_unit"])) if "per_unit" in sg else 1.0, unit=sg.get("unit", ""),
                       comment=sg["comment"], values=tuple((int(v["value"]), v["name"]) for v in sg.get("values", ()))))
    return tuple(out)


def _cia402_messages() -> list[Msg]:
    out = []
    for d in CIA402:
        base, length = SCHEMA.limit(f"TBM_CIA402_{d['cob']}_BASE"), SCHEMA.limit(f"TBM_CIA402_{d['pdo']}_LEN")
        sigs = cia402_signals(d)
        cycle = int(round(int(d["cycle"]) * TS_MS))
        for m in range(MAX_MOTORS):
            node = DRIVE_NODE0 + m
            if d["sender"] == "agent":
                sender, receivers = NO_NODE, (DRIVE_NODES[m],)
            elif d["sender"] == "drive":
                sender, receivers = DRIVE_NODES[m], (SUPERVISOR, *AGENT_NODES)
            else:
                raise SystemExit(f"proto.cia402 {d['pdo']}: sender must be agent or drive, got {d['sender']!r}")
            out.append(Msg(f"DRIVE_{d['cob']}_{m}", base + node, length, False, sender, receivers, sigs,
                           d["comment"].format(m=m, id=node), cycle))
    return out


def messages(plan: str = "legacy") -> list[Msg]:
    """The schema's [[proto.message]]s: the supervisor's, and the per-agent ones for every agent, under
    the legacy plan (the schema's identifiers) or the CANopen default plan of a bus kind."""
    others = lambda a: tuple(n for n in NODES if n != f"AGENT{a}")  # noqa: E731
    agents = tuple(AGENT_NODES)
    canopen = plan != "legacy"
    out = _canopen_services(agents) + _cia402_messages() if canopen else []
    for d in PROTO["message"]:
        fd = bool(d.get("fd", False))
        sigs = tuple(_LAYOUTS[d["layout"]](fd))
        cycle = cycle_ms(d["layout"])
        if canopen and d["layout"] in ("meas", "seq", "setpoint") and fd != (plan == "canopen-fd"):
            continue   # the other bus kind's variant: the same identifier
        base = SCHEMA.limit(f"TBM_CANOPEN_BASE_{_class(d['name'])}") if canopen else int(d["id"])
        if not d.get("per_agent", False):
            out.append(Msg(d["name"], base + (CO_SUPERVISOR if canopen else 0), int(d["length"]), fd, SUPERVISOR,
                           agents, sigs, d["comment"], cycle))
            continue
        for a in range(AGENTS):
            receivers = (SUPERVISOR,) if d["layout"] == "status" else others(a)
            out.append(Msg(f"{d['name']}_{a}", base + (CO_NODE0 + a if canopen else a), int(d["length"]), fd,
                           f"AGENT{a}", receivers, sigs, d["comment"].format(a=a), cycle))
    ids = [m.frame_id for m in out]
    if len(set(ids)) != len(ids) or max(ids) > 0x7FF:
        raise SystemExit("the schema's message identifiers overlap or exceed 11 bits")
    return sorted(out, key=lambda m: m.frame_id)


# -- DBC text ------------------------------------------------------------------------------------

def _q(s: str) -> str:
    return '"' + s.replace('"', "'") + '"'


def render(plan: str = "legacy") -> str:
    msgs = messages(plan)
    what = {"legacy": "", "canopen-classic": ", CANopen plan, classic CAN", "canopen-fd": ", CANopen plan, CAN FD"}
    lines = [
        f'VERSION "tbm-proto {VERSION}{what[plan]} (generated by tools/gen_dbc.py; do not edit)"',
        "",
        "",
        "NS_ :",
        *[f"\t{k}" for k in ("NS_DESC_", "CM_", "BA_DEF_", "BA_", "VAL_", "CAT_DEF_", "CAT_", "FILTER",
                              "BA_DEF_DEF_", "EV_DATA_", "ENVVAR_DATA_", "SGTYPE_", "SGTYPE_VAL_",
                              "BA_DEF_SGTYPE_", "BA_SGTYPE_", "SIG_TYPE_REF_", "VAL_TABLE_", "SIG_GROUP_",
                              "SIG_VALTYPE_", "SIGTYPE_VALTYPE_", "BO_TX_BU_", "BA_DEF_REL_", "BA_REL_",
                              "BA_DEF_DEF_REL_", "BU_SG_REL_", "BU_EV_REL_", "BU_BO_REL_", "SG_MUL_VAL_")],
        "",
        "BS_:",
        "",
        "BU_: " + " ".join(NODES + (DRIVE_NODES if plan != "legacy" else [])),
        "",
        "",
    ]
    for m in msgs:
        lines.append(f"BO_ {m.frame_id} {m.name}: {m.length} {m.sender}")
        for s in m.signals:
            mux = " M" if s.multiplexer else (f" m{s.mux}" if s.mux is not None else "")
            lo, hi = s.phys_range()
            sign = "-" if s.signed else "+"
            lines.append(f" SG_ {s.name}{mux} : {s.start}|{s.length}@1{sign} ({_num(s.factor)},{_num(s.offset)}) "
                         f"[{_num(lo)}|{_num(hi)}] {_q(s.unit)} {','.join(m.receivers)}")
        lines.append("")
    lines.append("")
    lines.append('CM_ "TBM cutterhead drive controller: SYNC, measurements, torque-sequence exchange, '
                 'setpoints, status, faults. See docs/protocol.md. '
                 # DBC has no free comments: the licence tag is in the network comment (tools/check_spdx.py).
                 'SPDX-License-Identifier: Apache-2.0";')
    lines.append(f'CM_ BU_ {SUPERVISOR} "HIL harness / supervisor: SYNC, measurements, trips; receives '
                 'setpoints, status, faults.";')
    for a in range(AGENTS):
        ids = ", ".join(f"0x{m.frame_id:03X}" for m in msgs if m.sender == f"AGENT{a}")
        node = f"CANopen node-ID {CO_NODE0 + a}, " if plan != "legacy" else ""
        lines.append(f'CM_ BU_ AGENT{a} "MPC agent {a} ({node}identifiers {ids}).";')
    if plan != "legacy":
        for m, name in enumerate(DRIVE_NODES):
            lines.append(f'CM_ BU_ {name} "CiA 402 drive of motor {m} (node-ID {DRIVE_NODE0 + m}, the default '
                         'drive_node_id_base + motor; cyclic synchronous torque).";')
    for m in msgs:
        lines.append(f"CM_ BO_ {m.frame_id} {_q(m.comment)};")
        for s in m.signals:
            if s.comment:
                lines.append(f"CM_ SG_ {m.frame_id} {s.name} {_q(s.comment)};")
    frame_formats = ",".join(_q(x) for x in (
        "StandardCAN", "ExtendedCAN", "reserved", "J1939PG", *["reserved"] * 10, "StandardCAN_FD", "ExtendedCAN_FD"))
    lines += [
        'BA_DEF_  "BusType" STRING ;',
        'BA_DEF_  "DBName" STRING ;',
        f"BA_DEF_ BO_  \"VFrameFormat\" ENUM  {frame_formats};",
        'BA_DEF_ BO_  "CANFD_BRS" ENUM  "0","1";',
        'BA_DEF_ BO_  "GenMsgCycleTime" INT 0 65535;',
        'BA_DEF_ BO_  "GenMsgSendType" ENUM  ' + ",".join(_q(x) for x in SEND_TYPES) + ";",
        'BA_DEF_DEF_  "BusType" "CAN FD";',
        'BA_DEF_DEF_  "DBName" "";',
        'BA_DEF_DEF_  "VFrameFormat" "StandardCAN";',
        'BA_DEF_DEF_  "CANFD_BRS" "1";',
        'BA_DEF_DEF_  "GenMsgCycleTime" 0;',
        f'BA_DEF_DEF_  "GenMsgSendType" {_q(SEND_TYPES[1])};',
        'BA_ "BusType" "CAN FD";',
        'BA_ "DBName" "tbm";',
    ]
    for m in msgs:
        if m.fd:
            lines.append(f'BA_ "VFrameFormat" BO_ {m.frame_id} 14;')
            lines.append(f'BA_ "CANFD_BRS" BO_ {m.frame_id} 1;')
    for m in msgs:
        # the event messages keep the defaults (Event, no cycle time)
        if m.cycle_ms is not None:
            lines.append(f'BA_ "GenMsgSendType" BO_ {m.frame_id} {SEND_TYPES.index("Cyclic")};')
            lines.append(f'BA_ "GenMsgCycleTime" BO_ {m.frame_id} {m.cycle_ms};')
    for m in msgs:
        for s in m.signals:
            if s.choices or s.values:
                table = s.values or tuple(enumerate(s.choices))
                vals = " ".join(f"{i} {_q(c)}" for i, c in table)
                lines.append(f"VAL_ {m.frame_id} {s.name} {vals} ;")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None,
                    help=f"output file of --plan (default: {DBC_PATH}; with no --plan: all three DBCs)")
    ap.add_argument("--plan", choices=PLANS, default=None,
                    help="legacy (tbm.dbc, the codec's source), canopen-classic (tbm_canopen.dbc), canopen-fd "
                         "(tbm_canopen_fd.dbc); default: all three")
    ap.add_argument("--check", action="store_true", help="only compare with the output; exit 1 if it differs")
    args = ap.parse_args(argv)
    plans = [args.plan] if args.plan else ([] if args.out else list(PLANS))
    if args.out and not args.plan:
        plans = ["legacy"]
    rc = 0
    for plan in plans:
        out = args.out or (DBC_PATH if plan == "legacy" else CANOPEN_DBC[plan])
        text = render(plan)
        if args.check:
            old = out.read_text(encoding="ascii") if out.exists() else ""
            if old != text:
                print(f"{out} is stale: run tools/gen_dbc.py", file=sys.stderr)
                rc = 1
            else:
                print(f"{out} is up to date")
            continue
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text, encoding="ascii")
        print(f"wrote {out} ({len(messages(plan))} messages)")
    return rc


if __name__ == "__main__":
    sys.exit(main())
