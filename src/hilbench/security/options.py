"""`--tls DIR` and `--insecure-network`, shared by `run`, `node` and `campaign`.

Building the parser imports nothing heavy: the TLS identities (Zenoh, cryptography) are
imported by the checks that use them, when a command runs.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hilbench.errors import BadInput
from hilbench.security.endpoints import check_endpoints


def add_network_security(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tls", type=Path, default=None, metavar="DIR",
                        help="mutual TLS with the lab's certificates in DIR (`hilbench certs "
                             "DIR`); endpoints are then tls/HOST:PORT")
    parser.add_argument("--insecure-network", action="store_true",
                        help="allow plaintext endpoints on non-loopback addresses (anyone on "
                             "that network can read and inject samples); recorded in results")


def check_network(args: argparse.Namespace, listen: Iterable[str], connect: Iterable[str],
                  role: str, listen_flag: str, connect_flag: str) -> None:
    """Exit 2 (BadInput) on endpoints that would open the run to the network unprotected."""
    problems = check_endpoints(list(listen), list(connect), tls=args.tls is not None,
                               insecure_network=args.insecure_network,
                               listen_flag=listen_flag, connect_flag=connect_flag)
    if args.tls is not None:
        from hilbench.security.zenoh_tls import TlsIdentity

        missing = TlsIdentity(args.tls, role).missing()
        if missing:
            problems.append(f"--tls {args.tls}: {', '.join(p.name for p in missing)} missing "
                            f"(make them with `hilbench certs {args.tls}`; this process "
                            f"presents the {role} certificate)")
    if problems:
        raise BadInput("; ".join(problems))


def network_record(args: argparse.Namespace, listen: Iterable[str],
                   connect: Iterable[str]) -> dict[str, Any]:
    """What results.json keeps of how the run's bus was exposed."""
    return {"tls": args.tls is not None, "insecure_network": bool(args.insecure_network),
            "listen": list(listen), "connect": list(connect)}


#: The role `hilbench campaign --tls` presents to a Dask scheduler.
CAMPAIGN_ROLE = "hilbench-campaign"
#: The role of a Dask scheduler and its workers (`dask scheduler --tls-cert ...`).
DASK_ROLE = "hilbench-dask"


def check_scheduler(args: argparse.Namespace, address: str) -> None:
    """A Dask scheduler address: its tasks are pickles, so plaintext stays on loopback."""
    proto, _, rest = address.partition("://")
    host = rest.rsplit(":", 1)[0].strip("[]") if rest else ""
    from hilbench.security.endpoints import is_loopback

    if args.tls is not None:
        from hilbench.security.zenoh_tls import TlsIdentity

        if proto != "tls":
            raise BadInput(f"--scheduler {address}: with --tls the scheduler is "
                           f"tls://HOST:PORT (start it with `dask scheduler --tls-ca-file "
                           f"ca.pem --tls-cert {DASK_ROLE}.pem --tls-key {DASK_ROLE}.key`)")
        missing = TlsIdentity(args.tls, CAMPAIGN_ROLE).missing()
        if missing:
            raise BadInput(f"--tls {args.tls}: {', '.join(p.name for p in missing)} missing "
                           f"(make them with `hilbench certs {args.tls} --dask`)")
    elif proto == "tls":
        raise BadInput(f"--scheduler {address}: a tls:// scheduler needs --tls DIR")
    elif not is_loopback(host) and not args.insecure_network:
        raise BadInput(f"--scheduler {address}: a plaintext Dask scheduler off loopback runs "
                       f"whatever anyone on the network sends it; use --tls DIR with "
                       f"tls://{rest}, or pass --insecure-network")


def dask_security(tls: Path | None):  # -> distributed.Security | None
    """The client side of Dask's mutual TLS with the lab's certificates."""
    if tls is None:
        return None
    from distributed import Security

    from hilbench.security.zenoh_tls import TlsIdentity

    ident = TlsIdentity(tls, CAMPAIGN_ROLE)
    return Security(tls_ca_file=str(ident.ca), tls_client_cert=str(ident.cert),
                    tls_client_key=str(ident.key), require_encryption=True)
