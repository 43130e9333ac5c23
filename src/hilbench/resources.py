"""Where the bench's shipped files are: always next to the package, never in a checkout.

Source files (the DBC, built-in scenarios and campaigns) live in the package.
Built files (the chair FMU, the reference controller) are copied into
`hilbench/data/` by the build: `make` in a checkout, the wheel's build hook
otherwise (`setup.py`). A missing built file names the command that makes it.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
#: Built artifacts shipped in the wheel (filled by `make resources` or the wheel build).
DATA_DIR = PACKAGE_DIR / "data"

#: The CAN wire contract, the single source of truth for Python and the generated C.
DBC_PATH = PACKAGE_DIR / "protocol" / "wheelchair.dbc"
SCENARIOS_DIR = PACKAGE_DIR / "scenarios"
CAMPAIGNS_DIR = PACKAGE_DIR / "campaigns"
FMU_PATH = DATA_DIR / "wheelchair.fmu"
REFERENCE_CONTROLLER_PATH = DATA_DIR / "bin" / "wheelchair-assist"
#: The Foxglove layout for `hilbench run --live` (Foxglove: Layouts -> Import from file).
LIVE_LAYOUT_PATH = PACKAGE_DIR / "live" / "layout.json"

BUILD_HINT = "run `make` in the repository (or reinstall the wheel) to build it"


class MissingResource(FileNotFoundError):
    """A built file the bench needs is not next to the package."""


def require(path: Path, what: str) -> Path:
    """Return `path` if it exists, else raise MissingResource naming `what` and the fix."""
    if not path.exists():
        raise MissingResource(f"{what} not found at {path}: {BUILD_HINT}")
    return path
