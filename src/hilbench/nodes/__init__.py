"""The bench's nodes: each plays one part of the world around the DUT on the run's bus.

The names and defaults the command line shows live here, with no import heavier than
`hilbench.resources`, so `hilbench --help` stays quick.
"""

from hilbench.resources import REFERENCE_CONTROLLER_PATH

#: The reference controller's command template (the DUT launch contract's placeholders).
REFERENCE_DUT = (
    f"{REFERENCE_CONTROLLER_PATH}"
    " --can {can} --ultrasonic {ultrasonic} --baud {baud}"
)
#: The name `hilbench node` and `--remote-node` know the hardware side by
#: (src/hilbench/hardware_side.py).
HARDWARE = "hardware"
