/*
 * drivemap.c - on-road electric-drive efficiency maps (paper 001; see
 * drivemap.h and docs/drivemap.md for the rules and their reasons).
 */
#include "drivemap.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "sim.h"

#define RPM_TO_RAD_S (M_PI / 30.0)
#define SIM_ETA_MIN 0.05 /* the simulator's clamp, model.md 3.7 */
#define SIM_ETA_MAX 0.99
#define AXIS_EPS 1e-9            /* relative slack when rounding a maximum up to a step */
#define CORR_MIN_VAR (0.1 * 0.1) /* step^2: spread below which an axis is not fitted */
#define CORR_MAX_R2 0.81         /* |corr(x, y)| above 0.9: fit the wider axis only */

#define IDX(i, j) ((i) * EFFMAP_MAX_AXIS + (j))

/* ---- options ----------------------------------------------------------- */

void drivemap_options_default(drivemap_options *o)
{
    memset(o, 0, sizeof *o);
    o->torque_step_nm = 5.0;
    o->speed_step_rpm = 250.0;
    o->torque_max_nm = 0.0;
    o->speed_max_rpm = 0.0;
    o->min_samples = 5;
    o->well_covered_samples = 20;
    o->outlier_k = 3.0;
    o->max_accel_mps2 = 0.0;
    o->settle_s = 5.0;
    o->min_power_w = 50.0;
    o->estimator = DRIVEMAP_RATIO;
    o->centroid_correction = 0;
    o->regen = 1;
}

tw_status drivemap_options_validate(const drivemap_options *o, tw_error *err)
{
    if (!(o->torque_step_nm > 0.0) || !isfinite(o->torque_step_nm))
        return tw_error_set(err, TW_EINVAL, 0, "torque_step_nm", "torque step must be > 0 Nm");
    if (!(o->speed_step_rpm > 0.0) || !isfinite(o->speed_step_rpm))
        return tw_error_set(err, TW_EINVAL, 0, "speed_step_rpm", "speed step must be > 0 rpm");
    if (!(o->torque_max_nm >= 0.0) || !isfinite(o->torque_max_nm))
        return tw_error_set(err, TW_EINVAL, 0, "torque_max_nm",
                            "torque maximum must be >= 0 Nm (0 = from the data)");
    if (!(o->speed_max_rpm >= 0.0) || !isfinite(o->speed_max_rpm))
        return tw_error_set(err, TW_EINVAL, 0, "speed_max_rpm",
                            "speed maximum must be >= 0 rpm (0 = from the data)");
    if (o->min_samples < 1 || o->min_samples > 1000000)
        return tw_error_set(err, TW_EINVAL, 0, "min_samples", "min_samples must be 1..1000000");
    if (o->well_covered_samples < o->min_samples || o->well_covered_samples > 1000000)
        return tw_error_set(err, TW_EINVAL, 0, "well_covered_samples",
                            "well_covered_samples must be min_samples..1000000");
    if (!(o->outlier_k > 0.0) || !isfinite(o->outlier_k))
        return tw_error_set(err, TW_EINVAL, 0, "outlier_k", "outlier_k must be > 0");
    if (!(o->max_accel_mps2 >= 0.0) || !isfinite(o->max_accel_mps2))
        return tw_error_set(err, TW_EINVAL, 0, "max_accel_mps2",
                            "max_accel_mps2 must be >= 0 m/s^2 (0 = keep all)");
    if (!(o->settle_s >= 0.0) || !isfinite(o->settle_s))
        return tw_error_set(err, TW_EINVAL, 0, "settle_s", "settle_s must be >= 0 s (0 = keep all)");
    if (!(o->min_power_w >= 0.0) || !isfinite(o->min_power_w))
        return tw_error_set(err, TW_EINVAL, 0, "min_power_w", "min_power_w must be >= 0 W");
    if (o->estimator != DRIVEMAP_RATIO && o->estimator != DRIVEMAP_MEAN)
        return tw_error_set(err, TW_EINVAL, 0, "estimator", "unknown cell estimator");
    return TW_OK;
}

/* ---- steps 1 and 3 ----------------------------------------------------- */

int drivemap_quantize(double x, double step)
{
    double q = floor(x / step + 0.5);
    if (!(q >= 0.0))
        return -1; /* negative or NaN: off the grid */
    return q < (double)INT_MAX ? (int)q : INT_MAX;
}

/* qsort order of doubles, ascending. */
static int cmp_double(const void *pa, const void *pb)
{
    double a = *(const double *)pa, b = *(const double *)pb;
    return (a > b) - (a < b);
}

/* Median of sorted[0..n), n >= 1. */
static double median_sorted(const double *sorted, size_t n)
{
    return n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
}

/* The step 3 band of n >= 1 values: [lo, hi] (OUT). scratch (n values,
 * caller-owned) is overwritten. With n < 3 the band is everything. */
static double robust_band(const double *x, size_t n, double k, double *scratch, double *lo,
                          double *hi)
{
    memcpy(scratch, x, n * sizeof *x);
    qsort(scratch, n, sizeof *scratch, cmp_double);
    double med = median_sorted(scratch, n);
    if (n < 3) {
        *lo = -INFINITY;
        *hi = INFINITY;
        return med;
    }
    for (size_t i = 0; i < n; i++)
        scratch[i] = fabs(x[i] - med);
    qsort(scratch, n, sizeof *scratch, cmp_double);
    double scale = DRIVEMAP_MAD_SCALE * median_sorted(scratch, n);
    if (scale < DRIVEMAP_MAD_FLOOR)
        scale = DRIVEMAP_MAD_FLOOR;
    *lo = med - k * scale;
    *hi = med + k * scale;
    return med;
}

size_t drivemap_robust_keep(double *x, size_t n, double k, double *median)
{
    if (n == 0) {
        *median = NAN;
        return 0;
    }
    double *scratch = malloc(n * sizeof *scratch);
    double lo = -INFINITY, hi = INFINITY;
    if (!scratch) { /* cannot rank: keep everything */
        *median = NAN;
        return n;
    }
    *median = robust_band(x, n, k, scratch, &lo, &hi);
    /* stable partition: kept values first */
    size_t kept = 0, dropped = 0;
    for (size_t i = 0; i < n; i++) {
        if (x[i] >= lo && x[i] <= hi)
            x[kept++] = x[i];
        else
            scratch[dropped++] = x[i];
    }
    memcpy(x + kept, scratch, dropped * sizeof *x);
    free(scratch);
    return kept;
}

/* ---- steps 1-5 --------------------------------------------------------- */

/* Axis 0, step, ... up to max rounded up to a step (at least 2 points).
 * OUT axis values and *n. */
static tw_status make_axis(double max, double step, double *v, int *n, const char *what,
                           tw_error *err)
{
    double steps = ceil(max / step - AXIS_EPS);
    if (steps < 1.0)
        steps = 1.0;
    if (steps + 1.0 > EFFMAP_MAX_AXIS)
        return tw_error_set(err, TW_ERANGE, 0, what,
                            "the %s axis 0..%g needs %.0f points with a step of %g; at most %d "
                            "are allowed: use a larger step or set a maximum",
                            what, max, steps + 1.0, step, EFFMAP_MAX_AXIS);
    *n = (int)steps + 1;
    for (int i = 0; i < *n; i++)
        v[i] = step * i;
    return TW_OK;
}

/* Value of one cell from its kept points (by index idx[0..m)) per the
 * estimator, referred to the grid point (t0 Nm, s0 rpm) by a weighted local
 * linear fit when asked. OUT *value, *mean, *std. */
static void cell_value(const drivemap_point *pts, const size_t *idx, size_t m, double t0,
                       double s0, const drivemap_options *o, double *value, double *mean,
                       double *std)
{
    const int ratio = o->estimator == DRIVEMAP_RATIO;
    double sum_eta = 0.0, sum_out = 0.0, sum_in = 0.0;
    for (size_t q = 0; q < m; q++) {
        const drivemap_point *p = &pts[idx[q]];
        sum_eta += p->p_out_w / p->p_in_w;
        sum_out += p->p_out_w;
        sum_in += p->p_in_w;
    }
    *mean = sum_eta / (double)m;
    double ss = 0.0;
    for (size_t q = 0; q < m; q++) {
        double d = pts[idx[q]].p_out_w / pts[idx[q]].p_in_w - *mean;
        ss += d * d;
    }
    *std = m >= 2 ? sqrt(ss / (double)(m - 1)) : NAN;
    double e_bar = ratio ? sum_out / sum_in : *mean;
    *value = e_bar;
    if (!o->centroid_correction || m < 3)
        return;
    /* weighted least squares eta = a + b x + c y, x, y the offsets from the
     * grid point in steps; weights p_in (ratio) or 1 (mean); a is the value
     * at the grid point */
    double w_sum = 0.0, x_bar = 0.0, y_bar = 0.0;
    for (size_t q = 0; q < m; q++) {
        const drivemap_point *p = &pts[idx[q]];
        double w = ratio ? p->p_in_w : 1.0;
        w_sum += w;
        x_bar += w * (p->torque_nm - t0) / o->torque_step_nm;
        y_bar += w * (p->speed_rpm - s0) / o->speed_step_rpm;
    }
    x_bar /= w_sum;
    y_bar /= w_sum;
    double sxx = 0.0, syy = 0.0, sxy = 0.0, sxe = 0.0, sye = 0.0;
    for (size_t q = 0; q < m; q++) {
        const drivemap_point *p = &pts[idx[q]];
        double w = ratio ? p->p_in_w : 1.0;
        double x = (p->torque_nm - t0) / o->torque_step_nm - x_bar;
        double y = (p->speed_rpm - s0) / o->speed_step_rpm - y_bar;
        double e = p->p_out_w / p->p_in_w - e_bar;
        sxx += w * x * x;
        syy += w * y * y;
        sxy += w * x * y;
        sxe += w * x * e;
        sye += w * y * e;
    }
    int fit_x = sxx / w_sum >= CORR_MIN_VAR, fit_y = syy / w_sum >= CORR_MIN_VAR;
    if (fit_x && fit_y && sxy * sxy > CORR_MAX_R2 * sxx * syy) {
        fit_x = sxx >= syy;
        fit_y = !fit_x;
    }
    double b = 0.0, c = 0.0;
    if (fit_x && fit_y) {
        double det = sxx * syy - sxy * sxy;
        b = (syy * sxe - sxy * sye) / det;
        c = (sxx * sye - sxy * sxe) / det;
    } else if (fit_x) {
        b = sxe / sxx;
    } else if (fit_y) {
        c = sye / syy;
    }
    double a = e_bar - b * x_bar - c * y_bar;
    if (a > DRIVEMAP_ETA_MIN && a <= 1.0)
        *value = a;
}

tw_status drivemap_build(const drivemap_point *pts, size_t n, const drivemap_options *o,
                         drivemap_grid *g, tw_error *err)
{
    tw_status st = drivemap_options_validate(o, err);
    if (st)
        return st;
    double t_max = o->torque_max_nm, s_max = o->speed_max_rpm;
    if (n == 0 && (t_max <= 0.0 || s_max <= 0.0))
        return tw_error_set(err, TW_ENODATA, 0, NULL, "no operating point to build a map from");
    if (t_max <= 0.0 || s_max <= 0.0) {
        double tm = 0.0, sm = 0.0;
        for (size_t k = 0; k < n; k++) {
            if (pts[k].torque_nm > tm)
                tm = pts[k].torque_nm;
            if (pts[k].speed_rpm > sm)
                sm = pts[k].speed_rpm;
        }
        if (t_max <= 0.0)
            t_max = tm;
        if (s_max <= 0.0)
            s_max = sm;
    }
    memset(g, 0, sizeof *g);
    st = make_axis(t_max, o->torque_step_nm, g->torque_nm, &g->n_torque, "torque", err);
    if (st)
        return st;
    st = make_axis(s_max, o->speed_step_rpm, g->speed_rpm, &g->n_speed, "speed", err);
    if (st)
        return st;
    for (int c = 0; c < DRIVEMAP_MAX_CELLS; c++)
        g->eff[c] = g->cell_eta[c] = g->mean_eta[c] = g->std_eta[c] = NAN;

    size_t *start = calloc(DRIVEMAP_MAX_CELLS + 1, sizeof *start);
    size_t *fill = calloc(DRIVEMAP_MAX_CELLS, sizeof *fill);
    size_t *order = malloc((n ? n : 1) * sizeof *order);
    int *cell = malloc((n ? n : 1) * sizeof *cell);
    double *eta = malloc((n ? n : 1) * sizeof *eta);
    double *scratch = malloc((n ? n : 1) * sizeof *scratch);
    if (!start || !fill || !order || !cell || !eta || !scratch) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory for %zu points", n);
        goto out_free;
    }
    /* step 1: each point to its nearest grid point (counting sort by cell) */
    for (size_t k = 0; k < n; k++) {
        int i = drivemap_quantize(pts[k].torque_nm, o->torque_step_nm);
        int j = drivemap_quantize(pts[k].speed_rpm, o->speed_step_rpm);
        int ok = i >= 0 && i < g->n_torque && j >= 0 && j < g->n_speed &&
                 pts[k].p_in_w > 0.0 && pts[k].p_out_w > 0.0;
        cell[k] = ok ? IDX(i, j) : -1;
        if (ok)
            start[cell[k] + 1]++;
    }
    for (int c = 0; c < DRIVEMAP_MAX_CELLS; c++)
        start[c + 1] += start[c];
    for (size_t k = 0; k < n; k++)
        if (cell[k] >= 0)
            order[start[cell[k]] + fill[cell[k]]++] = k;
    g->n_points = start[DRIVEMAP_MAX_CELLS];

    /* steps 2-3 per grid point: outliers out, then the cell's value */
    for (int i = 0; i < g->n_torque; i++) {
        for (int j = 0; j < g->n_speed; j++) {
            const int c = IDX(i, j);
            size_t *idx = order + start[c];
            size_t m = start[c + 1] - start[c];
            if (m == 0)
                continue;
            for (size_t q = 0; q < m; q++)
                eta[q] = pts[idx[q]].p_out_w / pts[idx[q]].p_in_w;
            double lo, hi;
            robust_band(eta, m, o->outlier_k, scratch, &lo, &hi);
            size_t kept = 0;
            for (size_t q = 0; q < m; q++)
                if (eta[q] >= lo && eta[q] <= hi)
                    idx[kept++] = idx[q];
            g->samples[c] = (int)kept;
            g->outliers[c] = (int)(m - kept);
            g->n_outliers += m - kept;
            if (kept == 0)
                continue;
            cell_value(pts, idx, kept, g->torque_nm[i], g->speed_rpm[j], o, &g->cell_eta[c],
                       &g->mean_eta[c], &g->std_eta[c]);
            if (g->samples[c] < o->min_samples)
                continue;
            if (!(g->cell_eta[c] > DRIVEMAP_ETA_MIN && g->cell_eta[c] <= 1.0)) {
                g->n_rejected++; /* left to steps 4-5 */
                continue;
            }
            g->source[c] = DRIVEMAP_ESTIMATED;
            g->eff[c] = g->cell_eta[c];
            if (g->samples[c] >= o->well_covered_samples)
                g->n_well_covered++;
        }
    }
    /* steps 4-5 */
    st = drivemap_fill(g, err);
out_free:
    free(start);
    free(fill);
    free(order);
    free(cell);
    free(eta);
    free(scratch);
    return st;
}

/* Linear interpolation of the value at x between (x0, e0) and (x1, e1). */
static double lerp(double x0, double e0, double x1, double e1, double x)
{
    return e0 + (e1 - e0) * (x - x0) / (x1 - x0);
}

tw_status drivemap_fill(drivemap_grid *g, tw_error *err)
{
    const int nt = g->n_torque, ns = g->n_speed;
    g->n_estimated = g->n_interpolated = g->n_border = 0;
    for (int i = 0; i < nt; i++)
        for (int j = 0; j < ns; j++) {
            int c = IDX(i, j);
            if (g->source[c] == DRIVEMAP_ESTIMATED && g->eff[c] == g->eff[c]) {
                g->n_estimated++;
            } else {
                g->source[c] = DRIVEMAP_UNDEFINED;
                g->eff[c] = NAN;
            }
        }
    if (g->n_estimated == 0)
        return tw_error_set(err, TW_ENODATA, 0, NULL,
                            "no grid point has enough samples to be estimated");
    /* step 4a: along speed, between estimated points of a torque row */
    for (int i = 0; i < nt; i++) {
        int prev = -1;
        for (int j = 0; j < ns; j++) {
            if (g->source[IDX(i, j)] != DRIVEMAP_ESTIMATED)
                continue;
            if (prev >= 0)
                for (int q = prev + 1; q < j; q++) {
                    g->eff[IDX(i, q)] = lerp(g->speed_rpm[prev], g->eff[IDX(i, prev)],
                                             g->speed_rpm[j], g->eff[IDX(i, j)], g->speed_rpm[q]);
                    g->source[IDX(i, q)] = DRIVEMAP_INTERPOLATED;
                    g->n_interpolated++;
                }
            prev = j;
        }
    }
    /* step 4b: along torque, between points defined so far in a speed column */
    for (int j = 0; j < ns; j++) {
        int prev = -1;
        for (int i = 0; i < nt; i++) {
            if (g->source[IDX(i, j)] == DRIVEMAP_UNDEFINED)
                continue;
            if (prev >= 0)
                for (int q = prev + 1; q < i; q++) {
                    g->eff[IDX(q, j)] = lerp(g->torque_nm[prev], g->eff[IDX(prev, j)],
                                             g->torque_nm[i], g->eff[IDX(i, j)], g->torque_nm[q]);
                    g->source[IDX(q, j)] = DRIVEMAP_INTERPOLATED;
                    g->n_interpolated++;
                }
            prev = i;
        }
    }
    /* step 5: the nearest defined point (index units; ties lower torque,
     * then lower speed). Sources are read from before this step only. */
    unsigned char defined[DRIVEMAP_MAX_CELLS];
    for (int c = 0; c < DRIVEMAP_MAX_CELLS; c++)
        defined[c] = g->source[c] != DRIVEMAP_UNDEFINED;
    for (int i = 0; i < nt; i++)
        for (int j = 0; j < ns; j++) {
            if (defined[IDX(i, j)])
                continue;
            long best = -1;
            double value = NAN;
            for (int k = 0; k < nt; k++)
                for (int l = 0; l < ns; l++) {
                    if (!defined[IDX(k, l)])
                        continue;
                    long d = (long)(k - i) * (k - i) + (long)(l - j) * (l - j);
                    if (best < 0 || d < best) {
                        best = d;
                        value = g->eff[IDX(k, l)];
                    }
                }
            g->eff[IDX(i, j)] = value;
            g->source[IDX(i, j)] = DRIVEMAP_BORDER;
            g->n_border++;
        }
    return TW_OK;
}

tw_status drivemap_grid_to_effmap(const drivemap_grid *g, effmap *m, tw_error *err)
{
    double e[DRIVEMAP_MAX_CELLS];
    for (int i = 0; i < g->n_torque; i++)
        for (int j = 0; j < g->n_speed; j++) {
            double x = g->eff[IDX(i, j)];
            e[i * g->n_speed + j] = x == x && x > 1.0 ? 1.0 : x;
        }
    return effmap_init(m, g->n_torque, g->torque_nm, g->n_speed, g->speed_rpm, e, err);
}

/* ---- samples from trips ------------------------------------------------- */

double drivemap_drive_input_w(const vehicle *veh, double p_meas_w, double voltage_v)
{
    /* the simulator's battery side: P_meas = P0 + R (P0 / V)^2 + delta_aux,
     * P0 = P_drive + P_aux; invert for P0 (the stable root) */
    const vehicle_effects *fx = &veh->effects;
    double p = p_meas_w - fx->aux_power_delta_w;
    double p0 = p;
    if (fx->dc_resistance_ohm != 0.0) {
        double vb = voltage_v > 0.0 ? voltage_v : veh->nominal_voltage_v;
        double k = fx->dc_resistance_ohm / (vb * vb); /* 1/W */
        double disc = 1.0 + 4.0 * k * p;
        if (disc > 0.0)
            p0 = 2.0 * p / (1.0 + sqrt(disc));
    }
    return p0 - veh->aux_power_w;
}

void drivemap_extract(const vehicle *veh, const drivemap_trip *trip, const drivemap_options *o,
                      drivemap_point *traction, size_t *n_traction, drivemap_point *regen,
                      size_t *n_regen, drivemap_counts *counts)
{
    const pipeline_result *r = trip->res;
    const trip_channels *ch = &r->ch;
    counts->trips++;
    if (!ch->has_p_meas) {
        counts->trips_without_power++;
        return;
    }
    const double t_lim = o->torque_max_nm > 0.0 ? o->torque_max_nm + 0.5 * o->torque_step_nm
                                                : INFINITY;
    const double s_lim = o->speed_max_rpm > 0.0 ? o->speed_max_rpm + 0.5 * o->speed_step_rpm
                                                : INFINITY;
    /* rest: v < DRIVEMAP_REST_MPS, or the first sample of a segment */
    double last_rest_s = -INFINITY;
    for (size_t k = 0; k < ch->n; k++) {
        counts->seconds++;
        const double t_s = ch->time_s[k];
        if (ch->speed_mps[k] < DRIVEMAP_REST_MPS || (ch->seg_start && ch->seg_start[k]))
            last_rest_s = t_s;
        const double rpm = r->motor_rpm[k], tau = r->motor_torque_nm[k], f = r->f_total_n[k];
        if (!(rpm > 0.0))
            continue; /* the motor is not turning */
        const int is_traction = f > 0.0 && tau > 0.0;
        const int is_regen = f < 0.0 && tau < 0.0;
        if (!is_traction && !(is_regen && o->regen && regen))
            continue;
        if (is_traction)
            counts->traction++;
        else
            counts->regen++;
        const double p_m = tau * rpm * RPM_TO_RAD_S; /* W, shaft */
        if (is_regen && r->brake_power_w[k] > 0.0) {
            counts->regen_limited++;
            continue;
        }
        if (t_s - last_rest_s <= o->settle_s) {
            counts->near_rest++;
            continue;
        }
        if (o->max_accel_mps2 > 0.0 && fabs(r->accel_mps2[k]) > o->max_accel_mps2) {
            counts->transient++;
            continue;
        }
        if (fabs(p_m) < o->min_power_w) {
            counts->low_power++;
            continue;
        }
        if (fabs(tau) > t_lim || rpm > s_lim) {
            counts->out_of_range++;
            continue;
        }
        const double v = ch->has_voltage ? ch->voltage_v[k] : NAN;
        const double p_in = drivemap_drive_input_w(veh, ch->p_meas_w[k], v); /* W, battery side */
        drivemap_point pt = {.torque_nm = fabs(tau), .speed_rpm = rpm};
        if (is_traction) {
            pt.p_out_w = p_m;
            pt.p_in_w = p_in;
        } else {
            pt.p_out_w = -p_in;
            pt.p_in_w = -p_m;
        }
        const double eta = pt.p_out_w / pt.p_in_w;
        if (!(pt.p_in_w > 0.0) || !(eta > 0.0 && eta <= DRIVEMAP_SAMPLE_ETA_MAX)) {
            counts->implausible++;
            continue;
        }
        if (is_traction) {
            traction[(*n_traction)++] = pt;
            counts->used_traction++;
        } else {
            regen[(*n_regen)++] = pt;
            counts->used_regen++;
        }
    }
}

/* ---- comparison -------------------------------------------------------- */

void drivemap_diff_of(const double *abs_diff, size_t n, drivemap_diff *d)
{
    d->cells = (int)n;
    if (n == 0) {
        d->mean_abs_diff = d->std_abs_diff = d->max_abs_diff = NAN;
        return;
    }
    double sum = 0.0, max = 0.0;
    for (size_t k = 0; k < n; k++) {
        sum += abs_diff[k];
        if (abs_diff[k] > max)
            max = abs_diff[k];
    }
    double mean = sum / (double)n, ss = 0.0;
    for (size_t k = 0; k < n; k++)
        ss += (abs_diff[k] - mean) * (abs_diff[k] - mean);
    d->mean_abs_diff = mean;
    d->std_abs_diff = sqrt(ss / (double)n);
    d->max_abs_diff = max;
}

/* Class of a grid point with m kept samples: 0 well covered, 1 sparse,
 * 2 filled. */
static int coverage_class(int m, const drivemap_options *o)
{
    return m >= o->well_covered_samples ? 0 : m >= o->min_samples ? 1 : 2;
}

/* The statistics of c from its signed_diff and a per-point sample count
 * (classes of drivemap_comparison). Two passes, no arrays: mean and max,
 * then the population std. */
static void summarize(drivemap_comparison *c, int nt, int ns, const int *samples,
                      const drivemap_options *o)
{
    drivemap_diff *cls[3] = {&c->well_covered, &c->sparse, &c->filled};
    double sum[4] = {0}, max[4] = {0}, ss[4] = {0};
    int cnt[4] = {0};
    for (int pass = 0; pass < 2; pass++)
        for (int i = 0; i < nt; i++)
            for (int j = 0; j < ns; j++) {
                double d = c->signed_diff[IDX(i, j)];
                if (d != d)
                    continue;
                d = fabs(d);
                int k[2] = {3, coverage_class(samples[IDX(i, j)], o)};
                for (int q = 0; q < 2; q++) {
                    if (pass == 0) {
                        sum[k[q]] += d;
                        cnt[k[q]]++;
                        if (d > max[k[q]])
                            max[k[q]] = d;
                    } else {
                        double e = d - sum[k[q]] / cnt[k[q]];
                        ss[k[q]] += e * e;
                    }
                }
            }
    for (int q = 0; q < 4; q++) {
        drivemap_diff *d = q == 3 ? &c->all : cls[q];
        d->cells = cnt[q];
        d->mean_abs_diff = cnt[q] ? sum[q] / cnt[q] : NAN;
        d->std_abs_diff = cnt[q] ? sqrt(ss[q] / cnt[q]) : NAN;
        d->max_abs_diff = cnt[q] ? max[q] : NAN;
    }
}

void drivemap_compare_values(const drivemap_grid *est, const double *ref, const drivemap_options *o,
                             drivemap_comparison *c)
{
    /* point by point, so ref may be c->signed_diff itself */
    for (int k = 0; k < DRIVEMAP_MAX_CELLS; k++) {
        int i = k / EFFMAP_MAX_AXIS, j = k % EFFMAP_MAX_AXIS;
        double d = NAN;
        if (i < est->n_torque && j < est->n_speed && est->torque_nm[i] > 0.0 &&
            est->speed_rpm[j] > 0.0) { /* eta = 0/0 on the zero row and column */
            double e = est->eff[k], r = ref[k];
            if (e == e && r == r)
                d = e - r;
        }
        c->signed_diff[k] = d;
    }
    int samples[DRIVEMAP_MAX_CELLS]; /* classes: a point not estimated is "filled" */
    for (int k = 0; k < DRIVEMAP_MAX_CELLS; k++)
        samples[k] = est->source[k] == DRIVEMAP_ESTIMATED ? est->samples[k] : 0;
    summarize(c, est->n_torque, est->n_speed, samples, o);
}

/* The simulator's efficiency clamp [0.05, 0.99] (model.md 3.7). */
static double clamp_eta(double x)
{
    return x < SIM_ETA_MIN ? SIM_ETA_MIN : x > SIM_ETA_MAX ? SIM_ETA_MAX : x;
}

double drivemap_vehicle_eta(const vehicle *veh, double torque_nm, double speed_rpm, int regen)
{
    double t = fabs(torque_nm), em, ei;
    if (veh->has_drive_map) {
        em = clamp_eta(veh->motor_map_scale * effmap_lookup(&veh->drive_map, t, speed_rpm));
        ei = 1.0;
    } else {
        em = clamp_eta(veh->motor_map_scale * effmap_lookup(&veh->motor_map, t, speed_rpm));
        ei = clamp_eta(veh->inverter_map_scale * effmap_lookup(&veh->inverter_map, t, speed_rpm));
    }
    /* model.md 3.8 with P_m < 0: P_inv,out = P_m (2 - 1/eta_m), and
     * P_bat - P_aux = P_inv,out (2 - 1/eta_inv) */
    return regen ? (2.0 - 1.0 / em) * (2.0 - 1.0 / ei) : em * ei;
}

void drivemap_compare_vehicle(const drivemap_grid *est, const vehicle *veh, int regen,
                              const drivemap_options *o, drivemap_comparison *c)
{
    for (int k = 0; k < DRIVEMAP_MAX_CELLS; k++)
        c->signed_diff[k] = NAN;
    for (int i = 0; i < est->n_torque; i++)
        for (int j = 0; j < est->n_speed; j++)
            c->signed_diff[IDX(i, j)] =
                drivemap_vehicle_eta(veh, est->torque_nm[i], est->speed_rpm[j], regen);
    drivemap_compare_values(est, c->signed_diff, o, c); /* ref may alias c->signed_diff */
}

tw_status drivemap_compare_grids(const drivemap_grid *a, const drivemap_grid *b,
                                 const drivemap_options *o, drivemap_comparison *c,
                                 tw_error *err)
{
    if (a->n_torque != b->n_torque || a->n_speed != b->n_speed ||
        memcmp(a->torque_nm, b->torque_nm, (size_t)a->n_torque * sizeof(double)) != 0 ||
        memcmp(a->speed_rpm, b->speed_rpm, (size_t)a->n_speed * sizeof(double)) != 0)
        return tw_error_set(err, TW_EINVAL, 0, NULL,
                            "the two maps have different grids (set torque_max_nm and "
                            "speed_max_rpm to build them on one grid)");
    int samples[DRIVEMAP_MAX_CELLS];
    for (int k = 0; k < DRIVEMAP_MAX_CELLS; k++) {
        c->signed_diff[k] = NAN;
        samples[k] = 0;
    }
    for (int i = 0; i < a->n_torque; i++)
        for (int j = 0; j < a->n_speed; j++) {
            int k = IDX(i, j);
            if (!(a->torque_nm[i] > 0.0) || !(a->speed_rpm[j] > 0.0) ||
                a->source[k] != DRIVEMAP_ESTIMATED || b->source[k] != DRIVEMAP_ESTIMATED)
                continue;
            c->signed_diff[k] = a->eff[k] - b->eff[k];
            samples[k] = a->samples[k] < b->samples[k] ? a->samples[k] : b->samples[k];
        }
    summarize(c, a->n_torque, a->n_speed, samples, o);
    return TW_OK;
}

/* ---- validation -------------------------------------------------------- */

tw_status drivemap_validate(const vehicle *veh, const drivemap_trip *trips, size_t n,
                            drivemap_validation *v, drivemap_trip_check *per_trip,
                            tw_error *err)
{
    memset(v, 0, sizeof *v);
    v->current_error_pct = v->energy_error_pct = v->mean_abs_trip_energy_error_pct = NAN;
    size_t cap = 0;
    for (size_t t = 0; t < n; t++)
        if (trips[t].res->ch.n > cap)
            cap = trips[t].res->ch.n;
    double *p = malloc((cap ? cap : 1) * sizeof *p);
    if (!p)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory for %zu samples", cap);
    tw_status st = TW_OK;
    double di_sum = 0.0, i_sum = 0.0, e_sim = 0.0, e_meas = 0.0, abs_trip = 0.0;
    for (size_t t = 0; t < n; t++) {
        const trip_channels *ch = &trips[t].res->ch;
        drivemap_trip_check *tc = per_trip ? &per_trip[t] : NULL;
        if (tc)
            tc->energy_error_pct = tc->current_error_pct = tc->meas_wh = tc->sim_wh = NAN;
        if (!ch->has_p_meas || ch->n == 0)
            continue;
        sim_input in = {
            .n = ch->n,
            .dt_s = ch->dt_s,
            .speed_mps = ch->speed_mps,
            .slope_rad = ch->slope_rad,
            .voltage_v = ch->has_voltage ? ch->voltage_v : NULL,
            .seg_start = ch->seg_start,
            .payload_kg = isnan(trips[t].payload_kg) ? veh->payload_kg : trips[t].payload_kg,
        };
        sim_output so = {.p_bat_w = p};
        st = sim_run(veh, &in, &so, err);
        if (st)
            goto out_free;
        double di = 0.0, im = 0.0, es = 0.0, em = 0.0;
        for (size_t k = 0; k < ch->n; k++) {
            if (!isfinite(ch->p_meas_w[k]))
                continue; /* a second without a measurement */
            double vb = ch->has_voltage && ch->voltage_v[k] > 0.0 ? ch->voltage_v[k]
                                                                 : veh->nominal_voltage_v;
            di += fabs(p[k] - ch->p_meas_w[k]) / vb;
            im += fabs(ch->p_meas_w[k]) / vb;
            es += p[k] * ch->dt_s;
            em += ch->p_meas_w[k] * ch->dt_s;
        }
        double trip_err = (es - em) / em * 100.0;
        if (tc) {
            tc->energy_error_pct = trip_err;
            tc->current_error_pct = im > 0.0 ? di / im * 100.0 : NAN;
            tc->meas_wh = em / 3600.0;
            tc->sim_wh = es / 3600.0;
        }
        di_sum += di;
        i_sum += im;
        e_sim += es;
        e_meas += em;
        abs_trip += fabs(trip_err);
        v->trips++;
        v->samples += ch->n;
    }
    if (v->trips > 0) {
        v->current_error_pct = i_sum > 0.0 ? di_sum / i_sum * 100.0 : NAN;
        v->energy_error_pct = (e_sim - e_meas) / e_meas * 100.0;
        v->mean_abs_trip_energy_error_pct = abs_trip / (double)v->trips;
    }
out_free:
    free(p);
    return st;
}

/* ---- the whole estimate ------------------------------------------------- */

void drivemap_result_free(drivemap_result *r)
{
    if (!r)
        return;
    free(r->holdout_checks);
    free(r->holdout_checks_current);
    free(r);
}

/* The profile fields an applied drive map changes (out->drive_map set). */
static void apply_fields(const vehicle *veh, vehicle *out)
{
    out->has_drive_map = 1;
    out->motor_map_scale = 1.0;
    out->version = veh->version + 1;
}

tw_status drivemap_apply(const vehicle *veh, const drivemap_result *r, vehicle *out,
                         tw_error *err)
{
    *out = *veh;
    tw_status st = drivemap_grid_to_effmap(&r->traction, &out->drive_map, err);
    if (st)
        return st;
    apply_fields(veh, out);
    return TW_OK;
}

tw_status drivemap_apply_json(const vehicle *veh, const cJSON *result, vehicle *out,
                              tw_error *err)
{
    const cJSON *map = cJSON_IsObject(result) ? cJSON_GetObjectItemCaseSensitive(result, "map")
                                              : NULL;
    if (!cJSON_IsObject(map))
        return tw_error_set(err, TW_EINVAL, 0, "map", "the drive-map result has no \"map\"");
    *out = *veh;
    tw_status st = effmap_from_json(&out->drive_map, map, "map", err);
    if (st)
        return st;
    apply_fields(veh, out);
    return TW_OK;
}

tw_status drivemap_estimate(const vehicle *veh, const drivemap_trip *fit, size_t n_fit,
                            const drivemap_trip *holdout, size_t n_holdout,
                            const drivemap_options *o, drivemap_result **out, tw_error *err)
{
    tw_status st = drivemap_options_validate(o, err);
    if (st)
        return st;
    if (n_fit == 0 || n_fit > DRIVEMAP_MAX_TRIPS || n_holdout > DRIVEMAP_MAX_TRIPS)
        return tw_error_set(err, TW_EINVAL, 0, "trips",
                            "an estimate needs 1..%d fitting trips and at most %d held-out",
                            DRIVEMAP_MAX_TRIPS, DRIVEMAP_MAX_TRIPS);
    size_t total = 0;
    for (size_t t = 0; t < n_fit; t++)
        total += fit[t].res->ch.n;
    drivemap_point *tr = malloc((total ? total : 1) * sizeof *tr);
    drivemap_point *rg = o->regen ? malloc((total ? total : 1) * sizeof *rg) : NULL;
    drivemap_result *r = calloc(1, sizeof *r);
    vehicle *est_veh = malloc(sizeof *est_veh);
    if (!tr || (o->regen && !rg) || !r || !est_veh) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory for %zu samples", total);
        goto out_free;
    }
    r->options = *o;
    r->n_holdout = n_holdout;
    r->holdout_checks = calloc(n_holdout ? n_holdout : 1, sizeof *r->holdout_checks);
    r->holdout_checks_current = calloc(n_holdout ? n_holdout : 1, sizeof *r->holdout_checks);
    if (!r->holdout_checks || !r->holdout_checks_current) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory");
        goto out_free;
    }
    size_t n_tr = 0, n_rg = 0;
    for (size_t t = 0; t < n_fit; t++)
        drivemap_extract(veh, &fit[t], o, tr, &n_tr, rg, &n_rg, &r->counts);
    if (n_tr == 0) {
        st = tw_error_set(err, TW_ENODATA, 0, NULL,
                          "no usable traction sample: the trips need measured battery power "
                          "(voltage and current) while driving (%zu of %zu trips had it)",
                          r->counts.trips - r->counts.trips_without_power, r->counts.trips);
        goto out_free;
    }
    st = drivemap_build(tr, n_tr, o, &r->traction, err);
    if (st)
        goto out_free;
    r->reference_is_drive_map = veh->has_drive_map;
    drivemap_compare_vehicle(&r->traction, veh, 0, o, &r->comparison);
    if (o->regen && n_rg > 0) {
        tw_error regen_err;
        r->has_regen = drivemap_build(rg, n_rg, o, &r->regen, &regen_err) == TW_OK;
        if (r->has_regen)
            drivemap_compare_vehicle(&r->regen, veh, 1, o, &r->regen_comparison);
    }
    st = drivemap_apply(veh, r, est_veh, err);
    if (st)
        goto out_free;
    st = drivemap_validate(est_veh, fit, n_fit, &r->fit_validation, NULL, err);
    if (st)
        goto out_free;
    st = drivemap_validate(est_veh, holdout, n_holdout, &r->validation, r->holdout_checks, err);
    if (st)
        goto out_free;
    st = drivemap_validate(veh, holdout, n_holdout, &r->validation_current,
                           r->holdout_checks_current, err);
    if (st)
        goto out_free;
    *out = r;
    r = NULL;
out_free:
    drivemap_result_free(r);
    free(est_veh);
    free(tr);
    free(rg);
    return st;
}

/* ---- JSON --------------------------------------------------------------- */

/* A number, or null when not finite. Returns the item or NULL on failure. */
static cJSON *add_num(cJSON *o, const char *key, double x)
{
    return isfinite(x) ? cJSON_AddNumberToObject(o, key, x) : cJSON_AddNullToObject(o, key);
}

/* JSON name of a drivemap_source (static storage). */
static const char *source_name(unsigned char s)
{
    switch (s) {
    case DRIVEMAP_ESTIMATED:
        return "estimated";
    case DRIVEMAP_INTERPOLATED:
        return "interpolated";
    case DRIVEMAP_BORDER:
        return "border";
    default:
        return "undefined";
    }
}

/* o[key] = one row per torque value of a per-grid-point quantity: doubles d
 * (null when NaN), else ints n, else source names s. -1 on failure. */
static int add_rows(cJSON *o, const char *key, const drivemap_grid *g, const double *d,
                    const int *n, const unsigned char *s)
{
    cJSON *rows = cJSON_AddArrayToObject(o, key);
    if (!rows)
        return -1;
    for (int i = 0; i < g->n_torque; i++) {
        cJSON *row = cJSON_CreateArray();
        if (!row || !cJSON_AddItemToArray(rows, row)) {
            cJSON_Delete(row);
            return -1;
        }
        for (int j = 0; j < g->n_speed; j++) {
            int c = IDX(i, j);
            cJSON *it = d   ? (isfinite(d[c]) ? cJSON_CreateNumber(d[c]) : cJSON_CreateNull())
                        : n ? cJSON_CreateNumber(n[c])
                            : cJSON_CreateString(source_name(s[c]));
            if (!it || !cJSON_AddItemToArray(row, it)) {
                cJSON_Delete(it);
                return -1;
            }
        }
    }
    return 0;
}

/* Add key: [v[0], ..., v[n-1]] to o; -1 on allocation failure. */
static int add_axis(cJSON *o, const char *key, const double *v, int n)
{
    cJSON *a = cJSON_AddArrayToObject(o, key);
    if (!a)
        return -1;
    for (int i = 0; i < n; i++) {
        cJSON *x = cJSON_CreateNumber(v[i]);
        if (!x || !cJSON_AddItemToArray(a, x)) {
            cJSON_Delete(x);
            return -1;
        }
    }
    return 0;
}

tw_status drivemap_grid_to_json(const drivemap_grid *g, cJSON **out)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return TW_ENOMEM;
    if (add_axis(o, "torque_nm", g->torque_nm, g->n_torque) ||
        add_axis(o, "speed_rpm", g->speed_rpm, g->n_speed) ||
        add_rows(o, "efficiency", g, g->eff, NULL, NULL) ||
        add_rows(o, "samples", g, NULL, g->samples, NULL) ||
        add_rows(o, "std", g, g->std_eta, NULL, NULL) ||
        add_rows(o, "source", g, NULL, NULL, g->source))
        goto fail_delete;
    cJSON *cov = cJSON_AddObjectToObject(o, "coverage");
    if (!cov || !cJSON_AddNumberToObject(cov, "grid_points", g->n_torque * g->n_speed) ||
        !cJSON_AddNumberToObject(cov, "estimated", g->n_estimated) ||
        !cJSON_AddNumberToObject(cov, "well_covered", g->n_well_covered) ||
        !cJSON_AddNumberToObject(cov, "interpolated", g->n_interpolated) ||
        !cJSON_AddNumberToObject(cov, "border", g->n_border) ||
        !cJSON_AddNumberToObject(cov, "rejected", g->n_rejected) ||
        !cJSON_AddNumberToObject(cov, "samples", (double)g->n_points) ||
        !cJSON_AddNumberToObject(cov, "outliers_removed", (double)g->n_outliers))
        goto fail_delete;
    *out = o;
    return TW_OK;
fail_delete:
    cJSON_Delete(o);
    return TW_ENOMEM;
}

/* The statistics of d into o[key] (key NULL: into o itself); -1 on failure. */
static int add_diff(cJSON *o, const char *key, const drivemap_diff *d)
{
    cJSON *x = key ? cJSON_AddObjectToObject(o, key) : o;
    if (!x || !add_num(x, "mean_abs_diff", d->mean_abs_diff) ||
        !add_num(x, "std_abs_diff", d->std_abs_diff) ||
        !add_num(x, "max_abs_diff", d->max_abs_diff) ||
        !cJSON_AddNumberToObject(x, "cells_compared", d->cells))
        return -1;
    return 0;
}

/* root[key] = a comparison with its classes and difference map; -1 on failure. */
static int add_comparison(cJSON *root, const char *key, const drivemap_comparison *c,
                          const drivemap_grid *g, const char *reference)
{
    cJSON *o = cJSON_AddObjectToObject(root, key);
    if (!o || add_diff(o, NULL, &c->all) || add_diff(o, "well_covered", &c->well_covered) ||
        add_diff(o, "sparse", &c->sparse) || add_diff(o, "filled", &c->filled) ||
        !cJSON_AddStringToObject(o, "reference", reference) ||
        add_rows(o, "signed_difference", g, c->signed_diff, NULL, NULL))
        return -1;
    return 0;
}

/* The figures of a validation into o; -1 on failure. */
static int add_validation(cJSON *o, const drivemap_validation *v)
{
    if (!add_num(o, "current_error_pct", v->current_error_pct) ||
        !add_num(o, "energy_error_pct", v->energy_error_pct) ||
        !add_num(o, "mean_abs_trip_energy_error_pct", v->mean_abs_trip_energy_error_pct) ||
        !cJSON_AddNumberToObject(o, "trips", (double)v->trips) ||
        !cJSON_AddNumberToObject(o, "samples", (double)v->samples))
        return -1;
    return 0;
}

/* root["counts"] = the sample accounting; -1 on failure. */
static int add_counts(cJSON *root, const drivemap_counts *c)
{
    cJSON *o = cJSON_AddObjectToObject(root, "counts");
    if (!o)
        return -1;
#define COUNT_(f)                                                   \
    if (!cJSON_AddNumberToObject(o, #f, (double)c->f))              \
        return -1;
    COUNT_(trips) COUNT_(trips_without_power) COUNT_(seconds) COUNT_(traction) COUNT_(regen)
    COUNT_(regen_limited) COUNT_(near_rest) COUNT_(transient) COUNT_(low_power) COUNT_(implausible)
    COUNT_(out_of_range) COUNT_(used_traction) COUNT_(used_regen)
#undef COUNT_
    return 0;
}

/* root["options"] = the options used; -1 on failure. */
static int add_options(cJSON *root, const drivemap_options *p)
{
    cJSON *o = cJSON_AddObjectToObject(root, "options");
    if (!o || !cJSON_AddNumberToObject(o, "torque_step_nm", p->torque_step_nm) ||
        !cJSON_AddNumberToObject(o, "speed_step_rpm", p->speed_step_rpm) ||
        !cJSON_AddNumberToObject(o, "torque_max_nm", p->torque_max_nm) ||
        !cJSON_AddNumberToObject(o, "speed_max_rpm", p->speed_max_rpm) ||
        !cJSON_AddNumberToObject(o, "min_samples", p->min_samples) ||
        !cJSON_AddNumberToObject(o, "well_covered_samples", p->well_covered_samples) ||
        !cJSON_AddNumberToObject(o, "outlier_k", p->outlier_k) ||
        !cJSON_AddNumberToObject(o, "max_accel_mps2", p->max_accel_mps2) ||
        !cJSON_AddNumberToObject(o, "settle_s", p->settle_s) ||
        !cJSON_AddNumberToObject(o, "min_power_w", p->min_power_w) ||
        !cJSON_AddStringToObject(o, "estimator",
                                 p->estimator == DRIVEMAP_MEAN ? "mean" : "ratio") ||
        !cJSON_AddBoolToObject(o, "centroid_correction", p->centroid_correction) ||
        !cJSON_AddBoolToObject(o, "regen", p->regen))
        return -1;
    return 0;
}

/* v["trips_detail"] = per held-out trip figures; -1 on failure. */
static int add_trip_checks(cJSON *v, const drivemap_result *r)
{
    cJSON *a = cJSON_AddArrayToObject(v, "trips_detail");
    if (!a)
        return -1;
    for (size_t t = 0; t < r->n_holdout; t++) {
        const drivemap_trip_check *e = &r->holdout_checks[t], *c = &r->holdout_checks_current[t];
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddItemToArray(a, o)) {
            cJSON_Delete(o);
            return -1;
        }
        if (!cJSON_AddNumberToObject(o, "index", (double)t) ||
            !add_num(o, "measured_wh", e->meas_wh) || !add_num(o, "simulated_wh", e->sim_wh) ||
            !add_num(o, "energy_error_pct", e->energy_error_pct) ||
            !add_num(o, "current_error_pct", e->current_error_pct) ||
            !add_num(o, "current_maps_simulated_wh", c->sim_wh) ||
            !add_num(o, "current_maps_energy_error_pct", c->energy_error_pct) ||
            !add_num(o, "current_maps_current_error_pct", c->current_error_pct))
            return -1;
    }
    return 0;
}

tw_status drivemap_result_to_json(const drivemap_result *r, cJSON **out)
{
    cJSON *root = cJSON_CreateObject(), *map = NULL;
    if (!root)
        return TW_ENOMEM;
    const char *ref = r->reference_is_drive_map ? "drive_map" : "motor_map x inverter_map";
    if (drivemap_grid_to_json(&r->traction, &map) != TW_OK)
        goto fail_delete;
    if (!cJSON_AddItemToObject(root, "map", map)) {
        cJSON_Delete(map);
        goto fail_delete;
    }
    if (add_comparison(root, "comparison", &r->comparison, &r->traction, ref))
        goto fail_delete;
    cJSON *v = cJSON_AddObjectToObject(root, "validation");
    cJSON *vc = v ? cJSON_AddObjectToObject(v, "current_maps") : NULL;
    cJSON *vf = v ? cJSON_AddObjectToObject(v, "fitting_trips") : NULL;
    if (!vc || !vf || add_validation(v, &r->validation) ||
        add_validation(vc, &r->validation_current) || add_validation(vf, &r->fit_validation) ||
        add_trip_checks(v, r))
        goto fail_delete;
    if (r->has_regen) {
        map = NULL;
        if (drivemap_grid_to_json(&r->regen, &map) != TW_OK)
            goto fail_delete;
        if (!cJSON_AddItemToObject(root, "regen_map", map)) {
            cJSON_Delete(map);
            goto fail_delete;
        }
        if (add_comparison(root, "regen_comparison", &r->regen_comparison, &r->regen, ref))
            goto fail_delete;
    } else if (!cJSON_AddNullToObject(root, "regen_map") ||
               !cJSON_AddNullToObject(root, "regen_comparison")) {
        goto fail_delete;
    }
    if (add_counts(root, &r->counts) || add_options(root, &r->options) ||
        !cJSON_AddStringToObject(root, "note",
                                 "combined electric drive (motor and inverter together): "
                                 "battery-side data cannot separate them"))
        goto fail_delete;
    *out = root;
    return TW_OK;
fail_delete:
    cJSON_Delete(root);
    return TW_ENOMEM;
}
