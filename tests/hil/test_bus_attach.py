# SPDX-License-Identifier: Apache-2.0
"""`--attach`: the harness talks to agents that run already (here started by the test, as a user would)."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.bus.agents import agent_path
from tbmhil.bus.harness import BusConfig, BusError, run_bus
from tbmhil.simulation.loop import SimConfig

pytestmark = pytest.mark.hil


def _cfg() -> SimConfig:
    return SimConfig(scenario="set3", duration_s=1.0, plant="linear", motors=4, agents=2, iterations=3, seed=3)


def _start(tmp_path: Path, i: int, motors: str) -> subprocess.Popen[bytes]:
    ready = tmp_path / f"a{i}.ready"
    log = (tmp_path / f"a{i}.log").open("wb")
    p = subprocess.Popen([str(agent_path()), "--id", str(i), "--motors", motors, "--bus", "vcan0", "--fd",
                          "--agents", "2", "--n-motors", "4", "--iterations", "3", "--meas-timeout-ms", "2000",
                          "--step-timeout-ms", "2000", "--sync-period-ms", "60000", "--ready-file", str(ready)],
                         stdout=log, stderr=log)
    log.close()
    end = time.monotonic() + 60.0      # hang guard (agent start-up in an emulated VM)
    while not ready.exists():
        assert p.poll() is None, (tmp_path / f"a{i}.log").read_text()
        assert time.monotonic() < end, "no ready file"
        time.sleep(0.02)
    return p


def test_attach_to_running_agents(tmp_path: Path, report: dict[str, Any]) -> None:
    procs = [_start(tmp_path, 1, "1,2"), _start(tmp_path, 2, "3,4")]
    try:
        first = run_bus(_cfg(), BusConfig(fd=True, attach=True))
        # A second harness on the same agents: they remember the first one's alive counters; the warm-up
        # sample resynchronises them and the run restarts from SYNC(0) with Reset.
        second = run_bus(_cfg(), BusConfig(fd=True, attach=True))
        for r in (first, second):
            assert r.agent_exit_codes == {} and r.agent_failures == []
            assert r.trace.meta["attach"] is True
            assert r.trace.meta["deadline_misses"] == 0
        assert np.array_equal(first.trace.torque_set, second.trace.torque_set)
        report.update(prime_attempts=[first.trace.meta.get("attach_prime_attempts"),
                                      second.trace.meta.get("attach_prime_attempts")])
    finally:
        for p in procs:
            p.send_signal(signal.SIGTERM)
        codes = [p.wait(timeout=20.0) for p in procs]
    assert codes == [0, 0], [(tmp_path / f"a{i}.log").read_text() for i in (1, 2)]
    spawned = run_bus(_cfg(), BusConfig(fd=True))
    d = float(np.abs(spawned.trace.torque_set - first.trace.torque_set).max())
    report.update(max_diff_attach_vs_spawned_Nm=d)
    assert d == 0.0     # the warm-up leaves no trace: attach equals a fresh start


def test_attach_without_agents_fails_clearly() -> None:
    with pytest.raises(BusError, match=r"--attach: agent\(s\) 1, 2 did not answer"):
        run_bus(SimConfig(scenario="set3", duration_s=0.1, plant="linear"),
                BusConfig(fd=True, attach=True, wait_s=0.5))
