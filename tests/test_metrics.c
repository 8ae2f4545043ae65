/*
 * test_metrics.c - Check suite for core/metrics (model.md section 7).
 *
 * Small arrays whose sums are worked out by hand in the comments; p-values
 * from closed forms of Student's t distribution (2, 3 and 8 degrees of
 * freedom) and from printed t tables; the incomplete beta function against
 * identities with closed forms.
 */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "metrics.h"

#define NEAR(got, want, tol)                                                            \
    do {                                                                                \
        double g_ = (got), w_ = (want), t_ = (tol);                                     \
        ck_assert_msg(fabs(g_ - w_) <= t_, "%s = %.12g, expected %.12g (tol %.3g)", #got, \
                      g_, w_, t_);                                                      \
    } while (0)
#define PI 3.14159265358979323846

/*
 * 4 samples at dt = 1 s:
 *   v      = {10, 10, 20, 0} m/s          -> distance 40 m = 0.04 km, 4 s,
 *                                            0.04 km / (4/3600 h) = 36 km/h
 *   P_sim  = {360, -180, 720, 36} W       -> 936 J = 0.26 Wh -> 6.5 Wh/km;
 *            propulsion 1116 J = 0.31 Wh -> 7.75 Wh/km; regen -180 J = -0.05 Wh
 *            -> -1.25 Wh/km
 *   P_meas = {300, -100, 800, 0} W        -> 1000 J = 0.277778 Wh -> 6.944444 Wh/km;
 *            propulsion 1100 J -> 7.638889; regen -100 J -> -0.694444 Wh/km
 *   error_pct = (6.5 - 6.944444) / 6.944444 x 100 = -6.4 %
 *   differences {60, -80, -80, 36}: MAE = 256 / 4 = 64 W;
 *   RMSE = sqrt((3600 + 6400 + 6400 + 1296) / 4) = sqrt(4424) = 66.513157 W;
 *   NRMSE = 66.513157 / (800 - (-100)) = 0.0739035
 *   Pearson: means 234, 250; Sxy = 468000, Sxx = 462672, Syy = 490000;
 *   r = 468000 / sqrt(462672 x 490000) = 0.9829042
 *   p with 2 dof: P(|T| > t) = 1 - t / sqrt(2 + t^2), and with
 *   t^2 = 2 r^2 / (1 - r^2) this is exactly 1 - |r| = 0.0170958
 */
START_TEST(test_compute_small)
{
    static const double v[4] = {10, 10, 20, 0};
    static const double ps[4] = {360, -180, 720, 36}, pm[4] = {300, -100, 800, 0};
    trip_metrics m;
    tw_error err;
    ck_assert_int_eq(metrics_compute(v, ps, pm, 4, 1.0, &m, &err), TW_OK);
    ck_assert_uint_eq(m.n, 4);
    NEAR(m.distance_km, 0.04, 1e-15);
    NEAR(m.duration_s, 4.0, 0.0);
    NEAR(m.avg_speed_kmh, 36.0, 1e-12);
    NEAR(m.sim_wh, 0.26, 1e-14);
    NEAR(m.sim_wh_per_km, 6.5, 1e-12);
    NEAR(m.sim_propulsion_wh_per_km, 7.75, 1e-12);
    NEAR(m.sim_regen_wh_per_km, -1.25, 1e-12);
    ck_assert_int_eq(m.has_measured, 1);
    NEAR(m.meas_wh, 1000.0 / 3600.0, 1e-14);
    NEAR(m.meas_wh_per_km, 6.944444444, 1e-8);
    NEAR(m.meas_propulsion_wh_per_km, 7.638888889, 1e-8);
    NEAR(m.meas_regen_wh_per_km, -0.694444444, 1e-8);
    NEAR(m.error_pct, -6.4, 1e-10);
    NEAR(m.mae_w, 64.0, 1e-12);
    NEAR(m.rmse_w, sqrt(4424.0), 1e-10);
    NEAR(m.rmse_w, 66.513157, 1e-6);
    NEAR(m.nrmse, sqrt(4424.0) / 900.0, 1e-12);
    NEAR(m.r, 468000.0 / sqrt(462672.0 * 490000.0), 1e-12);
    NEAR(m.r, 0.9829042, 1e-7);
    NEAR(m.p, 1.0 - m.r, 1e-9);
    /* the parts add up to the whole */
    NEAR(m.sim_propulsion_wh_per_km + m.sim_regen_wh_per_km, m.sim_wh_per_km, 1e-12);
    NEAR(m.meas_propulsion_wh_per_km + m.meas_regen_wh_per_km, m.meas_wh_per_km, 1e-12);
}
END_TEST

/* dt = 0.5 s halves distance and energies; Wh/km is unchanged; duration 2 s. */
START_TEST(test_compute_dt)
{
    static const double v[4] = {10, 10, 20, 0};
    static const double ps[4] = {360, -180, 720, 36};
    trip_metrics m;
    ck_assert_int_eq(metrics_compute(v, ps, NULL, 4, 0.5, &m, NULL), TW_OK);
    NEAR(m.distance_km, 0.02, 1e-15);
    NEAR(m.duration_s, 2.0, 0.0);
    NEAR(m.avg_speed_kmh, 36.0, 1e-12);
    NEAR(m.sim_wh, 0.13, 1e-14);
    NEAR(m.sim_wh_per_km, 6.5, 1e-12);
}
END_TEST

/* no measurement: every measured field NaN; no distance: Wh/km NaN */
START_TEST(test_compute_unmeasured_and_degenerate)
{
    static const double v[3] = {5, 5, 5}, ps[3] = {100, 200, 300};
    trip_metrics m;
    tw_error err;
    ck_assert_int_eq(metrics_compute(v, ps, NULL, 3, 1.0, &m, &err), TW_OK);
    ck_assert_int_eq(m.has_measured, 0);
    ck_assert(isnan(m.meas_wh) && isnan(m.meas_wh_per_km) && isnan(m.error_pct));
    ck_assert(isnan(m.meas_propulsion_wh_per_km) && isnan(m.meas_regen_wh_per_km));
    ck_assert(isnan(m.mae_w) && isnan(m.rmse_w) && isnan(m.nrmse));
    ck_assert(isnan(m.r) && isnan(m.p));
    /* 600 J = 1/6 Wh over 15 m = 0.015 km: 11.1111 Wh/km */
    NEAR(m.sim_wh_per_km, 600.0 / 3600.0 / 0.015, 1e-9);
    NEAR(m.sim_regen_wh_per_km, 0.0, 0.0);

    static const double z[3] = {0, 0, 0};
    ck_assert_int_eq(metrics_compute(z, ps, ps, 3, 1.0, &m, &err), TW_OK);
    ck_assert(isnan(m.sim_wh_per_km));
    NEAR(m.sim_wh, 600.0 / 3600.0, 1e-15);
    /* identical powers: no error at all, r = 1, p = 0 */
    NEAR(m.mae_w, 0.0, 0.0);
    NEAR(m.rmse_w, 0.0, 0.0);
    NEAR(m.nrmse, 0.0, 0.0);
    NEAR(m.r, 1.0, 1e-15);
    NEAR(m.p, 0.0, 0.0);
    /* a constant measured power: NRMSE and r undefined */
    static const double c[3] = {50, 50, 50};
    ck_assert_int_eq(metrics_compute(v, ps, c, 3, 1.0, &m, &err), TW_OK);
    ck_assert(isnan(m.nrmse));
    ck_assert(isnan(m.r));
    /* MAE = (50 + 150 + 250) / 3 = 150 */
    NEAR(m.mae_w, 150.0, 1e-12);

    ck_assert_int_eq(metrics_compute(v, ps, NULL, 0, 1.0, &m, &err), TW_EINVAL);
}
END_TEST

/*
 * Pearson on x = {1, 2, 3, 4, 5}, y = {2, 1, 4, 3, 5}: deviations
 * dx = {-2, -1, 0, 1, 2}, dy = {-1, -2, 1, 0, 2}; Sxy = 2 + 2 + 0 + 0 + 4 = 8,
 * Sxx = Syy = 10, r = 0.8. Invariant under y -> a y + b (a > 0), sign flip
 * under a < 0.
 */
START_TEST(test_pearson)
{
    static const double x[5] = {1, 2, 3, 4, 5}, y[5] = {2, 1, 4, 3, 5};
    NEAR(metrics_pearson(x, y, 5), 0.8, 1e-15);
    double y2[5], y3[5];
    for (int i = 0; i < 5; i++) {
        y2[i] = 3.0 * y[i] + 1000.0;
        y3[i] = -0.5 * y[i];
    }
    NEAR(metrics_pearson(x, y2, 5), 0.8, 1e-13);
    NEAR(metrics_pearson(x, y3, 5), -0.8, 1e-15);
    NEAR(metrics_pearson(x, x, 5), 1.0, 1e-15);
    static const double c[5] = {7, 7, 7, 7, 7};
    ck_assert(isnan(metrics_pearson(x, c, 5)));
    ck_assert(isnan(metrics_pearson(x, y, 1)));
}
END_TEST

/*
 * p-values, two-sided, t = r sqrt((n-2)/(1-r^2)), n-2 dof:
 *  - r = 0.5, n = 10: t = 0.5 sqrt(8/0.75) = 1.632993; t / sqrt(8) = 1/sqrt(3), so
 *    theta = atan(t/sqrt(nu)) = 30 deg, and for even nu (A&S 26.7.3)
 *    1 - p = sin(theta) [1 + cos^2/2 + (1*3)/(2*4) cos^4 + (1*3*5)/(2*4*6) cos^6]
 *          = 0.5 [1 + 0.375 + 0.2109375 + 0.1318359375] = 0.85888671875,
 *    p = 0.14111328125.
 *  - r = 0.8, n = 5: t^2 = 0.64 * 3 / 0.36 = 16/3; for nu = 3 (A&S 26.7.3, odd)
 *    1 - p = (2/pi) [atan(u) + u / (1 + u^2)], u = t / sqrt(3) = 4/3:
 *    = (2/pi) [0.927295218 + 0.48] = 0.636620 x 1.407295 = 0.895912, p = 0.104088.
 *  - 2 dof: p = 1 - |r| (see test_compute_small); r = 0.3, n = 4: p = 0.7.
 *  - t tables (two-sided): nu = 10, alpha 0.05: t = 2.228; nu = 20, alpha 0.01:
 *    t = 2.845; nu = 3, alpha 0.10: t = 2.353; r = t / sqrt(t^2 + nu). The table's
 *    3 decimals move p by at most |dp/dt| * 0.0005 < 1e-4.
 */
START_TEST(test_pearson_p)
{
    NEAR(metrics_pearson_p(0.5, 10), 0.14111328125, 1e-9);
    NEAR(metrics_pearson_p(-0.5, 10), 0.14111328125, 1e-9);
    double u = 4.0 / 3.0;
    NEAR(metrics_pearson_p(0.8, 5), 1.0 - 2.0 / PI * (atan(u) + u / (1.0 + u * u)), 1e-9);
    NEAR(metrics_pearson_p(0.8, 5), 0.104088, 1e-6);
    NEAR(metrics_pearson_p(0.3, 4), 0.7, 1e-9);
    static const struct {
        double t;
        size_t nu;
        double alpha;
    } table[3] = {{2.228, 10, 0.05}, {2.845, 20, 0.01}, {2.353, 3, 0.10}};
    for (int k = 0; k < 3; k++) {
        double t = table[k].t, nu = (double)table[k].nu;
        double r = t / sqrt(t * t + nu);
        NEAR(metrics_pearson_p(r, table[k].nu + 2), table[k].alpha, 1e-4);
    }
    /* r = 0: p = 1; |r| = 1: p = 0; undefined cases */
    NEAR(metrics_pearson_p(0.0, 30), 1.0, 1e-12);
    NEAR(metrics_pearson_p(1.0, 30), 0.0, 0.0);
    NEAR(metrics_pearson_p(-1.0, 30), 0.0, 0.0);
    ck_assert(isnan(metrics_pearson_p(0.5, 2)));
    ck_assert(isnan(metrics_pearson_p(NAN, 10)));
    /* p falls as |r| grows at fixed n */
    ck_assert(metrics_pearson_p(0.6, 10) < metrics_pearson_p(0.5, 10));
}
END_TEST

/*
 * Regularised incomplete beta against closed forms:
 *   I_x(1, 1) = x;  I_0.5(a, a) = 0.5 (symmetry);  I_x(a, 1) = x^a;
 *   I_x(1, b) = 1 - (1 - x)^b;  I_x(2, 2) = 3x^2 - 2x^3;
 *   I_x(1/2, 1/2) = (2/pi) asin(sqrt x);  I_x(a, b) = 1 - I_{1-x}(b, a).
 */
START_TEST(test_betainc)
{
    static const double xs[6] = {0.01, 0.1, 0.37, 0.5, 0.9, 0.999};
    for (int k = 0; k < 6; k++) {
        double x = xs[k];
        NEAR(metrics_betainc(1.0, 1.0, x), x, 1e-13);
        NEAR(metrics_betainc(3.0, 1.0, x), x * x * x, 1e-13);
        NEAR(metrics_betainc(1.0, 2.5, x), 1.0 - pow(1.0 - x, 2.5), 1e-13);
        NEAR(metrics_betainc(2.0, 2.0, x), 3.0 * x * x - 2.0 * x * x * x, 1e-13);
        NEAR(metrics_betainc(0.5, 0.5, x), 2.0 / PI * asin(sqrt(x)), 1e-12);
        NEAR(metrics_betainc(4.2, 1.7, x), 1.0 - metrics_betainc(1.7, 4.2, 1.0 - x), 1e-12);
    }
    static const double as[5] = {0.5, 2.0, 7.5, 30.0, 200.0};
    for (int k = 0; k < 5; k++)
        NEAR(metrics_betainc(as[k], as[k], 0.5), 0.5, 1e-12);
    /* hand numbers: I_0.25(2,2) = 0.15625; I_0.4(3,1) = 0.064; I_0.25(1/2,1/2) = 1/3 */
    NEAR(metrics_betainc(2.0, 2.0, 0.25), 0.15625, 1e-13);
    NEAR(metrics_betainc(3.0, 1.0, 0.4), 0.064, 1e-13);
    NEAR(metrics_betainc(0.5, 0.5, 0.25), 1.0 / 3.0, 1e-12);
    /* the ends and invalid arguments */
    NEAR(metrics_betainc(2.0, 3.0, 0.0), 0.0, 0.0);
    NEAR(metrics_betainc(2.0, 3.0, 1.0), 1.0, 0.0);
    ck_assert(isnan(metrics_betainc(0.0, 1.0, 0.5)));
    ck_assert(isnan(metrics_betainc(1.0, -1.0, 0.5)));
    ck_assert(isnan(metrics_betainc(1.0, 1.0, 1.5)));
    ck_assert(isnan(metrics_betainc(1.0, 1.0, -0.1)));
    ck_assert(isnan(metrics_betainc(1.0, 1.0, NAN)));
}
END_TEST

static double json_num(const cJSON *o, const char *a, const char *b)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, a);
    if (b)
        it = cJSON_GetObjectItemCaseSensitive(it, b);
    ck_assert_msg(it != NULL, "missing %s.%s", a, b ? b : "");
    return cJSON_IsNumber(it) ? it->valuedouble : NAN;
}

static int json_is_null(const cJSON *o, const char *a, const char *b)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(o, a);
    if (b)
        it = cJSON_GetObjectItemCaseSensitive(it, b);
    return cJSON_IsNull(it);
}

/* The JSON object carries the same numbers; measured fields null without a
 * measurement. */
START_TEST(test_to_json)
{
    static const double v[4] = {10, 10, 20, 0};
    static const double ps[4] = {360, -180, 720, 36}, pm[4] = {300, -100, 800, 0};
    trip_metrics m;
    ck_assert_int_eq(metrics_compute(v, ps, pm, 4, 1.0, &m, NULL), TW_OK);
    cJSON *o = NULL;
    ck_assert_int_eq(metrics_to_json(&m, &o), TW_OK);
    NEAR(json_num(o, "distance_km", NULL), 0.04, 1e-15);
    NEAR(json_num(o, "duration_s", NULL), 4.0, 0.0);
    NEAR(json_num(o, "avg_speed_kmh", NULL), 36.0, 1e-12);
    NEAR(json_num(o, "wh_per_km", "simulated"), 6.5, 1e-12);
    NEAR(json_num(o, "wh_per_km", "measured"), 6.944444444, 1e-8);
    NEAR(json_num(o, "wh_per_km", "error_pct"), -6.4, 1e-10);
    NEAR(json_num(o, "propulsion_wh_per_km", "simulated"), 7.75, 1e-12);
    NEAR(json_num(o, "regen_wh_per_km", "simulated"), -1.25, 1e-12);
    NEAR(json_num(o, "energy_wh", "simulated"), 0.26, 1e-14);
    NEAR(json_num(o, "power", "mae_w"), 64.0, 1e-12);
    NEAR(json_num(o, "power", "rmse_w"), sqrt(4424.0), 1e-10);
    NEAR(json_num(o, "power", "r"), 0.9829042, 1e-7);
    cJSON_Delete(o);

    ck_assert_int_eq(metrics_compute(v, ps, NULL, 4, 1.0, &m, NULL), TW_OK);
    ck_assert_int_eq(metrics_to_json(&m, &o), TW_OK);
    ck_assert(json_is_null(o, "wh_per_km", "measured"));
    ck_assert(json_is_null(o, "wh_per_km", "error_pct"));
    ck_assert(json_is_null(o, "energy_wh", "measured"));
    ck_assert(json_is_null(o, "power", "rmse_w"));
    ck_assert(json_is_null(o, "power", "p"));
    NEAR(json_num(o, "wh_per_km", "simulated"), 6.5, 1e-12);
    cJSON_Delete(o);
}
END_TEST

static Suite *metrics_suite(void)
{
    Suite *s = suite_create("metrics");
    TCase *tc = tcase_create("metrics");
    tcase_add_test(tc, test_compute_small);
    tcase_add_test(tc, test_compute_dt);
    tcase_add_test(tc, test_compute_unmeasured_and_degenerate);
    tcase_add_test(tc, test_pearson);
    tcase_add_test(tc, test_pearson_p);
    tcase_add_test(tc, test_betainc);
    tcase_add_test(tc, test_to_json);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(metrics_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed != 0;
}
