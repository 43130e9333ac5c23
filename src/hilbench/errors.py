"""Exit codes and the bad-input error shared by every `hilbench` command.

See docs/design.md#exit-codes.
"""

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """Bad user input: the message names the file, the field and the fix. Exits 2."""
