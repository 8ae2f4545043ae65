/*
 * test_effmap.c - Check suite for core/effmap (model.md section 5) and the
 * vehicle profile of core/vehicle (section 2, effects of section 6, JSON).
 *
 * The maps are small hand-made grids whose lookups are worked out by hand in
 * the comments (bilinear weights, nearest defined grid point in index units,
 * the nearest grid point outside). The default maps are checked against the ranges model.md
 * section 5 states.
 */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "effmap.h"
#include "sim.h"
#include "vehicle.h"

#define NEAR(got, want, tol)                                                            \
    do {                                                                                \
        double g_ = (got), w_ = (want), t_ = (tol);                                     \
        ck_assert_msg(fabs(g_ - w_) <= t_, "%s = %.12g, expected %.12g (tol %.3g)", #got, \
                      g_, w_, t_);                                                      \
    } while (0)
/* a grid point read back: rounding of the bilinear weights only */
#define EXACT_TOL 1e-14

static effmap map_a, map_b;
static vehicle veh_a, veh_b;

/*
 * Map 3 x 3, torque {0, 10, 20} Nm, speed {0, 100, 200} rpm:
 *            0 rpm  100   200
 *    0 Nm    0.50   0.60  0.70
 *   10 Nm    0.80   0.90  0.95
 *   20 Nm    0.70   0.85  0.90
 */
static const double T3[3] = {0.0, 10.0, 20.0}, S3[3] = {0.0, 100.0, 200.0};
static const double E3[9] = {0.50, 0.60, 0.70, 0.80, 0.90, 0.95, 0.70, 0.85, 0.90};

static void init3(effmap *m, const double *e)
{
    tw_error err;
    tw_status st = effmap_init(m, 3, T3, 3, S3, e, &err);
    ck_assert_msg(st == TW_OK, "effmap_init: %s", err.message);
}

START_TEST(test_lookup_grid_points)
{
    init3(&map_a, E3);
    ck_assert_int_eq(map_a.n_defined, 9);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            NEAR(effmap_lookup(&map_a, T3[i], S3[j]), E3[i * 3 + j], EXACT_TOL);
            NEAR(effmap_at(&map_a, i, j), E3[i * 3 + j], 0.0);
        }
}
END_TEST

/*
 * Bilinear inside a cell:
 *   (5 Nm, 50 rpm): cell (0,0), ft = fs = 0.5: mean of 0.5, 0.6, 0.8, 0.9 = 0.70
 *   (12.5 Nm, 175 rpm): cell (1,1), ft = 0.25, fs = 0.75:
 *       lo = 0.90 + 0.75 (0.95 - 0.90) = 0.9375; hi = 0.85 + 0.75 (0.90 - 0.85) = 0.8875;
 *       lo + 0.25 (hi - lo) = 0.9375 - 0.0125 = 0.925
 *   (10 Nm, 130 rpm): on a grid line: 0.90 + 0.3 (0.95 - 0.90) = 0.915
 */
START_TEST(test_lookup_bilinear)
{
    init3(&map_a, E3);
    NEAR(effmap_lookup(&map_a, 5.0, 50.0), 0.70, 1e-12);
    NEAR(effmap_lookup(&map_a, 12.5, 175.0), 0.925, 1e-12);
    NEAR(effmap_lookup(&map_a, 10.0, 130.0), 0.915, 1e-12);
    /* linear along one axis: a map e = 0.5 + 0.01 t + 0.001 s is reproduced
     * exactly by bilinear interpolation anywhere inside */
    double e[9];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            e[i * 3 + j] = 0.5 + 0.01 * T3[i] + 0.001 * S3[j];
    init3(&map_b, e);
    for (double t = 0.0; t <= 20.0; t += 1.7)
        for (double s = 0.0; s <= 200.0; s += 13.0)
            NEAR(effmap_lookup(&map_b, t, s), 0.5 + 0.01 * t + 0.001 * s, 1e-12);
}
END_TEST

/*
 * Outside the grid: the nearest defined grid point (model.md section 5),
 * taken as the grid point nearest the query clamped into the grid (a
 * fraction of 0.5 rounds up):
 *   (-5 Nm, 150 rpm) -> (0, 150) -> grid point (0 Nm, 200 rpm) = 0.70
 *   (99 Nm, 50 rpm)  -> (20, 50) -> grid point (20 Nm, 100 rpm) = 0.85
 *   (5 Nm, -40 rpm)  -> (5, 0)   -> grid point (10 Nm, 0 rpm)   = 0.80
 *   (1e9, 1e9)       -> (20, 200) = 0.90;  (-1, -1) -> (0, 0) = 0.50
 *   NaN inputs       -> the lower border (documented in effmap.h)
 */
START_TEST(test_lookup_outside)
{
    init3(&map_a, E3);
    NEAR(effmap_lookup(&map_a, -5.0, 150.0), 0.70, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, 99.0, 50.0), 0.85, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, 5.0, -40.0), 0.80, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, 1e9, 1e9), 0.90, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, -1.0, -1.0), 0.50, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, NAN, NAN), 0.50, EXACT_TOL);
}
END_TEST

/*
 * Holes: (0,0), (0,1) and (1,0) undefined:
 *            0 rpm  100   200
 *    0 Nm     -      -    0.70
 *   10 Nm     -     0.90  0.95
 *   20 Nm    0.70   0.85  0.90
 * Nearest defined grid point in index units:
 *   (6 Nm, 60 rpm): cell (0,0) has undefined corners; nearest grid point of
 *       the query is (1,1) (ft = 0.6, fs = 0.6), defined: 0.90
 *   (2 Nm, 20 rpm): nearest grid point (0,0), undefined; its defined
 *       neighbours: (1,1) at d^2 = 2, (0,2) and (2,0) at 4: 0.90
 *   (4 Nm, 160 rpm): cell (0,1), grid point (0,2): 0.70
 *   (15 Nm, 50 rpm): cell (1,0) with (1,0) undefined; ft = 0.5 rounds up to
 *       torque index 2, fs = 0.5 to speed index 1: (2,1) = 0.85
 *   (15 Nm, 150 rpm): cell (1,1) fully defined: bilinear mean of
 *       0.90, 0.95, 0.85, 0.90 = 0.90
 */
START_TEST(test_lookup_holes)
{
    double e[9];
    memcpy(e, E3, sizeof e);
    e[0] = e[1] = e[3] = NAN;
    init3(&map_a, e);
    ck_assert_int_eq(map_a.n_defined, 6);
    ck_assert(isnan(effmap_at(&map_a, 0, 0)));
    NEAR(effmap_lookup(&map_a, 6.0, 60.0), 0.90, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, 2.0, 20.0), 0.90, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, 4.0, 160.0), 0.70, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, 15.0, 50.0), 0.85, EXACT_TOL);
    NEAR(effmap_lookup(&map_a, 15.0, 150.0), 0.90, 1e-12);
    /* outside and into the hole: (-3 Nm, -3 rpm) -> grid point (0,0) -> 0.90 */
    NEAR(effmap_lookup(&map_a, -3.0, -3.0), 0.90, EXACT_TOL);

    /* an interior hole whose four neighbours (at index distance 1) all hold
     * 0.8 while farther points differ: the hole reads 0.8 */
    static const double t5[5] = {0, 1, 2, 3, 4}, s5[5] = {0, 1, 2, 3, 4};
    double e5[25];
    for (int k = 0; k < 25; k++)
        e5[k] = 0.5;
    e5[1 * 5 + 2] = e5[3 * 5 + 2] = e5[2 * 5 + 1] = e5[2 * 5 + 3] = 0.8;
    e5[2 * 5 + 2] = NAN;
    ck_assert_int_eq(effmap_init(&map_b, 5, t5, 5, s5, e5, NULL), TW_OK);
    NEAR(effmap_lookup(&map_b, 2.0, 2.0), 0.8, EXACT_TOL);
    NEAR(effmap_lookup(&map_b, 2.3, 1.8), 0.8, EXACT_TOL);
}
END_TEST

/* Non-uniform axes (like the default torque axis 0.5, 1, 2, 3, 4, 5, 10 ...):
 * the bucket index must still find the right cell. e = t / 100 on torque
 * {0.5, 1, 2, 10, 55} and speed {250, 4000}: linear in t, so any lookup
 * returns t / 100 exactly (to rounding). */
START_TEST(test_lookup_nonuniform_axis)
{
    static const double t[5] = {0.5, 1.0, 2.0, 10.0, 55.0}, s[2] = {250.0, 4000.0};
    double e[10];
    for (int i = 0; i < 5; i++)
        e[i * 2] = e[i * 2 + 1] = t[i] / 100.0;
    ck_assert_int_eq(effmap_init(&map_a, 5, t, 2, s, e, NULL), TW_OK);
    for (double x = 0.5; x <= 55.0; x += 0.37)
        NEAR(effmap_lookup(&map_a, x, 1234.0), x / 100.0, 1e-12);
    NEAR(effmap_lookup(&map_a, 55.0, 4000.0), 0.55, EXACT_TOL);
}
END_TEST

START_TEST(test_init_validation)
{
    tw_error err;
    static const double e[9] = {0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5};
    static const double bad_axis[3] = {0.0, 10.0, 10.0}, nan_axis[3] = {0.0, NAN, 20.0};
    ck_assert_int_eq(effmap_init(&map_a, 3, bad_axis, 3, S3, e, &err), TW_EINVAL);
    ck_assert_int_eq(effmap_init(&map_a, 3, T3, 3, nan_axis, e, &err), TW_EINVAL);
    ck_assert_int_eq(effmap_init(&map_a, 1, T3, 3, S3, e, &err), TW_EINVAL);
    ck_assert_int_eq(effmap_init(&map_a, 65, T3, 3, S3, e, &err), TW_EINVAL);
    double e2[9];
    memcpy(e2, e, sizeof e2);
    e2[4] = 1.2;
    ck_assert_int_eq(effmap_init(&map_a, 3, T3, 3, S3, e2, &err), TW_ERANGE);
    e2[4] = 0.0;
    ck_assert_int_eq(effmap_init(&map_a, 3, T3, 3, S3, e2, &err), TW_ERANGE);
    e2[4] = 1.0; /* (0, 1]: 1 is allowed */
    ck_assert_int_eq(effmap_init(&map_a, 3, T3, 3, S3, e2, &err), TW_OK);
    for (int k = 0; k < 9; k++)
        e2[k] = NAN;
    ck_assert_int_eq(effmap_init(&map_a, 3, T3, 3, S3, e2, &err), TW_ENODATA);
}
END_TEST

/*
 * Smoothing (normalised convolution):
 *   - a constant map stays constant, holes included, and holes stay holes;
 *   - 2 x 3 map with both rows (a, b, c) = (0.6, 0.9, 0.3), sigma 1 cell:
 *     weights w(d) = exp(-d^2 / 2): w0 = 1, w1 = 0.606531, w2 = 0.135335. The
 *     torque direction factors out (both rows equal), so at speed index 0:
 *     (w0 a + w1 b + w2 c) / (w0 + w1 + w2)
 *       = (0.6 + 0.545878 + 0.040601) / 1.741866 = 1.186478 / 1.741866 = 0.681154
 *     and at index 1: (w1 a + w0 b + w1 c) / (1 + 2 w1) = 0.6 (symmetric).
 *   - sigma <= 0 is a no-op.
 */
START_TEST(test_smooth)
{
    double e[9];
    for (int k = 0; k < 9; k++)
        e[k] = 0.87;
    e[4] = NAN;
    e[2] = NAN;
    init3(&map_a, e);
    effmap_smooth(&map_a, 0.7);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            if (i * 3 + j == 4 || i * 3 + j == 2)
                ck_assert(isnan(effmap_at(&map_a, i, j)));
            else
                NEAR(effmap_at(&map_a, i, j), 0.87, 1e-14);
        }
    /* the hole still reads its nearest defined value */
    NEAR(effmap_lookup(&map_a, 10.0, 100.0), 0.87, 1e-14);

    static const double t2[2] = {0.0, 1.0}, s3[3] = {0.0, 1.0, 2.0};
    static const double e23[6] = {0.6, 0.9, 0.3, 0.6, 0.9, 0.3};
    ck_assert_int_eq(effmap_init(&map_b, 2, t2, 3, s3, e23, NULL), TW_OK);
    effmap_smooth(&map_b, 1.0);
    double w1 = exp(-0.5), w2 = exp(-2.0);
    double edge = (0.6 + w1 * 0.9 + w2 * 0.3) / (1.0 + w1 + w2);
    NEAR(edge, 0.681154, 1e-6);
    for (int i = 0; i < 2; i++) {
        NEAR(effmap_at(&map_b, i, 0), edge, 1e-12);
        NEAR(effmap_at(&map_b, i, 1), (w1 * 0.6 + 0.9 + w1 * 0.3) / (1.0 + 2.0 * w1), 1e-12);
        NEAR(effmap_at(&map_b, i, 2), (w2 * 0.6 + w1 * 0.9 + 0.3) / (1.0 + w1 + w2), 1e-12);
    }
    /* sigma 0: no change, bit for bit */
    init3(&map_a, E3);
    map_b = map_a;
    effmap_smooth(&map_a, 0.0);
    effmap_smooth(&map_a, -1.0);
    ck_assert_int_eq(memcmp(map_a.eff, map_b.eff, sizeof map_a.eff), 0);
}
END_TEST

/*
 * effmap_compare over the points defined in both:
 *   a = {0.80, 0.90 | 0.70, NaN}, b = {0.85, 0.80 | 0.70, 0.60}
 *   |diffs| = 0.05, 0.10, 0.00 over 3 points: mean 0.05, max 0.10,
 *   std (population) = sqrt((0.0025 + 0.01 + 0) / 3 - 0.0025) = sqrt(1/600)
 *   = 0.0408248.
 */
START_TEST(test_compare)
{
    static const double t[2] = {0.0, 10.0}, s[2] = {0.0, 100.0};
    static const double ea[4] = {0.80, 0.90, 0.70, NAN}, eb[4] = {0.85, 0.80, 0.70, 0.60};
    ck_assert_int_eq(effmap_init(&map_a, 2, t, 2, s, ea, NULL), TW_OK);
    ck_assert_int_eq(effmap_init(&map_b, 2, t, 2, s, eb, NULL), TW_OK);
    effmap_diff d;
    tw_error err;
    ck_assert_int_eq(effmap_compare(&map_a, &map_b, &d, &err), TW_OK);
    ck_assert_int_eq(d.cells_compared, 3);
    NEAR(d.mean_abs_diff, 0.05, 1e-12);
    NEAR(d.max_abs_diff, 0.10, 1e-12);
    NEAR(d.std_abs_diff, sqrt(1.0 / 600.0), 1e-9);
    /* a map against itself: all zero */
    ck_assert_int_eq(effmap_compare(&map_b, &map_b, &d, &err), TW_OK);
    ck_assert_int_eq(d.cells_compared, 4);
    NEAR(d.max_abs_diff, 0.0, 0.0);
    NEAR(d.std_abs_diff, 0.0, 0.0);
    /* different axes */
    static const double s2[2] = {0.0, 200.0};
    ck_assert_int_eq(effmap_init(&map_b, 2, t, 2, s2, eb, NULL), TW_OK);
    ck_assert_int_eq(effmap_compare(&map_a, &map_b, &d, &err), TW_EINVAL);
    /* no point defined in both */
    static const double ec[4] = {NAN, NAN, NAN, 0.5}, ed[4] = {0.5, 0.5, 0.5, NAN};
    ck_assert_int_eq(effmap_init(&map_a, 2, t, 2, s, ec, NULL), TW_OK);
    ck_assert_int_eq(effmap_init(&map_b, 2, t, 2, s, ed, NULL), TW_OK);
    ck_assert_int_eq(effmap_compare(&map_a, &map_b, &d, &err), TW_ENODATA);
}
END_TEST

/* ---- default maps (model.md section 5) ----------------------------------- */

static double map_peak(const effmap *m)
{
    double peak = 0.0;
    for (int i = 0; i < m->torque.n; i++)
        for (int j = 0; j < m->speed.n; j++) {
            double e = effmap_at(m, i, j);
            if (e == e && e > peak)
                peak = e;
        }
    return peak;
}

/* peak motor efficiency near 0.90 (0.88..0.92), inverter near 0.96
 * (0.95..0.975); every value in (0, 1]; axes as paper 000 (up to 55 Nm and
 * 4000 rpm). */
START_TEST(test_default_maps)
{
    vehicle_default_motor_map(&map_a);
    vehicle_default_inverter_map(&map_b);
    double pm = map_peak(&map_a), pi = map_peak(&map_b);
    ck_assert_msg(pm >= 0.88 && pm <= 0.92, "peak motor efficiency %.4f", pm);
    ck_assert_msg(pi >= 0.95 && pi <= 0.975, "peak inverter efficiency %.4f", pi);
    ck_assert_int_eq(map_a.n_defined, map_a.torque.n * map_a.speed.n);
    NEAR(map_a.torque.v[map_a.torque.n - 1], 55.0, 0.0);
    NEAR(map_a.speed.v[map_a.speed.n - 1], 4000.0, 0.0);
    for (int i = 0; i < map_a.torque.n; i++)
        for (int j = 0; j < map_a.speed.n; j++) {
            ck_assert(effmap_at(&map_a, i, j) > 0.0 && effmap_at(&map_a, i, j) <= 1.0);
            ck_assert(effmap_at(&map_b, i, j) > 0.0 && effmap_at(&map_b, i, j) <= 1.0);
        }
}
END_TEST

/* model.md section 5: between (472.4 rpm, 1.5 Nm) and (944.8 rpm, 1.76 Nm)
 * motor efficiency rises about 7.8 points (accept 6..10), inverter about 4.4
 * (accept 3..6). */
START_TEST(test_default_maps_paper_remark)
{
    vehicle_default_motor_map(&map_a);
    vehicle_default_inverter_map(&map_b);
    double dm = (effmap_lookup(&map_a, 1.76, 944.8) - effmap_lookup(&map_a, 1.5, 472.4)) * 100.0;
    double di = (effmap_lookup(&map_b, 1.76, 944.8) - effmap_lookup(&map_b, 1.5, 472.4)) * 100.0;
    ck_assert_msg(dm >= 6.0 && dm <= 10.0, "motor rise %.3f points", dm);
    ck_assert_msg(di >= 3.0 && di <= 6.0, "inverter rise %.3f points", di);
}
END_TEST

/* ---- vehicle profile ------------------------------------------------------ */

/* the section 2 defaults, typed in */
START_TEST(test_vehicle_defaults)
{
    vehicle_default(&veh_a);
    NEAR(veh_a.curb_mass_kg, 153.0, 0.0);
    NEAR(veh_a.payload_kg, 85.0, 0.0);
    NEAR(veh_a.frontal_area_m2 * veh_a.drag_coefficient, 0.3865, 1e-12);
    NEAR(veh_a.rolling_resistance, 0.01, 0.0);
    NEAR(veh_a.air_density, 0.9896, 0.0);
    NEAR(veh_a.wheel_radius_m, 0.2859, 0.0);
    NEAR(veh_a.sprocket_ratio, 5.090909, 1e-6);
    NEAR(veh_a.chain_efficiency, 0.931, 0.0);
    NEAR(veh_a.aux_power_w, 35.0, 0.0);
    NEAR(veh_a.regen_max_torque_nm, 15.0, 0.0);
    NEAR(veh_a.regen_base_speed_rpm, 1500.0, 0.0);
    NEAR(veh_a.regen_min_speed_kmh, 0.0, 0.0);
    NEAR(veh_a.nominal_voltage_v, 72.0, 0.0);
    NEAR(veh_a.motor_map_scale, 1.0, 0.0);
    NEAR(veh_a.inverter_map_scale, 1.0, 0.0);
    NEAR(veh_a.preprocess.speed_sigma_s, 1.0, 0.0);
    NEAR(veh_a.preprocess.distance_sigma_s, 4.0, 0.0);
    NEAR(veh_a.preprocess.elevation_sigma_s, 10.0, 0.0);
    NEAR(veh_a.preprocess.max_gap_s, 30.0, 0.0);
    ck_assert_int_eq(veh_a.discretization, SIM_BACKWARD);
    ck_assert(vehicle_effects_are_baseline(&veh_a.effects));
    ck_assert_int_eq(vehicle_validate(&veh_a, NULL), TW_OK);
}
END_TEST

static void assert_maps_identical(const effmap *x, const effmap *y)
{
    ck_assert_int_eq(x->torque.n, y->torque.n);
    ck_assert_int_eq(x->speed.n, y->speed.n);
    ck_assert_int_eq(memcmp(x->torque.v, y->torque.v, sizeof x->torque.v), 0);
    ck_assert_int_eq(memcmp(x->speed.v, y->speed.v, sizeof x->speed.v), 0);
    for (int i = 0; i < x->torque.n; i++)
        for (int j = 0; j < x->speed.n; j++) {
            double a = effmap_at(x, i, j), b = effmap_at(y, i, j);
            ck_assert_int_eq(isnan(a), isnan(b));
            if (!isnan(a))
                ck_assert_msg(memcmp(&a, &b, sizeof a) == 0, "map (%d,%d): %.17g vs %.17g", i,
                              j, a, b);
        }
}

/* Same maps to a relative rel per value (for the text round trip). */
static void assert_maps_close(const effmap *x, const effmap *y, double rel)
{
    ck_assert_int_eq(x->torque.n, y->torque.n);
    ck_assert_int_eq(x->speed.n, y->speed.n);
    for (int i = 0; i < x->torque.n; i++)
        NEAR(y->torque.v[i], x->torque.v[i], rel * fabs(x->torque.v[i]));
    for (int j = 0; j < x->speed.n; j++)
        NEAR(y->speed.v[j], x->speed.v[j], rel * fabs(x->speed.v[j]));
    for (int i = 0; i < x->torque.n; i++)
        for (int j = 0; j < x->speed.n; j++) {
            double a = effmap_at(x, i, j), b = effmap_at(y, i, j);
            ck_assert_int_eq(isnan(a), isnan(b));
            if (!isnan(a))
                NEAR(b, a, rel * fabs(a));
        }
}

/* A profile with every kind of field away from its default. */
static void make_test_profile(vehicle *v)
{
    vehicle_default(v);
    snprintf(v->id, sizeof v->id, "test-bike_2");
    snprintf(v->name, sizeof v->name, "Test bike");
    v->version = 3;
    v->curb_mass_kg = 140.5;
    v->sprocket_ratio = 4.3333333333333333;
    v->chain_efficiency = 0.95;
    v->motor_map_sigma = 0.7;
    v->inverter_map_sigma = 0.1;
    v->effects.inertial_mass_kg = 12.5;
    v->effects.headwind_ms = -1.25;
    v->effects.regen_torque_scale = 0.8;
    v->preprocess.speed_sigma_s = 0.0;
    v->preprocess.max_gap_s = 12.0;
    v->discretization = SIM_MIDPOINT;
    /* a motor map with a hole and a value needing 17 digits */
    static const double t[3] = {0.0, 10.0, 20.0}, s[2] = {100.0, 3000.0};
    static const double e[6] = {0.1234567890123457, NAN, 0.8, 0.9, 0.85, 1.0 / 3.0};
    ck_assert_int_eq(effmap_init(&v->motor_map_raw, 3, t, 2, s, e, NULL), TW_OK);
    v->motor_map = v->motor_map_raw;
    effmap_smooth(&v->motor_map, v->motor_map_sigma);
    v->inverter_map = v->inverter_map_raw;
    effmap_smooth(&v->inverter_map, v->inverter_map_sigma);
}

static void assert_same_scalars(const vehicle *a, const vehicle *b)
{
    ck_assert_str_eq(b->id, a->id);
    ck_assert_str_eq(b->name, a->name);
    ck_assert_int_eq(b->version, a->version);
    size_t np;
    const vehicle_param_info *pi = vehicle_params(&np);
    ck_assert_uint_ge(np, 18);
    for (size_t i = 0; i < np; i++) {
        double x, y;
        ck_assert_int_eq(vehicle_get(a, pi[i].name, &x), TW_OK);
        ck_assert_int_eq(vehicle_get(b, pi[i].name, &y), TW_OK);
        ck_assert_msg(memcmp(&x, &y, sizeof x) == 0, "%s: %.17g vs %.17g", pi[i].name, x, y);
    }
    ck_assert_int_eq(memcmp(&a->effects, &b->effects, sizeof a->effects), 0);
    ck_assert_int_eq(memcmp(&a->preprocess, &b->preprocess, sizeof a->preprocess), 0);
    ck_assert_int_eq(b->discretization, a->discretization);
}

/* vehicle_to_json -> vehicle_from_json gives the same parameters, effects,
 * settings and maps (raw and smoothed), bit for bit. */
START_TEST(test_vehicle_json_round_trip)
{
    make_test_profile(&veh_a);
    cJSON *j = NULL;
    tw_error err;
    ck_assert_int_eq(vehicle_to_json(&veh_a, &j), TW_OK);
    tw_status st = vehicle_from_json(&veh_b, j, &err);
    ck_assert_msg(st == TW_OK, "from_json: %s", err.message);
    cJSON_Delete(j);
    assert_same_scalars(&veh_a, &veh_b);
    assert_maps_identical(&veh_a.motor_map_raw, &veh_b.motor_map_raw);
    assert_maps_identical(&veh_a.inverter_map_raw, &veh_b.inverter_map_raw);
    assert_maps_identical(&veh_a.motor_map, &veh_b.motor_map);
    assert_maps_identical(&veh_a.inverter_map, &veh_b.inverter_map);
    /* smoothing really happened on the loaded map (sigma 0.7 mixes values) */
    ck_assert(fabs(effmap_at(&veh_b.motor_map, 0, 0) - 0.1234567890123457) > 1e-3);

    /* the default profile round-trips too and then simulates identically */
    vehicle_default(&veh_a);
    ck_assert_int_eq(vehicle_to_json(&veh_a, &j), TW_OK);
    ck_assert_int_eq(vehicle_from_json(&veh_b, j, &err), TW_OK);
    cJSON_Delete(j);
    assert_maps_identical(&veh_a.motor_map, &veh_b.motor_map);
    assert_maps_identical(&veh_a.inverter_map, &veh_b.inverter_map);
    sim_point pa, pb;
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, 37.0, &pa, NULL), TW_OK);
    ck_assert_int_eq(sim_constant_speed(&veh_b, 85.0, 37.0, &pb, NULL), TW_OK);
    ck_assert_int_eq(memcmp(&pa, &pb, sizeof pa), 0);
}
END_TEST

/*
 * Through JSON text (cJSON_PrintUnformatted, as storage does). cJSON 1.7.15
 * prints "%1.15g" whenever that reads back within DBL_EPSILON relative
 * (compare_double), so a value may come back 1 ulp off: the text round trip
 * through cJSON's own printer is checked to 2.3e-16 relative (DBL_EPSILON)
 * rather than bit for bit. (Storage has its own exact printer for this.)
 */
START_TEST(test_vehicle_json_text_round_trip)
{
    make_test_profile(&veh_a);
    cJSON *j = NULL;
    ck_assert_int_eq(vehicle_to_json(&veh_a, &j), TW_OK);
    char *text = cJSON_PrintUnformatted(j);
    ck_assert_ptr_nonnull(text);
    cJSON_Delete(j);
    tw_error err;
    tw_status st = vehicle_from_json_text(&veh_b, text, strlen(text), &err);
    ck_assert_msg(st == TW_OK, "from_json_text: %s", err.message);
    free(text);
    ck_assert_str_eq(veh_b.id, "test-bike_2");
    ck_assert_int_eq(veh_b.discretization, SIM_MIDPOINT);
    size_t np;
    const vehicle_param_info *pi = vehicle_params(&np);
    for (size_t i = 0; i < np; i++) {
        double x, y;
        ck_assert_int_eq(vehicle_get(&veh_a, pi[i].name, &x), TW_OK);
        ck_assert_int_eq(vehicle_get(&veh_b, pi[i].name, &y), TW_OK);
        NEAR(y, x, 2.3e-16 * fabs(x));
    }
    NEAR(veh_b.effects.inertial_mass_kg, 12.5, 0.0);
    NEAR(veh_b.effects.headwind_ms, -1.25, 0.0);
    NEAR(veh_b.effects.regen_torque_scale, 0.8, 0.0);
    assert_maps_close(&veh_a.motor_map_raw, &veh_b.motor_map_raw, 2.3e-16);
    assert_maps_close(&veh_a.inverter_map_raw, &veh_b.inverter_map_raw, 2.3e-16);
    assert_maps_close(&veh_a.motor_map, &veh_b.motor_map, 1e-15);
    assert_maps_close(&veh_a.inverter_map, &veh_b.inverter_map, 1e-15);
}
END_TEST

static tw_status from_text(vehicle *v, const char *text, tw_error *err)
{
    return vehicle_from_json_text(v, text, strlen(text), err);
}

START_TEST(test_vehicle_json_rejects)
{
    tw_error err;
    /* an empty object is the defaults */
    ck_assert_int_eq(from_text(&veh_a, "{}", &err), TW_OK);
    NEAR(veh_a.curb_mass_kg, 153.0, 0.0);
    /* overrides */
    ck_assert_int_eq(from_text(&veh_a, "{\"curb_mass_kg\": 160, \"effects\": "
                                       "{\"inertial_mass_kg\": 20}}", &err), TW_OK);
    NEAR(veh_a.curb_mass_kg, 160.0, 0.0);
    NEAR(veh_a.effects.inertial_mass_kg, 20.0, 0.0);
    /* unknown keys, at every level */
    ck_assert_int_eq(from_text(&veh_a, "{\"sprocket_ratoi\": 5}", &err), TW_EINVAL);
    ck_assert_str_eq(err.column, "sprocket_ratoi");
    ck_assert_int_eq(from_text(&veh_a, "{\"effects\": {\"inertial_mass\": 5}}", &err), TW_EINVAL);
    /* effects are keyed by parameter name, not by id */
    ck_assert_int_eq(from_text(&veh_a, "{\"effects\": {\"rotational_inertia\": 5}}", &err),
                     TW_EINVAL);
    ck_assert_int_eq(from_text(&veh_a, "{\"preprocess\": {\"speed_sigma\": 1}}", &err),
                     TW_EINVAL);
    ck_assert_int_eq(from_text(&veh_a, "{\"discretization\": \"forward\"}", &err), TW_EINVAL);
    /* wrong types */
    ck_assert_int_eq(from_text(&veh_a, "{\"curb_mass_kg\": \"153\"}", &err), TW_EINVAL);
    /* out of range */
    ck_assert_int_eq(from_text(&veh_a, "{\"chain_efficiency\": 1.5}", &err), TW_ERANGE);
    ck_assert_str_eq(err.column, "chain_efficiency");
    ck_assert_int_eq(from_text(&veh_a, "{\"curb_mass_kg\": -1}", &err), TW_ERANGE);
    ck_assert_int_eq(from_text(&veh_a, "{\"effects\": {\"inertial_mass_kg\": 1000}}", &err),
                     TW_ERANGE);
    ck_assert_int_eq(from_text(&veh_a, "{\"preprocess\": {\"max_gap_s\": 0.5}}", &err),
                     TW_ERANGE);
    ck_assert_int_eq(from_text(&veh_a, "{\"preprocess\": {\"speed_sigma_s\": -1}}", &err),
                     TW_ERANGE);
    /* map efficiency outside (0, 1] */
    ck_assert_int_eq(from_text(&veh_a, "{\"motor_map\": {\"torque_nm\": [0, 1], \"speed_rpm\": "
                                       "[0, 1], \"efficiency\": [[0.5, 0.5], [0.5, 1.5]]}}",
                               &err),
                     TW_ERANGE);
    /* map with a wrong row length */
    ck_assert_int_eq(from_text(&veh_a, "{\"motor_map\": {\"torque_nm\": [0, 1], \"speed_rpm\": "
                                       "[0, 1], \"efficiency\": [[0.5, 0.5], [0.5]]}}",
                               &err),
                     TW_EINVAL);
    /* a bad id */
    ck_assert_int_eq(from_text(&veh_a, "{\"id\": \"a b\"}", &err), TW_EINVAL);
    /* not JSON: the line of the error */
    ck_assert_int_eq(from_text(&veh_a, "{\n\"curb_mass_kg\": 1,\n oops}", &err), TW_EPARSE);
    ck_assert_int_eq(err.line, 3);
}
END_TEST

/* model.md section 6 ids, parameters and baselines, by name */
START_TEST(test_vehicle_effects_by_name)
{
    static const struct {
        const char *id, *param;
        double baseline;
    } tab[9] = {
        {"aux_power", "aux_power_delta_w", 0.0},
        {"dc_resistance", "dc_resistance_ohm", 0.0},
        {"rotational_inertia", "inertial_mass_kg", 0.0},
        {"aero_drag", "cda_delta_m2", 0.0},
        {"rolling_resistance", "crr_delta", 0.0},
        {"payload", "payload_delta_kg", 0.0},
        {"headwind", "headwind_ms", 0.0},
        {"regen_limit", "regen_torque_scale", 1.0},
        {"drivetrain_drag", "drag_torque_nm", 0.0},
    };
    size_t n;
    (void)vehicle_effect_infos(&n);
    ck_assert_uint_eq(n, 9);
    vehicle_default(&veh_a);
    for (int k = 0; k < 9; k++) {
        const vehicle_effect_info *a = vehicle_effect_find(tab[k].id);
        const vehicle_effect_info *b = vehicle_effect_find(tab[k].param);
        ck_assert_ptr_nonnull(a);
        ck_assert_ptr_eq(a, b);
        ck_assert_str_eq(a->parameter, tab[k].param);
        NEAR(a->baseline, tab[k].baseline, 0.0);
        double x;
        ck_assert_int_eq(vehicle_get(&veh_a, tab[k].param, &x), TW_OK);
        NEAR(x, tab[k].baseline, 0.0);
        /* set by name lands in the right field */
        veh_b = veh_a;
        ck_assert_int_eq(vehicle_set(&veh_b, tab[k].param, 0.375), TW_OK);
        ck_assert(!vehicle_effects_are_baseline(&veh_b.effects));
        double y = *(const double *)((const char *)&veh_b.effects + a->offset);
        NEAR(y, 0.375, 0.0);
    }
    ck_assert_ptr_eq(vehicle_effect_find("inertial_mass"), NULL);
    double x;
    ck_assert_int_eq(vehicle_get(&veh_a, "no_such_param", &x), TW_ENOENT);
    ck_assert_int_eq(vehicle_set(&veh_a, "no_such_param", 1.0), TW_ENOENT);
    /* direct fields by name */
    ck_assert_int_eq(vehicle_set(&veh_a, "inertial_mass_kg", 20.0), TW_OK);
    NEAR(veh_a.effects.inertial_mass_kg, 20.0, 0.0);
    ck_assert_int_eq(vehicle_set(&veh_a, "sprocket_ratio", 5.5), TW_OK);
    NEAR(veh_a.sprocket_ratio, 5.5, 0.0);
    ck_assert_int_eq(vehicle_set(&veh_a, "elevation_sigma_s", 3.0), TW_OK);
    NEAR(veh_a.preprocess.elevation_sigma_s, 3.0, 0.0);
    ck_assert_ptr_nonnull(vehicle_param_find("wheel_radius_m"));
    ck_assert_ptr_eq(vehicle_param_find("wheel_radius"), NULL);
}
END_TEST

static Suite *effmap_suite(void)
{
    Suite *s = suite_create("effmap");
    TCase *tc = tcase_create("effmap");
    tcase_add_test(tc, test_lookup_grid_points);
    tcase_add_test(tc, test_lookup_bilinear);
    tcase_add_test(tc, test_lookup_outside);
    tcase_add_test(tc, test_lookup_holes);
    tcase_add_test(tc, test_lookup_nonuniform_axis);
    tcase_add_test(tc, test_init_validation);
    tcase_add_test(tc, test_smooth);
    tcase_add_test(tc, test_compare);
    tcase_add_test(tc, test_default_maps);
    tcase_add_test(tc, test_default_maps_paper_remark);
    suite_add_tcase(s, tc);
    TCase *tv = tcase_create("vehicle");
    tcase_add_test(tv, test_vehicle_defaults);
    tcase_add_test(tv, test_vehicle_json_round_trip);
    tcase_add_test(tv, test_vehicle_json_text_round_trip);
    tcase_add_test(tv, test_vehicle_json_rejects);
    tcase_add_test(tv, test_vehicle_effects_by_name);
    suite_add_tcase(s, tv);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(effmap_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed != 0;
}
