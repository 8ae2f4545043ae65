/* metrics.c - trip results and power-profile similarity (model.md section 7). */
#include "metrics.h"

#include <float.h>
#include <math.h>

/* Continued fraction of the incomplete beta function (modified Lentz). */
static double betacf(double a, double b, double x)
{
    const double tiny = 1e-300, eps = 1e-15;
    double qab = a + b, qap = a + 1.0, qam = a - 1.0;
    double c = 1.0, d = 1.0 - qab * x / qap;
    if (fabs(d) < tiny)
        d = tiny;
    d = 1.0 / d;
    double h = d;
    for (int m = 1; m <= 10000; m++) {
        double m2 = 2.0 * m;
        double aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if (fabs(d) < tiny)
            d = tiny;
        c = 1.0 + aa / c;
        if (fabs(c) < tiny)
            c = tiny;
        d = 1.0 / d;
        h *= d * c;
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if (fabs(d) < tiny)
            d = tiny;
        c = 1.0 + aa / c;
        if (fabs(c) < tiny)
            c = tiny;
        d = 1.0 / d;
        double del = d * c;
        h *= del;
        if (fabs(del - 1.0) < eps)
            break;
    }
    return h;
}

double metrics_betainc(double a, double b, double x)
{
    if (!(a > 0.0) || !(b > 0.0) || !(x >= 0.0) || !(x <= 1.0))
        return NAN;
    if (x == 0.0 || x == 1.0)
        return x;
    int sg; /* lgamma_r: lgamma writes the global signgam (not thread-safe) */
    double ln_front = lgamma_r(a + b, &sg) - lgamma_r(a, &sg) - lgamma_r(b, &sg) + a * log(x) +
                      b * log1p(-x);
    if (x < (a + 1.0) / (a + b + 2.0))
        return exp(ln_front) * betacf(a, b, x) / a;
    return 1.0 - exp(ln_front) * betacf(b, a, 1.0 - x) / b;
}

double metrics_pearson(const double *x, const double *y, size_t n)
{
    if (n < 2)
        return NAN;
    double mx = 0.0, my = 0.0;
    for (size_t i = 0; i < n; i++) {
        mx += x[i];
        my += y[i];
    }
    mx /= (double)n;
    my /= (double)n;
    double sxy = 0.0, sxx = 0.0, syy = 0.0;
    for (size_t i = 0; i < n; i++) {
        double dx = x[i] - mx, dy = y[i] - my;
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    if (sxx == 0.0 || syy == 0.0)
        return NAN;
    double r = sxy / sqrt(sxx * syy);
    return r > 1.0 ? 1.0 : (r < -1.0 ? -1.0 : r);
}

double metrics_pearson_p(double r, size_t n)
{
    if (n < 3 || r != r)
        return NAN;
    if (fabs(r) >= 1.0)
        return 0.0;
    double df = (double)(n - 2);
    double t2 = r * r * df / (1.0 - r * r);
    return metrics_betainc(0.5 * df, 0.5, df / (df + t2));
}

tw_status metrics_compute(const double *speed_mps, const double *p_sim_w, const double *p_meas_w,
                          size_t n, double dt_s, trip_metrics *out, tw_error *err)
{
    if (n == 0)
        return tw_error_set(err, TW_EINVAL, 0, NULL, "no samples for metrics");
    double dist_m = 0.0, e_sim = 0.0, e_sim_pos = 0.0, e_sim_neg = 0.0;
    double e_meas = 0.0, e_meas_pos = 0.0, e_meas_neg = 0.0;
    double abs_sum = 0.0, sq_sum = 0.0, pmin = DBL_MAX, pmax = -DBL_MAX;
    for (size_t i = 0; i < n; i++) {
        dist_m += speed_mps[i] * dt_s;
        double ps = p_sim_w[i];
        e_sim += ps * dt_s;
        if (ps > 0.0)
            e_sim_pos += ps * dt_s;
        else
            e_sim_neg += ps * dt_s;
        if (p_meas_w) {
            double pm = p_meas_w[i];
            e_meas += pm * dt_s;
            if (pm > 0.0)
                e_meas_pos += pm * dt_s;
            else
                e_meas_neg += pm * dt_s;
            double d = ps - pm;
            abs_sum += fabs(d);
            sq_sum += d * d;
            if (pm < pmin)
                pmin = pm;
            if (pm > pmax)
                pmax = pm;
        }
    }
    out->n = n;
    out->distance_km = dist_m / 1000.0;
    out->duration_s = (double)n * dt_s;
    out->avg_speed_kmh = out->distance_km / (out->duration_s / 3600.0);
    const double km = out->distance_km > 0.0 ? out->distance_km : NAN;
    out->sim_wh = e_sim / 3600.0;
    out->sim_wh_per_km = out->sim_wh / km;
    out->sim_propulsion_wh_per_km = e_sim_pos / 3600.0 / km;
    out->sim_regen_wh_per_km = e_sim_neg / 3600.0 / km;
    out->has_measured = p_meas_w != NULL;
    if (!p_meas_w) {
        out->meas_wh = out->meas_wh_per_km = out->meas_propulsion_wh_per_km = NAN;
        out->meas_regen_wh_per_km = out->error_pct = NAN;
        out->mae_w = out->rmse_w = out->nrmse = out->r = out->p = NAN;
        return TW_OK;
    }
    out->meas_wh = e_meas / 3600.0;
    out->meas_wh_per_km = out->meas_wh / km;
    out->meas_propulsion_wh_per_km = e_meas_pos / 3600.0 / km;
    out->meas_regen_wh_per_km = e_meas_neg / 3600.0 / km;
    out->error_pct = (out->sim_wh_per_km - out->meas_wh_per_km) / out->meas_wh_per_km * 100.0;
    out->mae_w = abs_sum / (double)n;
    out->rmse_w = sqrt(sq_sum / (double)n);
    out->nrmse = pmax > pmin ? out->rmse_w / (pmax - pmin) : NAN;
    out->r = metrics_pearson(p_sim_w, p_meas_w, n);
    out->p = metrics_pearson_p(out->r, n);
    return TW_OK;
}

/* Add a number, or null when not finite. 0 on failure. */
static int add_num(cJSON *o, const char *key, double x)
{
    return (isfinite(x) ? cJSON_AddNumberToObject(o, key, x) : cJSON_AddNullToObject(o, key)) !=
           NULL;
}

static int add_pair(cJSON *o, const char *key, double sim, double meas)
{
    cJSON *p = cJSON_AddObjectToObject(o, key);
    return p && add_num(p, "simulated", sim) && add_num(p, "measured", meas);
}

tw_status metrics_to_json(const trip_metrics *m, cJSON **out)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return TW_ENOMEM;
    cJSON *whkm, *power;
    if (!add_num(o, "distance_km", m->distance_km) || !add_num(o, "duration_s", m->duration_s) ||
        !add_num(o, "avg_speed_kmh", m->avg_speed_kmh) ||
        !cJSON_AddNumberToObject(o, "samples", (double)m->n))
        goto fail_delete;
    whkm = cJSON_AddObjectToObject(o, "wh_per_km");
    if (!whkm || !add_num(whkm, "simulated", m->sim_wh_per_km) ||
        !add_num(whkm, "measured", m->meas_wh_per_km) ||
        !add_num(whkm, "error_pct", m->error_pct))
        goto fail_delete;
    if (!add_pair(o, "propulsion_wh_per_km", m->sim_propulsion_wh_per_km,
                  m->meas_propulsion_wh_per_km) ||
        !add_pair(o, "regen_wh_per_km", m->sim_regen_wh_per_km, m->meas_regen_wh_per_km) ||
        !add_pair(o, "energy_wh", m->sim_wh, m->meas_wh))
        goto fail_delete;
    power = cJSON_AddObjectToObject(o, "power");
    if (!power || !add_num(power, "mae_w", m->mae_w) || !add_num(power, "rmse_w", m->rmse_w) ||
        !add_num(power, "nrmse", m->nrmse) || !add_num(power, "r", m->r) ||
        !add_num(power, "p", m->p))
        goto fail_delete;
    *out = o;
    return TW_OK;
fail_delete:
    cJSON_Delete(o);
    return TW_ENOMEM;
}
