"""Remote nodes (`hilbench node NAME`) announce themselves with a Zenoh liveliness token;
the runner watches the tokens, so a remote node whose session is gone (killed, its host
lost) is a failing `bench_remote` verdict naming it and when, not a run quietly judged on
stale samples."""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import zenoh

from hilbench.oracles import Verdict

#: The liveliness key of remote node NAME in run prefix P: P/node/NAME/alive.
ALIVE_KEY = "node/{name}/alive"


def declare_alive(session: zenoh.Session, prefix: str, name: str) -> Any:
    """The remote side: a token that lives as long as this node's Zenoh session."""
    return session.liveliness().declare_token(f"{prefix}/{ALIVE_KEY.format(name=name)}")


class RemoteWatch:
    """The runner side: notes when a watched node's token goes away."""

    def __init__(self, session: zenoh.Session, prefix: str, names: Sequence[str],
                 clock: Any) -> None:
        self.names = list(names)
        self.clock = clock
        self.gone: dict[str, float] = {}
        self.seen: set[str] = set()
        self._lock = threading.Lock()
        self._ended = False
        self._sub = None
        if self.names:
            self._sub = session.liveliness().declare_subscriber(
                f"{prefix}/{ALIVE_KEY.format(name='*')}", self._on_sample, history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 2)[-2]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.seen.add(name)
            elif name not in self.gone and not self._ended:
                self.gone[name] = self.clock.now()

    def run_ended(self) -> None:
        """From now on nodes leave because the run is over: not a fault."""
        with self._lock:
            self._ended = True

    def verdicts(self) -> list[Verdict]:
        with self._lock:
            gone = dict(self.gone)
        return [Verdict("bench_remote", False,
                        f"BENCH_FAULT: remote node {name} left the run at t={t:.2f} s (its "
                        "Zenoh session closed: killed, or its host lost); what follows is no "
                        "evidence about the DUT", {"node": name, "t": round(t, 3)})
                for name, t in sorted(gone.items(), key=lambda kv: kv[1])]

    def close(self) -> None:
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
