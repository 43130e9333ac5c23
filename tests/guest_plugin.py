"""The `kernel_can` and `guest_usb` cases, run in a guest kernel.

`kernel_can` cases need a kernel with CAN: on one (or inside the guest) they
run as usual. `guest_usb` cases need QEMU's USB serial adapter in the guest
(tests/guestvm.py) with a `hilbench board` on this side of it, so they always
run in the guest: their marker names what the board is to serve,
`pytest.mark.guest_usb(board=[SCENARIO...], run_id=ID)`, and the guest is told
the adapter's device (USB_TTY_ENV) and the endpoint its runs listen on for the
board (ZENOH_ENV). Elsewhere, the first marked case boots the guest once for
all of them: one pytest in the guest runs every marked case that was
collected, and each case's outcome there becomes its outcome here (failure
text, duration and all). Where no guest can be booted they skip, saying why.
`pytest -m "kernel_can or guest_usb"` (`make test-guest`) runs just these.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import guestvm
import pytest
from support import HILBENCH, REPO_ROOT

MARK = "kernel_can"
USB_MARK = "guest_usb"
#: In the guest: the USB serial adapter's device, and the Zenoh endpoint a run listens on
#: so that the board on the host reaches it.
USB_TTY_ENV = "HILBENCH_GUEST_USB_TTY"
ZENOH_ENV = "HILBENCH_GUEST_ZENOH"
#: Set to 1 (on the host) for tests/test_guest_usb.py to run the whole safety suite over
#: the adapter, not one scenario of it; passed on to the guest.
SUITE_ENV = "HILBENCH_GUEST_USB_SUITE"
#: Where the pytest in the guest writes its serialised reports (inside the results share).
REPORTS_ENV = "HILBENCH_GUEST_REPORTS"
#: The guest run as a whole may take this long before its cases fail as timed out.
GUEST_TIMEOUT_S = 1500.0


def kernel_can_here() -> bool:
    """True when this kernel opens CAN_RAW sockets (the cases can run natively)."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError):
        return False
    return True


class GuestKernelPlugin:
    """Runs the collected `kernel_can` cases in one guest boot and reports them here."""

    def __init__(self, config: pytest.Config) -> None:
        self.config = config
        self.guest_ids: dict[str, pytest.Item] = {}
        self.reports: dict[str, list[pytest.TestReport]] | None = None
        self.result: guestvm.GuestResult | None = None
        self.problem = ""  # why the guest run as a whole failed, if it did
        self.collected: list[dict[str, Any]] = []  # in the guest: this session's reports
        self.board: tuple[tuple[str, ...], str] | None = None  # (scenarios, run id)

    # ---- on the host ----

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        if os.environ.get(guestvm.IN_GUEST_ENV):
            return
        usb = [item for item in items if item.get_closest_marker(USB_MARK)]
        can = [item for item in items if item.get_closest_marker(MARK) and item not in usb
               and not kernel_can_here()]
        if not usb and not can:
            return
        try:
            guestvm.check_tools()
            guestvm.find_kernel()
        except guestvm.GuestUnavailable as exc:
            for item in can:
                item.add_marker(pytest.mark.skip(
                    reason=f"needs kernel CAN: this kernel has none and no guest kernel can "
                           f"be booted ({exc})"))
            for item in usb:
                item.add_marker(pytest.mark.skip(
                    reason=f"needs the guest kernel with its USB serial adapter ({exc})"))
            return
        boards = {self._board_of(item) for item in usb}
        if len(boards) > 1:
            raise pytest.UsageError(f"the {USB_MARK} cases ask for different boards "
                                    f"({sorted(boards)}); one guest has one adapter")
        self.board = next(iter(boards), None)
        self.guest_ids = {item.nodeid: item for item in [*can, *usb]}

    @staticmethod
    def _board_of(item: pytest.Item) -> tuple[tuple[str, ...], str]:
        mark = item.get_closest_marker(USB_MARK)
        assert mark is not None
        return tuple(str(p) for p in mark.kwargs["board"]), str(mark.kwargs["run_id"])

    @pytest.hookimpl(tryfirst=True)
    def pytest_runtest_protocol(self, item: pytest.Item) -> bool | None:
        if item.nodeid not in self.guest_ids:
            return None
        if self.reports is None:
            self._run_guest()
        assert self.reports is not None
        item.ihook.pytest_runtest_logstart(nodeid=item.nodeid, location=item.location)
        reports = self.reports.get(item.nodeid, [])
        if not reports or reports[-1].when != "teardown":  # cut short in the guest
            reports = [*reports, self._missing(item)]
        for report in reports:
            item.ihook.pytest_runtest_logreport(report=report)
        item.ihook.pytest_runtest_logfinish(nodeid=item.nodeid, location=item.location)
        return True

    def _run_guest(self) -> None:
        out = Path(tempfile.mkdtemp(prefix="hilbench-guest-"))
        command = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-v", "-rA",
                   "--junitxml", "/tmp/guest/junit.xml", *self.guest_ids]
        env = {REPORTS_ENV: "/tmp/guest/reports.json"}
        usb = net = board = None
        if self.board is not None:
            usb, net = guestvm.UsbSerial(out / "board.sock"), guestvm.UserNet(_free_port())
            env[USB_TTY_ENV] = guestvm.GUEST_USB_TTY
            env[ZENOH_ENV] = f"tcp/{guestvm.GUEST_IP}:{guestvm.GUEST_ZENOH_PORT}"
            if os.environ.get(SUITE_ENV):
                env[SUITE_ENV] = os.environ[SUITE_ENV]
            board = self._start_board(out, usb, net)
        try:
            self.result = guestvm.boot(command, out, timeout=GUEST_TIMEOUT_S, env=env,
                                       cwd=REPO_ROOT, usb=usb, net=net)
        finally:
            if board is not None:
                _stop(board)
        (out / "initrd.cpio").unlink(missing_ok=True)
        self.reports = {}
        path = out / "reports.json"
        if not path.exists():
            self.problem = (f"the guest run ended without results (exit "
                            f"{self.result.returncode}, {self.result.wall_s} s):\n"
                            f"{self.result.console_tail()}")
            return
        for data in json.loads(path.read_text()):
            report = self.config.hook.pytest_report_from_serializable(config=self.config,
                                                                      data=data)
            report.sections.append(("guest kernel", f"ran in the guest ({self.result.accel})"))
            self.reports.setdefault(report.nodeid, []).append(report)

    def _start_board(self, out: Path, usb: guestvm.UsbSerial,
                     net: guestvm.UserNet) -> subprocess.Popen[bytes]:
        """`hilbench board` on the adapter's socket (it plugs in as soon as QEMU listens)
        and the guest's runs (through the user network's forward); its output in board.log."""
        assert self.board is not None
        scenarios, run_id = self.board
        with open(out / "board.log", "wb") as log:
            return subprocess.Popen(
                [*HILBENCH, "board", *scenarios, "--run-id", run_id,
                 "--connect", f"tcp/127.0.0.1:{net.host_port}", "--line", f"unix:{usb.socket}",
                 "--out", str(out / "board"), "--timeout", str(GUEST_TIMEOUT_S)],
                cwd=REPO_ROOT, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)

    def _missing(self, item: pytest.Item) -> pytest.TestReport:
        assert self.result is not None
        why = self.problem or (f"the guest's pytest did not finish this case (exit "
                               f"{self.result.returncode}, {self.result.wall_s} s):\n"
                               f"{self.result.console_tail()}")
        return pytest.TestReport(item.nodeid, item.location, {}, "failed", why, "call")

    def pytest_terminal_summary(self, terminalreporter: Any) -> None:
        if self.result is None:
            return
        r = self.result
        terminalreporter.write_line(
            f"guest kernel ({r.accel}{', emulated' if r.accel == 'tcg' else ''}): booted in "
            f"{r.boot_s} s; {len(self.guest_ids)} cases in {r.command_s} s; {r.wall_s} s in "
            f"all; JUnit XML: {r.out_dir / 'junit.xml'}")

    # ---- in the guest ----

    def pytest_runtest_logreport(self, report: pytest.TestReport) -> None:
        path = os.environ.get(REPORTS_ENV)
        if path and os.environ.get(guestvm.IN_GUEST_ENV):
            self.collected.append(self.config.hook.pytest_report_to_serializable(
                config=self.config, report=report))
            # After every report: what finished is kept if the guest is cut short.
            Path(path).write_text(json.dumps(self.collected))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen[bytes], grace_s: float = 10.0) -> None:
    """The board has served its runs and exits by itself; after the guest it may not wait."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def register(config: pytest.Config) -> None:
    """Add the plugin (tests/conftest.py calls this) and its markers."""
    config.addinivalue_line("markers", f"{MARK}: needs a kernel with CAN (kernel vcan); runs "
                                       "in a guest kernel where this one has none")
    config.addinivalue_line("markers", f"{USB_MARK}(board=[SCENARIO...], run_id=ID): runs in "
                                       "the guest kernel with QEMU's USB serial adapter, fed "
                                       "by `hilbench board` on the host")
    config.pluginmanager.register(GuestKernelPlugin(config), "hilbench-guest-kernel")
