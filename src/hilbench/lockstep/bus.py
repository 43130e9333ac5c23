"""The run's bus in lockstep: local subscribers get each sample synchronously, in put order.

Zenoh hands local samples to its own threads, so which sample a node's `Latest`
slot holds at its step, and the order the recorder sees, depend on thread
timing. In lockstep that would break determinism, so this bus calls the local
handlers inside `put()`, in subscription order. Samples still go out on the
Zenoh session when it has endpoints (outside tools can watch); remote nodes
are not supported in lockstep (they would step on their own time).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh

from hilbench.bus import RunBus


class LockstepBus(RunBus):
    """A RunBus whose local delivery is synchronous and ordered."""

    def __init__(self, session: zenoh.Session, prefix: str, publish: bool) -> None:
        super().__init__(session, prefix)
        self.publish = publish  # False: a private session nobody else can see
        self._handlers: list[tuple[zenoh.KeyExpr, Callable[[str, dict[str, Any]], None]]] = []
        self._routes: dict[str, list[Callable[[str, dict[str, Any]], None]]] = {}

    def put(self, suffix: str, payload: dict[str, Any]) -> None:
        """Deliver `payload` to every matching local handler now, then publish it."""
        handlers = self._routes.get(suffix)
        if handlers is None:
            key = zenoh.KeyExpr(self.key(suffix))
            handlers = [h for expr, h in self._handlers if expr.intersects(key)]
            self._routes[suffix] = handlers
        # The handlers share the payload object (no JSON round trip: it was most of the cost);
        # nodes build a fresh payload for every put and never touch it afterwards.
        for h in handlers:
            h(suffix, payload)
        if self.publish:
            super().put(suffix, payload)

    def subscribe(self, suffix: str, handler: Callable[[str, dict[str, Any]], None]) -> None:
        """Call `handler(key_suffix, payload)` for each sample put on this bus under `suffix`."""
        self._handlers.append((zenoh.KeyExpr(self.key(suffix)), handler))
        self._routes.clear()

    def close(self) -> None:
        self._handlers.clear()
        self._routes.clear()
        super().close()
