"""Recordings in formats other tools read: MAVLink .tlog (pymavlink, QGroundControl,
Mission Planner) and MCAP (Foxglove). The CAN candump log is written during the run."""

from bench.recording.mcap_export import export_mcap
from bench.recording.tlog import TlogWriter, export_tlog

__all__ = ["TlogWriter", "export_mcap", "export_tlog"]
