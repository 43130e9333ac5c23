"""A short libFuzzer run over the chair FMU's FMI 2 API (ASan + UBSan).

The fuzz target (fmu/fuzz/fuzz_fmi2.c) drives random programs of FMI calls
with arbitrary value references, NaN/inf/huge values, bad steps and corrupted
saved states, and aborts if a refused call changed the instance or any
variable became non-finite. Longer runs: `make -C fmu fuzz &&
fmu/build/fuzz_fmi2 -max_total_time=600`.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from support import REPO_ROOT

FUZZER = REPO_ROOT / "fmu" / "build" / "fuzz_fmi2"


@pytest.fixture(scope="session")
def fuzzer() -> Path:
    if shutil.which("clang") is None:
        pytest.skip("clang not installed (scripts/setup.sh installs it with libFuzzer)")
    subprocess.run(["make", "-s", "-C", str(REPO_ROOT / "fmu"), "fuzz"], check=True)
    return FUZZER


def test_fuzzing_the_fmi2_api_finds_nothing(fuzzer: Path, tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    result = subprocess.run(
        [str(fuzzer), "-runs=15000", "-seed=1", f"-artifact_prefix={tmp_path}/", str(corpus)],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    assert "Done 15000 runs" in result.stderr
