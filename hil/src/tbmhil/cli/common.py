# SPDX-License-Identifier: Apache-2.0
"""What the commands of `tbm-hil` share: exit codes, option types, the scenario options, outputs,
the summary print, and the SocketCAN-or-VM decision of `run` and `demo`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from .. import _schema as schema
from ..control import native
from ..simulation.faults import fault_arg
from ..simulation.plant import DRIVE_STALE_TIMEOUT_S
from ..simulation.scenarios import SCENARIOS

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_NO_CAN = 3      # `run`/`demo`: neither SocketCAN here nor the VM fallback


class UsageError(Exception):
    """Bad input found before a run starts (exit 2); failures during a run exit 1."""


class OutputError(Exception):
    """An output path that cannot be written (exit 1, one line, checked before the run)."""


OUTPUT_OPTIONS = ("summary", "csv", "rrd", "plot", "candump", "logs")
#: the option of an output whose dest differs from its name (a repeatable option: a list of paths)
_OPTION_NAMES = {"logs": "log"}


def check_output_paths(args: argparse.Namespace) -> None:
    """Refuse, before the run, every output path that cannot become a regular file: an existing
    directory or non-regular file (a device such as /dev/full, a FIFO), a parent that is a file,
    a directory to create under a place not writable, or one path given for two outputs."""
    seen: dict[Path, str] = {}
    given: list[tuple[str, str]] = []
    for dest in OUTPUT_OPTIONS:
        value = getattr(args, dest, None)
        for v in value if isinstance(value, list) else [value]:
            if v:
                given.append((_OPTION_NAMES.get(dest, dest), v))
    for opt, value in given:
        p = Path(value)
        where = f"--{opt} {value}"
        if p.is_dir():
            raise OutputError(f"{where}: is a directory")
        if p.exists() and not p.is_file():
            raise OutputError(f"{where}: not a regular file")
        if p.exists() and not os.access(p, os.W_OK):
            raise OutputError(f"{where}: not writable")
        parent = p.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"{where}: {parent} is not a directory")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise OutputError(f"{where}: directory {parent} is not writable")
        key = p.resolve()
        if key in seen:
            raise OutputError(f"{where}: the same file as --{seen[key]}")
        seen[key] = opt


def checked(fn: Any, *a: Any) -> Any:
    """fn(*a), with a rejected option, file or setting reported as a usage error."""
    try:
        return fn(*a)
    except (ValueError, FileNotFoundError, native.TbmError) as e:
        raise UsageError(str(e)) from e


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v >= 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def int_range(lo: int, hi: int, why: str = "") -> Any:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be within {lo}..{hi}, got {v}{': ' + why if why else ''}")
        return v
    return parse


def _setting(text: str) -> tuple[str, Any]:
    """KEY=VALUE of a controller setting: the schema's name (or an alias) and the value parsed as the
    setting's type; the library checks the range when the settings are built (native.set_setting)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    name = native.SETTING_ALIASES.get(key.strip(), key.strip())
    meta = native.SETTINGS.get(name)
    if meta is None:
        raise argparse.ArgumentTypeError(
            f"unknown controller setting {key.strip()!r}; known: {', '.join(native.SETTINGS)}")
    try:
        if meta.type == "list":
            return name, [int(v) for v in value.split(",")]
        num: Any = int(value) if meta.type in ("int", "bool") else float(value)
    except ValueError:
        what = "comma-separated integers" if meta.type == "list" else "a number"
        raise argparse.ArgumentTypeError(f"{name}: not {what}: {value!r}") from None
    return name, num


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    """The options shared by `sim` and `run` (scenario, controller, plant, outputs)."""
    g = p.add_argument_group("scenario")
    g.add_argument("--scenario", choices=SCENARIOS, default="set3", help="scenario (default set3)")
    g.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="simulated seconds (default: the scenario's)")
    g.add_argument("--seed", type=int_range(0, 2**31 - 1), default=0, metavar="K", help="random seed (default 0)")
    g.add_argument("--torque", type=nonneg_float, default=None, metavar="T",
                   help="openloop: torque on every motor, N m (default 900)")
    g.add_argument("--load", type=nonneg_float, default=None, metavar="L",
                   help="constant / mean load torque for the n = 4 machine, N m (scaled by n/4)")
    g.add_argument("--load-period", type=positive_float, default=None, metavar="S",
                   help="set3: load redraw period, s (default 0.5)")
    g.add_argument("--profile", default=None, metavar="CSV",
                   help="set1: operation profile CSV (t_s, omega_ref_rad_s, load_Nm)")
    g.add_argument("--Ts", type=positive_float, default=None, metavar="S", help="sample time, s (default 0.01)")
    c = p.add_argument_group("controller")
    c.add_argument("--machine", default=None, metavar="FILE.toml",
                   help="machine file (firmware/machines/*.toml): motors and their parameters, partition, Ts, bus "
                        "kind and controller settings; an option below that differs from it is an error")
    c.add_argument("--coordination", choices=native.COORDINATIONS, default=None, help="default sequential")
    p_max, n_max = schema.PROTO_MAX_ITERATIONS, schema.MAX_MOTORS_DEFAULT
    m_max = min(schema.MAX_AGENTS_DEFAULT, schema.BUS_MAX_AGENTS)
    c.add_argument("--iterations", type=int_range(1, p_max, f"a SEQ frame carries at most {p_max} iterations"),
                   default=None, metavar="P", help=f"p_max of Algorithm 1, 1..{p_max} (default 3)")
    c.add_argument("--motors", type=int_range(1, n_max, f"the library is built for at most {n_max} motors"),
                   default=None, metavar="n", help=f"motors, 1..{n_max} (default 4)")
    c.add_argument("--agents", type=int_range(1, m_max, f"one bus addresses at most {m_max} agents"), default=None,
                   metavar="M", help=f"agents, 1..{m_max} (default 2)")
    c.add_argument("--set", dest="settings", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                   help="override a controller setting (README: the settings), e.g. --set w_share=0 "
                        "--set r_du=1e-3 --set block_len=1,2,4 (repeatable)")
    c.add_argument("--double", action="store_true", help="use the double-precision build of the library")
    c.add_argument("--fd", action="store_true", default=None,
                   help="CAN FD frames (default classic CAN); `sim` runs the agents' nodes on the same frames")
    q = p.add_argument_group("plant")
    q.add_argument("--plant", choices=("linear", "nonlinear"), default="nonlinear", help="default nonlinear")
    q.add_argument("--substeps", type=int_range(1, 1000), default=20, help="RK4 substeps per sample (default 20)")
    q.add_argument("--drive-tau", type=nonneg_float, default=0.002, metavar="S",
                   help="drive torque lag, s (default 0.002)")
    q.add_argument("--drive-timeout", type=positive_float, default=DRIVE_STALE_TIMEOUT_S, metavar="S",
                   help=f"a drive whose setpoint is older than S commands 0 N m (default {DRIVE_STALE_TIMEOUT_S:g}; "
                        "inf: never)")
    f = p.add_argument_group("faults")
    f.add_argument("--fault", dest="faults", type=fault_arg, action="append", default=[], metavar="SPEC",
                   help="inject a fault (repeatable; docs/faults.md): drive-fail:M@T, drive-stuck:M:NM@T, "
                        "drive-overshoot:M:FACTOR@T, meas-glitch:SIGNAL:VALUE@T, load-step:NM@T; `run` also "
                        "drop:P[:CLASS], delay:MS, corrupt:P, replay:P, kill-agent:I@T, restart-agent:I@T, "
                        "babble:ID@T, spoof:ID@T, sync-loss@T, sync-jump:N@T; optional +D after T: the duration, s")
    f.add_argument("--fault-seed", type=int_range(0, 2**31 - 1), default=0, metavar="N",
                   help="seed of the bus faults' random draws (default 0)")
    o = p.add_argument_group("outputs")
    o.add_argument("--summary", default=None, metavar="FILE.json", help="write the summary JSON")
    o.add_argument("--rrd", default=None, metavar="FILE.rrd", help="write the rerun trace")
    o.add_argument("--csv", default=None, metavar="FILE.csv", help="write the CSV trace")
    o.add_argument("--plot", default=None, metavar="FILE.png", help="write a PNG plot")
    o.add_argument("--quiet", action="store_true", help="print no summary and no progress")
    from ..output.live import add_live_options
    add_live_options(p)


#: the options a machine file sets, with their defaults without one
MACHINE_OPTIONS = {"motors": 4, "agents": 2, "coordination": "sequential", "iterations": 3, "Ts": 0.01, "fd": False}


def machine_options(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any], list[int] | None]:
    """The structure options, the controller settings and the partition (0-based) of a run: from the
    machine file (--machine) if given, else the options and their defaults. With a machine file, an
    option or --set that differs from the file is a usage error (the same value is accepted), so that
    the rig runs the very controller the file describes, as tbm-agent --machine and the cache
    generator build it."""
    given = {k: getattr(args, k) for k in MACHINE_OPTIONS if getattr(args, k, None) is not None}
    settings = dict(args.settings)
    if not getattr(args, "machine", None):
        return {**MACHINE_OPTIONS, **given}, settings, None
    from ..control import machine
    lib = checked(native.load, args.double)
    try:
        m = machine.load(args.machine, lib)
    except machine.MachineError as e:
        raise UsageError(str(e)) from None
    file_opts = {"motors": m.motors, "agents": m.agents, "coordination": m.coordination,
                 "iterations": m.iterations, "Ts": m.Ts_s, "fd": m.bus_kind == "fd"}
    for k, v in given.items():
        if v != file_opts[k]:
            shown = "" if isinstance(v, bool) else f" {v}"
            raise UsageError(f"--{k}{shown} conflicts with the machine file {args.machine} ({file_opts[k]}); "
                             "leave the option out, or change the file")
    controller = {native.SETTING_ALIASES.get(k, k): v for k, v in m.controller.items()}
    if settings:
        base = native.settings_dict(m.settings(lib))
        for k, v in settings.items():
            try:
                changed = native.settings_dict(native.default_settings(
                    m.motors, m.agents, m.coordination, lib, Ts_s=m.Ts_s, max_iterations=m.iterations,
                    agent_of_motor=m.agent_of_motor, **{**controller, k: v}))
            except (ValueError, native.TbmError) as e:
                raise UsageError(f"--set {k}={v}: {e}") from None
            if changed != base:
                raise UsageError(f"--set {k}={v} conflicts with the machine file {args.machine}; "
                                 "put the setting into the file instead")
    return file_opts, controller, list(m.agent_of_motor)


def sim_config(args: argparse.Namespace) -> Any:
    from ..simulation.loop import SimConfig
    opts, controller, partition = machine_options(args)
    return SimConfig(scenario=args.scenario, coordination=opts["coordination"], iterations=opts["iterations"],
                     motors=opts["motors"], agents=opts["agents"], duration_s=args.duration, seed=args.seed,
                     plant=args.plant, torque_Nm=args.torque, load_Nm=args.load, load_period_s=args.load_period,
                     profile_csv=args.profile, Ts_s=opts["Ts"], drive_tau_s=args.drive_tau, substeps=args.substeps,
                     double=args.double, fd=opts["fd"], controller=controller, progress=not args.quiet,
                     machine=getattr(args, "machine", None), partition=partition,
                     drive_stale_timeout_s=args.drive_timeout, faults=list(args.faults), fault_seed=args.fault_seed)


def open_live(args: argparse.Namespace) -> Any:
    """The live rerun stream --spawn / --connect / --serve ask for (output.live.LiveStream), or None."""
    from ..output import live
    target = live.target_of(args)
    return None if target is None else live.open_stream(target, args.scenario)


def finish_live(stream: Any, trace: Any, summary: dict[str, Any]) -> None:
    """The live stream after a run: the rest of it, then (--serve) serve until Ctrl-C, then disconnect."""
    if stream is not None:
        stream.finish(trace, summary)
        stream.close()


def write_outputs(trace: Any, args: argparse.Namespace, summary: dict[str, Any]) -> None:
    """Every output atomically: each is written to a temporary file beside it, and only when all
    are written are they renamed into place, so a failure leaves none of them behind (partial or
    complete) and an existing file is never half-overwritten."""
    from ..output import trace as tr
    from ..output.atomic import AtomicOutputs

    with AtomicOutputs() as out:
        if args.summary:
            tr.write_summary(summary, out.temp(args.summary))
        if args.csv:
            tr.write_csv(trace, out.temp(args.csv))
        if args.rrd:
            tr.write_rrd(trace, out.temp(args.rrd), progress=not args.quiet)
        if args.plot:
            from ..output.plots import plot_trace
            plot_trace(trace, out.temp(args.plot))


def print_summary(summary: dict[str, Any]) -> None:
    keys = ("scenario", "coordination", "iterations", "motors", "agents", "plant", "steps", "rmse_omega_m",
            "rmse_omega_motor_side", "max_abs_err_omega_m_final20", "torque_min", "torque_max",
            "constraint_violations", "violations", "trips", "ref_clamped", "fault_injection", "torque_spread_max",
            "mean_iterations_used", "omega_m_final", "solve_time_us")
    shown = {k: summary[k] for k in keys if k in summary}
    for k in summary:
        if k in ("frames_tx", "frames_rx", "frames_rejected", "bus_load_pct", "bus_load_bitrate", "deadline_misses",
                 "round_trip_us", "frames_per_sample", "late_frames", "transport", "timing", "fd",
                 "agent_exit_codes", "wall_time_s"):
            shown[k] = summary[k]
    print(json.dumps(shown, indent=2))


def bus_or_vm(args: argparse.Namespace, iface: str, writes: list[Path]) -> int | None:
    """None: SocketCAN works here, go on. Else the exit code of re-running this command in the VM
    (or EXIT_NO_CAN when neither works). Says which on stderr."""
    from ..bus import vm
    from ..bus.harness import in_vm
    ok, why = vm.can_support(iface)
    if ok:
        where = " (inside the virtme-ng VM)" if in_vm() else ""
        print(f"tbm-hil: using {iface} directly{where}: {why}", file=sys.stderr)
        return None
    if in_vm():
        print(f"tbm-hil: error: no SocketCAN inside the VM: {why}", file=sys.stderr)
        return EXIT_NO_CAN
    if getattr(args, "attach", False):
        print(f"tbm-hil: error: --attach needs the agents' bus on this machine, but {why}", file=sys.stderr)
        return EXIT_NO_CAN
    if args.no_vm:
        print(f"tbm-hil: error: no SocketCAN here ({why}) and --no-vm turns the VM fallback off", file=sys.stderr)
        return EXIT_NO_CAN
    rw = sorted({p.resolve().parent for p in writes})
    env = {k: os.environ[k] for k in ("TBM_LIB", "TBM_LIB_DOUBLE", "TBM_AGENT", "TBM_DBC", "TBM_VM_KERNEL")
           if k in os.environ}
    src_dir = str(Path(__file__).resolve().parents[2])   # the directory holding tbmhil
    old_path = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([src_dir, *old_path])
    argv = [sys.executable, "-m", "tbmhil.cli", *args.argv]
    print(f"tbm-hil: no SocketCAN here ({why}); re-running `tbm-hil {' '.join(args.argv)}` in a virtme-ng VM "
          f"(writable there: {', '.join(map(str, rw)) or 'nothing'})", file=sys.stderr)
    try:
        return vm.run_in_vm(argv, cwd=Path.cwd(), rwdirs=rw, env=env, timeout_s=args.vm_timeout, reason=why)
    except vm.VMError as e:
        print(f"tbm-hil: error: no SocketCAN here ({why}) and the VM fallback cannot start: {e}", file=sys.stderr)
        return EXIT_NO_CAN


def vm_matplotlib() -> None:
    """In the VM HOME is read-only: give matplotlib a writable config/cache dir (a copy of the host's cache)."""
    from ..bus.harness import in_vm
    if not in_vm() or "MPLCONFIGDIR" in os.environ:
        return
    import shutil
    import tempfile
    d = Path(tempfile.mkdtemp(prefix="tbm-mpl-"))
    for src in (Path.home() / ".cache" / "matplotlib", Path.home() / ".config" / "matplotlib"):
        if src.is_dir():
            shutil.copytree(src, d, dirs_exist_ok=True)
    os.environ["MPLCONFIGDIR"] = str(d)
