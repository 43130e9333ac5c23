"""Schema tables for the bench's TOML files: one row per field, shared by loader and docs.

A loader validates a table against its rows (which keys exist, their type, their default)
and `scripts/gen_reference_docs.py` writes the reference pages in docs/reference/ from the
same rows, so the files' documentation cannot drift from what the loaders accept.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


class _Required:
    """The default of a field that must be given."""

    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a field that must be given.
REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Derived:
    """A default the loader works out from other fields; `text` says how, for the docs."""

    text: str


@dataclass(frozen=True)
class Field:
    """One field of a TOML table: its key, its type, its default, and what it means.

    `default` is REQUIRED, a `Derived` (computed by the loader), None (not set: the check
    it drives is not made) or the value itself.
    """

    key: str
    type: str
    default: Any
    meaning: str

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


def keys(fields: Sequence[Field]) -> tuple[str, ...]:
    """The keys of a table's fields, in table order."""
    return tuple(f.key for f in fields)


def by_key(fields: Sequence[Field], key: str) -> Field:
    """The field called `key`; KeyError names the known keys (a loader reading an
    undocumented key is a bug, caught by the tests)."""
    for f in fields:
        if f.key == key:
            return f
    raise KeyError(f"{key!r} is not in the schema (known: {', '.join(keys(fields))})")


def default_text(value: Any) -> str:
    """A field's default as the reference docs print it."""
    if value is REQUIRED:
        return "required"
    if isinstance(value, Derived):
        return value.text
    if value is None:
        return "not set"
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, list | tuple):
        return "`[" + ", ".join(default_text(v).strip("`") for v in value) + "]`"
    if isinstance(value, dict):
        return "`{}`" if not value else f"`{value}`"
    if isinstance(value, float):
        return f"`{value:g}`"
    return f"`{value}`"
