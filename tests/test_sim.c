/*
 * test_sim.c - Check suite for core/sim (model.md sections 2, 3 and 6).
 *
 * Every expected value is derived in this file from the formulas of model.md
 * with the Roam Air parameters typed in from the table of section 2 (not read
 * back from the program), or from a physical identity (energy conservation of
 * the midpoint scheme). Tolerances: 1e-9 relative where the test evaluates
 * the same closed formula as the code in another order (rounding only); the
 * paper's rounded operating points get the tolerance of their last digit.
 */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"
#include "sim.h"
#include "synth.h"
#include "vehicle.h"

/* model.md section 2, typed in by hand */
#define G 9.81                 /* m/s^2 */
#define M_GROSS 238.0          /* kg, 153 curb + 85 payload */
#define RHO 0.9896             /* kg/m^3 */
#define CDA (0.5 * 0.773)      /* m^2, 0.3865 */
#define CRR 0.01
#define RW 0.2859              /* m */
#define NS (56.0 / 11.0)       /* sprocket ratio */
#define ETAC 0.931
#define PAUX 35.0              /* W */
#define TRMAX 15.0             /* Nm */
#define NR 1500.0              /* rpm */
#define VNOM 72.0              /* V */
#define PI 3.14159265358979323846

#define MAXN 1024

/* |got - want| <= tol, with a readable message */
#define NEAR(got, want, tol)                                                            \
    do {                                                                                \
        double g_ = (got), w_ = (want), t_ = (tol);                                     \
        ck_assert_msg(fabs(g_ - w_) <= t_, "%s = %.12g, expected %.12g (tol %.3g)", #got, \
                      g_, w_, t_);                                                      \
    } while (0)
/* relative 1e-9 (absolute 1e-9 near 0): same formula, other rounding */
#define SAME(got, want) NEAR(got, want, 1e-9 * (fabs(want) > 1.0 ? fabs(want) : 1.0))

/* vehicles are ~270 KB: static storage */
static vehicle veh_a, veh_b, veh_c;

typedef struct simbuf {
    double accel[MAXN], fs[MAXN], fa[MAXN], fr[MAXN], fc[MAXN], f[MAXN], tw[MAXN], rpm[MAXN];
    double tm[MAXN], lim[MAXN], brake[MAXN], em[MAXN], ei[MAXN], pm[MAXN], pml[MAXN],
        pil[MAXN], pb[MAXN];
} simbuf;

static simbuf sb0, sb1;

static void run_sim(const vehicle *v, const sim_input *in, simbuf *b)
{
    ck_assert_uint_le(in->n, MAXN);
    sim_output o = {.accel_mps2 = b->accel, .f_slope_n = b->fs, .f_aero_n = b->fa,
                    .f_roll_n = b->fr, .f_acc_n = b->fc, .f_total_n = b->f,
                    .wheel_torque_nm = b->tw, .motor_rpm = b->rpm, .motor_torque_nm = b->tm,
                    .regen_limit_nm = b->lim, .brake_power_w = b->brake, .eta_motor = b->em,
                    .eta_inverter = b->ei, .p_motor_w = b->pm, .p_motor_loss_w = b->pml,
                    .p_inv_loss_w = b->pil, .p_bat_w = b->pb};
    tw_error err;
    tw_status st = sim_run(v, in, &o, &err);
    ck_assert_msg(st == TW_OK, "sim_run: %s", err.message);
}

static double clamp_eta(double x) { return x < 0.05 ? 0.05 : (x > 0.99 ? 0.99 : x); }

/*
 * Check every output of sample k of a backward-scheme run against model.md
 * section 3 evaluated here from the hand-typed parameters with gross mass m,
 * speed v, previous speed vp (a = (v - vp) / dt), slope th.
 */
static void check_sample(const vehicle *veh, const simbuf *b, int k, double m, double v,
                         double vp, double dt, double th)
{
    double a = (v - vp) / dt;                              /* 3.1 */
    double fs = m * G * sin(th);                           /* 3.2 */
    double fa = 0.5 * RHO * CDA * v * v;
    double fr = m * G * CRR * cos(th);
    double fc = m * a;
    double F = fs + fa + fr + fc;
    double tw = F * RW;                                    /* 3.3 */
    double omega = v * NS / RW;
    double rpm = omega * 30.0 / PI;
    double treq = F >= 0.0 ? tw / (NS * ETAC) : tw * ETAC / NS; /* 3.4 */
    double lim = 0.0, tm = treq;                           /* 3.5 */
    if (F < 0.0) {
        lim = rpm <= NR ? TRMAX : TRMAX * NR / rpm;
        if (v * 3.6 < veh->regen_min_speed_kmh)
            lim = 0.0;
        if (tm < -lim)
            tm = -lim;
    }
    /* wheel braking power -F v, of which the motor takes -tm omega / eta_c at
     * the wheel (tau_w = tau_m N / eta_c when braking) */
    double brake = F < 0.0 ? -F * v + tm * omega / ETAC : 0.0;
    double pm = tm * omega;                                /* 3.6 */
    double em = clamp_eta(veh->motor_map_scale * effmap_lookup(&veh->motor_map, fabs(tm), rpm));
    double ei = clamp_eta(veh->inverter_map_scale *
                          effmap_lookup(&veh->inverter_map, fabs(tm), rpm)); /* 3.7 */
    double pml = (1.0 - em) * fabs(pm) / em;               /* 3.8 */
    double pio = pm + pml;
    double pil = (1.0 - ei) * fabs(pio) / ei;
    double pb = pio + pil + PAUX;

    SAME(b->accel[k], a);
    SAME(b->fs[k], fs);
    SAME(b->fa[k], fa);
    SAME(b->fr[k], fr);
    SAME(b->fc[k], fc);
    SAME(b->f[k], F);
    SAME(b->tw[k], tw);
    SAME(b->rpm[k], rpm);
    SAME(b->tm[k], tm);
    SAME(b->lim[k], lim);
    SAME(b->brake[k], brake);
    SAME(b->em[k], em);
    SAME(b->ei[k], ei);
    SAME(b->pm[k], pm);
    SAME(b->pml[k], pml);
    SAME(b->pil[k], pil);
    SAME(b->pb[k], pb);
    /* the sum of the parts is the whole (3.2, 3.8) */
    SAME(b->f[k], b->fs[k] + b->fa[k] + b->fr[k] + b->fc[k]);
    SAME(b->pb[k], b->pm[k] + b->pml[k] + b->pil[k] + PAUX);
    /* P_m = tau_m omega with omega = rpm pi / 30 */
    SAME(b->pm[k], b->tm[k] * b->rpm[k] * PI / 30.0);
}

/* ---- operating points (model.md section 2) ---------------------------- */

/*
 * 10 km/h, flat, m = 238 kg:
 *   v = 2.77778 m/s; F_aero = 0.5 * 0.9896 * 0.3865 * 7.7160 = 1.4756 N;
 *   F_roll = 238 * 9.81 * 0.01 = 23.3478 N; F = 24.8234 N;
 *   tau_w = F * 0.2859 = 7.0970 Nm; tau_m = 7.0970 / (5.090909 * 0.931) = 1.4974 Nm;
 *   rpm = v N / r_w * 30 / pi = 2.77778 * 17.80661 * 9.549297 = 472.335 rpm.
 * 20 km/h: F_aero = 5.9025 N, F = 29.2503 N, tau_m = 1.7644 Nm, rpm = 944.670.
 * The paper's 472.4 rpm lies 0.065 above the formula (within +-0.1); rpm is
 * linear in speed, so at 20 km/h that offset doubles to 0.13 and the paper's
 * 944.8 is checked with +-0.15 (its own 2 x 472.4 rounding), the formula's
 * value tightly.
 */
START_TEST(test_operating_points)
{
    vehicle_default(&veh_a);
    sim_point pt;
    tw_error err;
    static const double kmh[2] = {10.0, 20.0};
    static const double paper_rpm[2] = {472.4, 944.8}, paper_rpm_tol[2] = {0.1, 0.15};
    static const double paper_nm[2] = {1.50, 1.76};
    for (int i = 0; i < 2; i++) {
        ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, kmh[i], &pt, &err), TW_OK);
        double v = kmh[i] / 3.6;
        double F = 0.5 * RHO * CDA * v * v + M_GROSS * G * CRR;
        double tau = F * RW / (NS * ETAC);
        double rpm = v * NS / RW * 30.0 / PI;
        NEAR(pt.motor_rpm, paper_rpm[i], paper_rpm_tol[i]);
        NEAR(pt.motor_torque_nm, paper_nm[i], 0.01);
        SAME(pt.motor_rpm, rpm);
        SAME(pt.motor_torque_nm, tau);
        /* steady state: P_bat from 3.6-3.8 with the vehicle's maps */
        double omega = v * NS / RW, pm = tau * omega;
        double em = clamp_eta(effmap_lookup(&veh_a.motor_map, tau, rpm));
        double ei = clamp_eta(effmap_lookup(&veh_a.inverter_map, tau, rpm));
        double pio = pm / em;                         /* pm + (1-em) pm / em */
        double pb = pio / ei + PAUX;
        SAME(pt.eta_motor, em);
        SAME(pt.eta_inverter, ei);
        SAME(pt.p_bat_w, pb);
        /* W / (km/h) = Wh/km */
        SAME(pt.wh_per_km, pb / kmh[i]);
    }
    /* hand numbers of the comment, to 1e-4 */
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, 10.0, &pt, &err), TW_OK);
    NEAR(pt.motor_torque_nm, 1.4974, 1e-4);
    NEAR(pt.motor_rpm, 472.335, 1e-3);
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, 20.0, &pt, &err), TW_OK);
    NEAR(pt.motor_torque_nm, 1.7644, 1e-4);
    NEAR(pt.motor_rpm, 944.670, 1e-3);
    /* NaN payload = the vehicle's default (85 kg) */
    sim_point pt2;
    ck_assert_int_eq(sim_constant_speed(&veh_a, NAN, 20.0, &pt2, &err), TW_OK);
    SAME(pt2.p_bat_w, pt.p_bat_w);
    /* invalid speeds */
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, 0.0, &pt, &err), TW_EINVAL);
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, -5.0, &pt, &err), TW_EINVAL);
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, NAN, &pt, &err), TW_EINVAL);
}
END_TEST

/*
 * model.md section 5 remark: between (472.4 rpm, 1.5 Nm) and (944.8 rpm,
 * 1.76 Nm) motor efficiency rises about 7.8 points (accept 6..10) and the
 * inverter about 4.4 (accept 3..6). Taken at the model's own operating points.
 */
START_TEST(test_operating_point_efficiency_rise)
{
    vehicle_default(&veh_a);
    sim_point p10, p20;
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, 10.0, &p10, NULL), TW_OK);
    ck_assert_int_eq(sim_constant_speed(&veh_a, 85.0, 20.0, &p20, NULL), TW_OK);
    double dm = (p20.eta_motor - p10.eta_motor) * 100.0;
    double di = (p20.eta_inverter - p10.eta_inverter) * 100.0;
    ck_assert_msg(dm >= 6.0 && dm <= 10.0, "motor efficiency rise %.3f points", dm);
    ck_assert_msg(di >= 3.0 && di <= 6.0, "inverter efficiency rise %.3f points", di);
}
END_TEST

/* ---- per-sample computation (model.md section 3) ----------------------- */

/*
 * Trace A: v = {10, 12, 9} m/s, theta = {0.05, -0.03, 0.02} rad, dt = 1 s.
 * Hand values (m = 238 kg):
 *   n=0: a = 0; F_slope = 238*9.81*sin 0.05 = 116.690 N; F_aero = 19.124 N;
 *        F_roll = 23.3186 N; F = 159.133 N; rpm = 1700.41; tau_m = 9.5991 Nm.
 *   n=1: a = 2; F_acc = 476 N; F = 456.843 N; tau_m = 27.557 Nm (F >= 0: /(N eta_c)).
 *   n=2: a = -3; F = -628.474 N; tau_w = -179.681 Nm; tau_w eta_c / N = -32.859 Nm;
 *        rpm = 1530.37 > 1500: tau_lim = 15 * 1500 / 1530.37 = 14.7024 Nm, so
 *        tau_m = -14.7024 Nm; the brakes take -F v - 14.7024 * omega / eta_c.
 * Trace B: v = {8, 5, 4.7}, flat:
 *   n=1: a = -3, F = -685.871 N, tau_req = -35.860 Nm, rpm = 850.2 <= 1500:
 *        tau_lim = 15, tau_m = -15;
 *   n=2: a = -0.3, F = -43.828 N, tau_m = tau_w eta_c / N = -2.2915 Nm (not limited).
 */
START_TEST(test_trace_terms)
{
    vehicle_default(&veh_a);
    static const double va[3] = {10.0, 12.0, 9.0}, tha[3] = {0.05, -0.03, 0.02};
    sim_input in = {.n = 3, .dt_s = 1.0, .speed_mps = va, .slope_rad = tha, .payload_kg = 85.0};
    run_sim(&veh_a, &in, &sb0);
    check_sample(&veh_a, &sb0, 0, M_GROSS, 10.0, 10.0, 1.0, 0.05);
    check_sample(&veh_a, &sb0, 1, M_GROSS, 12.0, 10.0, 1.0, -0.03);
    check_sample(&veh_a, &sb0, 2, M_GROSS, 9.0, 12.0, 1.0, 0.02);
    /* the hand numbers above */
    NEAR(sb0.fs[0], 116.690, 1e-3);
    NEAR(sb0.fa[0], 19.124, 1e-3);
    NEAR(sb0.fr[0], 23.3186, 1e-4);
    NEAR(sb0.f[0], 159.133, 1e-3);
    NEAR(sb0.rpm[0], 1700.41, 1e-2);
    NEAR(sb0.tm[0], 9.5991, 1e-4);
    NEAR(sb0.accel[1], 2.0, 1e-12);
    NEAR(sb0.fc[1], 476.0, 1e-9);
    NEAR(sb0.tm[1], 27.557, 1e-3);
    NEAR(sb0.f[2], -628.474, 1e-3);
    NEAR(sb0.tw[2], -179.681, 1e-3);
    NEAR(sb0.lim[2], 14.7024, 1e-4);
    NEAR(sb0.tm[2], -14.7024, 1e-4);
    ck_assert(sb0.brake[2] > 0.0);
    ck_assert(sb0.pb[2] < PAUX); /* regenerating: less than the auxiliaries draw */
    NEAR(sb0.brake[0], 0.0, 1e-12);
    NEAR(sb0.brake[1], 0.0, 1e-12);

    static const double vb[3] = {8.0, 5.0, 4.7};
    sim_input inb = {.n = 3, .dt_s = 1.0, .speed_mps = vb, .payload_kg = 85.0};
    run_sim(&veh_a, &inb, &sb1);
    for (int k = 0; k < 3; k++)
        check_sample(&veh_a, &sb1, k, M_GROSS, vb[k], k ? vb[k - 1] : vb[0], 1.0, 0.0);
    NEAR(sb1.lim[1], 15.0, 1e-12);
    NEAR(sb1.tm[1], -15.0, 1e-12);
    NEAR(sb1.f[1], -685.871, 1e-3);
    NEAR(sb1.tm[2], -2.2915, 1e-4);
    /* not limited: the motor takes all the braking, the brakes nothing */
    NEAR(sb1.brake[2], 0.0, 1e-9);
    /* limited: brakes take -F v - 15 omega / eta_c at the wheel */
    double om1 = 5.0 * NS / RW;
    NEAR(sb1.brake[1], 685.871195 * 5.0 - 15.0 * om1 / ETAC, 1e-3);
}
END_TEST

/* Chain direction rule in isolation: tau_m / tau_w is 1/(N eta_c) when
 * F >= 0 and eta_c / N when F < 0 (and not limited). */
START_TEST(test_chain_direction)
{
    vehicle_default(&veh_a);
    static const double v[3] = {8.0, 8.5, 8.3};   /* F > 0, F > 0, F < 0 small */
    sim_input in = {.n = 3, .dt_s = 1.0, .speed_mps = v, .payload_kg = 85.0};
    run_sim(&veh_a, &in, &sb0);
    ck_assert(sb0.f[1] > 0.0);
    ck_assert(sb0.f[2] < 0.0); /* a = -0.2: -47.6 + 13.6 + 23.3 = -10.6 N */
    SAME(sb0.tm[1] / sb0.tw[1], 1.0 / (NS * ETAC));
    SAME(sb0.tm[2] / sb0.tw[2], ETAC / NS);
    ck_assert(fabs(sb0.tm[2]) < sb0.lim[2]);
}
END_TEST

/* regen_min_speed_kmh: below it tau_lim = 0, the motor takes nothing, the
 * brakes take the whole -F v, and P_bat = P_aux (P_m = 0, no losses). */
START_TEST(test_regen_min_speed)
{
    vehicle_default(&veh_a);
    veh_a.regen_min_speed_kmh = 40.0;
    /* n=1 at 12 m/s = 43.2 km/h >= 40: regenerates; n=2 at 9 m/s = 32.4 < 40: not */
    static const double v[3] = {15.0, 12.0, 9.0};
    sim_input in = {.n = 3, .dt_s = 1.0, .speed_mps = v, .payload_kg = 85.0};
    run_sim(&veh_a, &in, &sb0);
    for (int k = 0; k < 3; k++)
        check_sample(&veh_a, &sb0, k, M_GROSS, v[k], k ? v[k - 1] : v[0], 1.0, 0.0);
    ck_assert(sb0.lim[1] > 0.0);
    ck_assert(sb0.tm[1] < 0.0);
    NEAR(sb0.lim[2], 0.0, 0.0);
    NEAR(sb0.tm[2], 0.0, 0.0);
    NEAR(sb0.pm[2], 0.0, 0.0);
    SAME(sb0.brake[2], -sb0.f[2] * 9.0);
    SAME(sb0.pb[2], PAUX);
}
END_TEST

/* seg_start: a = 0 at a segment start; dt != 1 divides Δv by dt. */
START_TEST(test_segments_and_dt)
{
    vehicle_default(&veh_a);
    static const double v[4] = {5.0, 6.0, 9.0, 8.0};
    static const unsigned char seg[4] = {1, 0, 1, 0};
    sim_input in = {.n = 4, .dt_s = 0.5, .speed_mps = v, .seg_start = seg, .payload_kg = 85.0};
    run_sim(&veh_a, &in, &sb0);
    NEAR(sb0.accel[0], 0.0, 0.0);
    NEAR(sb0.accel[1], 2.0, 1e-12);  /* (6 - 5) / 0.5 */
    NEAR(sb0.accel[2], 0.0, 0.0);    /* segment start */
    NEAR(sb0.accel[3], -2.0, 1e-12); /* (8 - 9) / 0.5 */
    check_sample(&veh_a, &sb0, 1, M_GROSS, 6.0, 5.0, 0.5, 0.0);
    check_sample(&veh_a, &sb0, 2, M_GROSS, 9.0, 9.0, 0.5, 0.0);
    check_sample(&veh_a, &sb0, 3, M_GROSS, 8.0, 9.0, 0.5, 0.0);
}
END_TEST

/* 3.7 scale and clamp: a scale of 0.01 pushes every map value (<= 1) below
 * the floor, so eta = 0.05; an inverter scale of 1.15 pushes values above
 * 0.99/1.15 = 0.861 to the ceiling 0.99 and scales the others. */
START_TEST(test_eta_scale_clamp)
{
    vehicle_default(&veh_a);
    static const double v[3] = {10.0, 12.0, 9.0};
    sim_input in = {.n = 3, .dt_s = 1.0, .speed_mps = v, .payload_kg = 85.0};
    veh_a.motor_map_scale = 0.01;
    veh_a.inverter_map_scale = 0.01;
    run_sim(&veh_a, &in, &sb0);
    for (int k = 0; k < 3; k++) {
        NEAR(sb0.em[k], 0.05, 1e-15);
        NEAR(sb0.ei[k], 0.05, 1e-15);
        check_sample(&veh_a, &sb0, k, M_GROSS, v[k], k ? v[k - 1] : v[0], 1.0, 0.0);
    }
    /* P_m,loss = 0.95/0.05 |P_m| = 19 |P_m| */
    SAME(sb0.pml[1], 19.0 * fabs(sb0.pm[1]));
    veh_a.motor_map_scale = 1.0;
    veh_a.inverter_map_scale = 1.15;
    run_sim(&veh_a, &in, &sb0);
    for (int k = 0; k < 3; k++) {
        double e = effmap_lookup(&veh_a.inverter_map, fabs(sb0.tm[k]), sb0.rpm[k]);
        SAME(sb0.ei[k], e * 1.15 > 0.99 ? 0.99 : e * 1.15);
        check_sample(&veh_a, &sb0, k, M_GROSS, v[k], k ? v[k - 1] : v[0], 1.0, 0.0);
    }
}
END_TEST

START_TEST(test_invalid_input)
{
    vehicle_default(&veh_a);
    double v[2] = {1.0, 2.0}, p[2];
    sim_output o = {.p_bat_w = p};
    sim_input in = {.n = 2, .dt_s = 1.0, .speed_mps = v, .payload_kg = 85.0};
    tw_error err;
    in.n = 0;
    ck_assert_int_eq(sim_run(&veh_a, &in, &o, &err), TW_EINVAL);
    in.n = 2;
    in.dt_s = 0.0;
    ck_assert_int_eq(sim_run(&veh_a, &in, &o, &err), TW_EINVAL);
    in.dt_s = -1.0;
    ck_assert_int_eq(sim_run(&veh_a, &in, &o, &err), TW_EINVAL);
    in.dt_s = NAN;
    ck_assert_int_eq(sim_run(&veh_a, &in, &o, &err), TW_EINVAL);
    in.dt_s = 1.0;
    sim_output none = {0};
    ck_assert_int_eq(sim_run(&veh_a, &in, &none, &err), TW_EINVAL);
    /* only p_bat_w: the rest stays unwritten */
    ck_assert_int_eq(sim_run(&veh_a, &in, &o, &err), TW_OK);
}
END_TEST

/*
 * A long trace (700 samples, more than any internal block size the
 * simulator may use): every sample against section 3, including the ones
 * whose previous sample lies in another block. Speeds 0..~20 m/s with
 * accelerations up to about +-2.4 m/s^2 (propulsion, light and limited
 * braking), slopes up to +-0.06 rad.
 */
static double long_v[700], long_th[700];

START_TEST(test_long_trace)
{
    vehicle_default(&veh_a);
    for (int k = 0; k < 700; k++) {
        double x = 10.0 + 6.0 * sin(k / 9.0) + 3.0 * sin(k / 2.3);
        long_v[k] = x > 0.0 ? x : 0.0;
        long_th[k] = 0.06 * sin(k / 31.0);
    }
    sim_input in = {.n = 700, .dt_s = 1.0, .speed_mps = long_v, .slope_rad = long_th,
                    .payload_kg = 85.0};
    run_sim(&veh_a, &in, &sb0);
    int limited = 0, braking = 0;
    for (int k = 0; k < 700; k++) {
        check_sample(&veh_a, &sb0, k, M_GROSS, long_v[k], k ? long_v[k - 1] : long_v[0], 1.0,
                     long_th[k]);
        braking += sb0.f[k] < 0.0;
        limited += sb0.f[k] < 0.0 && sb0.brake[k] > 1e-9;
    }
    /* the trace exercises both braking regimes */
    ck_assert_int_gt(braking, 50);
    ck_assert_int_gt(limited, 10);
    ck_assert_int_gt(braking - limited, 10);
}
END_TEST

/* ---- discretisation (model.md 3.10) ------------------------------------ */

/*
 * Lossless flat trip rest -> 9 m/s -> rest: Cd = 0, Crr = 0, eta_c = 1,
 * regeneration unlimited (tau_rmax = 1e5 Nm). Then tau_m = F r_w / N,
 * omega = v' N / r_w, P_m = F v' = m a v' with v' the scheme's speed.
 *   midpoint: sum m a vbar dt = m/2 sum (v[n]^2 - v[n-1]^2) = 0 (rest to rest);
 *   backward: sum m a v[n] dt = m/2 sum (v[n]^2 - v[n-1]^2) + m/2 sum (Δv)^2
 *             = m/2 * 40 = 4760 J with Δv = 1,2,3,2,1,0,-2,-3,-2,-2.
 * Tolerance 1e-6 J (sums of ~1e3 J terms).
 */
START_TEST(test_midpoint_energy)
{
    static const double v[11] = {0, 1, 3, 6, 8, 9, 9, 7, 4, 2, 0};
    sim_input in = {.n = 11, .dt_s = 1.0, .speed_mps = v, .payload_kg = 85.0};
    vehicle_default(&veh_a);
    veh_a.drag_coefficient = 0.0;
    veh_a.rolling_resistance = 0.0;
    veh_a.chain_efficiency = 1.0;
    veh_a.regen_max_torque_nm = 1e5;
    ck_assert_int_eq(vehicle_validate(&veh_a, NULL), TW_OK);

    veh_a.discretization = SIM_BACKWARD;
    run_sim(&veh_a, &in, &sb0);
    double e_pm = 0.0, e_fv = 0.0, dv2 = 0.0;
    for (int k = 0; k < 11; k++) {
        e_pm += sb0.pm[k];
        e_fv += sb0.fc[k] * v[k];
        if (k)
            dv2 += (v[k] - v[k - 1]) * (v[k] - v[k - 1]);
    }
    NEAR(dv2, 40.0, 1e-12);
    NEAR(e_fv, M_GROSS * dv2 / 2.0, 1e-6);
    NEAR(e_pm, 4760.0, 1e-6);

    veh_a.discretization = SIM_MIDPOINT;
    run_sim(&veh_a, &in, &sb1);
    double e_pm_mid = 0.0, e_fv_mid = 0.0;
    for (int k = 0; k < 11; k++) {
        double vbar = k ? 0.5 * (v[k] + v[k - 1]) : v[0];
        e_pm_mid += sb1.pm[k];
        e_fv_mid += sb1.fc[k] * vbar;
        /* a stays Δv/Δt; omega and rpm use vbar */
        NEAR(sb1.accel[k], k ? v[k] - v[k - 1] : 0.0, 1e-12);
        SAME(sb1.rpm[k], vbar * NS / RW * 30.0 / PI);
    }
    NEAR(e_fv_mid, 0.0, 1e-6);
    NEAR(e_pm_mid, 0.0, 1e-6);
}
END_TEST

/* Midpoint with the full default model: F_aero and omega from vbar, F_roll
 * and F_slope unchanged, a = Δv/Δt. */
START_TEST(test_midpoint_terms)
{
    vehicle_default(&veh_a);
    veh_a.discretization = SIM_MIDPOINT;
    static const double v[3] = {10.0, 12.0, 9.0}, th[3] = {0.05, -0.03, 0.02};
    sim_input in = {.n = 3, .dt_s = 1.0, .speed_mps = v, .slope_rad = th, .payload_kg = 85.0};
    run_sim(&veh_a, &in, &sb0);
    for (int k = 0; k < 3; k++) {
        double vp = k ? v[k - 1] : v[0], vbar = 0.5 * (v[k] + vp);
        double a = v[k] - vp;
        double F = M_GROSS * G * sin(th[k]) + 0.5 * RHO * CDA * vbar * vbar +
                   M_GROSS * G * CRR * cos(th[k]) + M_GROSS * a;
        SAME(sb0.fa[k], 0.5 * RHO * CDA * vbar * vbar);
        SAME(sb0.fr[k], M_GROSS * G * CRR * cos(th[k]));
        SAME(sb0.fc[k], M_GROSS * a);
        SAME(sb0.f[k], F);
        double omega = vbar * NS / RW;
        SAME(sb0.rpm[k], omega * 30.0 / PI);
        SAME(sb0.pm[k], sb0.tm[k] * omega);
    }
}
END_TEST

/* ---- effects (model.md section 6) --------------------------------------- */

static const double fx_v[5] = {0.0, 6.0, 10.0, 9.0, 4.0};
static const double fx_th[5] = {0.0, 0.04, -0.02, 0.01, -0.05};
static const double fx_volt[5] = {80.0, 78.0, 76.0, 81.0, 79.5};

static void fx_runs(const vehicle *base, const vehicle *fx, const double *volt)
{
    sim_input in = {.n = 5, .dt_s = 1.0, .speed_mps = fx_v, .slope_rad = fx_th,
                    .voltage_v = volt, .payload_kg = 85.0};
    run_sim(base, &in, &sb0);
    run_sim(fx, &in, &sb1);
}

START_TEST(test_effect_aux_power)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.aux_power_delta_w = 50.0;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++)
        NEAR(sb1.pb[k] - sb0.pb[k], 50.0, 1e-9);
}
END_TEST

/* P_bat += R (P_bat / V)^2 with P_bat of step 8; V measured, else 72 V */
START_TEST(test_effect_dc_resistance)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.dc_resistance_ohm = 0.1;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++) {
        double i = sb0.pb[k] / VNOM;
        SAME(sb1.pb[k], sb0.pb[k] + 0.1 * i * i);
    }
    fx_runs(&veh_a, &veh_b, fx_volt);
    for (int k = 0; k < 5; k++) {
        double i = sb0.pb[k] / fx_volt[k];
        SAME(sb1.pb[k], sb0.pb[k] + 0.1 * i * i);
    }
    /* with the voltage, the baseline itself does not change (no effect uses V) */
    simbuf tmp = sb0;
    fx_runs(&veh_a, &veh_b, NULL);
    ck_assert_int_eq(memcmp(tmp.pb, sb0.pb, sizeof tmp.pb), 0);
}
END_TEST

START_TEST(test_effect_rotational_inertia)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.inertial_mass_kg = 20.0;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++) {
        double a = k ? fx_v[k] - fx_v[k - 1] : 0.0;
        SAME(sb1.fc[k], (M_GROSS + 20.0) * a);
        SAME(sb1.fs[k], sb0.fs[k]); /* only F_acc */
        SAME(sb1.fr[k], sb0.fr[k]);
        SAME(sb1.fa[k], sb0.fa[k]);
    }
}
END_TEST

START_TEST(test_effect_aero_drag)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.cda_delta_m2 = 0.1;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++) {
        SAME(sb1.fa[k], 0.5 * RHO * (CDA + 0.1) * fx_v[k] * fx_v[k]);
        SAME(sb1.fr[k], sb0.fr[k]);
        SAME(sb1.fc[k], sb0.fc[k]);
    }
}
END_TEST

START_TEST(test_effect_rolling_resistance)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.crr_delta = 0.005;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++) {
        SAME(sb1.fr[k], M_GROSS * G * (CRR + 0.005) * cos(fx_th[k]));
        SAME(sb1.fs[k], sb0.fs[k]);
        SAME(sb1.fa[k], sb0.fa[k]);
    }
}
END_TEST

/* payload_delta: m += Δ in F_slope, F_roll, F_acc; F_aero untouched */
START_TEST(test_effect_payload)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.payload_delta_kg = 10.0;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++) {
        double m = M_GROSS + 10.0, a = k ? fx_v[k] - fx_v[k - 1] : 0.0;
        SAME(sb1.fs[k], m * G * sin(fx_th[k]));
        SAME(sb1.fr[k], m * G * CRR * cos(fx_th[k]));
        SAME(sb1.fc[k], m * a);
        SAME(sb1.fa[k], sb0.fa[k]);
    }
    /* a trip payload of 95 kg is the same vehicle mass */
    sim_input in = {.n = 5, .dt_s = 1.0, .speed_mps = fx_v, .slope_rad = fx_th,
                    .payload_kg = 95.0};
    run_sim(&veh_a, &in, &sb0);
    for (int k = 0; k < 5; k++)
        SAME(sb0.pb[k], sb1.pb[k]);
}
END_TEST

/* F_aero = rho/2 Cd A (v + w) |v + w|: w = 3 m/s headwind; w = -12 m/s
 * tailwind faster than the vehicle pushes it (negative F_aero). */
START_TEST(test_effect_headwind)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.headwind_ms = 3.0;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++) {
        double u = fx_v[k] + 3.0;
        SAME(sb1.fa[k], 0.5 * RHO * CDA * u * fabs(u));
    }
    veh_b.effects.headwind_ms = -12.0;
    fx_runs(&veh_a, &veh_b, NULL);
    for (int k = 0; k < 5; k++) {
        double u = fx_v[k] - 12.0;
        SAME(sb1.fa[k], 0.5 * RHO * CDA * u * fabs(u));
        ck_assert(sb1.fa[k] < 0.0); /* v <= 10 < 12 */
    }
    /* at v = 10: u = -2, F_aero = -0.19124 * 4 = -0.76496 N */
    NEAR(sb1.fa[2], -0.76496, 1e-5);
}
END_TEST

/* tau_rmax x scale: 7.5 Nm below n_r, 7.5 n_r / rpm above */
START_TEST(test_effect_regen_limit)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.regen_torque_scale = 0.5;
    /* n=1: 5 m/s (850 rpm), a = -3; n=2: 9 m/s (1530 rpm) after 12 m/s, a = -3 */
    static const double v[4] = {8.0, 5.0, 12.0, 9.0};
    sim_input in = {.n = 4, .dt_s = 1.0, .speed_mps = v, .payload_kg = 85.0};
    run_sim(&veh_b, &in, &sb1);
    ck_assert(sb1.f[1] < 0.0 && sb1.f[3] < 0.0);
    NEAR(sb1.lim[1], 7.5, 1e-12);
    NEAR(sb1.tm[1], -7.5, 1e-12);
    ck_assert(sb1.rpm[3] > NR);
    SAME(sb1.lim[3], 7.5 * NR / sb1.rpm[3]);
    SAME(sb1.tm[3], -7.5 * NR / sb1.rpm[3]);
    /* scale 0: no regeneration at all, P_bat = P_aux while braking */
    veh_b.effects.regen_torque_scale = 0.0;
    run_sim(&veh_b, &in, &sb1);
    NEAR(sb1.tm[1], 0.0, 0.0);
    SAME(sb1.pb[1], PAUX);
    SAME(sb1.brake[1], -sb1.f[1] * 5.0);
}
END_TEST

/*
 * drivetrain_drag: tau_m += tau_d when omega > 0, after step 4 and before the
 * regen limit of step 5. A sample is built whose chain torque is exactly
 * -15.3 Nm at 5 m/s (850 rpm, tau_lim = 15): F = -15.3 N / (r_w eta_c),
 * F_acc = F - F_aero - F_roll, a = F_acc / m, v_prev = 5 - a.
 *   no drag:            max(-15.3, -15) = -15
 *   drag 0.5 before:    max(-14.8, -15) = -14.8   (the contract)
 *   drag 0.5 after:     -15 + 0.5 = -14.5         (wrong order)
 */
START_TEST(test_effect_drivetrain_drag)
{
    vehicle_default(&veh_a);
    veh_b = veh_a;
    veh_b.effects.drag_torque_nm = 0.5;
    double v1 = 5.0;
    double F = -15.3 * NS / (RW * ETAC);
    double fa = 0.5 * RHO * CDA * v1 * v1, fr = M_GROSS * G * CRR;
    double a = (F - fa - fr) / M_GROSS;
    /* 0: rest (omega = 0, no drag); 1, 2: propulsion; 3: the -15.3 Nm
     * sample; 4: light braking (not limited) */
    double v[5] = {0.0, 1.0, 5.0 - a, 5.0, 4.8};
    sim_input in = {.n = 5, .dt_s = 1.0, .speed_mps = v, .payload_kg = 85.0};
    run_sim(&veh_a, &in, &sb0);
    run_sim(&veh_b, &in, &sb1);
    /* check the construction of sample 3 */
    NEAR(sb0.tw[3] * ETAC / NS, -15.3, 1e-9);
    NEAR(sb0.tm[3], -15.0, 1e-12);
    NEAR(sb1.tm[3], -14.8, 1e-9);
    /* omega = 0: no drag torque */
    NEAR(sb0.rpm[0], 0.0, 0.0);
    NEAR(sb1.tm[0], sb0.tm[0], 0.0);
    /* propulsion: tau_w / (N eta_c) + tau_d */
    ck_assert(sb1.f[1] > 0.0);
    SAME(sb1.tm[1], sb1.tw[1] / (NS * ETAC) + 0.5);
    SAME(sb1.tm[2], sb1.tw[2] / (NS * ETAC) + 0.5);
    /* light braking: tau_w eta_c / N + tau_d */
    ck_assert(sb1.f[4] < 0.0);
    SAME(sb1.tm[4], sb1.tw[4] * ETAC / NS + 0.5);
    /* forces are not changed by the drag torque */
    for (int k = 0; k < 5; k++)
        SAME(sb1.f[k], sb0.f[k]);
}
END_TEST

/* Every output array of a pipeline run, compared bit for bit. */
static void assert_results_identical(const pipeline_result *x, const pipeline_result *y)
{
    size_t n = x->ch.n;
    ck_assert_uint_eq(n, y->ch.n);
    ck_assert_uint_gt(n, 100);
#define SAME_ARRAY_(f) \
    ck_assert_msg(memcmp(x->f, y->f, n * sizeof(double)) == 0, "array %s differs", #f);
    SAME_ARRAY_(accel_mps2) SAME_ARRAY_(f_slope_n) SAME_ARRAY_(f_aero_n) SAME_ARRAY_(f_roll_n)
    SAME_ARRAY_(f_acc_n) SAME_ARRAY_(f_total_n) SAME_ARRAY_(wheel_torque_nm)
    SAME_ARRAY_(motor_rpm) SAME_ARRAY_(motor_torque_nm) SAME_ARRAY_(regen_limit_nm)
    SAME_ARRAY_(brake_power_w) SAME_ARRAY_(eta_motor) SAME_ARRAY_(eta_inverter)
    SAME_ARRAY_(p_motor_w) SAME_ARRAY_(p_motor_loss_w) SAME_ARRAY_(p_inv_loss_w)
    SAME_ARRAY_(p_bat_w)
#undef SAME_ARRAY_
    ck_assert_int_eq(memcmp(&x->metrics, &y->metrics, sizeof x->metrics), 0);
}

/*
 * Section 3.9: with every effect at its baseline the model is exactly the
 * plain one. A vehicle whose effects were all set and then reset with
 * vehicle_effects_baseline, and one whose zero effects are negative zeros,
 * give bit-identical outputs to the plain default vehicle on a synthetic
 * city trip.
 */
START_TEST(test_baseline_bit_identity)
{
    vehicle_default(&veh_a);
    synth_options so;
    synth_options_default(&so);
    so.minutes = 10.0;
    so.seed = 7;
    trip_raw raw;
    synth_truth truth;
    tw_error err;
    ck_assert_int_eq(synth_generate(&veh_a, &so, &raw, &truth, &err), TW_OK);

    veh_b = veh_a;
    size_t ne;
    const vehicle_effect_info *infos = vehicle_effect_infos(&ne);
    ck_assert_uint_eq(ne, 9);
    for (size_t i = 0; i < ne; i++)
        ck_assert_int_eq(vehicle_set(&veh_b, infos[i].parameter, 0.25 + (double)i), TW_OK);
    ck_assert(!vehicle_effects_are_baseline(&veh_b.effects));
    vehicle_effects_baseline(&veh_b.effects);
    ck_assert(vehicle_effects_are_baseline(&veh_b.effects));

    veh_c = veh_a;
    for (size_t i = 0; i < ne; i++)
        if (infos[i].baseline == 0.0)
            ck_assert_int_eq(vehicle_set(&veh_c, infos[i].parameter, -0.0), TW_OK);
    ck_assert(vehicle_effects_are_baseline(&veh_c.effects));

    pipeline_result ra, rb, rc;
    pipeline_result_init(&ra);
    pipeline_result_init(&rb);
    pipeline_result_init(&rc);
    ck_assert_int_eq(pipeline_run(&raw, &veh_a, NAN, &ra, &err), TW_OK);
    ck_assert_int_eq(pipeline_run(&raw, &veh_b, NAN, &rb, &err), TW_OK);
    ck_assert_int_eq(pipeline_run(&raw, &veh_c, NAN, &rc, &err), TW_OK);
    assert_results_identical(&ra, &rb);
    assert_results_identical(&ra, &rc);
    /* and an effect does change the result */
    veh_b.effects.aux_power_delta_w = 1.0;
    ck_assert_int_eq(pipeline_run(&raw, &veh_b, NAN, &rb, &err), TW_OK);
    ck_assert(memcmp(ra.p_bat_w, rb.p_bat_w, ra.ch.n * sizeof(double)) != 0);
    pipeline_result_free(&ra);
    pipeline_result_free(&rb);
    pipeline_result_free(&rc);
    trip_raw_free(&raw);
}
END_TEST

static Suite *sim_suite(void)
{
    Suite *s = suite_create("sim");
    TCase *tc = tcase_create("model");
    tcase_add_test(tc, test_operating_points);
    tcase_add_test(tc, test_operating_point_efficiency_rise);
    tcase_add_test(tc, test_trace_terms);
    tcase_add_test(tc, test_chain_direction);
    tcase_add_test(tc, test_regen_min_speed);
    tcase_add_test(tc, test_segments_and_dt);
    tcase_add_test(tc, test_eta_scale_clamp);
    tcase_add_test(tc, test_invalid_input);
    tcase_add_test(tc, test_long_trace);
    tcase_add_test(tc, test_midpoint_energy);
    tcase_add_test(tc, test_midpoint_terms);
    suite_add_tcase(s, tc);
    TCase *te = tcase_create("effects");
    tcase_add_test(te, test_effect_aux_power);
    tcase_add_test(te, test_effect_dc_resistance);
    tcase_add_test(te, test_effect_rotational_inertia);
    tcase_add_test(te, test_effect_aero_drag);
    tcase_add_test(te, test_effect_rolling_resistance);
    tcase_add_test(te, test_effect_payload);
    tcase_add_test(te, test_effect_headwind);
    tcase_add_test(te, test_effect_regen_limit);
    tcase_add_test(te, test_effect_drivetrain_drag);
    tcase_add_test(te, test_baseline_bit_identity);
    suite_add_tcase(s, te);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(sim_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed != 0;
}
