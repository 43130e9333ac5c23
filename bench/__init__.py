"""Hardware-in-the-loop test bench for assistive powered-wheelchair controllers."""

from pathlib import Path

__version__ = "0.1.0"

#: The repository root when running from a checkout (editable install).
REPO_ROOT = Path(__file__).resolve().parent.parent
