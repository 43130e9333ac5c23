#include "assist.h"

#include <math.h>

bool assist_params_valid(const assist_params_t *params)
{
    return isfinite(params->d_stop_m) && isfinite(params->d_max_m) && params->d_stop_m >= 0.0f &&
           params->d_max_m > params->d_stop_m;
}

float assist_wrap_deg(float theta_deg)
{
    if (!isfinite(theta_deg)) {
        return 0.0f;
    }
    float wrapped = fmodf(theta_deg, 360.0f); /* (-360, 360) */
    if (wrapped > 180.0f) {
        wrapped -= 360.0f;
    } else if (wrapped <= -180.0f) {
        wrapped += 360.0f;
    }
    return wrapped;
}

assist_quadrant_t assist_quadrant(float theta_deg)
{
    const float theta = assist_wrap_deg(theta_deg);
    if (theta >= 0.0f && theta < 90.0f) {
        return ASSIST_Q1;
    }
    if (theta >= 90.0f) {
        return ASSIST_Q2;
    }
    if (theta <= -90.0f) {
        return ASSIST_Q3;
    }
    return ASSIST_Q4;
}

float assist_transition(float d_m, const assist_params_t *params)
{
    if (isnan(d_m) || d_m <= params->d_stop_m) {
        return -1.0f;
    }
    if (d_m >= params->d_max_m) {
        return 0.0f;
    }
    const float f = (d_m - params->d_max_m) / (params->d_max_m - params->d_stop_m);
    /* Rounding can push f a hair outside [-1, 0]; the contract is that it
     * never does. */
    if (f < -1.0f) {
        return -1.0f;
    }
    return f > 0.0f ? 0.0f : f;
}

bool assist_longitudinal_applies(float v_d, float v, float theta_deg)
{
    const float theta = assist_wrap_deg(theta_deg);
    const bool ahead =
        theta > -ASSIST_LONGITUDINAL_CONE_DEG && theta < ASSIST_LONGITUDINAL_CONE_DEG;
    const bool rear = theta > 180.0f - ASSIST_LONGITUDINAL_CONE_DEG ||
                      theta < -180.0f + ASSIST_LONGITUDINAL_CONE_DEG;
    return (v_d > 0.0f && v >= 0.0f && ahead) || (v_d < 0.0f && v <= 0.0f && rear);
}

bool assist_lateral_applies(float v_d, float v, float w_d, float w, float theta_deg)
{
    const assist_quadrant_t q = assist_quadrant(theta_deg);
    const bool turning_ccw = w_d > 0.0f && w > 0.0f;
    const bool turning_cw = w_d < 0.0f && w < 0.0f;
    if (v_d > 0.0f && v > 0.0f) {
        return (turning_ccw && q == ASSIST_Q1) || (turning_cw && q == ASSIST_Q4);
    }
    if (v_d < 0.0f && v < 0.0f) {
        return (turning_ccw && q == ASSIST_Q3) || (turning_cw && q == ASSIST_Q2);
    }
    return false;
}

void assist_compute(const assist_params_t *params, const assist_input_t *in, assist_output_t *out)
{
    out->f_v = 0.0f;
    out->f_w = 0.0f;
    out->longitudinal_active = false;
    out->lateral_active = false;
    if (in->has_obstacle) {
        const float f = assist_transition(in->d_m, params);
        if (f < 0.0f && assist_longitudinal_applies(in->v_d, in->v, in->theta_deg)) {
            out->f_v = f;
            out->longitudinal_active = true;
        }
        if (f < 0.0f && assist_lateral_applies(in->v_d, in->v, in->w_d, in->w, in->theta_deg)) {
            out->f_w = f;
            out->lateral_active = true;
        }
    }
    out->v_u = out->f_v * in->v_d;
    out->w_u = out->f_w * in->w_d;
}

int16_t assist_apply_gain_raw(int16_t demand_raw, float f)
{
    if (!(f < 0.0f)) { /* also catches NaN: no gain means no correction */
        return demand_raw;
    }
    if (f <= -1.0f) {
        return 0;
    }
    /* |demand| * (1 + f) with 1 + f in (0, 1) is below |demand|; truncation
     * toward zero keeps it there and keeps the sign. */
    const float scaled = (float)demand_raw * (1.0f + f);
    int32_t cmd = (int32_t)scaled;
    if (demand_raw > 0 && cmd > demand_raw) {
        cmd = demand_raw;
    } else if (demand_raw < 0 && cmd < demand_raw) {
        cmd = demand_raw;
    }
    return (int16_t)cmd;
}

bool assist_preserves_intention_raw(int16_t demand_raw, int16_t command_raw)
{
    const int32_t d = demand_raw;
    const int32_t c = command_raw;
    const int32_t abs_d = d < 0 ? -d : d;
    const int32_t abs_c = c < 0 ? -c : c;
    return c * d >= 0 && abs_c <= abs_d;
}
