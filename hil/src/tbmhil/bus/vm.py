# SPDX-License-Identifier: Apache-2.0
"""SocketCAN check and the virtme-ng VM fallback for kernels without CAN support.

The HIL rig talks to the agent processes over SocketCAN (``vcan0``). Where the running kernel
has no CAN support (``socket(AF_CAN)`` fails with "address family not supported"), a command
can run instead inside a virtual machine: the Debian kernel (``/boot/vmlinuz-*``, package
linux-image-amd64) booted by virtme-ng (``vng``, in the project's .venv) under QEMU in software
emulation (``--disable-kvm``). The guest sees the host's file system read-only (the Python
environment included), the directories passed as ``rwdirs`` read-write (files land on the
host), and brings up ``vcan0`` (``tools/vcan_up.sh``, CAN FD MTU 72) before running the command.

API: :func:`can_support`, :func:`find_kernel`, :func:`vm_prerequisites`, :func:`run_in_vm`.
CLI: ``python -m tbmhil.bus.vm --check`` and ``python -m tbmhil.bus.vm [options] -- CMD ARGS...``
(``--help``). Notes: docs/hil.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import IO, Sequence

from .. import _resources
from .._signals import exit_on_sigterm

#: The checkout this package runs from (its tools/ are used when present), else the package directory.
REPO_ROOT = _resources.checkout_root() or _resources.PACKAGE_DIR
VCAN_UP = _resources.vcan_up_path()
ENSURE_APT = REPO_ROOT / "tools" / "ensure_apt.sh"

#: Debian packages the VM needs (QEMU, the kernel, the static busybox of virtme-ng's initramfs, what
#: virtme-ng runs on the host: modprobe/depmod (kmod) and file; ip for vcan0 in the guest), as `make vm-setup`.
APT_PACKAGES = ("qemu-system-x86", "linux-image-amd64", "busybox-static", "kmod", "file", "iproute2")
#: Set to "1" in the guest; :func:`run_in_vm` refuses to start a VM when it is set already.
IN_VM_ENV = "TBM_IN_VM"
#: Overrides the kernel :func:`find_kernel` picks.
KERNEL_ENV = "TBM_VM_KERNEL"

EXIT_USAGE = 2
EXIT_TIMEOUT = 124      # as timeout(1)
EXIT_VM_FAILED = 125    # the VM could not run the command (missing pieces, boot or vcan setup failed)

#: vcan_up.sh exit codes
VCAN_UP_NOT_PERMITTED = 3
VCAN_UP_NO_KERNEL_SUPPORT = 4

_IFF_UP = 0x1
_ENV_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


class VMError(RuntimeError):
    """The VM cannot be started (the message says why and what to run)."""


def _log(msg: str) -> None:
    print(f"tbm-hil: {msg}", file=sys.stderr, flush=True)


def _is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def _iface_state(iface: str) -> tuple[bool, bool, int]:
    """(exists, up, mtu in bytes) of a network interface, from /sys/class/net."""
    d = Path("/sys/class/net") / iface
    if not d.exists():
        return False, False, 0
    try:
        flags = int((d / "flags").read_text().strip(), 16)
        mtu = int((d / "mtu").read_text().strip())
    except (OSError, ValueError):
        return True, False, 0
    return True, bool(flags & _IFF_UP), mtu


def can_support(iface: str = "vcan0") -> tuple[bool, str]:
    """Whether SocketCAN works on ``iface`` on this kernel, here and now.

    Opens a raw CAN socket; if ``iface`` is missing or down, runs ``tools/vcan_up.sh iface``
    when root (else says how to); then binds the socket to ``iface``.
    Returns ``(ok, human-readable reason)``.
    """
    release = platform.release()
    if not hasattr(socket, "AF_CAN") or not hasattr(socket, "CAN_RAW"):
        return False, f"this Python/OS has no AF_CAN sockets ({sys.platform})"
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except OSError as e:
        why = e.strerror or str(e)
        return False, (f"address family not supported: socket(AF_CAN, SOCK_RAW, CAN_RAW) failed "
                       f"on kernel {release} ({why})")
    with sock:
        exists, up, _ = _iface_state(iface)
        if not (exists and up):
            what = "is down" if exists else "does not exist"
            if not _is_root():
                return False, (f"{iface} {what}; create it as root: sudo {VCAN_UP} {iface}")
            if not VCAN_UP.is_file():
                return False, f"{iface} {what} and {VCAN_UP} is missing"
            r = subprocess.run(["bash", str(VCAN_UP), iface], capture_output=True, text=True,
                               timeout=60)
            if r.returncode != 0:
                last = (r.stderr.strip().splitlines() or ["no message"])[0]
                if r.returncode == VCAN_UP_NO_KERNEL_SUPPORT:
                    return False, f"{iface} {what} and kernel {release} has no vcan support ({last})"
                return False, f"{iface} {what}; {VCAN_UP.name} {iface} failed (exit {r.returncode}: {last})"
        try:
            sock.bind((iface,))
        except OSError as e:
            return False, f"cannot bind a CAN_RAW socket to {iface}: {e.strerror or e}"
        _, _, mtu = _iface_state(iface)
    fd = "CAN FD (MTU 72)" if mtu == 72 else f"classic CAN only (MTU {mtu})"
    return True, f"SocketCAN works on {iface}, {fd}, kernel {release}"


def _version_key(path: Path) -> list[tuple[int, int | str]]:
    ver = path.name.removeprefix("vmlinuz-")
    return [(0, int(p)) if p.isdigit() else (1, p) for p in re.split(r"(\d+)", ver) if p]


def find_kernel() -> Path:
    """The kernel the VM boots: ``$TBM_VM_KERNEL``, else the newest ``/boot/vmlinuz-*``.

    Raises :class:`VMError` (with the command to fix it) if there is none or it is unreadable.
    """
    override = os.environ.get(KERNEL_ENV)
    if override:
        cands = [Path(override)]
        if not cands[0].is_file():
            raise VMError(f"{KERNEL_ENV}={override}: no such kernel file")
    else:
        cands = sorted((p for p in Path("/boot").glob("vmlinuz-*") if p.is_file()),
                       key=_version_key)
        if not cands:
            raise VMError("no kernel /boot/vmlinuz-* for the VM; install Debian's: "
                          "apt-get install linux-image-amd64 "
                          f"(or: {ENSURE_APT.relative_to(REPO_ROOT)} {' '.join(APT_PACKAGES)})")
    kernel = cands[-1]
    if not os.access(kernel, os.R_OK):
        raise VMError(f"kernel {kernel} is not readable by this user; run as root, or: "
                      f"sudo chmod a+r {kernel}")
    return kernel


def _find_vng() -> Path | None:
    """virtme-ng's ``vng`` of this Python environment (virtme-run must sit beside it)."""
    cands = [Path(os.path.normpath(Path(sys.executable).parent / "vng")), REPO_ROOT / ".venv" / "bin" / "vng"]
    found = shutil.which("vng")
    if found:
        cands.append(Path(found))
    for c in cands:
        if c.is_file() and os.access(c, os.X_OK) and (c.parent / "virtme-run").is_file():
            return c
    return None


def _find_busybox() -> str | None:
    for name in ("busybox-static", "busybox.static", "busybox"):
        found = shutil.which(name, path=os.environ.get("PATH", "") + ":/usr/bin:/bin:/usr/sbin:/sbin")
        if found:
            return found
    return None


def _missing(ensure_cmd: str) -> list[tuple[str, bool]]:
    """(message with its fix, fixed by installing APT_PACKAGES) for each missing piece."""
    out: list[tuple[str, bool]] = []
    if platform.machine() not in ("x86_64", "AMD64"):
        out.append((f"host architecture {platform.machine()}: the VM fallback supports x86_64 only",
                    False))
    if not shutil.which("qemu-system-x86_64"):
        out.append((f"qemu-system-x86_64 (Debian package qemu-system-x86): {ensure_cmd}", True))
    if not _find_busybox():
        out.append((f"busybox (Debian package busybox-static, for virtme-ng's initramfs): {ensure_cmd}",
                    True))
    if _find_vng() is None:
        out.append(("vng (PyPI virtme-ng, the vm extra of hil/pyproject.toml) in the Python environment: "
                    "tools/setup_venv.sh", False))
    try:
        kernel = find_kernel()
    except VMError as e:
        out.append((f"{e}", not os.environ.get(KERNEL_ENV)))
    else:
        ver = kernel.name.removeprefix("vmlinuz-")
        moddir = Path("/lib/modules") / ver
        if not list(moddir.glob("kernel/drivers/net/can/vcan.ko*")):
            out.append((f"kernel {kernel} has no vcan module in {moddir}: "
                        f"apt-get install --reinstall linux-image-{ver}", False))
    return out


def vm_prerequisites(install: bool = False) -> list[str]:
    """What the VM fallback still lacks, one line each with its fix (empty: the VM is usable).

    With ``install=True`` and root, missing Debian packages are installed first with
    ``tools/ensure_apt.sh qemu-system-x86 linux-image-amd64 busybox-static``; without root the
    lines give the command to run.
    """
    ensure_cmd = f"{ENSURE_APT} {' '.join(APT_PACKAGES)}"
    if not _is_root():
        ensure_cmd = "sudo " + ensure_cmd
    missing = _missing(ensure_cmd)
    if install and _is_root() and ENSURE_APT.is_file() and any(apt for _, apt in missing):
        _log(f"installing the VM's Debian packages: {ensure_cmd}")
        r = subprocess.run(["bash", str(ENSURE_APT), *APT_PACKAGES], stdout=sys.stderr)
        if r.returncode != 0:
            _log(f"{ENSURE_APT.name} failed (exit {r.returncode})")
        missing = _missing(ensure_cmd)
    return [m for m, _ in missing]


def _check_path(p: Path, what: str) -> Path:
    p = p.resolve()
    if any(c in str(p) for c in ",=\n"):
        raise VMError(f"{what} {p}: paths with ',', '=' or newlines cannot be passed to virtme-ng")
    return p


def _guest_script(argv: Sequence[str], *, cwd: Path, env: dict[str, str], status: Path,
                  vcan_log: Path) -> str:
    q = shlex.quote
    fail = f'echo {EXIT_VM_FAILED} > {q(str(status))}; exit {EXIT_VM_FAILED}'
    lines = [
        "#!/bin/sh",
        "# generated by tbmhil.bus.vm.run_in_vm: runs in the virtme-ng guest",
        f"cd {q(str(cwd))} || {{ echo 'tbm-hil: cannot cd to {cwd} in the VM' >&2; {fail}; }}",
    ]
    lines += [f"export {k}={q(v)}" for k, v in env.items()]
    if VCAN_UP.is_file():
        vcan = f"bash {q(str(VCAN_UP))} vcan0"
    else:   # installed without the repository's tools/: the same steps inline
        vcan = ("{ modprobe vcan && { [ -e /sys/class/net/vcan0 ] || ip link add dev vcan0 type vcan; }"
                " && ip link set vcan0 mtu 72 && ip link set up vcan0; }")
    lines += [
        f"{vcan} 2> {q(str(vcan_log))} || {{ rc=$?; cat {q(str(vcan_log))} >&2; "
        f"echo \"tbm-hil: bringing up vcan0 in the VM failed (exit $rc)\" >&2; {fail}; }}",
        " ".join(q(a) for a in argv),
        "rc=$?",
        f'echo "$rc" > {q(str(status))}',
        'exit "$rc"',
    ]
    return "\n".join(lines) + "\n"


def _pump(src: IO[bytes], dst: IO[str]) -> None:
    """Copies a child's output to ``dst`` as it arrives."""
    out = getattr(dst, "buffer", None)
    fd = src.fileno()
    while True:
        try:
            chunk = os.read(fd, 65536)
        except OSError:
            break
        if not chunk:
            break
        try:
            if out is not None:
                out.write(chunk)
                out.flush()
            else:
                dst.write(chunk.decode("utf-8", errors="replace"))
                dst.flush()
        except (OSError, ValueError):
            pass


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    for sig, wait_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 10.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait_s)
            return
        except subprocess.TimeoutExpired:
            continue


def run_in_vm(argv: list[str], *, cwd: Path, rwdirs: list[Path], env: dict[str, str] | None = None,
              timeout_s: float = 3600, memory: str = "2G", cpus: int = 2,
              reason: str | None = None) -> int:
    """Runs ``argv`` in a virtme-ng VM with ``vcan0`` up; returns argv's exit code.

    The guest sees the host's files read-only, ``rwdirs`` read-write (same paths), and starts
    argv in ``cwd`` (same path as on the host). Its environment is virtme-ng's minimal one
    (HOME=/root, TERM) plus the host's PATH, ``env``, and TBM_IN_VM=1. Its stdin is empty
    (/dev/null); its stdout/stderr are streamed to ours. ``reason`` (why the VM is needed) is
    said on stderr; default: :func:`can_support`'s reason.

    Returns argv's exit code, :data:`EXIT_TIMEOUT` (124) after ``timeout_s`` seconds (boot
    included; the VM is killed), or :data:`EXIT_VM_FAILED` (125) if the VM did not run argv to
    its end. Raises :class:`VMError` if the VM cannot start (inside a VM already, missing pieces).
    Any exception while the VM runs kills it first; so does SIGTERM once the caller has called
    :func:`tbmhil._signals.exit_on_sigterm` (the entry points do).
    """
    if not argv:
        raise ValueError("run_in_vm: empty argv")
    if os.environ.get(IN_VM_ENV) == "1":
        raise VMError(f"{IN_VM_ENV}=1: already inside the VM; refusing to start another one")
    if cpus < 1:
        raise ValueError(f"cpus must be >= 1, got {cpus}")
    cwd = _check_path(cwd, "cwd")
    if not cwd.is_dir():
        raise VMError(f"cwd {cwd} is not a directory")
    guest_env: dict[str, str] = {"PATH": os.environ.get("PATH", "/usr/sbin:/usr/bin:/sbin:/bin")}
    for k, v in (env or {}).items():
        if not _ENV_NAME.match(k):
            raise ValueError(f"invalid environment variable name: {k!r}")
        guest_env[k] = v
    guest_env[IN_VM_ENV] = "1"
    rw: list[Path] = []
    for d in rwdirs:
        d = _check_path(d, "rwdir")
        d.mkdir(parents=True, exist_ok=True)
        if d not in rw:
            rw.append(d)

    missing = vm_prerequisites(install=True)
    if missing:
        raise VMError("the VM fallback cannot start; missing:\n  " + "\n  ".join(missing))
    kernel = find_kernel()
    vng = _find_vng()
    assert vng is not None  # vm_prerequisites checked it

    if reason is None:
        ok, reason = can_support()
        if ok:
            reason = None
    if reason:
        _log(f"this kernel has no SocketCAN ({reason}); "
             "running in a virtme-ng VM (software emulation: ~10-20x slower for Python code, more for numpy)")
    else:
        _log("running in a virtme-ng VM (software emulation: ~10-20x slower for Python code, more for numpy)")
    _log(f"VM: {kernel}, {cpus} CPUs, {memory} memory; booting takes about 30 s; "
         f"command: {shlex.join(argv)}")

    ctl = Path(tempfile.mkdtemp(prefix="tbm-vm-"))
    try:
        ctl = _check_path(ctl, "temporary directory")
        status = ctl / "status"
        script = ctl / "run.sh"
        script.write_text(_guest_script(argv, cwd=cwd, env=guest_env, status=status,
                                        vcan_log=ctl / "vcan_up.log"))
        cmd = [str(vng), "--run", str(kernel), "--disable-kvm", "--force-9p", "--user", "root",
               "--memory", memory, "--cpus", str(cpus), "--rwdir", str(ctl)]
        for d in rw:
            cmd += ["--rwdir", str(d)]
        cmd += ["--exec", f"sh {shlex.quote(str(script))}"]
        host_env = dict(os.environ)
        # vng starts virtme-run from PATH: the environment's bin/ first.
        host_env["PATH"] = str(vng.parent) + os.pathsep + host_env.get("PATH", "")
        t0 = time.monotonic()
        proc = subprocess.Popen(cmd, cwd=cwd, env=host_env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)
        assert proc.stdout is not None and proc.stderr is not None
        pumps = [threading.Thread(target=_pump, args=(proc.stdout, sys.stdout), daemon=True),
                 threading.Thread(target=_pump, args=(proc.stderr, sys.stderr), daemon=True)]
        for t in pumps:
            t.start()
        timed_out = False
        try:
            vng_rc = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            timed_out = True
            _kill_group(proc)
            vng_rc = proc.returncode if proc.returncode is not None else -9
        except BaseException:
            _kill_group(proc)
            raise
        for t in pumps:
            t.join(timeout=10)
        proc.stdout.close()
        proc.stderr.close()
        elapsed = time.monotonic() - t0
        if timed_out:
            _log(f"the VM command timed out after {timeout_s:g} s; VM killed")
            return EXIT_TIMEOUT
        try:
            rc = int(status.read_text().strip())
        except (OSError, ValueError):
            _log(f"the VM ended before the command did (vng exit {vng_rc}, after {elapsed:.0f} s)")
            return EXIT_VM_FAILED
        _log(f"VM command exited {rc} (VM wall time {elapsed:.0f} s)")
        return rc
    finally:
        shutil.rmtree(ctl, ignore_errors=True)


def _check(iface: str, install: bool) -> int:
    ok, why = can_support(iface)
    print(f"native SocketCAN on {iface}: {'yes' if ok else 'no'}: {why}")
    missing = vm_prerequisites(install=install)
    if missing:
        print("VM fallback: not usable; missing:")
        for m in missing:
            print(f"  - {m}")
    else:
        kernel = find_kernel()
        vng = _find_vng()
        print(f"VM fallback: usable (kernel {kernel}, {vng}, qemu-system-x86_64 --disable-kvm)")
    if os.environ.get(IN_VM_ENV) == "1":
        print(f"note: {IN_VM_ENV}=1 (inside the VM): run_in_vm refuses to nest")
    if ok or not missing:
        return 0
    print("neither native SocketCAN nor the VM fallback is usable", file=sys.stderr)
    return 1


def _env_item(text: str) -> tuple[str, str]:
    k, sep, v = text.partition("=")
    if not sep or not _ENV_NAME.match(k):
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return k, v


def main(args: Sequence[str] | None = None) -> int:
    exit_on_sigterm()
    argv = list(sys.argv[1:] if args is None else args)
    if "--" in argv:
        i = argv.index("--")
        opts, command = argv[:i], argv[i + 1:]
    else:
        opts, command = argv, []
    p = argparse.ArgumentParser(
        prog="python -m tbmhil.bus.vm",
        description="Run a command in a virtme-ng VM (Debian kernel, QEMU software emulation) "
                    "with vcan0 up (CAN FD), for hosts whose kernel has no SocketCAN; "
                    "or --check what works here.",
        usage="%(prog)s [--rwdir DIR ...] [--cwd DIR] [--env NAME=VALUE ...] [options] -- CMD ARGS...\n"
              "       %(prog)s --check [--iface IFACE] [--install]",
        epilog="The exit code is CMD's; 124: timed out; 125: the VM could not run CMD; 2: usage. "
               "The guest sees the host's files read-only except the --rwdir directories; "
               "its stdin is empty. See docs/hil.md.")
    p.add_argument("--check", action="store_true",
                   help="print whether native SocketCAN and the VM fallback work; exit 0 if either does")
    p.add_argument("--iface", default="vcan0", help="CAN interface for --check (default vcan0)")
    p.add_argument("--install", action="store_true",
                   help="with --check: install the VM's missing Debian packages (root)")
    p.add_argument("--rwdir", action="append", type=Path, default=[], metavar="DIR",
                   help="directory writable from the guest (repeatable; created if missing)")
    p.add_argument("--cwd", type=Path, default=None, metavar="DIR",
                   help="working directory of CMD (default: the current one)")
    p.add_argument("--env", action="append", type=_env_item, default=[], metavar="NAME=VALUE",
                   help="environment variable for CMD (repeatable)")
    p.add_argument("--timeout", type=float, default=3600.0, metavar="S",
                   help="kill the VM after S seconds, boot included (default 3600)")
    p.add_argument("--memory", default="2G", help="guest memory (qemu -m; default 2G)")
    p.add_argument("--cpus", type=int, default=2, help="guest CPUs (default 2)")
    ns = p.parse_args(opts)
    if ns.check:
        if command:
            p.error("--check takes no command")
        return _check(ns.iface, ns.install)
    if not command:
        p.error("no command: give it after --, e.g. python -m tbmhil.bus.vm -- candump -L vcan0")
    if ns.timeout <= 0 or ns.cpus < 1:
        p.error("--timeout must be > 0 and --cpus >= 1")
    try:
        return run_in_vm(command, cwd=ns.cwd or Path.cwd(), rwdirs=ns.rwdir, env=dict(ns.env),
                         timeout_s=ns.timeout, memory=ns.memory, cpus=ns.cpus)
    except (VMError, ValueError) as e:
        _log(str(e))
        return EXIT_VM_FAILED
    except KeyboardInterrupt:
        _log("interrupted; VM killed")
        return 130


if __name__ == "__main__":
    sys.exit(main())
