"""`hilbench certs DIR`: make the lab's CA and one certificate per role for split runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilbench.errors import EXIT_OK, BadInput
from hilbench.security import DEFAULT_DAYS

#: Nodes `hilbench node` can run elsewhere; each gets a certificate by default.
DEFAULT_NODES = ("plant", "driver", "world", "hardware")


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("certs", help="make the lab CA and per-node certificates")
    p.add_argument("dir", type=Path, metavar="DIR", help="where ca.pem and the pairs go")
    p.add_argument("--node", action="append", default=None, metavar="NAME",
                   help="issue hilbench-node-NAME (default: plant, driver, world, hardware)")
    p.add_argument("--observer", action="store_true",
                   help="also issue hilbench-observer (may watch a run, publishes nothing)")
    p.add_argument("--dask", action="store_true",
                   help="also issue hilbench-campaign and hilbench-dask (campaign --tls with a "
                        "Dask scheduler and workers)")
    p.add_argument("--host", action="append", default=[], metavar="NAME|IP",
                   help="subject alternative names for every certificate (optional: peers "
                        "check the role, not the host name)")
    p.add_argument("--days", type=int, default=DEFAULT_DAYS,
                   help=f"validity of the role certificates (default {DEFAULT_DAYS})")
    p.add_argument("--force", action="store_true", help="replace an existing CA in DIR")
    p.set_defaults(func=cmd_certs)


def cmd_certs(args: argparse.Namespace) -> int:
    from hilbench.security import certs

    if args.days < 1:
        raise BadInput(f"--days {args.days}: give 1 or more")
    nodes = args.node or list(DEFAULT_NODES)
    from hilbench.commands.node import NODE_NAMES

    for n in nodes:
        if n not in NODE_NAMES:
            raise BadInput(f"--node {n}: not a node `hilbench node` runs "
                           f"({', '.join(NODE_NAMES)})")
    ca_key = args.dir / certs.CA_KEY
    if ca_key.exists() and not args.force:
        authority = certs.load_authority(args.dir)
        print(f"using the CA already in {args.dir} ({certs.CA_CERT})")
    else:
        authority = certs.make_authority(args.dir)
        print(f"made a lab CA: {args.dir / certs.CA_CERT} (its key {ca_key} signs new "
              f"certificates: keep it on this machine)")
    roles = [certs.RUNNER_ROLE, *(certs.node_role(n) for n in nodes)]
    if args.observer:
        roles.append(certs.OBSERVER_ROLE)
    if args.dask:
        from hilbench.security.options import CAMPAIGN_ROLE, DASK_ROLE

        roles += [CAMPAIGN_ROLE, DASK_ROLE]
    for role in roles:
        path = certs.issue(authority, args.dir, role, hosts=args.host, days=args.days)
        print(f"{role}: {path} + {certs.key_file(args.dir, role).name} (mode 0600)")
    print("copy to each host ca.pem and the pair of the role it runs, then pass --tls DIR")
    return EXIT_OK
