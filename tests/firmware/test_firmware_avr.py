"""The control core (and the whole controller logic) builds for an ATmega2560."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from support import REPO_ROOT

FIRMWARE = REPO_ROOT / "firmware_stub"
ATMEGA2560_FLASH = 256 * 1024
ATMEGA2560_SRAM = 8 * 1024


@pytest.mark.skipif(shutil.which("avr-gcc") is None, reason="avr-gcc not installed "
                    "(scripts/setup.sh installs gcc-avr and avr-libc)")
def test_avr_build_fits_atmega2560() -> None:
    subprocess.run(["make", "-s", "-C", str(FIRMWARE), "clean-avr"], check=False,
                   capture_output=True)
    result = subprocess.run(["make", "-s", "-C", str(FIRMWARE), "avr"], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    flash = [int(n) for n in re.findall(r"Program:\s+(\d+) bytes", result.stdout)]
    ram = [int(n) for n in re.findall(r"Data:\s+(\d+) bytes", result.stdout)]
    assert len(flash) == 2 and len(ram) == 2, result.stdout
    print(result.stdout)
    core_flash, logic_flash = flash
    core_ram, logic_ram = ram
    assert 0 < core_flash < logic_flash < ATMEGA2560_FLASH
    assert 0 < core_ram < logic_ram < ATMEGA2560_SRAM
