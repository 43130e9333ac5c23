"""Watching a run live in Foxglove: a WebSocket server fed from the run's samples
(`hilbench run --live`, `hilbench replay --live`; src/hilbench/live/README.md).

The default port lives here, without imports, so `hilbench --help` stays quick.
"""

#: The port `--live` serves on when given none.
DEFAULT_PORT = 8765
