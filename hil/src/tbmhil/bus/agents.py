# SPDX-License-Identifier: Apache-2.0
"""The agent daemons of a bus run (build/host/bin/tbm-agent): command lines, start, stop.

One process per agent, ids and motors 1-based on their command line, the library's default
(contiguous) partition. Each writes a ready file (its CAN socket is open) into a private temporary
directory under /tmp (writable in the VM too); its stderr goes to ``agent<I>.log`` in that directory
or in ``log_dir``. :meth:`AgentProcesses.stop` sends SIGTERM to each process it started (by pid) and
collects the exit codes: 0 is a clean shutdown, anything else is reported with the log's tail.

The faults kill-agent and restart-agent of a SocketCAN run (bus/harness.py) use :meth:`AgentProcesses.kill`
(SIGKILL to that pid, reaped: a real dead node) and :meth:`AgentProcesses.restart` (the same command line
again, its log appended to; it does not wait for the ready file, the run goes on). An agent the fault
killed is not a failure at the end; a restarted one is judged by its new process.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .. import _resources
from ..control import native

AGENT_ENV = "TBM_AGENT"

#: tbm-agent exit codes (its --help)
EXIT_CODES = {0: "clean shutdown", 1: "system failure", 2: "bad option or configuration",
              3: "cannot open the CAN interface", 4: "CAN I/O failure", 5: "library error"}


class AgentError(RuntimeError):
    """An agent process failed (the message says which and shows its stderr)."""


def agent_path(path: str | None = None) -> Path:
    """The agent daemon: ``path``, else $TBM_AGENT, else the package's copy, else build/host/bin/tbm-agent
    of the checkout (tbmhil._resources)."""
    return Path(path) if path else _resources.agent_path()


def check_agent(path: Path) -> None:
    if not path.is_file() or not os.access(path, os.X_OK):
        raise FileNotFoundError(f"the agent daemon {path} is missing or not executable: build it with `make` "
                                f"(or point {AGENT_ENV} / --agent to it)")


def partition(n_motors: int, agents: int, coordination: str,
              agent_of_motor: list[int] | None = None) -> list[list[int]]:
    """The motors (0-based, ascending) of each agent: agent_of_motor (0-based), else the library's
    default partition."""
    extra: dict[str, Any] = {"agent_of_motor": agent_of_motor} if agent_of_motor else {}
    s = native.default_settings(n_motors, agents, coordination, **extra)
    owners: list[list[int]] = [[] for _ in range(s.n_agents)]
    for i in range(n_motors):
        owners[int(s.agent_of_motor[i])].append(i)
    return owners


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, (list, tuple)):
        return ",".join(_fmt(x) for x in v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def settings_args(controller: dict[str, Any], Ts_s: float) -> list[str]:
    """`--set KEY=VALUE` arguments of the agent for the controller overrides and the sample time."""
    out = ["--set", f"Ts_s={_fmt(float(Ts_s))}"]
    for key, value in controller.items():
        out += ["--set", f"{native.SETTING_ALIASES.get(key, key)}={_fmt(value)}"]
    return out


@dataclass(frozen=True)
class AgentSpec:
    """What one agent process gets: 1-based id and motors, and everything shared."""

    id: int
    motors: tuple[int, ...]  # 1-based


def agent_argv(exe: Path, spec: AgentSpec, *, iface: str, fd: bool, agents: int, n_motors: int, coordination: str,
               iterations: int, meas_timeout_ms: float, step_timeout_ms: float, ready_file: Path | None,
               Ts_s: float, controller: dict[str, Any], partition: list[int] | None = None,
               machine: str | None = None, sync_period_ms: float | None = None) -> list[str]:
    """The daemon's command line. With a machine file the daemon reads it too (the drive's parameters
    come from it only) and refuses any option here that differs from it."""
    argv = [str(exe), "--id", str(spec.id), "--motors", ",".join(str(m) for m in spec.motors), "--bus", iface]
    if machine:
        argv += ["--machine", str(machine)]
    if partition:
        argv += ["--partition", ",".join(str(a + 1) for a in partition)]
    if fd:
        argv.append("--fd")
    argv += ["--agents", str(agents), "--n-motors", str(n_motors), "--mode", coordination,
             "--iterations", str(iterations), "--meas-timeout-ms", f"{meas_timeout_ms:.6g}",
             "--step-timeout-ms", f"{step_timeout_ms:.6g}"]
    if sync_period_ms is not None:
        argv += ["--sync-period-ms", f"{sync_period_ms:.6g}"]
    if ready_file is not None:
        argv += ["--ready-file", str(ready_file)]
    return argv + settings_args(controller, Ts_s)


def _tail(path: Path, lines: int = 20) -> str:
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return ""
    return "\n".join(text.strip().splitlines()[-lines:])


class AgentProcesses:
    """The agent processes of one run. Use as a context manager (stops them on exit)."""

    def __init__(self, argvs: Sequence[Sequence[str]], ids: Sequence[int], *, log_dir: str | Path | None = None,
                 ready_timeout_s: float = 30.0, cpus: set[int] | None = None) -> None:
        self.tmp = Path(tempfile.mkdtemp(prefix="tbm-agents-"))
        self.log_dir = Path(log_dir) if log_dir else self.tmp
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.ids = list(ids)
        self.argvs = [list(a) for a in argvs]
        self.ready_timeout_s = ready_timeout_s
        self.procs: dict[int, subprocess.Popen[bytes]] = {}
        self.logs: dict[int, Path] = {i: self.log_dir / f"agent{i}.log" for i in self.ids}
        self.exit_codes: dict[int, int | None] = {}
        self.killed: list[int] = []
        self.fault_killed: set[int] = set()   # SIGKILLed by a fault (kill), not restarted since
        self.restarts: dict[int, int] = {}    # id -> restarts by a fault
        self.cpus = cpus          # CPU affinity of the agents (None: inherited)

    def ready_file(self, agent_id: int) -> Path:
        return self.tmp / f"agent{agent_id}.ready"

    def _spawn(self, i: int, mode: str) -> None:
        cpus = self.cpus
        pre = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
        with self.logs[i].open(mode) as err:
            self.procs[i] = subprocess.Popen(self.argvs[self.ids.index(i)], stdin=subprocess.DEVNULL, stdout=err,
                                             stderr=err, preexec_fn=pre)

    def start(self) -> None:
        for i in self.ids:
            self._spawn(i, "wb")
        t_end = time.monotonic() + self.ready_timeout_s
        waiting = set(self.ids)
        while waiting:
            for i in sorted(waiting):
                if self.ready_file(i).exists():
                    waiting.discard(i)
                    continue
                rc = self.procs[i].poll()
                if rc is not None:
                    self.exit_codes[i] = rc
                    raise AgentError(self._died(i, rc, "before it was ready"))
            if waiting and time.monotonic() > t_end:
                raise AgentError(f"agent(s) {', '.join(map(str, sorted(waiting)))} not ready after "
                                 f"{self.ready_timeout_s:g} s (no ready file)\n" +
                                 "\n".join(self.describe(i) for i in sorted(waiting)))
            if waiting:
                time.sleep(0.02)

    def _died(self, i: int, rc: int, when: str) -> str:
        what = EXIT_CODES.get(rc, f"signal {-rc}" if rc < 0 else "unknown")
        return f"agent {i} exited {rc} ({what}) {when}\n{self.describe(i)}"

    def describe(self, i: int) -> str:
        tail = _tail(self.logs[i])
        cmd = " ".join(self.argvs[self.ids.index(i)])
        return f"  agent {i}: {cmd}\n" + ("\n".join("    | " + ln for ln in tail.splitlines()) if tail else
                                          "    | (no output)")

    def kill(self, i: int) -> None:
        """SIGKILL agent i (by its pid) and reap it: from here its node is silent (the fault kill-agent)."""
        p = self.procs[i]
        if p.poll() is None:
            try:
                p.send_signal(signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.wait()
        self.exit_codes[i] = p.returncode
        self.fault_killed.add(i)

    def restart(self, i: int) -> None:
        """Start agent i again with its command line (killed first if it still runs: restart-agent is a new
        process, its state lost). Returns at once; the new process writes its ready file when its socket is open."""
        if self.procs[i].poll() is None:
            self.kill(i)
        self.ready_file(i).unlink(missing_ok=True)
        self._spawn(i, "ab")
        self.fault_killed.discard(i)
        self.exit_codes.pop(i, None)
        self.restarts[i] = self.restarts.get(i, 0) + 1

    def check_alive(self) -> None:
        """Raise AgentError if a started agent has exited (not one a fault killed)."""
        for i, p in self.procs.items():
            if i in self.fault_killed:
                continue
            rc = p.poll()
            if rc is not None:
                self.exit_codes[i] = rc
                raise AgentError(self._died(i, rc, "during the run"))

    def stop(self, timeout_s: float = 10.0) -> dict[int, int | None]:
        """SIGTERM to every process still running (by pid), wait, SIGKILL after timeout_s. Exit codes by id."""
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    p.send_signal(signal.SIGTERM)
                except ProcessLookupError:
                    pass
        t_end = time.monotonic() + timeout_s
        for i, p in self.procs.items():
            try:
                p.wait(timeout=max(0.0, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
                self.killed.append(i)
            self.exit_codes[i] = p.returncode
        return dict(self.exit_codes)

    def failures(self) -> list[str]:
        """Reports of the agents that did not exit 0 (after stop)."""
        out = []
        for i in self.ids:
            rc = self.exit_codes.get(i)
            if i in self.fault_killed and rc == -signal.SIGKILL:
                continue          # the fault kill-agent did this
            if i in self.killed:
                out.append(f"agent {i} did not stop within the SIGTERM timeout and was killed (exit {rc})\n"
                           f"{self.describe(i)}")
            elif rc not in (0, None):
                out.append(self._died(i, rc, "at SIGTERM"))
        return out

    def cleanup(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __enter__(self) -> AgentProcesses:
        return self

    def __exit__(self, *exc: object) -> None:
        if any(p.poll() is None for p in self.procs.values()):
            self.stop()
        self.cleanup()
