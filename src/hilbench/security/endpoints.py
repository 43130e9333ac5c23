"""Which Zenoh endpoints a run may open: plaintext only on loopback, unless told otherwise."""

from __future__ import annotations

import ipaddress
from collections.abc import Iterable

PLAIN_PROTOCOLS = ("tcp", "udp", "ws", "unixsock-stream")
LOOPBACK_NAMES = ("localhost",)


def split_endpoint(endpoint: str) -> tuple[str, str]:
    """`tcp/10.0.0.1:7447#iface=eth0` -> ("tcp", "10.0.0.1")."""
    proto, _, rest = endpoint.partition("/")
    address = rest.split("#", 1)[0].split("?", 1)[0]
    if address.startswith("["):  # tcp/[::1]:7447
        host = address[1:].split("]", 1)[0]
    else:
        host = address.rsplit(":", 1)[0] if ":" in address else address
    return proto, host


def is_loopback(host: str) -> bool:
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_endpoints(listen: Iterable[str], connect: Iterable[str], *, tls: bool,
                    insecure_network: bool, listen_flag: str, connect_flag: str) -> list[str]:
    """Reasons (one line each, with the fix) why these endpoints may not be opened."""
    problems = []
    for flag, endpoints in ((listen_flag, listen), (connect_flag, connect)):
        for ep in endpoints:
            proto, host = split_endpoint(ep)
            if tls and proto != "tls":
                problems.append(f"{flag} {ep}: with --tls every endpoint must be tls/HOST:PORT "
                                f"(a {proto}/ endpoint would let peers in without a "
                                f"certificate)")
            elif not tls and proto == "tls":
                problems.append(f"{flag} {ep}: a tls/ endpoint needs --tls DIR (the lab's "
                                f"certificates, made by `hilbench certs DIR`)")
            elif (not tls and proto in PLAIN_PROTOCOLS and proto != "unixsock-stream"
                  and not is_loopback(host) and not insecure_network):
                problems.append(f"{flag} {ep}: plaintext {proto}/ on a non-loopback address "
                                f"lets anyone on the network read and inject the run's "
                                f"samples; use --tls DIR with tls/{ep.partition('/')[2]}, or "
                                f"pass --insecure-network (recorded in the results)")
    return problems
