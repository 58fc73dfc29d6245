# SPDX-License-Identifier: Apache-2.0
"""`tbm-hil run`: one scenario closed loop over SocketCAN, the agents as tbm-agent processes."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .._schema import DRIVES_NAMES
from .common import (
    EXIT_FAILURE,
    EXIT_OK,
    UsageError,
    add_scenario_options,
    bus_or_vm,
    check_output_paths,
    checked,
    finish_live,
    open_live,
    positive_float,
    print_summary,
    sim_config,
    vm_matplotlib,
    write_outputs,
)


def add_parser(sub: Any) -> None:
    r = sub.add_parser("run", help="run a scenario closed loop over CAN (SocketCAN agents, or any python-can bus)",
                       description="Run one scenario closed loop over CAN: one tbm-agent process per agent on a "
                                   "SocketCAN interface (or --attach to running ones), the plant and the measurements "
                                   "here. Without SocketCAN in this kernel the command re-runs itself in a virtme-ng "
                                   "VM (vcan0) unless --no-vm. Any other python-can interface (--interface pcan, "
                                   "kvaser, slcan, virtual, ...) needs --attach: tbm-agent speaks SocketCAN only, so "
                                   "the agents must be on that bus already (drive controllers, MCU boards); no VM "
                                   "then. Without --interface/--channel/--bitrate, python-can's own configuration "
                                   "decides (CAN_INTERFACE, CAN_CHANNEL, CAN_BITRATE, CAN_CONFIG; /etc/can.conf, "
                                   "~/can.conf, ~/.can, ~/.canrc), and SocketCAN on vcan0 where it names no "
                                   "interface. docs/real-bus.md: bringing up a real CAN FD bus.",
                       epilog="Exit codes: 0 ok; 1 the run failed (a missing setpoint, an agent failed or did "
                              "not exit 0 at SIGTERM, the interface did not open); 2 bad options; 3 no SocketCAN and "
                              "no VM; 124/125 the VM timed out / could not run the command.")
    add_scenario_options(r)
    add_bus_options(r)
    r.set_defaults(func=cmd_run)


def add_bus_options(p: argparse.ArgumentParser) -> None:
    """The options of `run` beyond the scenario options."""
    b = p.add_argument_group("bus")
    b.add_argument("--bus", default=None, metavar="IFACE",
                   help="SocketCAN network interface: the same as --interface socketcan --channel IFACE (default "
                        "vcan0 where python-can's configuration names no interface)")
    b.add_argument("--interface", default=None, metavar="NAME",
                   help="python-can interface (socketcan, pcan, kvaser, slcan, virtual, ...: can.VALID_INTERFACES); "
                        "other than socketcan it needs --attach (default: python-can's configuration, else socketcan)")
    b.add_argument("--channel", default=None, metavar="CH",
                   help="the interface's channel, as python-can names it: can0, PCAN_USBBUS1, 0 (kvaser), "
                        "/dev/ttyACM0 or socket://HOST:PORT (slcan), any name (virtual) (default: python-can's "
                        "configuration, else vcan0 on socketcan)")
    b.add_argument("--bitrate", type=bit_rate, default=None, metavar="BPS",
                   help="nominal bit rate, bit/s, passed to the interface (not socketcan: the kernel sets it, "
                        "`ip link`); also the rate the summary's bus_load_pct is computed for")
    b.add_argument("--data-bitrate", "--data_bitrate", dest="data_bitrate", type=bit_rate, default=None,
                   metavar="BPS", help="CAN FD data-phase bit rate, bit/s (needs --fd; not socketcan)")
    b.add_argument("--can-context", default=None, metavar="NAME",
                   help="python-can's configuration context: section [NAME] of its config file, CAN_INTERFACE_NAME "
                        "etc. (can.Bus(config_context=NAME))")
    b.add_argument("--timing", "--mode", dest="timing", choices=("lockstep", "realtime"), default=None,
                   help="lockstep (default without bus faults): wait for every agent each sample, deterministic; "
                        "realtime (default with a bus --fault): wall-clock Ts (--loopback: virtual time), a setpoint "
                        "not back by the deadline is a counted miss (--mode: its former name)")
    b.add_argument("--loopback", action="store_true",
                   help="no SocketCAN: the agents as the library's bus nodes (tbm-agent's state machine) in this "
                        "process, on an in-memory CAN bus with arbitration, bit rates and a virtual clock; every "
                        "frame passes the fault injector (docs/faults.md)")
    b.add_argument("--drives", choices=("native", "cia402"), default=None,
                   help="the drives: native (the agents' SETPOINT frames, default) or cia402 (simulated CiA 402 "
                        "drives on the canopen package, one per motor, node-ID drive_node_id_base + motor - 1; the "
                        "agents send RPDO1 and read TPDO1; sets the controller setting drives)")
    b.add_argument("--log", dest="logs", type=can_log_path, action="append", default=[], metavar="FILE",
                   help="write all traffic, sent (T/Tx) and received (R/Rx), as a CAN log with python-can's writer of "
                        "the extension: .log candump -l, .asc Vector ASC, .blf Vector BLF (repeatable)")
    b.add_argument("--candump", default=None, metavar="FILE", help="the same as --log FILE in candump -l format")
    b.add_argument("--attach", action="store_true",
                   help="talk to agents that are already running on the bus instead of starting them (the only "
                        "mode on an interface other than socketcan)")
    b.add_argument("--no-vm", action="store_true",
                   help="without SocketCAN here, fail instead of re-running in a virtme-ng VM")
    b.add_argument("--meas-timeout-ms", type=positive_float, default=None, metavar="MS",
                   help="agents' measurement timeout (default: lockstep 2000, realtime Ts/4)")
    b.add_argument("--step-timeout-ms", type=positive_float, default=None, metavar="MS",
                   help="agents' step timeout (default: lockstep 2000, realtime Ts/(2 p_max M))")
    b.add_argument("--wait", type=positive_float, default=None, metavar="S",
                   help="lockstep: how long the harness waits for a sample's setpoints (default 10, 30 in a VM)")
    b.add_argument("--agent", default=None, metavar="PATH",
                   help="the agent daemon (default $TBM_AGENT, else the package's copy, "
                        "else build/host/bin/tbm-agent)")
    b.add_argument("--agent-logs", default=None, metavar="DIR",
                   help="keep the agents' stderr as DIR/agent<I>.log (default: a temporary directory)")
    b.add_argument("--pil", default=None, metavar="TARGET", choices=("cortex-m4f", "cortex-m7"),
                   help="processor in the loop: every agent is the cross image build/cross/TARGET/pil.elf in its "
                        "own qemu-system-arm (cortex-m4f: mps2-an386, cortex-m7: mps2-an500; -icount shift=0), over "
                        "SLCAN on the QEMU serial socket; lockstep only; no SocketCAN needed. The summary gets "
                        "the instruction counts (pil)")
    b.add_argument("--pil-image", default=None, metavar="ELF",
                   help="--pil: the image (default build/cross/TARGET/pil.elf of `make cross`)")
    b.add_argument("--vm-timeout", type=positive_float, default=3600.0, metavar="S",
                   help="kill the VM fallback after S seconds, boot included (default 3600)")


def bit_rate(text: str) -> int:
    """--bitrate / --data-bitrate: a positive whole number of bit/s."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a bit rate in bit/s, e.g. 1000000") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a bit rate in bit/s must be > 0")
    return v


#: the options that name the CAN interface (none of them applies to --loopback or --pil)
CAN_OPTIONS = ("bus", "interface", "channel", "bitrate", "data_bitrate", "can_context")


def can_interface(args: argparse.Namespace) -> Any:
    """The python-can interface of the options and python-can's configuration (bus/canif.py); UsageError."""
    from ..bus import canif
    interface, channel = args.interface, args.channel
    if args.bus is not None:
        if interface not in (None, canif.SOCKETCAN):
            raise UsageError(f"--bus {args.bus} is a SocketCAN interface: it does not go with --interface {interface} "
                             "(use --channel)")
        if channel is not None and channel != args.bus:
            raise UsageError(f"--bus {args.bus} and --channel {channel}: give one of them")
        interface, channel = canif.SOCKETCAN, args.bus
    given = {k for k, v in (("interface", interface), ("channel", channel), ("bitrate", args.bitrate),
                            ("data_bitrate", args.data_bitrate)) if v is not None}
    ci = checked(canif.resolve, interface, channel, args.bitrate, args.data_bitrate, args.can_context)
    checked(canif.check, ci, bool(args.fd), given)
    return ci


def bus_config(args: argparse.Namespace) -> Any:
    from ..bus.harness import BusConfig
    timing = args.timing or ("realtime" if any(not f.plant for f in args.faults) else "lockstep")
    own = [f"--{k.replace('_', '-')}" for k in CAN_OPTIONS if getattr(args, k, None) is not None]
    if own and (args.loopback or args.pil):
        raise UsageError(f"{own[0]}: {'--loopback' if args.loopback else '--pil'} runs on its own bus "
                         "(no python-can interface)")
    ci = None if args.loopback or args.pil else can_interface(args)
    iface = "vcan0" if ci is None else (str(ci.channel) if ci.channel is not None else ci.interface)
    return BusConfig(iface=iface, can_if=ci, fd=args.fd, timing=timing, attach=args.attach, candump=args.candump,
                     logs=list(args.logs),
                     loopback=args.loopback,
                     meas_timeout_ms=args.meas_timeout_ms, step_timeout_ms=args.step_timeout_ms, wait_s=args.wait,
                     agent=args.agent, agent_log_dir=args.agent_logs)


def output_paths(args: argparse.Namespace) -> list[Path]:
    """The files a run writes (for the VM's writable directories)."""
    out = [getattr(args, k, None) for k in ("summary", "rrd", "csv", "plot", "candump")] + list(args.logs)
    return [Path(p) for p in out if p]


def can_log_path(text: str) -> str:
    """--log FILE: a name whose extension is a known CAN log format (bus.canlog.LOG_FORMATS)."""
    from ..bus.canlog import check_log_path
    try:
        check_log_path(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix(f"--log {text}: ")) from None
    return text


def cmd_run(args: argparse.Namespace) -> int:
    from ..bus.agents import AgentError
    from ..bus.harness import BusError, run_bus, validate_run
    from ..output.trace import summarize
    cfg = sim_config(args)
    args.fd = cfg.fd       # from the machine file, if one is given
    if args.drives is not None:
        cfg.controller["drives"] = DRIVES_NAMES.index(args.drives)   # the agents get it as --set drives=N
    bc = bus_config(args)
    if args.pil:
        return cmd_pil(args, cfg, bc)
    checked(validate_run, cfg, bc)      # bad options fail here, before any VM or agent
    check_output_paths(args)
    socketcan = bc.can_interface().socketcan
    if not bc.loopback and socketcan and (args.spawn or args.connect or args.serve):
        from ..bus import vm
        from ..bus.harness import in_vm
        ok, why = vm.can_support(bc.iface)
        if not ok and not in_vm():
            raise UsageError(f"--spawn/--connect/--serve: the live view needs the run in this process, but there is "
                             f"no SocketCAN here ({why}) and the run would go to a VM: use --loopback, or a "
                             "machine with SocketCAN")
    if not bc.loopback and socketcan:
        rc = bus_or_vm(args, bc.iface,
                       output_paths(args) + ([Path(args.agent_logs) / "x"] if args.agent_logs else []))
        if rc is not None:
            return rc
    vm_matplotlib()
    live = open_live(args)              # --spawn / --connect / --serve: streamed while the loop runs
    try:
        result = run_bus(cfg, bc, live=live)
    except (BusError, AgentError) as e:
        print(f"tbm-hil: error: {e}", file=sys.stderr)
        for path in bc.log_paths():
            print(f"tbm-hil: the traffic so far is in {path}", file=sys.stderr)
        if live is not None:
            live.close(wait=False)
        return EXIT_FAILURE
    except BaseException:
        if live is not None:
            live.close(wait=False)
        raise
    summary = summarize(result.trace)
    write_outputs(result.trace, args, summary)
    if not args.quiet:
        print_summary(summary)
    for f in result.agent_failures:
        print(f"tbm-hil: error: {f}", file=sys.stderr)
    finish_live(live, result.trace, summary)
    return EXIT_FAILURE if result.agent_failures else EXIT_OK


def cmd_pil(args: argparse.Namespace, cfg: Any, bc: Any) -> int:
    """`tbm-hil run --pil TARGET` (tbmhil.bus.pil): natively, no SocketCAN and no VM."""
    from ..bus import pil
    from ..bus.harness import BusError, validate_run
    from ..output.trace import summarize
    if args.attach:
        raise UsageError("--pil starts its agents (one QEMU each): --attach does not apply")
    if args.spawn or args.connect or args.serve:
        raise UsageError("--pil: the live view (--spawn, --connect, --serve) is not supported; use --rrd")
    machine_file = args.machine or pil.default_machine()
    checked(validate_run, cfg, bc, False)
    checked(pil.validate_pil, cfg, bc.timing, args.pil, machine_file)
    try:
        result = pil.run_pil(cfg, bc, args.pil, args.pil_image, machine_file)
    except (BusError, pil.PilError) as e:
        print(f"tbm-hil: error: {e}", file=sys.stderr)
        return EXIT_FAILURE
    summary = summarize(result.trace)
    write_outputs(result.trace, args, summary)
    if not args.quiet:
        print_summary(summary)
        p = summary["pil"]
        print(f"pil ({p['target']}, {p['samples']} samples): instructions per agent and sample p50 "
              f"{p['instructions_per_sample']['p50']}, p99 {p['instructions_per_sample']['p99']}, max "
              f"{p['instructions_per_sample']['max']}; critical path p50 {p['critical_path_instructions']['p50']}, "
              f"max {p['critical_path_instructions']['max']} ({p['cycles_estimate']['time_ms_low']:.2f}.."
              f"{p['cycles_estimate']['time_ms_high']:.2f} ms at {p['cycles_estimate']['clock_hz'] / 1e6:g} MHz, "
              f"CPI {p['cpi_assumed'][0]:g}..{p['cpi_assumed'][1]:g})")
    return EXIT_OK
