# SPDX-License-Identifier: Apache-2.0
"""tbmhil: HIL rig, plant model and CLI of the TBM cutterhead drive controller.

From Python (a notebook, a script), one call runs a scenario closed loop with the C controller
in this process, as ``tbm-hil sim`` does::

    import tbmhil
    result = tbmhil.simulate(scenario="set3", motors=4, agents=2, duration_s=5.0)
    result.summary["rmse_omega_m"]          # the summary `tbm-hil sim --summary` writes
    result.trace.t_s, result.trace.omega_m   # the trace as numpy arrays (tbmhil.output.trace.Trace)
    result.write_rrd("set3.rrd")             # open with: rerun set3.rrd

The package, by layer (each imports only the layers above it in this list):

* :mod:`tbmhil.params`: the parameter types every layer shares (the plant's, the mesh nonlinearity);
* :mod:`tbmhil.output`: the trace, its summary, CSV and rerun output, plots;
* :mod:`tbmhil.control`: the ctypes binding of the C library (``native``);
* :mod:`tbmhil.simulation`: the plant, the scenarios, the closed loop;
* :mod:`tbmhil.bus`: the CAN protocol, bus load, CAN logs, agent processes, the harness over
  SocketCAN and the virtme-ng VM;
* :mod:`tbmhil.cli`: the ``tbm-hil`` command, one module per subcommand.

Glossary (one name per concept, in Python and on the command line):

``iterations``
    The coordination iterations per sample of Algorithm 1, p_max in the design; ``--iterations``.
    The C library calls it ``max_iterations`` (tbm_agent_settings_t, tbm-agent ``--iterations``);
    ``iterations_used`` is how many a sample took, at most ``iterations``.
``coordination``
    sequential | parallel | decentralized | centralized (``native.COORDINATIONS``); ``--coordination``.
    The C library calls it the mode (tbm_mode_t, tbm_agent_settings_t.mode, tbm-agent ``--mode``).
``timing``
    lockstep | realtime: how ``tbm-hil run`` paces the samples over the bus
    (``bus.harness.TIMINGS``); ``--timing`` (``--mode`` is kept as its former name).
``Controller``
    The closed loop's controller protocol (:class:`tbmhil.simulation.loop.Controller`), with two
    implementations: :class:`~tbmhil.simulation.loop.InProcessController` (the C library's
    coordinator in this process, :class:`tbmhil.control.native.Coordinator`) and
    :class:`tbmhil.bus.harness.BusController` (the agents over CAN).

Units are SI (s, rad/s, N m); a name's suffix says which where it could be doubted (``Ts_s``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:
    from .output.trace import Trace
    from .simulation.loop import SimConfig

__all__ = ["Result", "__version__", "simulate"]


@dataclass(frozen=True)
class Result:
    """One run of :func:`simulate`: what was run, its trace and its summary."""

    config: SimConfig
    trace: Trace
    summary: dict[str, Any]

    def write_rrd(self, path: str | Path) -> Path:
        """The rerun recording (as ``tbm-hil sim --rrd``); returns the path."""
        from .output.trace import write_rrd
        write_rrd(self.trace, path, progress=False)
        return Path(path)

    def write_csv(self, path: str | Path) -> Path:
        """The CSV trace, one row per sample (as ``tbm-hil sim --csv``); returns the path."""
        from .output.trace import write_csv
        write_csv(self.trace, path)
        return Path(path)


def simulate(scenario: str = "set3", *, motors: int = 4, agents: int = 2, coordination: str = "sequential",
             iterations: int = 3, duration_s: float | None = None, seed: int = 0, plant: str = "nonlinear",
             Ts_s: float = 0.01, load_Nm: float | None = None, load_period_s: float | None = None,
             torque_Nm: float | None = None, profile_csv: str | None = None, drive_tau_s: float = 0.002,
             substeps: int = 20, double: bool = False, controller: dict[str, Any] | None = None,
             progress: bool = False) -> Result:
    """Run one scenario closed loop with the C controller in this process (``tbm-hil sim``).

    The keywords are the options of ``tbm-hil sim`` (:class:`tbmhil.simulation.loop.SimConfig`):
    ``scenario`` one of ``tbmhil.simulation.scenarios.SCENARIOS``; ``duration_s`` None for the
    scenario's own; ``plant`` "linear" or "nonlinear"; ``controller`` overrides of the C settings
    by field name (``--set``, e.g. ``{"w_share": 0.0}``); ``double`` the double-precision build.
    Bad options raise ValueError (or tbmhil.control.native.TbmError, from the C library's checks)
    before the run starts.
    """
    from .output.trace import summarize
    from .simulation.loop import SimConfig, build_sim, run_loop
    cfg = SimConfig(scenario=scenario, coordination=coordination, iterations=iterations, motors=motors, agents=agents,
                    duration_s=duration_s, seed=seed, plant=plant, torque_Nm=torque_Nm, load_Nm=load_Nm,
                    load_period_s=load_period_s, profile_csv=profile_csv, Ts_s=Ts_s, drive_tau_s=drive_tau_s,
                    substeps=substeps, double=double, controller=dict(controller or {}), progress=progress)
    trace = run_loop(cfg, *build_sim(cfg))
    return Result(config=cfg, trace=trace, summary=summarize(trace))
