# SPDX-License-Identifier: Apache-2.0
"""`tbm-hil run --drives cia402` over vcan0: tbm-agent processes drive simulated CiA 402 drives
(canopen LocalNodes from firmware/proto/tbm_drive.eds) by RPDO1 and read their TPDO1; a drive fault
(statusword fault bit) reaches the agents (FAULT DRIVE) and the supervisor (trip "drive fault").

The CLI runs in this process (tbmhil.cli.main): in the VM a new Python process costs minutes of imports.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.cli import main

pytestmark = pytest.mark.hil

N = 4


def _run(out: Path, *extra: str) -> dict[str, Any]:
    summary = out / "summary.json"
    csv = out / "trace.csv"
    rc = main(["run", "--drives", "cia402", "--fd", "--scenario", "set3", "--duration", "1.0", "--plant", "linear",
               "--motors", str(N), "--agents", "2", "--summary", str(summary), "--csv", str(csv), "--quiet",
               *extra])
    assert rc == 0
    s: dict[str, Any] = json.loads(summary.read_text())
    s["_csv"] = csv
    return s


def _torque_set(csv: Path) -> np.ndarray:
    head = csv.read_text().splitlines()[0].split(",")
    data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    cols = [i for i, h in enumerate(head) if h.startswith("torque_set")]
    assert len(cols) == N, head
    return np.asarray(data[:, cols])


def test_run_drives_cia402_on_vcan(hil_out: Path, report: dict[str, Any]) -> None:
    out = hil_out / "cia402"
    out.mkdir(exist_ok=True)
    s = _run(out)
    d = s["drives"]
    assert d["protocol"] == "cia402"
    assert d["states"] == {str(i): "operation_enabled" for i in range(1, N + 1)}
    assert d["rpdos"] == {str(i): s["steps"] for i in range(1, N + 1)} and d["faults"] == []
    assert s["deadline_misses"] == 0 and s["frames_rejected"]["total"] == 0
    assert s["frames_by_type"]["rx"]["setpoint"] == 0 and s["frames_by_type"]["rx"]["pdo"] == N * s["steps"]
    assert s["frames_by_type"]["tx"]["pdo"] == N * s["steps"]
    assert s["supervisor_trips"] == []
    T = _torque_set(s["_csv"])
    assert np.all(T[:3] == 0.0) and np.all(T[3] > 0.0)       # Switch on disabled -> Operation enabled
    assert np.allclose(T / 1.875, np.round(T / 1.875), atol=1e-6)
    report.update(samples=s["steps"], rmse_omega_m=s["rmse_omega_m"], bus_load_pct=round(s["bus_load_pct"], 2),
                  round_trip_us=s["round_trip_us"], frames_per_sample=s["frames_per_sample"])


def test_drive_fault_reaches_agents_and_supervisor_on_vcan(hil_out: Path, report: dict[str, Any]) -> None:
    out = hil_out / "cia402_fault"
    out.mkdir(exist_ok=True)
    s = _run(out, "--fault", "drive-fault:3@0.5")
    d = s["drives"]
    assert d["faults"][0]["motor"] == 3 and d["faults"][0]["reason"] == "statusword"
    assert d["states"]["3"] == "fault"
    assert any(t["motor"] == 3 and t["cause"] == "drive fault" for t in s["supervisor_trips"])
    e = s["fault_injection"][0]
    assert e["detected_by_nodes"]["by"].endswith(f"FAULT drive (detail {2 << 8 | 1})")
    T = _torque_set(s["_csv"])
    k = 52
    assert np.all(T[k:, 2] == 0.0) and np.all(T[k:, [0, 1, 3]] > 0.0)
    report.update(detected_at_s=e["detected_at_s"], by=e["detected_by"])
