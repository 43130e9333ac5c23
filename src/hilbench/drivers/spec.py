"""Reading a driver's spec table: typed fields, defaults, and errors that name the field."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any


class DriverSpecError(ValueError):
    """A driver spec is invalid; `field` is its dotted path, e.g. ``driver.hold_min``."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def _is_number(value: object) -> bool:
    # TOML booleans arrive as Python bools, which are ints; a bool is never a valid number here.
    return isinstance(value, int | float) and not isinstance(value, bool)


class SpecReader:
    """Pulls fields out of one spec table, remembering which were read.

    Call `finish()` last: any key nobody asked for is reported as unknown, with the list of
    valid keys, so a typo never silently falls back to a default.
    """

    def __init__(self, spec: Mapping[str, Any], where: str) -> None:
        if not isinstance(spec, Mapping):
            raise DriverSpecError(where, f"must be a table (got {type(spec).__name__})")
        self.spec = spec
        self.where = where
        self.known: list[str] = ["model"]
        self.params: dict[str, Any] = {}

    def field(self, name: str) -> str:
        """The dotted path of field `name`, for error messages."""
        return f"{self.where}.{name}"

    def error(self, name: str, message: str) -> DriverSpecError:
        """An error about field `name`."""
        return DriverSpecError(self.field(name), message)

    def _take(self, name: str) -> Any:
        self.known.append(name)
        return self.spec.get(name)

    def number(
        self,
        name: str,
        default: float | None,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
        unit: str = "",
        bound_name: str = "",
    ) -> float:
        """A finite number within the given bounds; `default` None makes it required.

        `bound_name` names the other field a bound comes from, for the error message.
        """
        raw = self._take(name)
        if raw is None:
            if default is None:
                raise self.error(name, f"is required (a number{' in ' + unit if unit else ''})")
            value = float(default)
        elif not _is_number(raw) or not math.isfinite(raw):
            raise self.error(name, f"must be a finite number (got {raw!r})")
        else:
            value = float(raw)
        for bound, ok, word in (
            (gt, lambda b: value > b, ">"),
            (ge, lambda b: value >= b, ">="),
            (lt, lambda b: value < b, "<"),
            (le, lambda b: value <= b, "<="),
        ):
            if bound is not None and not ok(bound):
                limit = f"{bound_name} ({bound:g})" if bound_name else f"{bound:g}"
                raise self.error(name, f"must be {word} {limit} (got {value:g})")
        self.params[name] = value
        return value

    def choice(self, name: str, default: str, choices: Sequence[str]) -> str:
        """One of `choices`."""
        raw = self._take(name)
        value = default if raw is None else raw
        if not isinstance(value, str) or value not in choices:
            raise self.error(name, f"must be one of {', '.join(map(repr, choices))} (got {raw!r})")
        self.params[name] = value
        return value

    def flag(self, name: str, default: bool) -> bool:
        """A boolean."""
        raw = self._take(name)
        value = default if raw is None else raw
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false (got {raw!r})")
        self.params[name] = value
        return value

    def table(self, name: str) -> Mapping[str, Any]:
        """A required sub-table (kept out of `params`; the caller records what it builds)."""
        raw = self._take(name)
        if raw is None:
            raise self.error(name, "is required (a table)")
        if not isinstance(raw, Mapping):
            raise self.error(name, f"must be a table (got {type(raw).__name__})")
        return raw

    def raw_list(self, name: str) -> list[Any]:
        """A required, non-empty array (the caller validates and records its items)."""
        raw = self._take(name)
        if raw is None:
            raise self.error(name, "is required (an array)")
        if isinstance(raw, str | bytes | Mapping) or not isinstance(raw, Sequence):
            raise self.error(name, f"must be an array (got {type(raw).__name__})")
        if len(raw) == 0:
            raise self.error(name, "must not be empty")
        return list(raw)

    def waypoints(self, name: str) -> list[tuple[float, float]]:
        """A non-empty array of [x, y] points in metres (world frame)."""
        points: list[tuple[float, float]] = []
        for i, item in enumerate(self.raw_list(name)):
            ok = (
                isinstance(item, Sequence)
                and not isinstance(item, str)
                and len(item) == 2
                and all(_is_number(c) and math.isfinite(c) for c in item)
            )
            if not ok:
                raise DriverSpecError(
                    f"{self.field(name)}[{i}]", f"must be an [x, y] pair of numbers (got {item!r})"
                )
            points.append((float(item[0]), float(item[1])))
        self.params[name] = [list(p) for p in points]
        return points

    def finish(self, model: str) -> dict[str, Any]:
        """Reject unknown keys; return the parameters in force (a valid spec table)."""
        for key in self.spec:
            if key not in self.known:
                valid = ", ".join(k for k in self.known if k != "model")
                raise self.error(
                    str(key), f"unknown parameter for model {model!r} (valid: {valid})"
                )
        return {"model": model, **self.params}
