# SPDX-License-Identifier: Apache-2.0
"""The CAN protocol: the C library (through the binding; the harness packs and checks every frame
with it) against the DBC read by cantools, an independent decoder and encoder
(tests/cantools_encoder.py); generated-file staleness; the bus-load model."""

from __future__ import annotations

import functools
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from cantools_encoder import CantoolsEncoder, _mux_values
from tbmhil.bus import busload, protocol
from tbmhil.bus.canlog import CanLog
from tbmhil.control import native

REPO = Path(__file__).resolve().parents[1]
DB = protocol.database()


@functools.cache
def legacy() -> Any:
    """The legacy identifier plan: the DBC's identifiers (this file checks the C frames against the
    DBC bit for bit; tests/test_canopen.py checks the CANopen plan)."""
    return native.default_plan("legacy")


def decode(frame: protocol.Frame) -> protocol.Message:
    return protocol.decode(frame, legacy())


MESSAGES = sorted(DB.messages, key=lambda m: m.frame_id)
STATUS = {"mode": 2, "iterations_used": 3, "converged": 1, "conv_residual_Nm": 0.1234, "qp_residual": 2.5e-5,
          "compute_us": 1234, "rejects": [0, 11, 22, 33, 44, 55, 66, 77], "timeouts": 4, "substituted": 5,
          "bus_errors": 6, "faults": 7, "saturated": 8}


@pytest.fixture(params=[False, True], ids=["float", "double"], scope="module")
def clib(request: pytest.FixtureRequest) -> native.Lib:
    return native.load(double=request.param)


def _kind(m: Any) -> str:
    return "fd" if m.is_fd else "classic"


def c_frames(p: native.Proto, m: Any, sample: int, rng: np.random.Generator) -> tuple[list[native.RawFrame], Any]:
    """Frames of DBC message m packed by the C library, and the input values."""
    layout, source = protocol._layout(m.name)
    kind = _kind(m)
    if layout in ("TRIP", "FAULT"):
        fault = (int(rng.integers(0, 8)), int(rng.integers(0, 65536)), bool(rng.integers(0, 2)))
        return p.pack_fault(source, sample, fault[2], fault[0], fault[1]), fault
    if layout == "SYNC":
        return p.pack_sync(sample, reset=True), None
    if layout == "RESET":
        reset = (int(rng.integers(1, len(native.RESET_REASONS))), int(rng.integers(0, 65536)))
        return p.pack_reset(sample, *reset), reset
    if layout == "CONFIG":
        config_hash = int(rng.integers(0, 2**32))
        return p.pack_config(sample, config_hash), config_hash
    if layout.startswith("MEAS"):
        wp = list(20.0 + rng.uniform(-15, 15, 32))
        td = [float("nan") if i % 5 == 4 else float(v) for i, v in enumerate(rng.uniform(-3000, 3200, 32))]
        inp = (4.0 + rng.uniform(-3, 3), 4.0 + rng.uniform(-3, 3), rng.uniform(-1.6e7, 1.6e7), wp, td)
        return p.pack_meas(kind, sample, *inp), inp
    if layout.startswith("SEQ"):
        z = list(rng.uniform(0, 1, 2 * native.PROTO_VALUES[kind]))
        return p.pack_seq(kind, source, sample, int(rng.integers(1, 16)), 0xE0 & int(rng.integers(0, 256)), z), z
    if layout.startswith("SETPOINT"):
        t = list(rng.uniform(-1600, 1600, 32))
        return p.pack_setpoint(kind, source, sample, t), t
    if layout == "STATUS":
        return p.pack_status(source, sample, STATUS), STATUS
    raise AssertionError(m.name)


def assert_same_logical(py: protocol.Message, c: dict[str, Any], rel: float) -> None:
    for k in ("type", "source", "fd", "sample", "chunk", "iteration", "flags", "code", "detail", "version", "hash"):
        assert getattr(py, k) == c[k], (py.name, k)
    assert len(py.values) == len(c["values"]), py.name
    np.testing.assert_allclose(c["values"], py.values, rtol=rel, atol=1e-9, err_msg=py.name)
    for k, v in c["status"].items():
        if isinstance(v, float):
            assert py.status[k] == pytest.approx(v, rel=rel, abs=1e-12), (py.name, k)
        else:
            assert py.status[k] == v, (py.name, k)


def test_dbc_loads_strictly_and_follows_the_identifier_plan() -> None:
    names = {m.name: m for m in MESSAGES}
    assert len(MESSAGES) == 6 + 6 * protocol.AGENTS
    assert names["TRIP"].frame_id == 0x010 and names["SYNC"].frame_id == 0x080
    assert names["CONFIG"].frame_id == 0x07F and names["RESET"].frame_id == 0x021
    assert names["MEAS"].frame_id == 0x180 and names["MEAS_FD"].frame_id == 0x1C0
    for a in range(protocol.AGENTS):
        for base, name in ((0x011, "FAULT"), (0x100, "SETPOINT"), (0x140, "SETPOINT_FD"), (0x200, "SEQ"),
                           (0x240, "SEQ_FD"), (0x600, "STATUS")):
            assert names[f"{name}_{a}"].frame_id == base + a
    for m in MESSAGES:
        assert not m.is_extended_frame
        layout = protocol._layout(m.name)[0]
        assert m.length == (64 if m.is_fd else {"SYNC": 4, "TRIP": 6, "FAULT": 6, "RESET": 6}.get(layout, 8)), m.name
        assert all(s.byte_order == "little_endian" for s in m.signals)
        sig = {s.name: s for s in m.signals}
        assert (sig["Crc"].start, sig["Crc"].length, sig["Alive"].start, sig["Alive"].length) == (0, 8, 8, 4)
    # choices in the DBC = the C enums
    fault = names["TRIP"].get_signal_by_name("Code").choices
    assert fault is not None
    assert [str(fault[i]) for i in sorted(fault)] == [c.upper() for c in native.FAULT_CODES]
    p = native.Proto(plan=legacy())
    assert p.fault_str(len(fault)) == "unknown fault" and p.fault_str(len(fault) - 1) != "unknown fault"
    mode = names["STATUS_0"].get_signal_by_name("Mode").choices
    assert mode is not None
    assert [str(mode[i]).lower() for i in sorted(mode)] == list(native.COORDINATIONS)


def test_dbc_cycle_times_and_send_types() -> None:
    """GenMsgCycleTime / GenMsgSendType: the frames of every sample cycle at Ts (the schema's default),
    CONFIG every proto_config_period samples, the triggered and event frames have no cycle time."""
    ts = native.SETTINGS["Ts_s"].default
    assert isinstance(ts, float)
    ts_ms = round(1e3 * ts)
    config_ms = round(native.limits()["proto_config_period"] * 1e3 * ts)
    text = protocol.dbc_path().read_text()
    assert 'BA_DEF_ BO_  "GenMsgCycleTime" INT' in text and 'BA_DEF_ BO_  "GenMsgSendType" ENUM' in text
    cyclic = {"SYNC": ts_ms, "MEAS": ts_ms, "SETPOINT": ts_ms, "STATUS": ts_ms, "CONFIG": config_ms}
    seen = set()
    for m in MESSAGES:
        layout = protocol._layout(m.name)[0].removesuffix("_FD")
        seen.add(layout)
        if layout in cyclic:
            assert (m.send_type, m.cycle_time) == ("Cyclic", cyclic[layout]), m.name
        else:
            assert layout in ("SEQ", "TRIP", "FAULT", "RESET"), m.name
            assert (m.send_type, m.cycle_time) == ("Event", None), m.name
    assert seen == set(cyclic) | {"SEQ", "TRIP", "FAULT", "RESET"}
    assert ts_ms == 10 and config_ms == 1000   # the values the README and docs/protocol.md quote


def test_priority_follows_criticality() -> None:
    order = ["TRIP", "FAULT_0", "FAULT_15", "RESET", "CONFIG", "SYNC", "SETPOINT_0", "SETPOINT_FD_15", "MEAS",
             "MEAS_FD", "SEQ_0", "SEQ_FD_15", "STATUS_0", "STATUS_15"]
    ids = [DB.get_message_by_name(n).frame_id for n in order]
    assert ids == sorted(ids)


@pytest.mark.parametrize("m", MESSAGES, ids=[m.name for m in MESSAGES])
def test_c_frames_decode_with_cantools(clib: native.Lib, m: Any) -> None:
    """Frames packed by C decode with cantools (and the harness decoder) to the C decoder's values."""
    rng = np.random.default_rng(m.frame_id)
    p = native.Proto(clib, plan=native.default_plan("legacy", lib=clib))
    frames, inp = c_frames(p, m, 1000 + m.frame_id, rng)
    rel = 1e-6 if not clib.double else 1e-12
    muxes = set()
    for f in frames:
        # FD chunks right-sized (the smallest FD length holding their values), everything else the DBC length
        assert f.id == m.frame_id and f.fd == bool(m.is_fd)
        assert len(f.data) == m.length or (m.is_fd and len(f.data) in (8, 12, 16, 20, 24, 32, 48))
        sig = m.decode(protocol.padded(f.data, m), decode_choices=False)   # cantools, strict length
        verdict, c = p.decode(f, 1000 + m.frame_id)
        assert verdict == "ok" and c is not None
        py = decode(protocol.Frame(f.id, f.data, f.fd))
        assert py.signals == {k: float(v) for k, v in sig.items()}
        assert_same_logical(py, c, rel)
        if m.is_multiplexed():
            muxes.add(py.chunk)
    if m.is_multiplexed():   # every multiplexer value of the DBC was exercised
        assert muxes == set(_mux_values(m))
    # and the input within one quantisation step (half a step after rounding)
    layout, _ = protocol._layout(m.name)
    if layout.startswith("SEQ"):
        got = protocol.join_chunks([decode(protocol.Frame(*f)) for f in frames], len(inp))
        assert got is not None
        np.testing.assert_allclose(got, inp, atol=0.5 / 65535 + 1e-7)
    elif layout.startswith("SETPOINT"):
        got = protocol.join_chunks([decode(protocol.Frame(*f)) for f in frames], len(inp))
        assert got is not None
        np.testing.assert_allclose(got, inp, atol=0.025 + 1e-4)
    elif layout.startswith("MEAS"):
        chunks: dict[str, float] = {}
        for f in frames:   # the chunks' signals as cantools names them in the DBC
            chunks.update(decode(protocol.Frame(*f)).signals)
        assert chunks["OmegaM"] == pytest.approx(inp[0], abs=0.0005 + 1e-5)
        assert chunks["OmegaRef"] == pytest.approx(inp[1], abs=0.0005 + 1e-5)
        assert chunks["LoadTorque"] == pytest.approx(inp[2], abs=250 + 2.0)
        np.testing.assert_allclose([chunks[f"OmegaP{i}"] for i in range(32)], inp[3], atol=0.001 + 1e-4)
        # a drive torque not measured (NaN) is the DBC's NotMeasured raw value; the others to 0.05 N m
        td = [chunks[f"DriveTorque{i}"] for i in range(32)]
        np.testing.assert_allclose([-3276.8 if v != v else v for v in inp[4]], td, atol=0.05 + 1e-3)
    elif layout in ("TRIP", "FAULT"):
        py = decode(protocol.Frame(*frames[0]))
        assert (py.code, py.detail, py.type) == (inp[0], inp[1], "trip" if inp[2] else "fault")
    elif layout == "RESET":
        py = decode(protocol.Frame(*frames[0]))
        assert (py.type, py.code, py.detail) == ("reset", inp[0], inp[1])
    elif layout == "CONFIG":
        py = decode(protocol.Frame(*frames[0]))
        assert py.hash == int(clib.dll.tbm_proto_config_hash(inp))
        assert py.version == clib.limits["proto_version"]


@pytest.mark.parametrize("m", MESSAGES, ids=[m.name for m in MESSAGES])
def test_cantools_frames_decode_in_c(clib: native.Lib, m: Any) -> None:
    """Frames encoded by cantools (CRC by the C library) are accepted by C with the same content."""
    rng = np.random.default_rng(7 + m.frame_id)
    enc = CantoolsEncoder()
    layout, source = protocol._layout(m.name)
    kind = _kind(m)
    k = 300
    if layout in ("TRIP", "FAULT"):
        frames = [enc.fault(source, k, 5, 0x1234, trip=layout == "TRIP")]
    elif layout == "SYNC":
        frames = [enc.sync(k)]
    elif layout == "CONFIG":
        frames = [enc.config(k, 0xDEADBEEF)]
    elif layout == "RESET":
        frames = [enc.reset(k, 1, 0x4321)]
    elif layout.startswith("MEAS"):
        td = [float("nan") if i % 7 == 3 else float(v) for i, v in enumerate(rng.uniform(-3000, 3200, 32))]
        frames = enc.meas(kind, k, 4.1234, 4.2, 123456.0, list(rng.uniform(0, 35, 32)), td)
    elif layout.startswith("SEQ"):
        frames = enc.seq(kind, source, k, 2, list(rng.uniform(0, 1, 45)), protocol.SEQ_FLAG_SUBSTITUTED)
    elif layout.startswith("SETPOINT"):
        frames = enc.setpoint(kind, source, k, list(rng.uniform(0, 1500, 5)))
    else:
        frames = [enc.status(source, k, page, STATUS) for page in range(protocol.STATUS_PAGES)]
    p = native.Proto(clib, plan=native.default_plan("legacy", lib=clib))
    rel = 1e-6 if not clib.double else 1e-12
    for f in frames:
        assert f.id == m.frame_id
        verdict, c = p.decode(f.raw(), k - 1)
        assert verdict == "ok", (m.name, verdict)
        assert c is not None
        assert_same_logical(decode(f), c, rel)
    assert enc.saturated == {}, "values inside the DBC ranges are never counted as clamped"


@pytest.mark.parametrize("kind", ["classic", "fd"])
def test_out_of_range_values_are_clamped_and_counted_alike(clib: native.Lib, kind: str) -> None:
    """C and cantools clamp the same values to the same frames, and both count what they clamped."""
    omega_p = [20.0, 100.0, float("nan"), -70.0]          # 100 and -70 beyond +-65.534 rad/s, NaN sent as 0
    p, enc = native.Proto(clib, plan=native.default_plan("legacy", lib=clib)), CantoolsEncoder()
    # drive torques: 5000 and -5000 beyond +-3276.7 N m (clamped, counted), NaN "not measured" (not counted)
    torque = [1200.0, 5000.0, float("nan"), -5000.0]
    c_frames_ = p.pack_meas(kind, 9, 50.0, 4.0, 4.0e7, omega_p, torque)   # omega_m > 32.767 rad/s, load > 16.38 MN m
    py_frames = enc.meas(kind, 9, 50.0, 4.0, 4.0e7, omega_p, torque)
    assert [f.data for f in c_frames_] == [f.data for f in py_frames]
    assert p.saturated == 7
    assert enc.saturated == {"OmegaM": 1, "LoadTorque": 1, "OmegaP1": 1, "OmegaP2": 1, "OmegaP3": 1,
                             "DriveTorque1": 1, "DriveTorque3": 1}
    # 1638.37 N m lies within half a step (0.025 N m) of the range's end: rounded, not clamped
    setpoints = [1500.0, 1700.0, 1638.37]
    assert [f.data for f in p.pack_setpoint(kind, 0, 9, setpoints)] == \
        [f.data for f in enc.setpoint(kind, 0, 9, setpoints)]
    assert p.saturated == 8 and enc.saturated["T1"] == 1 and "T2" not in enc.saturated
    p.pack_seq(kind, 0, 9, 1, 0, [0.5, 1.2, -0.1])
    assert p.saturated == 10
    p.pack_status(0, 9, dict(STATUS, compute_us=10**6))   # status values saturate by design: not counted
    assert p.saturated == 10


def _all_frames() -> list[protocol.Frame]:
    rng = np.random.default_rng(3)
    p = native.Proto(plan=legacy())
    out = []
    for m in MESSAGES:
        out += [protocol.Frame(*f) for f in c_frames(p, m, 17, rng)[0]]
    return out


def test_candump_log_decodes_completely(tmp_path: Path) -> None:
    # `cantools decode` insists on the DBC length: the right-sized FD chunks (docs/protocol.md) go in
    # padded with zeros to it, as a CAN FD controller pads a DLC; the API below takes them as sent
    frames = _all_frames()
    padded = [protocol.Frame(f.id, protocol.padded(f.data, DB.get_message_by_frame_id(f.id)), f.fd) for f in frames]
    canlog = CanLog("vcan0")     # python-can's CanutilsLogWriter, as `tbm-hil run --log X.log` writes
    for i, f in enumerate(padded):
        canlog.add(0.001 * i, f, rx=True)
    canlog.write(tmp_path / "tbm.log")
    log = (tmp_path / "tbm.log").read_text()
    r = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(protocol.dbc_path())],
                       input=log, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == len(frames)
    for line, f in zip(lines, frames):
        name = DB.get_message_by_frame_id(f.id).name
        # a decoded line ends in "NAME(signal: value, ...)"; errors read " :: Unknown frame id ..." etc.
        assert line.endswith(")") and f" :: {name}(" in line, line
        assert "Unknown frame id" not in line and "Wrong data size" not in line, line
    # cantools' API on the default candump format (`candump vcan0`) as well
    import io

    from cantools.logreader import Parser
    text = "".join(f"  vcan0  {f.id:03X}   [{len(f.data)}]  " + " ".join(f"{b:02X}" for b in f.data) + "\n"
                   for f in frames)
    parsed = [fr for _, fr in Parser(io.StringIO(text)).iterlines() if fr is not None]
    assert len(parsed) == len(frames)
    for fr, f in zip(parsed, frames):
        assert (fr.frame_id, fr.data) == (f.id, f.data)
        m = DB.get_message_by_frame_id(fr.frame_id)
        m.decode(protocol.padded(fr.data, m))   # strict: raises on any mismatch


def test_python_can_and_socketcan_conversion() -> None:
    for f in (protocol.Encoder(legacy()).sync(5), *protocol.Encoder(legacy()).seq("fd", 2, 5, 1, [0.5] * 3)):
        msg = f.to_can(timestamp=1.5, channel="vcan0")
        assert isinstance(msg, can.Message)
        assert msg.arbitration_id == f.id and bytes(msg.data) == f.data and msg.is_fd == f.fd
        assert msg.bitrate_switch == f.fd and not msg.is_extended_id
        assert protocol.Frame.from_can(msg) == f
        b = f.to_socketcan()
        assert len(b) == (72 if f.fd else 16)
        assert protocol.Frame.from_socketcan(b) == f
    ext = protocol.Frame(0x80, b"\0" * 4, extended=True)
    assert protocol.Frame.from_can(ext.to_can()) == ext
    assert native.Proto(plan=legacy()).decode(ext.raw(), 0)[0] == "unknown_id"


def test_receiver_matches_c_on_a_corrupted_stream(clib: native.Lib) -> None:
    """On a stream with drops, repeats, restarts, bit flips, wrong lengths and FD flags, unknown ids
    and old samples, the harness's Receiver gives tbm_proto_decode's verdicts and, for every accepted
    frame, the content cantools decodes from the DBC; every verdict class occurs."""
    rnd = random.Random(11)
    encs = [protocol.Encoder(legacy()), protocol.Encoder(legacy())]
    py, c = protocol.Receiver(legacy()), native.Proto(clib, plan=native.default_plan("legacy", lib=clib))
    current = 1
    seen = set()
    for step in range(3000):
        k = current + rnd.choice([0, 0, 0, 1, -1, -200, 100])
        which = 0 if rnd.random() < 0.7 else 1
        enc = encs[which]
        choice = rnd.randrange(6)
        if choice == 0:
            frames = [enc.sync(k, reset=rnd.random() < 0.05)]
        elif choice == 1:
            frames = enc.meas(rnd.choice(protocol.KINDS), k, 4.0, 4.2, 9e4, [20.0] * rnd.randint(1, 32))
        elif choice == 2:
            frames = enc.seq(rnd.choice(protocol.KINDS), rnd.randrange(2), k, 1, [0.5] * 20)
        elif choice == 3:
            frames = enc.setpoint(rnd.choice(protocol.KINDS), rnd.randrange(2), k, [700.0, 800.0])
        elif choice == 4:
            frames = [enc.status(rnd.randrange(2), k, rnd.randrange(protocol.STATUS_PAGES), STATUS)]
        else:
            frames = [enc.fault(rnd.choice([0, protocol.SUPERVISOR]), k, 1)]
        for f in frames:
            r = rnd.random()
            if r < 0.05:
                continue   # lost
            data = bytearray(f.data)
            fid, fd = f.id, f.fd
            if r < 0.10:
                data[rnd.randrange(len(data))] ^= 1 << rnd.randrange(8)
            elif r < 0.12:
                data = data[:-1]
            elif r < 0.14:
                fd = not fd
            elif r < 0.16:
                fid = rnd.choice([0x7FF, 0x050, 0x210, 0x660])
            elif r < 0.18:
                data[3] = 0xEE   # chunk/page/code byte: undefined multiplexer values for MEAS, STATUS
                data[0] = protocol.crc8(fid, bytes(data))
            frame = protocol.Frame(fid, bytes(data), fd)
            reps = 2 if rnd.random() < 0.05 else 1
            for _ in range(reps):
                vp, mp = py.accept(frame, current)
                vc, mc = c.decode(frame.raw(), current)
                assert vp == vc, (step, frame, vp, vc)
                seen.add(vp)
                if vp == "ok":
                    assert mp is not None and mc is not None
                    assert_same_logical(mp, mc, 1e-6)   # the harness: float build; mc: this build
                    assert_same_logical(decode(frame), mc, 1e-6)   # cantools: the independent view
                    if mp.type == "sync":
                        current = mp.sample
        if rnd.random() < 0.01:   # a sender restarts (its alive counters from 0)
            encs[which] = protocol.Encoder(legacy())
        current = (current + (1 if rnd.random() < 0.3 else 0)) & 0xFFFF
    assert py.counts == c.rejects
    assert seen == set(protocol.RX_CLASSES)   # every verdict class occurred


@pytest.mark.parametrize("n", [1, 4, 32])
def test_c_meas_assembly_through_binding(n: int) -> None:
    p = native.Proto(plan=legacy())
    for kind in protocol.KINDS:
        wp = [20.0 + 0.01 * i for i in range(n)]
        td = [1100.0 + 21.3 * i if i % 3 else float("nan") for i in range(n)]
        frames = p.pack_meas(kind, 77, 4.0, 4.2, 90e3, wp, td)
        asm = native.MeasAssembler(p, 77, n)
        done = [asm.add(f, 77) for f in frames]
        assert done == [False] * (len(frames) - 1) + [True]
        got = asm.meas
        assert got["omega_m"] == pytest.approx(4.0, abs=5e-4) and got["load_Nm"] == pytest.approx(90e3, abs=250)
        np.testing.assert_allclose(got["omega_p"], wp, atol=1e-3 + 1e-5)
        np.testing.assert_allclose(got["drive_torque_Nm"], td, atol=0.05 + 1e-3)   # NaN: not measured
        sig: dict[str, float] = {}
        for f in frames:   # cantools reads the same values from the same frames
            sig.update(decode(protocol.Frame(*f)).signals)
        np.testing.assert_allclose([sig[f"OmegaP{i}"] for i in range(n)], got["omega_p"], rtol=1e-6)


# -- generated files ------------------------------------------------------------------------------


def test_generated_dbc_is_not_stale(tmp_path: Path) -> None:
    out = tmp_path / "tbm.dbc"
    subprocess.run([sys.executable, str(REPO / "tools" / "gen_dbc.py"), "--out", str(out)], check=True,
                   capture_output=True, timeout=120)
    committed = REPO / "firmware" / "proto" / "tbm.dbc"
    assert out.read_bytes() == committed.read_bytes(), "firmware/proto/tbm.dbc is stale: run tools/gen_dbc.py"


def test_generated_codec_is_not_stale(tmp_path: Path) -> None:
    subprocess.run([sys.executable, str(REPO / "tools" / "gen_codec.py"), "--out-dir", str(tmp_path)], check=True,
                   capture_output=True, timeout=120)
    for name in ("tbm_codec.h", "tbm_codec.c"):
        committed = REPO / "firmware" / "src" / name
        assert (tmp_path / name).read_bytes() == committed.read_bytes(), \
            f"firmware/src/{name} is stale: run tools/gen_codec.py"
    r = subprocess.run([sys.executable, str(REPO / "tools" / "gen_codec.py"), "--check"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_codec_generator_detects_a_changed_dbc(tmp_path: Path) -> None:
    text = (REPO / "firmware" / "proto" / "tbm.dbc").read_text()
    changed = tmp_path / "tbm.dbc"
    changed.write_text(text.replace("(0.002,0)", "(0.004,0)"))
    r = subprocess.run([sys.executable, str(REPO / "tools" / "gen_codec.py"), "--dbc", str(changed), "--check"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "stale" in r.stderr
    broken = tmp_path / "broken.dbc"   # the E2E header must stay where tbm_proto.c expects it
    broken.write_text(text.replace(" SG_ Alive : 8|4@1+", " SG_ Alive : 9|3@1+"))
    r = subprocess.run([sys.executable, str(REPO / "tools" / "gen_codec.py"), "--dbc", str(broken),
                        "--out-dir", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "E2E header" in (r.stderr + r.stdout)


# -- bus load ---------------------------------------------------------------------------------------


def _linux_can_frame_bits(fd: bool, length: int) -> int:
    """can_frame_bits(is_fd, is_eff=false, bitstuffing=true, intermission=true, len) of Linux
    include/linux/can/length.h (v6.4+), re-stated here as the published reference."""
    stuffed = lambda n: n + (n - 1) // 4  # noqa: E731
    if fd:
        crc = 28 if length <= 16 else 33
        return stuffed(22 + 8 * length) + crc + 9 + 3
    return stuffed(19 + 8 * length + 16) + 9 + 3


def test_frame_bits_against_published_values() -> None:
    # Classic CAN, 11-bit identifier, 8 bytes: 135 bits worst case (Davis et al. 2007; Linux length.h)
    assert busload.classic_frame_bits(8) == 135
    assert busload.classic_frame_bits(0) == 55
    assert busload.classic_frame_bits(4) == 95
    for n in range(9):
        assert busload.classic_frame_bits(n) == _linux_can_frame_bits(False, n)
    for n in busload.FD_LENGTHS:
        nom, dat = busload.fd_frame_bits(n)
        assert nom == 34
        assert nom + dat == _linux_can_frame_bits(True, n)
    assert busload.fd_frame_bits(64) == (34, 678)
    assert busload.fd_frame_bits(10) == busload.fd_frame_bits(12)
    # a 64-byte FD frame at 1/5 Mbit/s: 34 us + 678 / 5 us
    assert busload.FD_1M_5M.frame_time_s(64, True) == pytest.approx(34e-6 + 135.6e-6)
    with pytest.raises(ValueError):
        busload.CLASSIC_1M.frame_time_s(64, True)


def _crc15(bits: list[int]) -> list[int]:
    crc = 0
    for b in bits:
        crc = ((crc << 1) ^ (0x4599 if ((crc >> 14) & 1) ^ b else 0)) & 0x7FFF
    return [(crc >> (14 - i)) & 1 for i in range(15)]


def _classic_stuff_bits(frame_id: int, data: bytes) -> int:
    """Stuff bits of an actual classic data frame (SOF .. CRC, 5 equal bits -> one stuff bit)."""
    bits = [0] + [(frame_id >> (10 - i)) & 1 for i in range(11)] + [0, 0, 0]
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    bits += [(byte >> (7 - i)) & 1 for byte in data for i in range(8)]
    bits += _crc15(bits)
    run, last, stuffed = 0, None, 0
    for b in bits:
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            stuffed += 1
            last, run = 1 - b, 1
    return stuffed


def test_worst_case_bounds_real_frames() -> None:
    rnd = random.Random(5)
    worst = 0
    for f in _all_frames():
        if not f.fd:
            s = _classic_stuff_bits(f.id, f.data)
            assert 47 + 8 * len(f.data) + s <= busload.classic_frame_bits(len(f.data))
    for _ in range(2000):
        data = bytes(rnd.choice([0x00, 0xFF, 0x0F, 0xF0, rnd.randrange(256)]) for _ in range(8))
        s = _classic_stuff_bits(rnd.randrange(0x800), data)
        worst = max(worst, s)
        assert s <= (34 + 64 - 1) // 4
    assert worst >= 10   # the generator finds heavily stuffed frames too


def test_frames_per_sample_and_load() -> None:
    fr = busload.frames_per_sample(4, 2, 10, 3, fd=False, canopen=False)
    counts = {f.name: f.count for f in fr}
    # MEAS: 2 + n classic chunks (per motor its pinion speed and its drive's measured torque)
    assert counts == {"CONFIG": 0.01, "SYNC": 1, "MEAS": 6, "SEQ": 3 * 2 * 10, "SETPOINT": 2, "STATUS": 2}
    bits = 95 + 70 * 135 + 0.01 * 135
    assert busload.load_pct(4, 2, 10, 3, busload.CLASSIC_1M, canopen=False) == pytest.approx(100 * bits / 1e6 / 0.01)
    assert busload.load_pct(4, 2, 10, 3, busload.CLASSIC_500K, canopen=False) == \
        pytest.approx(2 * 100 * bits / 1e6 / 0.01)
    # the CANopen profile (the default) adds the CiA 301 SYNC (1 byte: the counter), the NMT start per
    # CONFIG (2 bytes) and each agent's heartbeat (1 byte) every 100 ms: 0.2 a sample for M = 2 at 10 ms
    co = {f.name: (f.length, f.count) for f in busload.frames_per_sample(4, 2, 10, 3, fd=False)}
    assert {k: co[k] for k in ("CO_SYNC", "NMT", "HEARTBEAT")} == {
        "CO_SYNC": (1, 1), "NMT": (2, 0.01), "HEARTBEAT": (1, pytest.approx(0.2))}
    assert busload.load_pct(4, 2, 10, 3, busload.CLASSIC_1M) == pytest.approx(
        100 * (bits + 1.2 * busload.classic_frame_bits(1) + 0.01 * busload.classic_frame_bits(2)) / 1e6 / 0.01)
    fd: dict[str, float] = {}
    lengths: dict[str, set[int]] = {}
    for f in busload.frames_per_sample(32, 16, 10, 3, fd=True, canopen=False):   # several lengths a message
        fd[f.name] = fd.get(f.name, 0) + f.count
        lengths.setdefault(f.name, set()).add(f.length)
    assert fd == {"CONFIG": 0.01, "SYNC": 1, "MEAS": 3, "SEQ": 3 * 16, "SETPOINT": 16, "STATUS": 16}
    # right-sized: 67 measurement values in 64 + 64 + 20 bytes, 20 sequence values in 48, 2 setpoints in 8
    assert lengths["MEAS"] == {64, 20} and lengths["SEQ"] == {48} and lengths["SETPOINT"] == {8}
    agg = busload.frames_per_sample(32, 16, 10, 3, fd=True, status_period=5, aggregate=True)
    assert {f.length for f in agg if f.name == "SEQ"} == {32}   # 11 values: 4 + 22 bytes -> 32
    assert sum(f.count for f in agg if f.name == "STATUS") == 4  # ceil(16 / 5)
    fd_bus = busload.FD_1M_5M
    assert busload.load_pct(32, 16, 10, 3, fd_bus, status_period=5, aggregate=True) < \
        busload.load_pct(32, 16, 10, 3, fd_bus, aggregate=True) < busload.load_pct(32, 16, 10, 3, fd_bus)
    # the load of the frames the encoder actually produces for one sample equals the model
    for kind, bus in (("classic", busload.CLASSIC_1M), ("fd", busload.FD_1M_5M)):
        enc = protocol.Encoder(legacy())
        frames = [enc.config(100, 0), enc.sync(100), *enc.meas(kind, 100, 4, 4, 9e4, [20.0] * 4)]
        for p in range(3):
            for a in range(2):
                frames += enc.seq(kind, a, 100, p + 1, [0.5] * 20)
        for a in range(2):
            frames += enc.setpoint(kind, a, 100, [700.0, 700.0])
            frames.append(enc.status(a, 100, 0, STATUS))
        # a sample with CONFIG (k = 100) carries one CONFIG frame; the model counts its mean 1/100
        config_s = bus.frame_time_s(8, False)
        assert busload.frames_load_pct(frames, 0.01, bus) == pytest.approx(
            busload.load_pct(4, 2, 10, 3, bus, canopen=False) + 100 * (1 - 0.01) * config_s / 0.01, rel=1e-12)
        msgs = [f.to_can() for f in frames]   # python-can messages work as well
        assert busload.frames_load_pct(msgs, 0.01, bus) == pytest.approx(busload.frames_load_pct(frames, 0.01, bus))
    # more iterations, more load; FD carries more for less
    loads = [busload.load_pct(16, 8, 10, p, busload.FD_1M_5M) for p in range(1, 6)]
    assert loads == sorted(loads)
    assert busload.iterations_fit(4, 2, 10, busload.CLASSIC_1M) == 3


def test_busload_cli_table() -> None:
    r = subprocess.run([sys.executable, "-m", "tbmhil.bus.busload", "--table"], capture_output=True, text=True,
                       timeout=120, cwd=REPO, env={"PYTHONPATH": str(REPO / "hil" / "src"), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    rows = [line for line in r.stdout.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [int(row.split("|")[1]) for row in rows] == [4, 8, 16, 32]
    assert "96.3 %" in rows[0]   # n = 4 at 1 Mbit/s, checked in test_frames_per_sample_and_load


def test_critical_path_model() -> None:
    """The chain of one sample: SYNC, MEAS, begin, M p (iterate + SEQ), commit, SETPOINT (n = 2 M)."""
    counts = busload.Counts(begin=1000, iterate=50000, commit=500, what="test")
    bus = busload.FD_1M_5M
    t = bus.frame_time_s
    # M = 1 (n = 2), p = 1: MEAS 7 values in 20 bytes, SEQ 11 values in 32, SETPOINT 2 in 8
    want = t(4) + t(20, True) + (1000 + 50000 + 500) * 2.0 / 100e6 + t(32, True) + t(8, True)
    assert busload.critical_path_s(1, 1, counts, 2.0, 100e6, bus) == pytest.approx(want, rel=1e-12)
    # every further agent or iteration adds one iterate and one SEQ hop
    hop = 50000 * 2.0 / 100e6 + t(32, True)
    assert busload.critical_path_s(1, 3, counts, 2.0, 100e6, bus) == pytest.approx(want + 2 * hop, rel=1e-12)
    c = busload.bench_counts()   # the M4F bench's baseline, as make count-baseline wrote it
    assert c.iterate > c.begin > 0 and c.commit > 0
