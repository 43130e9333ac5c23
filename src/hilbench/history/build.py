"""A controller build's identity: a name, the SHA-256 of its binary, its options.

Two runs are of "the same build" when their binaries hash alike and the command
template passes the same options (the reference binary with `--d-stop 0.3` is
another build). The binary's path is not part of the identity: a build copied to
another folder is still the same build.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: The record field `hilbench run` fills with the DUT binary's SHA-256 when the run starts.
DUT_SHA256_FIELD = "dut_sha256"
EXTERNAL = "external"
_CHUNK = 1 << 20


def _argv(template: str) -> list[str]:
    try:
        return shlex.split(template)
    except ValueError:
        return template.split()


def binary_path(template: str | None) -> Path | None:
    """The executable a DUT command template starts, if it can be found."""
    if not template or template == EXTERNAL:
        return None
    argv = _argv(template)
    if not argv:
        return None
    exe = argv[0]
    found = exe if os.sep in exe else shutil.which(exe)
    return Path(found) if found and Path(found).is_file() else None


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def binary_sha256(template: str | None) -> str | None:
    """The SHA-256 of the binary a template starts, or None (external, or not found)."""
    path = binary_path(template)
    return file_sha256(path) if path is not None else None


@dataclass(frozen=True)
class BuildIdentity:
    """Who ran: a readable name, the binary's hash, the options, and one fingerprint."""

    name: str
    binary_sha256: str | None
    options: str  # the template's arguments after the executable
    controller: str  # the whole template, as given
    hashed_now: bool = False  # the record had no hash: the binary was hashed when read

    @property
    def fingerprint(self) -> str:
        """Equal for runs of the same binary with the same options."""
        what = f"{self.binary_sha256 or self.controller}\0{self.options}"
        return hashlib.sha256(what.encode()).hexdigest()[:16]

    @property
    def short(self) -> str:
        return (self.binary_sha256 or "no-binary")[:12]


def default_name(template: str, digest: str | None) -> str:
    """`wheelchair-assist@1a2b3c4d5e6f --d-stop 0.3`: the binary's name, hash and options."""
    argv = _argv(template)
    if not argv or template == EXTERNAL:
        return EXTERNAL
    # "--can {can}": an option before a placeholder is wiring, not a build option.
    rest = argv[1:]
    opts = [a for i, a in enumerate(rest) if "{" not in a
            and not (a.startswith("-") and i + 1 < len(rest) and "{" in rest[i + 1])]
    base = Path(argv[0]).name + (f"@{digest[:12]}" if digest else "")
    return " ".join([base, *opts])


def identity_of(record: Mapping[str, Any], name: str | None = None) -> BuildIdentity:
    """The build that made a results.json record (hashing the binary now if it has no hash)."""
    template = str(record.get("dut") or EXTERNAL)
    digest = record.get(DUT_SHA256_FIELD)
    hashed_now = False
    if digest is None and template != EXTERNAL:
        digest = binary_sha256(template)
        hashed_now = digest is not None
    argv = _argv(template)
    options = " ".join(argv[1:]) if template != EXTERNAL else ""
    return BuildIdentity(name=name or default_name(template, digest), binary_sha256=digest,
                         options=options, controller=template, hashed_now=hashed_now)
