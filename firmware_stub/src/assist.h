/* The paper's rule-based assistive control (Teodorescu, Zhang, Carlson):
 * Algorithm 1 (longitudinal), Algorithm 2 (lateral) and the transition
 * function f of Fig. 5. Pure functions on floats, no heap, no I/O, so the
 * same file builds for the Linux DUT, the C tests, the fuzzers and an
 * ATmega2560.
 *
 * Conventions (docs/design.md#reference-controller): v > 0 forward, w > 0
 * counter-clockwise seen from above, theta counter-clockwise from forward in
 * (-180, 180] degrees, quadrants Q1 [0, 90), Q2 [90, 180], Q3 (-180, -90],
 * Q4 (-90, 0). */
#ifndef WHEELCHAIR_ASSIST_H
#define WHEELCHAIR_ASSIST_H

#include <stdbool.h>
#include <stdint.h>

/* Default d_stop, metres from the sensor face. The paper calls its Fig. 5
 * value "rather too conservative"; 0.5 m covers the stopping distance of a
 * chair at 0.54 m/s with a ~0.5 s velocity lag (v0 * tau ~ 0.27 m) plus one
 * 50 ms sensor scan and one 20 ms command period, with margin left. */
#define ASSIST_DEFAULT_D_STOP_M 0.5f
/* Default d_max: the ultrasonic ring's visibility limit (docs/contracts/ultrasonic-mavlink.md). */
#define ASSIST_DEFAULT_D_MAX_M 2.8f

/* Half-width of the "ahead" and "rear" cones of Algorithm 1, degrees. */
#define ASSIST_LONGITUDINAL_CONE_DEG 22.5f

typedef struct {
    float d_stop_m; /* f = -1 at and below this distance */
    float d_max_m;  /* f = 0 at and beyond this distance; must exceed d_stop_m */
} assist_params_t;

typedef struct {
    float v_d;         /* user's demanded linear velocity, m/s */
    float w_d;         /* user's demanded angular velocity, rad/s */
    float v;           /* measured linear velocity, m/s */
    float w;           /* measured angular velocity, rad/s */
    bool has_obstacle; /* false: nothing in range, no assistance */
    float d_m;         /* distance to the nearest obstacle, m */
    float theta_deg;   /* its bearing, degrees, any range (wrapped internally) */
} assist_input_t;

typedef struct {
    float f_v;                /* gain applied to v_d: v_u = f_v * v_d (0 when Algorithm 1 is off) */
    float f_w;                /* gain applied to w_d: w_u = f_w * w_d (0 when Algorithm 2 is off) */
    float v_u;                /* longitudinal correction, m/s */
    float w_u;                /* lateral correction, rad/s */
    bool longitudinal_active; /* Algorithm 1's condition holds and f < 0 */
    bool lateral_active;      /* Algorithm 2's condition holds and f < 0 */
} assist_output_t;

/* Quadrant of a bearing (docs/design.md#reference-controller): 1..4. */
typedef enum { ASSIST_Q1 = 1, ASSIST_Q2 = 2, ASSIST_Q3 = 3, ASSIST_Q4 = 4 } assist_quadrant_t;

/* True when d_stop >= 0, d_max > d_stop and both are finite. */
bool assist_params_valid(const assist_params_t *params);

/* Wraps any finite angle in degrees into (-180, 180]. */
float assist_wrap_deg(float theta_deg);

/* Quadrant of a bearing (wrapped first). */
assist_quadrant_t assist_quadrant(float theta_deg);

/* Transition function f(d) of Fig. 5: -1 for d <= d_stop, linear to 0 at
 * d_max, 0 beyond. Not-a-number distances count as "at the bumper" (-1). */
float assist_transition(float d_m, const assist_params_t *params);

/* Algorithm 1's enabling condition: region 4 with the obstacle ahead or
 * region 5 with it behind. */
bool assist_longitudinal_applies(float v_d, float v, float theta_deg);

/* Algorithm 2's enabling condition (doApplyLateralControl). */
bool assist_lateral_applies(float v_d, float v, float w_d, float w, float theta_deg);

/* Algorithms 1 and 2 together: fills out with gains and corrections. */
void assist_compute(const assist_params_t *params, const assist_input_t *in, assist_output_t *out);

/* Applies a gain f in [-1, 0] to a raw wire value (int16 x0.001): returns
 * raw + f * raw rounded toward zero, so the result never exceeds the
 * demand in magnitude and never flips its sign (condition 7 survives the
 * quantisation). A gain outside [-1, 0] is clamped into it. */
int16_t assist_apply_gain_raw(int16_t demand_raw, float f);

/* Condition (7) on one axis: (d + u) d >= 0 and |d + u| <= |d|, with the
 * command given as cmd = d + u. Works on raw wire values. */
bool assist_preserves_intention_raw(int16_t demand_raw, int16_t command_raw);

#endif
