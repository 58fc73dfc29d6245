# SPDX-License-Identifier: Apache-2.0
"""SocketCAN check, tools/vcan_up.sh and the virtme-ng VM fallback (tbmhil.bus.vm).

The tests marked ``vm`` boot a VM (software emulation, about 30 s each; two boots in all):
one runs a script that checks vcan0, python-can (classic and FD frames), candump, the
environment and an --rwdir and exits 0; the other checks that exit code 7 comes back.
They fail where the VM's pieces are missing (`make vm-setup`, part of `make test`, installs them).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tbmhil.bus import vm

REPO_ROOT = Path(__file__).resolve().parents[1]
VCAN_UP = REPO_ROOT / "tools" / "vcan_up.sh"


def af_can_works() -> bool:
    if not hasattr(socket, "AF_CAN"):
        return False
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except OSError:
        return False
    return True


def need_vm() -> None:
    if os.environ.get(vm.IN_VM_ENV) == "1":
        pytest.skip("inside the VM already")
    missing = vm.vm_prerequisites()
    if missing:
        # not skipped: `make test` installs the prerequisites (make vm-setup)
        pytest.fail("VM fallback not usable here: " + "; ".join(missing))


def test_can_support_agrees_with_af_can_socket() -> None:
    ok, reason = vm.can_support("vcan0")
    assert isinstance(reason, str) and reason
    if not af_can_works():
        assert ok is False
        assert "address family not supported" in reason
    elif ok:
        assert "vcan0" in reason


def test_vcan_up_without_kernel_support_exits_4() -> None:
    if af_can_works():
        pytest.skip("this kernel has AF_CAN")
    r = subprocess.run(["bash", str(VCAN_UP), "vcan0"], capture_output=True, text=True, timeout=60)
    assert r.returncode == vm.VCAN_UP_NO_KERNEL_SUPPORT, r.stderr
    assert "this kernel has no vcan support; use the VM fallback" in r.stderr


def test_vcan_up_usage_errors() -> None:
    r = subprocess.run(["bash", str(VCAN_UP), "not a name"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    r = subprocess.run(["bash", str(VCAN_UP), "a", "b"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2


def test_run_in_vm_refuses_to_nest(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(vm.IN_VM_ENV, "1")
    with pytest.raises(vm.VMError, match="already inside the VM"):
        vm.run_in_vm(["true"], cwd=tmp_path, rwdirs=[])


def test_sigterm_kills_the_vm(tmp_path: Path) -> None:
    """A SIGTERM to a process running the VM (with the entry points' exit_on_sigterm) kills the VM's
    process group (QEMU), not only itself: a stand-in vng starts a child that would outlive it, and
    run_in_vm must take both down."""
    child_pid = tmp_path / "qemu.pid"
    fake_vng = tmp_path / "vng"
    fake_vng.write_text(f"#!/bin/sh\nsleep 300 &\necho $! > {child_pid}\nwait\n")
    fake_vng.chmod(0o755)
    kernel = tmp_path / "vmlinuz"
    kernel.write_text("")
    script = tmp_path / "run.py"
    script.write_text(
        "import sys\n"
        "from pathlib import Path\n"
        "from tbmhil._signals import exit_on_sigterm\n"
        "from tbmhil.bus import vm\n"
        "exit_on_sigterm()\n"
        "vm.vm_prerequisites = lambda install=False: []\n"
        f"vm.find_kernel = lambda: Path({str(kernel)!r})\n"
        f"vm._find_vng = lambda: Path({str(fake_vng)!r})\n"
        f"sys.exit(vm.run_in_vm(['true'], cwd=Path({str(tmp_path)!r}), rwdirs=[], reason='test'))\n")
    env = dict(os.environ)
    env.pop(vm.IN_VM_ENV, None)
    env["PYTHONPATH"] = str(REPO_ROOT / "hil" / "src") + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.Popen([sys.executable, str(script)], env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (child_pid.exists() and child_pid.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert child_pid.exists(), "the stand-in vng did not start"
    pid = int(child_pid.read_text())
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGTERM, err
    deadline = time.monotonic() + 30
    alive = True
    while alive and time.monotonic() < deadline:
        try:  # gone, or a zombie no one has reaped yet: dead either way
            alive = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
        except OSError:
            alive = False
        if alive:
            time.sleep(0.1)
    assert not alive, "the VM's child outlived the SIGTERM"


def test_check_cli_exit_code_agrees() -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO_ROOT / "hil" / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.pop(vm.IN_VM_ENV, None)
    r = subprocess.run([sys.executable, "-m", "tbmhil.bus.vm", "--check"], capture_output=True, text=True,
                       env=env, timeout=120)
    native_ok, _ = vm.can_support("vcan0")
    usable = native_ok or not vm.vm_prerequisites()
    assert (r.returncode == 0) == usable, r.stdout + r.stderr
    assert "native SocketCAN on vcan0" in r.stdout and "VM fallback" in r.stdout


GUEST_CHECKS = textwrap.dedent('''\
    """Runs in the VM: checks vcan0, python-can, candump, environment; writes a JSON report."""
    import json, os, subprocess, sys, time
    out = sys.argv[1]
    res = {"argv": sys.argv[2:], "in_vm": os.environ.get("TBM_IN_VM"),
           "probe": os.environ.get("TBM_TEST_PROBE"), "cwd": os.getcwd()}
    res["vcan_up_again_rc"] = subprocess.run(["bash", sys.argv[2], "vcan0"]).returncode
    res["mtu"] = int(open("/sys/class/net/vcan0/mtu").read())
    import can
    n = 200
    dump = subprocess.Popen(["candump", "-L", "-n", str(2 * n), "vcan0"],
                            stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)
    a = can.Bus(interface="socketcan", channel="vcan0", fd=True)
    b = can.Bus(interface="socketcan", channel="vcan0", fd=True)
    for kind in ("classic", "fd"):
        fd = kind == "fd"
        ok = 0
        t0 = time.perf_counter()
        for i in range(n):
            data = bytes((i + k) & 0xFF for k in range(64 if fd else 8))
            m = can.Message(arbitration_id=0x123, is_extended_id=False, data=data,
                            is_fd=fd, bitrate_switch=fd)
            a.send(m)
            r = b.recv(timeout=5.0)
            ok += int(r is not None and bytes(r.data) == data and r.is_fd == fd
                      and r.arbitration_id == 0x123)
        res[kind] = {"n": n, "ok": ok, "ms_per_frame": (time.perf_counter() - t0) / n * 1e3}
    a.shutdown()
    b.shutdown()
    try:
        text, _ = dump.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        dump.kill()
        text, _ = dump.communicate()
    lines = text.splitlines()
    res["candump"] = {"rc": dump.returncode, "lines": len(lines),
                      "classic": sum(" vcan0 123#" in x and "123##" not in x for x in lines),
                      "fd": sum(" vcan0 123##" in x for x in lines)}
    with open(out, "w") as f:
        json.dump(res, f, indent=1)
    print("GUEST-CHECKS-DONE")
''')


@pytest.mark.vm
def test_run_in_vm_vcan_python_can_candump_rwdir(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    need_vm()
    script = tmp_path / "guest_checks.py"
    script.write_text(GUEST_CHECKS)
    report = tmp_path / "out" / "report.json"
    odd = "two words 'quoted' $HOME"
    rc = vm.run_in_vm([sys.executable, str(script), str(report), str(VCAN_UP), odd],
                      cwd=tmp_path, rwdirs=[tmp_path / "out"], env={"TBM_TEST_PROBE": "probe 1"},
                      timeout_s=900)
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "GUEST-CHECKS-DONE" in captured.out           # the guest's stdout is streamed to ours
    assert "running in a virtme-ng VM" in captured.err
    res = json.loads(report.read_text())                  # written in the guest, read on the host
    print(json.dumps(res))                                # the per-frame times, for the record
    assert res["argv"] == [str(VCAN_UP), odd]
    assert res["in_vm"] == "1" and res["probe"] == "probe 1"
    assert res["cwd"] == str(tmp_path)
    assert res["vcan_up_again_rc"] == 0                   # idempotent
    assert res["mtu"] == 72                               # CAN FD
    for kind in ("classic", "fd"):
        assert res[kind]["ok"] == res[kind]["n"], res
    assert res["candump"]["rc"] == 0, res
    assert res["candump"]["classic"] == res["classic"]["n"], res
    assert res["candump"]["fd"] == res["fd"]["n"], res


@pytest.mark.vm
def test_run_in_vm_propagates_exit_code(tmp_path: Path) -> None:
    need_vm()
    rw = tmp_path / "rw"
    rc = vm.run_in_vm(["sh", "-c", "echo written-in-vm > rw/marker.txt; exit 7"], cwd=tmp_path,
                      rwdirs=[rw], timeout_s=900)
    assert rc == 7
    assert (rw / "marker.txt").read_text().strip() == "written-in-vm"
