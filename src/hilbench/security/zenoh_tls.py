"""Zenoh mutual TLS and access control for a run's bus.

With `--tls DIR` every endpoint is `tls/HOST:PORT`; each peer presents its role's
certificate (`hilbench.security.certs`) and trusts only the lab CA. Access control is
default-deny and keyed on the remote certificate's common name, scoped to the one run id:

* the runner (`hilbench-runner`) accepts from `hilbench-node-NAME` only the keys that node
  publishes, and subscriptions under the run's prefix; from `hilbench-observer` only
  subscriptions; from anyone else nothing;
* a node accepts samples only from the runner and only under its own run's prefix, so a
  peer of another run, or of the wrong role, cannot feed it.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from hilbench.hardware_side import HARDWARE, PUBLISHED_KEYS
from hilbench.security.roles import (
    CA_CERT,
    OBSERVER_ROLE,
    RUNNER_ROLE,
    cert_file,
    key_file,
    node_role,
)

#: What each remote-capable node publishes (suffixes under `hil/<run_id>/`); the runner's
#: access control lets a node's certificate publish these and nothing else.
NODE_KEYS: Mapping[str, tuple[str, ...]] = {
    "plant": ("plant/state",),
    "driver": ("driver/demand",),
    "world": ("world/contact",),
    HARDWARE: PUBLISHED_KEYS,  # the DUT's side: its commands, sonar, CAN frames, report
}


def ready_key(node: str) -> str:
    return f"node/{node}/ready"


@dataclass(frozen=True)
class TlsIdentity:
    """Where one peer's certificate, key and the lab CA live."""

    directory: Path
    role: str

    @property
    def ca(self) -> Path:
        return self.directory / CA_CERT

    @property
    def cert(self) -> Path:
        return cert_file(self.directory, self.role)

    @property
    def key(self) -> Path:
        return key_file(self.directory, self.role)

    def missing(self) -> list[Path]:
        return [p for p in (self.ca, self.cert, self.key) if not p.is_file()]


def apply_tls(conf: zenoh.Config, ident: TlsIdentity) -> None:
    """Mutual TLS with the lab CA: both sides present a certificate and check the other's."""
    tls = {
        "root_ca_certificate": str(ident.ca),
        "listen_private_key": str(ident.key),
        "listen_certificate": str(ident.cert),
        "connect_private_key": str(ident.key),
        "connect_certificate": str(ident.cert),
        "enable_mtls": True,
        # The role, not the host name, is what is checked (the access control below, by
        # common name); lab hosts are often reached by bare addresses.
        "verify_name_on_connect": False,
        "close_link_on_expiration": True,
    }
    for k, v in tls.items():
        conf.insert_json5(f"transport/link/tls/{k}", json.dumps(v))


def _rule(rid: str, flow: str, messages: Iterable[str], keys: Iterable[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": list(messages),
            "key_exprs": list(keys)}


def runner_acl(run_id: str, nodes: Iterable[str]) -> dict[str, Any]:
    """The runner's access control for run `run_id` with these remote nodes."""
    prefix = f"hil/{run_id}"
    rules = [_rule("out", "egress", ["put", "declare_subscriber"], [f"{prefix}/**"]),
             _rule("subscribe", "ingress", ["declare_subscriber"], [f"{prefix}/**"])]
    subjects = [{"id": "observer", "cert_common_names": [OBSERVER_ROLE]}]
    policies = [{"id": "observer", "rules": ["out", "subscribe"], "subjects": ["observer"]}]
    for node in sorted(set(nodes)):
        keys = [f"{prefix}/{k}" for k in (*NODE_KEYS.get(node, ()), ready_key(node))]
        rules.append(_rule(f"publish-{node}", "ingress", ["put"], keys))
        subjects.append({"id": f"node-{node}", "cert_common_names": [node_role(node)]})
        policies.append({"id": f"node-{node}", "subjects": [f"node-{node}"],
                         "rules": ["out", "subscribe", f"publish-{node}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def node_acl(run_id: str, node: str) -> dict[str, Any]:
    """A node's access control: it talks to the runner of run `run_id` and to no one else."""
    prefix = f"hil/{run_id}"
    own = [f"{prefix}/{k}" for k in (*NODE_KEYS.get(node, ()), ready_key(node))]
    rules = [_rule("publish-own", "egress", ["put"], own),
             _rule("subscribe-out", "egress", ["declare_subscriber"], [f"{prefix}/**"]),
             _rule("from-runner", "ingress", ["put", "declare_subscriber"], [f"{prefix}/**"])]
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": "runner", "cert_common_names": [RUNNER_ROLE]}],
            "policies": [{"id": "runner", "subjects": ["runner"],
                          "rules": ["publish-own", "subscribe-out", "from-runner"]}]}


def apply_acl(conf: zenoh.Config, acl: Mapping[str, Any]) -> None:
    conf.insert_json5("access_control", json.dumps(acl))


def session_config(listen: Iterable[str], connect: Iterable[str], tls_dir: Path | None,
                   role: str, acl: Mapping[str, Any] | None,
                   mode: str = "peer") -> zenoh.Config:
    """The run's Zenoh config (`hilbench.bus.zenoh_config`), with mTLS and access control
    when `tls_dir` is given."""
    from hilbench.bus import zenoh_config

    conf = zenoh_config(listen, connect, mode=mode)
    if tls_dir is not None:
        apply_tls(conf, TlsIdentity(tls_dir, role))
        if acl is not None:
            apply_acl(conf, acl)
    return conf


def runner_session_config(listen: Iterable[str], connect: Iterable[str],
                          tls_dir: Path | None, run_id: str,
                          remote_nodes: Iterable[str]) -> zenoh.Config:
    """The runner's session: open to exactly its remote nodes under `--tls`."""
    return session_config(listen, connect, tls_dir, RUNNER_ROLE,
                          runner_acl(run_id, remote_nodes))


def node_session_config(listen: Iterable[str], connect: Iterable[str],
                        tls_dir: Path | None, run_id: str, node: str,
                        wait_s: float = 60.0) -> zenoh.Config:
    """A `hilbench node NAME` session: hears only its run's runner under `--tls`.

    A node that only connects is a Zenoh client of the runner's peer, which then routes
    between the nodes (one remote node reads another's keys: the driver and the world read
    the plant's state); peers would not forward for each other.
    """
    mode = "client" if connect and not listen else "peer"
    conf = session_config(listen, connect, tls_dir, node_role(node), node_acl(run_id, node),
                          mode=mode)
    if mode == "client":
        # A client gives up at once if the runner is not listening yet; a node may well be
        # started first, so it keeps trying for as long as it waits for the run.
        conf.insert_json5("connect/timeout_ms", json.dumps({"client": int(wait_s * 1000)}))
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 200, "period_max_ms": 1000, "period_increase_factor": 2}))
    return conf
