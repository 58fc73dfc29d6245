# SPDX-License-Identifier: Apache-2.0
"""Processor in the loop (tbmhil.bus.pil, `tbm-hil run --pil`): the cross image in QEMU against `tbm-hil sim`.

The tests marked ``pil`` start qemu-system-arm with build/cross/<target>/pil.elf (`make pil-test` builds
the images, installs QEMU and runs them; they fail, never skip, without them). The others check the
count statistics and run everywhere.
"""

from __future__ import annotations

import shutil
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.bus import pil
from tbmhil.bus.harness import BusConfig
from tbmhil.output.trace import summarize
from tbmhil.simulation.loop import SimConfig, run_sim

REPO_ROOT = Path(__file__).resolve().parents[1]
MACHINE = REPO_ROOT / "firmware" / "machines" / "n4_m2.toml"
SETPOINT_STEP_NM = 0.05     # the SETPOINT scaling (firmware/schema/tbm.toml [proto.scaling])
OMEGA_M_STEP = 0.001        # the MEAS scaling of omega_m, rad/s


def test_count_stats_sequential_sums_the_agents() -> None:
    c = np.array([[np.nan, 100.0, 300.0, 200.0], [np.nan, 10.0, 30.0, 20.0]])
    s = pil.count_stats(c, "sequential", pil.TARGETS["cortex-m4f"], 0.01)
    assert s["samples"] == 3
    assert s["critical_path_instructions"] == {"p50": 220, "p99": 330, "max": 330}
    assert s["instructions_per_sample"]["max"] == 300 and s["instructions_per_sample"]["p50"] == 100
    assert s["instructions_per_sample_by_agent"]["2"]["max"] == 30
    lo, hi = pil.TARGETS["cortex-m4f"].cpi
    assert s["cpi_assumed"] == [lo, hi]
    assert s["cycles_estimate"]["low"] == pytest.approx(330 * lo)
    assert s["cycles_estimate"]["high"] == pytest.approx(330 * hi)
    assert s["cycles_estimate"]["time_ms_high"] == pytest.approx(1e3 * 330 * hi / 168e6)


def test_count_stats_parallel_takes_the_largest_agent() -> None:
    c = np.array([[100.0, 300.0, 50.0], [150.0, 30.0, 60.0]])
    s = pil.count_stats(c, "parallel", pil.TARGETS["cortex-m7"], 0.01)
    assert s["critical_path_instructions"]["max"] == 300
    assert s["critical_path_instructions"]["p50"] == 150


def test_validate_pil_refuses_what_the_image_cannot_run() -> None:
    cfg = SimConfig(scenario="set2", duration_s=0.1, motors=4, agents=2, iterations=3)
    pil.validate_pil(cfg, "lockstep", "cortex-m4f", str(MACHINE))     # the machine's own configuration
    with pytest.raises(ValueError, match="lockstep only"):
        pil.validate_pil(cfg, "realtime", "cortex-m4f", str(MACHINE))
    with pytest.raises(ValueError, match="choose from"):
        pil.validate_pil(cfg, "lockstep", "cortex-m3", str(MACHINE))
    with pytest.raises(ValueError, match="another configuration"):
        pil.validate_pil(SimConfig(scenario="set2", duration_s=0.1, motors=4, agents=2, iterations=2),
                         "lockstep", "cortex-m4f", str(MACHINE))


def test_every_image_gets_the_lockstep_clock() -> None:
    """The harness's copy of each image runs the lockstep clock (its timeouts count its own instructions, not
    the host's time while it sleeps), with its index and the timeouts it was given."""
    v = pil.image_values(5, (1000, 2000, pil.PIL_SYNC_PERIOD_US))
    assert v["tbm_image_lockstep_clock"] == 1
    assert v["tbm_image_agent_index"] == 5
    assert (v["tbm_image_meas_timeout_us"], v["tbm_image_step_timeout_us"]) == (1000, 2000)
    assert v["tbm_image_sync_period_us"] == pil.PIL_SYNC_PERIOD_US


# -- in QEMU ---------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def m4f_image() -> Path:
    img = pil.image_path("cortex-m4f")
    if shutil.which(pil.QEMU) is None or not img.is_file():
        pytest.fail(f"PIL needs {pil.QEMU} and {img}: run `make pil-test` (installs QEMU, builds the images)")
    return img


@pytest.mark.pil
def test_patch_elf_sets_the_agent_index(m4f_image: Path, tmp_path: Path) -> None:
    out = tmp_path / "a.elf"
    pil.patch_elf(m4f_image, out, {"tbm_image_agent_index": 7, "tbm_image_step_timeout_us": 123456})
    syms, secs = pil._elf_symbols(out.read_bytes())
    data = out.read_bytes()

    def value(name: str) -> int:
        addr = syms[name]
        for _t, a, off, size in secs:
            if _t == 1 and a <= addr < a + size:
                return int(struct.unpack_from("<I", data, off + addr - a)[0])
        raise AssertionError(name)

    assert value("tbm_image_agent_index") == 7
    assert value("tbm_image_step_timeout_us") == 123456
    assert value("tbm_image_meas_timeout_us") == 0          # untouched: the default timeouts
    with pytest.raises(pil.PilError, match="no symbol"):
        pil.patch_elf(m4f_image, out, {"no_such_symbol": 1})


@pytest.mark.pil
def test_pil_lockstep_matches_sim(m4f_image: Path) -> None:
    """Two agents, each the M4F image in QEMU, set2 on the nonlinear plant (1 s = 100 samples), against `sim`:
    the setpoints within one SETPOINT quantisation step, omega_m within the measurement step, nothing
    rejected, and every sample's instruction count on the bus."""
    kw: dict[str, Any] = dict(scenario="set2", duration_s=1.0, plant="nonlinear", motors=4, agents=2, iterations=3,
                              progress=False)
    result = pil.run_pil(SimConfig(**kw), BusConfig(iface="pil"), "cortex-m4f", machine_file=str(MACHINE))
    ref = run_sim(SimConfig(**kw))
    t = result.trace
    s = summarize(t)
    assert s["frames_rejected"]["total"] == 0, s["frames_rejected"]
    assert s["deadline_misses"] == 0 and s["late_frames"]["total"] == 0
    assert s["constraint_violations"] == 0
    d = np.abs(t.torque_set - ref.torque_set)
    assert d.max() <= SETPOINT_STEP_NM + 1e-9, f"max |T_pil - T_sim| = {d.max():.4g} N m"
    rmse = float(np.sqrt(np.mean((t.omega_m - ref.omega_m) ** 2)))
    assert rmse <= OMEGA_M_STEP, f"RMSE of omega_m against sim {rmse:.3g} rad/s"
    assert s["rmse_omega_m"] == pytest.approx(summarize(ref)["rmse_omega_m"], abs=OMEGA_M_STEP)
    p = s["pil"]
    assert p["target"] == "cortex-m4f" and p["samples"] == t.steps - 1   # sample k's count rides on k + 1
    counts = np.array([t.extra[f"bus.instructions.agent{a}"] for a in (1, 2)])
    assert np.all(np.isfinite(counts[:, :-1])) and np.all(counts[:, :-1] > 0)
    assert p["critical_path_instructions"]["max"] == int(np.max(counts[:, :-1].sum(axis=0)))
    # every sample solves 3 QPs per agent: far more than one solve, far less than a second of the core
    assert 50_000 < p["instructions_per_sample"]["p50"] <= p["instructions_per_sample"]["max"] < 50_000_000
    print(f"pil: identical setpoints {int(np.count_nonzero(d == 0))}/{d.size}, RMSE omega_m vs sim {rmse:.3g}, "
          f"counts {p['instructions_per_sample']}, critical path {p['critical_path_instructions']}")


#: How long the relay holds every frame of agent 1 in test_pil_timeouts_follow_no_host_delay, s: longer than
#: the agents' timeouts there (TIMEOUT_MS), as a slow or loaded host would.
RELAY_DELAY_S = 0.3
TIMEOUT_MS = 100.0


class _DelayedBus:
    """Agent 1's channel: the first frame of each of the relay's reads reaches the relay RELAY_DELAY_S late
    (a slow or loaded host); only the first, so that frames sent meanwhile (heartbeats) cannot keep the
    relay reading."""

    def __init__(self, bus: Any) -> None:
        self.bus = bus
        self.armed = False

    def recv(self, timeout: float | None = None) -> Any:
        m = self.bus.recv(timeout=timeout)
        if m is not None and self.armed:
            self.armed = False
            time.sleep(RELAY_DELAY_S)
        return m

    def __getattr__(self, name: str) -> Any:
        return getattr(self.bus, name)


class _DelayedRelay(pil.RelayBus):
    """The relay with agent 1's channel delayed."""

    def __init__(self, buses: Any) -> None:
        super().__init__([_DelayedBus(buses[0]), *buses[1:]])

    def _read(self, i: int) -> None:
        if i == 0:
            self.buses[0].armed = True
        super()._read(i)


@pytest.mark.pil
def test_pil_timeouts_follow_no_host_delay(m4f_image: Path, monkeypatch: pytest.MonkeyPatch,
                                           capfd: pytest.CaptureFixture[str]) -> None:
    """The relay holds agent 1's frames 0.3 s, three times the agents' 100-ms timeouts, as a slow or loaded
    host would; agent 2 sleeps in WFI meanwhile, and QEMU's virtual clock follows the host's while a core
    sleeps. On the lockstep clock (what run_pil gives the images) no timeout fires and the setpoints are
    sim's. Without it (tbm_image_lockstep_clock 0, the image as flashed: PIL_LOCKSTEP_CLOCK = 0 here) this
    test fails: with every frame of agent 1 delayed, upstream_timeout FAULTs at sample 0 (as n = 32, M = 16
    had with 16 QEMUs on 2 cores); with this delay (the first frame of each read) the run did not get past
    its first samples in 120 s."""
    monkeypatch.setattr(pil, "RelayBus", _DelayedRelay)
    kw: dict[str, Any] = dict(scenario="set2", duration_s=0.03, plant="nonlinear", motors=4, agents=2, iterations=3,
                              progress=False)
    bc = BusConfig(iface="pil", meas_timeout_ms=TIMEOUT_MS, step_timeout_ms=TIMEOUT_MS, wait_s=30.0)
    result = pil.run_pil(SimConfig(**kw), bc, "cortex-m4f", machine_file=str(MACHINE))
    s = summarize(result.trace)
    assert s["pil"]["lockstep_clock"] is True
    assert s["faults"] == 0, s["fault_list"]
    assert "fault from" not in capfd.readouterr().err
    d = np.abs(result.trace.torque_set - run_sim(SimConfig(**kw)).torque_set)
    assert d.max() <= SETPOINT_STEP_NM + 1e-9, f"max |T_pil - T_sim| = {d.max():.4g} N m"
