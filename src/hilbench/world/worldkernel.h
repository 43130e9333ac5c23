/* The world kernels' interface (worldkernel.c); kernel.py mirrors these structs. */
#ifndef WORLDKERNEL_H
#define WORLDKERNEL_H

#include <stdint.h>

/* Longest outline hw_clearance takes (the chair is a rectangle: 4). */
#define HW_MAX_CORNERS 64
#define HW_ERR_CORNERS (-1)
#define HW_ERR_CONVEX  (-2)
#define HW_ERR_FINITE  (-3)

/* Per-obstacle row of hw_clearance's output: the signed distance (core minus radius;
 * -inf where the core overlaps the outline), the winning candidate's kind (0: an
 * obstacle vertex against outline edge SUB, 1: outline corner SUB against obstacle
 * edge INDEX), its vertex or edge INDEX, and the clamped parameter T along the edge. */
#define HW_ROW    5
#define HW_SIGNED 0
#define HW_KIND   1
#define HW_INDEX  2
#define HW_SUB    3
#define HW_T      4

/* PackedWorld's arrays, each contiguous (float64 / int64). */
struct hw_world {
    int64_t n_obst;
    const double *radius;
    int64_t nv;
    const double *vx, *vy;
    const int64_t *v_owner;
    int64_t ne;
    const double *e0x, *e0y, *e1x, *e1y, *edx, *edy, *e_inv, *e_endx, *e_endy;
    const int64_t *e_owner;
    int64_t npe; /* solid polygons' edges, grouped per polygon */
    const int64_t *poly_edges;
    const double *pe0x, *pe0y, *pe1x, *pe1y;
    int64_t nseg;
    const double *seg_x, *seg_y, *seg_dx, *seg_dy, *seg_r, *seg_inv;
    const int64_t *seg_is_circle, *seg_owner;
    int64_t ndisc;
    const double *disc_x, *disc_y, *disc_r;
    const int64_t *disc_owner;
    int64_t nside;
    const double *side_x, *side_y, *side_dx, *side_dy;
    const int64_t *side_owner;
};

/* A SonarRing: n sensors, k rays each (offsets from the bearing, n x k). */
struct hw_ring {
    int64_t n, k, circles_only;
    const double *mount_x, *mount_y, *bearing, *cos_half, *offsets;
    double min_range, max_range;
};

/* hw_contact's output: point_chair, point_obstacle, normal, then whether it is valid. */
#define HW_CONTACT    7
#define HW_CONTACT_OK 6

/* Screens every obstacle against the outline (n_corners x 2, row-major). Fills
 * rows (n_obst x HW_ROW) and overlap (n_obst), sets *best to the first least
 * signed distance; returns how many obstacles overlap, or HW_ERR_*. When none
 * overlaps, contact (HW_CONTACT) is hw_contact's for *best. */
int hw_clearance(const struct hw_world *w, const double *outline, int64_t n_corners, double *rows,
                 int8_t *overlap, int64_t *best, double *contact);

/* The chair's rectangular outline (4 x 2, row-major): front-right, front-left, rear-left,
 * rear-right, centred at (x, y), bit for bit what geometry.chair_outline gives. */
void hw_chair_outline(double x, double y, double heading, double length, double width, double *out);

/* hw_chair_outline into `outline`, then hw_clearance of it: the world node's whole
 * per-tick check in one call. */
int hw_chair_clearance(const struct hw_world *w, double x, double y, double heading, double length,
                       double width, double *outline, double *rows, int8_t *overlap, int64_t *best,
                       double *contact);

/* Obstacle k's closest pair from its row: out = point_chair, point_obstacle, normal.
 * Returns 0 when the cores touch (no direction: the caller takes the exact path). */
int hw_contact(const struct hw_world *w, const double *outline, int64_t n_corners,
               const double *rows, int64_t k, double *out);

/* Readings (clipped; inf: nothing in range) and source obstacles (-1: none). */
void hw_scan(const struct hw_world *w, const struct hw_ring *ring, double x, double y,
             double heading, double *readings, int64_t *sources);

#endif
