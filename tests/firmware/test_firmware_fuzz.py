"""A short libFuzzer run over the MAVLink, CAN and whole-controller input paths.

`make -C firmware_stub fuzz` builds the harnesses with ASan/UBSan and runs
each for FUZZ_SECONDS from the kept seed corpus in tests/firmware/corpus/;
any crash, sanitizer report or broken invariant (condition 7 on every
MOTOR_COMMAND) fails the run.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from support import REPO_ROOT

ROOT = REPO_ROOT
FIRMWARE = ROOT / "firmware_stub"
CORPUS = ROOT / "tests" / "firmware" / "corpus"
SECONDS_PER_TARGET = 10


def test_seed_corpus_is_kept_and_small() -> None:
    for target in ("mavlink", "can", "controller"):
        seeds = [p for p in (CORPUS / target).iterdir() if p.is_file()]
        assert seeds, f"no seeds for {target}"
        assert sum(p.stat().st_size for p in seeds) < 64 * 1024


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("clang") is None, reason="clang with libFuzzer not installed "
                    "(scripts/setup.sh installs clang and libclang-rt-14-dev)")
def test_short_fuzz_run_finds_nothing() -> None:
    result = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), "fuzz", f"FUZZ_SECONDS={SECONDS_PER_TARGET}"],
        capture_output=True, text=True, timeout=600,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    runs = [int(n) for n in re.findall(r"stat::number_of_executed_units:\s+(\d+)", output)]
    assert len(runs) == 3, output
    assert all(n > 0 for n in runs), output
    print(output)
