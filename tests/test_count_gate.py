# SPDX-License-Identifier: Apache-2.0
"""The instruction-count gate (tools/count_gate.py) on synthetic `make count` outputs: a count 3 %
above its baseline fails, 1 % passes, a missing count or configuration fails, an improvement
passes with a request to lower the baseline; and the checked-in baseline is one the gate reads."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tools"))

import count_gate  # noqa: E402

BASE = {"(a) qp solve, agent 0, from the box centre": 83760, "(b) agent begin, max": 2120,
        "(b) agent commit, max": 1560, "(c) sample critical path, max": 518000,
        "(c) sample critical path, median": 517880, "(c) sample critical path, p99": 518000}


def output(counts: dict[str, int] | None = None, online: dict[str, int] | None = None, tick: int = 40) -> str:
    """A `make count` output in the bench's format, with two configurations."""
    lines = [f"calibration: 2 x 10000 more loop instructions (subs; bne) = {20000 // tick} more SysTick ticks "
             f"-> {tick} instructions per tick"]
    for label, c in (("default settings (the a-priori count every solve)", counts or BASE),
                     ("qp_online = 1 (each solve stops at the count its warm start certifies)", online or BASE)):
        lines += [f"== {label}", "controller: n = 4 motors, M = 2 agents, sequential",
                  "counter overhead (empty region), instructions: 0"]
        lines += [f"{k}, instructions: {v}" for k, v in c.items()]
        lines.append("(c) worst sample: k = 8, torques on a limit: 0; its calls: begin 1: 2080")
    return "\n".join(lines) + "\n"


def baseline() -> dict:
    return count_gate.to_baseline(count_gate.parse(output()), "gcc 1", "qemu 1")


def verdict(counts: dict[str, int], online: dict[str, int] | None = None) -> count_gate.Verdict:
    return count_gate.compare(baseline(), count_gate.parse(output(counts, online)))


def scaled(name: str, factor: float) -> dict[str, int]:
    c = dict(BASE)
    c[name] = round(c[name] * factor)
    return c


def test_the_same_counts_pass() -> None:
    v = verdict(BASE)
    assert v.ok and not v.improvements and v.checked == 2 * len(BASE)


@pytest.mark.parametrize("name", ["(c) sample critical path, max", "(a) qp solve, agent 0, from the box centre"])
def test_a_growth_of_3_percent_fails_and_1_percent_passes(name: str) -> None:
    v = verdict(scaled(name, 1.03))
    assert not v.ok and len(v.failures) == 1 and name in v.failures[0] and "+3.00 %" in v.failures[0]
    assert verdict(scaled(name, 1.01)).ok
    # the second configuration is gated as well
    assert not count_gate.compare(baseline(), count_gate.parse(output(BASE, scaled(name, 1.03)))).ok


def test_a_short_count_may_move_by_one_tick_not_two() -> None:
    name = "(b) agent commit, max"   # 1560: 2 % is less than one tick of 40
    assert verdict(scaled(name, (1560 + 40) / 1560)).ok
    assert not verdict(scaled(name, (1560 + 80) / 1560)).ok


def test_a_missing_count_fails() -> None:
    c = dict(BASE)
    del c["(c) sample critical path, p99"]
    v = verdict(c)
    assert not v.ok and "missing" in v.failures[0] and "p99" in v.failures[0]


def test_a_missing_configuration_and_a_new_count_fail() -> None:
    text = output().split("== qp_online")[0]
    v = count_gate.compare(baseline(), count_gate.parse(text))
    assert not v.ok and "configuration missing" in v.failures[0]
    v = verdict({**BASE, "(d) something new": 5})
    assert not v.ok and "does not have" in v.failures[0]


def test_an_improvement_passes_and_asks_to_lower_the_baseline() -> None:
    v = verdict(scaled("(c) sample critical path, median", 0.9))
    assert v.ok and len(v.improvements) == 1 and "median" in v.improvements[0]


def test_the_overhead_line_is_not_gated() -> None:
    assert "counter overhead (empty region)" not in baseline()["configurations"]["default settings"]["counts"]


def test_not_a_count_output_is_refused() -> None:
    with pytest.raises(count_gate.GateError):
        count_gate.parse("hello\n")
    with pytest.raises(count_gate.GateError):
        count_gate.parse(output() + "bench: FAILED: qp solve (3)\n")


def test_versions_are_reported_not_ignored() -> None:
    v = count_gate.compare(baseline(), count_gate.parse(output()), toolchain="gcc 2", qemu="qemu 1")
    assert v.ok and any("toolchain differs" in n for n in v.notes)


def test_main_writes_then_checks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "count.txt"
    base = tmp_path / "b" / "base.json"
    out.write_text(output())
    assert count_gate.main([str(out), "--baseline", str(base), "--write"]) == 0
    assert count_gate.main([str(out), "--baseline", str(base)]) == 0
    out.write_text(output(scaled("(c) sample critical path, max", 1.03)))
    assert count_gate.main([str(out), "--baseline", str(base)]) == 1
    assert "FAIL" in capsys.readouterr().err
    out.write_text("nothing\n")
    assert count_gate.main([str(out), "--baseline", str(base)]) == 2


def test_the_checked_in_baseline_is_readable_and_complete() -> None:
    """firmware/bench/baseline/cortex-m4f.json: both configurations of make count, (a), (b), (c)."""
    b = json.loads((REPO / "firmware/bench/baseline/cortex-m4f.json").read_text())
    assert set(b["configurations"]) == {"default settings", "qp_online = 1"}
    for c in b["configurations"].values():
        names = set(c["counts"])
        for want in ("(a) qp solve, agent 0, from the box centre", "(b) agent iterate, max",
                     "(c) sample critical path, max", "(c) sample critical path, median",
                     "(c) sample critical path, p99"):
            assert want in names
        assert all(isinstance(v, int) and v > 0 for v in c["counts"].values())
    # the gate accepts its own baseline rendered back as an output
    text = output(b["configurations"]["default settings"]["counts"], b["configurations"]["qp_online = 1"]["counts"],
                  b["instructions_per_tick"])
    assert count_gate.compare(b, count_gate.parse(text)).ok
