"""Helpers shared by the test modules (fixtures live in conftest.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

#: The checkout the tests run from (the C sources and their build folders live here).
REPO_ROOT = Path(__file__).resolve().parents[1]

#: `hilbench` as the tests start it: this interpreter, so the checkout's package.
HILBENCH = [sys.executable, "-m", "hilbench"]


def hilbench(*args: str, timeout: float = 600, cwd: Path = REPO_ROOT,
             **kwargs) -> subprocess.CompletedProcess[str]:
    """Run `hilbench ARGS...` to completion and return it (output captured as text)."""
    return subprocess.run([*HILBENCH, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, **kwargs)
