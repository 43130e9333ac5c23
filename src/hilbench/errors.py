"""Exit codes and the bad-input error shared by every `hilbench` command (DESIGN 4.4)."""

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """Bad user input: the message names the file, the field and the fix. Exits 2."""
