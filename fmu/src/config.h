/*
 * Chair-dynamics FMU: identity, value references, parameters and their
 * defaults. This table is the single source of truth: the FMI glue looks
 * variables up in it and the build generates modelDescription.xml from it,
 * so the C code and the XML cannot disagree. fmu/README.md gives the source
 * of every default.
 */
#ifndef CHAIR_CONFIG_H
#define CHAIR_CONFIG_H

#define MODEL_IDENTIFIER "wheelchair"
#define MODEL_NAME       "wheelchair"
#define MODEL_VERSION    "1.0.0"
/* Change the token whenever a value reference or variable meaning changes. */
#define INSTANTIATION_TOKEN "{3f6d2a4e-9b1c-4c8e-a7d5-0e2b6c1f9a01}"
#define DEFAULT_STEP_SIZE   0.01

/* Gravitational acceleration, m/s^2 (standard gravity). */
#define CHAIR_GRAVITY 9.80665

/* Causality and variability codes used by the table below. */
#define C_INDEPENDENT 0
#define C_INPUT       1
#define C_OUTPUT      2
#define C_PARAMETER   3

#define V_CONTINUOUS 0
#define V_DISCRETE   1
#define V_TUNABLE    2
#define V_FIXED      3

/* Bounds that mean "unbounded" and are left out of the XML. */
#define NO_MIN (-1e300)
#define NO_MAX (1e300)

/*
 * Real variables:
 * X(field, vr, causality, variability, start, min, max, unit, description)
 * Inputs and parameters are range-checked against [min, max] when set;
 * out-of-range or non-finite values are refused with fmi2Error.
 */
#define CHAIR_REAL_VARIABLES(X)                                                                    \
    X(time, 0, C_INDEPENDENT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "s", "Simulation time")           \
    X(x, 1, C_OUTPUT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "m",                                      \
      "Position of the chair's centre (between the drive wheels), world x")                        \
    X(y, 2, C_OUTPUT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "m",                                      \
      "Position of the chair's centre, world y")                                                   \
    X(heading, 3, C_OUTPUT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "rad",                              \
      "Heading, counter-clockwise from world x, continuous (not wrapped)")                         \
    X(v, 4, C_OUTPUT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "m/s",                                    \
      "Actual linear velocity, positive forward")                                                  \
    X(w, 5, C_OUTPUT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "rad/s",                                  \
      "Actual angular velocity, positive counter-clockwise seen from above")                       \
    X(omega_left, 6, C_OUTPUT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "rad/s",                         \
      "Left drive wheel angular speed, positive rolling forward")                                  \
    X(omega_right, 7, C_OUTPUT, V_CONTINUOUS, 0.0, NO_MIN, NO_MAX, "rad/s",                        \
      "Right drive wheel angular speed, positive rolling forward")                                 \
    X(v_cmd, 10, C_INPUT, V_CONTINUOUS, 0.0, -100.0, 100.0, "m/s",                                 \
      "Commanded linear velocity (limited onto the admissible ellipse)")                           \
    X(w_cmd, 11, C_INPUT, V_CONTINUOUS, 0.0, -100.0, 100.0, "rad/s",                               \
      "Commanded angular velocity (limited onto the admissible ellipse)")                          \
    X(slope, 12, C_INPUT, V_CONTINUOUS, 0.0, -1.5, 1.5, "rad",                                     \
      "Ground slope along the heading, positive nose up")                                          \
    X(tau_v, 20, C_PARAMETER, V_TUNABLE, 0.5, 1e-4, 100.0, "s",                                    \
      "Time constant of the linear-velocity lag, eq. (3)")                                         \
    X(tau_w, 21, C_PARAMETER, V_TUNABLE, 0.3, 1e-4, 100.0, "s",                                    \
      "Time constant of the angular-velocity lag, eq. (4)")                                        \
    X(v_max, 22, C_PARAMETER, V_TUNABLE, 0.54, 1e-3, 20.0, "m/s",                                  \
      "Semi-axis of the admissible ellipse in v (paper Fig. 9)")                                   \
    X(w_max, 23, C_PARAMETER, V_TUNABLE, 1.0, 1e-3, 20.0, "rad/s",                                 \
      "Semi-axis of the admissible ellipse in w")                                                  \
    X(wheel_base, 24, C_PARAMETER, V_TUNABLE, 0.56, 0.05, 5.0, "m",                                \
      "Distance between the drive wheels' contact points")                                         \
    X(wheel_radius, 25, C_PARAMETER, V_TUNABLE, 0.17, 0.01, 2.0, "m", "Drive wheel radius")        \
    X(motor_gain_left, 26, C_PARAMETER, V_TUNABLE, 1.0, 0.0, 2.0, "1",                             \
      "Left motor gain: achieved / commanded wheel speed (fault injection)")                       \
    X(motor_gain_right, 27, C_PARAMETER, V_TUNABLE, 1.0, 0.0, 2.0, "1",                            \
      "Right motor gain: achieved / commanded wheel speed (fault injection)")                      \
    X(h_internal, 28, C_PARAMETER, V_TUNABLE, 0.001, 1e-6, 1.0, "s",                               \
      "Longest internal substep; a communication step is split into equal substeps")               \
    X(v_stop, 29, C_PARAMETER, V_TUNABLE, 0.02, 0.0, 1.0, "m/s",                                   \
      "Speed below which the chair counts as stopped (reversal rule, holding brake)")              \
    X(w_stop, 30, C_PARAMETER, V_TUNABLE, 0.05, 0.0, 2.0, "rad/s",                                 \
      "Turn rate below which the chair counts as not turning (holding brake)")                     \
    X(gravity_leak, 31, C_PARAMETER, V_TUNABLE, 0.02, 0.0, 1.0, "1",                               \
      "Fraction of the gravity pull along the heading the speed loop does not reject")             \
    X(brake_max_slope, 32, C_PARAMETER, V_TUNABLE, 0.1745, 0.0, 1.5, "rad",                        \
      "Steepest slope the holding brake holds")                                                    \
    X(x0, 40, C_PARAMETER, V_FIXED, 0.0, NO_MIN, NO_MAX, "m", "Initial x")                         \
    X(y0, 41, C_PARAMETER, V_FIXED, 0.0, NO_MIN, NO_MAX, "m", "Initial y")                         \
    X(heading0, 42, C_PARAMETER, V_FIXED, 0.0, NO_MIN, NO_MAX, "rad", "Initial heading")

/*
 * Boolean variables: X(field, vr, causality, variability, start, description)
 */
#define CHAIR_BOOLEAN_VARIABLES(X)                                                                 \
    X(holding_brake, 50, C_PARAMETER, V_TUNABLE, 1,                                                \
      "The chair has a holding brake that engages when stopped with a released joystick")          \
    X(brake_engaged, 51, C_OUTPUT, V_DISCRETE, 0, "The holding brake is engaged")                  \
    X(reversal_braking, 52, C_OUTPUT, V_DISCRETE, 0,                                               \
      "A reversal request is being treated as a released joystick")

#endif /* CHAIR_CONFIG_H */
