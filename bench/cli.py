"""`hilbench`: the command-line entry point.

Each subcommand lives in the module that owns its idea; that module exposes
`register(subparsers)` which adds its parser and sets `func`. Exit codes
follow DESIGN 4.4: 0 all passed, 1 a verdict failed, 2 bad input.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules that contribute subcommands, in the order `--help` lists them.
_COMMAND_MODULES: tuple[str, ...] = (
    "bench.run_cli",
    "bench.node_cli",
    "bench.perf.cli",
    "bench.vcan.cli",
    "bench.report_cli",
)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """Bad user input: the message names the file, the field and the fix. Exits 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse would exit 2 too; keep it explicit
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """Build the full `hilbench` parser from the command modules."""
    parser = _Parser(prog="hilbench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run `hilbench` with `argv` and return its exit status."""
    args = build_parser().parse_args(argv)
    try:
        status = args.func(args)
    except BadInput as exc:
        print(f"hilbench: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
