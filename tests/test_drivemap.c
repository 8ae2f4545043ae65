/*
 * test_drivemap.c - Check suite for core/drivemap (paper 001: on-road
 * electric-drive efficiency maps).
 *
 * 1. The five steps on tiny hand-made inputs: quantisation, averaging (ratio
 *    and mean), the outlier rule, interpolation and border completion; the
 *    sample selection and eq. 13 on a hand-made pipeline result; the
 *    comparison statistics. Every expected value is worked out by hand in the
 *    comments.
 * 2. Physics: synthetic trips (synth_generate) of a vehicle whose motor and
 *    inverter maps are a known non-flat analytic surface (not the default
 *    maps; peaks elsewhere), a mix of city and highway rides, several seeds,
 *    0.3 A current noise, the vehicle's default pre-processing. The bounds are
 *    the issue's, set by paper 001's own figures: in well-covered grid points
 *    within 2 efficiency points of the truth eta_m x eta_inv on average
 *    (paper: 3.3 on a test bench); a held-out trip's energy within 2 %
 *    (paper: 1.9 %); two disjoint trip sets within 2.5 points of each other
 *    (paper Fig. 4: 2.4). With pre-processing smoothing off the torque of
 *    eq. 12 is exact and only noise and the bin averaging of a curved surface
 *    remain: then within 0.5 points.
 */
#include <check.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "drivemap.h"
#include "sim.h"
#include "synth.h"
#include "vehicle.h"

#define NEAR(got, want, tol)                                                            \
    do {                                                                                \
        double g_ = (got), w_ = (want), t_ = (tol);                                     \
        ck_assert_msg(fabs(g_ - w_) <= t_, "%s = %.12g, expected %.12g (tol %.3g)", #got, \
                      g_, w_, t_);                                                      \
    } while (0)
#define IDX(i, j) ((i) * EFFMAP_MAX_AXIS + (j))

/* ---- 1. the five steps ------------------------------------------------- */

/* Step 1: round(x / step), halves up. */
START_TEST(test_quantize)
{
    ck_assert_int_eq(drivemap_quantize(0.0, 5.0), 0);
    ck_assert_int_eq(drivemap_quantize(2.49, 5.0), 0);
    ck_assert_int_eq(drivemap_quantize(2.5, 5.0), 1);
    ck_assert_int_eq(drivemap_quantize(7.4, 5.0), 1);
    ck_assert_int_eq(drivemap_quantize(7.6, 5.0), 2);
    ck_assert_int_eq(drivemap_quantize(124.9, 250.0), 0);
    ck_assert_int_eq(drivemap_quantize(125.0, 250.0), 1);
    ck_assert_int_eq(drivemap_quantize(3874.0, 250.0), 15);
    ck_assert_int_eq(drivemap_quantize(-3.0, 5.0), -1);
    ck_assert_int_eq(drivemap_quantize(NAN, 5.0), -1);
    ck_assert_int_eq(drivemap_quantize(1e300, 5.0), INT_MAX);
}
END_TEST

/*
 * Step 3: {0.80, 0.81, 0.79, 0.80, 0.20}: median 0.80; |x - median| =
 * {0, 0.01, 0.01, 0, 0.60}, sorted {0, 0, 0.01, 0.01, 0.60}: MAD 0.01; band
 * 0.80 +- 3 x 1.4826 x 0.01 = 0.80 +- 0.044478: 0.20 goes, 4 stay, in order.
 * {0.5, 0.5, 0.5, 0.52}: MAD 0, so the floor 0.005 sets the band 0.5 +- 0.015:
 * 0.52 goes. Two values are always kept (median 0.5 of {0.1, 0.9}).
 */
START_TEST(test_robust_keep)
{
    double x[5] = {0.80, 0.81, 0.79, 0.80, 0.20}, med;
    ck_assert_uint_eq(drivemap_robust_keep(x, 5, 3.0, &med), 4);
    NEAR(med, 0.80, 1e-15);
    NEAR(x[0], 0.80, 0.0);
    NEAR(x[1], 0.81, 0.0);
    NEAR(x[2], 0.79, 0.0);
    NEAR(x[3], 0.80, 0.0);
    NEAR(x[4], 0.20, 0.0);
    /* k = 1: band 0.80 +- 0.014826 still keeps 0.81 and 0.79 */
    double y[5] = {0.80, 0.81, 0.79, 0.80, 0.20};
    ck_assert_uint_eq(drivemap_robust_keep(y, 5, 1.0, &med), 4);
    /* k = 0.5: band +- 0.007413 drops 0.81 and 0.79 too */
    double y2[5] = {0.80, 0.81, 0.79, 0.80, 0.20};
    ck_assert_uint_eq(drivemap_robust_keep(y2, 5, 0.5, &med), 2);
    double z[4] = {0.5, 0.5, 0.5, 0.52};
    ck_assert_uint_eq(drivemap_robust_keep(z, 4, 3.0, &med), 3);
    NEAR(med, 0.5, 0.0);
    NEAR(z[3], 0.52, 0.0);
    double w[2] = {0.1, 0.9};
    ck_assert_uint_eq(drivemap_robust_keep(w, 2, 3.0, &med), 2);
    NEAR(med, 0.5, 1e-15);
    ck_assert_uint_eq(drivemap_robust_keep(w, 0, 3.0, &med), 0);
    ck_assert(isnan(med));
}
END_TEST

static drivemap_grid *grid_new(void)
{
    drivemap_grid *g = calloc(1, sizeof *g);
    ck_assert_ptr_nonnull(g);
    return g;
}

/* Options for the tiny grids: 3 x 3 points, torque {0, 5, 10} Nm, speed
 * {0, 250, 500} rpm; three samples make a point estimated. */
static void tiny_options(drivemap_options *o)
{
    drivemap_options_default(o);
    o->torque_max_nm = 10.0;
    o->speed_max_rpm = 500.0;
    o->min_samples = 3;
    o->well_covered_samples = 3;
}

/*
 * Steps 1-2 and 5 on one cell: three samples around (5 Nm, 250 rpm) with
 * eta 0.6 (p 0.6 / 1), 0.7 (1.4 / 2), 0.8 (2.4 / 3).
 *   ratio: (0.6 + 1.4 + 2.4) / (1 + 2 + 3) = 4.4 / 6 = 0.733333...
 *   mean:  (0.6 + 0.7 + 0.8) / 3 = 0.7; sample std 0.1.
 * One more sample at (2.4 Nm, 124 rpm) rounds to (0, 0) and stays below
 * min_samples. Every other point is completed from the only estimate.
 */
START_TEST(test_build_average)
{
    const drivemap_point pts[] = {
        {5.0, 250.0, 0.6, 1.0}, {4.0, 260.0, 1.4, 2.0}, {6.0, 240.0, 2.4, 3.0},
        {2.4, 124.0, 0.5, 1.0},
    };
    drivemap_options o;
    tiny_options(&o);
    drivemap_grid *g = grid_new();
    tw_error err;
    ck_assert_int_eq(drivemap_build(pts, 4, &o, g, &err), TW_OK);
    ck_assert_int_eq(g->n_torque, 3);
    ck_assert_int_eq(g->n_speed, 3);
    NEAR(g->torque_nm[2], 10.0, 0.0);
    NEAR(g->speed_rpm[2], 500.0, 0.0);
    ck_assert_int_eq(g->samples[IDX(1, 1)], 3);
    ck_assert_int_eq(g->samples[IDX(0, 0)], 1);
    ck_assert_int_eq(g->source[IDX(1, 1)], DRIVEMAP_ESTIMATED);
    ck_assert_int_eq(g->source[IDX(0, 0)], DRIVEMAP_BORDER);
    ck_assert_int_eq(g->n_estimated, 1);
    ck_assert_int_eq(g->n_border, 8);
    NEAR(g->eff[IDX(1, 1)], 4.4 / 6.0, 1e-15);
    NEAR(g->mean_eta[IDX(1, 1)], 0.7, 1e-15);
    NEAR(g->std_eta[IDX(1, 1)], 0.1, 1e-15);
    NEAR(g->cell_eta[IDX(0, 0)], 0.5, 0.0); /* kept, but not estimated */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            NEAR(g->eff[IDX(i, j)], 4.4 / 6.0, 1e-15);
    o.estimator = DRIVEMAP_MEAN;
    ck_assert_int_eq(drivemap_build(pts, 4, &o, g, &err), TW_OK);
    NEAR(g->eff[IDX(1, 1)], 0.7, 1e-15);
    /* with the grid from the data: torque max 6 Nm rounds up to 10, speed
     * max 260 rpm up to 500 */
    o.torque_max_nm = o.speed_max_rpm = 0.0;
    ck_assert_int_eq(drivemap_build(pts, 4, &o, g, &err), TW_OK);
    ck_assert_int_eq(g->n_torque, 3);
    ck_assert_int_eq(g->n_speed, 3);
    /* 65 speed points are too many: 0..16000 rpm by 250 */
    o.speed_max_rpm = 16000.0;
    ck_assert_int_eq(drivemap_build(pts, 4, &o, g, &err), TW_ERANGE);
    /* no point reaches min_samples */
    tiny_options(&o);
    o.min_samples = 4;
    o.well_covered_samples = 4;
    ck_assert_int_eq(drivemap_build(pts, 4, &o, g, &err), TW_ENODATA);
    free(g);
}
END_TEST

/*
 * Step 3 inside a cell: five samples at (5 Nm, 250 rpm) with eta {0.80, 0.81,
 * 0.79, 0.80, 0.20} (p_in 1): 0.20 is an outlier (test_robust_keep), the
 * value is (0.80 + 0.81 + 0.79 + 0.80) / 4 = 0.80 with either estimator.
 * A grid point whose value is above 1 (two samples of 1.2 and 1.1 with three
 * needed... here three of 1.1) is rejected and completed from its neighbour.
 */
START_TEST(test_build_outliers)
{
    drivemap_point pts[8] = {
        {5, 250, 0.80, 1}, {5, 250, 0.81, 1}, {5, 250, 0.79, 1}, {5, 250, 0.80, 1},
        {5, 250, 0.20, 1}, {10, 500, 1.1, 1}, {10, 500, 1.1, 1}, {10, 500, 1.1, 1},
    };
    drivemap_options o;
    tiny_options(&o);
    drivemap_grid *g = grid_new();
    tw_error err;
    ck_assert_int_eq(drivemap_build(pts, 8, &o, g, &err), TW_OK);
    ck_assert_int_eq(g->samples[IDX(1, 1)], 4);
    ck_assert_int_eq(g->outliers[IDX(1, 1)], 1);
    ck_assert_uint_eq(g->n_outliers, 1);
    ck_assert_uint_eq(g->n_points, 8);
    NEAR(g->eff[IDX(1, 1)], 0.80, 1e-15);
    ck_assert_int_eq(g->n_rejected, 1);
    ck_assert_int_eq(g->source[IDX(2, 2)], DRIVEMAP_BORDER);
    NEAR(g->eff[IDX(2, 2)], 0.80, 1e-15);
    free(g);
}
END_TEST

/*
 * Steps 4-5 on a 3 x 5 grid, torque {0, 10, 20} Nm, speed {0, 100, 200, 300,
 * 400} rpm, estimated: (0,0) 0.5, (0,4) 0.9, (2,2) 0.3.
 * 4a along speed, row 0: (0,1..3) = 0.6, 0.7, 0.8.
 * 4b along torque, column 2: (1,2) between (0,2) 0.7 and (2,2) 0.3 = 0.5.
 * 5 nearest defined point (squared index distance; ties: lower torque, then
 *   lower speed), among the points defined after step 4:
 *   (1,0): (0,0) at 1 -> 0.5        (1,1): (0,1) and (1,2) at 1 -> (0,1) 0.6
 *   (1,3): (0,3), (1,2) at 1 -> 0.8 (1,4): (0,4) at 1 -> 0.9
 *   (2,0): (0,0), (2,2) at 4 -> (0,0) 0.5   (2,1): (2,2) at 1 -> 0.3
 *   (2,3): (2,2) at 1 -> 0.3        (2,4): (0,4), (2,2) at 4 -> (0,4) 0.9
 */
START_TEST(test_fill)
{
    drivemap_grid *g = grid_new();
    g->n_torque = 3;
    g->n_speed = 5;
    for (int i = 0; i < 3; i++)
        g->torque_nm[i] = 10.0 * i;
    for (int j = 0; j < 5; j++)
        g->speed_rpm[j] = 100.0 * j;
    for (int c = 0; c < DRIVEMAP_MAX_CELLS; c++)
        g->eff[c] = NAN;
    const int est[3][2] = {{0, 0}, {0, 4}, {2, 2}};
    const double val[3] = {0.5, 0.9, 0.3};
    for (int k = 0; k < 3; k++) {
        g->source[IDX(est[k][0], est[k][1])] = DRIVEMAP_ESTIMATED;
        g->eff[IDX(est[k][0], est[k][1])] = val[k];
    }
    tw_error err;
    ck_assert_int_eq(drivemap_fill(g, &err), TW_OK);
    const double want[3][5] = {
        {0.5, 0.6, 0.7, 0.8, 0.9},
        {0.5, 0.6, 0.5, 0.8, 0.9},
        {0.5, 0.3, 0.3, 0.3, 0.9},
    };
    const unsigned char src[3][5] = {
        {1, 2, 2, 2, 1},
        {3, 3, 2, 3, 3},
        {3, 3, 1, 3, 3},
    };
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 5; j++) {
            NEAR(g->eff[IDX(i, j)], want[i][j], 1e-15);
            ck_assert_int_eq(g->source[IDX(i, j)], src[i][j]);
        }
    ck_assert_int_eq(g->n_estimated, 3);
    ck_assert_int_eq(g->n_interpolated, 4);
    ck_assert_int_eq(g->n_border, 8);
    /* the completed border equals effmap's nearest rule on the map with
     * holes (the values after step 4) */
    double holes[15];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 5; j++)
            holes[i * 5 + j] = src[i][j] == 3 ? NAN : want[i][j];
    effmap m;
    ck_assert_int_eq(effmap_init(&m, 3, g->torque_nm, 5, g->speed_rpm, holes, &err), TW_OK);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 5; j++)
            NEAR(m.nearest[IDX(i, j)], g->eff[IDX(i, j)], 0.0);
    /* nothing estimated */
    for (int c = 0; c < DRIVEMAP_MAX_CELLS; c++)
        g->source[c] = DRIVEMAP_UNDEFINED;
    ck_assert_int_eq(drivemap_fill(g, &err), TW_ENODATA);
    free(g);
}
END_TEST

/*
 * Eq. 13 denominator with the battery-side effects undone: R = 0.1 Ohm at
 * 50 V, aux delta 20 W. A drive input of 965 W means P0 = 965 + 35 (aux) =
 * 1000 W, the simulator adds R (P0 / V)^2 = 0.1 x 400 = 40 W and 20 W:
 * P_meas = 1060 W.
 */
START_TEST(test_drive_input)
{
    vehicle *v = malloc(sizeof *v);
    vehicle_default(v);
    NEAR(drivemap_drive_input_w(v, 1000.0, 70.0), 965.0, 1e-12);
    v->effects.dc_resistance_ohm = 0.1;
    v->effects.aux_power_delta_w = 20.0;
    NEAR(drivemap_drive_input_w(v, 1060.0, 50.0), 965.0, 1e-9);
    /* no voltage: the nominal 72 V; P0 = 1000 W gives 1000 + 0.1 (1000/72)^2 */
    NEAR(drivemap_drive_input_w(v, 1000.0 + 0.1 * pow(1000.0 / 72.0, 2) + 20.0, NAN), 965.0,
         1e-9);
    free(v);
}
END_TEST

/*
 * Sample selection on a hand-made pipeline result (default vehicle, aux
 * 35 W, settle 5 s, min power 50 W), 10 samples:
 *  k t   what                                                     outcome
 *  0  0  F > 0, 5 Nm, 1000 rpm: P_m = 5 x 104.72 = 523.60 W,
 *        P_meas = 35 + P_m / 0.8                                   traction, eta 0.8
 *  1  1  F < 0, -4 Nm, 1500 rpm, no brake: P_m = -628.32 W,
 *        P_meas = 35 - 0.7 x 628.32                                regen, eta 0.7
 *  2  2  v = 0.3 m/s (rest), rpm 0                                 not turning
 *  3  3  traction 1 s after the rest                               near_rest
 *  4  8  traction, 0.3 Nm x 104.72 rad/s = 31.4 W                  low_power
 *  5  9  braking beyond the regen limit (brake power 100 W)        regen_limited
 *  6 10  traction with P_meas = 35 + P_m / 2: eta 2                implausible
 *  7 11  traction with P_meas = 30 W: P_in < 0                     implausible
 *  8 12  F = 0 (coasting)                                          ignored
 *  9 13  traction with eta 1.2 (noise can do that; kept)           traction
 */
START_TEST(test_extract)
{
    enum { N = 10 };
    const double w1000 = 1000.0 * M_PI / 30.0, w1500 = 1500.0 * M_PI / 30.0;
    double t[N] = {0, 1, 2, 3, 8, 9, 10, 11, 12, 13};
    double v[N] = {10, 10, 0.3, 5, 10, 10, 10, 10, 10, 10};
    double f[N] = {100, -50, 0, 100, 10, -300, 100, 100, 0, 100};
    double tau[N] = {5, -4, 0, 5, 0.3, -15, 5, 5, 0, 5};
    double rpm[N] = {1000, 1500, 0, 1000, 1000, 1000, 1000, 1000, 1000, 1000};
    double brake[N] = {0, 0, 0, 0, 0, 100, 0, 0, 0, 0};
    double acc[N] = {0};
    double pm[N] = {35 + 5 * w1000 / 0.8, 35 - 0.7 * 4 * w1500, 35, 35 + 5 * w1000 / 0.8,
                    35 + 0.3 * w1000 / 0.8, -100, 35 + 5 * w1000 / 2, 30, 35,
                    35 + 5 * w1000 / 1.2};
    pipeline_result r;
    memset(&r, 0, sizeof r);
    r.ch.n = N;
    r.ch.dt_s = 1.0;
    r.ch.time_s = t;
    r.ch.speed_mps = v;
    r.ch.p_meas_w = pm;
    r.ch.has_p_meas = 1;
    r.f_total_n = f;
    r.motor_torque_nm = tau;
    r.motor_rpm = rpm;
    r.brake_power_w = brake;
    r.accel_mps2 = acc;
    vehicle *veh = malloc(sizeof *veh);
    vehicle_default(veh);
    drivemap_options o;
    drivemap_options_default(&o);
    drivemap_trip trip = {&r, NAN};
    drivemap_point tr[N], rg[N];
    size_t ntr = 0, nrg = 0;
    drivemap_counts c;
    memset(&c, 0, sizeof c);
    drivemap_extract(veh, &trip, &o, tr, &ntr, rg, &nrg, &c);
    ck_assert_uint_eq(c.trips, 1);
    ck_assert_uint_eq(c.seconds, N);
    ck_assert_uint_eq(c.traction, 6); /* k = 0, 3, 4, 6, 7, 9 */
    ck_assert_uint_eq(c.regen, 2);    /* k = 1, 5 */
    ck_assert_uint_eq(c.near_rest, 1);
    ck_assert_uint_eq(c.low_power, 1);
    ck_assert_uint_eq(c.regen_limited, 1);
    ck_assert_uint_eq(c.implausible, 2);
    ck_assert_uint_eq(c.used_traction, 2);
    ck_assert_uint_eq(c.used_regen, 1);
    ck_assert_uint_eq(ntr, 2);
    ck_assert_uint_eq(nrg, 1);
    NEAR(tr[0].torque_nm, 5.0, 0.0);
    NEAR(tr[0].speed_rpm, 1000.0, 0.0);
    NEAR(tr[0].p_out_w, 5 * w1000, 1e-9);
    NEAR(tr[0].p_out_w / tr[0].p_in_w, 0.8, 1e-12);
    NEAR(tr[1].p_out_w / tr[1].p_in_w, 1.2, 1e-12);
    NEAR(rg[0].torque_nm, 4.0, 0.0);
    NEAR(rg[0].p_in_w, 4 * w1500, 1e-9); /* shaft side feeds the drive */
    NEAR(rg[0].p_out_w / rg[0].p_in_w, 0.7, 1e-12);
    /* without measured power the trip contributes nothing */
    r.ch.has_p_meas = 0;
    drivemap_extract(veh, &trip, &o, tr, &ntr, rg, &nrg, &c);
    ck_assert_uint_eq(c.trips, 2);
    ck_assert_uint_eq(c.trips_without_power, 1);
    ck_assert_uint_eq(ntr, 2);
    free(veh);
}
END_TEST

/* Statistics of {0.01, 0.03, 0.02, 0.06}: mean 0.03, population std
 * sqrt((4 + 0 + 1 + 9) e-4 / 4) = sqrt(3.5e-4), max 0.06. */
START_TEST(test_diff_stats)
{
    const double d[4] = {0.01, 0.03, 0.02, 0.06};
    drivemap_diff s;
    drivemap_diff_of(d, 4, &s);
    ck_assert_int_eq(s.cells, 4);
    NEAR(s.mean_abs_diff, 0.03, 1e-15);
    NEAR(s.std_abs_diff, sqrt(3.5e-4), 1e-15);
    NEAR(s.max_abs_diff, 0.06, 0.0);
    drivemap_diff_of(d, 0, &s);
    ck_assert_int_eq(s.cells, 0);
    ck_assert(isnan(s.mean_abs_diff));
}
END_TEST

/*
 * Comparison classes on the 3 x 3 grid {0, 5, 10} Nm x {0, 250, 500} rpm
 * (min 5, well covered 20 samples); the zero row and column are left out.
 *   point  est   ref   |d|   samples  class
 *   (1,1)  0.80  0.78  0.02  25 est.  well covered
 *   (1,2)  0.85  0.90  0.05  10 est.  sparse (signed -0.05)
 *   (2,1)  0.70  0.70  0      0       filled
 *   (2,2)  0.75  0.65  0.10   3       filled (below min_samples)
 * all: mean 0.0425, max 0.10, deviations -0.0225, 0.0075, -0.0425, 0.0575:
 *   std sqrt((5.0625 + 0.5625 + 18.0625 + 33.0625) e-4 / 4) = sqrt(14.1875e-4).
 * filled: mean 0.05, std 0.05, max 0.10.
 */
START_TEST(test_compare_values)
{
    drivemap_grid *g = grid_new();
    g->n_torque = g->n_speed = 3;
    for (int i = 0; i < 3; i++) {
        g->torque_nm[i] = 5.0 * i;
        g->speed_rpm[i] = 250.0 * i;
    }
    double ref[DRIVEMAP_MAX_CELLS];
    for (int c = 0; c < DRIVEMAP_MAX_CELLS; c++) {
        g->eff[c] = 0.5;
        ref[c] = 0.9; /* on the zero row and column: never compared */
    }
    g->eff[IDX(1, 1)] = 0.80, ref[IDX(1, 1)] = 0.78, g->samples[IDX(1, 1)] = 25;
    g->eff[IDX(1, 2)] = 0.85, ref[IDX(1, 2)] = 0.90, g->samples[IDX(1, 2)] = 10;
    g->eff[IDX(2, 1)] = 0.70, ref[IDX(2, 1)] = 0.70, g->samples[IDX(2, 1)] = 0;
    g->eff[IDX(2, 2)] = 0.75, ref[IDX(2, 2)] = 0.65, g->samples[IDX(2, 2)] = 3;
    g->source[IDX(1, 1)] = g->source[IDX(1, 2)] = DRIVEMAP_ESTIMATED;
    g->source[IDX(2, 1)] = g->source[IDX(2, 2)] = DRIVEMAP_INTERPOLATED;
    drivemap_options o;
    drivemap_options_default(&o);
    drivemap_comparison *c = malloc(sizeof *c);
    drivemap_compare_values(g, ref, &o, c);
    ck_assert_int_eq(c->all.cells, 4);
    NEAR(c->all.mean_abs_diff, 0.0425, 1e-15);
    NEAR(c->all.std_abs_diff, sqrt(14.1875e-4), 1e-15);
    NEAR(c->all.max_abs_diff, 0.10, 1e-15);
    ck_assert_int_eq(c->well_covered.cells, 1);
    NEAR(c->well_covered.mean_abs_diff, 0.02, 1e-15);
    ck_assert_int_eq(c->sparse.cells, 1);
    NEAR(c->sparse.mean_abs_diff, 0.05, 1e-15);
    ck_assert_int_eq(c->filled.cells, 2);
    NEAR(c->filled.mean_abs_diff, 0.05, 1e-15);
    NEAR(c->filled.std_abs_diff, 0.05, 1e-15);
    NEAR(c->filled.max_abs_diff, 0.10, 1e-15);
    NEAR(c->signed_diff[IDX(1, 2)], -0.05, 1e-15);
    ck_assert(isnan(c->signed_diff[IDX(0, 1)]));
    ck_assert(isnan(c->signed_diff[IDX(1, 0)]));
    /* two estimates on different grids cannot be compared point by point */
    drivemap_grid *h = grid_new();
    *h = *g;
    h->speed_rpm[2] = 600.0;
    tw_error err;
    ck_assert_int_eq(drivemap_compare_grids(g, h, &o, c, &err), TW_EINVAL);
    /* on the same grid: only (1,1) and (1,2) are estimated in both; h's
     * (1,2) is 0.80 with 8 samples, so that point is sparse by the smaller count */
    *h = *g;
    h->eff[IDX(1, 2)] = 0.80;
    h->samples[IDX(1, 2)] = 8;
    ck_assert_int_eq(drivemap_compare_grids(g, h, &o, c, &err), TW_OK);
    ck_assert_int_eq(c->all.cells, 2);
    NEAR(c->all.mean_abs_diff, 0.025, 1e-15);
    ck_assert_int_eq(c->well_covered.cells, 1);
    NEAR(c->well_covered.mean_abs_diff, 0.0, 0.0);
    ck_assert_int_eq(c->sparse.cells, 1);
    NEAR(c->sparse.max_abs_diff, 0.05, 1e-15);
    free(h);
    free(c);
    free(g);
}
END_TEST

/*
 * The current maps' drive efficiency at a grid point of the default maps,
 * from their loss model (docs/model.md "Default efficiency maps"): at 10 Nm,
 * 2000 rpm (omega = 209.44 rad/s): motor P = 2094.4 W, loss 1 x 100 + 1.2
 * omega + 20; inverter P_in = P / eta_m, loss 15 + 0.03 P_in + 0.08 x 100.
 * Regeneration through model.md 3.8: (2 - 1/eta_m)(2 - 1/eta_inv).
 */
START_TEST(test_vehicle_eta)
{
    vehicle *v = malloc(sizeof *v);
    vehicle_default(v);
    double w = 2000.0 * M_PI / 30.0, p = 10.0 * w;
    double em = p / (p + 100.0 + 1.2 * w + 20.0);
    double pin = p / em, ei = pin / (pin + 15.0 + 0.03 * pin + 8.0);
    NEAR(drivemap_vehicle_eta(v, 10.0, 2000.0, 0), em * ei, 1e-12);
    NEAR(drivemap_vehicle_eta(v, -10.0, 2000.0, 1), (2.0 - 1.0 / em) * (2.0 - 1.0 / ei), 1e-12);
    /* a flat 0.8 drive map replaces both: 0.8 and (2 - 1/0.8) x 1 = 0.75 */
    const double T[2] = {0, 50}, S[2] = {0, 5000}, E[4] = {0.8, 0.8, 0.8, 0.8};
    tw_error err;
    ck_assert_int_eq(effmap_init(&v->drive_map, 2, T, 2, S, E, &err), TW_OK);
    v->has_drive_map = 1;
    NEAR(drivemap_vehicle_eta(v, 10.0, 2000.0, 0), 0.8, 1e-15);
    NEAR(drivemap_vehicle_eta(v, 10.0, 2000.0, 1), 0.75, 1e-15);
    free(v);
}
END_TEST

START_TEST(test_options_validate)
{
    drivemap_options o;
    tw_error err;
    drivemap_options_default(&o);
    ck_assert_int_eq(drivemap_options_validate(&o, &err), TW_OK);
    NEAR(o.torque_step_nm, 5.0, 0.0);
    NEAR(o.speed_step_rpm, 250.0, 0.0);
    ck_assert_int_eq(o.min_samples, 5);
    o.torque_step_nm = 0.0;
    ck_assert_int_eq(drivemap_options_validate(&o, &err), TW_EINVAL);
    drivemap_options_default(&o);
    o.well_covered_samples = 2; /* below min_samples */
    ck_assert_int_eq(drivemap_options_validate(&o, &err), TW_EINVAL);
}
END_TEST

/* ---- 2. physics on synthetic trips -------------------------------------- */

/*
 * The truth: analytic surfaces, peaks away from the default maps' (which
 * peak near 20-30 Nm at 4000 rpm):
 *   motor    eta_m = 0.93 - 0.35 ((T - 14) / 30)^2 - 0.10 ((n - 2200) / 2000)^2
 *   inverter eta_i = 0.97 - 0.04 ((T - 10) / 30)^2 - 0.02 ((n - 3000) / 3000)^2
 * sampled on 0..40 Nm by 2.5 x 0..5000 rpm by 250 (the estimate's 5 x 250
 * grid points are among them, so the truth there is the analytic value).
 */
static double truth_motor(double t, double n)
{
    double x = (t - 14.0) / 30.0, y = (n - 2200.0) / 2000.0;
    return 0.93 - 0.35 * x * x - 0.10 * y * y;
}

static double truth_inverter(double t, double n)
{
    double x = (t - 10.0) / 30.0, y = (n - 3000.0) / 3000.0;
    return 0.97 - 0.04 * x * x - 0.02 * y * y;
}

#define TNT 17
#define TNS 21

/* The truth vehicle (OUT *v): the defaults with the analytic maps. */
static void truth_vehicle(vehicle *v)
{
    vehicle_default(v);
    double T[TNT], S[TNS], em[TNT * TNS], ei[TNT * TNS];
    for (int i = 0; i < TNT; i++)
        T[i] = 2.5 * i;
    for (int j = 0; j < TNS; j++)
        S[j] = 250.0 * j;
    for (int i = 0; i < TNT; i++)
        for (int j = 0; j < TNS; j++) {
            em[i * TNS + j] = truth_motor(T[i], S[j]);
            ei[i * TNS + j] = truth_inverter(T[i], S[j]);
        }
    /* cannot fail: ascending axes, values in (0.8, 0.97] */
    (void)effmap_init(&v->motor_map_raw, TNT, T, TNS, S, em, NULL);
    (void)effmap_init(&v->inverter_map_raw, TNT, T, TNS, S, ei, NULL);
    v->motor_map = v->motor_map_raw;
    v->inverter_map = v->inverter_map_raw;
    snprintf(v->id, sizeof v->id, "truth-surface");
}

#define SET_TRIPS 8      /* per set: 4 city + 4 highway rides of 30 min */
#define TRIP_MINUTES 30.0
#define NOISE_A 0.3      /* A, current noise */
#define PAYLOAD_KG 85.0

typedef struct fixture {
    vehicle veh;                             /* truth maps, default pre-processing */
    pipeline_result a[SET_TRIPS], b[SET_TRIPS], hold[2];
    drivemap_trip ta[SET_TRIPS], tb[SET_TRIPS], th[2];
    drivemap_options opt;
    drivemap_result *ra, *rb;
} fixture;

static fixture *fx; /* built once in main() before the forks */

/* One synthetic ride generated with gen and pre-processed with proc (OUT
 * *res, *trip). 0 on success. */
static int synth_trip(const vehicle *gen, const vehicle *proc, synth_kind kind, uint64_t seed,
                      pipeline_result *res, drivemap_trip *trip)
{
    synth_options so;
    synth_options_default(&so);
    so.kind = kind;
    so.minutes = TRIP_MINUTES;
    so.seed = seed;
    so.noise_a = NOISE_A;
    so.payload_kg = PAYLOAD_KG;
    trip_raw raw;
    tw_error err;
    pipeline_result_init(res);
    trip->res = res;
    trip->payload_kg = PAYLOAD_KG;
    if (synth_generate(gen, &so, &raw, NULL, &err) != TW_OK) {
        fprintf(stderr, "synth_generate: %s\n", err.message);
        return -1;
    }
    int rc = pipeline_run(&raw, proc, PAYLOAD_KG, res, &err) == TW_OK ? 0 : -1;
    if (rc)
        fprintf(stderr, "pipeline_run: %s\n", err.message);
    trip_raw_free(&raw);
    return rc;
}

/* The grid fixed at 0..35 Nm x 0..4000 rpm so that both sets share it
 * (synthetic rides reach about 30 Nm and 3800 rpm). */
static void fixture_options(drivemap_options *o)
{
    drivemap_options_default(o);
    o->torque_max_nm = 35.0;
    o->speed_max_rpm = 4000.0;
}

static void fixture_free(fixture *f);

/* Two sets of rides and two held-out rides of the truth vehicle, estimated.
 * proc_settings: pre-processing settings to use (NULL: the defaults).
 * Returns NULL on failure (with a message on stderr). Runs outside tests
 * (from main) too, so it does not use ck_assert. */
static fixture *fixture_build(const vehicle *proc_settings)
{
    fixture *f = calloc(1, sizeof *f);
    vehicle *proc = malloc(sizeof *proc);
    tw_error err;
    int rc = -1;
    if (!f || !proc)
        goto out_free;
    truth_vehicle(&f->veh);
    *proc = f->veh;
    if (proc_settings)
        proc->preprocess = proc_settings->preprocess;
    for (int k = 0; k < SET_TRIPS; k++) {
        synth_kind kind = k % 2 ? SYNTH_HIGHWAY : SYNTH_CITY;
        if (synth_trip(&f->veh, proc, kind, 1 + (uint64_t)k, &f->a[k], &f->ta[k]) ||
            synth_trip(&f->veh, proc, kind, 101 + (uint64_t)k, &f->b[k], &f->tb[k]))
            goto out_free;
    }
    if (synth_trip(&f->veh, proc, SYNTH_CITY, 777, &f->hold[0], &f->th[0]) ||
        synth_trip(&f->veh, proc, SYNTH_HIGHWAY, 778, &f->hold[1], &f->th[1]))
        goto out_free;
    fixture_options(&f->opt);
    if (drivemap_estimate(proc, f->ta, SET_TRIPS, f->th, 2, &f->opt, &f->ra, &err) != TW_OK ||
        drivemap_estimate(proc, f->tb, SET_TRIPS, f->th, 2, &f->opt, &f->rb, &err) != TW_OK) {
        fprintf(stderr, "drivemap_estimate: %s\n", err.message);
        goto out_free;
    }
    f->veh = *proc;
    rc = 0;
out_free:
    free(proc);
    if (rc) {
        fixture_free(f);
        f = NULL;
    }
    return f;
}

static void fixture_free(fixture *f)
{
    if (!f)
        return;
    for (int k = 0; k < SET_TRIPS; k++) {
        pipeline_result_free(&f->a[k]);
        pipeline_result_free(&f->b[k]);
    }
    pipeline_result_free(&f->hold[0]);
    pipeline_result_free(&f->hold[1]);
    drivemap_result_free(f->ra);
    drivemap_result_free(f->rb);
    free(f);
}

/* Truth at an estimate's grid point: the analytic product, by hand. */
static double truth_at(double t, double n) { return truth_motor(t, n) * truth_inverter(t, n); }

/* Mean |estimate - truth| over the well-covered grid points (zero row and
 * column out), computed here from the analytic truth, independently of
 * drivemap_compare_vehicle; OUT *cells. */
static double well_covered_error(const drivemap_result *r, int *cells)
{
    const drivemap_grid *g = &r->traction;
    double sum = 0.0;
    *cells = 0;
    for (int i = 1; i < g->n_torque; i++)
        for (int j = 1; j < g->n_speed; j++) {
            int c = IDX(i, j);
            if (g->source[c] != DRIVEMAP_ESTIMATED || g->samples[c] < r->options.well_covered_samples)
                continue;
            sum += fabs(g->eff[c] - truth_at(g->torque_nm[i], g->speed_rpm[j]));
            (*cells)++;
        }
    return *cells ? sum / *cells : NAN;
}

START_TEST(test_synth_truth_well_covered)
{
    const drivemap_result *r = fx->ra;
    int cells;
    double err = well_covered_error(r, &cells);
    fprintf(stderr, "drivemap: well-covered mean |est - truth| %.2f points over %d grid points "
            "(comparison: all %.2f, sparse %.2f, filled %.2f)\n",
            100.0 * err, cells, 100.0 * r->comparison.all.mean_abs_diff,
            100.0 * r->comparison.sparse.mean_abs_diff, 100.0 * r->comparison.filled.mean_abs_diff);
    ck_assert_int_ge(cells, 20);        /* 4 h of riding covers the plane's middle */
    ck_assert_msg(err < 0.02, "well-covered error %.4f >= 0.02", err);
    /* the core comparison against the vehicle's maps says the same */
    ck_assert_int_eq(r->comparison.well_covered.cells, cells);
    NEAR(r->comparison.well_covered.mean_abs_diff, err, 1e-12);
    ck_assert_int_eq(r->reference_is_drive_map, 0);
    /* the sample accounting adds up */
    const drivemap_counts *c = &r->counts;
    ck_assert_uint_eq(c->trips, SET_TRIPS);
    ck_assert_uint_eq(c->trips_without_power, 0);
    ck_assert_uint_eq(c->used_traction, r->traction.n_points);
    ck_assert_uint_eq(c->traction + c->regen,
                      c->used_traction + c->used_regen + c->regen_limited + c->near_rest +
                          c->transient + c->low_power + c->implausible + c->out_of_range);
}
END_TEST

START_TEST(test_synth_holdout_energy)
{
    const drivemap_result *r = fx->ra;
    ck_assert_uint_eq(r->n_holdout, 2);
    ck_assert_uint_eq(r->validation.trips, 2);
    for (int t = 0; t < 2; t++) {
        fprintf(stderr, "drivemap: held-out trip %d energy error %+.2f %% (true maps %+.2f %%), "
                "current error %.2f %% (true maps %.2f %%)\n",
                t, r->holdout_checks[t].energy_error_pct,
                r->holdout_checks_current[t].energy_error_pct,
                r->holdout_checks[t].current_error_pct,
                r->holdout_checks_current[t].current_error_pct);
        ck_assert_msg(fabs(r->holdout_checks[t].energy_error_pct) < 2.0,
                      "held-out trip %d energy error %.3f %%", t,
                      r->holdout_checks[t].energy_error_pct);
    }
    ck_assert(fabs(r->validation.energy_error_pct) < 2.0);
    /* the current error is a mean absolute error relative to the mean
     * |current|: noise of 0.3 A alone is about 0.3 x 0.8 = 0.24 A on a mean
     * of some 8 A, so a few percent, and never above 10 */
    ck_assert(r->validation.current_error_pct > 0.0 && r->validation.current_error_pct < 10.0);
}
END_TEST

START_TEST(test_synth_two_sets)
{
    drivemap_comparison *c = malloc(sizeof *c);
    tw_error err;
    ck_assert_int_eq(drivemap_compare_grids(&fx->ra->traction, &fx->rb->traction, &fx->opt, c, &err),
                     TW_OK);
    fprintf(stderr, "drivemap: two disjoint sets: mean |A - B| %.2f points (std %.2f, max %.2f) "
            "over %d grid points estimated in both\n",
            100.0 * c->all.mean_abs_diff, 100.0 * c->all.std_abs_diff, 100.0 * c->all.max_abs_diff,
            c->all.cells);
    ck_assert_int_ge(c->all.cells, 20);
    ck_assert(c->all.mean_abs_diff < 0.025);
    free(c);
}
END_TEST

/* The regeneration quadrant exists and, where well covered, follows the
 * model's battery-side share (2 - 1/eta_m)(2 - 1/eta_inv) of the truth. */
START_TEST(test_synth_regen)
{
    const drivemap_result *r = fx->ra;
    ck_assert(r->has_regen);
    const drivemap_grid *g = &r->regen;
    /* unlimited braking means |T| < the 15 Nm regen limit: nothing rounds
     * to 20 Nm (17.5 and above) */
    for (int i = 0; i < g->n_torque; i++)
        for (int j = 0; j < g->n_speed; j++)
            if (g->torque_nm[i] >= 20.0)
                ck_assert_int_eq(g->samples[IDX(i, j)], 0);
    double sum = 0.0;
    int cells = 0;
    for (int i = 1; i < g->n_torque; i++)
        for (int j = 1; j < g->n_speed; j++) {
            int c = IDX(i, j);
            if (g->source[c] != DRIVEMAP_ESTIMATED || g->samples[c] < r->options.well_covered_samples)
                continue;
            double t = g->torque_nm[i], n = g->speed_rpm[j];
            double want = (2.0 - 1.0 / truth_motor(t, n)) * (2.0 - 1.0 / truth_inverter(t, n));
            sum += fabs(g->eff[c] - want);
            cells++;
        }
    fprintf(stderr, "drivemap: regen well-covered mean |est - truth| %.2f points over %d\n",
            cells ? 100.0 * sum / cells : NAN, cells);
    ck_assert_int_ge(cells, 5);
    ck_assert(sum / cells < 0.05);
}
END_TEST

/* JSON: the interfaces.md result shape, and the map round-trips into a
 * profile (vehicle_to_json writes "drive_map") that the simulator uses. */
START_TEST(test_json_and_apply)
{
    const drivemap_result *r = fx->ra;
    cJSON *o = NULL;
    ck_assert_int_eq(drivemap_result_to_json(r, &o), TW_OK);
    const cJSON *map = cJSON_GetObjectItemCaseSensitive(o, "map");
    const cJSON *cmp = cJSON_GetObjectItemCaseSensitive(o, "comparison");
    const cJSON *val = cJSON_GetObjectItemCaseSensitive(o, "validation");
    ck_assert(cJSON_IsObject(map) && cJSON_IsObject(cmp) && cJSON_IsObject(val));
    const char *map_keys[] = {"torque_nm", "speed_rpm", "efficiency", "samples"};
    for (int k = 0; k < 4; k++)
        ck_assert(cJSON_IsArray(cJSON_GetObjectItemCaseSensitive(map, map_keys[k])));
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(map, "torque_nm")),
                     r->traction.n_torque);
    const cJSON *row0 = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(map, "samples"), 0);
    ck_assert_int_eq(cJSON_GetArraySize(row0), r->traction.n_speed);
    const char *cmp_keys[] = {"mean_abs_diff", "std_abs_diff", "max_abs_diff", "cells_compared"};
    for (int k = 0; k < 4; k++)
        ck_assert(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(cmp, cmp_keys[k])));
    NEAR(cJSON_GetObjectItemCaseSensitive(cmp, "mean_abs_diff")->valuedouble,
         r->comparison.all.mean_abs_diff, 0.0);
    ck_assert(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(val, "current_error_pct")));
    ck_assert(cJSON_IsNumber(cJSON_GetObjectItemCaseSensitive(val, "energy_error_pct")));

    vehicle *nv = malloc(sizeof *nv), *back = malloc(sizeof *back);
    tw_error err;
    /* applied from the JSON (as the daemon does from a stored job result):
     * the same map, point for point */
    ck_assert_int_eq(drivemap_apply_json(&fx->veh, o, back, &err), TW_OK);
    cJSON_Delete(o);
    ck_assert(back->has_drive_map);
    ck_assert_int_eq(back->drive_map.torque.n, r->traction.n_torque);
    for (int i = 0; i < r->traction.n_torque; i++)
        for (int j = 0; j < r->traction.n_speed; j++)
            NEAR(effmap_at(&back->drive_map, i, j), r->traction.eff[IDX(i, j)], 1e-12);
    ck_assert_int_eq(drivemap_apply(&fx->veh, r, nv, &err), TW_OK);
    ck_assert(nv->has_drive_map);
    ck_assert_int_eq(nv->version, fx->veh.version + 1);
    NEAR(nv->motor_map_scale, 1.0, 0.0);
    /* at a grid point the simulator's eta_m is the map's value, eta_inv 1 */
    ck_assert_int_eq(vehicle_to_json(nv, &o), TW_OK);
    ck_assert(cJSON_IsObject(cJSON_GetObjectItemCaseSensitive(o, "drive_map")));
    ck_assert_int_eq(vehicle_from_json(back, o, &err), TW_OK);
    cJSON_Delete(o);
    ck_assert(back->has_drive_map);
    sim_point pt;
    ck_assert_int_eq(sim_constant_speed(back, PAYLOAD_KG, 40.0, &pt, &err), TW_OK);
    NEAR(pt.eta_inverter, 1.0, 0.0);
    double want = effmap_lookup(&nv->drive_map, pt.motor_torque_nm, pt.motor_rpm);
    want = want < 0.05 ? 0.05 : want > 0.99 ? 0.99 : want; /* the simulator's clamp */
    NEAR(pt.eta_motor, want, 1e-12);
    free(nv);
    free(back);
}
END_TEST

/* With smoothing off the pipeline's torque is the generator's: what is left
 * is noise (0.3 A) and the averaging of a curved surface over a bin. */
START_TEST(test_synth_exact_torque)
{
    vehicle *settings = malloc(sizeof *settings);
    vehicle_default(settings);
    settings->preprocess.speed_sigma_s = 0.0;
    settings->preprocess.distance_sigma_s = 0.0;
    settings->preprocess.elevation_sigma_s = 0.0;
    fixture *f = fixture_build(settings);
    ck_assert_ptr_nonnull(f);
    int cells;
    double err = well_covered_error(f->ra, &cells);
    fprintf(stderr, "drivemap: smoothing off: well-covered error %.2f points over %d, held-out "
            "energy %+.2f %% / %+.2f %%\n",
            100.0 * err, cells, f->ra->holdout_checks[0].energy_error_pct,
            f->ra->holdout_checks[1].energy_error_pct);
    ck_assert_int_ge(cells, 20);
    ck_assert(err < 0.005);
    for (int t = 0; t < 2; t++)
        ck_assert(fabs(f->ra->holdout_checks[t].energy_error_pct) < 1.0);
    fixture_free(f);
    free(settings);
}
END_TEST

static Suite *drivemap_suite(void)
{
    Suite *s = suite_create("drivemap");
    TCase *tc = tcase_create("steps");
    tcase_add_test(tc, test_quantize);
    tcase_add_test(tc, test_robust_keep);
    tcase_add_test(tc, test_build_average);
    tcase_add_test(tc, test_build_outliers);
    tcase_add_test(tc, test_fill);
    tcase_add_test(tc, test_drive_input);
    tcase_add_test(tc, test_extract);
    tcase_add_test(tc, test_diff_stats);
    tcase_add_test(tc, test_compare_values);
    tcase_add_test(tc, test_vehicle_eta);
    tcase_add_test(tc, test_options_validate);
    suite_add_tcase(s, tc);
    TCase *ts = tcase_create("synthetic");
    tcase_set_timeout(ts, 60);
    tcase_add_test(ts, test_synth_truth_well_covered);
    tcase_add_test(ts, test_synth_holdout_energy);
    tcase_add_test(ts, test_synth_two_sets);
    tcase_add_test(ts, test_synth_regen);
    tcase_add_test(ts, test_json_and_apply);
    tcase_add_test(ts, test_synth_exact_torque);
    suite_add_tcase(s, ts);
    return s;
}

int main(void)
{
    fx = fixture_build(NULL);
    if (!fx) {
        fprintf(stderr, "test_drivemap: cannot build the synthetic fixture\n");
        return EXIT_FAILURE;
    }
    SRunner *sr = srunner_create(drivemap_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    fixture_free(fx);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
