"""The DUT binaries' command line: --help, defaults, clear errors on bad input."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from support import REPO_ROOT

ROOT = REPO_ROOT
FIRMWARE = ROOT / "firmware_stub"
ASSIST = FIRMWARE / "build" / "wheelchair-assist"
PASSTHROUGH = FIRMWARE / "build" / "passthrough-dut"


@pytest.fixture(scope="module", autouse=True)
def built() -> None:
    subprocess.run(["make", "-s", "-C", str(FIRMWARE)], check=True, capture_output=True)


def run(binary: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(binary), *args], capture_output=True, text=True, timeout=10,
        stdin=subprocess.DEVNULL,
    )


@pytest.mark.parametrize("binary", [ASSIST, PASSTHROUGH])
def test_help_documents_every_option_and_default(binary: Path) -> None:
    result = run(binary, "--help")
    assert result.returncode == 0
    for option in ("--can", "--ultrasonic", "--baud", "--d-stop", "--d-max",
                   "--joystick-timeout", "--odometry-timeout", "--sensor-timeout",
                   "--heartbeat-timeout"):
        assert option in result.stdout
    for default in ("230400", "0.50", "2.80", "(default 100)", "(default 200)",
                    "(default 3000)"):
        assert default in result.stdout


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--ultrasonic", "/dev/null"], "--can"),
        (["--can", "vcan0"], "--ultrasonic"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--d-stop", "abc"], "--d-stop"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--d-stop", "3"], "--d-max"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--d-max", "-1"], "--d-max"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--sensor-timeout", "0"],
         "--sensor-timeout"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--joystick-timeout", "1.5"],
         "--joystick-timeout"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--baud", "12345"], "--baud"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--bogus"], "--bogus"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "--heartbeat-timeout"],
         "--heartbeat-timeout"),
        (["--can", "vcan0", "--ultrasonic", "/dev/null", "stray"], "stray"),
    ],
)
def test_bad_options_exit_2_naming_the_option(args: list[str], names: str) -> None:
    result = run(ASSIST, *args)
    assert result.returncode == 2, result.stderr
    assert names in result.stderr
    assert result.stdout == ""


def test_missing_serial_device_exits_1_naming_it(tmp_path: Path) -> None:
    # Without kernel CAN the socket fails first; either way the message
    # names the option whose device could not be opened.
    missing = tmp_path / "no-such-tty"
    result = run(ASSIST, "--can", "vcan-missing0", "--ultrasonic", str(missing))
    assert result.returncode == 1
    assert "--can" in result.stderr or "--ultrasonic" in result.stderr


def test_binaries_are_executables() -> None:
    assert os.access(ASSIST, os.X_OK)
    assert os.access(PASSTHROUGH, os.X_OK)
