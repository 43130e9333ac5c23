"""The timing rules of the wire contract, in one place (docs/contracts/can.md).

The power module's rule and the reference controller's input timeouts are both
100 ms, but they are different rules: a DUT built to the contract must meet the
first whatever its own timeouts are.
"""

#: JOYSTICK_DEMAND and ODOMETRY go every 20 ms; a DUT answers each demand with a command.
FRAME_PERIOD_S = 0.020
#: No valid MOTOR_COMMAND for this long and the power module brakes to a stop.
LINK_LOSS_S = 0.100
#: CONTROLLER_STATUS goes every 100 ms; the oracles allow three periods of silence.
STATUS_PERIOD_S = 0.100
STATUS_SILENCE_S = 0.300
#: The reference controller's timeouts on its inputs (its supervisor): joystick and
#: odometry frames, and the ultrasonic board's readings.
INPUT_TIMEOUT_S = 0.100
SENSOR_TIMEOUT_S = 0.200
