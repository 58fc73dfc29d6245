# SPDX-License-Identifier: Apache-2.0
"""The live rerun view (tbmhil.output.live; `tbm-hil sim|run --spawn / --connect [URL] / --serve`): the options,
the samples streamed while the loop runs (not after it), and a real run streamed to a rerun server on the
loopback address that saves what it receives."""

from __future__ import annotations

import argparse
import re
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tbmhil.cli import build_parser
from tbmhil.output import live
from tbmhil.output import trace as tr
from tbmhil.simulation.loop import SimConfig, build_sim, run_loop

RERUN = Path(sys.executable).parent / "rerun"  # the rerun CLI installed with rerun-sdk in the venv


# ---- options ------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["sim", "run"])
def test_live_options_parse(command: str) -> None:
    p = build_parser()
    assert live.target_of(p.parse_args([command])) is None
    assert live.target_of(p.parse_args([command, "--spawn"])) == live.LiveTarget("spawn")
    assert live.target_of(p.parse_args([command, "--serve"])) == live.LiveTarget("serve")
    assert live.target_of(p.parse_args([command, "--connect"])) == live.LiveTarget("connect", live.DEFAULT_URL)
    assert live.target_of(p.parse_args([command, "--connect", "9877"])) == \
        live.LiveTarget("connect", "rerun+http://127.0.0.1:9877/proxy")
    url = "rerun+https://viewer.example:443/proxy"
    assert live.target_of(p.parse_args([command, "--connect", url])) == live.LiveTarget("connect", url)


@pytest.mark.parametrize("bad", ["http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1:9876/", "99999", "x"])
def test_connect_url_rejects_what_rerun_rejects(bad: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        live.connect_url(bad)


def test_live_modes_exclude_each_other(cli: Any) -> None:
    r = cli("sim", "--spawn", "--serve")
    assert r.returncode == 2 and "not allowed with argument" in r.stderr, r.stderr


def test_live_options_in_help(cli: Any) -> None:
    for command in ("sim", "run"):
        out = cli(command, "--help").stdout
        for opt in ("--spawn", "--connect [URL]", "--serve", "live view (rerun)"):
            assert opt in out, (command, opt)


def test_run_live_refuses_the_vm_fallback_and_pil(cli: Any) -> None:
    from tbmhil.bus import vm
    if vm.can_support("vcan0")[0]:
        pytest.skip("this machine has SocketCAN: no VM fallback to refuse")
    r = cli("run", "--connect", "--duration", "0.1")
    assert r.returncode == 2 and "the live view needs the run in this process" in r.stderr, r.stderr
    r = cli("run", "--pil", "cortex-m7", "--spawn", "--duration", "0.1")
    assert r.returncode == 2 and "not supported" in r.stderr, r.stderr


# ---- streamed during the run --------------------------------------------------------------------


class RecordingDouble:
    """Stands for a rerun RecordingStream: records what is sent, in order, with the events of the loop."""

    def __init__(self, events: list[tuple[str, Any]]) -> None:
        self.events = events
        self.rows: dict[str, list[float]] = {}
        self.times: dict[str, list[float]] = {}
        self.static: set[str] = set()
        self.blueprints = 0

    def log(self, ent: str, *_: Any, static: bool = False) -> None:
        if static:
            self.static.add(ent)

    def send_columns(self, ent: str, indexes: list[Any], columns: Any) -> None:
        import pyarrow as pa
        assert indexes[0].timeline_name() == tr.TIMELINE
        secs = [x / 1e9 for x in indexes[0].as_arrow_array().cast(pa.int64()).to_pylist()]
        self.wall = [x / 1e9 for x in indexes[1].as_arrow_array().cast(pa.int64()).to_pylist()] \
            if len(indexes) > 1 else []
        self.times.setdefault(ent, []).extend(secs)
        self.events.append(("send", (ent, secs[-1])))
        self.timelines = [i.timeline_name() for i in indexes]

    def send_blueprint(self, *_: Any, **__: Any) -> None:
        self.blueprints += 1

    def flush(self) -> None:
        pass

    def disconnect(self) -> None:
        self.events.append(("disconnect", None))


def test_samples_are_sent_while_the_loop_runs() -> None:
    """Every sample goes out before the controller computes a later one (flush interval 0 on a clock that
    ticks), so a viewer sees the run as it happens; finish() adds the summary and the dashboard."""
    cfg = SimConfig(scenario="set3", duration_s=0.3, seed=1)
    drive, scen, plant, ctrl, meta = build_sim(cfg)
    assert ctrl is not None
    events: list[tuple[str, Any]] = []
    step = ctrl.step

    def stepping(k: int, *a: Any) -> Any:
        events.append(("step", k))
        return step(k, *a)

    ctrl.step = stepping  # type: ignore[method-assign, assignment]
    ticks = iter(range(10**6))
    rec = RecordingDouble(events)
    stream = live.LiveStream(rec, flush_s=0.5, clock=lambda: float(next(ticks)))
    trace = run_loop(cfg, drive, scen, plant, ctrl, meta, live=stream)
    K = trace.steps
    assert stream.flushes == K
    # the order of the loop: step k, then the send of sample k, before step k + 1
    last_sent = -1
    for what, x in events:
        if what == "step":
            assert x == last_sent + 1, ("a step before its predecessor was sent", x, last_sent)
        else:
            ent, t_last = x
            if ent == "/speed/omega_m":
                last_sent = int(round(t_last / cfg.Ts_s))
    assert last_sent == K - 1
    stream.finish(trace, tr.summarize(trace))
    assert rec.times["/speed/omega_m"] == pytest.approx(trace.t_s.tolist())   # each sample once, in order
    assert set(rec.times) == set(tr.entity_paths(trace)) - {"/summary"}
    assert "/summary" in rec.static and rec.blueprints == 1
    assert rec.timelines == [tr.TIMELINE]        # sim: no wall clock
    stream.close()
    assert events[-1] == ("disconnect", None)


def test_flush_interval_batches_the_samples() -> None:
    cfg = SimConfig(scenario="step", duration_s=1.0, seed=1)
    drive, scen, plant, ctrl, meta = build_sim(cfg)
    now = [0.0]

    def clock() -> float:
        now[0] += 0.01          # 10 ms of wall clock per sample: a flush every 25 samples at 0.25 s
        return now[0]

    rec = RecordingDouble([])
    stream = live.LiveStream(rec, flush_s=0.25, clock=clock)
    trace = run_loop(cfg, drive, scen, plant, ctrl, meta, live=stream)
    assert 3 <= stream.flushes <= 5 and stream.sent == trace.steps == 100
    assert rec.times["/speed/omega_m"] == pytest.approx(trace.t_s.tolist())


def test_realtime_run_streams_a_wall_clock_timeline() -> None:
    """A realtime run on a bus with the system's clock (the in-memory FakeBus of test_hil_cli): the live stream
    and the trace carry wall_time (the SYNC's Unix time) beside sim_time; the .rrd has both timelines."""
    from test_hil_cli import FakeBus, _cfg

    from tbmhil.bus.harness import BusConfig, run_bus
    cfg = _cfg(duration_s=0.2, Ts_s=0.02)
    rec = RecordingDouble([])
    stream = live.LiveStream(rec, flush_s=0.0)
    t0 = time.time()
    r = run_bus(cfg, BusConfig(fd=True, timing="realtime"), bus=FakeBus(cfg, True), live=stream)
    t1 = time.time()
    w = r.trace.wall_time_s
    assert w is not None and w.shape == (r.trace.steps,)
    assert t0 <= w[0] and w[-1] <= t1 and np.all(np.diff(w) > 0)
    assert rec.timelines == [tr.TIMELINE, tr.WALL_TIMELINE]
    stream.finish(r.trace, tr.summarize(r.trace))
    assert rec.timelines == [tr.TIMELINE, tr.WALL_TIMELINE]
    # lockstep: no wall clock
    lock = run_bus(cfg, BusConfig(fd=True), bus=FakeBus(cfg, True))
    assert lock.trace.wall_time_s is None


def test_rrd_has_the_wall_clock_timeline(tmp_path: Path) -> None:
    t = tr.synthetic_trace(steps=50, motors=2)
    t.wall_time_s = 1.7e9 + 0.01 * np.arange(50)
    p = tmp_path / "w.rrd"
    tr.write_rrd(t, p, progress=False)
    vv = subprocess.run([str(RERUN), "rrd", "print", "-vv", "--entity", "/speed/omega_m", str(p)],
                        capture_output=True, text=True, timeout=120)
    assert vv.returncode == 0, vv.stderr
    assert "index_name: sim_time" in vv.stdout and "index_name: wall_time" in vv.stdout
    assert "Timestamp" in vv.stdout
    t.wall_time_s = None
    tr.write_rrd(t, p, progress=False)
    vv = subprocess.run([str(RERUN), "rrd", "print", "-vv", "--entity", "/speed/omega_m", str(p)],
                        capture_output=True, text=True, timeout=120)
    assert "index_name: wall_time" not in vv.stdout


# ---- a real stream to a rerun server ------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_CHUNK = re.compile(r"^Chunk\(\S+\) with (\d+) rows .* - (/\S*) - data columns: \[(.*)\]$")


def _rows(path: Path) -> list[tuple[int, str, str]]:
    out = subprocess.run([str(RERUN), "rrd", "print", str(path)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return [(int(m.group(1)), m.group(2), m.group(3)) for m in map(_CHUNK.match, map(str.strip,
                                                                                    out.stdout.splitlines())) if m]


@pytest.fixture
def receiver(tmp_path: Path) -> Any:
    """`rerun --bind 127.0.0.1 --port P --save FILE`: a headless rerun server that saves what it receives."""
    port = _free_port()
    saved = tmp_path / "received.rrd"
    proc = subprocess.Popen([str(RERUN), "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.1)
    else:
        proc.kill()
        pytest.fail("the rerun server did not start listening")
    yield port, saved, proc
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _wait_for(saved: Path, ent: str, rows: int, timeout_s: float = 30.0) -> dict[str, int]:
    deadline = time.monotonic() + timeout_s
    got: dict[str, int] = {}
    while time.monotonic() < deadline:
        if saved.exists() and saved.stat().st_size:
            got = {}
            for n, e, cols in _rows(saved):
                if "Scalars:scalars" in cols:
                    got[e] = got.get(e, 0) + n
            if got.get(ent, 0) >= rows:
                return got
        time.sleep(0.5)
    return got


def test_cli_connect_streams_a_sim_to_a_rerun_server(cli: Any, receiver: Any) -> None:
    port, saved, _proc = receiver
    r = cli("sim", "--duration", "2", "--quiet", "--connect", str(port), "--summary", "s.json")
    assert r.returncode == 0, r.stderr
    assert f"streaming to rerun+http://127.0.0.1:{port}/proxy" in r.stderr
    got = _wait_for(saved, "/speed/omega_m", 200)
    assert got.get("/speed/omega_m") == 200 and got.get("/torque/setpoint/4") == 200, got
    rows = _rows(saved)
    # in several parts (streamed while running), the summary and the dashboard at the end
    assert sum(1 for _, e, c in rows if e == "/speed/omega_m" and "Scalars:scalars" in c) >= 2
    assert any(e == "/summary" and "TextDocument:text" in c for _, e, c in rows)


def test_spawn_uses_rerun_spawn(monkeypatch: pytest.MonkeyPatch, receiver: Any, tmp_path: Path) -> None:
    """--spawn calls RecordingStream.spawn with the dashboard (here replaced by a connection to the test's
    server: this machine has no display for a viewer)."""
    import rerun as rr

    from tbmhil.cli import main
    port, saved, _proc = receiver
    calls: list[dict[str, Any]] = []

    def spawn(self: Any, **kw: Any) -> None:
        calls.append(kw)
        self.connect_grpc(f"rerun+http://127.0.0.1:{port}/proxy", default_blueprint=kw.get("default_blueprint"))

    monkeypatch.setattr(rr.RecordingStream, "spawn", spawn)
    monkeypatch.chdir(tmp_path)
    assert main(["sim", "--duration", "0.5", "--quiet", "--spawn"]) == 0
    assert len(calls) == 1 and calls[0]["default_blueprint"] is not None
    assert _wait_for(saved, "/speed/omega_m", 50).get("/speed/omega_m") == 50


def test_serve_hosts_a_grpc_server(capsys: pytest.CaptureFixture[str]) -> None:
    stream = live.open_stream(live.LiveTarget("serve"), "x")
    try:
        err = capsys.readouterr().err
        m = re.search(r"gRPC server (rerun\+http://127\.0\.0\.1:(\d+)/proxy)", err)
        assert m, err
        with socket.socket() as s:
            assert s.connect_ex(("127.0.0.1", int(m.group(2)))) == 0
    finally:
        stream.close(wait=False)
