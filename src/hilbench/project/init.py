"""`hilbench init DIR`: a starting layout for a controller team's own tests.

The files are templates shipped in the package (`template/`); nothing that already
exists is overwritten.
"""

from __future__ import annotations

import shutil
from pathlib import Path

TEMPLATE_DIR = Path(__file__).resolve().parent / "template"


class ProjectExists(FileExistsError):
    """The target folder already holds a file the template would write."""


def template_files() -> list[Path]:
    """The template's files, relative to its root."""
    return sorted(p.relative_to(TEMPLATE_DIR) for p in TEMPLATE_DIR.rglob("*") if p.is_file())


def write_project(target: Path) -> list[Path]:
    """Copy the template into `target` (created if needed); return the files written."""
    files = template_files()
    clashes = [str(target / f) for f in files if (target / f).exists()]
    if clashes:
        raise ProjectExists(f"{clashes[0]} already exists; choose an empty folder "
                            f"({len(clashes)} of the template's {len(files)} files are there)")
    written = []
    for rel in files:
        dest = target / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(TEMPLATE_DIR / rel, dest)  # keeps nightly.sh executable
        written.append(dest)
    return written
