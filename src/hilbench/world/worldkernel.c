/* The world's two per-tick kernels in C: the clearance screen and the sonar scan.
 *
 * Both mirror the numpy reference in geometry.py (World.reference_*) and sonar.py
 * (SonarRing.reference_scan_with_sources) operation for operation, in the same
 * order, so the results agree to the last bit on IEEE doubles (built with
 * -ffp-contract=off: a fused multiply-add would round differently). Ties are
 * broken as numpy's argmin does: the first minimum wins (strict less-than).
 * Where the C skips work the reference does (a ray's miss, a candidate that is
 * provably no nearer), the skipped value could not have won, so nothing changes.
 * The arrays are PackedWorld's (packed.py), copied into one buffer by kernel.py.
 */
#include <math.h>
#include <stdint.h>

#include "worldkernel.h"

/* Relative margin of the ray screens: a quotient's rounding is ~1e-16. */
#define PRUNE 1e-9

/* np.clip(x, lo, hi) as numpy 2 evaluates it (keeps -0.0 and NaN). */
static double clip(double x, double lo, double hi)
{
    if (x < lo)
        return lo;
    if (x > hi)
        return hi;
    return x;
}

/* np.maximum(x, 0.0): the second operand unless the first is greater (or NaN). */
static double max0(double x)
{
    return (x > 0.0 || isnan(x)) ? x : 0.0;
}

/* The chair's outline as the clearance loops use it: corners, edges, 1/|edge|^2. */
struct outline {
    int64_t n;
    double ox[HW_MAX_CORNERS], oy[HW_MAX_CORNERS], adx[HW_MAX_CORNERS], ady[HW_MAX_CORNERS];
    double a_inv[HW_MAX_CORNERS];
    double area2; /* twice the signed area: > 0 when the corners run counter-clockwise */
};

/* Read and check the outline (at least 3 finite corners, convex); 0 or an HW_ERR_ code. */
static int outline_load(struct outline *o, const double *outline, int64_t n)
{
    if (n < 3 || n > HW_MAX_CORNERS)
        return HW_ERR_CORNERS;
    o->n = n;
    for (int64_t i = 0; i < n; i++) {
        o->ox[i] = outline[2 * i];
        o->oy[i] = outline[2 * i + 1];
        if (!isfinite(o->ox[i]) || !isfinite(o->oy[i]))
            return HW_ERR_FINITE;
    }
    double dot_a = 0.0, dot_b = 0.0;
    for (int64_t i = 0; i < n; i++) {
        const int64_t j = (i + 1) % n;
        o->adx[i] = o->ox[j] - o->ox[i];
        o->ady[i] = o->oy[j] - o->oy[i];
        dot_a += o->ox[i] * o->oy[j];
        dot_b += o->ox[j] * o->oy[i];
    }
    o->area2 = dot_a - dot_b;
    int all_left = 1, all_right = 1;
    for (int64_t i = 0; i < n; i++) {
        const int64_t j = (i + 1) % n;
        const double turn = o->adx[i] * o->ady[j] - o->ady[i] * o->adx[j];
        all_left &= turn >= -1e-12;
        all_right &= turn <= 1e-12;
        o->a_inv[i] = 1.0 / (o->adx[i] * o->adx[i] + o->ady[i] * o->ady[i]);
    }
    return all_left || all_right ? 0 : HW_ERR_CONVEX;
}

/* Obstacle vertices against the outline's edges (a vertex inside the outline: -1). */
static void vertices_against_outline(const struct hw_world *w, const struct outline *o,
                                     double *rows)
{
    const int64_t n = o->n;
    for (int64_t v = 0; v < w->nv; v++) {
        double best_d2 = INFINITY, best_t = 0.0;
        int64_t best_j = 0;
        int inside_left = 1, inside_right = 1;
        for (int64_t j = 0; j < n; j++) {
            const double rx = w->vx[v] - o->ox[j], ry = w->vy[v] - o->oy[j];
            const double t = clip((rx * o->adx[j] + ry * o->ady[j]) * o->a_inv[j], 0.0, 1.0);
            const double ex = rx - t * o->adx[j], ey = ry - t * o->ady[j];
            const double d2 = ex * ex + ey * ey;
            if (d2 < best_d2 || j == 0) {
                best_d2 = d2;
                best_t = t;
                best_j = j;
            }
            const double turn = o->adx[j] * ry - o->ady[j] * rx;
            inside_left &= turn >= 0;
            inside_right &= turn <= 0;
        }
        const int inside = o->area2 > 0 ? inside_left : inside_right;
        const double d = inside ? -1.0 : sqrt(best_d2);
        double *row = rows + HW_ROW * w->v_owner[v];
        if (d < row[HW_SIGNED] || row[HW_KIND] < 0) {
            row[HW_SIGNED] = d;
            row[HW_KIND] = 0.0;
            row[HW_INDEX] = (double)v;
            row[HW_SUB] = (double)best_j;
            row[HW_T] = best_t;
        }
    }
}

/* Outline corners against the obstacles' edges, and proper crossings (-1). */
static void corners_against_edges(const struct hw_world *w, const struct outline *o, double *rows)
{
    const int64_t n = o->n;
    for (int64_t e = 0; e < w->ne; e++) {
        const double e0x = w->e0x[e], e0y = w->e0y[e], edx = w->edx[e], edy = w->edy[e];
        double best_d2 = INFINITY, best_t = 0.0, side[HW_MAX_CORNERS];
        int64_t best_i = 0;
        for (int64_t i = 0; i < n; i++) {
            const double qx = o->ox[i] - e0x, qy = o->oy[i] - e0y;
            const double t = clip((qx * edx + qy * edy) * w->e_inv[e], 0.0, 1.0);
            const double fx = qx - t * edx, fy = qy - t * edy;
            const double d2 = fx * fx + fy * fy;
            if (d2 < best_d2 || i == 0) {
                best_d2 = d2;
                best_t = t;
                best_i = i;
            }
            side[i] = edx * qy - edy * qx;
        }
        int crossed = 0;
        for (int64_t i = 0; i < n && !crossed; i++) {
            const int64_t j = (i + 1) % n;
            const double s_start = o->adx[i] * (e0y - o->oy[i]) - o->ady[i] * (e0x - o->ox[i]);
            const double s_end =
                o->adx[i] * (w->e_endy[e] - o->oy[i]) - o->ady[i] * (w->e_endx[e] - o->ox[i]);
            crossed = (side[i] * side[j]) < 0 && (s_start * s_end) < 0;
        }
        const double d = crossed ? -1.0 : sqrt(best_d2);
        double *row = rows + HW_ROW * w->e_owner[e];
        if (d < row[HW_SIGNED]) {
            row[HW_SIGNED] = d;
            row[HW_KIND] = 1.0;
            row[HW_INDEX] = (double)e;
            row[HW_SUB] = (double)best_i;
            row[HW_T] = best_t;
        }
    }
}

/* The chair wholly inside a solid polygon crosses nothing: even-odd test of corner 0. */
static void mark_enclosing_polygons(const struct hw_world *w, const struct outline *o,
                                    int8_t *overlap)
{
    int parity = 0;
    for (int64_t p = 0; p < w->npe; p++) {
        const int64_t e = w->poly_edges[p];
        const double py = o->oy[0], y0 = w->e0y[e], y1 = y0 + w->edy[e];
        if ((y0 > py) != (y1 > py)) { /* straddles: only then can the ray cross it */
            const double x_at = w->e0x[e] + (py - y0) * w->edx[e] / w->edy[e];
            parity ^= o->ox[0] < x_at;
        }
        if (p + 1 == w->npe || w->e_owner[w->poly_edges[p + 1]] != w->e_owner[e]) {
            if (parity)
                overlap[w->e_owner[e]] = 1;
            parity = 0;
        }
    }
}

void hw_chair_outline(double x, double y, double heading, double length, double width, double *out)
{
    const double half_l = 0.5 * length, half_w = 0.5 * width;
    const double body[4][2] = {
        { half_l, -half_w }, { half_l, half_w }, { -half_l, half_w }, { -half_l, -half_w }
    };
    const double c = cos(heading), s = sin(heading);
    for (int i = 0; i < 4; i++) {
        /* body @ [[c, s], [-s, c]] + (x, y), each dot product rounded as numpy's matmul
         * (OpenBLAS) rounds it: the second product fused onto the first. */
        out[2 * i] = fma(body[i][1], -s, body[i][0] * c) + x;
        out[2 * i + 1] = fma(body[i][1], c, body[i][0] * s) + y;
    }
}

int hw_chair_clearance(const struct hw_world *w, double x, double y, double heading, double length,
                       double width, double *outline, double *rows, int8_t *overlap, int64_t *best,
                       double *contact)
{
    hw_chair_outline(x, y, heading, length, width, outline);
    return hw_clearance(w, outline, 4, rows, overlap, best, contact);
}

int hw_clearance(const struct hw_world *w, const double *outline, int64_t n_corners, double *rows,
                 int8_t *overlap, int64_t *best, double *contact)
{
    const int64_t count = w->n_obst;
    struct outline o;
    const int err = outline_load(&o, outline, n_corners);
    if (err)
        return err;

    /* Per obstacle: the least candidate and where it came from (rows: see worldkernel.h). */
    for (int64_t k = 0; k < count; k++) {
        rows[HW_ROW * k + HW_SIGNED] = INFINITY;
        rows[HW_ROW * k + HW_KIND] = -1.0;
        overlap[k] = 0;
    }
    vertices_against_outline(w, &o, rows);
    corners_against_edges(w, &o, rows);
    for (int64_t k = 0; k < count; k++)
        overlap[k] = rows[HW_ROW * k + HW_SIGNED] < 0.0;
    mark_enclosing_polygons(w, &o, overlap);
    int overlaps = 0;
    int64_t arg = 0;
    for (int64_t k = 0; k < count; k++) {
        double *row = rows + HW_ROW * k;
        row[HW_SIGNED] = row[HW_SIGNED] - w->radius[k];
        overlaps += overlap[k];
        if (overlap[k])
            row[HW_SIGNED] = -INFINITY;
        if (row[HW_SIGNED] < rows[HW_ROW * arg + HW_SIGNED])
            arg = k;
    }
    *best = arg;
    /* The common case, nothing overlapping: the nearest one's closest pair in the same call. */
    contact[HW_CONTACT_OK] = 0.0;
    if (overlaps == 0 && count > 0)
        contact[HW_CONTACT_OK] = hw_contact(w, outline, n_corners, rows, arg, contact);
    return overlaps;
}

int hw_contact(const struct hw_world *w, const double *outline, int64_t n_corners,
               const double *rows, int64_t k, double *out)
{
    const double *row = rows + HW_ROW * k;
    const int64_t idx = (int64_t)row[HW_INDEX], sub = (int64_t)row[HW_SUB];
    const double t = row[HW_T];
    double chx, chy, cox, coy;
    if (row[HW_KIND] == 0.0) {
        const int64_t j1 = (sub + 1) % n_corners;
        chx = outline[2 * sub] + t * (outline[2 * j1] - outline[2 * sub]);
        chy = outline[2 * sub + 1] + t * (outline[2 * j1 + 1] - outline[2 * sub + 1]);
        cox = w->vx[idx];
        coy = w->vy[idx];
    } else {
        chx = outline[2 * sub];
        chy = outline[2 * sub + 1];
        cox = w->e0x[idx] + t * (w->e1x[idx] - w->e0x[idx]);
        coy = w->e0y[idx] + t * (w->e1y[idx] - w->e0y[idx]);
    }
    const double gx = chx - cox, gy = chy - coy;
    const double length = hypot(gx, gy);
    if (!(length > 1e-9))
        return 0; /* cores touching: no direction from a zero gap */
    const double nx = gx / length, ny = gy / length;
    out[0] = chx;
    out[1] = chy;
    out[2] = cox + w->radius[k] * nx;
    out[3] = coy + w->radius[k] * ny;
    out[4] = nx;
    out[5] = ny;
    return 1;
}

/* First hit along one ray: distance and owning obstacle (-1: none). */
static double ray_hit(const struct hw_world *w, double ox, double oy, double ux, double uy,
                      int64_t *owner)
{
    double best = INFINITY;
    int64_t who = -1;
    for (int64_t d = 0; d < w->ndisc; d++) {
        const double wx = ox - w->disc_x[d], wy = oy - w->disc_y[d], r = w->disc_r[d];
        const double b = wx * ux + wy * uy;
        const double disc = b * b - (wx * wx + wy * wy - r * r);
        if (!(disc >= 0))
            continue; /* a miss: the reference's inf, which never beats best */
        const double t = -b - sqrt(max0(disc));
        if (t >= 0 && t < best) {
            best = t;
            who = w->disc_owner[d];
        }
    }
    for (int64_t s = 0; s < w->nside; s++) {
        const double ex = w->side_dx[s], ey = w->side_dy[s];
        const double den = ux * ey - uy * ex;
        if (fabs(den) <= 1e-15)
            continue; /* parallel: the reference's inf */
        const double wx = w->side_x[s] - ox, wy = w->side_y[s] - oy;
        const double num_t = wx * ey - wy * ex, num_lam = wx * uy - wy * ux;
        /* Division-free screen: skip only what is clearly (by PRUNE, far beyond one
         * rounding of the quotient) behind, off the side, or no nearer than best. */
        const double sign = den > 0 ? 1.0 : -1.0, mag = fabs(den);
        const double lam_s = sign * num_lam, t_s = sign * num_t;
        if (lam_s < -PRUNE * mag || lam_s > (1.0 + PRUNE) * mag || t_s < -PRUNE * mag ||
            t_s > best * mag * (1.0 + PRUNE))
            continue;
        const double t = num_t / den;
        if (!(t >= 0 && t < best))
            continue; /* behind, or no nearer than the best so far: lam cannot matter */
        const double lam = num_lam / den;
        if (lam >= 0 && lam <= 1) {
            best = t;
            who = w->side_owner[s];
        }
    }
    *owner = who;
    return best;
}

void hw_scan(const struct hw_world *w, const struct hw_ring *ring, double x, double y,
             double heading, double *readings, int64_t *sources)
{
    const double c = cos(heading), s = sin(heading);
    for (int64_t i = 0; i < ring->n; i++) {
        const double mx = ring->mount_x[i], my = ring->mount_y[i];
        const double ax = x + c * mx - s * my, ay = y + s * mx + c * my;
        const double bearing = ring->bearing[i] + heading;
        const double bx = cos(bearing), by = sin(bearing), cos_half = ring->cos_half[i];
        double best = INFINITY;
        int64_t best_j = 0;
        /* Each primitive's nearest point: a point of its core segment, minus r. */
        for (int64_t j = 0; j < w->nseg; j++) {
            const double rx = ax - w->seg_x[j], ry = ay - w->seg_y[j];
            const double dx = w->seg_dx[j], dy = w->seg_dy[j];
            const double t = clip((rx * dx + ry * dy) * w->seg_inv[j], 0.0, 1.0);
            const double cx = t * dx - rx, cy = t * dy - ry;
            const double core = sqrt(cx * cx + cy * cy);
            const double surface = core - w->seg_r[j];
            const int inside = surface <= 0.0;
            int in_cone = cx * bx + cy * by >= core * cos_half - 1e-12;
            if (ring->circles_only)
                in_cone = in_cone && w->seg_is_circle[j];
            const double point = (in_cone || inside) ? max0(surface) : INFINITY;
            if (point < best || j == 0) {
                best = point;
                best_j = j;
            }
        }
        int64_t source = isfinite(best) ? w->seg_owner[best_j] : -1;
        /* The rays: the cone's two edges (exact) or the fan (rays); the first least wins. */
        double ray_best = INFINITY;
        int64_t ray_owner = -1;
        for (int64_t r = 0; r < ring->k; r++) {
            const double angle = bearing + ring->offsets[i * ring->k + r];
            int64_t owner;
            const double hit = ray_hit(w, ax, ay, cos(angle), sin(angle), &owner);
            if (hit < ray_best || r == 0) {
                ray_best = hit;
                ray_owner = owner;
            }
        }
        if (ray_best < best) {
            best = ray_best;
            source = ray_owner;
        }
        /* An apex inside a solid polygon is inside an obstacle: the reading is 0. */
        int parity = 0;
        for (int64_t p = 0; p < w->npe; p++) {
            const double y0 = w->pe0y[p], y1 = w->pe1y[p];
            if ((y0 > ay) != (y1 > ay)) { /* straddles: only then can the ray cross it */
                const double x_at = w->pe0x[p] + (ay - y0) * (w->pe1x[p] - w->pe0x[p]) / (y1 - y0);
                parity ^= ax < x_at;
            }
            const int64_t owner = w->e_owner[w->poly_edges[p]];
            if (p + 1 == w->npe || w->e_owner[w->poly_edges[p + 1]] != owner) {
                if (parity) {
                    best = 0.0;
                    source = owner;
                    break;
                }
                parity = 0;
            }
        }
        const double reading = clip(best, ring->min_range, ring->max_range);
        if (best > ring->max_range) {
            readings[i] = INFINITY;
            sources[i] = -1;
        } else {
            readings[i] = reading;
            sources[i] = source;
        }
    }
}
