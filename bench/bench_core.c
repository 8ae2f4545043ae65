/*
 * bench_core.c - core benchmarks of `make bench`. Prints "bench NAME VALUE UNIT".
 *
 *   sim_samples_per_s     full simulation (every output array), one thread,
 *                         a 2 h 1 Hz synthetic city trip, median of repeats
 *   floor_samples_per_s   a bare loop over the same arrays computing only the
 *                         road-load power: what memory and arithmetic allow
 *   sim_vs_floor          the ratio floor / sim (target <= 3)
 *   preprocess_samples_per_s, preprocess_grade_84m_samples_per_s (grade
 *                         over distance, slope_sigma_m 84 m), csv_parse_mb_per_s
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "pipeline.h"
#include "synth.h"
#include "tripio.h"

#define REPEATS 21

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *x, int n)
{
    qsort(x, (size_t)n, sizeof *x, cmp_double);
    return x[n / 2];
}

/* Road-load power only, the floor of what the simulator can reach. */
__attribute__((noinline)) static void floor_loop(const double *v, const double *theta, size_t n,
                                                 double m, double k_aero, double crr, double *p)
{
    const double mg = m * GRAVITY_MPS2;
    for (size_t i = 0; i < n; i++) {
        double a = i ? v[i] - v[i - 1] : 0.0;
        double f = mg * sin(theta[i]) + k_aero * v[i] * v[i] + mg * crr * cos(theta[i]) + m * a;
        p[i] = f * v[i];
    }
}

typedef struct membuf {
    char *data;
    size_t len, cap;
} membuf;

static int mem_sink(void *ctx, const char *data, size_t len)
{
    membuf *b = ctx;
    if (b->len + len > b->cap) {
        size_t cap = (b->cap + len) * 2;
        char *p = realloc(b->data, cap);
        if (!p)
            return -1;
        b->data = p;
        b->cap = cap;
    }
    memcpy(b->data + b->len, data, len);
    b->len += len;
    return 0;
}

int main(void)
{
    vehicle *veh = malloc(sizeof *veh);
    trip_raw raw;
    pipeline_result res;
    tw_error err;
    synth_options o;
    membuf csv = {0};
    if (!veh)
        return 1;
    vehicle_default(veh);
    synth_options_default(&o);
    o.minutes = 120;
    o.noise_a = 0.5;
    pipeline_result_init(&res);
    if (synth_generate(veh, &o, &raw, NULL, &err) || pipeline_run(&raw, veh, NAN, &res, &err)) {
        fprintf(stderr, "bench: %s\n", err.message);
        return 1;
    }
    const size_t n = res.ch.n;
    const int inner = 40; /* trips per timing */
    double t[REPEATS];
    sim_input in = {.n = n, .dt_s = 1.0, .speed_mps = res.ch.speed_mps,
                    .slope_rad = res.ch.slope_rad, .voltage_v = res.ch.voltage_v,
                    .seg_start = res.ch.seg_start, .payload_kg = 85.0};
    sim_output so = {
        .accel_mps2 = res.accel_mps2, .f_slope_n = res.f_slope_n, .f_aero_n = res.f_aero_n,
        .f_roll_n = res.f_roll_n, .f_acc_n = res.f_acc_n, .f_total_n = res.f_total_n,
        .wheel_torque_nm = res.wheel_torque_nm, .motor_rpm = res.motor_rpm,
        .motor_torque_nm = res.motor_torque_nm, .regen_limit_nm = res.regen_limit_nm,
        .brake_power_w = res.brake_power_w, .eta_motor = res.eta_motor,
        .eta_inverter = res.eta_inverter, .p_motor_w = res.p_motor_w,
        .p_motor_loss_w = res.p_motor_loss_w, .p_inv_loss_w = res.p_inv_loss_w,
        .p_bat_w = res.p_bat_w};
    for (int r = 0; r < REPEATS; r++) {
        double t0 = now_s();
        for (int k = 0; k < inner; k++)
            sim_run(veh, &in, &so, NULL);
        t[r] = now_s() - t0;
    }
    double sim_rate = (double)n * inner / median(t, REPEATS);
    double k_aero = 0.5 * veh->air_density * veh->drag_coefficient * veh->frontal_area_m2;
    for (int r = 0; r < REPEATS; r++) {
        double t0 = now_s();
        for (int k = 0; k < inner; k++)
            floor_loop(res.ch.speed_mps, res.ch.slope_rad, n, 238.0, k_aero,
                       veh->rolling_resistance, res.p_motor_w);
        t[r] = now_s() - t0;
    }
    double floor_rate = (double)n * inner / median(t, REPEATS);
    printf("bench sim_samples_per_s %.0f samples/s\n", sim_rate);
    printf("bench floor_samples_per_s %.0f samples/s\n", floor_rate);
    printf("bench sim_vs_floor %.2f x\n", floor_rate / sim_rate);

    trip_channels ch;
    trip_channels_init(&ch);
    for (int r = 0; r < REPEATS; r++) {
        double t0 = now_s();
        preprocess_run(&raw, veh, NULL, NULL, &ch, NULL);
        t[r] = now_s() - t0;
    }
    printf("bench preprocess_samples_per_s %.0f samples/s\n", (double)raw.n / median(t, REPEATS));
    /* the grade over distance (slope_sigma_m) at the doctor's 0.3 m-jitter sigma */
    vehicle *vd = malloc(sizeof *vd);
    if (!vd)
        return 1;
    *vd = *veh;
    vd->preprocess.slope_sigma_m = 84.375;
    for (int r = 0; r < REPEATS; r++) {
        double t0 = now_s();
        preprocess_run(&raw, vd, NULL, NULL, &ch, NULL);
        t[r] = now_s() - t0;
    }
    free(vd);
    printf("bench preprocess_grade_84m_samples_per_s %.0f samples/s\n",
           (double)raw.n / median(t, REPEATS));
    trip_channels_free(&ch);

    if (tripio_write_csv(&raw, NULL, 0, mem_sink, &csv) != TW_OK)
        return 1;
    for (int r = 0; r < REPEATS; r++) {
        trip_raw parsed;
        double t0 = now_s();
        tripio_parse_csv(csv.data, csv.len, &parsed, NULL);
        t[r] = now_s() - t0;
        trip_raw_free(&parsed);
    }
    printf("bench csv_parse_mb_per_s %.1f MB/s\n", (double)csv.len / 1e6 / median(t, REPEATS));
    printf("bench trip_samples %zu samples\n", n);
    free(csv.data);
    pipeline_result_free(&res);
    trip_raw_free(&raw);
    free(veh);
    return 0;
}
