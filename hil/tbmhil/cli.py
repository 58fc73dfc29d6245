"""`tbm-hil`: command line of the HIL rig."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any, Sequence

from . import native
from .scenarios import SCENARIOS

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input found before a run starts (exit 2); failures during a run exit 1."""


def checked(fn: Any, *a: Any) -> Any:
    """fn(*a), with a rejected option, file or setting reported as a usage error."""
    try:
        return fn(*a)
    except (ValueError, FileNotFoundError, native.TbmError) as e:
        raise UsageError(str(e)) from e
EXIT_NO_CAN = 3      # `run`/`demo`: neither SocketCAN here nor the VM fallback


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v >= 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def _int_range(lo: int, hi: int) -> Any:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be within {lo}..{hi}, got {v}")
        return v
    return parse


def _setting(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key = key.strip()
    if key == "blocks":
        try:
            return key, [int(v) for v in value.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(f"blocks needs comma-separated integers, got {value!r}") from None
    if key not in native.SETTINGS_FIELDS:
        raise argparse.ArgumentTypeError(
            f"unknown controller setting {key!r}; known: blocks, {', '.join(native.SETTINGS_FIELDS)}")
    try:
        num: Any = int(value) if key in ("horizon", "terminal_cost", "qp_iterations", "qp_max_iterations",
                                         "qp_online", "max_iterations") else float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{key}: not a number: {value!r}") from None
    return key, num


def add_scenario_options(p: argparse.ArgumentParser) -> None:
    """The options shared by `sim` and `run` (scenario, controller, plant, outputs)."""
    g = p.add_argument_group("scenario")
    g.add_argument("--scenario", choices=SCENARIOS, default="set3", help="scenario (default set3)")
    g.add_argument("--duration", type=_positive_float, default=None, metavar="S",
                   help="simulated seconds (default: the scenario's)")
    g.add_argument("--seed", type=_int_range(0, 2**31 - 1), default=0, metavar="K", help="random seed (default 0)")
    g.add_argument("--torque", type=_nonneg_float, default=None, metavar="T",
                   help="openloop: torque on every motor, N m (default 900)")
    g.add_argument("--load", type=_nonneg_float, default=None, metavar="L",
                   help="constant / mean load torque for the n = 4 machine, N m (scaled by n/4)")
    g.add_argument("--load-period", type=_positive_float, default=None, metavar="S",
                   help="set3: load redraw period, s (default 0.5)")
    g.add_argument("--profile", default=None, metavar="CSV", help="set1: operation profile CSV (t_s, omega_ref_rad_s, load_Nm)")
    g.add_argument("--Ts", type=_positive_float, default=0.01, metavar="S", help="sample time, s (default 0.01)")
    c = p.add_argument_group("controller")
    c.add_argument("--coordination", choices=native.MODES, default="sequential", help="default sequential")
    c.add_argument("--iterations", type=_int_range(1, 1000), default=3, metavar="P",
                   help="p_max of Algorithm 1 (default 3)")
    c.add_argument("--motors", type=_int_range(1, 32), default=4, metavar="n", help="motors (default 4)")
    c.add_argument("--agents", type=_int_range(1, 32), default=2, metavar="M", help="agents (default 2)")
    c.add_argument("--set", dest="settings", type=_setting, action="append", default=[], metavar="KEY=VALUE",
                   help="override a controller setting, e.g. --set w_share=0 --set r_du=1e-3 (repeatable)")
    c.add_argument("--double", action="store_true", help="use the double-precision build of the library")
    q = p.add_argument_group("plant")
    q.add_argument("--plant", choices=("linear", "nonlinear"), default="nonlinear", help="default nonlinear")
    q.add_argument("--substeps", type=_int_range(1, 1000), default=20, help="RK4 substeps per sample (default 20)")
    q.add_argument("--drive-tau", type=_nonneg_float, default=0.002, metavar="S",
                   help="drive torque lag, s (default 0.002)")
    o = p.add_argument_group("outputs")
    o.add_argument("--summary", default=None, metavar="FILE.json", help="write the summary JSON")
    o.add_argument("--rrd", default=None, metavar="FILE.rrd", help="write the rerun trace")
    o.add_argument("--csv", default=None, metavar="FILE.csv", help="write the CSV trace")
    o.add_argument("--plot", default=None, metavar="FILE.png", help="write a PNG plot")
    o.add_argument("--quiet", action="store_true", help="print no summary and no progress")


def sim_config(args: argparse.Namespace) -> Any:
    from .loop import SimConfig
    return SimConfig(scenario=args.scenario, coordination=args.coordination, iterations=args.iterations,
                     motors=args.motors, agents=args.agents, duration_s=args.duration, seed=args.seed,
                     plant=args.plant, torque_Nm=args.torque, load_Nm=args.load, load_period_s=args.load_period,
                     profile_csv=args.profile, Ts_s=args.Ts, drive_tau_s=args.drive_tau, substeps=args.substeps,
                     double=args.double, controller=dict(args.settings), progress=not args.quiet)


def write_outputs(trace: Any, args: argparse.Namespace, summary: dict[str, Any]) -> None:
    from . import trace as tr
    if args.summary:
        tr.write_summary(summary, args.summary)
    if args.csv:
        Path(args.csv).parent.mkdir(parents=True, exist_ok=True)
        tr.write_csv(trace, args.csv)
    if args.rrd:
        Path(args.rrd).parent.mkdir(parents=True, exist_ok=True)
        tr.write_rrd(trace, args.rrd, progress=not args.quiet)
    if args.plot:
        from .plots import plot_trace
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot_trace(trace, args.plot)


def print_summary(summary: dict[str, Any]) -> None:
    keys = ("scenario", "coordination", "iterations", "motors", "agents", "plant", "steps", "rmse_omega_m",
            "rmse_omega_motor_side", "max_abs_err_omega_m_final20", "torque_min", "torque_max",
            "constraint_violations", "torque_spread_max", "mean_iterations_used", "omega_m_final", "solve_time_us")
    shown = {k: summary[k] for k in keys if k in summary}
    for k in summary:
        if k in ("frames_tx", "frames_rx", "frames_rejected", "bus_load_pct", "bus_load_bitrate", "deadline_misses",
                 "round_trip_us", "frames_per_sample", "late_frames", "transport", "mode", "fd",
                 "agent_exit_codes", "wall_time_s"):
            shown[k] = summary[k]
    print(json.dumps(shown, indent=2))


def cmd_sim(args: argparse.Namespace) -> int:
    from .loop import build_sim, run_loop
    from .trace import summarize
    cfg = sim_config(args)
    trace = run_loop(cfg, *checked(build_sim, cfg))
    summary = summarize(trace)
    write_outputs(trace, args, summary)
    if not args.quiet:
        print_summary(summary)
    return EXIT_OK


def add_bus_options(p: argparse.ArgumentParser) -> None:
    """The options of `run` beyond the scenario options."""
    b = p.add_argument_group("bus")
    b.add_argument("--bus", default="vcan0", metavar="IFACE", help="SocketCAN interface (default vcan0)")
    b.add_argument("--fd", action="store_true", help="CAN FD frames (default classic CAN)")
    b.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep (default): wait for every agent each sample, deterministic; realtime: wall-clock "
                        "Ts, a setpoint not back by the deadline is a counted miss")
    b.add_argument("--candump", default=None, metavar="FILE", help="write all traffic as a `candump -l` log")
    b.add_argument("--attach", action="store_true",
                   help="talk to agents that are already running on IFACE instead of starting them")
    b.add_argument("--no-vm", action="store_true",
                   help="without SocketCAN here, fail instead of re-running in a virtme-ng VM")
    b.add_argument("--meas-timeout-ms", type=_positive_float, default=None, metavar="MS",
                   help="agents' measurement timeout (default: lockstep 2000, realtime Ts/4)")
    b.add_argument("--step-timeout-ms", type=_positive_float, default=None, metavar="MS",
                   help="agents' step timeout (default: lockstep 2000, realtime Ts/(2 p_max M))")
    b.add_argument("--wait", type=_positive_float, default=None, metavar="S",
                   help="lockstep: how long the harness waits for a sample's setpoints (default 10, 30 in a VM)")
    b.add_argument("--agent", default=None, metavar="PATH",
                   help="the agent daemon (default $TBM_AGENT or build/host/bin/tbm-agent)")
    b.add_argument("--agent-logs", default=None, metavar="DIR",
                   help="keep the agents' stderr as DIR/agent<I>.log (default: a temporary directory)")
    b.add_argument("--vm-timeout", type=_positive_float, default=3600.0, metavar="S",
                   help="kill the VM fallback after S seconds, boot included (default 3600)")


def bus_config(args: argparse.Namespace) -> Any:
    from .hil import BusConfig
    return BusConfig(iface=args.bus, fd=args.fd, mode=args.mode, attach=args.attach, candump=args.candump,
                     meas_timeout_ms=args.meas_timeout_ms, step_timeout_ms=args.step_timeout_ms, wait_s=args.wait,
                     agent=args.agent, agent_log_dir=args.agent_logs)


def output_paths(args: argparse.Namespace) -> list[Path]:
    """The files a run writes (for the VM's writable directories)."""
    out = [getattr(args, k, None) for k in ("summary", "rrd", "csv", "plot", "candump")]
    return [Path(p) for p in out if p]


def bus_or_vm(args: argparse.Namespace, iface: str, writes: list[Path]) -> int | None:
    """None: SocketCAN works here, go on. Else the exit code of re-running this command in the VM
    (or EXIT_NO_CAN when neither works). Says which on stderr."""
    from . import vm
    from .hil import in_vm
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
    hil_dir = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([hil_dir] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
    argv = [sys.executable, "-m", "tbmhil.cli", *args.argv]
    print(f"tbm-hil: no SocketCAN here ({why}); re-running `tbm-hil {' '.join(args.argv)}` in a virtme-ng VM "
          f"(writable there: {', '.join(map(str, rw)) or 'nothing'})", file=sys.stderr)
    try:
        return vm.run_in_vm(argv, cwd=Path.cwd(), rwdirs=rw, env=env, timeout_s=args.vm_timeout, reason=why)
    except vm.VMError as e:
        print(f"tbm-hil: error: no SocketCAN here ({why}) and the VM fallback cannot start: {e}", file=sys.stderr)
        return EXIT_NO_CAN


def _vm_matplotlib() -> None:
    """In the VM HOME is read-only: give matplotlib a writable config/cache dir (a copy of the host's cache)."""
    from .hil import in_vm
    if not in_vm() or "MPLCONFIGDIR" in os.environ:
        return
    import shutil
    import tempfile
    d = Path(tempfile.mkdtemp(prefix="tbm-mpl-"))
    for src in (Path.home() / ".cache" / "matplotlib", Path.home() / ".config" / "matplotlib"):
        if src.is_dir():
            shutil.copytree(src, d, dirs_exist_ok=True)
    os.environ["MPLCONFIGDIR"] = str(d)


def cmd_run(args: argparse.Namespace) -> int:
    from .agents import AgentError
    from .hil import BusError, run_bus, validate_run
    from .trace import summarize
    cfg = sim_config(args)
    bc = bus_config(args)
    checked(validate_run, cfg, bc)      # bad options fail here, before any VM or agent
    rc = bus_or_vm(args, bc.iface, output_paths(args) + ([Path(args.agent_logs) / "x"] if args.agent_logs else []))
    if rc is not None:
        return rc
    _vm_matplotlib()
    try:
        result = run_bus(cfg, bc)
    except (BusError, AgentError) as e:
        print(f"tbm-hil: error: {e}", file=sys.stderr)
        if args.candump:
            print(f"tbm-hil: the traffic so far is in {args.candump}", file=sys.stderr)
        return EXIT_FAILURE
    summary = summarize(result.trace)
    write_outputs(result.trace, args, summary)
    if not args.quiet:
        print_summary(summary)
    for f in result.agent_failures:
        print(f"tbm-hil: error: {f}", file=sys.stderr)
    return EXIT_FAILURE if result.agent_failures else EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo
    return run_demo(args)


def cmd_figures(args: argparse.Namespace) -> int:
    from .figures import make_figures
    make_figures(Path(args.outdir), duration_scale=args.duration_scale, jobs=args.jobs, quiet=args.quiet)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tbm-hil", description=(
        "HIL rig of the TBM cutterhead drive controller: nonlinear plant, scenarios, the C controller "
        "through its binding, traces (CSV, JSON, rerun)."))
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    s = sub.add_parser("sim", help="run a scenario closed loop in one process",
                       description="Run one scenario with the controller in this process.")
    add_scenario_options(s)
    s.set_defaults(func=cmd_sim)
    r = sub.add_parser("run", help="run a scenario with the agents as tbm-agent processes over SocketCAN",
                       description="Run one scenario closed loop over CAN: one tbm-agent process per agent on "
                                   "IFACE (or --attach to running ones), the plant and the measurements here. "
                                   "Without SocketCAN in this kernel the command re-runs itself in a virtme-ng VM "
                                   "(vcan0) unless --no-vm.",
                       epilog="Exit codes: 0 ok; 1 the run failed (a missing setpoint, an agent failed or did "
                              "not exit 0 at SIGTERM); 2 bad options; 3 no SocketCAN and no VM; "
                              "124/125 the VM timed out / could not run the command.")
    add_scenario_options(r)
    add_bus_options(r)
    r.set_defaults(func=cmd_run)
    d = sub.add_parser("demo", help="the main job: set3 over vcan0 with two agents, outputs under out/",
                       description="Run set3 (nonlinear plant, 4 motors, 2 tbm-agent processes, CAN FD, lockstep) "
                                   "over vcan0 and write OUT/demo.rrd, demo.log (candump), demo.json, demo.csv and "
                                   "demo.png; print the summary. Without SocketCAN here it re-runs itself in a "
                                   "virtme-ng VM, where the default duration is shorter (said on stderr).")
    d.add_argument("--out", default="out", help="output directory (default out)")
    d.add_argument("--duration", type=_positive_float, default=None, metavar="S",
                   help="simulated seconds (default 60; in the VM the shorter VM default, see docs/hil.md)")
    d.add_argument("--classic", action="store_true",
                   help="classic CAN instead of FD (a 500 kbit/s bus cannot carry n = 4 at p = 3: see docs/protocol.md)")
    d.add_argument("--in-process", action="store_true", help="the old demo: the controller in this process")
    d.add_argument("--no-vm", action="store_true", help="without SocketCAN here, fail instead of using the VM")
    d.add_argument("--vm-timeout", type=_positive_float, default=3600.0, metavar="S",
                   help="kill the VM fallback after S seconds (default 3600)")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=cmd_demo)
    f = sub.add_parser("figures", help="redo the design's figures and the metrics table",
                       description="Write PNG figures (Figs 4, 5, 6, 8-9, 10, 11 of the design and the "
                                   "torque-sharing comparison) and metrics.md / metrics.json into OUTDIR.")
    f.add_argument("outdir")
    f.add_argument("--duration-scale", type=_positive_float, default=1.0,
                   help="scale every run's duration (e.g. 0.2 for a quick look)")
    f.add_argument("--jobs", type=_int_range(1, 64), default=2, help="parallel runs (default 2)")
    f.add_argument("--quiet", action="store_true")
    f.set_defaults(func=cmd_figures)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args))
    except UsageError as e:
        print(f"tbm-hil: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, FileNotFoundError, RuntimeError) as e:  # native.TbmError is a RuntimeError
        print(f"tbm-hil: error: {e}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print("tbm-hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
