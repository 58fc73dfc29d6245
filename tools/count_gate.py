#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""The instruction-count regression gate: a fresh `make count` output against the checked-in baseline.

    tools/count_gate.py --baseline firmware/bench/baseline/cortex-m4f.json build/bench/cortex-m4f/count.txt
    tools/count_gate.py --baseline firmware/bench/baseline/cortex-m4f.json --write build/bench/cortex-m4f/count.txt

`make count` (firmware/bench/bench.c) runs on QEMU's mps2-an386 under -icount shift=0, so its
counts are exact and the same on every run with the same compiler: the gate cannot be noisy.

Rule: a count FAILS when it exceeds its baseline by more than the tolerance (2 %, or one SysTick
tick of the bench's resolution, whichever is larger: a count is a whole number of ticks, so a
one-instruction change can move a short call by one tick). A count or configuration of the
baseline missing from the output fails too, and so does a count the baseline does not have.
To accept a regression (or a new count), rewrite the baseline with --write in the same commit:
reviewers see the change of the file. A count that dropped by more than the tolerance passes
with a request to lower the baseline (--write), so that the gain is kept.

The output's "counter overhead (empty region)" is not gated (0 or 1 tick, the counter's own
resolution). The compiler and QEMU versions (--toolchain, --qemu) are recorded in the baseline; a
different version is reported (it changes the counts legitimately) but does not disable the gate.
Exit status: 0 pass, 1 a gated failure, 2 unusable input.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

TOLERANCE = 0.02
#: counts that are reported but never gated (why: module docstring)
UNGATED = ("counter overhead (empty region)",)

_SECTION = re.compile(r"^== (.+)$")
_COUNT = re.compile(r"^(.+?), instructions: (\d+)$")
_TICK = re.compile(r"-> (\d+) instructions per tick$")
_CONTROLLER = re.compile(r"^controller: (.+)$")


class GateError(ValueError):
    """Input the gate cannot judge (not a `make count` output, an unreadable baseline)."""


@dataclass
class Config:
    controller: str = ""
    counts: dict[str, int] = field(default_factory=dict)


@dataclass
class CountOutput:
    instructions_per_tick: int
    configs: dict[str, Config]


def config_key(label: str) -> str:
    """The configuration's name: its section label up to the explanation in parentheses."""
    return label.split(" (", 1)[0].strip()


def parse(text: str) -> CountOutput:
    """The counts of a `make count` output, per configuration (GateError if it is not one)."""
    tick: int | None = None
    configs: dict[str, Config] = {}
    cur: Config | None = None
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("bench: FAILED") or line.startswith("bench: SysTick"):
            raise GateError(f"the bench failed: {line}")
        m = _TICK.search(line)
        if m and line.startswith("calibration:"):
            tick = int(m.group(1))
            continue
        m = _SECTION.match(line)
        if m:
            key = config_key(m.group(1))
            if key in configs:
                raise GateError(f"configuration {key!r} twice in the output")
            cur = configs[key] = Config()
            continue
        m = _CONTROLLER.match(line)
        if m and cur is not None:
            cur.controller = m.group(1)
            continue
        m = _COUNT.match(line)
        if m:
            if cur is None:
                raise GateError(f"a count before the first configuration: {line!r}")
            name = m.group(1)
            if name in cur.counts:
                raise GateError(f"count {name!r} twice in configuration")
            cur.counts[name] = int(m.group(2))
    if tick is None:
        raise GateError("no calibration line (not a `make count` output, or QEMU did not run the bench)")
    if not configs:
        raise GateError("no configuration (no '== ...' section) in the output")
    return CountOutput(tick, configs)


def to_baseline(out: CountOutput, toolchain: str, qemu: str) -> dict[str, Any]:
    return {
        "what": "instruction counts of `make count` (firmware/bench/bench.c, QEMU mps2-an386, -icount shift=0); "
                "checked by tools/count_gate.py (make count-gate); rewrite with make count-baseline",
        "target": "cortex-m4f",
        "toolchain": toolchain,
        "qemu": qemu,
        "tolerance": TOLERANCE,
        "instructions_per_tick": out.instructions_per_tick,
        "configurations": {
            k: {"controller": c.controller,
                "counts": {n: v for n, v in c.counts.items() if n not in UNGATED}}
            for k, c in out.configs.items()
        },
    }


@dataclass
class Verdict:
    failures: list[str] = field(default_factory=list)
    improvements: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    checked: int = 0

    @property
    def ok(self) -> bool:
        return not self.failures


def compare(baseline: dict[str, Any], out: CountOutput, toolchain: str = "", qemu: str = "") -> Verdict:
    v = Verdict()
    try:
        tol = float(baseline.get("tolerance", TOLERANCE))
        tick = int(baseline["instructions_per_tick"])
        base_cfgs: dict[str, Any] = baseline["configurations"]
    except (KeyError, TypeError, ValueError) as e:
        raise GateError(f"baseline: missing or bad field {e}") from None
    if out.instructions_per_tick != tick:
        v.notes.append(f"instructions per tick: {out.instructions_per_tick} now, {tick} in the baseline")
    for what, now in (("toolchain", toolchain), ("qemu", qemu)):
        was = str(baseline.get(what, ""))
        if now and was and now != was:
            v.notes.append(f"{what} differs from the baseline's ({now!r}, baseline {was!r}): "
                           "the counts may differ for that reason alone")
    for key, bc in base_cfgs.items():
        fresh = out.configs.get(key)
        if fresh is None:
            v.failures.append(f"[{key}] configuration missing from the output")
            continue
        if bc.get("controller") and fresh.controller != bc["controller"]:
            v.notes.append(f"[{key}] controller line changed: {fresh.controller!r} (baseline {bc['controller']!r})")
        for name, base in bc["counts"].items():
            now_count = fresh.counts.get(name)
            if now_count is None:
                v.failures.append(f"[{key}] {name}: missing from the output (baseline {base})")
                continue
            v.checked += 1
            allowed = max(tol * base, float(tick))
            delta = now_count - int(base)
            pct = 100.0 * delta / base if base else float("inf")
            if delta > allowed:
                v.failures.append(f"[{key}] {name}: {now_count} instructions against the baseline's {base} "
                                  f"({pct:+.2f} %, more than {100 * tol:g} %)")
            elif -delta > allowed:
                v.improvements.append(f"[{key}] {name}: {now_count} against the baseline's {base} ({pct:+.2f} %)")
        for name in fresh.counts:
            if name not in bc["counts"] and name not in UNGATED:
                v.failures.append(f"[{key}] {name}: a count the baseline does not have ({fresh.counts[name]})")
    for key in out.configs:
        if key not in base_cfgs:
            v.failures.append(f"[{key}] a configuration the baseline does not have")
    return v


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("output", type=Path, help="the output of `make count` (a file)")
    ap.add_argument("--baseline", type=Path, required=True, help="the baseline (JSON)")
    ap.add_argument("--write", action="store_true", help="rewrite the baseline from the output instead of checking")
    ap.add_argument("--toolchain", default="", help="the cross compiler's version line (recorded, compared)")
    ap.add_argument("--qemu", default="", help="QEMU's version line (recorded, compared)")
    args = ap.parse_args(argv)
    try:
        out = parse(args.output.read_text(encoding="utf-8", errors="replace"))
        if args.write:
            args.baseline.parent.mkdir(parents=True, exist_ok=True)
            args.baseline.write_text(json.dumps(to_baseline(out, args.toolchain, args.qemu), indent=2) + "\n",
                                     encoding="utf-8")
            n = sum(1 for c in out.configs.values() for k in c.counts if k not in UNGATED)
            print(f"count-gate: wrote {args.baseline} ({len(out.configs)} configurations, {n} counts); commit it")
            return 0
        try:
            baseline = json.loads(args.baseline.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as e:
            raise GateError(f"{args.baseline}: {e}") from None
        v = compare(baseline, out, args.toolchain, args.qemu)
    except OSError as e:
        print(f"count-gate: {e}", file=sys.stderr)
        return 2
    except GateError as e:
        print(f"count-gate: {args.output}: {e}", file=sys.stderr)
        return 2
    for note in v.notes:
        print(f"count-gate: note: {note}")
    for i in v.improvements:
        print(f"count-gate: improved: {i}; lower the baseline (make count-baseline) to keep the gain")
    for f in v.failures:
        print(f"count-gate: FAIL: {f}", file=sys.stderr)
    if v.failures:
        print(f"count-gate: {len(v.failures)} failure(s) against {args.baseline}; if the growth is accepted, "
              "rewrite the baseline in the same commit (make count-baseline)", file=sys.stderr)
        return 1
    print(f"count-gate: {v.checked} counts within {100 * float(baseline.get('tolerance', TOLERANCE)):g} % "
          f"(or one tick) of {args.baseline}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
