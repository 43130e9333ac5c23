/*
 * Chair dynamics: eqs. (3)-(4) of Teodorescu, Zhang & Carlson as first-order
 * lags from the commanded to the actual (v, w), with the power module's rules
 * around them (admissible ellipse, reversal = released joystick, holding
 * brake) and planar kinematics for the pose. fmu/README.md explains each
 * choice.
 *
 * Between mode changes the lag is integrated exactly,
 *     v(t) = v_t + (v_0 - v_t) exp(-t / tau_v),
 * so v and w do not depend on the step size. Mode changes (a reversal brake
 * reaching the stop threshold, the holding brake engaging) are located in
 * closed form inside a substep rather than at substep boundaries, for the
 * same reason.
 */
#include <math.h>

#include "model.h"

void chair_set_defaults(ChairModel *m)
{
#define SET_REAL_START(field, vr, causality, variability, start, min, max, unit, desc)             \
    m->field = (start);
    CHAIR_REAL_VARIABLES(SET_REAL_START)
#undef SET_REAL_START
#define SET_BOOL_START(field, vr, causality, variability, start, desc) m->field = (start);
    CHAIR_BOOLEAN_VARIABLES(SET_BOOL_START)
#undef SET_BOOL_START
    chair_reset_state(m, 0.0);
}

void chair_reset_state(ChairModel *m, double t0)
{
    m->time = t0;
    m->x = m->x0;
    m->y = m->y0;
    m->heading = m->heading0;
    m->v = 0.0;
    m->w = 0.0;
    chair_update_outputs(m);
}

/* The command scaled radially onto the admissible ellipse if outside it. */
static void limit_to_ellipse(const ChairModel *m, double *v_cmd, double *w_cmd)
{
    const double rv = *v_cmd / m->v_max;
    const double rw = *w_cmd / m->w_max;
    const double r2 = rv * rv + rw * rw;
    if (r2 > 1.0) {
        const double scale = 1.0 / sqrt(r2);
        *v_cmd *= scale;
        *w_cmd *= scale;
    }
}

static bool brake_can_hold(const ChairModel *m)
{
    return m->holding_brake && fabs(m->slope) <= m->brake_max_slope;
}

/*
 * Steady-state targets of the two lags for a (limited) command. The power
 * module splits the command into wheel speeds; a motor gain scales what one
 * wheel achieves, so a weak motor turns a straight command into a curve. The
 * part of the gravity pull along the heading that the speed loop does not
 * reject shifts the linear target by tau_v * acceleration (the steady state
 * of dv/dt = (u - v) / tau_v + a).
 */
static void lag_targets(const ChairModel *m, double v_cmd, double w_cmd, double *v_target,
                        double *w_target)
{
    const double half_base = 0.5 * m->wheel_base;
    const double left = m->motor_gain_left * (v_cmd - w_cmd * half_base);
    const double right = m->motor_gain_right * (v_cmd + w_cmd * half_base);
    const double gravity_accel = -m->gravity_leak * CHAIR_GRAVITY * sin(m->slope);
    *v_target = 0.5 * (left + right) + m->tau_v * gravity_accel;
    *w_target = (right - left) / m->wheel_base;
}

/* Time until s(t) = target + (s0 - target) exp(-t / tau) first equals b; INFINITY if never. */
static double time_to_reach(double s0, double target, double tau, double b)
{
    const double gap0 = s0 - target;
    if (gap0 == 0.0) {
        return s0 == b ? 0.0 : INFINITY;
    }
    const double ratio = (b - target) / gap0;
    if (!(ratio > 0.0 && ratio <= 1.0)) {
        return INFINITY;
    }
    return -tau * log(ratio);
}

/*
 * The interval [*t_in, *t_out] in which |s(t)| <= band for the exponential
 * approach above (*t_in is INFINITY if s never enters the band). The approach
 * is monotone, so the set is one interval.
 */
static void band_interval(double s0, double target, double tau, double band, double *t_in,
                          double *t_out)
{
    *t_in = fabs(s0) <= band ? 0.0 : time_to_reach(s0, target, tau, copysign(band, s0));
    if (isinf(*t_in)) {
        *t_out = -INFINITY;
        return;
    }
    *t_out =
        fabs(target) <= band ? INFINITY : time_to_reach(s0, target, tau, copysign(band, target));
}

/* sin(z) / z, accurate near 0. */
static double sinc(double z)
{
    return fabs(z) < 1e-4 ? 1.0 - z * z / 6.0 : sin(z) / z;
}

/*
 * Advance dt with fixed lag targets. v, w and the heading are exact; the
 * position uses the arc of the substep's mean v and w (exact when v and w are
 * constant, second order in dt otherwise).
 */
static void advance_segment(ChairModel *m, double dt, double v_target, double w_target)
{
    const double ev = expm1(-dt / m->tau_v); /* exp(-dt / tau_v) - 1 */
    const double ew = expm1(-dt / m->tau_w);
    const double v_gap = m->v - v_target;
    const double w_gap = m->w - w_target;
    const double distance = v_target * dt - v_gap * m->tau_v * ev;
    const double turn = w_target * dt - w_gap * m->tau_w * ew;
    const double mid_heading = m->heading + 0.5 * turn;
    const double chord = distance * sinc(0.5 * turn);
    m->x += chord * cos(mid_heading);
    m->y += chord * sin(mid_heading);
    m->heading += turn;
    m->v = v_target + v_gap * (1.0 + ev);
    m->w = w_target + w_gap * (1.0 + ew);
    m->time += dt;
}

/* Advance one substep, splitting it at mode changes. */
static void advance_substep(ChairModel *m, double dt)
{
    double remaining = dt;
    /* At most two mode changes fit in a substep (reversal ends, brake engages). */
    for (int mode_changes = 0; remaining > 0.0; mode_changes++) {
        double v_cmd = m->v_cmd;
        double w_cmd = m->w_cmd;
        limit_to_ellipse(m, &v_cmd, &w_cmd);
        const bool released = v_cmd == 0.0 && w_cmd == 0.0;
        const bool can_hold = brake_can_hold(m);

        if (released && can_hold && fabs(m->v) <= m->v_stop && fabs(m->w) <= m->w_stop) {
            m->brake_engaged = true;
            m->reversal_braking = false;
            m->v = 0.0;
            m->w = 0.0;
            m->time += remaining;
            return;
        }
        m->brake_engaged = false;
        /* Paper IV-A regions 2, 3, 6, 7: a request against the motion is a released joystick. */
        m->reversal_braking = v_cmd * m->v < 0.0 && fabs(m->v) > m->v_stop;
        if (m->reversal_braking) {
            v_cmd = 0.0;
            w_cmd = 0.0;
        }
        double v_target;
        double w_target;
        lag_targets(m, v_cmd, w_cmd, &v_target, &w_target);

        double t_event = INFINITY;
        if (mode_changes < 4) {
            if (m->reversal_braking) {
                t_event = time_to_reach(m->v, v_target, m->tau_v, copysign(m->v_stop, m->v));
            } else if (released && can_hold) {
                double v_in;
                double v_out;
                double w_in;
                double w_out;
                band_interval(m->v, v_target, m->tau_v, m->v_stop, &v_in, &v_out);
                band_interval(m->w, w_target, m->tau_w, m->w_stop, &w_in, &w_out);
                const double both_in = fmax(v_in, w_in);
                if (both_in <= fmin(v_out, w_out)) {
                    t_event = both_in;
                }
            }
        }
        if (!(t_event < remaining)) {
            advance_segment(m, remaining, v_target, w_target);
            return;
        }
        advance_segment(m, t_event, v_target, w_target);
        remaining -= t_event;
        if (m->reversal_braking) {
            /* Land exactly on the threshold so the next segment sees the reversal as over. */
            m->v = copysign(m->v_stop, m->v);
        } else {
            m->v = 0.0;
            m->w = 0.0;
        }
    }
}

void chair_advance(ChairModel *m, double h)
{
    const double t_end = m->time + h;
    double substeps = ceil(h / m->h_internal - 1e-9);
    if (substeps < 1.0) {
        substeps = 1.0;
    }
    const double dt = h / substeps;
    for (double i = 0.0; i < substeps; i += 1.0) {
        advance_substep(m, dt);
    }
    m->time = t_end; /* no drift from summing substeps */
    chair_update_outputs(m);
}

void chair_update_outputs(ChairModel *m)
{
    const double half_base = 0.5 * m->wheel_base;
    m->omega_left = (m->v - m->w * half_base) / m->wheel_radius;
    m->omega_right = (m->v + m->w * half_base) / m->wheel_radius;

    /* The flags as the next substep would see them with the current inputs. */
    double v_cmd = m->v_cmd;
    double w_cmd = m->w_cmd;
    limit_to_ellipse(m, &v_cmd, &w_cmd);
    const bool released = v_cmd == 0.0 && w_cmd == 0.0;
    m->brake_engaged =
        released && brake_can_hold(m) && fabs(m->v) <= m->v_stop && fabs(m->w) <= m->w_stop;
    m->reversal_braking = !m->brake_engaged && v_cmd * m->v < 0.0 && fabs(m->v) > m->v_stop;
}
