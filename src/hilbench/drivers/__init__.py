"""Driver models: who holds the joystick in a run.

Build one from a scenario's ``[driver]`` table with `make_driver`; see README.md for
each model's parameters.
"""

from hilbench.drivers.base import Driver, DriverView, Limits
from hilbench.drivers.factory import MODELS, make_driver
from hilbench.drivers.spec import DriverSpecError

__all__ = ["MODELS", "Driver", "DriverSpecError", "DriverView", "Limits", "make_driver"]
