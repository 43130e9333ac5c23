"""Recordings in formats other tools read: MAVLink .tlog (pymavlink, QGroundControl,
Mission Planner) and MCAP (Foxglove). The CAN candump log is written during the run."""

from hilbench.recording.mcap_export import export_mcap
from hilbench.recording.tlog import TlogWriter, export_tlog

__all__ = ["TlogWriter", "export_mcap", "export_tlog"]
