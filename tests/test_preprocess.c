/*
 * test_preprocess.c - Check suite for core/preprocess (model.md section 4).
 *
 * Trips are built by hand as trip_raw channels; every expected 1 Hz value is
 * worked out in the comments (bin means, interpolation, haversine distances,
 * slopes). Smoothing is switched off (sigma 0) except where the test is about
 * smoothing.
 */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "preprocess.h"
#include "tripio.h"
#include "vehicle.h"

#define NEAR(got, want, tol)                                                            \
    do {                                                                                \
        double g_ = (got), w_ = (want), t_ = (tol);                                     \
        ck_assert_msg(fabs(g_ - w_) <= t_, "%s = %.12g, expected %.12g (tol %.3g)", #got, \
                      g_, w_, t_);                                                      \
    } while (0)
#define PI 3.14159265358979323846
#define R_EARTH 6371008.8
#define HAS_WARN(c, w) (((c)->warnings >> (w)) & 1u)

static vehicle veh;

/* default vehicle with every smoothing off */
static void veh_unsmoothed(void)
{
    vehicle_default(&veh);
    veh.preprocess.speed_sigma_s = 0.0;
    veh.preprocess.distance_sigma_s = 0.0;
    veh.preprocess.elevation_sigma_s = 0.0;
}

/* raw trip with the given channels and n samples (values to be filled) */
static void raw_make(trip_raw *r, size_t n, const trip_channel *chs, size_t nch)
{
    trip_raw_init(r);
    for (size_t c = 0; c < nch; c++)
        ck_assert_int_eq(trip_raw_add_channel(r, chs[c]), TW_OK);
    ck_assert_int_eq(trip_raw_reserve(r, n), TW_OK);
    r->n = n;
    for (size_t c = 0; c < nch; c++)
        for (size_t i = 0; i < n; i++)
            r->ch[chs[c]][i] = NAN;
}

static void run_ok(const trip_raw *r, trip_channels *c)
{
    tw_error err;
    tw_status st = preprocess_run(r, &veh, NULL, NULL, c, &err);
    ck_assert_msg(st == TW_OK, "preprocess_run: %s (%s)", tw_strerror(st), err.message);
}

/* ---- haversine (4.2) ------------------------------------------------------- */

/*
 * 1 degree of latitude = R pi / 180 = 6371008.8 x 0.0174532925 = 111195.08 m;
 * a quarter meridian (equator to pole) = R pi / 2 = 10007557.2 m; 1 degree of
 * longitude on the equator = 111195.08 m; London (51.5074 N, 0.1278 W) to
 * Paris (48.8566 N, 2.3522 E) is about 344 km (343.9 km on the WGS84 ellipsoid),
 * New York (40.7128 N, 74.0060 W) to Los Angeles (34.0522 N, 118.2437 W)
 * about 3944 km: a sphere is within 0.5 % of both.
 */
START_TEST(test_haversine)
{
    NEAR(preprocess_haversine_m(0, 0, 1, 0), 111195.0, 1.0);
    NEAR(preprocess_haversine_m(0, 0, 1, 0), R_EARTH * PI / 180.0, 1e-6);
    NEAR(preprocess_haversine_m(10, 20, 11, 20), R_EARTH * PI / 180.0, 1e-6);
    NEAR(preprocess_haversine_m(0, 0, 0, 1), R_EARTH * PI / 180.0, 1e-6);
    NEAR(preprocess_haversine_m(0, 0, 90, 0), R_EARTH * PI / 2.0, 1e-3);
    NEAR(preprocess_haversine_m(0, 0, 90, 0), 10007557.0, 1.0);
    /* antipodes: half a great circle */
    NEAR(preprocess_haversine_m(0, 0, 0, 180), R_EARTH * PI, 1e-3);
    NEAR(preprocess_haversine_m(51.5074, -0.1278, 48.8566, 2.3522), 344000.0, 0.005 * 344000.0);
    NEAR(preprocess_haversine_m(40.7128, -74.0060, 34.0522, -118.2437), 3944000.0,
         0.005 * 3944000.0);
    /* symmetric, and 0 for a point with itself */
    NEAR(preprocess_haversine_m(48.8566, 2.3522, 51.5074, -0.1278),
         preprocess_haversine_m(51.5074, -0.1278, 48.8566, 2.3522), 1e-6);
    NEAR(preprocess_haversine_m(-1.2921, 36.8219, -1.2921, 36.8219), 0.0, 0.0);
    /* 1e-4 degree of longitude at 60 deg latitude: R cos(60) pi/180 1e-4 = 5.5598 m
     * (small-distance limit, error ~1e-9 relative) */
    NEAR(preprocess_haversine_m(60, 10, 60, 10.0001), R_EARTH * 0.5 * PI / 180.0 * 1e-4, 1e-6);
}
END_TEST

/* ---- Gaussian kernels and smoothing (4.5) ---------------------------------- */

/* length 6 sigma + 1, sum 1, symmetric, w[h+d]/w[h] = exp(-d^2 / (2 sigma^2)) */
START_TEST(test_gaussian_kernel)
{
    static const double sig[3] = {1.0, 4.0, 10.0};
    static const size_t len[3] = {7, 25, 61};
    double w[128];
    for (int k = 0; k < 3; k++) {
        size_t n = preprocess_gaussian_kernel(sig[k], w, 128);
        ck_assert_uint_eq(n, len[k]);
        size_t h = n / 2;
        double sum = 0.0;
        for (size_t i = 0; i < n; i++) {
            sum += w[i];
            NEAR(w[i], w[n - 1 - i], 1e-17);
            double d = (double)i - (double)h;
            NEAR(w[i] / w[h], exp(-d * d / (2.0 * sig[k] * sig[k])), 1e-14);
        }
        NEAR(sum, 1.0, 1e-14);
        /* peak is the largest weight */
        for (size_t i = 0; i < n; i++)
            ck_assert(w[i] <= w[h]);
    }
    /* sigma 1: w0 = 1 / (1 + 2(e^-0.5 + e^-2 + e^-4.5))
     *          = 1 / (1 + 2 (0.606531 + 0.135335 + 0.011109)) = 1 / 2.505950 = 0.399050 */
    ck_assert_uint_eq(preprocess_gaussian_kernel(1.0, w, 128), 7);
    NEAR(w[3], 0.399050, 1e-6);
    /* off, or too small a buffer */
    ck_assert_uint_eq(preprocess_gaussian_kernel(0.0, w, 128), 0);
    ck_assert_uint_eq(preprocess_gaussian_kernel(-1.0, w, 128), 0);
    ck_assert_uint_eq(preprocess_gaussian_kernel(10.0, w, 60), 0);
}
END_TEST

/*
 * Smoothing: a constant stays constant everywhere (the truncated kernel is
 * renormalised at the ends); a ramp x[i] = i stays a ramp where the kernel
 * fits (symmetric kernel); at i = 0 with sigma 1 the renormalised half
 * kernel gives sum_{d=0..3} w(d) d / sum_{d=0..3} w(d) with w(d) = e^{-d^2/2}:
 * (0.606531 + 0.270671 + 0.033327) / (1 + 0.606531 + 0.135335 + 0.011109)
 * = 0.910528 / 1.752975 = 0.519419.
 */
START_TEST(test_smooth)
{
    double x[40], y[40];
    for (int i = 0; i < 40; i++)
        x[i] = 3.25;
    static const double sig[3] = {1.0, 4.0, 10.0};
    for (int k = 0; k < 3; k++) {
        preprocess_smooth(x, 40, sig[k], y);
        for (int i = 0; i < 40; i++)
            NEAR(y[i], 3.25, 1e-13);
    }
    /* shorter than the kernel: still constant */
    preprocess_smooth(x, 5, 10.0, y);
    for (int i = 0; i < 5; i++)
        NEAR(y[i], 3.25, 1e-13);
    for (int i = 0; i < 40; i++)
        x[i] = (double)i;
    preprocess_smooth(x, 40, 4.0, y);
    for (int i = 12; i < 28; i++)
        NEAR(y[i], (double)i, 1e-12);
    preprocess_smooth(x, 40, 1.0, y);
    double w1 = exp(-0.5), w2 = exp(-2.0), w3 = exp(-4.5);
    NEAR(y[0], (w1 + 2 * w2 + 3 * w3) / (1 + w1 + w2 + w3), 1e-12);
    NEAR(y[0], 0.519419, 1e-6);
    NEAR(y[39], 39.0 - (w1 + 2 * w2 + 3 * w3) / (1 + w1 + w2 + w3), 1e-12);
    /* sigma 0 copies */
    preprocess_smooth(x, 40, 0.0, y);
    ck_assert_int_eq(memcmp(x, y, sizeof x), 0);
}
END_TEST

/* ---- resampling (4.3) -------------------------------------------------------- */

/*
 * 10 Hz log, t = k/10 s (k = 0..30), speed_kmh = 10 t^2. 1 Hz bins
 * [g - 0.5, g + 0.5):
 *   g = 0: t = 0 .. 0.4, sum t^2 = 0.30, mean 0.06 -> 0.6 km/h
 *   g = 1: t = 0.5 .. 1.4, sum t^2 = 9.85, mean 0.985 -> 9.85 km/h
 *          (a point sample at t = 1 would give 10: the mean is what is asked)
 *   g = 2: t = 1.5 .. 2.4, sum t^2 = 38.85, mean 3.885 -> 38.85 km/h
 *   g = 3: t = 2.5 .. 3.0, sum t^2 = 45.55, mean 7.591667 -> 75.91667 km/h
 */
START_TEST(test_resample_10hz)
{
    veh_unsmoothed();
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    trip_raw r;
    raw_make(&r, 31, chs, 2);
    for (int k = 0; k <= 30; k++) {
        double t = k / 10.0;
        r.ch[TRIP_CH_TIME][k] = t;
        r.ch[TRIP_CH_SPEED][k] = 10.0 * t * t;
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 4);
    static const double kmh[4] = {0.6, 9.85, 38.85, 45.55 / 6.0 * 10.0};
    for (int k = 0; k < 4; k++) {
        NEAR(c.time_s[k], (double)k, 0.0);
        NEAR(c.speed_mps[k], kmh[k] / 3.6, 1e-12);
    }
    NEAR(c.dt_s, 1.0, 0.0);
    ck_assert(HAS_WARN(&c, PP_WARN_DOWNSAMPLED));
    ck_assert(!HAS_WARN(&c, PP_WARN_UPSAMPLED));
    ck_assert(HAS_WARN(&c, PP_WARN_SPEED_FROM_GPS_SPEED));
    ck_assert_uint_eq(c.n_segments, 1);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * 0.2 Hz log: (0 s, 0 km/h), (5 s, 50), (10 s, 20): linear interpolation on
 * whole seconds: 0, 10, 20, 30, 40, 50, 44, 38, 32, 26, 20 km/h.
 */
START_TEST(test_resample_slow)
{
    veh_unsmoothed();
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    trip_raw r;
    raw_make(&r, 3, chs, 2);
    static const double t[3] = {0, 5, 10}, s[3] = {0, 50, 20};
    memcpy(r.ch[TRIP_CH_TIME], t, sizeof t);
    memcpy(r.ch[TRIP_CH_SPEED], s, sizeof s);
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 11);
    static const double kmh[11] = {0, 10, 20, 30, 40, 50, 44, 38, 32, 26, 20};
    for (int k = 0; k < 11; k++)
        NEAR(c.speed_mps[k], kmh[k] / 3.6, 1e-12);
    ck_assert(HAS_WARN(&c, PP_WARN_UPSAMPLED));
    ck_assert_uint_eq(c.n_segments, 1);
    /* without GPS the per-second distance is v dt (0 at the segment start) */
    NEAR(c.dist_m[0], 0.0, 0.0);
    NEAR(c.dist_m[3], 30.0 / 3.6, 1e-12);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * A gap longer than max_gap_s (30 s): 1 Hz at t = 0..10 and t = 50..60,
 * speed_kmh = t. The 39 seconds 11..49 are dropped (22 samples remain), the
 * sample at 50 s starts segment 2 (no interpolation across), gap_split is
 * warned. A gap of exactly 30 s (t = 0..10, 40..50) is interpolated:
 * 51 samples, speed at 25 s = 25 km/h, one segment.
 */
START_TEST(test_gap_split)
{
    veh_unsmoothed();
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    trip_raw r;
    raw_make(&r, 22, chs, 2);
    for (int k = 0; k < 22; k++) {
        double t = k < 11 ? (double)k : 39.0 + (double)k; /* 11 -> 50 */
        r.ch[TRIP_CH_TIME][k] = t;
        r.ch[TRIP_CH_SPEED][k] = t;
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 22);
    ck_assert_uint_eq(c.n_segments, 2);
    ck_assert(HAS_WARN(&c, PP_WARN_GAP_SPLIT));
    for (int k = 0; k < 22; k++) {
        double t = k < 11 ? (double)k : 39.0 + (double)k;
        NEAR(c.time_s[k], t, 0.0);
        NEAR(c.speed_mps[k], t / 3.6, 1e-12);
        ck_assert_int_eq(c.seg_start[k], k == 0 || k == 11);
    }
    NEAR(c.dist_m[11], 0.0, 0.0); /* no distance across the gap */

    /* the same with smoothing on: each segment is smoothed on its own, so the
     * ramp's values near the cut are not pulled across the gap (the end
     * renormalisation keeps them on their own side): speed at 50 s stays
     * >= 50 km/h, at 10 s stays <= 10 km/h */
    vehicle_default(&veh);
    run_ok(&r, &c);
    ck_assert(c.speed_mps[11] >= 50.0 / 3.6 - 1e-12);
    ck_assert(c.speed_mps[10] <= 10.0 / 3.6 + 1e-12);

    /* a gap of exactly max_gap_s is interpolated */
    veh_unsmoothed();
    for (int k = 0; k < 22; k++) {
        double t = k < 11 ? (double)k : 29.0 + (double)k; /* 11 -> 40 */
        r.ch[TRIP_CH_TIME][k] = t;
        r.ch[TRIP_CH_SPEED][k] = t;
    }
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 51);
    ck_assert_uint_eq(c.n_segments, 1);
    ck_assert(!HAS_WARN(&c, PP_WARN_GAP_SPLIT));
    NEAR(c.speed_mps[25], 25.0 / 3.6, 1e-12);
    /* and a shorter max_gap_s splits it */
    veh.preprocess.max_gap_s = 20.0;
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 22);
    ck_assert_uint_eq(c.n_segments, 2);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/* ---- slope (4.6) ---------------------------------------------------------------- */

/*
 * 36 km/h = 10 m/s without GPS: Δx = 10 m per second (0 at sample 0).
 * alt = {100, 101, 102, 107, 108, 111, 111, 107, 104, 104}:
 *   Δh = {0, 1, 1, 5, 1, 3, 0, -4, -3, 0}
 *   θ  = {0 (Δx = 0), atan 0.1, atan 0.1, atan 0.5 = 26.6 deg > 19 -> 0,
 *         atan 0.1, atan 0.3 = 16.7 deg (kept), 0, atan -0.4 = -21.8 deg -> 0,
 *         atan -0.3, 0}; two outliers.
 */
START_TEST(test_slope_outliers)
{
    veh_unsmoothed();
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_ALT};
    static const double alt[10] = {100, 101, 102, 107, 108, 111, 111, 107, 104, 104};
    trip_raw r;
    raw_make(&r, 10, chs, 3);
    for (int k = 0; k < 10; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_SPEED][k] = 36.0;
        r.ch[TRIP_CH_ALT][k] = alt[k];
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 10);
    const double a1 = atan(0.1), a3 = atan(0.3);
    const double th[10] = {0, a1, a1, 0, a1, a3, 0, 0, -a3, 0};
    for (int k = 0; k < 10; k++) {
        NEAR(c.slope_rad[k], th[k], 1e-12);
        NEAR(c.elev_m[k], alt[k], 1e-12);
        NEAR(c.dist_m[k], k ? 10.0 : 0.0, 1e-12);
    }
    ck_assert_uint_eq(c.n_slope_outliers, 2);
    ck_assert(HAS_WARN(&c, PP_WARN_SLOPE_OUTLIERS));
    ck_assert(!HAS_WARN(&c, PP_WARN_NO_ELEVATION));
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * Standstill: Δx < 0.1 m -> θ = 0, and not counted as an outlier.
 *   speed 0 with Δh = 1 m (atan(1/0) would be 90 deg): θ = 0;
 *   0.18 km/h = 0.05 m/s, Δh = 0.01 m (θ would be 11.3 deg): Δx = 0.05 < 0.1: 0;
 *   0.72 km/h = 0.2 m/s, Δh = 0.01 m: θ = atan(0.05).
 */
START_TEST(test_slope_standstill)
{
    veh_unsmoothed();
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_ALT};
    static const double spd[7] = {0, 0, 0, 0.18, 0.18, 0.72, 0.72};
    static const double alt[7] = {50, 51, 52, 52.01, 52.02, 52.03, 52.04};
    trip_raw r;
    raw_make(&r, 7, chs, 3);
    for (int k = 0; k < 7; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_SPEED][k] = spd[k];
        r.ch[TRIP_CH_ALT][k] = alt[k];
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    for (int k = 0; k < 5; k++)
        NEAR(c.slope_rad[k], 0.0, 0.0);
    NEAR(c.slope_rad[5], atan(0.01 / 0.2), 1e-9);
    NEAR(c.slope_rad[6], atan(0.01 / 0.2), 1e-9);
    ck_assert_uint_eq(c.n_slope_outliers, 0);
    ck_assert(!HAS_WARN(&c, PP_WARN_SLOPE_OUTLIERS));
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * A constant 5 % grade at a constant 36 km/h with the DEFAULT smoothing:
 * Δh = 0.5 m and Δx = 10 m every second but the first (0, segment start).
 * Smoothing a constant keeps it, so once neither kernel reaches sample 0
 * (k > 30 for σ = 10, k > 12 for σ = 4) θ = atan(0.05) exactly; near the
 * start it is biased (the stop-and-start bias of model.md section 4).
 */
START_TEST(test_slope_constant_grade_smoothed)
{
    vehicle_default(&veh);
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_ALT};
    trip_raw r;
    raw_make(&r, 100, chs, 3);
    for (int k = 0; k < 100; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_SPEED][k] = 36.0;
        r.ch[TRIP_CH_ALT][k] = 100.0 + 0.5 * k;
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 100);
    for (int k = 31; k < 100; k++)
        NEAR(c.slope_rad[k], atan(0.05), 1e-12);
    for (int k = 0; k < 100; k++)
        NEAR(c.speed_mps[k], 10.0, 1e-12);
    ck_assert(fabs(c.slope_rad[3] - atan(0.05)) > 1e-4);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * Grade over distance (preprocess slope_sigma_m, docs/model.md): a constant
 * 5 % grade at 36 km/h, a 60 s stop, then on again. Speed comes from the
 * speed column and there is no GPS, so the path is v dt: x = 10 k m up to
 * k = 99, 990 m during the stop (k = 100..159), 990 + 10 (k - 159) after.
 * Altitude is 100 + 0.05 x while moving; during the stop it reads 0.8 m too
 * high for 30 s, then 0.8 m too low for 30 s (altitude noise while standing).
 * Every stop sample sits at the same x, so their deviations enter the
 * weighted line as one point with zero total deviation: the line through the
 * samples within 3 sigma = 150 m is exactly the road's, and theta =
 * atan(0.05) at every moving second (1e-12). Standing seconds get theta = 0
 * (dx < 0.1 m). The time-domain default (dh over 10 s, dx over 4 s) turns
 * the same stop into grade errors above 0.005 rad next to the stop.
 */
static void stop_trip(trip_raw *r)
{
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_ALT};
    raw_make(r, 260, chs, 3);
    for (int k = 0; k < 260; k++) {
        int moving = k < 100 || k >= 160;
        double x = k < 100 ? 10.0 * k : k < 160 ? 990.0 : 990.0 + 10.0 * (k - 159);
        r->ch[TRIP_CH_TIME][k] = k;
        r->ch[TRIP_CH_SPEED][k] = moving ? 36.0 : 0.0;
        r->ch[TRIP_CH_ALT][k] = 100.0 + 0.05 * x + (moving ? 0.0 : k < 130 ? 0.8 : -0.8);
    }
}

START_TEST(test_slope_over_distance_stop)
{
    veh_unsmoothed();
    veh.preprocess.slope_sigma_m = 50.0;
    trip_raw r;
    stop_trip(&r);
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 260);
    for (int k = 1; k < 260; k++) {
        if (k >= 100 && k < 160)
            NEAR(c.slope_rad[k], 0.0, 0.0);
        else
            NEAR(c.slope_rad[k], atan(0.05), 1e-12);
    }
    /* the same trip through model.md section 4's time-domain defaults */
    vehicle_default(&veh);
    veh.preprocess.speed_sigma_s = 0.0;
    run_ok(&r, &c);
    double worst = 0.0;
    for (int k = 80; k < 180; k++)
        if (k < 100 || k >= 160)
            worst = fmax(worst, fabs(c.slope_rad[k] - atan(0.05)));
    ck_assert_msg(worst > 0.005, "time-domain grade error next to the stop %g", worst);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * A Gaussian-weighted line through h = A sin(k x) estimates the slope at x0 as
 * E[u h(x0 + u)] / E[u^2] = A cos(k x0) E[u sin(k u)] / E[u^2] with u the
 * kernel's distance (dense sampling). For the untruncated kernel that is
 * k A cos(k x0) exp(-k^2 sigma^2 / 2); the kernel stops at 3 sigma, so with
 * the truncated normal's moments M2 = 0.97071, M4 = 2.67281, M6 = 11.2102
 * (in sigma units: erf and the normal density at 3) the series
 * sin(ku) = ku - (ku)^3/6 + (ku)^5/120 gives the attenuation
 * 1 - (k sigma)^2 M4 / (6 M2) + (k sigma)^4 M6 / (120 M2). A 1 km wave of
 * 10 m amplitude at 2 m/s (2 m steps against sigma = 50 m): k sigma = 0.31416,
 * attenuation 0.95565 (0.95185 untruncated). Samples 3 sigma from the ends.
 */
START_TEST(test_slope_over_distance_wave)
{
    veh_unsmoothed();
    veh.preprocess.slope_sigma_m = 50.0;
    const double A = 10.0, kw = 2.0 * PI / 1000.0, sig = 50.0;
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_ALT};
    trip_raw r;
    raw_make(&r, 2000, chs, 3);
    for (int k = 0; k < 2000; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_SPEED][k] = 7.2;
        r.ch[TRIP_CH_ALT][k] = A * sin(kw * 2.0 * k);
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    const double z = 3.0, phi = exp(-z * z / 2.0) / sqrt(2.0 * PI), P = erf(z / sqrt(2.0));
    const double m2 = P - 2.0 * z * phi, m4 = 3.0 * P - 2.0 * phi * (z * z * z + 3.0 * z);
    const double m6 = 15.0 * P - 2.0 * phi * (pow(z, 5) + 5.0 * z * z * z + 15.0 * z);
    const double ks = kw * sig;
    const double att = 1.0 - ks * ks * m4 / (6.0 * m2) + pow(ks, 4) * m6 / (120.0 * m2);
    NEAR(att, 0.95565, 1e-5);
    for (int k = 75; k < 2000 - 75; k++) {
        double want = atan(A * kw * att * cos(kw * 2.0 * k));
        NEAR(c.slope_rad[k], want, 1e-3 * A * kw);
    }
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * The grade over distance takes the unsmoothed distance, so smoothing the
 * per-second distance (sigma 4 s) leaves a constant 5 % grade exact at every
 * second: dh = grade x the smoothed dx, and step 6 gives atan(grade) back.
 * (Built from the smoothed distance, the first ~20 s read 5 % too steep.)
 */
START_TEST(test_slope_over_distance_smoothed_dx)
{
    veh_unsmoothed();
    veh.preprocess.distance_sigma_s = 4.0;
    veh.preprocess.slope_sigma_m = 50.0;
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_ALT};
    trip_raw r;
    raw_make(&r, 200, chs, 3);
    for (int k = 0; k < 200; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_SPEED][k] = 36.0;
        r.ch[TRIP_CH_ALT][k] = 100.0 + 0.5 * k; /* x = 10 k m */
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    for (int k = 1; k < 200; k++)
        NEAR(c.slope_rad[k], atan(0.05), 1e-12);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/* A DEM without a value (NaN, status 0) for part of the track: no slope is
 * NaN. Over time, the seconds whose dh is NaN get grade 0 and count as
 * outliers; over distance the line leaves those seconds out and they get
 * grade 0, the others keep the grade of test_elevation_callback (alt = 1e4
 * lat). */
static int dem_holes(void *ctx, double lat, double lon, double *alt)
{
    (void)ctx;
    (void)lon;
    *alt = lat > 2.5e-4 && lat < 4.5e-4 ? NAN : 1e4 * lat;
    return 0;
}

START_TEST(test_slope_dem_holes)
{
    veh_unsmoothed();
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_LAT, TRIP_CH_LON};
    trip_raw r;
    raw_make(&r, 8, chs, 3);
    for (int k = 0; k < 8; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_LAT][k] = 1e-4 * k;
        r.ch[TRIP_CH_LON][k] = 36.8;
    }
    trip_channels c;
    trip_channels_init(&c);
    double dx = R_EARTH * PI / 180.0 * 1e-4;
    for (int pass = 0; pass < 2; pass++) {
        veh.preprocess.slope_sigma_m = pass ? 20.0 : 0.0;
        ck_assert_int_eq(preprocess_run(&r, &veh, dem_holes, NULL, &c, NULL), TW_OK);
        for (int k = 0; k < 8; k++)
            ck_assert_msg(isfinite(c.slope_rad[k]), "pass %d: slope[%d] is not finite", pass, k);
        if (!pass)
            ck_assert_msg(c.n_slope_outliers > 0, "%zu outliers", c.n_slope_outliers);
        if (pass) /* seconds 3 and 4 have no elevation; the line through the rest */
            for (int k = 1; k < 8; k++)
                NEAR(c.slope_rad[k], k == 3 || k == 4 ? 0.0 : atan(1.0 / dx), 1e-9);
    }
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/* slope_sigma_m is a profile setting: read, written back, range-checked. */
START_TEST(test_slope_sigma_m_profile)
{
    vehicle *v = malloc(sizeof *v);
    ck_assert_ptr_nonnull(v);
    tw_error err;
    static const char ok[] = "{\"id\":\"x\",\"preprocess\":{\"slope_sigma_m\":75}}";
    ck_assert_int_eq(vehicle_from_json_text(v, ok, sizeof ok - 1, &err), TW_OK);
    NEAR(v->preprocess.slope_sigma_m, 75.0, 0.0);
    NEAR(v->preprocess.elevation_sigma_s, 10.0, 0.0); /* the others keep their defaults */
    cJSON *o = NULL;
    ck_assert_int_eq(vehicle_to_json(v, &o), TW_OK);
    const cJSON *pp = cJSON_GetObjectItemCaseSensitive(o, "preprocess");
    NEAR(cJSON_GetObjectItemCaseSensitive(pp, "slope_sigma_m")->valuedouble, 75.0, 0.0);
    cJSON_Delete(o);
    static const char neg[] = "{\"id\":\"x\",\"preprocess\":{\"slope_sigma_m\":-1}}";
    ck_assert_int_eq(vehicle_from_json_text(v, neg, sizeof neg - 1, &err), TW_ERANGE);
    ck_assert_str_eq(err.column, "slope_sigma_m");
    static const char big[] = "{\"id\":\"x\",\"preprocess\":{\"slope_sigma_m\":1001}}";
    ck_assert_int_eq(vehicle_from_json_text(v, big, sizeof big - 1, &err), TW_ERANGE);
    /* below 1 m the window holds one second: rejected rather than silently flat */
    static const char tiny[] = "{\"id\":\"x\",\"preprocess\":{\"slope_sigma_m\":0.5}}";
    ck_assert_int_eq(vehicle_from_json_text(v, tiny, sizeof tiny - 1, &err), TW_ERANGE);
    /* a profile stored before the doctor fitted drag >= 0 still loads */
    static const char drag[] = "{\"id\":\"x\",\"effects\":{\"drag_torque_nm\":-0.3}}";
    ck_assert_int_eq(vehicle_from_json_text(v, drag, sizeof drag - 1, &err), TW_OK);
    NEAR(v->effects.drag_torque_nm, -0.3, 0.0);
    free(v);
}
END_TEST

/* Elevation from a DEM callback when the log has none: alt = 1e4 x lat, the
 * track goes north 1e-4 deg/s, so Δh = 1 m and Δx = 11.119508 m per second:
 * θ = atan(1 / 11.119508). A failing callback means flat + no_elevation. */
static int dem_lat(void *ctx, double lat, double lon, double *alt)
{
    (void)lon;
    (*(int *)ctx)++;
    *alt = 1e4 * lat;
    return 0;
}

static int dem_fail(void *ctx, double lat, double lon, double *alt)
{
    (void)ctx;
    (void)lat;
    (void)lon;
    (void)alt;
    return -1;
}

START_TEST(test_elevation_callback)
{
    veh_unsmoothed();
    static const trip_channel chs[3] = {TRIP_CH_TIME, TRIP_CH_LAT, TRIP_CH_LON};
    trip_raw r;
    raw_make(&r, 6, chs, 3);
    for (int k = 0; k < 6; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_LAT][k] = 1e-4 * k;
        r.ch[TRIP_CH_LON][k] = 36.8;
    }
    trip_channels c;
    trip_channels_init(&c);
    int calls = 0;
    ck_assert_int_eq(preprocess_run(&r, &veh, dem_lat, &calls, &c, NULL), TW_OK);
    ck_assert_int_eq(calls, 6);
    ck_assert(!HAS_WARN(&c, PP_WARN_NO_ELEVATION));
    double dx = R_EARTH * PI / 180.0 * 1e-4;
    for (int k = 1; k < 6; k++) {
        NEAR(c.dist_m[k], dx, 1e-6);
        NEAR(c.slope_rad[k], atan(1.0 / dx), 1e-6);
    }
    ck_assert_int_eq(preprocess_run(&r, &veh, dem_fail, NULL, &c, NULL), TW_OK);
    ck_assert(HAS_WARN(&c, PP_WARN_NO_ELEVATION));
    for (int k = 0; k < 6; k++)
        NEAR(c.slope_rad[k], 0.0, 0.0);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/* ---- speed source (4.4) ---------------------------------------------------------- */

/*
 * motor rpm first: v = pi r_w rpm / (30 N) = pi x 0.2859 x 1000 / (30 x 56/11)
 * = 5.880949 m/s for 1000 rpm, even with a speed_kmh column (99 km/h) present;
 * else speed_kmh / 3.6; else the per-second GPS distance: 1e-4 deg of latitude
 * a second = 11.119508 m/s (0 at the first sample).
 */
START_TEST(test_speed_sources)
{
    veh_unsmoothed();
    static const trip_channel chs[5] = {TRIP_CH_TIME, TRIP_CH_RPM, TRIP_CH_SPEED, TRIP_CH_LAT,
                                        TRIP_CH_LON};
    trip_raw r;
    raw_make(&r, 5, chs, 5);
    for (int k = 0; k < 5; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_RPM][k] = 1000.0;
        r.ch[TRIP_CH_SPEED][k] = 99.0;
        r.ch[TRIP_CH_LAT][k] = -1.0 + 1e-4 * k;
        r.ch[TRIP_CH_LON][k] = 36.8;
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    for (int k = 0; k < 5; k++)
        NEAR(c.speed_mps[k], PI * 0.2859 * 1000.0 / (30.0 * 56.0 / 11.0), 1e-12);
    NEAR(c.speed_mps[0], 5.880949, 1e-6);
    ck_assert(!HAS_WARN(&c, PP_WARN_SPEED_FROM_GPS_SPEED));
    ck_assert(!HAS_WARN(&c, PP_WARN_SPEED_FROM_DISTANCE));
    /* the per-second distance still comes from GPS */
    NEAR(c.dist_m[2], R_EARTH * PI / 180.0 * 1e-4, 1e-6);

    /* rpm column present but empty: the speed column */
    for (int k = 0; k < 5; k++)
        r.ch[TRIP_CH_RPM][k] = NAN;
    run_ok(&r, &c);
    for (int k = 0; k < 5; k++)
        NEAR(c.speed_mps[k], 99.0 / 3.6, 1e-12);
    ck_assert(HAS_WARN(&c, PP_WARN_SPEED_FROM_GPS_SPEED));

    /* neither: GPS distance */
    for (int k = 0; k < 5; k++)
        r.ch[TRIP_CH_SPEED][k] = NAN;
    run_ok(&r, &c);
    NEAR(c.speed_mps[0], 0.0, 0.0);
    for (int k = 1; k < 5; k++)
        NEAR(c.speed_mps[k], 11.119508, 1e-6);
    ck_assert(HAS_WARN(&c, PP_WARN_SPEED_FROM_DISTANCE));

    /* no source at all */
    for (int k = 0; k < 5; k++)
        r.ch[TRIP_CH_LAT][k] = NAN;
    tw_error err;
    ck_assert_int_eq(preprocess_run(&r, &veh, NULL, NULL, &c, &err), TW_ENODATA);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

START_TEST(test_negative_speed)
{
    veh_unsmoothed();
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    trip_raw r;
    raw_make(&r, 3, chs, 2);
    static const double t[3] = {0, 1, 2}, s[3] = {5, -3, 7};
    memcpy(r.ch[TRIP_CH_TIME], t, sizeof t);
    memcpy(r.ch[TRIP_CH_SPEED], s, sizeof s);
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    NEAR(c.speed_mps[1], 0.0, 0.0);
    NEAR(c.speed_mps[2], 7.0 / 3.6, 1e-12);
    ck_assert(HAS_WARN(&c, PP_WARN_NEGATIVE_SPEED));
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/* ---- measured power and warnings (4.7, 4.8) ---------------------------------------- */

START_TEST(test_warnings_minimal_log)
{
    veh_unsmoothed();
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    trip_raw r;
    raw_make(&r, 4, chs, 2);
    for (int k = 0; k < 4; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_SPEED][k] = 20.0;
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert(HAS_WARN(&c, PP_WARN_NO_ELEVATION));
    ck_assert(HAS_WARN(&c, PP_WARN_NO_MEASURED_POWER));
    ck_assert(HAS_WARN(&c, PP_WARN_NO_VOLTAGE));
    ck_assert_int_eq(c.has_p_meas, 0);
    ck_assert_int_eq(c.has_voltage, 0);
    for (int k = 0; k < 4; k++) {
        NEAR(c.elev_m[k], 0.0, 0.0);
        NEAR(c.slope_rad[k], 0.0, 0.0);
    }
    ck_assert_str_eq(preprocess_warning_code(PP_WARN_NO_ELEVATION), "no_elevation");
    ck_assert_str_eq(preprocess_warning_code(PP_WARN_NO_MEASURED_POWER), "no_measured_power");
    ck_assert_str_eq(preprocess_warning_code(PP_WARN_GAP_SPLIT), "gap_split");
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * P_meas = V I per raw sample, then resampled. 10 Hz, t = k/10 (k = 0..10),
 * V = 70 / 74 and I = 10 / 20 for even / odd k: V I = 700 / 1480.
 *   bin 0 (k = 0..4): 700, 1480, 700, 1480, 700 -> 5060 / 5 = 1012 W
 *        (the product of the bin means would be 71.6 x 14 = 1002.4 W)
 *   bin 1 (k = 5..10): three 1480 and three 700 -> 1090 W
 * voltage is the bin mean of V: 71.6 and 72 V.
 */
START_TEST(test_measured_power)
{
    veh_unsmoothed();
    static const trip_channel chs[4] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_VOLT,
                                        TRIP_CH_CURR};
    trip_raw r;
    raw_make(&r, 11, chs, 4);
    for (int k = 0; k <= 10; k++) {
        r.ch[TRIP_CH_TIME][k] = k / 10.0;
        r.ch[TRIP_CH_SPEED][k] = 30.0;
        r.ch[TRIP_CH_VOLT][k] = k % 2 ? 74.0 : 70.0;
        r.ch[TRIP_CH_CURR][k] = k % 2 ? 20.0 : 10.0;
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 2);
    ck_assert_int_eq(c.has_p_meas, 1);
    ck_assert_int_eq(c.has_voltage, 1);
    NEAR(c.p_meas_w[0], 1012.0, 1e-9);
    NEAR(c.p_meas_w[1], 1090.0, 1e-9);
    NEAR(c.voltage_v[0], 71.6, 1e-12);
    NEAR(c.voltage_v[1], 72.0, 1e-12);
    ck_assert(!HAS_WARN(&c, PP_WARN_NO_MEASURED_POWER));
    ck_assert(!HAS_WARN(&c, PP_WARN_NO_VOLTAGE));
    trip_raw_free(&r);

    /* the power column alone: P_meas = bat_power_w, no voltage */
    static const trip_channel chp[3] = {TRIP_CH_TIME, TRIP_CH_SPEED, TRIP_CH_POWER};
    raw_make(&r, 3, chp, 3);
    static const double p[3] = {500, -200, 1500};
    for (int k = 0; k < 3; k++) {
        r.ch[TRIP_CH_TIME][k] = k;
        r.ch[TRIP_CH_SPEED][k] = 30.0;
        r.ch[TRIP_CH_POWER][k] = p[k];
    }
    run_ok(&r, &c);
    ck_assert_int_eq(c.has_p_meas, 1);
    ck_assert_int_eq(c.has_voltage, 0);
    for (int k = 0; k < 3; k++)
        NEAR(c.p_meas_w[k], p[k], 0.0);
    ck_assert(HAS_WARN(&c, PP_WARN_NO_VOLTAGE));
    ck_assert(!HAS_WARN(&c, PP_WARN_NO_MEASURED_POWER));
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/* ---- order, duplicates, errors (4.1) ------------------------------------------------ */

/* times {2, 0, 3, 1} with speed_kmh = 10 t: sorted, v = {0, 10, 20, 30} / 3.6 */
START_TEST(test_unsorted)
{
    veh_unsmoothed();
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    trip_raw r;
    raw_make(&r, 4, chs, 2);
    static const double t[4] = {2, 0, 3, 1};
    for (int k = 0; k < 4; k++) {
        r.ch[TRIP_CH_TIME][k] = t[k];
        r.ch[TRIP_CH_SPEED][k] = 10.0 * t[k];
    }
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 4);
    for (int k = 0; k < 4; k++)
        NEAR(c.speed_mps[k], 10.0 * k / 3.6, 1e-12);
    ck_assert(HAS_WARN(&c, PP_WARN_UNSORTED_TIME));
    ck_assert(!HAS_WARN(&c, PP_WARN_DUPLICATE_TIME));
    /* raw is not modified */
    for (int k = 0; k < 4; k++)
        NEAR(r.ch[TRIP_CH_TIME][k], t[k], 0.0);
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

/*
 * Duplicate timestamps: the first in log order is kept.
 *   {0, 1, 1, 2} with speeds {0, 10, 99, 20}: n = 3, v[1] = 10 km/h, 1 dropped;
 *   unsorted {1, 0, 1, 2} with {10, 0, 99, 20}: the 10 (first in the log) wins.
 */
START_TEST(test_duplicates)
{
    veh_unsmoothed();
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    trip_raw r;
    raw_make(&r, 4, chs, 2);
    static const double t[4] = {0, 1, 1, 2}, s[4] = {0, 10, 99, 20};
    memcpy(r.ch[TRIP_CH_TIME], t, sizeof t);
    memcpy(r.ch[TRIP_CH_SPEED], s, sizeof s);
    trip_channels c;
    trip_channels_init(&c);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 3);
    NEAR(c.speed_mps[1], 10.0 / 3.6, 1e-12);
    NEAR(c.speed_mps[2], 20.0 / 3.6, 1e-12);
    ck_assert_uint_eq(c.n_dropped_duplicates, 1);
    ck_assert(HAS_WARN(&c, PP_WARN_DUPLICATE_TIME));

    static const double t2[4] = {1, 0, 1, 2}, s2[4] = {10, 0, 99, 20};
    memcpy(r.ch[TRIP_CH_TIME], t2, sizeof t2);
    memcpy(r.ch[TRIP_CH_SPEED], s2, sizeof s2);
    run_ok(&r, &c);
    ck_assert_uint_eq(c.n, 3);
    NEAR(c.speed_mps[1], 10.0 / 3.6, 1e-12);
    ck_assert_uint_eq(c.n_dropped_duplicates, 1);
    ck_assert(HAS_WARN(&c, PP_WARN_UNSORTED_TIME));
    trip_channels_free(&c);
    trip_raw_free(&r);
}
END_TEST

START_TEST(test_errors)
{
    veh_unsmoothed();
    trip_channels c;
    trip_channels_init(&c);
    tw_error err;
    trip_raw r;
    /* no time column */
    static const trip_channel only_speed[1] = {TRIP_CH_SPEED};
    raw_make(&r, 3, only_speed, 1);
    ck_assert_int_eq(preprocess_run(&r, &veh, NULL, NULL, &c, &err), TW_EPARSE);
    trip_raw_free(&r);
    static const trip_channel chs[2] = {TRIP_CH_TIME, TRIP_CH_SPEED};
    /* one sample */
    raw_make(&r, 1, chs, 2);
    r.ch[TRIP_CH_TIME][0] = 0.0;
    r.ch[TRIP_CH_SPEED][0] = 10.0;
    ck_assert_int_eq(preprocess_run(&r, &veh, NULL, NULL, &c, &err), TW_ENODATA);
    trip_raw_free(&r);
    /* a non-finite time */
    raw_make(&r, 3, chs, 2);
    static const double tn[3] = {0, NAN, 2};
    memcpy(r.ch[TRIP_CH_TIME], tn, sizeof tn);
    ck_assert_int_eq(preprocess_run(&r, &veh, NULL, NULL, &c, &err), TW_EPARSE);
    /* one distinct time */
    static const double t1[3] = {5, 5, 5};
    memcpy(r.ch[TRIP_CH_TIME], t1, sizeof t1);
    for (int k = 0; k < 3; k++)
        r.ch[TRIP_CH_SPEED][k] = 1.0;
    ck_assert_int_eq(preprocess_run(&r, &veh, NULL, NULL, &c, &err), TW_ENODATA);
    trip_raw_free(&r);
    trip_channels_free(&c);
}
END_TEST

static Suite *preprocess_suite(void)
{
    Suite *s = suite_create("preprocess");
    TCase *tg = tcase_create("geometry");
    tcase_add_test(tg, test_haversine);
    tcase_add_test(tg, test_gaussian_kernel);
    tcase_add_test(tg, test_smooth);
    suite_add_tcase(s, tg);
    TCase *tr = tcase_create("trip");
    tcase_add_test(tr, test_resample_10hz);
    tcase_add_test(tr, test_resample_slow);
    tcase_add_test(tr, test_gap_split);
    tcase_add_test(tr, test_slope_outliers);
    tcase_add_test(tr, test_slope_standstill);
    tcase_add_test(tr, test_slope_constant_grade_smoothed);
    tcase_add_test(tr, test_slope_over_distance_stop);
    tcase_add_test(tr, test_slope_over_distance_wave);
    tcase_add_test(tr, test_slope_sigma_m_profile);
    tcase_add_test(tr, test_slope_over_distance_smoothed_dx);
    tcase_add_test(tr, test_slope_dem_holes);
    tcase_add_test(tr, test_elevation_callback);
    tcase_add_test(tr, test_speed_sources);
    tcase_add_test(tr, test_negative_speed);
    tcase_add_test(tr, test_warnings_minimal_log);
    tcase_add_test(tr, test_measured_power);
    tcase_add_test(tr, test_unsorted);
    tcase_add_test(tr, test_duplicates);
    tcase_add_test(tr, test_errors);
    suite_add_tcase(s, tr);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(preprocess_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed != 0;
}
