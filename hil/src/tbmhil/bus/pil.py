# SPDX-License-Identifier: Apache-2.0
"""Processor-in-the-loop (`tbm-hil run --pil cortex-m4f|cortex-m7`): every agent is the cross image.

Each agent runs as build/cross/<target>/pil.elf (`make cross`: the image of firmware/cross/main.c with
the port of QEMU's MPS2 boards, firmware/port/mps2) in its own ``qemu-system-arm`` (mps2-an386 for the
Cortex-M4F, mps2-an500 for the Cortex-M7) under ``-icount shift=0``, so that its timer counts executed
instructions exactly (1 ns of virtual time per instruction). The image's UART is the QEMU serial port, a
TCP socket here, and speaks SLCAN (the Lawicel ASCII protocol of serial CAN adapters): the harness opens
each one with python-can's own ``slcan`` interface on ``socket://127.0.0.1:PORT``.

:class:`RelayBus` joins them like a bus: what the harness sends goes to every agent, what an agent sends
goes to every other agent and to the harness, in the order it was read. It looks like a python-can bus
to :func:`tbmhil.bus.harness.run_bus`, which runs the usual lockstep loop on it against the plant: the
frames are packed and checked by the C protocol as on vcan, no kernel CAN is involved.

Each copy of the image gets its agent index, the lockstep timeouts and the lockstep clock (the image's
clock counts its instructions, not its sleep: :data:`PIL_LOCKSTEP_CLOCK`) written into the ELF
(:func:`image_values`, :func:`patch_elf`: the ``const volatile`` symbols of firmware/cross/main.c and
firmware/port/mps2). Each agent reports the
instructions of every sample's compute in STATUS page 5 (tbm_port_instructions, docs/hil.md); the
summary gets them under ``pil``, with a cycle estimate from the CPI range of the target (:data:`TARGETS`).
"""

from __future__ import annotations

import dataclasses
import os
import select
import shutil
import socket
import struct
import subprocess
import tempfile
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import _resources
from .. import _schema as schema
from ..control import native
from ..simulation.loop import SimConfig

QEMU = "qemu-system-arm"
#: Debian packages PIL needs (the Makefile's setup lists install them: tests/test_setup_lists.py).
APT_PACKAGES = ("qemu-system-arm",)
CONNECT_TIMEOUT_S = 20.0
#: The images' lockstep clock (firmware/port/mps2, ``tbm_image_lockstep_clock``): an image's clock counts
#: only the instructions it executes (1 ns each under -icount shift=0), not its sleep in WFI. While a core
#: sleeps, QEMU's virtual clock follows the host's, and the sleep lasts as long as the other images, the
#: relay and the harness take to deliver the next character: it grows with the images per host core (16
#: QEMUs on 2 cores made the 625-ms step timeout of n = 32, M = 16 fire at sample 0) and with the host's
#: load. In lockstep the harness paces the samples and a lost frame ends the run (BusError), so no node
#: timeout may depend on that: with this clock a timeout measures the node's own work in a wait (taking in
#: the frames over SLCAN), whatever the host's speed. tests/test_pil.py delays the relay beyond the
#: timeouts to keep it so.
PIL_LOCKSTEP_CLOCK = 1
#: The agents' SYNC period in PIL, the protocol's largest (TBM_BUS_TIMEOUT_MAX_US), so that the timeouts the
#: node derives from it (tbm_bus.h: P/4 and P/(2 p_max M): 15 s and 5 s for p_max 3, M 2; 625 ms for
#: M 16), or those of --meas-timeout-ms / --step-timeout-ms, fit in it as tbm_bus_init demands. On the
#: lockstep clock they bound the node's own instructions while it waits for the frames of one sample
#: (625 ms: 625 M instructions), not time.
PIL_SYNC_PERIOD_US = schema.BUS_TIMEOUT_MAX_US
#: The harness's wait per sample in PIL (BusConfig.wait_s unless given).
PIL_WAIT_S = 120.0


@dataclass(frozen=True)
class Target:
    """A PIL target: the QEMU board, and what the cycle estimate assumes of the real part."""

    name: str
    board: str            # qemu-system-arm -M
    part: str             # the part the cross image is laid out for (firmware/cross/<name>.ld)
    clock_hz: float       # that part's core clock
    cpi: tuple[float, float]   # cycles per instruction assumed (low, high): docs/hil.md, "PIL"


#: The CPI ranges (docs/hil.md, "PIL"): the QP's matrix-vector kernel (tbm_la_gemv, about 2/3 of a sample's
#: instructions) is 11 instructions per four multiply-adds on both cores (5 loads, 4 vmla, cmp, bne; in
#: `arm-none-eabi-objdump -d build/cross/<target>/pil.elf`); the rest is element-wise FP and integer code.
#: Cortex-M4F (its TRM): VLDR 1-2 cycles, VMLA.F32 3, a taken branch 2-4: 20-27 cycles per pass, CPI
#: 1.8-2.5 in the kernel, 1.1-2 elsewhere -> 1.5-2.5. Cortex-M7 (double-precision image): dual issue
#: pairs loads with FP operations, VMLA.F64 is not single-issue -> a coarser 1.0-2.5. Zero flash wait states
#: (QEMU models none; the STM32's ART accelerator / the M7's caches hide them for loops).
TARGETS: dict[str, Target] = {
    "cortex-m4f": Target("cortex-m4f", "mps2-an386", "STM32F42x (Cortex-M4F)", 168e6, (1.5, 2.5)),
    "cortex-m7": Target("cortex-m7", "mps2-an500", "STM32F76x (Cortex-M7)", 216e6, (1.0, 2.5)),
}


class PilError(RuntimeError):
    """PIL could not start or run (QEMU missing, an image missing, a socket that never answered)."""


def image_path(target: str, path: str | None = None) -> Path:
    """The PIL image of target: ``path``, else build/cross/<target>/pil.elf of the checkout."""
    if path:
        return Path(path)
    root = _resources.checkout_root() or Path.cwd()
    return root / "build" / "cross" / target / "pil.elf"


# -- the ELF copy with the agent's index ------------------------------------------------------------------

def _elf_symbols(data: bytes) -> tuple[dict[str, int], list[tuple[int, int, int, int]]]:
    """(symbol -> value, [(sh_type, sh_addr, sh_offset, sh_size)]) of a 32-bit little-endian ELF."""
    if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
        raise PilError("not a 32-bit little-endian ELF file")
    e_shoff, = struct.unpack_from("<I", data, 0x20)
    e_shentsize, e_shnum = struct.unpack_from("<HH", data, 0x2E)
    secs = []
    for i in range(e_shnum):
        (_, sh_type, _, sh_addr, sh_offset, sh_size, sh_link, _, _,
         sh_entsize) = struct.unpack_from("<IIIIIIIIII", data, e_shoff + i * e_shentsize)
        secs.append((sh_type, sh_addr, sh_offset, sh_size, sh_link, sh_entsize))
    syms: dict[str, int] = {}
    for sh_type, _, off, size, link, entsize in secs:
        if sh_type != 2:   # SHT_SYMTAB
            continue
        stroff = secs[link][2]
        for j in range(size // entsize):
            st_name, st_value = struct.unpack_from("<II", data, off + j * entsize)
            end = data.index(b"\0", stroff + st_name)
            syms[data[stroff + st_name:end].decode()] = st_value
    return syms, [(t, a, o, s) for t, a, o, s, _, _ in secs]


def image_values(index: int, timeouts_us: tuple[int, int, int]) -> dict[str, int]:
    """What the harness writes into agent ``index``'s (0-based) copy of the image: its index, the timeouts
    (meas, step, SYNC period; us, 0: the node derives them) and the lockstep clock (PIL_LOCKSTEP_CLOCK)."""
    return {"tbm_image_agent_index": index, "tbm_image_meas_timeout_us": timeouts_us[0],
            "tbm_image_step_timeout_us": timeouts_us[1], "tbm_image_sync_period_us": timeouts_us[2],
            "tbm_image_lockstep_clock": PIL_LOCKSTEP_CLOCK}


def patch_elf(src: Path, dst: Path, values: dict[str, int]) -> None:
    """Copy src to dst with each 32-bit symbol of ``values`` set (its initial value in the file)."""
    data = bytearray(src.read_bytes())
    syms, secs = _elf_symbols(bytes(data))
    for name, value in values.items():
        if name not in syms:
            raise PilError(f"{src}: no symbol {name} (not a PIL image of firmware/cross/main.c?)")
        addr = syms[name]
        for sh_type, sh_addr, sh_offset, sh_size in secs:
            if sh_type == 1 and sh_addr <= addr and addr + 4 <= sh_addr + sh_size:   # SHT_PROGBITS
                struct.pack_into("<I", data, sh_offset + addr - sh_addr, int(value) & 0xFFFFFFFF)
                break
        else:
            raise PilError(f"{src}: symbol {name} is not initialised data")
    dst.write_bytes(bytes(data))


# -- QEMU and the relay ---------------------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def qemu_argv(board: str, elf: Path, port: int) -> list[str]:
    """One agent: -icount shift=0 (the timer counts instructions), the UART on a TCP socket (QEMU waits for
    the harness to connect before the core starts), no monitor, no display."""
    return [QEMU, "-M", board, "-icount", "shift=0", "-nographic", "-monitor", "none",
            "-serial", f"tcp:127.0.0.1:{port},server=on,wait=on", "-kernel", str(elf)]


def _dbc_receivers() -> dict[int, set[int]]:
    """Identifier -> the agents (0-based) the DBC lists as its receivers (the nodes' acceptance filters)."""
    from . import protocol
    out: dict[int, set[int]] = {}
    for m in protocol.database().messages:
        out[int(m.frame_id)] = {int(r[5:]) for r in m.receivers if r.startswith("AGENT") and r[5:].isdigit()}
    return out


class RelayBus:
    """The agents' SLCAN channels as one bus (see the module comment); a python-can bus to the harness."""

    def __init__(self, buses: Sequence[Any]) -> None:
        self.buses = list(buses)
        self._queue: deque[Any] = deque()
        self._fds = {int(b.fileno()): i for i, b in enumerate(self.buses)}
        self.relayed = 0
        self.filtered = 0
        self._receivers = _dbc_receivers()

    def send(self, msg: Any, timeout: float | None = None) -> None:
        """To every agent, blocking (``timeout`` is ignored): pyserial's socket write raises a write timeout
        even after it sent every byte when the socket stays full (QEMU takes one character at a time), and
        the harness's retry would then send the frame twice (a repeated alive counter at the agents)."""
        for b in self.buses:
            b.send(msg, timeout=None)

    def _read(self, i: int) -> None:
        while True:
            m = self.buses[i].recv(timeout=0.0)
            if m is None:
                return
            to = self._receivers.get(int(m.arbitration_id))
            for j, b in enumerate(self.buses):
                if j == i:
                    continue
                if to is not None and j not in to:
                    # the acceptance filter of agent j's controller would drop it (e.g. a STATUS page: for
                    # the supervisor only); not sending it saves the serial line's time
                    self.filtered += 1
                    continue
                b.send(m)
                self.relayed += 1
            self._queue.append(m)

    def recv(self, timeout: float | None = None) -> Any:
        end = None if timeout is None else time.monotonic() + timeout
        while not self._queue:
            left = None if end is None else max(0.0, end - time.monotonic())
            ready, _, _ = select.select(list(self._fds), [], [], left)
            for fd in ready:
                self._read(self._fds[fd])
            if not ready and (end is None or time.monotonic() >= end):
                return None
        return self._queue.popleft()

    def shutdown(self) -> None:
        for b in self.buses:
            try:
                b.shutdown()
            except Exception:   # noqa: BLE001 - QEMU may be gone already; nothing to do about it
                pass


class QemuAgents:
    """M qemu-system-arm processes, one per agent, and their SLCAN channels."""

    def __init__(self, target: Target, image: Path, agents: int, fd: bool, timeouts_us: tuple[int, int, int],
                 log_dir: str | None = None) -> None:
        self.target, self.image, self.M, self.fd, self.timeouts_us = target, image, agents, fd, timeouts_us
        self.tmp = Path(tempfile.mkdtemp(prefix="tbm-pil-"))
        self.log_dir = Path(log_dir) if log_dir else self.tmp
        self.procs: list[subprocess.Popen[bytes]] = []
        self.buses: list[Any] = []

    def start(self) -> RelayBus:
        import can
        if shutil.which(QEMU) is None:
            raise PilError(f"{QEMU} not found: install Debian's qemu-system-arm (make bench-tools)")
        if not self.image.is_file():
            raise PilError(f"the PIL image {self.image} is missing: build it with `make cross`")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        ports = []
        for a in range(self.M):
            elf = self.tmp / f"agent{a + 1}.elf"
            patch_elf(self.image, elf, image_values(a, self.timeouts_us))
            port = _free_port()
            log = open(self.log_dir / f"qemu{a + 1}.log", "wb")   # noqa: SIM115 - closed with the process
            self.procs.append(subprocess.Popen(qemu_argv(self.target.board, elf, port), stdin=subprocess.DEVNULL,
                                               stdout=log, stderr=subprocess.STDOUT))
            log.close()
            ports.append(port)
        for a, port in enumerate(ports):
            give_up = time.monotonic() + CONNECT_TIMEOUT_S
            while True:
                try:
                    bus: Any = can.Bus(interface="slcan", channel=f"socket://127.0.0.1:{port}",
                                       sleep_after_open=0, timeout=0)
                    break
                except (can.CanError, OSError, ValueError) as e:
                    if self.procs[a].poll() is not None or time.monotonic() > give_up:
                        raise PilError(f"agent {a + 1}: cannot open the SLCAN channel of QEMU on port {port}: {e}"
                                       f"{self.describe(a)}") from None
                    time.sleep(0.05)
            # what an SLCAN host sends: close, bit rate(s), open (answered by the image's adapter)
            if self.fd:
                bus.set_bitrate(1_000_000, 5_000_000)
            else:
                bus.set_bitrate(500_000)
            self.buses.append(bus)
        return RelayBus(self.buses)

    def check_alive(self) -> None:
        for a, p in enumerate(self.procs):
            if p.poll() is not None:
                raise PilError(f"agent {a + 1}: QEMU exited with status {p.returncode}{self.describe(a)}")

    def describe(self, a: int) -> str:
        p = self.log_dir / f"qemu{a + 1}.log"
        try:
            text = p.read_text(errors="replace").strip()
        except OSError:
            text = ""
        return f" (QEMU output: {text[-400:]})" if text else ""

    def stop(self) -> None:
        for b in self.buses:
            try:
                b.shutdown()
            except Exception:   # noqa: BLE001 - the socket may be closed by QEMU already
                pass
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        shutil.rmtree(self.tmp, ignore_errors=True)


# -- the counts ---------------------------------------------------------------------------------------------

def _pct(x: NDArray[np.float64], q: float) -> int:
    return int(np.percentile(x, q, method="higher")) if x.size else 0


def count_stats(counts: NDArray[np.float64], coordination: str, target: Target, Ts_s: float) -> dict[str, Any]:
    """The summary's ``pil`` block from each agent's instructions per sample (rows: agents; NaN: unknown).

    The critical path of a sample: sequential coordination runs the agents one after the other (agent 1
    iteration 1, agent 2 iteration 1, ..., every solve waits for the one before), so it is the sum over the
    agents; parallel modes solve side by side, so it is the largest agent's (a lower bound: the per-iteration
    maxima are not on the bus)."""
    known = ~np.any(np.isnan(counts), axis=0)
    c = counts[:, known]
    per = c.ravel()
    crit = (c.sum(axis=0) if coordination == "sequential" else c.max(axis=0)) if c.size else np.zeros(0)
    lo, hi = target.cpi
    worst = float(crit.max()) if crit.size else 0.0
    return {
        "target": target.name, "board": target.board, "samples": int(known.sum()),
        "instructions_per_sample": {"p50": _pct(per, 50), "p99": _pct(per, 99), "max": _pct(per, 100)},
        "instructions_per_sample_by_agent": {str(a + 1): {"p50": _pct(c[a], 50), "p99": _pct(c[a], 99),
                                                          "max": _pct(c[a], 100)} for a in range(c.shape[0])},
        "critical_path_instructions": {"p50": _pct(crit, 50), "p99": _pct(crit, 99), "max": _pct(crit, 100)},
        "critical_path_rule": "sum over the agents (sequential)" if coordination == "sequential"
        else "largest agent (parallel; a lower bound)",
        "cycles_estimate": {"clock_hz": target.clock_hz, "part": target.part, "low": worst * lo, "high": worst * hi,
                            "time_ms_low": 1e3 * worst * lo / target.clock_hz,
                            "time_ms_high": 1e3 * worst * hi / target.clock_hz,
                            "fraction_of_Ts_high": worst * hi / target.clock_hz / Ts_s},
        "cpi_assumed": [lo, hi],
        "resolution_instructions": "one timer tick per reading (40 instructions at the boards' 25 MHz)",
    }


def validate_pil(cfg: SimConfig, timing: str, target: str, machine_file: str | None) -> None:
    """What `--pil` can check before it starts QEMU (ValueError with the reason)."""
    if target not in TARGETS:
        raise ValueError(f"--pil {target!r}: choose from {', '.join(TARGETS)}")
    if timing != "lockstep":
        raise ValueError("--pil runs in lockstep only: the agents' clocks are QEMU's virtual time, not the wall clock")
    if machine_file:
        from ..control import machine
        m = machine.load(machine_file)
        want = native.config_hash(*_drive_settings(cfg))
        if m.config_hash() != want:
            raise ValueError(f"the PIL image is generated from {machine_file} ({m.motors} motors, {m.agents} agents, "
                             f"{m.coordination}, p_max {m.iterations}, Ts {m.Ts_s:g} s, {m.bus_kind}), but the run "
                             f"asks for another configuration (motors {cfg.motors}, agents {cfg.agents}, "
                             f"{cfg.coordination}, p_max {cfg.iterations}, Ts {cfg.Ts_s:g} s, "
                             f"{'fd' if cfg.fd else 'classic'}, --set {cfg.controller}): use the machine's, or "
                             f"rebuild with `make cross CROSS_MACHINE=FILE` and pass --machine FILE")
        if (m.bus_kind == "fd") != bool(cfg.fd):
            raise ValueError(f"{machine_file} has a {m.bus_kind} bus: {'drop' if cfg.fd else 'add'} --fd")


def _drive_settings(cfg: SimConfig) -> tuple[Any, Any]:
    M = 1 if cfg.coordination == "centralized" else cfg.agents
    drive = native.default_params(cfg.motors)
    settings = native.default_settings(cfg.motors, M, cfg.coordination, Ts_s=cfg.Ts_s,
                                       max_iterations=cfg.iterations, **cfg.controller)
    return drive, settings


def default_machine() -> str | None:
    """firmware/machines/n4_m2.toml of the checkout (the machine `make cross` builds for by default)."""
    root = _resources.checkout_root()
    p = root / "firmware" / "machines" / "n4_m2.toml" if root else None
    return str(p) if p is not None and p.is_file() else None


def run_pil(cfg: SimConfig, bc: Any, target_name: str, image: str | None = None,
            machine_file: str | None = None) -> Any:
    """`tbm-hil run --pil TARGET`: the lockstep loop of run_bus with each agent a QEMU-run image."""
    from .harness import BusRun, run_bus
    validate_pil(cfg, bc.timing, target_name, machine_file)
    target = TARGETS[target_name]
    M = 1 if cfg.coordination == "centralized" else cfg.agents
    bc = dataclasses.replace(bc, wait_s=bc.wait_s or PIL_WAIT_S)
    agents = QemuAgents(target, image_path(target_name, image), M, cfg.fd,
                        (int((bc.meas_timeout_ms or 0.0) * 1e3), int((bc.step_timeout_ms or 0.0) * 1e3),
                         PIL_SYNC_PERIOD_US), bc.agent_log_dir)
    t0 = time.time()
    try:
        relay = agents.start()
        result: BusRun = run_bus(cfg, bc, bus=relay, expect_counts=True, alive=agents.check_alive)
    finally:
        agents.stop()
    tr = result.trace
    counts = np.array([tr.extra[f"bus.instructions.agent{a + 1}"] for a in range(M)])
    tr.meta["transport"] = f"SLCAN over the serial port of {M} x QEMU {target.board} (-icount shift=0)"
    tr.meta["can"] = {"interface": "slcan", "channel": f"socket://127.0.0.1 (one per agent, {M})", "fd": bool(cfg.fd),
                      "bitrate": 1_000_000 if cfg.fd else 500_000, "data_bitrate": 5_000_000 if cfg.fd else None,
                      "bitrate_set_by": "tbm-hil run", "config": {"interface": "pil", "channel": "pil"}}
    tr.meta["pil"] = count_stats(counts, cfg.coordination, target, cfg.Ts_s)
    tr.meta["pil"]["image"] = str(image_path(target_name, image))
    tr.meta["pil"]["frames_relayed"] = relay.relayed
    tr.meta["pil"]["frames_not_relayed"] = relay.filtered
    tr.meta["pil"]["wall_time_s"] = time.time() - t0
    tr.meta["pil"]["lockstep_clock"] = bool(PIL_LOCKSTEP_CLOCK)
    if machine_file:
        tr.meta["pil"]["machine"] = os.path.relpath(machine_file)
    return result
