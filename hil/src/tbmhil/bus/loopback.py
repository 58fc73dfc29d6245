# SPDX-License-Identifier: Apache-2.0
"""The loopback bus of `tbm-hil run --loopback`: the agents as the library's bus nodes in this
process, on an in-memory CAN bus with a virtual clock, and the bus faults of --fault.

Each agent is a tbm_bus node (native.BusNode: the state machine tbm-agent runs; the daemon's
tbm_node.c feeds it from SocketCAN, here this module feeds it). The bus is one shared medium:

* a frame waits until the bus is idle, then the pending frame with the lowest identifier wins
  (CAN arbitration) and occupies the bus for its length at the bit rates of busload.bus_of
  (classic 500 kbit/s; FD 1 Mbit/s nominal, 5 Mbit/s data);
* at the end of its transmission it reaches every node whose receive identifiers
  (tbm_bus_rx_ids, the kernel filter of tbm_node_open) hold it, and the harness (every frame but
  its own, as an unfiltered SocketCAN socket);
* each node is polled at its own deadline (tbm_bus_next_deadline), so its timeouts fire in virtual
  time. Computing takes no virtual time (the QP solves are instantaneous here).

The harness (BusController) uses the bus's clock (``monotonic``, ``wall``): `recv(timeout)`
advances the virtual time by at most ``timeout``, so realtime timing runs as on vcan, but
deterministically. A library error in a node ends that node, as it ends the daemon.

Bus faults (simulation/faults.py) act on the wire, on every frame whoever sends it, with one
seeded random generator (--fault-seed): drop, delay, corrupt, replay; kill-agent and restart-agent
act on the nodes; babble and spoof are extra nodes. sync-loss and sync-jump act in the harness (its
SYNC frames), see BusController.
"""

from __future__ import annotations

import heapq
from typing import Any

import can
import numpy as np

from ..control import native
from ..simulation.faults import Fault
from . import busload, protocol

HARNESS = -1
BABBLER = -2
SPOOFER = -3
UINT32_MAX = 0xFFFFFFFF


def babble_frame(rng: np.random.Generator, ident: int, fd: bool) -> protocol.Frame:
    """A babbler's frame: identifier ident, random payload of the largest length (8 bytes classic, 64 FD)."""
    n = 64 if fd else 8
    return protocol.Frame(ident, bytes(rng.integers(0, 256, n, dtype=np.uint8)), fd)


def spoof_frame(enc: protocol.Encoder, classes: dict[int, tuple[str, int]], ident: int, k: int, fd: bool,
                drive: native.DriveParams) -> protocol.Frame | None:
    """A spoofer's well-formed frame of identifier ident in sample k (the C codec, with the spoofer's own
    alive counters in enc): SYNC k + 1, zero measurements, setpoints at T_max, ... (None: not an identifier
    of the plan). The same on the loopback bus and on SocketCAN (bus/harness.py)."""
    typ, src = classes.get(ident, ("", 0))
    kind = "fd" if fd else "classic"
    n = drive.n
    tmax = float(np.max(drive.T_max_Nm))
    if typ == "sync":
        return enc.sync(k + 1)
    if typ == "meas":
        return enc.meas(kind, k, 0.0, 0.0, 0.0, [0.0] * n)[0]
    if typ == "setpoint":
        return enc.setpoint(kind, src, k, [tmax] * n)[0]
    if typ == "seq":
        return enc.seq(kind, src, k, 1, [1.0] * 64)[0]
    if typ in ("fault", "trip"):
        return enc.fault(src, k, 0, 0, trip=(typ == "trip"))
    if typ == "status":
        return enc.status(src, k, 0, {})
    if typ == "config":
        return enc.config(k, 0)
    return None


class LoopbackBus:
    """A python-can-like bus (send, recv, shutdown) carrying the harness, M agent nodes and the faults."""

    def __init__(self, drive: native.DriveParams, settings: Any, kind: str, meas_timeout_us: int,
                 step_timeout_us: int, Ts_s: float, faults: list[Fault] | None = None, seed: int = 0,
                 run_end_s: float = float("inf"), lib: native.Lib | None = None, sync_period_us: int = 0) -> None:
        self.lib = lib = lib or native.load()
        self.drive, self.settings, self.kind = drive, settings, kind
        self.fd = kind == "fd"
        self.timeouts = (int(meas_timeout_us), int(step_timeout_us))
        self.sync_period_us = int(sync_period_us)   # the nodes' SYNC period (0: Ts), as tbm-agent --sync-period-ms
        self.Ts = float(Ts_s)
        self.run_end = run_end_s
        self.model = busload.FD_1M_5M if self.fd else busload.CLASSIC_500K
        self.build = lib.AgentBuild()
        self.M = int(settings.n_agents)
        self.nodes: list[native.BusNode | None] = [self._node(a) for a in range(self.M)]
        self.rx = [set(nd.rx_ids()) if nd else set() for nd in self.nodes]
        self.poll_at: list[float] = [float("inf")] * self.M
        self.now = 0.0                     # virtual time, s
        self._seq = 0
        self.pending: list[tuple[int, int, float, protocol.Frame, int]] = []   # (id, seq, ready_t, frame, sender)
        self.waiting: list[tuple[float, int, protocol.Frame, int]] = []        # (ready_t, seq, frame, sender)
        self.inflight: tuple[float, protocol.Frame, int] | None = None
        self.to_harness: list[can.Message] = []
        self.timers: list[tuple[float, int, str, Fault]] = []
        self.faults = list(faults or [])
        self.rng = np.random.default_rng(seed)
        self.plan = native.id_plan(settings, kind, self.M, drive.n, lib=lib)
        self.classes = native.frame_classes(lib, self.plan)
        self.injected: dict[int, float] = {}   # fault index -> first time it acted
        self.counts = {k: 0 for k in ("dropped", "delayed", "corrupted", "replayed", "babbled", "spoofed",
                                      "killed", "restarted", "node_errors", "frames")}
        self.node_errors: list[str] = []
        self.babbling: set[int] = set()
        self.spoof_enc = protocol.Encoder(self.plan)
        self._ftime: dict[tuple[int, bool], float] = {}
        for j, f in enumerate(self.faults):
            if f.kind in ("kill-agent", "restart-agent", "babble", "spoof"):
                self._timer(f.at_s, j, f.kind, f)
                if f.kind == "kill-agent" and f.duration_s is not None:
                    self._timer(f.at_s + f.duration_s, j, "restart-agent", f)
                if f.kind == "spoof":
                    end = f.end_s(run_end_s, self.Ts)
                    t = f.at_s + self.Ts
                    while t < end - 1e-9:
                        self._timer(t, j, "spoof", f)
                        t += self.Ts
                if f.kind == "babble":
                    self._timer(f.end_s(run_end_s, self.Ts), j, "babble-end", f)

    # -- the clock of the harness -------------------------------------------------------------------

    def monotonic(self) -> float:
        return self.now

    def wall(self) -> float:
        return self.now

    # -- nodes --------------------------------------------------------------------------------------

    def _node(self, a: int) -> native.BusNode:
        return native.BusNode(self.drive, self.settings, a, self.kind, *self.timeouts, lib=self.lib, build=self.build,
                              sync_period_us=self.sync_period_us)

    def _us(self) -> int:
        return int(round(self.now * 1e6)) & UINT32_MAX

    def _after_node_call(self, a: int, fn: Any, *args: Any) -> None:
        nd = self.nodes[a]
        if nd is None:
            return
        try:
            fn(*args)
        except native.TbmError as e:   # the daemon exits on a library error: the node is gone
            self.counts["node_errors"] += 1
            self.node_errors.append(f"agent {a + 1} at {self.now:.3f} s: {e}")
            self.nodes[a] = None
            self.poll_at[a] = float("inf")
            return
        for raw in nd.pop():
            self._queue(protocol.Frame(raw.id, raw.data, raw.fd), a)
        d = nd.next_deadline_us(self._us())
        self.poll_at[a] = float("inf") if d == UINT32_MAX else self.now + d * 1e-6

    # -- the wire -----------------------------------------------------------------------------------

    def _timer(self, t: float, j: int, what: str, f: Fault) -> None:
        self._seq += 1
        heapq.heappush(self.timers, (t, self._seq, what, f))

    def _active(self, f: Fault) -> bool:
        return f.active(self.now, self.run_end, self.Ts)

    def _mark(self, f: Fault) -> None:
        self.injected.setdefault(self.faults.index(f), self.now)

    def _class(self, fid: int) -> str:
        return self.classes.get(fid, ("", 0))[0].upper()

    def _queue(self, f: protocol.Frame, sender: int, extra_delay_s: float = 0.0) -> None:
        ready = self.now + extra_delay_s
        for fl in self.faults:
            if fl.kind == "delay" and self._active(fl) and fl.ms > 0 and sender not in (BABBLER, SPOOFER):
                self._mark(fl)
                self.counts["delayed"] += 1
                ready += fl.ms * 1e-3
        self._seq += 1
        if ready > self.now:
            heapq.heappush(self.waiting, (ready, self._seq, f, sender))
        else:
            heapq.heappush(self.pending, (f.id, self._seq, ready, f, sender))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """The harness's frame (it goes on the wire now)."""
        self._queue(protocol.Frame.from_can(msg), HARNESS)

    def _babble_frame(self, ident: int) -> protocol.Frame:
        return babble_frame(self.rng, ident, self.fd)

    def _spoof_frame(self, ident: int) -> protocol.Frame | None:
        return spoof_frame(self.spoof_enc, self.classes, ident, int(self.now / self.Ts + 1e-9), self.fd, self.drive)

    def _fire(self, what: str, f: Fault) -> None:
        a = f.agent - 1
        if what == "kill-agent":
            self._mark(f)
            self.counts["killed"] += 1
            self.nodes[a] = None
            self.poll_at[a] = float("inf")
        elif what == "restart-agent":
            if f.kind == "restart-agent":
                self._mark(f)
            self.counts["restarted"] += 1
            self.nodes[a] = self._node(a)   # a new process: fresh state, off until a CONFIG with its hash
            self.poll_at[a] = float("inf")
        elif what == "babble":
            self._mark(f)
            self.babbling.add(f.ident)
            self._queue(self._babble_frame(f.ident), BABBLER)
        elif what == "babble-end":
            self.babbling.discard(f.ident)
        elif what == "spoof":
            fr = self._spoof_frame(f.ident)
            if fr is not None:
                self._mark(f)
                self.counts["spoofed"] += 1
                self._queue(fr, SPOOFER)

    def _deliver(self, f: protocol.Frame, sender: int) -> None:
        self.counts["frames"] += 1
        if sender == BABBLER:
            self.counts["babbled"] += 1
            if f.id in self.babbling:
                self._queue(self._babble_frame(f.id), BABBLER)
        cls = self._class(f.id)
        for fl in self.faults:
            if not self._active(fl) or sender in (BABBLER, SPOOFER):
                continue
            if fl.kind == "drop" and (fl.cls is None or fl.cls == cls) and self.rng.random() < fl.p:
                self._mark(fl)
                self.counts["dropped"] += 1
                return
            if fl.kind == "corrupt" and self.rng.random() < fl.p and f.data:
                self._mark(fl)
                self.counts["corrupted"] += 1
                data = bytearray(f.data)
                for _ in range(int(self.rng.integers(1, 4))):
                    bit = int(self.rng.integers(0, 8 * len(data)))
                    data[bit // 8] ^= 1 << (bit % 8)
                f = protocol.Frame(f.id, bytes(data), f.fd, f.extended)
            if fl.kind == "replay" and self.rng.random() < fl.p:
                self._mark(fl)
                self.counts["replayed"] += 1
                self._queue(f, SPOOFER, extra_delay_s=float(self.rng.uniform(0.0, self.Ts)))
        if sender != HARNESS:
            msg = f.to_can(timestamp=self.now)
            self.to_harness.append(msg)
        raw = f.raw()
        for a in range(self.M):
            if a != sender and self.nodes[a] is not None and f.id in self.rx[a]:
                nd = self.nodes[a]
                assert nd is not None
                self._after_node_call(a, nd.on_frame, raw, self._us())

    def _run_until(self, t_end: float) -> bool:
        """Advance the virtual time to t_end or until a frame for the harness arrives (True)."""
        while not self.to_harness:
            t_tx = self.inflight[0] if self.inflight else float("inf")
            t_wait = self.waiting[0][0] if self.waiting else float("inf")
            t_start = self.now if (self.inflight is None and self.pending) else float("inf")
            t_poll = min(self.poll_at) if self.poll_at else float("inf")
            t_timer = self.timers[0][0] if self.timers else float("inf")
            t_next = min(t_tx, t_wait, t_start, t_poll, t_timer)
            if t_next > t_end:
                self.now = max(self.now, t_end)
                return False
            self.now = max(self.now, t_next)
            if t_next == t_tx and self.inflight is not None:
                _, f, sender = self.inflight
                self.inflight = None
                self._deliver(f, sender)
            elif t_next == t_timer:
                _, _, what, fl = heapq.heappop(self.timers)
                self._fire(what, fl)
            elif t_next == t_wait:
                ready, _, f, sender = heapq.heappop(self.waiting)
                self._seq += 1
                heapq.heappush(self.pending, (f.id, self._seq, ready, f, sender))
            elif t_next == t_start:
                _, _, _, f, sender = heapq.heappop(self.pending)
                key = (len(f.data), f.fd)
                ft = self._ftime.get(key)
                if ft is None:
                    ft = self._ftime[key] = self.model.frame_time_s(*key)
                self.inflight = (self.now + ft, f, sender)
            else:
                a = int(np.argmin(self.poll_at))
                nd = self.nodes[a]
                self.poll_at[a] = float("inf")
                if nd is not None:
                    self._after_node_call(a, nd.poll, self._us())
        return True

    def recv(self, timeout: float | None = None) -> can.Message | None:
        self._run_until(self.now + (timeout or 0.0))
        if self.to_harness:
            return self.to_harness.pop(0)
        return None

    def shutdown(self) -> None:
        pass

    def stats(self) -> dict[str, Any]:
        return {"loopback": dict(self.counts), "node_errors": self.node_errors[:20]}

