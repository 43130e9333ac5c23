"""The roles of a lab's certificates and the files they are kept in, without the
cryptography that makes them: a run without `--tls` needs the names (the Zenoh access
control keys its rules on them, `hilbench.security.zenoh_tls`), not the library.
`hilbench.security.certs` makes and loads the certificates."""

from __future__ import annotations

from pathlib import Path

CA_CERT = "ca.pem"
CA_KEY = "ca.key"
ROLE_PREFIX = "hilbench-"
RUNNER_ROLE = "hilbench-runner"
#: May subscribe to a run's keys and publish nothing (dashboards, loggers).
OBSERVER_ROLE = "hilbench-observer"


def node_role(node: str) -> str:
    """The common name of the certificate a `hilbench node NAME` process presents."""
    return f"{ROLE_PREFIX}node-{node}"


def cert_file(directory: Path, role: str) -> Path:
    return directory / f"{role}.pem"


def key_file(directory: Path, role: str) -> Path:
    return directory / f"{role}.key"
