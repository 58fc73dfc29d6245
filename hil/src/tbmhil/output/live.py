# SPDX-License-Identifier: Apache-2.0
"""The live rerun view of a run: `tbm-hil sim|run --spawn`, `--connect [URL]`, `--serve`.

The options follow rerun's own (``rerun.script_add_args``/``script_setup`` and the ``rerun`` CLI):
``--spawn`` starts a native viewer and streams to it (``RecordingStream.spawn``), ``--connect [URL]``
streams to a viewer or server already running (``connect_grpc``; a bare port expands to
``rerun+http://127.0.0.1:PORT/proxy``, the default is ``rerun+http://127.0.0.1:9876/proxy``, where
``rerun`` listens), ``--serve`` hosts a gRPC server and a web viewer in this process
(``serve_grpc`` + ``serve_web_viewer``) and keeps them up after the run until Ctrl-C, as
``rerun.script_teardown`` does.

The stream is sent during the run: the closed loop hands every sample to :meth:`LiveStream.update`,
which sends the samples gathered so far in columns (the series of :func:`..trace.rrd_series`, the
same entities as the .rrd) every ``flush_s`` seconds of wall clock. At the end :meth:`LiveStream.finish`
sends the rest, the extra columns (the bus series, known after the run), the summary and the full
dashboard. Realtime runs over a real bus have a ``wall_time`` timeline (Unix time of each SYNC) beside
``sim_time``. ``--rrd FILE`` is independent: the file is written after the run, as before.
"""

from __future__ import annotations

import argparse
import sys
import time
import uuid
from dataclasses import dataclass
from typing import Any, Callable
from urllib.parse import urlsplit

import numpy as np

from . import trace as tr

__all__ = ["DEFAULT_URL", "LiveTarget", "LiveStream", "connect_url", "target_of", "open_stream"]

#: where `rerun` (the viewer) listens, and what --connect without a URL streams to
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
_SCHEMES = ("rerun", "rerun+http", "rerun+https")


def connect_url(text: str) -> str:
    """--connect's argument as rerun's CLI takes it: a port (-> rerun+http://127.0.0.1:PORT/proxy) or a URL
    whose scheme is rerun://, rerun+http:// or rerun+https:// and whose path is /proxy."""
    if text.isdigit():
        port = int(text)
        if not 0 < port < 65536:
            raise argparse.ArgumentTypeError(f"not a port: {text}")
        return f"rerun+http://127.0.0.1:{port}/proxy"
    u = urlsplit(text)
    if u.scheme not in _SCHEMES or not u.netloc or u.path != "/proxy":
        raise argparse.ArgumentTypeError(
            f"{text!r}: a port, or a URL rerun+http://HOST:PORT/proxy (schemes {', '.join(_SCHEMES)}; "
            f"path /proxy), as `rerun --connect` takes")
    return text


@dataclass(frozen=True)
class LiveTarget:
    """Where the live stream goes: mode spawn, connect (url) or serve."""

    mode: str
    url: str | None = None


def add_live_options(p: argparse.ArgumentParser) -> None:
    """--spawn / --connect [URL] / --serve (mutually exclusive), in an argument group of their own."""
    g = p.add_argument_group("live view (rerun)", "stream the run to a rerun viewer while it runs; "
                                                 "independent of --rrd, which is written after the run")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--spawn", action="store_true", help="start a rerun viewer and stream the run to it")
    x.add_argument("--connect", nargs="?", const=DEFAULT_URL, default=None, type=connect_url, metavar="URL",
                   help=f"stream the run to a running rerun viewer or server: URL or port (default {DEFAULT_URL}, "
                        "where `rerun` listens)")
    x.add_argument("--serve", action="store_true",
                   help="host a rerun gRPC server and web viewer here (their addresses on stderr); they stay up "
                        "after the run until Ctrl-C")


def target_of(args: argparse.Namespace) -> LiveTarget | None:
    """The live target the options ask for (None: no live view)."""
    if getattr(args, "spawn", False):
        return LiveTarget("spawn")
    if getattr(args, "connect", None):
        return LiveTarget("connect", args.connect)
    if getattr(args, "serve", False):
        return LiveTarget("serve")
    return None


class LiveStream:
    """Streams a run's samples to a rerun recording while the run goes on (see the module comment)."""

    def __init__(self, rec: Any, target: LiveTarget | None = None, *, flush_s: float = 0.25,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.rec = rec
        self.target = target
        self.flush_s = flush_s
        self.clock = clock
        #: the loop's wall-clock times per sample (Unix s; NaN: not started), set by a realtime run on a real bus
        self.wall_source: Callable[[], np.ndarray] | None = None
        self.sent = 0                  # samples sent so far
        self.flushes = 0
        self._styled = False
        self._last = clock()
        self._view: dict[str, Any] | None = None

    def bind(self, view: dict[str, Any]) -> None:
        """The loop's arrays, filled sample by sample (t_s, omega_m_ref, omega_m, omega_p, torque_set,
        torque_drive, load_Nm, iterations_used, qp_residual, solve_time_us; i_m, torque_min_Nm,
        torque_max_Nm; meta)."""
        self._view = view
        self.sent = 0

    def update(self, k: int, force: bool = False) -> None:
        """Sample k is complete: send what is gathered when flush_s has passed since the last send (or force)."""
        if self._view is None:
            return
        now = self.clock()
        if not force and now - self._last < self.flush_s:
            return
        self._last = now
        self._send_until(k + 1)

    def _slice(self, k0: int, k1: int) -> tr.Trace:
        v = self._view
        assert v is not None
        wall = None
        if self.wall_source is not None:
            wall = np.asarray(self.wall_source(), dtype=np.float64)[k0:k1]
        return tr.Trace(meta=dict(v["meta"]), t_s=v["t_s"][k0:k1], omega_m_ref=v["omega_m_ref"][k0:k1],
                        omega_m=v["omega_m"][k0:k1], omega_p=v["omega_p"][k0:k1], i_m=v["i_m"],
                        torque_set=v["torque_set"][k0:k1], torque_drive=v["torque_drive"][k0:k1],
                        torque_min_Nm=v["torque_min_Nm"], torque_max_Nm=v["torque_max_Nm"],
                        load_Nm=v["load_Nm"][k0:k1], iterations_used=v["iterations_used"][k0:k1],
                        qp_residual=v["qp_residual"][k0:k1], solve_time_us=v["solve_time_us"][k0:k1],
                        wall_time_s=wall)

    def _send_until(self, k1: int) -> None:
        if k1 <= self.sent:
            return
        part = self._slice(self.sent, k1)
        series = tr.rrd_series(part, extra=False)
        if not self._styled:
            tr.log_series_styles(self.rec, series)
            self._styled = True
        tr.send_series_rows(self.rec, part, series, 0, part.steps)
        self.rec.flush()
        self.sent = k1
        self.flushes += 1

    def finish(self, trace: tr.Trace, summary: dict[str, Any]) -> None:
        """After the run: the samples not sent yet, the extra columns, the summary and the full dashboard."""
        if self._view is None or not self._styled:      # nothing streamed (the run did not use the loop)
            tr.log_series_styles(self.rec, tr.rrd_series(trace, extra=False))
            self._styled = True
        if self.sent < trace.steps:
            rest = tr.rrd_series(trace, extra=False)
            tr.send_series_rows(self.rec, trace, rest, self.sent, trace.steps)
            self.sent = trace.steps
        extra = tr.rrd_series(trace, fixed=False)
        if extra:
            tr.log_series_styles(self.rec, extra)
            tr.send_series_rows(self.rec, trace, extra, 0, trace.steps)
        tr.log_summary(self.rec, summary)
        self.rec.send_blueprint(tr.blueprint(list(trace.extra)), make_active=False, make_default=True)
        self.rec.flush()

    def close(self, *, wait: bool | None = None) -> None:
        """Disconnect; with --serve (or wait) first keep the servers up until Ctrl-C."""
        wait = self.target is not None and self.target.mode == "serve" if wait is None else wait
        if wait:
            print("tbm-hil: the run is over; serving the live view until Ctrl-C", file=sys.stderr)
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass
        self.rec.flush()
        self.rec.disconnect()


def open_stream(target: LiveTarget, scenario: str, extra_names: list[str] | None = None,
                app_id: str = "tbm-hil") -> LiveStream:
    """A recording for the live view, connected as target says, its dashboard the default blueprint."""
    import rerun as rr

    rec = rr.RecordingStream(app_id, recording_id=uuid.uuid4(), send_properties=True)
    bp = tr.blueprint(extra_names or [])
    if target.mode == "spawn":
        rec.spawn(default_blueprint=bp)
        print("tbm-hil: live view: spawned a rerun viewer", file=sys.stderr)
    elif target.mode == "connect":
        rec.connect_grpc(target.url, default_blueprint=bp)
        print(f"tbm-hil: live view: streaming to {target.url}", file=sys.stderr)
    elif target.mode == "serve":
        url = rec.serve_grpc(default_blueprint=bp)
        rr.serve_web_viewer(open_browser=False, connect_to=url)
        print(f"tbm-hil: live view: gRPC server {url} (`rerun --connect {url}`); web viewer on "
              "http://127.0.0.1:9090 (a free port if 9090 is taken)", file=sys.stderr)
    else:
        raise ValueError(f"unknown live mode {target.mode!r}")
    rec.send_recording_name(scenario)
    return LiveStream(rec, target)
