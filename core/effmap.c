/* effmap.c - efficiency map construction, smoothing and comparison. */
#include "effmap.h"

#include <string.h>

static tw_status axis_init(effmap_axis *a, int n, const double *v, const char *name,
                           tw_error *err)
{
    if (n < 2 || n > EFFMAP_MAX_AXIS)
        return tw_error_set(err, TW_EINVAL, 0, name, "%s axis has %d points (2..%d allowed)",
                            name, n, EFFMAP_MAX_AXIS);
    for (int i = 0; i < n; i++) {
        if (!isfinite(v[i]))
            return tw_error_set(err, TW_EINVAL, 0, name, "%s axis value %d is not finite",
                                name, i);
        if (i > 0 && !(v[i] > v[i - 1]))
            return tw_error_set(err, TW_EINVAL, 0, name,
                                "%s axis is not strictly ascending at point %d", name, i);
    }
    a->n = n;
    memcpy(a->v, v, (size_t)n * sizeof *v);
    for (int i = 0; i + 1 < n; i++)
        a->inv_dv[i] = 1.0 / (v[i + 1] - v[i]);
    double min_step = v[1] - v[0];
    for (int i = 1; i + 1 < n; i++)
        if (v[i + 1] - v[i] < min_step)
            min_step = v[i + 1] - v[i];
    double want = ceil((v[n - 1] - v[0]) / min_step) + 1.0;
    a->n_buckets = want < EFFMAP_BUCKETS ? (int)want : EFFMAP_BUCKETS;
    double width = (v[n - 1] - v[0]) / a->n_buckets;
    a->bucket_inv_w = 1.0 / width;
    int i = 0;
    for (int b = 0; b < a->n_buckets; b++) {
        double start = v[0] + b * width;
        while (i < n - 2 && v[i + 1] <= start)
            i++;
        a->bucket[b] = (unsigned char)i;
    }
    return TW_OK;
}

/* Fill m->nearest: each grid point takes the value of the defined grid point
 * nearest in index units (squared index distance; ties go to the lower
 * torque index, then the lower speed index). */
static void fill_nearest(effmap *m)
{
    int nt = m->torque.n, ns = m->speed.n;
    for (int i = 0; i < nt; i++) {
        for (int j = 0; j < ns; j++) {
            double here = effmap_at(m, i, j);
            if (here == here) {
                m->nearest[i * EFFMAP_MAX_AXIS + j] = here;
                continue;
            }
            long best = -1;
            double value = NAN;
            for (int k = 0; k < nt; k++) {
                for (int l = 0; l < ns; l++) {
                    double e = effmap_at(m, k, l);
                    if (e != e)
                        continue;
                    long d = (long)(k - i) * (k - i) + (long)(l - j) * (l - j);
                    if (best < 0 || d < best) {
                        best = d;
                        value = e;
                    }
                }
            }
            m->nearest[i * EFFMAP_MAX_AXIS + j] = value;
        }
    }
}

tw_status effmap_init(effmap *m, int n_torque, const double *torque_nm, int n_speed,
                      const double *speed_rpm, const double *eff, tw_error *err)
{
    tw_status st = axis_init(&m->torque, n_torque, torque_nm, "torque_nm", err);
    if (st)
        return st;
    st = axis_init(&m->speed, n_speed, speed_rpm, "speed_rpm", err);
    if (st)
        return st;
    m->n_defined = 0;
    for (int i = 0; i < EFFMAP_MAX_AXIS * EFFMAP_MAX_AXIS; i++)
        m->eff[i] = m->nearest[i] = NAN;
    for (int i = 0; i < n_torque; i++) {
        for (int j = 0; j < n_speed; j++) {
            double e = eff[i * n_speed + j];
            if (e != e)
                continue;
            if (!(e > 0.0 && e <= 1.0))
                return tw_error_set(err, TW_ERANGE, 0, "efficiency",
                                    "efficiency at torque %g Nm, speed %g rpm is %g, "
                                    "outside (0, 1]",
                                    torque_nm[i], speed_rpm[j], e);
            m->eff[i * EFFMAP_MAX_AXIS + j] = e;
            m->n_defined++;
        }
    }
    if (m->n_defined == 0)
        return tw_error_set(err, TW_ENODATA, 0, "efficiency", "the map has no defined value");
    fill_nearest(m);
    return TW_OK;
}

int effmap_same_axes(const effmap *a, const effmap *b)
{
    return a->torque.n == b->torque.n && a->speed.n == b->speed.n &&
           memcmp(a->torque.v, b->torque.v, (size_t)a->torque.n * sizeof(double)) == 0 &&
           memcmp(a->speed.v, b->speed.v, (size_t)a->speed.n * sizeof(double)) == 0;
}

void effmap_smooth(effmap *m, double sigma_cells)
{
    if (!(sigma_cells > 0.0))
        return;
    int half = (int)ceil(3.0 * sigma_cells);
    if (half > EFFMAP_MAX_AXIS)
        half = EFFMAP_MAX_AXIS;
    double w[EFFMAP_MAX_AXIS + 1];
    for (int k = 0; k <= half; k++)
        w[k] = exp(-(double)(k * k) / (2.0 * sigma_cells * sigma_cells));
    int nt = m->torque.n, ns = m->speed.n;
    static const size_t cells = EFFMAP_MAX_AXIS * EFFMAP_MAX_AXIS;
    double out[EFFMAP_MAX_AXIS * EFFMAP_MAX_AXIS];
    for (size_t c = 0; c < cells; c++)
        out[c] = NAN;
    for (int i = 0; i < nt; i++) {
        for (int j = 0; j < ns; j++) {
            if (effmap_at(m, i, j) != effmap_at(m, i, j))
                continue;
            double sum = 0.0, wsum = 0.0;
            for (int k = i - half; k <= i + half; k++) {
                if (k < 0 || k >= nt)
                    continue;
                for (int l = j - half; l <= j + half; l++) {
                    if (l < 0 || l >= ns)
                        continue;
                    double e = effmap_at(m, k, l);
                    if (e != e)
                        continue;
                    double wk = w[k > i ? k - i : i - k] * w[l > j ? l - j : j - l];
                    sum += wk * e;
                    wsum += wk;
                }
            }
            out[i * EFFMAP_MAX_AXIS + j] = sum / wsum;
        }
    }
    memcpy(m->eff, out, sizeof out);
    fill_nearest(m);
}

tw_status effmap_compare(const effmap *a, const effmap *b, effmap_diff *diff, tw_error *err)
{
    if (!effmap_same_axes(a, b))
        return tw_error_set(err, TW_EINVAL, 0, NULL, "the two maps have different axes");
    int n = 0;
    double sum = 0.0, sum2 = 0.0, max = 0.0;
    for (int i = 0; i < a->torque.n; i++) {
        for (int j = 0; j < a->speed.n; j++) {
            double ea = effmap_at(a, i, j), eb = effmap_at(b, i, j);
            if (ea != ea || eb != eb)
                continue;
            double d = fabs(ea - eb);
            n++;
            sum += d;
            sum2 += d * d;
            if (d > max)
                max = d;
        }
    }
    if (n == 0)
        return tw_error_set(err, TW_ENODATA, 0, NULL, "no grid point is defined in both maps");
    diff->cells_compared = n;
    diff->mean_abs_diff = sum / n;
    double var = sum2 / n - diff->mean_abs_diff * diff->mean_abs_diff;
    diff->std_abs_diff = var > 0.0 ? sqrt(var) : 0.0;
    diff->max_abs_diff = max;
    return TW_OK;
}
