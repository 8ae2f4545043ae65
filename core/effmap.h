/*
 * effmap.h - efficiency maps: a grid of efficiency over (torque, speed).
 *
 * A map is a torque axis (Nm, strictly ascending) by a speed axis (rpm,
 * strictly ascending) with an efficiency in (0, 1] per grid point, or NaN
 * where the point was not measured (null in JSON). model.md section 5:
 *   - inside the grid, over a cell whose four corners are defined: bilinear;
 *   - a point in a cell with an undefined corner, or outside the grid, takes
 *     the value of the nearest defined grid point. "Nearest" is decided in
 *     grid-index units (a step along either axis counts 1), from the grid
 *     point nearest the query after clamping it into the grid; the nearest
 *     defined point of every grid point is precomputed by effmap_init, so a
 *     lookup is O(1) (docs/model.md, "Map lookup").
 * The struct is plain data with fixed-size arrays: copy it with `=`, share it
 * read-only between threads, never free it.
 */
#ifndef TW_EFFMAP_H
#define TW_EFFMAP_H

#include <math.h>
#include <stddef.h>

#include "status.h"

#define EFFMAP_MAX_AXIS 64    /* grid points per axis */
#define EFFMAP_BUCKETS 1024   /* index acceleration table per axis (max) */

typedef struct effmap_axis {
    int n;                              /* points, 2..EFFMAP_MAX_AXIS */
    double v[EFFMAP_MAX_AXIS];          /* ascending values (Nm or rpm) */
    double inv_dv[EFFMAP_MAX_AXIS];     /* 1 / (v[i+1] - v[i]) */
    double bucket_inv_w;                /* 1 / bucket width (1/Nm or 1/rpm) */
    int n_buckets;                      /* buckets used, <= EFFMAP_BUCKETS; narrow
                                           enough that most hold <= 1 grid point */
    unsigned char bucket[EFFMAP_BUCKETS]; /* largest i with v[i] <= bucket start */
} effmap_axis;

typedef struct effmap {
    effmap_axis torque;                 /* Nm */
    effmap_axis speed;                  /* rpm */
    /* efficiency, row-major by torque: eff[i * EFFMAP_MAX_AXIS + j] is at
     * (torque.v[i], speed.v[j]); NaN = undefined */
    double eff[EFFMAP_MAX_AXIS * EFFMAP_MAX_AXIS];
    /* value of the nearest defined grid point of each grid point */
    double nearest[EFFMAP_MAX_AXIS * EFFMAP_MAX_AXIS];
    int n_defined;                      /* defined grid points, >= 1 */
} effmap;

/* Build *m (OUT, caller-owned) from axes and a row-major value array of
 * n_torque * n_speed efficiencies (NaN = undefined). Validates: 2..64 points
 * per axis, strictly ascending finite axes, values NaN or in (0, 1], at least
 * one defined value. On failure *m is unspecified and err says why. */
tw_status effmap_init(effmap *m, int n_torque, const double *torque_nm, int n_speed,
                      const double *speed_rpm, const double *eff, tw_error *err);

/* Gaussian smoothing of the defined values of *m in place (normalised
 * convolution: undefined points neither contribute nor receive a value).
 * sigma in grid steps; half-width ceil(3 sigma); sigma <= 0 is a no-op.
 * Paper 000 Table 2 smooths the motor map with 0.7 and the inverter with 0.1. */
void effmap_smooth(effmap *m, double sigma_cells);

/* Efficiency at (torque_nm, speed_rpm). Pure, thread-safe, O(1). */
static inline double effmap_lookup(const effmap *m, double torque_nm, double speed_rpm);

/* Efficiency at grid point (i, j): NaN when undefined. */
static inline double effmap_at(const effmap *m, int i, int j)
{
    return m->eff[i * EFFMAP_MAX_AXIS + j];
}

/* Comparison of two maps over the grid points defined in both (paper 001,
 * eq. 17, Table 3). The maps must share axes. */
typedef struct effmap_diff {
    int cells_compared;
    double mean_abs_diff;   /* efficiency fraction */
    double std_abs_diff;
    double max_abs_diff;
} effmap_diff;

/* Compare a with b (same axes) point by point; OUT *diff. Returns TW_EINVAL
 * when the axes differ, TW_ENODATA when no point is defined in both. */
tw_status effmap_compare(const effmap *a, const effmap *b, effmap_diff *diff, tw_error *err);

/* ---- inline lookup ---------------------------------------------------- */

/* Where a query falls in the grid: cell (i, j) and the fractions within it. */
typedef struct effmap_pos {
    int i, j;      /* torque and speed cell indices */
    double ft, fs; /* fractions in [0, 1] */
    int outside;   /* 1: the query was outside the grid (or NaN) */
} effmap_pos;

/* 1 if a and b have identical axes (one effmap_locate serves both). */
int effmap_same_axes(const effmap *a, const effmap *b);

/* Index i with v[i] <= x < v[i+1] (x already clamped into [v[0], v[n-1]]),
 * never n-1, and the fraction of x between v[i] and v[i+1]. */
static inline int effmap__locate_axis(const effmap_axis *a, double x, double *frac)
{
    int b = (int)((x - a->v[0]) * a->bucket_inv_w);
    if (b >= a->n_buckets)
        b = a->n_buckets - 1;
    int i = a->bucket[b];
    i += i < a->n - 2 && a->v[i + 1] <= x; /* at most one grid point per bucket: no branch */
    while (i < a->n - 2 && a->v[i + 1] <= x) /* only for very uneven axes */
        i++;
    *frac = (x - a->v[i]) * a->inv_dv[i];
    return i;
}

/* Locate (torque_nm, speed_rpm) in m's grid, clamping outside points (and
 * NaN) to the border. OUT *p. */
static inline void effmap_locate(const effmap *m, double torque_nm, double speed_rpm,
                                 effmap_pos *p)
{
    const effmap_axis *ta = &m->torque, *sa = &m->speed;
    /* clamp without branches (NaN goes to the lower border) */
    double t = torque_nm >= ta->v[0] ? torque_nm : ta->v[0];
    t = t > ta->v[ta->n - 1] ? ta->v[ta->n - 1] : t;
    double s = speed_rpm >= sa->v[0] ? speed_rpm : sa->v[0];
    s = s > sa->v[sa->n - 1] ? sa->v[sa->n - 1] : s;
    p->outside = (t != torque_nm) | (s != speed_rpm); /* NaN compares unequal */
    p->i = effmap__locate_axis(ta, t, &p->ft);
    p->j = effmap__locate_axis(sa, s, &p->fs);
}

/* Value at a located position: bilinear inside a cell whose four corners are
 * defined; else (a hole, or a query outside the grid) the nearest defined
 * grid point of the grid point nearest the (clamped) query. */
static inline double effmap_value_at(const effmap *m, const effmap_pos *p)
{
    const double *e = &m->eff[p->i * EFFMAP_MAX_AXIS + p->j];
    double e00 = e[0], e01 = e[1], e10 = e[EFFMAP_MAX_AXIS], e11 = e[EFFMAP_MAX_AXIS + 1];
    if (!p->outside && e00 == e00 && e01 == e01 && e10 == e10 && e11 == e11) {
        double lo = e00 + (e01 - e00) * p->fs;
        double hi = e10 + (e11 - e10) * p->fs;
        return lo + (hi - lo) * p->ft;
    }
    int ni = p->i + (p->ft >= 0.5), nj = p->j + (p->fs >= 0.5);
    return m->nearest[ni * EFFMAP_MAX_AXIS + nj];
}

static inline double effmap_lookup(const effmap *m, double torque_nm, double speed_rpm)
{
    effmap_pos p;
    effmap_locate(m, torque_nm, speed_rpm, &p);
    return effmap_value_at(m, &p);
}

#endif /* TW_EFFMAP_H */
