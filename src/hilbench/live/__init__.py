"""Watching a run live in Foxglove: a WebSocket server fed from the run's samples
(`hilbench run --live`, `hilbench replay --live`; src/hilbench/live/README.md)."""
