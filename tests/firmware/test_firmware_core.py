"""Runs the firmware's C tests (control core, codecs, controller) from pytest."""

from __future__ import annotations

import re
import subprocess

from support import REPO_ROOT

ROOT = REPO_ROOT
FIRMWARE = ROOT / "firmware_stub"
EXPECTED_TESTS = {
    "transition_shape",
    "quadrants",
    "algorithm1_regions",
    "algorithm2_branches",
    "apply_gain_raw",
    "condition7_dense_grid",
    "crc8_vectors",
    "can_codec",
    "sensor_rx",
    "controller_startup_and_assist",
    "controller_safe_stops",
    "controller_rejects",
    "passthrough_mode",
    "supervisor_states",
}


def test_firmware_c_suite_passes() -> None:
    result = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), "check"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    passed = set(re.findall(r"^PASS (\w+)$", result.stdout, flags=re.MULTILINE))
    assert passed == EXPECTED_TESTS, output
    grid = re.search(r"condition \(7\) grid: (\d+) points, (\d+) violations", result.stdout)
    assert grid is not None, output
    assert int(grid.group(1)) > 100_000_000
    assert int(grid.group(2)) == 0
