# SPDX-License-Identifier: Apache-2.0
"""`tbm-hil`: the command line of the HIL rig, one module per command.

=========  ===================================================================
command    module
=========  ===================================================================
sim        :mod:`tbmhil.cli.sim`: a scenario closed loop in this process
run        :mod:`tbmhil.cli.run`: the same over SocketCAN with tbm-agent processes
demo       :mod:`tbmhil.cli.demo`: set3 over vcan0 with two agents, outputs under out/
figures    :mod:`tbmhil.cli.figures`: the design's figures and the metrics table
=========  ===================================================================

What they share (options, exit codes, outputs, the VM fallback) is in :mod:`tbmhil.cli.common`.
``python -m tbmhil.cli`` is ``tbm-hil``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from .._signals import exit_on_sigterm
from .common import EXIT_FAILURE, EXIT_USAGE, OutputError, UsageError

__all__ = ["build_parser", "main", "version_text"]


def version_text() -> str:
    """`tbm-hil --version`: the package's version and the C library's (tbm_abi_limit version)."""
    from .._version import __version__
    from ..control import native
    try:
        lib = native.load()
    except (OSError, RuntimeError) as e:   # FileNotFoundError is an OSError; a stale binding a RuntimeError
        return f"tbm-hil {__version__}\nC library: not loadable: {e}"
    precision = "double" if lib.double else "float"
    return f"tbm-hil {__version__}\nC library: version {lib.limits['version']} ({precision}), {lib.path}"


class _VersionAction(argparse.Action):
    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kw: object) -> None:
        super().__init__(option_strings, dest=dest, nargs=0, default=argparse.SUPPRESS,
                         help="print the package version and the C library's, and exit")

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        print(version_text())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    from . import demo, figures, run, sim
    p = argparse.ArgumentParser(prog="tbm-hil", description=(
        "HIL rig of the TBM cutterhead drive controller: nonlinear plant, scenarios, the C controller "
        "through its binding, traces (CSV, JSON, rerun)."))
    p.add_argument("--version", action=_VersionAction)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for command in (sim, run, demo, figures):
        command.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    exit_on_sigterm()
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
    except (ValueError, RuntimeError, OutputError) as e:  # native.TbmError is a RuntimeError
        print(f"tbm-hil: error: {e}", file=sys.stderr)
        return EXIT_FAILURE
    except OSError as e:   # every OS error (a full disk, a permission, ...): one line, exit 1
        where = f"{e.filename}: " if e.filename else ""
        print(f"tbm-hil: error: {where}{e.strerror or e}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print("tbm-hil: interrupted", file=sys.stderr)
        return 130
