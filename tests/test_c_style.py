"""Every C part in one style: the repository's .clang-format, as `make format` applies it."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest
from support import REPO_ROOT

#: The style file's layout is what this clang-format major version makes of it (others
#: differ in details); scripts/setup.sh installs it.
MAJOR = 14


def _clang_format() -> str:
    for name in (f"clang-format-{MAJOR}", "clang-format"):
        path = shutil.which(name)
        if path is None:
            continue
        version = subprocess.run([path, "--version"], capture_output=True, text=True).stdout
        m = re.search(r"version (\d+)\.", version)
        if m and int(m.group(1)) == MAJOR:
            return path
    pytest.skip(f"clang-format {MAJOR} is not installed (scripts/setup.sh installs it)")


def test_every_c_file_is_in_the_repository_style() -> None:
    tool = _clang_format()
    files = subprocess.run(["git", "ls-files", "*.c", "*.h"], cwd=REPO_ROOT, check=True,
                           capture_output=True, text=True).stdout.split()
    assert files, "no C files found"
    done = subprocess.run([tool, "--dry-run", "-Werror", "--style=file", *files],
                          cwd=REPO_ROOT, capture_output=True, text=True)
    differing = sorted({line.split(":")[0] for line in done.stderr.splitlines()
                        if ": error:" in line})
    assert done.returncode == 0, f"not in the .clang-format style (run `make format`): {differing}"
