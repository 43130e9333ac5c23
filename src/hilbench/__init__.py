"""Hardware-in-the-loop test bench for assistive powered-wheelchair controllers."""

__version__ = "0.1.0"
