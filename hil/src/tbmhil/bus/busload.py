# SPDX-License-Identifier: Apache-2.0
"""Bus-load model of the controller's CAN protocol (docs/protocol.md), worst-case bit stuffing.

Frame lengths in bits (standard 11-bit identifier, including the 3-bit intermission):

* Classic CAN, s data bytes (Tindell/Burns; Davis, Burns, Bril, Lukkien, "Controller Area Network
  (CAN) schedulability analysis: refuted, revisited and revised", Real-Time Systems 35, 2007,
  eq. (1) with g = 34):

      bits = 8 s + 47 + floor((34 + 8 s - 1) / 4)

  34 bits of header and CRC are subject to stuffing (SOF, identifier 11, RTR, IDE, r0, DLC 4,
  CRC 15), 13 are not (CRC delimiter, ACK slot and delimiter, EOF 7, intermission 3); in the worst
  case a stuff bit follows the first 5 and then every 4 further bits. s = 8: 135 bits, the
  published worst case (Davis et al. 2007; Linux include/linux/can/length.h, can_frame_bits(),
  gives the same 135).

* CAN FD (ISO 11898-1:2015) with bit-rate switch: the arbitration phase runs at the nominal rate,
  the data phase (from the BRS sample point to the CRC delimiter sample point) at the data rate.
  Dynamic stuffing covers SOF .. end of the data field: 22 + 8 s bits (SOF, identifier 11, RRS,
  IDE, FDF, res, BRS, ESI, DLC 4, data), at most floor((22 + 8 s - 1) / 4) stuff bits, of which at
  most floor((17 - 1) / 4) = 4 fall into the 17 nominal-rate bits SOF .. BRS (counted there:
  conservative). The CRC field is not dynamically stuffed but has fixed stuff bits: a 4-bit stuff
  count (3-bit Gray code + parity), then CRC-17 (s <= 16) or CRC-21 (s > 16), with a fixed stuff
  bit before the stuff count and after every 4 bits: 6 (CRC-17) or 7 (CRC-21) fixed stuff bits.

      nominal bits = 17 + 4 + 13                  (SOF..BRS + their stuff bits; CRC delimiter,
                                                    ACK 2, EOF 7, intermission 3)
      data bits    = 5 + 8 s + (floor((21 + 8 s) / 4) - 4) + 4 + crc + fixed
                     (ESI, DLC, data, remaining stuff bits, stuff count, CRC 17/21, fixed 6/7)

  BRS and the CRC delimiter are counted entirely at the nominal rate (conservative). The total,
  34 + data bits, equals can_frame_bits(true, false, true, true, s) of Linux
  include/linux/can/length.h (s = 64: 712 bits). s is rounded up to a valid FD length
  (0..8, 12, 16, 20, 24, 32, 48, 64).

Frames per sample of the protocol (one SYNC; TRIP/FAULT only on events, not counted):

    classic: SYNC (4 B) + MEAS 2 + n + p * sum_a ceil(v_a / 2) SEQ + sum_a ceil(n_a / 2) SETPOINT
             + STATUS (at most ceil(M / status_period) pages a sample), all 8 B except SYNC
    FD:      SYNC (classic 4 B) + MEAS ceil((2n + 3)/30) + p * sum_a ceil(v_a / 30) SEQ
             + sum_a ceil(n_a / 30) SETPOINT + STATUS (classic 8 B, as above); the FD frames
             right-sized: the smallest FD length that holds the chunk's values

with n_a the motors of agent a (contiguous, nearly equal groups) and v_a the values of its SEQ:
n_a N, or n_a + N - 1 with the setting seq_aggregate (first block per motor, block means after it).
The counts, the values and the lengths come from the C library: every message is packed by
tbm_proto_pack_* (tbm_proto_seq_values for v_a) and its frames' lengths are counted, so the model
follows the encoding without re-implementing it.

    python -m tbmhil.bus.busload --table          # the table of docs/protocol.md
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

from .. import _schema

FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)

CLASSIC_STUFFED = 34     # SOF, ID 11, RTR, IDE, r0, DLC 4, CRC 15
CLASSIC_UNSTUFFED = 13   # CRC delimiter, ACK slot, ACK delimiter, EOF 7, intermission 3
FD_ARBITRATION = 17      # SOF, ID 11, RRS, IDE, FDF, res, BRS (nominal rate)
FD_CONTROL_DATA = 5      # ESI, DLC 4 (data rate)
FD_TAIL_NOMINAL = 13     # CRC delimiter, ACK slot, ACK delimiter, EOF 7, intermission 3
FD_STUFF_COUNT = 4       # 3-bit Gray-coded stuff count + parity

def _dbc_length(name: str) -> int:
    from . import protocol  # the DBC fixes every identifier's length
    return int(protocol.database().get_message_by_name(name).length)


SYNC_LEN, STATUS_LEN, CLASSIC_LEN, FD_LEN = (_dbc_length(m) for m in ("SYNC", "STATUS_0", "SEQ_0", "SEQ_FD_0"))


def classic_frame_bits(length: int) -> int:
    """Worst-case bits of a classic CAN frame with an 11-bit identifier and `length` data bytes."""
    if not 0 <= length <= 8:
        raise ValueError(f"classic CAN carries 0..8 bytes, got {length}")
    s = 8 * length
    return s + CLASSIC_STUFFED + CLASSIC_UNSTUFFED + (CLASSIC_STUFFED + s - 1) // 4


def fd_length(length: int) -> int:
    """The CAN FD frame length that carries `length` bytes (the next valid DLC)."""
    for n in FD_LENGTHS:
        if n >= length:
            return n
    raise ValueError(f"CAN FD carries 0..64 bytes, got {length}")


def fd_frame_bits(length: int) -> tuple[int, int]:
    """Worst-case (nominal-rate bits, data-rate bits) of a CAN FD frame with bit-rate switch."""
    s = 8 * fd_length(length)
    dyn = FD_ARBITRATION + FD_CONTROL_DATA + s
    stuff = (dyn - 1) // 4
    stuff_arb = (FD_ARBITRATION - 1) // 4
    crc, fixed = (17, 6) if fd_length(length) <= 16 else (21, 7)
    nominal = FD_ARBITRATION + stuff_arb + FD_TAIL_NOMINAL
    data = FD_CONTROL_DATA + s + (stuff - stuff_arb) + FD_STUFF_COUNT + crc + fixed
    return nominal, data


@dataclass(frozen=True)
class Bus:
    """A bus configuration: FD buses carry classic frames too (at the nominal rate)."""

    name: str
    nominal_bps: float
    data_bps: float | None = None   # None: classic CAN

    @property
    def fd(self) -> bool:
        return self.data_bps is not None

    def frame_time_s(self, length: int, fd: bool = False) -> float:
        if fd:
            if self.data_bps is None:
                raise ValueError(f"{self.name}: a classic bus cannot carry CAN FD frames")
            nom, dat = fd_frame_bits(length)
            return nom / self.nominal_bps + dat / self.data_bps
        return classic_frame_bits(length) / self.nominal_bps


CLASSIC_500K = Bus("classic 500 kbit/s", 500e3)
CLASSIC_1M = Bus("classic 1 Mbit/s", 1e6)
FD_1M_5M = Bus("FD 1/5 Mbit/s", 1e6, 5e6)
BUSES = (CLASSIC_500K, CLASSIC_1M, FD_1M_5M)


@dataclass(frozen=True)
class FrameClass:
    """count frames of one kind per sample (an average for STATUS pages sent less often)."""

    name: str
    length: int
    fd: bool
    count: float


def agent_motors(n: int, agents: int) -> list[int]:
    """Motors of each agent in the library's default partition (tbm_agent_settings_default)."""
    from ..control import native
    if not 1 <= agents <= n:
        raise ValueError(f"need 1 <= agents <= motors, got {agents} agents for {n} motors")
    owner = list(native.default_settings(n, agents, "sequential").agent_of_motor[:n])
    return [owner.count(a) for a in range(agents)]


def _chunks(values: int, msg_type: str, fd: bool) -> list[tuple[int, int]]:
    """(length, count) of the frames of one chunked message (SEQ or SETPOINT of `values` values, MEAS
    of `values` motors) as the C packer builds them (tbm_proto_pack_meas / _seq / _setpoint)."""
    from ..control import native
    p = native.Proto()
    kind = "fd" if fd else "classic"
    if msg_type == "meas":
        frames = p.pack_meas(kind, 0, 0.0, 0.0, 0.0, [0.0] * values)
    elif msg_type == "seq":
        frames = p.pack_seq(kind, 0, 0, 1, 0, [0.5] * values)
    else:
        frames = p.pack_setpoint(kind, 0, 0, [0.0] * values)
    counts: dict[int, int] = {}
    for f in frames:
        counts[len(f.data)] = counts.get(len(f.data), 0) + 1
    return sorted(counts.items())


def seq_values(n_own: int, blocks: int, aggregate: bool) -> int:
    """Values of the SEQ of an agent with n_own motors (tbm_proto_seq_values)."""
    from ..control import native
    v = native.Proto().seq_values(n_own, blocks, aggregate)
    if v < 1:
        raise ValueError(f"no SEQ for {n_own} motors and {blocks} blocks")
    return v


def native_limit(name: str) -> int:
    from ..control import native
    return int(native.limits()[name])


def canopen_frames(agents: int, Ts_s: float, heartbeat_ms: int) -> list[FrameClass]:
    """The CANopen profile's own frames per sample (docs/protocol.md, "CANopen"), packed by the C library:
    the CiA 301 SYNC with its counter every sample, the NMT start before every CONFIG, every agent's
    heartbeat every heartbeat_ms (0: none), all classic."""
    from ..control import native
    out = [FrameClass("CO_SYNC", len(native.pack_co_sync(native.co_sync_counter(1)).data), False, 1),
           FrameClass("NMT", len(native.pack_nmt(native.NMT_START, 0).data), False,
                      1.0 / native_limit("proto_config_period"))]
    if heartbeat_ms > 0:
        out.append(FrameClass("HEARTBEAT", len(native.pack_heartbeat(2, "operational").data), False,
                              agents * Ts_s * 1e3 / heartbeat_ms))
    return out


def frames_per_sample(n: int, agents: int, blocks: int, iterations: int, fd: bool,
                      status_period: int = 1, aggregate: bool = False, *, canopen: bool = True,
                      Ts_s: float = 0.01, heartbeat_ms: int = _schema.CANOPEN_HEARTBEAT_DEFAULT_MS) -> list[FrameClass]:
    """The frames of one sample of the protocol (see the module comment); aggregate: seq_aggregate = 1;
    canopen: the CANopen profile (the default), whose SYNC, NMT and heartbeat frames come on top
    (canopen_frames; Ts_s, heartbeat_ms: the heartbeats' rate)."""
    if n < 1 or blocks < 1 or iterations < 0:
        raise ValueError("need n >= 1, blocks >= 1, iterations >= 0")
    own = agent_motors(n, agents)
    # CONFIG precedes every TBM_PROTO_CONFIG_PERIOD-th SYNC: counted at its mean rate per sample
    out = [FrameClass("CONFIG", CLASSIC_LEN, False, 1.0 / native_limit("proto_config_period")),
           FrameClass("SYNC", SYNC_LEN, False, 1)]
    out += [FrameClass("MEAS", ln, fd, c) for ln, c in _chunks(n, "meas", fd)]
    seq = [seq_values(k, blocks, aggregate) for k in own]
    for name, per_agent, reps in (("SEQ", seq, iterations), ("SETPOINT", own, 1)):
        counts: dict[int, int] = {}
        for vals in per_agent:
            for ln, c in _chunks(vals, name.lower(), fd):
                counts[ln] = counts.get(ln, 0) + c * reps
        out += [FrameClass(name, ln, fd, c) for ln, c in sorted(counts.items())]
    if status_period < 1:
        raise ValueError("status_period must be >= 1")
    # agent a sends its page in the samples k with (k + a) mod status_period = 0 (tbm_bus.c): at most
    # ceil(M / status_period) pages in one sample
    out.append(FrameClass("STATUS", STATUS_LEN, False, -(-agents // status_period)))
    if canopen:
        out += canopen_frames(agents, Ts_s, heartbeat_ms)
    return out


def sample_time_s(frames: Iterable[FrameClass], bus: Bus) -> float:
    return sum(f.count * bus.frame_time_s(f.length, f.fd) for f in frames)


def load_pct(n: int, agents: int, blocks: int, iterations: int, bus: Bus, Ts_s: float = 0.01,
             status_period: int = 1, aggregate: bool = False, canopen: bool = True) -> float:
    """Worst-case bus load of the protocol in % of the sample time (canopen: with the CANopen profile's
    frames, the default)."""
    fr = frames_per_sample(n, agents, blocks, iterations, bus.fd, status_period, aggregate, canopen=canopen,
                           Ts_s=Ts_s)
    return 100.0 * sample_time_s(fr, bus) / Ts_s


def iterations_fit(n: int, agents: int, blocks: int, bus: Bus, Ts_s: float = 0.01, limit_pct: float = 100.0,
                   status_period: int = 1, aggregate: bool = False, canopen: bool = True) -> int:
    """The largest `iterations` (p) with load <= limit_pct (0 if not even p = 0 fits; capped at the SEQ
    field's TBM_PROTO_MAX_ITERATIONS)."""
    best = -1
    for p in range(0, _schema.PROTO_MAX_ITERATIONS + 1):
        if load_pct(n, agents, blocks, p, bus, Ts_s, status_period, aggregate, canopen) <= limit_pct:
            best = p
    return max(best, 0)


def _frame_shape(f: Any) -> tuple[int, bool]:
    """(length, fd) of a protocol.Frame, a python-can Message, a native.RawFrame or a (length, fd) pair."""
    if isinstance(f, tuple) and len(f) == 2 and isinstance(f[0], int):
        return int(f[0]), bool(f[1])
    data = getattr(f, "data", None)
    if data is None:
        raise TypeError(f"cannot take the length of {f!r}")
    fd = getattr(f, "fd", None)
    if fd is None:
        fd = getattr(f, "is_fd", False)
    return len(data), bool(fd)


def frames_time_s(frames: Iterable[Any], bus: Bus) -> float:
    """Worst-case bus time of an actual list of frames."""
    return sum(bus.frame_time_s(*_frame_shape(f)) for f in frames)


def frames_load_pct(frames: Iterable[Any], duration_s: float, bus: Bus) -> float:
    """Worst-case load in % of an actual list of frames sent within duration_s (bus_load_pct)."""
    if duration_s <= 0:
        raise ValueError("duration_s must be > 0")
    return 100.0 * frames_time_s(frames, bus) / duration_s


def agents_of(n: int, per_agent: int) -> int:
    """M for agents of per_agent motors (the partition; the last agent takes the rest)."""
    if per_agent < 1:
        raise ValueError(f"need at least 1 motor per agent, got {per_agent}")
    return max(1, -(-n // per_agent))


def table(motors: Sequence[int] = (4, 8, 16, 32), blocks: int = 10, iterations: int = 3, Ts_s: float = 0.01,
          status_period: int = 1, aggregate: bool = False, per_agent: int = 2, canopen: bool = True) -> str:
    """Markdown table: M = n/per_agent agents, frames per sample and worst-case load for the three buses."""
    head = ("| n | M | SEQ values/agent | classic frames/sample | 500 kbit/s | 1 Mbit/s | FD frames/sample "
            "(FD + classic) | FD 1/5 Mbit/s | max p at 100 % (500k / 1M / FD) |")
    lines = [head, "|" + "---|" * 9]
    for n in motors:
        M = agents_of(n, per_agent)
        own = agent_motors(n, M)
        cl = frames_per_sample(n, M, blocks, iterations, False, status_period, aggregate, canopen=canopen, Ts_s=Ts_s)
        fd = frames_per_sample(n, M, blocks, iterations, True, status_period, aggregate, canopen=canopen, Ts_s=Ts_s)
        n_cl = sum(f.count for f in cl)
        n_fd = sum(f.count for f in fd if f.fd)
        n_fdc = sum(f.count for f in fd if not f.fd)
        loads = [100.0 * sample_time_s(cl, b) / Ts_s for b in (CLASSIC_500K, CLASSIC_1M)]
        load_fd = 100.0 * sample_time_s(fd, FD_1M_5M) / Ts_s
        pmax = [iterations_fit(n, M, blocks, b, Ts_s, 100.0, status_period, aggregate, canopen) for b in BUSES]
        nz = "/".join(str(seq_values(k, blocks, aggregate)) for k in sorted(set(own)))
        lines.append(f"| {n} | {M} | {nz} | {n_cl:g} | {loads[0]:.1f} % | {loads[1]:.1f} % | "
                     f"{n_fd + n_fdc:g} ({n_fd:g} + {n_fdc:g}) | {load_fd:.1f} % | {pmax[0]} / {pmax[1]} / {pmax[2]} |")
    return "\n".join(lines)


# ---- the sequential chain against Ts ---------------------------------------------------------------

COUNTS_FILE = Path(__file__).resolve().parents[4] / "firmware" / "bench" / "baseline" / "cortex-m4f.json"
M4F_HZ, M4F_CPI = 168e6, (1.5, 2.5)   # docs/hil.md, "CPI": an STM32F42x, the range of the QP kernel


@dataclass(frozen=True)
class Counts:
    """Instructions of one agent call (n_z = 20 for agents of 2 motors, N = 10), from `make count` (the M4F
    bench; BENCH_DEFS=-DBENCH_MOTORS=8 for agents of 4)."""

    begin: int
    iterate: int
    commit: int
    what: str


def bench_counts(path: Path = COUNTS_FILE, configuration: str = "default settings") -> Counts:
    """The counts of firmware/bench/baseline/cortex-m4f.json (written by `make count-baseline`)."""
    d = json.loads(path.read_text())["configurations"][configuration]
    c = d["counts"]
    return Counts(int(c["(b) agent begin, max"]), int(c["(b) agent iterate, max"]), int(c["(b) agent commit, max"]),
                  f"{configuration}: {d['controller']}")


def critical_path_s(agents: int, iterations: int, counts: Counts, cpi: float, hz: float, bus: Bus,
                    blocks: int = 10, aggregate: bool = True, per_agent: int = 2) -> float:
    """One sample's sequential chain (docs/protocol.md "Critical path"): SYNC and MEAS on the bus, the
    slowest begin, M p iterates each followed by its SEQ frames (agent i's iteration p waits for agent
    i-1's), the slowest commit and its SETPOINT. Agents of per_agent motors (n = per_agent M), the calls
    at `counts` (which must be of agents that size)."""
    n = per_agent * agents
    fd = bus.fd
    fr = frames_per_sample(n, agents, blocks, iterations, fd, 1, aggregate)
    t_bus = {f.name: bus.frame_time_s(f.length, f.fd) for f in fr}
    meas = sum(f.count * bus.frame_time_s(f.length, f.fd) for f in fr if f.name == "MEAS")
    seq = sum(f.count * bus.frame_time_s(f.length, f.fd) for f in fr if f.name == "SEQ") / (agents * iterations)
    setpoint = sum(f.count * bus.frame_time_s(f.length, f.fd) for f in fr if f.name == "SETPOINT") / agents
    t_call = cpi / hz
    return (t_bus["SYNC"] + meas + counts.begin * t_call + agents * iterations * (counts.iterate * t_call + seq)
            + counts.commit * t_call + setpoint)


def critical_table(counts: Counts, Ts_s: float = 0.01, bus: Bus = FD_1M_5M, blocks: int = 10,
                   max_agents: int = 16, load_limit_pct: float = 50.0, status_period: int = 5,
                   per_agent: int = 2) -> str:
    """Markdown table: for M = 1..max_agents (n = per_agent M), the critical path at p = 3 and the largest p
    that closes within Ts (chain and bus load <= load_limit_pct, seq_aggregate = 1), at the CPI range."""
    lines = [f"| n | M | chain at p = 3, CPI {M4F_CPI[0]:g} / {M4F_CPI[1]:g} | largest p closing "
             f"(chain <= Ts, load <= {load_limit_pct:g} %), CPI {M4F_CPI[0]:g} / {M4F_CPI[1]:g} | load at p = 3 |",
             "|---|---|---|---|---|"]
    for M in range(1, max_agents + 1):
        n = per_agent * M
        chain = [critical_path_s(M, 3, counts, c, M4F_HZ, bus, blocks, per_agent=per_agent) for c in M4F_CPI]
        best = []
        for c in M4F_CPI:
            ok = [p for p in range(1, _schema.PROTO_MAX_ITERATIONS + 1)
                  if critical_path_s(M, p, counts, c, M4F_HZ, bus, blocks, per_agent=per_agent) <= Ts_s
                  and load_pct(n, M, blocks, p, bus, Ts_s, status_period, True) <= load_limit_pct]
            best.append(str(max(ok)) if ok else "-")
        load3 = load_pct(n, M, blocks, 3, bus, Ts_s, status_period, True)
        lines.append(f"| {n} | {M} | {chain[0] * 1e3:.2f} / {chain[1] * 1e3:.2f} ms | {best[0]} / {best[1]} | "
                     f"{load3:.1f} % |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tbmhil.bus.busload",
                                 description="Worst-case bus load of the protocol.")
    ap.add_argument("--table", action="store_true",
                    help="markdown table for n = 4, 8, 16, 32 (M = n / --per-agent)")
    ap.add_argument("--per-agent", type=int, default=2, metavar="K",
                    help="the partition: K motors per agent, M = n / K (default 2)")
    ap.add_argument("--motors", type=int, nargs="+", default=[4, 8, 16, 32])
    ap.add_argument("--blocks", type=int, default=10, help="input blocks N (default 10)")
    ap.add_argument("--iterations", type=int, default=3, help="coordination iterations p (default 3)")
    ap.add_argument("--ts", type=float, default=0.01, help="sample time, s (default 0.01)")
    ap.add_argument("--status-period", type=int, default=1,
                    help="the setting status_period: samples between two STATUS pages of an agent (default 1)")
    ap.add_argument("--legacy", action="store_true",
                    help="the legacy identifier plan: without the CANopen profile's CiA 301 SYNC, NMT and "
                         "heartbeat frames (can_profile = legacy)")
    ap.add_argument("--aggregate", action="store_true",
                    help="the setting seq_aggregate = 1: SEQ carries the first block per motor and block means")
    ap.add_argument("--critical-path", action="store_true",
                    help="the sequential chain M p (iterate + SEQ) against Ts from the M4F bench counts "
                         "(--counts-file), n = K M, FD 1/5 Mbit/s, seq_aggregate = 1")
    ap.add_argument("--counts", default="default settings",
                    help="configuration of the counts file (default 'default settings'; 'qp_online = 1')")
    ap.add_argument("--counts-file", type=Path, default=None, metavar="JSON",
                    help="--critical-path: the counts of agents of --per-agent motors, written by make "
                         "count-baseline (default firmware/bench/baseline/cortex-m4f.json, agents of 2; "
                         "cortex-m4f-4-per-agent.json: agents of 4)")
    args = ap.parse_args(argv)
    if args.per_agent < 1:
        ap.error(f"--per-agent {args.per_agent}: need at least 1 motor per agent")
    if args.critical_path:
        path = args.counts_file or COUNTS_FILE
        if args.counts_file is None and args.per_agent != 2:
            ap.error("--critical-path --per-agent K needs --counts-file with the counts of agents of K motors")
        counts = bench_counts(path, configuration=args.counts)
        if f"n = {2 * args.per_agent} motors, M = 2 agents" not in counts.what:
            ap.error(f"{path}: its counts are not of agents of {args.per_agent} motors ({counts.what})")
        print(f"Critical path on {FD_1M_5M.name}, Ts = {args.ts * 1e3:g} ms, {M4F_HZ / 1e6:g} MHz, counts per call "
              f"(begin / iterate / commit) {counts.begin} / {counts.iterate} / {counts.commit} instructions "
              f"({counts.what}), status_period = {args.status_period}:\n")
        print(critical_table(counts, args.ts, FD_1M_5M, args.blocks, max_agents=32 // args.per_agent,
                             status_period=args.status_period, per_agent=args.per_agent))
        return 0
    if args.table:
        print(f"Worst-case bus load, N = {args.blocks} blocks, p = {args.iterations} iterations, "
              f"Ts = {args.ts * 1e3:g} ms, status_period = {args.status_period}"
              f"{', seq_aggregate = 1' if args.aggregate else ''}"
              f"{', legacy plan' if args.legacy else ', CANopen profile (CiA 301 SYNC, NMT, heartbeats 100 ms)'}:\n")
        print(table(args.motors, args.blocks, args.iterations, args.ts, args.status_period, args.aggregate,
                    args.per_agent, not args.legacy))
        return 0
    for n in args.motors:
        M = agents_of(n, args.per_agent)
        for b in BUSES:
            fr = frames_per_sample(n, M, args.blocks, args.iterations, b.fd, args.status_period, args.aggregate,
                                   canopen=not args.legacy, Ts_s=args.ts)
            print(f"n={n} M={M} {b.name}: " + ", ".join(f"{f.name} {f.count:g}" for f in fr) +
                  f" -> {100.0 * sample_time_s(fr, b) / args.ts:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
