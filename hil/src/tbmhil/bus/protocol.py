# SPDX-License-Identifier: Apache-2.0
"""CAN protocol of the controller for the HIL harness: frames of firmware/proto/tbm.dbc.

The protocol exists once, in the C library (tbm_proto.h, whose codec is generated from the DBC;
the identifiers come from the identifier plan, tbm_canopen.h, by default the CANopen plan):
the harness packs every frame with it (Encoder) and checks and decodes every received frame with
it (Receiver), through the binding. cantools reads the same DBC as an independent decoder, for
logs and for the tests (decode(); `python -m cantools decode firmware/proto/tbm.dbc < run.log`; the
logs are written by python-can's writers, tbmhil.bus.canlog).

Logical content (Message) is the same as the C side's tbm_msg_t: type, source, fd, sample, chunk,
iteration, flags, values (physical units; SEQ: scaled torque z), code, detail, status.

    enc = Encoder()
    frames = [enc.sync(k), *enc.meas("fd", k, omega_m, ref, load, omega_p)]
    rx = Receiver(); verdict, msg = rx.accept(frame, current_sample=k)
    can_msg = frames[0].to_can()          # python-can; Frame.from_can(can_msg) back
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Sequence

import can
import cantools
import cantools.database

from .. import _resources
from .. import _schema as schema
from ..control import native

# The protocol's names and constants are the schema's (firmware/schema/tbm.toml), as the DBC's are.
KINDS = schema.BUS_KIND_NAMES
SUPERVISOR = schema.PROTO_SUPERVISOR
AGENTS = schema.BUS_MAX_AGENTS
STATUS_PAGES = schema.PROTO_STATUS_PAGES
RX_CLASSES = schema.RX_CLASS_NAMES
FAULT_CODES = schema.FAULT_NAMES

# Flags of tbm_msg_t (SEQ, SYNC)
SEQ_FLAG_CONVERGED = schema.SEQ_FLAG_CONVERGED
SEQ_FLAG_SUBSTITUTED = schema.SEQ_FLAG_SUBSTITUTED
SEQ_FLAG_FINAL = schema.SEQ_FLAG_FINAL
SYNC_FLAG_RESET = schema.SYNC_FLAG_RESET


_AGENT_SUFFIX = re.compile(r"^(?P<layout>[A-Z_]+?)_(?P<agent>\d+)$")
_LAYOUT_TYPE = {"TRIP": "trip", "FAULT": "fault", "RESET": "reset", "CONFIG": "config", "SYNC": "sync",
                "MEAS": "meas", "MEAS_FD": "meas",
                "SEQ": "seq", "SEQ_FD": "seq", "SETPOINT": "setpoint", "SETPOINT_FD": "setpoint",
                "STATUS": "status"}
# STATUS page signals -> tbm_status_t fields; rejects by tbm_rx_class_t name (the schema's status pages)
_STATUS_FIELDS = {sig: f for sig, f in schema.STATUS_SIGNALS.items() if not f.startswith("rejects.")}
_STATUS_REJECTS = {sig: f.removeprefix("rejects.") for sig, f in schema.STATUS_SIGNALS.items()
                   if f.startswith("rejects.")}


def dbc_path() -> Path:
    """$TBM_DBC, else the package's copy, else firmware/proto/tbm.dbc of the checkout (tbmhil._resources)."""
    return _resources.dbc_path()


@lru_cache(maxsize=None)
def database(path: str | None = None) -> cantools.database.can.Database:
    """The protocol's DBC, loaded strictly (cached)."""
    db = cantools.database.load_file(str(path or dbc_path()), strict=True)
    assert isinstance(db, cantools.database.can.Database)
    return db


# -- frames ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Frame:
    """One CAN frame: 11-bit identifier, payload, FD flag (FD frames use the bit-rate switch)."""

    id: int
    data: bytes
    fd: bool = False
    extended: bool = False

    def raw(self) -> native.RawFrame:
        """The C view; an extended identifier gets bit 31 so that the C receiver never matches it."""
        return native.RawFrame(self.id | (0x80000000 if self.extended else 0), bytes(self.data), self.fd)

    def to_can(self, timestamp: float = 0.0, channel: str | None = None) -> can.Message:
        """python-can message (is_fd and bitrate_switch set for FD frames)."""
        return can.Message(timestamp=timestamp, arbitration_id=self.id, is_extended_id=self.extended,
                           is_fd=self.fd, bitrate_switch=self.fd, data=self.data, channel=channel)

    @classmethod
    def from_can(cls, msg: can.Message) -> Frame:
        return cls(int(msg.arbitration_id), bytes(msg.data), bool(msg.is_fd), bool(msg.is_extended_id))

    def to_socketcan(self) -> bytes:
        """struct can_frame (16 bytes) / struct canfd_frame (72 bytes, CANFD_BRS) of linux/can.h."""
        can_id = self.id | (0x80000000 if self.extended else 0)
        if self.fd:
            return struct.pack("=IBBBB64s", can_id, len(self.data), 0x01, 0, 0, self.data.ljust(64, b"\0"))
        return struct.pack("=IBBBB8s", can_id, len(self.data), 0, 0, 0, self.data.ljust(8, b"\0"))

    @classmethod
    def from_socketcan(cls, b: bytes) -> Frame:
        can_id, length, _flags, _r0, _r1 = struct.unpack_from("=IBBBB", b)
        ext = bool(can_id & 0x80000000)
        return cls(can_id & (0x1FFFFFFF if ext else 0x7FF), bytes(b[8:8 + length]), len(b) == 72, ext)



def crc8(frame_id: int, data: bytes) -> int:
    """The E2E CRC of a frame, computed by the C library (tbm_proto_crc8)."""
    return native.crc8(frame_id, data)


def message_name(msg_type: str, kind: str = "classic", source: int = SUPERVISOR) -> str:
    """DBC message name of a logical message (e.g. ("seq", "fd", 3) -> "SEQ_FD_3")."""
    fd = kind == "fd"
    if kind not in KINDS:
        raise ValueError(f"unknown bus kind {kind!r}")
    if msg_type in ("trip", "fault"):
        return "TRIP" if source == SUPERVISOR else f"FAULT_{int(source)}"
    if msg_type == "sync":
        return "SYNC"
    if msg_type == "config":
        return "CONFIG"
    if msg_type == "reset":
        return "RESET"
    if msg_type == "meas":
        return "MEAS_FD" if fd else "MEAS"
    if msg_type in ("seq", "setpoint"):
        return f"{msg_type.upper()}{'_FD' if fd else ''}_{int(source)}"
    if msg_type == "status":
        return f"STATUS_{int(source)}"
    raise ValueError(f"unknown message type {msg_type!r}")


def message_type(name: str) -> str:
    """The logical type (MSG_TYPES) of a DBC message name."""
    return _LAYOUT_TYPE[_layout(name)[0]]


def _layout(name: str) -> tuple[str, int]:
    mo = _AGENT_SUFFIX.match(name)
    return (mo["layout"], int(mo["agent"])) if mo else (name, SUPERVISOR)


@lru_cache(maxsize=None)  # per message of the one loaded database: computed once, not per frame
def _slots(msg: cantools.database.can.Message, prefix: str) -> tuple[Any, ...]:
    sigs = [s for s in msg.signals if re.fullmatch(prefix + r"\d+", s.name)]
    return tuple(sorted(sigs, key=lambda s: int(s.name[len(prefix):])))


@lru_cache(maxsize=None)
def _not_measured(sig: Any, value: float) -> bool:
    """A drive torque at its lowest raw value (the DBC's NotMeasured): the C decoder's NaN."""
    return bool(sig.name.startswith("DriveTorque") and
                round((value - sig.offset) / sig.scale) == -(1 << (sig.length - 1)))


def _mux_signals(msg: cantools.database.can.Message, value: int) -> tuple[Any, ...]:
    sigs = [s for s in msg.signals if s.multiplexer_ids is not None and value in s.multiplexer_ids]
    return tuple(sorted(sigs, key=lambda s: s.start))


# -- messages ----------------------------------------------------------------------------------------


def _empty_status() -> dict[str, Any]:
    st: dict[str, Any] = {f: 0 for f in native.STATUS_FIELDS}
    st["conv_residual_Nm"] = 0.0
    st["qp_residual"] = 0.0
    st["rejects"] = [0] * len(RX_CLASSES)
    return st


@dataclass
class Message:
    """Logical content of one frame, as tbm_msg_t (values in physical units)."""

    type: str
    source: int
    fd: bool
    sample: int
    chunk: int = 0
    iteration: int = 0
    flags: int = 0
    values: list[float] = field(default_factory=list)
    code: int = 0
    detail: int = 0
    status: dict[str, Any] = field(default_factory=_empty_status)
    name: str = ""
    signals: dict[str, float] = field(default_factory=dict)   # the DBC signals (decode() only)
    version: int = 0          # CONFIG
    hash: int = 0             # CONFIG


def padded(data: bytes, m: cantools.database.can.Message) -> bytes:
    """A right-sized FD frame (MEAS_FD, SEQ_FD, SETPOINT_FD: the smallest FD length holding the chunk's
    values, docs/protocol.md) padded with zeros to the DBC length, as cantools decodes it; other frames
    unchanged (cantools rejects a wrong length)."""
    if m.is_fd and len(data) < m.length:
        return bytes(data) + bytes(m.length - len(data))
    return bytes(data)


@lru_cache(maxsize=None)
def _default_plan() -> Any:
    return native.default_plan()


def message_of(frame: Frame, plan: Any = None) -> str:
    """The DBC message name of a frame under an identifier plan (None: the CANopen default plan):
    the C plan (tbm_proto_plan_find) names the message class and sender, the frame's FD flag the
    variant where both share the identifier. The DBC holds the layouts (under the legacy
    identifiers). KeyError for an identifier the plan does not have."""
    hit = native.plan_find(plan if plan is not None else _default_plan(), frame.id, frame.fd)
    if hit is None or frame.extended:
        raise KeyError(f"identifier 0x{frame.id:03X} is not in the plan")
    t, src, fd = hit
    return message_name(t, "fd" if fd else "classic", src)


def service(frame: Frame) -> tuple[str, int]:
    """The CiA 301 service frame kind of a frame (native.CO_FRAMES: 'none' for the plan's frames)
    and its node-ID (EMCY, heartbeat), by the C library (tbm_canopen_classify)."""
    if frame.extended:
        return "none", 0
    return native.co_classify(frame.id)


def decode(frame: Frame, plan: Any = None) -> Message:
    """Decode a frame of the plan (None: the CANopen default plan) with the DBC into its logical
    content (no E2E checks; see Receiver)."""
    db = database()
    m = db.get_message_by_name(message_of(frame, plan))
    sig = m.decode(padded(frame.data, m), decode_choices=False)
    assert isinstance(sig, dict)   # a plain (non-container) message decodes to its signals
    vals = {k: float(v) for k, v in sig.items()}  # type: ignore[arg-type]
    layout, source = _layout(m.name)
    t = _LAYOUT_TYPE[layout]
    out = Message(type=t, source=source, fd=bool(m.is_fd), sample=int(vals["Sample"]), name=m.name, signals=vals)

    def within(sigs: Iterable[Any]) -> list[float]:   # the value slots the frame's length carries
        return [vals[s.name] for s in sigs if s.start + s.length <= 8 * len(frame.data)]

    if t in ("trip", "fault"):
        out.flags = 1 if vals["Severity"] != 0 else 0
        out.type = "trip" if out.flags else "fault"
        out.code, out.detail = int(vals["Code"]), int(vals["Detail"])
    elif t == "reset":
        out.code, out.detail = int(vals["Reason"]), int(vals["Detail"])
    elif t == "sync":
        out.flags = SYNC_FLAG_RESET if vals["Reset"] else 0
    elif t == "config":
        out.version, out.hash = int(vals["Version"]), int(vals["Hash"])
    elif t == "meas":
        out.chunk = int(vals["Chunk"])
        sigs = [s for s in _mux_signals(m, out.chunk) if s.start + s.length <= 8 * len(frame.data)]
        out.values = [math.nan if _not_measured(s, vals[s.name]) else vals[s.name] for s in sigs]
    elif t == "seq":
        out.chunk, out.iteration = int(vals["Chunk"]), int(vals["Iteration"])
        out.flags = ((SEQ_FLAG_CONVERGED if vals["Converged"] else 0) |
                     (SEQ_FLAG_SUBSTITUTED if vals["Substituted"] else 0) | (SEQ_FLAG_FINAL if vals["Final"] else 0))
        out.values = within(_slots(m, "Z"))
    elif t == "setpoint":
        out.chunk = int(vals["Chunk"])
        out.values = within(_slots(m, "T"))
    elif t == "status":
        out.chunk = int(vals["Page"])
        for s in _mux_signals(m, out.chunk):
            if s.name in _STATUS_FIELDS:
                f = _STATUS_FIELDS[s.name]
                out.status[f] = vals[s.name] if f in ("conv_residual_Nm", "qp_residual") else int(vals[s.name])
            else:
                out.status["rejects"][RX_CLASSES.index(_STATUS_REJECTS[s.name])] = int(vals[s.name])
    return out


def _frames(raw: Sequence[native.RawFrame]) -> list[Frame]:
    return [Frame(int(f.id), bytes(f.data), bool(f.fd)) for f in raw]


def _message(d: dict[str, Any]) -> Message:
    """A Message from the C decoder's tbm_msg_t (native.Proto.msg_dict)."""
    t = d["type"]
    kind = "fd" if d["fd"] else "classic"
    src = d["source"]
    name = message_name(t, kind, src) if t not in ("none",) else ""
    return Message(type=t, source=src, fd=d["fd"], sample=d["sample"], chunk=d["chunk"], iteration=d["iteration"],
                   flags=d["flags"], values=list(d["values"]), code=d["code"], detail=d["detail"],
                   status=d["status"], name=name, version=d["version"], hash=d["hash"])


class Encoder:
    """One sender: the frames of every message type, packed by the C library (tbm_proto_pack_*, the
    codec generated from the DBC) with this sender's alive counters.

    Values saturate to the DBC ranges; every clamped (or NaN) MEAS, SEQ or SETPOINT value is counted
    in ``saturated`` (tbm_proto_tx_t.saturated), so that a caller can report it. Every frame returned
    must be sent (the alive counter advanced for it).
    """

    def __init__(self, plan: Any = None) -> None:
        self._c = native.Proto(plan=plan)

    @property
    def plan(self) -> Any:
        """The identifier plan it packs with (native.IdPlan)."""
        return self._c.plan

    @property
    def saturated(self) -> int:
        return self._c.saturated

    def config(self, sample: int, agent_config_hash: int) -> Frame:
        """CONFIG before SYNC(sample): the configuration the agents must have (native.config_hash)."""
        return _frames(self._c.pack_config(sample, agent_config_hash))[0]

    def sync(self, sample: int, reset: bool = False) -> Frame:
        return _frames(self._c.pack_sync(sample, reset))[0]

    def meas(self, kind: str, sample: int, omega_m: float, ref: float, load_Nm: float,
             omega_p: Sequence[float], drive_torque_Nm: Sequence[float] | None = None) -> list[Frame]:
        """The chunks of the measurements of n = len(omega_p) motors, with the drives' measured
        torques (N m; None or NaN: not measured, the nodes then check their own setpoints)."""
        return _frames(self._c.pack_meas(kind, sample, omega_m, ref, load_Nm, omega_p, drive_torque_Nm))

    def trip(self, sample: int, code: int, detail: int = 0, trip: bool = True) -> Frame:
        """Supervisor TRIP; trip=False reports a fault without stopping."""
        return self.fault(SUPERVISOR, sample, code, detail, trip)

    def fault(self, source: int, sample: int, code: int, detail: int = 0, trip: bool = False) -> Frame:
        return _frames(self._c.pack_fault(source, sample, trip, code, detail))[0]

    def reset(self, sample: int, reason: int, detail: int = 0) -> Frame:
        """Supervisor RESET of a latched trip; reason 0 (none) is refused."""
        return _frames(self._c.pack_reset(sample, reason, detail))[0]

    def seq(self, kind: str, agent: int, sample: int, iteration: int, z: Sequence[float],
            flags: int = 0) -> list[Frame]:
        return _frames(self._c.pack_seq(kind, agent, sample, iteration, flags, z))

    def setpoint(self, kind: str, agent: int, sample: int, torque_Nm: Sequence[float]) -> list[Frame]:
        return _frames(self._c.pack_setpoint(kind, agent, sample, torque_Nm))

    def status(self, agent: int, sample: int, page: int, status: dict[str, Any]) -> Frame:
        return _frames(self._c.pack_status(agent, sample, status, page))[0]

    # CiA 301 frames of the supervisor (CANopen plan; no E2E: CANopen's own formats)
    def nmt(self, command: int, node_id: int = 0) -> Frame:
        """NMT command (native.NMT_*) to a node-ID (0: all nodes)."""
        return _frames([native.pack_nmt(command, node_id)])[0]

    def co_sync(self, sample: int) -> Frame:
        """The CiA 301 SYNC of a sample: 1 byte, the counter 1..240 (tbm_canopen_sync_counter)."""
        return _frames([native.pack_co_sync(native.co_sync_counter(sample))])[0]

    @property
    def canopen(self) -> bool:
        """True under the CANopen plan (the supervisor then sends NMT start and the CiA 301 SYNC)."""
        return native.CAN_PROFILES[int(self._c.plan.profile)] == "canopen"


class Receiver:
    """The receiver of tbm_proto.h, run by the C library itself (tbm_proto_decode on this receiver's
    own rx state): the checks, with a counter per verdict, and the decoded content."""

    def __init__(self, plan: Any = None) -> None:
        self._c = native.Proto(plan=plan)
        self.counts = {c: 0 for c in RX_CLASSES}

    def accept(self, frame: Frame, current_sample: int) -> tuple[str, Message | None]:
        verdict, d = self._c.decode(frame.raw(), current_sample)
        self.counts[verdict] += 1
        if verdict != "ok" or d is None:
            return verdict, None
        return "ok", _message(d)


# -- reassembly ----------------------------------------------------------------------------------


def join_chunks(messages: Iterable[Message], count: int) -> list[float] | None:
    """The first `count` values of a chunked SEQ or SETPOINT message (one source, one iteration)."""
    vals: dict[int, float] = {}
    for msg in messages:
        per = native.PROTO_VALUES["fd" if msg.fd else "classic"]   # a right-sized FD chunk may carry fewer
        for j, v in enumerate(msg.values[:per]):
            vals[msg.chunk * per + j] = v
    if any(i not in vals for i in range(count)):
        return None
    return [vals[i] for i in range(count)]
