"""`hilbench list`: the built-in scenarios and what each checks."""

from __future__ import annotations

import argparse
import sys

from hilbench.errors import EXIT_BAD_INPUT, EXIT_OK


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    """Add `hilbench list`."""
    p = subparsers.add_parser("list", help="print the built-in scenarios")
    p.set_defaults(func=cmd_list)


def cmd_list(args: argparse.Namespace) -> int:
    from hilbench.scenario import BUILTIN_DIR, ScenarioError, builtin_scenarios, load_scenario

    for path in builtin_scenarios():
        try:
            s = load_scenario(path)
            print(f"{path.relative_to(BUILTIN_DIR)}\t{s.description}")
        except ScenarioError as exc:
            print(f"{path.relative_to(BUILTIN_DIR)}\tINVALID: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    return EXIT_OK
