"""`with` for the bench's resources: leaving the block shuts the resource down."""

from __future__ import annotations

from types import TracebackType
from typing import Self


class ShutsDownOnExit:
    """`with obj:` gives `obj` and calls `obj.shutdown()` on the way out, as python-can's
    buses do; subclasses make `shutdown` safe to call more than once."""

    def shutdown(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.shutdown()
