# SPDX-License-Identifier: Apache-2.0
"""The trip rule of Remark 1 in each agent node (tbm_bus.h, tbm_superv.h) end to end: `tbm-hil run
--loopback` with a drive that overshoots; the node that owns the motor sees the drive's measured
torque above T_N (--drives cia402: its TPDO 0x6077; native drives: the harness's MEAS), sends its
own TRIP (drive_torque, motor << 8 | cause), and the summary's `trips` has it with who detected
it, next to the harness's supervisor."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.bus.harness import BusConfig, BusController, run_bus
from tbmhil.output.trace import summarize
from tbmhil.simulation.faults import parse_fault
from tbmhil.simulation.loop import SimConfig


def _peak_trip_of_motor_2(cfg: SimConfig) -> tuple[Any, int]:
    """Runs cfg (drive 2 overshooting at 0.2 s) on the loopback bus and checks what every such run must
    show: motor 2 (agent 1's) at 2.5 x ~1170 N m > T_N = 1875 N m trips PEAK, from the node that owns it,
    once, and the machine's supervisor (the harness, tbm_superv on the plant's torque) trips it as well.
    Returns the run and the sample of the node's trip."""
    r = run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime"))
    s = summarize(r.trace)
    node = [t for t in s["trips"] if t.get("source") is not None]
    assert node == [{"motor": 2, "cause": "peak", "at_s": node[0]["at_s"], "source": "agent 1"}]
    assert 0.2 < node[0]["at_s"] <= 0.25
    assert [t["motor"] for t in s["supervisor_trips"]] == [2]
    assert s["fault_injection"][0]["detected_by_nodes"]["by"] == f"agent 1: TRIP drive_torque (detail {1 << 8 | 2})"
    assert s["violations"] == 0
    return r, int(round(node[0]["at_s"] / cfg.Ts_s))


def test_node_trips_its_overloaded_motor_on_the_loopback_bus() -> None:
    cfg = SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=True, controller={"drives": 1},
                    faults=[parse_fault("drive-overshoot:2:2.5@0.2")])
    r, k = _peak_trip_of_motor_2(cfg)
    # latched: every setpoint ramps down from the trip on (1 s ramp; the run ends within it)
    T = r.trace.torque_set
    assert np.all(np.diff(T[k + 1:], axis=0) <= 1e-9) and np.all(T[-1] < T[k])


def test_no_trip_without_the_fault() -> None:
    cfg = SimConfig(scenario="step", plant="linear", duration_s=0.3, fd=True, controller={"drives": 1})
    s = summarize(run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime")).trace)
    assert s["trips"] == []


def test_machine_files_rated_torque_reaches_the_nodes(tmp_path: Path) -> None:
    """T_N_Nm of the machine file (per motor) is the node's T_N: drive 2 overshooting to 1.4 x ~1170
    N m stays below the default T_N = 1875 N m but exceeds T_N = 1500 N m (= its T_max) at once."""
    m = tmp_path / "m.toml"
    m.write_text("[machine]\nmotors = 4\n[partition]\nagents = 2\n[[motors]]\nindex = 2\nT_N_Nm = 1500\n")
    for machine_file, expected in ((None, []), (str(m), [(2, "peak", "agent 1")])):
        cfg = SimConfig(scenario="step", plant="linear", duration_s=0.3, fd=True, controller={"drives": 1},
                        machine=machine_file, faults=[parse_fault("drive-overshoot:2:1.4@0.2")])
        s = summarize(run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime")).trace)
        node = [(t["motor"], t["cause"], t["source"]) for t in s["trips"] if t.get("source") is not None]
        assert node == expected, (machine_file, s["trips"])


def test_native_node_trips_on_the_measured_drive_torque(monkeypatch: pytest.MonkeyPatch) -> None:
    """Native drives (no CiA 402): the harness's MEAS carries the plant's drive torques T_d (the
    lagged actual torque), and the node that owns motor 2 trips PEAK from that measured value while
    its setpoints stay within [0, T_max]. Without the measured torques (MEAS says "not measured")
    the node falls back to its own setpoints, which never exceed T_N: only the harness trips."""
    cfg = SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=True,
                    faults=[parse_fault("drive-overshoot:2:2.5@0.2")])
    r, k = _peak_trip_of_motor_2(cfg)
    T = r.trace.torque_set
    assert np.all(T[:k + 1] <= np.asarray(r.trace.torque_max_Nm) + 1e-9)   # the setpoints stayed within T_max
    assert np.max(r.trace.torque_drive[:k + 1, 1]) > 1875.0                # the drive's torque did not
    # the same run with MEAS saying "not measured": the node checks its setpoints and does not trip
    monkeypatch.setattr(BusController, "attach_plant", lambda self, plant: None)
    s2 = summarize(run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime")).trace)
    assert [t for t in s2["trips"] if t.get("source") is not None] == []
    assert [t["motor"] for t in s2["supervisor_trips"]] == [2]
