"""Per-DUT resource limits: names, defaults, parsing (`--dut-limit`, `[run.limits]`).

One vocabulary for the command line and campaign files. A limit is an integer >= 1,
or None (not limited). How each is enforced is in src/hilbench/containment/README.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: Values that turn a limit off.
UNLIMITED_WORDS = ("none", "off", "unlimited")
#: The largest value any limit takes (2**40 MiB, files, processes or seconds is no limit).
MAX_LIMIT = 2**40


class LimitError(ValueError):
    """A limit is unknown or out of range; str() names the limit and the fix."""


@dataclass(frozen=True)
class DutLimits:
    """Resource limits of one DUT and everything it starts.

    memory_mb: resident memory of all the DUT's processes together, watched by the bench
    (the unit is killed past it); address_space_mb: RLIMIT_AS of every process (allocations
    beyond it are refused; off by default, since sanitizer builds reserve terabytes);
    open_files: RLIMIT_NOFILE; processes: processes in the unit at once (a pids cgroup,
    RLIMIT_NPROC, or the bench's watch); cpu_s: RLIMIT_CPU of every process (SIGXCPU).
    """

    memory_mb: int | None = 2048
    address_space_mb: int | None = None
    open_files: int | None = 1024
    processes: int | None = 256
    cpu_s: int | None = 600

    def as_dict(self) -> dict[str, int | None]:
        return dataclasses.asdict(self)

    def with_changes(self, changes: Mapping[str, int | None]) -> DutLimits:
        return dataclasses.replace(self, **changes)


DEFAULT_LIMITS = DutLimits()
NAMES = tuple(f.name for f in dataclasses.fields(DutLimits))


def _names_text() -> str:
    return ", ".join(NAMES)


def check_value(name: str, value: Any) -> int | None:
    """A limit's value from a file or the command line: an integer >= 1, or 'none'."""
    if name not in NAMES:
        raise LimitError(f"unknown limit {name!r} (known: {_names_text()})")
    if isinstance(value, str):
        text = value.strip().lower()
        if text in UNLIMITED_WORDS:
            return None
        try:
            value = int(text, 10)
        except ValueError:
            raise LimitError(f"{name} must be an integer >= 1 or 'none' (got {value!r})") from None
    if isinstance(value, bool) or not isinstance(value, int | float) or (
            isinstance(value, float) and (not math.isfinite(value) or value != int(value))):
        raise LimitError(f"{name} must be an integer >= 1 or 'none' (got {value!r})")
    value = int(value)
    if not 1 <= value <= MAX_LIMIT:
        raise LimitError(f"{name} must be between 1 and {MAX_LIMIT} (got {value})")
    return value


def parse_limit_arg(text: str) -> tuple[str, int | None]:
    """`NAME=VALUE` as `--dut-limit` takes it."""
    name, sep, value = text.partition("=")
    if not sep:
        raise LimitError(f"{text!r}: give NAME=VALUE, NAME one of {_names_text()} "
                         "(e.g. memory_mb=512, processes=64, cpu_s=none)")
    name = name.strip()
    return name, check_value(name, value)


def limits_from_args(texts: list[str], base: DutLimits = DEFAULT_LIMITS) -> DutLimits:
    """The defaults with every `--dut-limit NAME=VALUE` applied, in order."""
    changes = dict(parse_limit_arg(t) for t in texts)
    return base.with_changes(changes)


def limits_from_table(table: Any) -> DutLimits:
    """A `[run.limits]` table of a campaign file; raises LimitError naming the key."""
    if not isinstance(table, Mapping):
        raise LimitError(f"must be a table such as {{memory_mb = 512}} (got {table!r})")
    return DEFAULT_LIMITS.with_changes({k: check_value(k, v) for k, v in table.items()})


def limit_args(limits: DutLimits) -> list[str]:
    """The `--dut-limit` options that reproduce `limits` (only those off the defaults)."""
    out = []
    for name in NAMES:
        value = getattr(limits, name)
        if value != getattr(DEFAULT_LIMITS, name):
            out += ["--dut-limit", f"{name}={'none' if value is None else value}"]
    return out
