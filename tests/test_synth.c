/*
 * test_synth.c - Check suite for core/synth (synthetic trips with known
 * truth) and, through it, the whole pipeline (preprocess -> sim -> metrics).
 *
 * The bounds are those of the synth.h contract and model.md section 4 ("Known
 * biases"): with smoothing off the simulation of the log reproduces the
 * generator's power; with the default smoothing the simulated Wh/km stays
 * within 1 % (highway) / 1.5 % (city, mean |error| under 1 %). Every other
 * expectation is derived in the comments (energy of an additive power,
 * statistics of white current noise).
 */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"
#include "preprocess.h"
#include "synth.h"
#include "vehicle.h"

#define NEAR(got, want, tol)                                                            \
    do {                                                                                \
        double g_ = (got), w_ = (want), t_ = (tol);                                     \
        ck_assert_msg(fabs(g_ - w_) <= t_, "%s = %.12g, expected %.12g (tol %.3g)", #got, \
                      g_, w_, t_);                                                      \
    } while (0)
#define PI 3.14159265358979323846

static vehicle veh, veh_off;

static void gen(const synth_options *o, trip_raw *r, synth_truth *t)
{
    tw_error err;
    tw_status st = synth_generate(&veh, o, r, t, &err);
    ck_assert_msg(st == TW_OK, "synth_generate: %s", err.message);
}

static void run_pipe(const trip_raw *r, const vehicle *v, double payload, pipeline_result *res)
{
    tw_error err;
    tw_status st = pipeline_run(r, v, payload, res, &err);
    ck_assert_msg(st == TW_OK, "pipeline_run: %s", err.message);
}

static void setup(void)
{
    vehicle_default(&veh);
    veh_off = veh;
    veh_off.preprocess.speed_sigma_s = 0.0;
    veh_off.preprocess.distance_sigma_s = 0.0;
    veh_off.preprocess.elevation_sigma_s = 0.0;
}

/* speed in m/s from a motor rpm value: v = pi r_w rpm / (30 N) (paper eq. 14) */
static double rpm_to_mps(double rpm) { return PI * 0.2859 * rpm / (30.0 * 56.0 / 11.0); }

/* ---- determinism ------------------------------------------------------------ */

START_TEST(test_deterministic)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    o.minutes = 15.0;
    o.seed = 42;
    o.noise_a = 0.5;
    o.gps_jitter_m = 2.0;
    trip_raw a, b, c;
    synth_truth ta, tb, tc;
    gen(&o, &a, &ta);
    gen(&o, &b, &tb);
    ck_assert_uint_eq(a.n, b.n);
    ck_assert_uint_eq(a.n, 15 * 60 + 1);
    for (int ch = 0; ch < TRIP_CH_COUNT; ch++) {
        ck_assert_int_eq(a.ch[ch] != NULL, b.ch[ch] != NULL);
        if (a.ch[ch])
            ck_assert_msg(memcmp(a.ch[ch], b.ch[ch], a.n * sizeof(double)) == 0,
                          "channel %s differs between two runs", trip_channel_name(ch));
    }
    ck_assert_int_eq(memcmp(&ta, &tb, sizeof ta), 0);
    o.seed = 43;
    gen(&o, &c, &tc);
    ck_assert(c.n == a.n);
    ck_assert(memcmp(a.ch[TRIP_CH_RPM], c.ch[TRIP_CH_RPM], a.n * sizeof(double)) != 0);
    ck_assert(memcmp(a.ch[TRIP_CH_CURR], c.ch[TRIP_CH_CURR], a.n * sizeof(double)) != 0);
    ck_assert(ta.wh != tc.wh);
    /* city and highway with one seed differ too */
    o.seed = 42;
    o.kind = SYNTH_HIGHWAY;
    trip_raw d;
    gen(&o, &d, NULL);
    ck_assert(memcmp(a.ch[TRIP_CH_RPM], d.ch[TRIP_CH_RPM], a.n * sizeof(double)) != 0);
    trip_raw_free(&a);
    trip_raw_free(&b);
    trip_raw_free(&c);
    trip_raw_free(&d);
}
END_TEST

START_TEST(test_invalid_options)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    trip_raw r;
    tw_error err;
    o.minutes = 0.5;
    ck_assert_int_eq(synth_generate(&veh, &o, &r, NULL, &err), TW_EINVAL);
    o.minutes = 2000.0;
    ck_assert_int_eq(synth_generate(&veh, &o, &r, NULL, &err), TW_EINVAL);
    synth_options_default(&o);
    o.payload_kg = -1.0;
    ck_assert_int_eq(synth_generate(&veh, &o, &r, NULL, &err), TW_EINVAL);
    synth_options_default(&o);
    o.noise_a = -0.1;
    ck_assert_int_eq(synth_generate(&veh, &o, &r, NULL, &err), TW_EINVAL);
    synth_options_default(&o);
    o.hilliness = -1.0;
    ck_assert_int_eq(synth_generate(&veh, &o, &r, NULL, &err), TW_EINVAL);
}
END_TEST

/* ---- shape of the rides --------------------------------------------------------- */

typedef struct ride_stats {
    double avg_kmh;    /* from the rpm channel */
    int stops;         /* moving -> standing transitions before the last minute */
    double max_abs_a;  /* m/s^2 */
} ride_stats;

static ride_stats ride(const trip_raw *r)
{
    ride_stats s = {0.0, 0, 0.0};
    double sum = 0.0;
    for (size_t k = 0; k < r->n; k++) {
        double v = rpm_to_mps(r->ch[TRIP_CH_RPM][k]);
        sum += v;
        if (k) {
            double vp = rpm_to_mps(r->ch[TRIP_CH_RPM][k - 1]);
            if (fabs(v - vp) > s.max_abs_a)
                s.max_abs_a = fabs(v - vp);
            if (vp > 0.0 && v == 0.0 && k + 60 < r->n)
                s.stops++;
        }
    }
    s.avg_kmh = sum / (double)r->n * 3.6;
    return s;
}

/*
 * City rides: stops, average 25..45 km/h; highway 50..75 km/h. Every ride
 * starts and ends at rest, and accelerations stay those of a jerk-limited
 * drive cycle (raised cosine at a mean rate <= 1.3 m/s^2: peak <= pi/2 x 1.3
 * = 2.04 m/s^2; accept 2.1). The truth's average speed agrees with the rpm
 * channel (to the rpm rounding of 1e-4 rpm).
 */
START_TEST(test_ride_shape)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    for (int kind = 0; kind < 2; kind++) {
        for (uint64_t seed = 1; seed <= 3; seed++) {
            o.kind = (synth_kind)kind;
            o.seed = seed;
            trip_raw r;
            synth_truth t;
            gen(&o, &r, &t);
            ride_stats s = ride(&r);
            if (kind == SYNTH_CITY) {
                ck_assert_msg(s.avg_kmh >= 25.0 && s.avg_kmh <= 45.0, "city seed %d: %.2f km/h",
                              (int)seed, s.avg_kmh);
                ck_assert_msg(s.stops >= 3, "city seed %d: %d stops", (int)seed, s.stops);
            } else {
                ck_assert_msg(s.avg_kmh >= 50.0 && s.avg_kmh <= 75.0,
                              "highway seed %d: %.2f km/h", (int)seed, s.avg_kmh);
            }
            NEAR(t.avg_speed_kmh, s.avg_kmh, 1e-6);
            NEAR(t.duration_s, 1801.0, 0.0);
            NEAR(r.ch[TRIP_CH_RPM][0], 0.0, 0.0);
            NEAR(r.ch[TRIP_CH_RPM][r.n - 1], 0.0, 0.0);
            ck_assert_msg(s.max_abs_a <= 2.1, "kind %d seed %d: |a| up to %.3f m/s^2", kind,
                          (int)seed, s.max_abs_a);
            /* time column: whole seconds from 0 */
            for (size_t k = 0; k < r.n; k++)
                ck_assert(r.ch[TRIP_CH_TIME][k] == (double)k);
            ck_assert_int_eq(r.time_absolute, 0);
            trip_raw_free(&r);
        }
    }
}
END_TEST

/*
 * The GPS track's haversine length equals the distance of the speed trace
 * (the path is integrated from it; with v = 0 at both ends the trapezoid and
 * the rectangle sums agree); positions are rounded to 1e-7 deg (1.1 cm), so
 * accept 0.5 %. Terrain: about 0.024 rad rms slope at hilliness 1 (component
 * amplitudes are drawn within +-30 %: accept 0.01..0.04); hilliness 0 is flat.
 * An epoch start gives absolute time.
 */
START_TEST(test_track_and_terrain)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    o.seed = 5;
    trip_raw r;
    synth_truth t;
    gen(&o, &r, &t);
    double len = 0.0, s2 = 0.0;
    size_t moving = 0;
    for (size_t k = 1; k < r.n; k++) {
        double d = preprocess_haversine_m(r.ch[TRIP_CH_LAT][k - 1], r.ch[TRIP_CH_LON][k - 1],
                                          r.ch[TRIP_CH_LAT][k], r.ch[TRIP_CH_LON][k]);
        len += d;
        if (d > 3.0) {
            double th = (r.ch[TRIP_CH_ALT][k] - r.ch[TRIP_CH_ALT][k - 1]) / d;
            s2 += th * th;
            moving++;
        }
    }
    NEAR(len / 1000.0, t.distance_km, 0.005 * t.distance_km);
    double rms = sqrt(s2 / (double)moving);
    ck_assert_msg(rms >= 0.01 && rms <= 0.04, "rms slope %.4f rad", rms);
    trip_raw_free(&r);

    o.hilliness = 0.0;
    o.start_epoch_s = 1.7e9 + 0.75;
    gen(&o, &r, &t);
    for (size_t k = 1; k < r.n; k++)
        NEAR(r.ch[TRIP_CH_ALT][k], r.ch[TRIP_CH_ALT][0], 0.0);
    ck_assert_int_eq(r.time_absolute, 1);
    NEAR(r.ch[TRIP_CH_TIME][0], 1.7e9, 0.0); /* whole seconds */
    NEAR(r.ch[TRIP_CH_TIME][r.n - 1], 1.7e9 + (double)(r.n - 1), 0.0);
    trip_raw_free(&r);
}
END_TEST

/* ---- the pipeline on synthetic trips ------------------------------------------ */

static double rmse(const double *a, const double *b, size_t n)
{
    double s = 0.0;
    for (size_t k = 0; k < n; k++)
        s += (a[k] - b[k]) * (a[k] - b[k]);
    return sqrt(s / (double)n);
}

/*
 * Smoothing off (all three sigmas 0): the simulation of the log reproduces
 * the generator's measured power sample for sample (the only difference is
 * the 1e-4 A rounding of the current: |ΔP| <= 84 V x 5e-5 A = 4 mW), so
 * RMSE < 0.05 W, and Wh/km matches the truth within 1e-3 relative; the
 * distance is the truth's (same speed trace, same sum).
 */
START_TEST(test_pipeline_reproduces_truth)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    pipeline_result res;
    pipeline_result_init(&res);
    for (int kind = 0; kind < 2; kind++) {
        for (uint64_t seed = 1; seed <= 2; seed++) {
            o.kind = (synth_kind)kind;
            o.seed = seed;
            trip_raw r;
            synth_truth t;
            gen(&o, &r, &t);
            run_pipe(&r, &veh_off, o.payload_kg, &res);
            ck_assert_uint_eq(res.ch.n, r.n);
            ck_assert_int_eq(res.ch.has_p_meas, 1);
            double e = rmse(res.p_bat_w, res.ch.p_meas_w, res.ch.n);
            ck_assert_msg(e < 0.05, "kind %d seed %d: RMSE %.4f W", kind, (int)seed, e);
            NEAR(res.metrics.sim_wh_per_km, t.wh_per_km, 1e-3 * t.wh_per_km);
            NEAR(res.metrics.meas_wh_per_km, t.wh_per_km, 1e-3 * t.wh_per_km);
            NEAR(res.metrics.distance_km, t.distance_km, 1e-9 * t.distance_km);
            NEAR(res.metrics.duration_s, t.duration_s, 0.0);
            /* no effects hidden: the truth is its own baseline */
            NEAR(t.base_wh_per_km, t.wh_per_km, 1e-12 * t.wh_per_km);
            trip_raw_free(&r);
        }
    }
    pipeline_result_free(&res);
}
END_TEST

/*
 * The DEFAULT profile (speed sigma 1, distance 4, elevation 10), no effects,
 * no noise: the measured Wh/km within 0.2 % of the truth; the simulated
 * Wh/km within 1 % of the truth on highway seeds 1..3 and within 1.5 % on
 * each city seed 1..6 with the mean |error| of the city seeds under 1 %
 * (model.md section 4, "Known biases": smoothing leaves slope errors around
 * stops and starts).
 */
START_TEST(test_pipeline_default_profile_accuracy)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    pipeline_result res;
    pipeline_result_init(&res);
    double city_abs = 0.0;
    for (int kind = 0; kind < 2; kind++) {
        int seeds = kind == SYNTH_CITY ? 6 : 3;
        for (int seed = 1; seed <= seeds; seed++) {
            o.kind = (synth_kind)kind;
            o.seed = (uint64_t)seed;
            trip_raw r;
            synth_truth t;
            gen(&o, &r, &t);
            run_pipe(&r, &veh, NAN, &res); /* NaN: the vehicle's 85 kg = o.payload_kg */
            double em = (res.metrics.meas_wh_per_km - t.wh_per_km) / t.wh_per_km * 100.0;
            double es = (res.metrics.sim_wh_per_km - t.wh_per_km) / t.wh_per_km * 100.0;
            ck_assert_msg(fabs(em) < 0.2, "kind %d seed %d: measured off by %.3f %%", kind, seed,
                          em);
            double lim = kind == SYNTH_CITY ? 1.5 : 1.0;
            ck_assert_msg(fabs(es) < lim, "kind %d seed %d: simulated off by %.3f %%", kind,
                          seed, es);
            if (kind == SYNTH_CITY)
                city_abs += fabs(es);
            trip_raw_free(&r);
        }
    }
    ck_assert_msg(city_abs / 6.0 < 1.0, "city mean |error| %.3f %%", city_abs / 6.0);
    pipeline_result_free(&res);
}
END_TEST

/*
 * Hidden effects.
 *  - aux_power_delta_w = 100 W adds 100 W to every one of the n samples:
 *    truth Wh - base Wh = 100 n / 3600, so
 *    wh_per_km - base_wh_per_km = 100 n / 3600 / distance_km (1e-9 relative).
 *  - inertial_mass_kg = 20: extra force 20 a on every accelerating second;
 *    with the backward scheme the wheel work rises by 20/2 sum (Δv)^2 > 0
 *    (rest to rest), so the truth exceeds the base. A profile carrying the
 *    same effect (smoothing off) reproduces the measured power (RMSE <
 *    0.05 W), the plain profile the base Wh/km (1e-3).
 */
START_TEST(test_hidden_effects)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    o.seed = 3;
    o.effects.aux_power_delta_w = 100.0;
    trip_raw r;
    synth_truth t;
    gen(&o, &r, &t);
    NEAR(t.wh_per_km - t.base_wh_per_km, 100.0 * t.duration_s / 3600.0 / t.distance_km,
         1e-9 * t.wh_per_km);
    trip_raw_free(&r);

    synth_options_default(&o);
    o.seed = 3;
    o.effects.inertial_mass_kg = 20.0;
    gen(&o, &r, &t);
    ck_assert_msg(t.wh_per_km > t.base_wh_per_km, "truth %.4f <= base %.4f", t.wh_per_km,
                  t.base_wh_per_km);
    pipeline_result res;
    pipeline_result_init(&res);
    run_pipe(&r, &veh_off, o.payload_kg, &res);
    NEAR(res.metrics.sim_wh_per_km, t.base_wh_per_km, 1e-3 * t.base_wh_per_km);
    vehicle *fx = malloc(sizeof *fx);
    ck_assert_ptr_nonnull(fx);
    *fx = veh_off;
    fx->effects.inertial_mass_kg = 20.0;
    run_pipe(&r, fx, o.payload_kg, &res);
    double e = rmse(res.p_bat_w, res.ch.p_meas_w, res.ch.n);
    ck_assert_msg(e < 0.05, "RMSE %.4f W with the hidden effect modelled", e);
    NEAR(res.metrics.sim_wh_per_km, t.wh_per_km, 1e-3 * t.wh_per_km);
    free(fx);
    pipeline_result_free(&res);
    trip_raw_free(&r);

    /* the vehicle's own effects are ignored by the generator */
    synth_options_default(&o);
    o.seed = 3;
    trip_raw a, b;
    synth_truth ta, tb;
    gen(&o, &a, &ta);
    veh.effects.inertial_mass_kg = 50.0;
    gen(&o, &b, &tb);
    ck_assert_int_eq(memcmp(&ta, &tb, sizeof ta), 0);
    ck_assert_int_eq(memcmp(a.ch[TRIP_CH_CURR], b.ch[TRIP_CH_CURR], a.n * sizeof(double)), 0);
    trip_raw_free(&a);
    trip_raw_free(&b);
}
END_TEST

/*
 * White current noise of sigma = 2 A (same seed, so the ride is the same and
 * only the current changes). Per sample ΔI = noise + the difference of two
 * 1e-4 A roundings (|.| <= 1e-4 A). Then:
 *   - std of ΔI = 2 A within 10 % (n = 1801: the standard error of a sample
 *     std is sigma / sqrt(2n) = 1.7 %, so 10 % is 6 standard errors);
 *   - ΔE = sum V ΔI dt has standard deviation sigma sqrt(sum V^2) dt; the
 *     measured energy moves by less than 5 of those plus the rounding bound
 *     sum V x 1e-4 A dt;
 *   - the truth (before noise) and every other channel are unchanged.
 */
START_TEST(test_current_noise)
{
    setup();
    synth_options o;
    synth_options_default(&o);
    o.seed = 11;
    trip_raw a, b;
    synth_truth ta, tb;
    gen(&o, &a, &ta);
    o.noise_a = 2.0;
    gen(&o, &b, &tb);
    ck_assert_int_eq(memcmp(&ta, &tb, sizeof ta), 0);
    static const trip_channel same[6] = {TRIP_CH_TIME, TRIP_CH_LAT, TRIP_CH_LON,
                                         TRIP_CH_ALT,  TRIP_CH_RPM, TRIP_CH_VOLT};
    for (int c = 0; c < 6; c++)
        ck_assert_int_eq(memcmp(a.ch[same[c]], b.ch[same[c]], a.n * sizeof(double)), 0);
    size_t n = a.n;
    double sum = 0.0, sum2 = 0.0, sv2 = 0.0, sv = 0.0;
    for (size_t k = 0; k < n; k++) {
        double d = b.ch[TRIP_CH_CURR][k] - a.ch[TRIP_CH_CURR][k];
        double v = a.ch[TRIP_CH_VOLT][k];
        sum += d;
        sum2 += d * d;
        sv2 += v * v;
        sv += v;
    }
    double mean = sum / (double)n;
    double sd = sqrt(sum2 / (double)n - mean * mean);
    NEAR(sd, 2.0, 0.2);
    NEAR(mean, 0.0, 5.0 * 2.0 / sqrt((double)n));

    pipeline_result ra, rb;
    pipeline_result_init(&ra);
    pipeline_result_init(&rb);
    run_pipe(&a, &veh, NAN, &ra);
    run_pipe(&b, &veh, NAN, &rb);
    double de_j = (rb.metrics.meas_wh - ra.metrics.meas_wh) * 3600.0;
    double bound = 5.0 * 2.0 * sqrt(sv2) + sv * 1e-4;
    ck_assert_msg(fabs(de_j) < bound, "noise moved the measured energy by %.1f J (bound %.1f J)",
                  de_j, bound);
    /* noise touches only the measured power: the simulation is identical */
    ck_assert_int_eq(memcmp(ra.p_bat_w, rb.p_bat_w, n * sizeof(double)), 0);
    pipeline_result_free(&ra);
    pipeline_result_free(&rb);
    trip_raw_free(&a);
    trip_raw_free(&b);
}
END_TEST

static Suite *synth_suite(void)
{
    Suite *s = suite_create("synth");
    TCase *tg = tcase_create("generator");
    tcase_add_test(tg, test_deterministic);
    tcase_add_test(tg, test_invalid_options);
    tcase_add_test(tg, test_ride_shape);
    tcase_add_test(tg, test_track_and_terrain);
    suite_add_tcase(s, tg);
    TCase *tp = tcase_create("pipeline");
    tcase_set_timeout(tp, 30);
    tcase_add_test(tp, test_pipeline_reproduces_truth);
    tcase_add_test(tp, test_pipeline_default_profile_accuracy);
    tcase_add_test(tp, test_hidden_effects);
    tcase_add_test(tp, test_current_noise);
    suite_add_tcase(s, tp);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(synth_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed != 0;
}
