# SPDX-License-Identifier: Apache-2.0
"""Fault injection: SPEC parsing, the plant's drive faults and stale-setpoint timeout, the loop's
measurement and load faults, bus faults over the FakeBus and the loopback bus, the summary fields."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
import pytest

from tbmhil.bus.harness import BusConfig, run_bus, validate_run
from tbmhil.control import native
from tbmhil.output.trace import summarize
from tbmhil.simulation.faults import fault_arg, glitch, parse_fault
from tbmhil.simulation.loop import SimConfig, run_sim
from tbmhil.simulation.plant import Plant

GOOD = [
    ("drop:0.5", dict(kind="drop", p=0.5, cls=None, at_s=0.0, duration_s=None)),
    ("drop:1:setpoint@2+0.5", dict(kind="drop", p=1.0, cls="SETPOINT", at_s=2.0, duration_s=0.5)),
    ("delay:3", dict(kind="delay", ms=3.0)),
    ("corrupt:0.01", dict(kind="corrupt", p=0.01)),
    ("replay:0.1@1", dict(kind="replay", p=0.1, at_s=1.0)),
    ("kill-agent:2@3+1", dict(kind="kill-agent", agent=2, at_s=3.0, duration_s=1.0)),
    ("restart-agent:1@4", dict(kind="restart-agent", agent=1, at_s=4.0)),
    ("babble:0x001@1", dict(kind="babble", ident=1)),
    ("spoof:384@1", dict(kind="spoof", ident=384)),
    ("sync-loss@5", dict(kind="sync-loss", at_s=5.0)),
    ("sync-jump:32767@5", dict(kind="sync-jump", value=32767.0)),
    ("drive-fail:3@2", dict(kind="drive-fail", motor=3, at_s=2.0)),
    ("drive-stuck:1:900@2", dict(kind="drive-stuck", motor=1, value=900.0)),
    ("drive-overshoot:4:1.5@2", dict(kind="drive-overshoot", motor=4, value=1.5)),
    ("meas-glitch:omega_p_2:0@1", dict(kind="meas-glitch", signal="omega_p_2", value=0.0)),
    ("meas-glitch:load:1e20@1", dict(kind="meas-glitch", signal="load", value=1e20)),
    ("load-step:50000@1", dict(kind="load-step", value=50000.0)),
]


@pytest.mark.parametrize("spec,want", GOOD, ids=[g[0] for g in GOOD])
def test_good_specs(spec: str, want: dict[str, Any]) -> None:
    f = parse_fault(spec)
    for k, v in want.items():
        assert getattr(f, k) == v, k
    assert f.plant == f.kind.startswith(("drive-", "meas-", "load-"))


BAD = [
    ("explode@1", "unknown kind"), ("drop:1.5", "within 0..1"), ("drop:0.1:STATUS", "CLASS must be one of"),
    ("drop", r"takes drop:P\[:CLASS\]"), ("kill-agent:1", "needs @T"), ("kill-agent:x@1", "not an integer"),
    ("drive-fail:0@1", "within 1..32"), ("meas-glitch:speed:1@1", "SIGNAL must be"),
    ("meas-glitch:load:1@1+2", "one sample"), ("sync-jump:0.5@1", "integer within 1..65535"),
    ("drive-stuck:1:-5@1", ">= 0"), ("load-step:1@-1", "T must be >= 0"), ("delay:nan", "finite"),
    ("babble:0x800@1", "within 0..2047"), ("drop:0.1@1+0", "D must be > 0"),
]


@pytest.mark.parametrize("spec,msg", BAD, ids=[b[0] for b in BAD])
def test_bad_specs(spec: str, msg: str) -> None:
    with pytest.raises(ValueError, match=msg):
        parse_fault(spec)
    with pytest.raises(argparse.ArgumentTypeError, match=msg):
        fault_arg(spec)


def test_bad_spec_on_the_command_line_exits_2(cli: Any) -> None:
    r = cli("sim", "--fault", "drop:7")
    assert r.returncode == 2 and "argument --fault: probability P must be within 0..1" in r.stderr
    r = cli("sim", "--fault", "drop:0.1", "--duration", "0.1")
    assert r.returncode == 2 and "needs `tbm-hil run`" in r.stderr


# ---- the plant ----------------------------------------------------------------------------------

def _plant(**kw: Any) -> Plant:
    p = Plant(native.default_params(4).plant, 0.01, drive_tau_s=0.002, **kw)
    p.reset_equilibrium(4.0, 0.0)
    return p


def test_stale_setpoint_drives_go_to_zero_after_the_timeout() -> None:
    p = _plant(drive_stale_timeout_s=0.05)
    u = p.torque_drive.copy()
    fresh = np.array([True, True, False, True])
    for k in range(5):        # 5 samples without a setpoint: 0.05 s old, not older than the timeout
        p.step(u * 0.0 + 1234.0, 0.0, fresh)   # what the others send; motor 3 keeps its last one
        assert not p.stale.any(), k
    assert p.torque_drive[2] == pytest.approx(u[2], rel=1e-6)
    p.step(u, 0.0, fresh)       # the 6th: older than 0.05 s
    assert p.stale.tolist() == [False, False, True, False]
    for _ in range(3):
        p.step(u, 0.0, fresh)
    assert abs(p.torque_drive[2]) < 1e-3 * abs(u[2])       # the lag (2 ms) has taken it to 0
    assert p.torque_drive[0] == pytest.approx(u[0], rel=1e-3)
    p.step(u, 0.0)              # a setpoint again: the drive follows it
    assert not p.stale.any()


def test_fresh_setpoints_change_nothing() -> None:
    a, b = _plant(), _plant(drive_stale_timeout_s=1e-6)
    u = np.array([800.0, 900.0, 1000.0, 1100.0])
    for _ in range(10):
        a.step(u, 1e5)
        b.step(u, 1e5, np.ones(4, dtype=bool))
    assert np.array_equal(a.state_vector(), b.state_vector())


@pytest.mark.parametrize("mode,value,expect", [("fail", 0.0, 0.0), ("stuck", 321.0, 321.0),
                                               ("overshoot", 1.5, 1.5 * 1000.0)])
def test_drive_faults(mode: str, value: float, expect: float) -> None:
    p = _plant()
    p.set_drive_fault(1, mode, value)
    for _ in range(5):
        p.step([1000.0] * 4, 0.0)
    assert p.torque_drive[1] == pytest.approx(expect, rel=1e-6, abs=1e-6)
    assert p.torque_drive[0] == pytest.approx(1000.0, rel=1e-6)
    with pytest.raises(ValueError, match="unknown drive fault"):
        p.set_drive_fault(0, "melt")


# ---- the loop (sim) -----------------------------------------------------------------------------

def _sim(*faults: str, **kw: Any) -> Any:
    base: dict[str, Any] = dict(scenario="step", plant="linear", duration_s=1.5,
                                faults=[parse_fault(f) for f in faults])
    base.update(kw)
    return run_sim(SimConfig(**base))


def test_plant_faults_in_sim_and_the_summary_fields() -> None:
    ref = _sim()
    t = _sim("drive-fail:2@1", "load-step:20000@1.2")
    k = 100
    assert np.array_equal(t.torque_drive[: k + 1], ref.torque_drive[: k + 1])
    assert np.all(t.torque_drive[k + 1:, 1] == 0.0)
    assert np.all(t.load_Nm[120:] == ref.load_Nm[120:] + 20000.0) and np.all(t.load_Nm[:120] == ref.load_Nm[:120])
    s = summarize(t)
    assert s["violations"] == 0 and s["trips"] == []
    fi = s["fault_injection"]
    assert [e["spec"] for e in fi] == ["drive-fail:2@1", "load-step:20000@1.2"]
    e = fi[0]
    assert e["injected_at_s"] == pytest.approx(1.0) and e["cleared_at_s"] is None
    assert e["samples_without_setpoint"] == {"1": 0, "2": 0, "3": 0, "4": 0}
    assert e["max_abs_err_omega_m"]["during"] > 0 and e["max_abs_err_omega_m"]["after"] is None
    for key in ("detected_at_s", "detected_by", "recovered_at_s", "counters"):
        assert key in e
    assert "fault_injection" not in summarize(ref)


def test_meas_glitch_replaces_one_sample_the_controller_reads() -> None:
    ref = _sim(duration_s=1.2)
    # (a pinion speed: by default the controller corrects from the motor side, correction_motor_side = 1)
    t = _sim("meas-glitch:omega_p_2:0@1", duration_s=1.2)
    k = 100
    assert np.array_equal(t.torque_set[:k], ref.torque_set[:k])
    assert not np.array_equal(t.torque_set[k], ref.torque_set[k])   # the controller saw omega_p_2 = 0
    assert np.array_equal(t.omega_m[: k + 1], ref.omega_m[: k + 1])    # the plant's own speed is not changed
    e = summarize(t)["fault_injection"][0]
    assert e["cleared_at_s"] == pytest.approx(1.01)


def test_glitch_is_the_meas_glitch_fault() -> None:
    """faults.glitch (what the plausibility tests use) is the Fault of --fault meas-glitch: one
    implementation in the loop (PlantFaults.measure), the same checks."""
    g, f = glitch("omega_p_2", 0.0, 1.0), parse_fault("meas-glitch:omega_p_2:0@1")
    assert (g.kind, g.signal, g.value, g.at_s, g.duration_s) == (f.kind, f.signal, f.value, f.at_s, f.duration_s)
    assert parse_fault(g.spec) == g
    with pytest.raises(ValueError, match="SIGNAL must be"):
        glitch("speed", 1.0, 1.0)
    assert not hasattr(SimConfig(), "glitches")


# ---- the bus ------------------------------------------------------------------------------------

def test_bus_faults_need_loopback_and_realtime() -> None:
    cfg = SimConfig(scenario="step", duration_s=1.0, faults=[parse_fault("drop:0.1")])
    with pytest.raises(ValueError, match="needs --loopback"):
        validate_run(cfg, BusConfig(timing="realtime"), check_daemon=False)
    with pytest.raises(ValueError, match="--timing realtime"):
        validate_run(cfg, BusConfig(loopback=True), check_daemon=False)
    validate_run(cfg, BusConfig(loopback=True, timing="realtime"), check_daemon=False)
    cfg = SimConfig(scenario="step", duration_s=1.0, faults=[parse_fault("sync-loss@0.5")])
    validate_run(cfg, BusConfig(timing="realtime"), check_daemon=False)   # the harness's own: SocketCAN too


def test_frame_classes_come_from_the_c_id_plan() -> None:
    cls = native.frame_classes()
    proto = native.Proto()
    assert cls[proto.frame_id("sync", "classic", 0)][0] == "sync"
    assert cls[proto.frame_id("setpoint", "fd", 1)] == ("setpoint", 1)
    assert cls[proto.frame_id("trip", "classic", native.SUPERVISOR)][0] == "trip"
    assert {t for t, _ in cls.values()} >= {"sync", "meas", "seq", "setpoint", "status", "fault", "config"}


def test_loopback_without_faults_equals_sim() -> None:
    cfg = SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=True)
    r = run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime"))
    ref = run_sim(SimConfig(scenario="step", plant="linear", duration_s=0.5, fd=True))
    assert np.array_equal(r.trace.torque_set, ref.torque_set)
    s = summarize(r.trace)
    assert s["deadline_misses"] == 0 and s["faults"] == 0 and s["violations"] == 0


def test_drop_all_setpoints_on_the_loopback_bus_stops_the_drives_after_the_timeout() -> None:
    """drop:1:SETPOINT from 0.3 s: the drives get no setpoint from then on, go to 0 N m once their last
    one is older than the timeout, and the summary says so."""
    cfg = SimConfig(scenario="step", plant="linear", duration_s=0.6, fd=True,
                    faults=[parse_fault("drop:1:SETPOINT@0.3")], fault_seed=1)
    r = run_bus(cfg, BusConfig(fd=True, loopback=True, timing="realtime"))
    t = r.trace
    k = 30
    assert np.all(np.abs(t.torque_drive[k + 7:]) < 0.1)   # stale after 6 samples, then the lag (2 ms)
    assert np.all(np.abs(t.torque_drive[k]) > 100.0)
    s = summarize(t)
    e = s["fault_injection"][0]
    assert e["samples_without_setpoint"] == {str(i): 30 for i in range(1, 5)}
    assert e["counters"]["bus.dropped"] == 60 and e["counters"]["plant.stale_samples.m1"] == 25
    assert e["detected_by_supervisor"]["by"].startswith("supervisor: no setpoint")
    assert s["violations"] == 0 and s["deadline_misses"] == 30


class _DroppingFakeBus:
    """test_hil_cli's FakeBus agents with every SETPOINT lost from sample `k0` (the relay drops them)."""

    def __init__(self, inner: Any, k0: int) -> None:
        self.inner, self.k0 = inner, k0
        self.sp_ids = {native.Proto().frame_id("setpoint", "fd", a) for a in range(2)}

    def send(self, msg: Any, timeout: float | None = None) -> None:
        self.inner.send(msg, timeout)

    def recv(self, timeout: float | None = None) -> Any:
        m = self.inner.recv(timeout)
        if m is not None and m.arbitration_id in self.sp_ids and self.inner.k >= self.k0:
            return None
        return m

    def shutdown(self) -> None:
        pass


def test_drop_setpoints_over_the_fakebus_harness() -> None:
    from test_hil_cli import FakeBus
    cfg = SimConfig(scenario="set3", plant="linear", duration_s=0.3, Ts_s=0.02, seed=2, fd=True,
                    drive_stale_timeout_s=0.05)
    r = run_bus(cfg, BusConfig(fd=True, timing="realtime"), bus=_DroppingFakeBus(FakeBus(cfg, True), 5))
    t = r.trace
    assert t.extra["drive.no_setpoint.m1"][5:].all() and not t.extra["drive.no_setpoint.m1"][:5].any()
    # Ts = 20 ms: the setpoint of sample 4 is 60 ms old, older than 50 ms, at sample 7
    assert t.extra["drive.stale.m1"][5:7].sum() == 0 and t.extra["drive.stale.m1"][7:].all()
    assert np.all(np.abs(t.torque_drive[10:]) < 1e-3)
