"""`hilbench`: the command-line entry point.

Each subcommand is one module of `hilbench.commands` with an
`add_subparser(subparsers)` that adds its parser and sets `func`. Exit codes:
0 all passed, 1 a verdict failed, 2 bad input (`hilbench.errors`).

A start builds the parser of the command it names (`--help` and a mistyped command: the
whole parser), so a command module imports at its top only what argparse needs (the
standard library and hilbench's light modules); the function that runs the command
imports what it runs with (tests/commands/test_cli_startup.py).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hilbench.errors import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, BadInput

# Modules that contribute subcommands, in the order `--help` lists them.
_COMMANDS = ("run", "list", "init", "node", "certs", "perf", "vcan", "report", "replay",
             "campaign", "faults", "compare", "history", "board")


def _module(command: str) -> str:
    return f"hilbench.commands.{command}"


COMMAND_MODULES: tuple[str, ...] = tuple(_module(name) for name in _COMMANDS)

__all__ = ["COMMAND_MODULES", "EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_OK", "BadInput",
           "build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse would exit 2 too; keep it explicit
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def one_line(text: str) -> str:
    """`text` with newlines and other unprintable characters escaped: a user's field names
    and paths may hold any of them, and an error message stays one line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Build the `hilbench` parser from the command modules: all of them, or only
    `command`'s when it names one (what parsing that command's arguments needs)."""
    parser = _Parser(prog="hilbench", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    modules = [_module(command)] if command in _COMMANDS else COMMAND_MODULES
    for name in modules:
        importlib.import_module(name).add_subparser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run `hilbench` with `argv` and return its exit status."""
    from hilbench.interrupt import Interrupted, stop_on_signals

    argv = sys.argv[1:] if argv is None else argv
    # Only the named command's module: the others' imports (~25 ms) would delay every
    # start, a campaign's fork server and a suite's first DUT among them.
    args = build_parser(argv[0] if argv else None).parse_args(argv)
    try:
        with stop_on_signals():
            status = args.func(args)
    except BadInput as exc:
        print(f"hilbench: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Interrupted as exc:
        print(f"hilbench: stopped by {exc.name}" + (f"; {exc.detail}" if exc.detail else ""),
              file=sys.stderr)
        return exc.exit_status
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `hilbench list | head`: the reader left; nothing to report
        sys.stderr.close()
        return EXIT_OK
    return int(status or 0)


if __name__ == "__main__":
    # `python -m hilbench.cli` runs this file as __main__; the command modules import
    # hilbench.cli, a second copy whose BadInput this copy's `except` would not catch.
    from hilbench.cli import main as _main

    sys.exit(_main())
