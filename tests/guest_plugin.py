"""The `kernel_can` cases, run in a guest kernel where this machine's kernel has no CAN.

On a kernel with CAN (or inside the guest) the marked cases run as usual.
Elsewhere, the first of them boots the guest (tests/guestvm.py) once for all
of them: one pytest in the guest runs every marked case that was collected,
and each case's outcome there becomes its outcome here (failure text,
duration and all). Where no guest can be booted they skip, saying why.
`pytest -m kernel_can` (`make test-guest`) runs just these.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import tempfile
from pathlib import Path
from typing import Any

import guestvm
import pytest
from support import REPO_ROOT

MARK = "kernel_can"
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

    # ---- on the host ----

    @pytest.hookimpl(trylast=True)
    def pytest_collection_modifyitems(self, items: list[pytest.Item]) -> None:
        marked = [item for item in items if item.get_closest_marker(MARK)]
        if not marked or os.environ.get(guestvm.IN_GUEST_ENV) or kernel_can_here():
            return
        try:
            guestvm.check_tools()
            guestvm.find_kernel()
        except guestvm.GuestUnavailable as exc:
            skip = pytest.mark.skip(reason=f"needs kernel CAN: this kernel has none and no "
                                           f"guest kernel can be booted ({exc})")
            for item in marked:
                item.add_marker(skip)
            return
        self.guest_ids = {item.nodeid: item for item in marked}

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
        self.result = guestvm.boot(command, out, timeout=GUEST_TIMEOUT_S,
                                   env={REPORTS_ENV: "/tmp/guest/reports.json"},
                                   cwd=REPO_ROOT)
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


def register(config: pytest.Config) -> None:
    """Add the plugin (tests/conftest.py calls this) and its marker."""
    config.addinivalue_line("markers", f"{MARK}: needs a kernel with CAN (kernel vcan); runs "
                                       "in a guest kernel where this one has none")
    config.pluginmanager.register(GuestKernelPlugin(config), "hilbench-guest-kernel")
