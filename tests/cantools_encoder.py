# SPDX-License-Identifier: Apache-2.0
"""The tests' independent CAN encoder: cantools from the DBC, as the harness's own Python encoder
was before the harness packed its frames with the C library (protocol.Encoder). The tests compare
the C codec's frames with this one's, bit for bit."""

from __future__ import annotations

import re
from typing import Any, Sequence

import cantools.database

from tbmhil.bus import protocol
from tbmhil.control import native

# MEAS signal names -> logical fields (the order of the FD chunk: omega_m, reference, T_L, omega_p...)
_MEAS_HEAD = {"OmegaM": "omega_m", "OmegaRef": "ref", "LoadTorque": "load_Nm"}
_OMEGA_P = re.compile(r"^OmegaP(\d+)$")
_DRIVE_TORQUE = re.compile(r"^DriveTorque(\d+)$")
_STATUS_FIELDS = protocol._STATUS_FIELDS
_STATUS_REJECTS = protocol._STATUS_REJECTS
FD_LENGTHS = (8, 12, 16, 20, 24, 32, 48, 64)   # the FD lengths from 8 bytes (ISO 11898-1)


def _mux_values(msg: cantools.database.can.Message) -> list[int]:
    return sorted({v for s in msg.signals if s.multiplexer_ids for v in s.multiplexer_ids})


def _saturate(sig: Any, value: float) -> tuple[float, bool]:
    """Clamp a physical value to the signal's DBC range as the C codec does, and say whether it
    counts as clamped there: NaN (sent as 0), or more than half a step outside the range (a value
    that rounds to the end of the range is merely rounded)."""
    v = float(value)
    if v != v:
        return 0.0, True
    lo = sig.minimum if sig.minimum is not None else v
    hi = sig.maximum if sig.maximum is not None else v
    half = 0.5 * abs(float(sig.scale))
    return min(max(v, lo), hi), v < lo - half or v > hi + half



class CantoolsEncoder:
    """The tests' independent encoder: cantools from the DBC (the harness packs with the C library).

    One sender's alive counters per identifier; values saturate to the DBC ranges as the C codec's
    do, and every clamped (or NaN) value is counted in ``saturated`` by signal name; cantools rounds
    to the nearest raw value; the CRC comes from the C library.
    """

    def __init__(self) -> None:
        self.db = protocol.database()
        self.counter: dict[int, int] = {}
        self.saturated: dict[str, int] = {}

    def frame(self, name: str, values: dict[str, float]) -> protocol.Frame:
        m = self.db.get_message_by_name(name)
        by_name = {s.name: s for s in m.signals}
        sig: dict[str, float] = {s.name: 0 for s in m.signals if s.multiplexer_ids is None}
        mux_value = None
        for k, v in values.items():
            if k in ("Crc", "Alive"):
                raise ValueError(f"{k} is set by the encoder")
            s = by_name[k]
            if s.is_multiplexer:
                sig[k] = mux_value = int(v)
                continue
            sig[k], clamped = _saturate(s, v)
            if clamped:
                self.saturated[k] = self.saturated.get(k, 0) + 1
        if mux_value is not None:
            for s in protocol._mux_signals(m, mux_value):
                sig.setdefault(s.name, 0)
        c = self.counter.get(m.frame_id, 0)
        self.counter[m.frame_id] = (c + 1) & 0xF
        sig["Alive"] = c
        data = bytearray(m.encode(sig, scaling=True, padding=False, strict=True))
        if m.is_fd:
            # right-sized (docs/protocol.md): the smallest FD length that holds the signals given
            end = max((by_name[k].start + by_name[k].length + 7) // 8 for k in values)
            data = data[:min(n for n in FD_LENGTHS if n >= end)]
        data[0] = protocol.crc8(m.frame_id, bytes(data))
        return protocol.Frame(m.frame_id, bytes(data), bool(m.is_fd))

    def config(self, sample: int, bus_hash: int) -> protocol.Frame:
        return self.frame("CONFIG", {"Sample": sample & 0xFF, "Version": native.limits()["proto_version"],
                                     "Hash": bus_hash})

    def reset(self, sample: int, reason: int, detail: int = 0) -> protocol.Frame:
        return self.frame("RESET", {"Sample": sample & 0xFF, "Reason": reason, "Detail": detail})

    def sync(self, sample: int, reset: bool = False) -> protocol.Frame:
        return self.frame("SYNC", {"Sample": sample & 0xFFFF, "Reset": 1 if reset else 0})

    def meas(self, kind: str, sample: int, omega_m: float, ref: float, load_Nm: float,
             omega_p: Sequence[float], drive_torque_Nm: Sequence[float] | None = None) -> list[protocol.Frame]:
        """The chunks of the measurements of n = len(omega_p) motors (order and chunks from the DBC);
        a drive torque NaN (or None: all) goes out as the DBC's NotMeasured, the lowest raw value,
        and a finite one below the range at the next raw value (clamped, counted)."""
        name = protocol.message_name("meas", kind)
        m = self.db.get_message_by_name(name)
        logical = {"omega_m": omega_m, "ref": ref, "load_Nm": load_Nm}
        n = len(omega_p)
        out = []
        for c in _mux_values(m):
            vals: dict[str, float] = {"Chunk": c, "Sample": sample & 0xFF}
            used = False
            for s in protocol._mux_signals(m, c):
                mo = _OMEGA_P.match(s.name)
                mt = _DRIVE_TORQUE.match(s.name)
                if mt:
                    i = int(mt[1])
                    if i < n:
                        v = float("nan") if drive_torque_Nm is None else float(drive_torque_Nm[i])
                        lowest = float(s.minimum) + float(s.scale)
                        if v != v:
                            v = float(s.minimum)
                        elif v < lowest:
                            if v < lowest - 0.5 * float(s.scale):
                                self.saturated[s.name] = self.saturated.get(s.name, 0) + 1
                            v = lowest
                        vals[s.name], used = v, True
                elif mo:
                    i = int(mo[1])
                    if i < n:
                        vals[s.name], used = float(omega_p[i]), True
                else:
                    vals[s.name], used = float(logical[_MEAS_HEAD[s.name]]), True
            if not used:
                break
            out.append(self.frame(name, vals))
        return out

    def trip(self, sample: int, code: int, detail: int = 0, trip: bool = True) -> protocol.Frame:
        """Supervisor TRIP (identifier 0x010); trip=False reports a fault without stopping."""
        return self.fault(protocol.SUPERVISOR, sample, code, detail, trip)

    def fault(self, source: int, sample: int, code: int, detail: int = 0, trip: bool = False) -> protocol.Frame:
        return self.frame(protocol.message_name("fault", "classic", source),
                          {"Severity": 1 if trip else 0, "Sample": sample & 0xFF, "Code": code, "Detail": detail})

    def _chunked(self, name: str, prefix: str, header: dict[str, float],
                 values: Sequence[float]) -> list[protocol.Frame]:
        m = self.db.get_message_by_name(name)
        slots = protocol._slots(m, prefix)
        out = []
        for c in range(0, max(1, (len(values) + len(slots) - 1) // len(slots))):
            vals = dict(header)
            vals["Chunk"] = c
            for j, s in enumerate(slots):
                if c * len(slots) + j < len(values):
                    vals[s.name] = float(values[c * len(slots) + j])
            out.append(self.frame(name, vals))
        return out

    def seq(self, kind: str, agent: int, sample: int, iteration: int, z: Sequence[float],
            flags: int = 0) -> list[protocol.Frame]:
        header: dict[str, float] = {
            "Sample": sample & 0xFF, "Iteration": iteration,
            "Converged": 1 if flags & protocol.SEQ_FLAG_CONVERGED else 0,
            "Substituted": 1 if flags & protocol.SEQ_FLAG_SUBSTITUTED else 0,
            "Final": 1 if flags & protocol.SEQ_FLAG_FINAL else 0}
        return self._chunked(protocol.message_name("seq", kind, agent), "Z", header, z)

    def setpoint(self, kind: str, agent: int, sample: int, torque_Nm: Sequence[float]) -> list[protocol.Frame]:
        return self._chunked(protocol.message_name("setpoint", kind, agent), "T", {"Sample": sample & 0xFF}, torque_Nm)

    def status(self, agent: int, sample: int, page: int, status: dict[str, Any]) -> protocol.Frame:
        m = self.db.get_message_by_name(protocol.message_name("status", "classic", agent))
        vals: dict[str, float] = {"Sample": sample & 0xFF, "Page": page}
        for s in protocol._mux_signals(m, page):
            if s.name in _STATUS_FIELDS:
                vals[s.name] = float(status.get(_STATUS_FIELDS[s.name], 0))
            else:
                rej = status.get("rejects", [0] * len(protocol.RX_CLASSES))
                vals[s.name] = float(rej[protocol.RX_CLASSES.index(_STATUS_REJECTS[s.name])])
        return self.frame(m.name, vals)


