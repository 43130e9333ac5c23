"""A guest kernel with CAN for the tests, where this machine's kernel has none.

Debian's own kernel (unpacked by scripts/setup.sh into build/guest-kernel, not
installed) boots under QEMU with an initramfs written here: a static busybox,
the few modules that mounting the root needs, and an /init that mounts this
machine's root file system read-only over 9p. The guest thus runs the same
Python, the same checkout and the same built C parts; one more 9p share is
its only writable place that the host sees (results).

Why not virtme-ng: its init runs the host's systemd-tmpfiles and a udev
coldplug (kvm_amd alone takes 13 s to load under emulation) that cannot be
switched off, and it mounts the root without caching, which makes every
Python import several times slower. Booted this way the guest reaches its
command in ~8-13 s.

KVM is used where it works; where /dev/kvm is missing or cannot run a
stock kernel (a PVM host) QEMU emulates the CPU (TCG). Emulated, the guest's
clock runs on instruction count (`-icount shift=0`: 1 ns an instruction), so
a guest second is a fixed amount of work however loaded this machine is:
on the wall clock a real-time run fell ~46x behind under load and the DUT
safe-stopped on late inputs; on counted time it keeps real time (max
lateness ~8 ms) and its verdicts are the hub's. icount runs one vCPU
thread, so the emulated guest has one CPU; `sleep=on` lets idle time (a
9p read, a timer) pass at the wall clock's pace instead of jumping ahead.

With `usb=UsbSerial(SOCKET)` the guest also has an xHCI controller with QEMU's USB
serial adapter on it (an FTDI FT232 to the guest: ftdi_sio, /dev/ttyUSB0), its far end
the unix socket SOCKET that QEMU listens on: the adapter is attached while something is
connected there (hilbench.board.line). With `net=UserNet(PORT)` it has a virtio NIC on
QEMU's user network, isolated (`restrict=on`: no way out) but for one forward from the
host's loopback PORT to the guest's GUEST_ZENOH_PORT, where a run in the guest listens.
"""

from __future__ import annotations

import lzma
import os
import shlex
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from support import REPO_ROOT

#: Where scripts/setup.sh unpacks linux-image-*-amd64 (boot/ and lib/modules/ of the package).
KERNEL_ROOT = REPO_ROOT / "build" / "guest-kernel"
QEMU = "qemu-system-x86_64"
BUSYBOX = Path("/bin/busybox")
#: What mounting the root over virtio 9p needs (their dependencies follow from modules.dep).
BOOT_MODULES = ("9p", "9pnet_virtio", "virtio_pci", "virtio-rng")
#: What the USB serial adapter needs (the host controller, then the FT232's driver).
USB_MODULES = ("xhci_pci", "ftdi_sio")
NET_MODULES = ("virtio_net",)
#: The guest on QEMU's user network, and the port a run in it listens on for Zenoh.
GUEST_IP = "10.0.2.15"
GUEST_ZENOH_PORT = 7447
#: The adapter's device in the guest (the first USB serial port; there is no other).
GUEST_USB_TTY = "/dev/ttyUSB0"
MEMORY = "4G"
ICOUNT = "shift=0,sleep=on"
CPUS = 2  # under KVM; an emulated guest has one (icount)
#: Environment variable set in the guest: tests that need a guest kernel know they have one.
IN_GUEST_ENV = "HILBENCH_IN_GUEST"
#: A probe boot must reach its command within this (a KVM that cannot run the kernel hangs).
KVM_PROBE_S = 60.0
_XZ_MAGIC = b"\xfd7zXZ\x00"


class GuestUnavailable(Exception):
    """No guest can be booted here; the message says what is missing."""


@dataclass(frozen=True)
class Kernel:
    image: Path
    version: str

    @property
    def modules(self) -> Path:
        return KERNEL_ROOT / "lib" / "modules" / self.version

    def elf(self) -> Path:
        """The uncompressed kernel (made once, beside the image). QEMU boots it through its
        PVH entry: no xz decompression under emulation, half the boot time (17 s, not 35)."""
        elf = self.image.with_name(f"vmlinux-{self.version}")
        if not elf.exists():
            packed = self.image.read_bytes()
            start = packed.find(_XZ_MAGIC)
            if start < 0:
                raise GuestUnavailable(f"{self.image}: no xz-compressed kernel inside")
            tmp = elf.with_suffix(".tmp")
            tmp.write_bytes(lzma.LZMADecompressor().decompress(packed[start:]))
            tmp.replace(elf)
        return elf


@dataclass(frozen=True)
class UsbSerial:
    """QEMU's USB serial adapter, its chardev the unix socket `socket` (QEMU listens)."""

    socket: Path


@dataclass(frozen=True)
class UserNet:
    """The guest on QEMU's user network; the host's 127.0.0.1:`host_port` reaches
    GUEST_IP:GUEST_ZENOH_PORT in it."""

    host_port: int


@dataclass
class GuestResult:
    returncode: int | None  # of the command; None if it never finished
    out_dir: Path
    accel: str  # "kvm" or "tcg" (emulated)
    boot_s: float | None  # wall seconds from starting QEMU to the command's start
    command_s: float | None  # wall seconds the command ran
    wall_s: float  # all of it, power-off included

    def console_tail(self, chars: int = 3000) -> str:
        """The end of the kernel console and the command's output, for a failure message."""
        parts = []
        for name in ("console.log", "command.log"):
            path = self.out_dir / name
            if path.exists():
                parts.append(f"--- {name}\n{path.read_text(errors='replace')[-chars:]}")
        return "\n".join(parts)


def find_kernel() -> Kernel:
    """The unpacked kernel, or GuestUnavailable saying how to get one."""
    images = sorted((KERNEL_ROOT / "boot").glob("vmlinuz-*"))
    if not images:
        raise GuestUnavailable(f"no guest kernel in {KERNEL_ROOT}: run scripts/setup.sh as root "
                               "(it unpacks Debian's linux-image-amd64 there)")
    image = images[-1]
    kernel = Kernel(image, image.name.removeprefix("vmlinuz-"))
    if not (kernel.modules / "modules.dep").exists():
        raise GuestUnavailable(f"{kernel.modules}/modules.dep is missing: run scripts/setup.sh")
    return kernel


def check_tools() -> None:
    """GuestUnavailable unless QEMU and a static busybox are installed."""
    if shutil.which(QEMU) is None:
        raise GuestUnavailable(f"{QEMU} not found: apt-get install qemu-system-x86 "
                               "(scripts/setup.sh does)")
    if not BUSYBOX.exists():
        raise GuestUnavailable("no static busybox at /bin/busybox: apt-get install busybox-static "
                               "(scripts/setup.sh does)")


def _module_order(kernel: Kernel, names: Sequence[str] = BOOT_MODULES) -> list[Path]:
    """`names` and what they depend on, dependencies first."""
    deps: dict[str, list[str]] = {}
    for line in (kernel.modules / "modules.dep").read_text().splitlines():
        module, _, needs = line.partition(":")
        deps[module] = needs.split()
    # modprobe's names: '-' and '_' are the same (xhci_pci is xhci-pci.ko).
    by_name = {Path(m).name.removesuffix(".ko").replace("-", "_"): m for m in deps}
    order: list[str] = []

    def add(module: str) -> None:
        # modules.dep lists a module's dependencies nearest first: load the far ones first.
        for dep in reversed(deps[module]):
            add(dep)
        if module not in order:
            order.append(module)

    for name in names:
        add(by_name[name.replace("-", "_")])
    return [kernel.modules / m for m in order]


def _cpio(entries: Sequence[tuple[str, int, bytes]]) -> bytes:
    """A newc cpio archive (what the kernel unpacks as an initramfs)."""
    out = bytearray()
    for ino, (name, mode, data) in enumerate([*entries, ("TRAILER!!!", 0, b"")], 1):
        encoded = name.encode() + b"\0"
        fields = (ino, mode, 0, 0, 1, 0, len(data), 0, 0, 0, 0, len(encoded), 0)
        out += b"070701" + "".join(f"{v:08x}" for v in fields).encode() + encoded
        out += b"\0" * (-(110 + len(encoded)) % 4)
        out += data + b"\0" * (-len(data) % 4)
    return bytes(out)


# Stage 1, in the initramfs: mount the host's root read-only and the results share, then
# hand over to stage 2 on the real root. cache=loose: the root does not change under a
# test run, and without it each Python import costs several 9p round trips.
_INIT = r"""#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t devtmpfs dev /dev
for m in /modules/*.ko; do insmod "$m" || echo "guest: insmod $m failed"; done
mkdir -p /newroot
mount -t 9p -o ro,trans=virtio,version=9p2000.L,cache=loose,msize=512000 root /newroot \
  || { echo "guest: cannot mount the host's root"; reboot -f; }
mount -t tmpfs -o mode=1777 tmp /newroot/tmp
mount -t tmpfs run /newroot/run
# The checkout again at its own path: under /tmp (a CI clone) the tmpfs above hides it.
mkdir -p "/newroot@CHECKOUT@"
mount -t 9p -o ro,trans=virtio,version=9p2000.L,cache=loose,msize=512000 checkout \
  "/newroot@CHECKOUT@" || { echo "guest: cannot mount the checkout"; reboot -f; }
mount --move /dev /newroot/dev
mount --move /proc /newroot/proc
mount -t sysfs sys /newroot/sys
mkdir -p /newroot/dev/pts /newroot/dev/shm /newroot/tmp/guest
mount -t devpts -o mode=620,ptmxmode=666 devpts /newroot/dev/pts
mount -t tmpfs -o mode=1777 shm /newroot/dev/shm
mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000 results /newroot/tmp/guest
exec switch_root /newroot /bin/sh /tmp/guest/stage2.sh
"""

# Stage 2, on the host's root: the kernel's module autoload is pointed at the unpacked
# modules (there is no /lib/modules/VERSION on the host), then the command runs.
_STAGE2 = """\
export PATH=/run/guest-bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
export HOME=/tmp/home {env}
mkdir -p "$HOME" /run/guest-bin
printf '#!/bin/sh\\nexec /usr/sbin/modprobe -d {kroot} "$@"\\n' > /run/guest-bin/modprobe
chmod 755 /run/guest-bin/modprobe
echo /run/guest-bin/modprobe > /proc/sys/kernel/modprobe
ip link set lo up {net}
cut -d' ' -f1 /proc/uptime > /tmp/guest/started
cd {cwd}
{command} > /tmp/guest/command.log 2>&1 < /dev/null
echo $? > /tmp/guest/returncode
sync
reboot -f
"""


def _write_initramfs(kernel: Kernel, path: Path, modules: Sequence[str] = BOOT_MODULES) -> None:
    entries: list[tuple[str, int, bytes]] = [(d, 0o40755, b"") for d in
                                             ("bin", "dev", "proc", "sys", "modules")]
    entries.append(("bin/busybox", 0o100755, BUSYBOX.read_bytes()))
    entries.append(("init", 0o100755, _INIT.replace("@CHECKOUT@", str(REPO_ROOT)).encode()))
    for i, module in enumerate(_module_order(kernel, modules)):
        entries.append((f"modules/{i:02d}-{module.name}", 0o100644, module.read_bytes()))
    path.write_bytes(_cpio(entries))


def kvm_usable() -> bool:
    """True when /dev/kvm can be opened (whether it runs a stock kernel is another matter:
    a PVM host's /dev/kvm only runs PVM guests; `boot` falls back to TCG when it hangs)."""
    try:
        fd = os.open("/dev/kvm", os.O_RDWR | os.O_CLOEXEC)
    except OSError:
        return False
    os.close(fd)
    return not Path("/sys/module/kvm_pvm").exists()


def _device_argv(usb: UsbSerial | None, net: UserNet | None) -> list[str]:
    argv = []
    if usb is not None:
        argv += ["-device", "qemu-xhci,id=xhci",
                 "-chardev", f"socket,id=board,path={usb.socket},server=on,wait=off",
                 "-device", "usb-serial,bus=xhci.0,chardev=board,id=board-usb"]
    if net is not None:
        argv += ["-netdev", f"user,id=net,restrict=on,hostfwd=tcp:127.0.0.1:{net.host_port}-"
                            f"{GUEST_IP}:{GUEST_ZENOH_PORT}",
                 "-device", "virtio-net-pci,netdev=net,romfile="]
    return argv


def _qemu_argv(kernel: Kernel, initrd: Path, out_dir: Path, accel: str,
               devices: Sequence[str] = ()) -> list[str]:
    if accel == "kvm":
        cpu, timing, cpus = ["-cpu", "host"], [], CPUS
    else:
        cpu, timing, cpus = ["-cpu", "max"], ["-icount", ICOUNT], 1
    return [QEMU, "-M", "q35", "-accel", accel, *timing, *cpu, "-m", MEMORY,
            "-smp", str(cpus), "-nographic", "-nodefaults", "-no-reboot",
            "-serial", f"file:{out_dir / 'console.log'}",
            "-fsdev", "local,id=root,path=/,security_model=none,readonly=on,multidevs=remap",
            "-device", "virtio-9p-pci,fsdev=root,mount_tag=root",
            "-fsdev", f"local,id=results,path={out_dir},security_model=none,multidevs=remap",
            "-device", "virtio-9p-pci,fsdev=results,mount_tag=results",
            "-fsdev", f"local,id=checkout,path={REPO_ROOT},security_model=none,readonly=on,"
                      "multidevs=remap",
            "-device", "virtio-9p-pci,fsdev=checkout,mount_tag=checkout",
            "-device", "virtio-rng-pci", *devices,
            "-kernel", str(kernel.elf()), "-initrd", str(initrd),
            "-append", "console=ttyS0 panic=-1 quiet loglevel=4"]


def boot(command: Sequence[str], out_dir: Path | None = None, timeout: float = 1800.0,
         env: dict[str, str] | None = None, cwd: Path = REPO_ROOT,
         usb: UsbSerial | None = None, net: UserNet | None = None) -> GuestResult:
    """Boot the guest once, run `command` in it as root and power off.

    `out_dir` is shared read-write with the guest (as /tmp/guest there): the
    command's output lands in command.log, the kernel's in console.log.
    `usb` and `net` add the USB serial adapter and the user network (module docstring).
    """
    check_tools()
    kernel = find_kernel()
    out_dir = Path(out_dir or tempfile.mkdtemp(prefix="hilbench-guest-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("returncode", "started", "command.log", "console.log"):
        (out_dir / stale).unlink(missing_ok=True)
    exports = "".join(f" {k}={shlex.quote(v)}" for k, v in {IN_GUEST_ENV: "1",
                                                           **(env or {})}.items())
    net_up = (f"\nip link set eth0 up && ip addr add {GUEST_IP}/24 dev eth0 "
              "|| echo 'guest: no network'") if net is not None else ""
    (out_dir / "stage2.sh").write_text(_STAGE2.format(
        env=exports, kroot=shlex.quote(str(KERNEL_ROOT)), cwd=shlex.quote(str(cwd)),
        command=shlex.join(command), net=net_up))
    initrd = out_dir / "initrd.cpio"
    modules = (*BOOT_MODULES, *(USB_MODULES if usb else ()), *(NET_MODULES if net else ()))
    _write_initramfs(kernel, initrd, modules)
    devices = _device_argv(usb, net)
    accels = (["kvm"] if kvm_usable() else []) + ["tcg"]
    for accel in accels:
        result = _run_qemu(kernel, initrd, out_dir, accel, timeout, devices)
        if result.boot_s is not None or accel == "tcg":
            return result
    raise AssertionError("unreachable: TCG is always tried last")


def _run_qemu(kernel: Kernel, initrd: Path, out_dir: Path, accel: str,
              timeout: float, devices: Sequence[str] = ()) -> GuestResult:
    started_file, rc_file = out_dir / "started", out_dir / "returncode"
    t0 = time.monotonic()
    started = ended = None
    # A KVM that cannot run this kernel hangs at its entry: give it a short while to start.
    deadline = t0 + (KVM_PROBE_S if accel == "kvm" else timeout)
    with open(out_dir / "qemu.stderr", "wb") as stderr:
        proc = subprocess.Popen(_qemu_argv(kernel, initrd, out_dir, accel, devices),
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=stderr)
        try:
            while proc.poll() is None and time.monotonic() < deadline:
                if started is None and started_file.exists():
                    started = time.monotonic() - t0
                    deadline = t0 + timeout
                if ended is None and rc_file.exists():
                    ended = time.monotonic() - t0
                time.sleep(0.1)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
    wall = time.monotonic() - t0
    if started is None and started_file.exists():
        started = wall
    if ended is None and rc_file.exists():
        ended = wall
    returncode = int(rc_file.read_text()) if rc_file.exists() else None
    return GuestResult(returncode, out_dir, accel,
                       None if started is None else round(started, 1),
                       None if started is None or ended is None else round(ended - started, 1),
                       round(wall, 1))


if __name__ == "__main__":  # python tests/guestvm.py CMD...: one command in a guest
    import sys

    result = boot(sys.argv[1:] or ["uname", "-a"])
    print(result.console_tail() if result.returncode != 0 else
          (result.out_dir / "command.log").read_text())
    print(f"guest ({result.accel}): booted in {result.boot_s} s, the command took "
          f"{result.command_s} s, {result.wall_s} s in all; exit {result.returncode}")
    sys.exit(1 if result.returncode is None else result.returncode)
