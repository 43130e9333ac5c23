"""The plant: the chair's physics as an FMU (fmu/), driven through fmpy."""

from hilbench.plant.fmu import ChairModel, ChairState, default_fmu_path

__all__ = ["ChairModel", "ChairState", "default_fmu_path"]
