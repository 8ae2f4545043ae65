/*
 * metrics.h - trip results (model.md section 7): distance, energy, Wh/km and
 * its propulsion / regeneration parts, and the power-profile similarity of
 * paper 000 Table 3 (MAE, RMSE, NRMSE, Pearson r and its p-value).
 */
#ifndef TW_METRICS_H
#define TW_METRICS_H

#include <cjson/cJSON.h>
#include <stddef.h>

#include "status.h"

typedef struct trip_metrics {
    size_t n;                     /* samples */
    double distance_km;
    double duration_s;
    double avg_speed_kmh;
    double sim_wh;                /* Wh, simulated battery energy */
    double sim_wh_per_km;
    double sim_propulsion_wh_per_km; /* from max(P, 0) */
    double sim_regen_wh_per_km;      /* from min(P, 0), <= 0 */
    int has_measured;             /* 0: every measured field below is NaN */
    double meas_wh;
    double meas_wh_per_km;
    double meas_propulsion_wh_per_km;
    double meas_regen_wh_per_km;
    double error_pct;             /* (sim - meas) / meas x 100 */
    double mae_w, rmse_w, nrmse;  /* W, W, - */
    double r, p;                  /* Pearson r, two-sided p-value */
} trip_metrics;

/* Compute *out (OUT) from n samples at dt_s: speed (m/s), simulated power and
 * measured power (W; NULL when not measured). TW_EINVAL when n == 0. */
tw_status metrics_compute(const double *speed_mps, const double *p_sim_w, const double *p_meas_w,
                          size_t n, double dt_s, trip_metrics *out, tw_error *err);

/* Pearson correlation of x and y (n >= 2); NaN when either is constant. */
double metrics_pearson(const double *x, const double *y, size_t n);

/* Two-sided p-value of a Pearson r from n samples: t = r sqrt((n-2)/(1-r^2))
 * with n-2 degrees of freedom. NaN when n < 3 or r is NaN. */
double metrics_pearson_p(double r, size_t n);

/* Regularised incomplete beta function I_x(a, b), a, b > 0, 0 <= x <= 1. */
double metrics_betainc(double a, double b, double x);

/* The interfaces.md metrics object (OUT *out, caller owns: cJSON_Delete):
 * distance_km, duration_s, avg_speed_kmh, wh_per_km {simulated, measured,
 * error_pct}, propulsion_wh_per_km, regen_wh_per_km (each {simulated,
 * measured}), energy_wh {simulated, measured}, power {mae_w, rmse_w, nrmse,
 * r, p}; measured fields are null without a measurement. */
tw_status metrics_to_json(const trip_metrics *m, cJSON **out);

#endif /* TW_METRICS_H */
