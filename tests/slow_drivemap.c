/*
 * slow_drivemap.c - longer runs of core/drivemap (`make test-slow`).
 *
 * 1. Sweeps on synthetic trips whose truth is a physical loss-model surface
 *    (steep at low torque, like a real machine; peak elsewhere than the
 *    default maps'): the estimate against the truth in well-covered grid
 *    points, the held-out energy error and the spread between two disjoint
 *    trip sets, for noise levels, grid steps, both cell estimators and the
 *    pre-processing with and without smoothing. One line per case; loose
 *    bounds only (the tight ones are in test_drivemap.c).
 * 2. Real logs: the EUC World electric-unicycle trips of ../shared/data
 *    (SOURCES.md) where present, skipped cleanly where absent. A direct-drive
 *    unicycle gets its own profile: wheel radius from spec_*.csv, ratio 1,
 *    no chain, mass from the spec's net weight plus the meta file's rider,
 *    auxiliary power = the median battery power at rest in the log. Prints
 *    coverage and the held-out validation next to the default maps'.
 */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "drivemap.h"
#include "synth.h"
#include "tripio.h"
#include "vehicle.h"

#define IDX(i, j) ((i) * EFFMAP_MAX_AXIS + (j))

/* ---- 1. synthetic sweeps ------------------------------------------------ */

/* Truth: eta = P / (P + loss) with loss = k_cu T^2 + k_fe omega + k_w omega^2
 * + P0 (k_cu 0.6 W/Nm^2, k_fe 0.5 W s, k_w 2e-4 W s^2, P0 12 W) for the
 * motor; the inverter a mild bowl 0.97 - 0.04 ((T-10)/30)^2 - 0.02
 * ((n-3000)/3000)^2. Evaluated on 0..40 Nm by 2.5 x 0..5000 rpm by 250, with
 * the zero row and column at 0.5 Nm and 250 rpm (efficiency is 0/0 there). */
static double loss_motor(double t, double n)
{
    double tt = t < 0.5 ? 0.5 : t, w = (n < 250.0 ? 250.0 : n) * M_PI / 30.0;
    double p = tt * w;
    return p / (p + 0.6 * tt * tt + 0.5 * w + 2e-4 * w * w + 12.0);
}

static double bowl_inverter(double t, double n)
{
    double x = (t - 10.0) / 30.0, y = (n - 3000.0) / 3000.0;
    return 0.97 - 0.04 * x * x - 0.02 * y * y;
}

static void loss_vehicle(vehicle *v)
{
    enum { NT = 17, NS = 21 };
    vehicle_default(v);
    double T[NT], S[NS], em[NT * NS], ei[NT * NS];
    for (int i = 0; i < NT; i++)
        T[i] = 2.5 * i;
    for (int j = 0; j < NS; j++)
        S[j] = 250.0 * j;
    for (int i = 0; i < NT; i++)
        for (int j = 0; j < NS; j++) {
            em[i * NS + j] = loss_motor(T[i], S[j]);
            ei[i * NS + j] = bowl_inverter(T[i], S[j]);
        }
    (void)effmap_init(&v->motor_map_raw, NT, T, NS, S, em, NULL);
    (void)effmap_init(&v->inverter_map_raw, NT, T, NS, S, ei, NULL);
    v->motor_map = v->motor_map_raw;
    v->inverter_map = v->inverter_map_raw;
    snprintf(v->id, sizeof v->id, "loss-surface");
}

typedef struct sweep_case {
    const char *name;
    double noise_a;
    double torque_step_nm;
    drivemap_estimator estimator;
    int smoothing_off;
    int rides;       /* per set, half city half highway, 30 min each */
} sweep_case;

typedef struct sweep_out {
    double well_err;      /* mean |est - truth|, well covered */
    int well_cells;
    double all_err;       /* all compared grid points (filled included) */
    double holdout_err[2];
    double two_sets;      /* mean |A - B| over points estimated in both */
    int two_sets_cells;
} sweep_out;

/* One ride of the loss vehicle, pre-processed with proc (OUT *res). */
static void ride(const vehicle *gen, const vehicle *proc, synth_kind kind, uint64_t seed,
                 double noise, pipeline_result *res)
{
    synth_options so;
    synth_options_default(&so);
    so.kind = kind;
    so.minutes = 30.0;
    so.seed = seed;
    so.noise_a = noise;
    trip_raw raw;
    tw_error err;
    ck_assert_int_eq(synth_generate(gen, &so, &raw, NULL, &err), TW_OK);
    pipeline_result_init(res);
    ck_assert_int_eq(pipeline_run(&raw, proc, so.payload_kg, res, &err), TW_OK);
    trip_raw_free(&raw);
}

static void run_case(const sweep_case *sc, sweep_out *out)
{
    vehicle *v = malloc(sizeof *v), *proc = malloc(sizeof *proc);
    loss_vehicle(v);
    *proc = *v;
    if (sc->smoothing_off)
        proc->preprocess.speed_sigma_s = proc->preprocess.distance_sigma_s =
            proc->preprocess.elevation_sigma_s = 0.0;
    const int n = sc->rides;
    pipeline_result *res = calloc((size_t)(2 * n + 2), sizeof *res);
    drivemap_trip *trips = calloc((size_t)(2 * n + 2), sizeof *trips);
    for (int k = 0; k < 2 * n + 2; k++) {
        uint64_t seed = k < n ? 1 + (uint64_t)k : k < 2 * n ? 201 + (uint64_t)k : 901 + (uint64_t)k;
        ride(v, proc, k % 2 ? SYNTH_HIGHWAY : SYNTH_CITY, seed, sc->noise_a, &res[k]);
        trips[k] = (drivemap_trip){&res[k], 85.0};
    }
    drivemap_options o;
    drivemap_options_default(&o);
    o.torque_step_nm = sc->torque_step_nm;
    o.estimator = sc->estimator;
    o.torque_max_nm = 35.0;
    o.speed_max_rpm = 4000.0;
    drivemap_result *ra = NULL, *rb = NULL;
    tw_error err;
    ck_assert_int_eq(drivemap_estimate(proc, trips, (size_t)n, trips + 2 * n, 2, &o, &ra, &err),
                     TW_OK);
    ck_assert_int_eq(drivemap_estimate(proc, trips + n, (size_t)n, trips + 2 * n, 2, &o, &rb, &err),
                     TW_OK);
    out->well_err = ra->comparison.well_covered.mean_abs_diff;
    out->well_cells = ra->comparison.well_covered.cells;
    out->all_err = ra->comparison.all.mean_abs_diff;
    out->holdout_err[0] = ra->holdout_checks[0].energy_error_pct;
    out->holdout_err[1] = ra->holdout_checks[1].energy_error_pct;
    drivemap_comparison *c = malloc(sizeof *c);
    ck_assert_int_eq(drivemap_compare_grids(&ra->traction, &rb->traction, &o, c, &err), TW_OK);
    out->two_sets = c->all.mean_abs_diff;
    out->two_sets_cells = c->all.cells;
    printf("drivemap sweep %-28s well %5.2f pts (%2d)  all %5.2f  held-out %+5.2f %% %+5.2f %%  "
           "A-B %5.2f pts (%2d)\n",
           sc->name, 100.0 * out->well_err, out->well_cells, 100.0 * out->all_err,
           out->holdout_err[0], out->holdout_err[1], 100.0 * out->two_sets, out->two_sets_cells);
    free(c);
    drivemap_result_free(ra);
    drivemap_result_free(rb);
    for (int k = 0; k < 2 * n + 2; k++)
        pipeline_result_free(&res[k]);
    free(res);
    free(trips);
    free(v);
    free(proc);
}

static const sweep_case cases[] = {
    {"default (0.3 A, 5 Nm, ratio)", 0.3, 5.0, DRIVEMAP_RATIO, 0, 8},
    {"mean estimator", 0.3, 5.0, DRIVEMAP_MEAN, 0, 8},
    {"no noise", 0.0, 5.0, DRIVEMAP_RATIO, 0, 8},
    {"1 A noise", 1.0, 5.0, DRIVEMAP_RATIO, 0, 8},
    {"2 A noise", 2.0, 5.0, DRIVEMAP_RATIO, 0, 8},
    {"2 A noise, mean", 2.0, 5.0, DRIVEMAP_MEAN, 0, 8},
    {"2.5 Nm step", 0.3, 2.5, DRIVEMAP_RATIO, 0, 8},
    {"smoothing off", 0.3, 5.0, DRIVEMAP_RATIO, 1, 8},
    {"smoothing off, no noise", 0.0, 5.0, DRIVEMAP_RATIO, 1, 8},
    {"4 rides per set", 0.3, 5.0, DRIVEMAP_RATIO, 0, 4},
    {"16 rides per set", 0.3, 5.0, DRIVEMAP_RATIO, 0, 16},
};

START_TEST(test_sweep)
{
    sweep_out out;
    run_case(&cases[_i], &out);
    /* loose: a physical surface steep at low torque, default smoothing */
    ck_assert(out.well_cells >= 10);
    ck_assert(out.well_err < 0.03);
    ck_assert(fabs(out.holdout_err[0]) < 3.0 && fabs(out.holdout_err[1]) < 3.0);
    ck_assert(out.two_sets < 0.03);
}
END_TEST

/* ---- 2. real logs: EUC World unicycles ----------------------------------- */

#define DATA_DIR "../shared/data/euc_world/"
#define LINE_MAX_BYTES 8192
#define MAX_FIELDS 64

/* Split a CSV line in place at commas (no quoting in these logs). */
static int split(char *line, char **f, int max)
{
    int n = 0;
    char *p = line;
    while (n < max) {
        f[n++] = p;
        char *c = strchr(p, ',');
        if (!c)
            break;
        *c = '\0';
        p = c + 1;
    }
    char *nl = strpbrk(f[n - 1], "\r\n");
    if (nl)
        *nl = '\0';
    return n;
}

static double cell(const char *s)
{
    char *end;
    if (!s || !*s)
        return NAN;
    double x = strtod(s, &end);
    return end == s ? NAN : x;
}

/* An EUC World log as a trip (OUT *raw): time from datetime, speed_kmh from
 * the wheel's speed, battery voltage and current (positive = discharge, as
 * here), GPS position and altitude. 0 on success, -1 when absent. */
static int load_euc(const char *path, trip_raw *raw)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    char line[LINE_MAX_BYTES];
    char *fld[MAX_FIELDS];
    int col[TRIP_CH_COUNT];
    for (int c = 0; c < TRIP_CH_COUNT; c++)
        col[c] = -1;
    trip_raw_init(raw);
    if (!fgets(line, sizeof line, f)) {
        fclose(f);
        return -1;
    }
    int nf = split(line, fld, MAX_FIELDS);
    static const struct {
        const char *name;
        trip_channel ch;
    } map[] = {{"datetime", TRIP_CH_TIME}, {"speed", TRIP_CH_SPEED},  {"voltage", TRIP_CH_VOLT},
               {"current", TRIP_CH_CURR},  {"gps_lat", TRIP_CH_LAT},  {"gps_lon", TRIP_CH_LON},
               {"gps_alt", TRIP_CH_ALT}};
    for (int k = 0; k < nf; k++)
        for (size_t m = 0; m < sizeof map / sizeof map[0]; m++)
            if (strcmp(fld[k], map[m].name) == 0)
                col[map[m].ch] = k;
    for (size_t m = 0; m < sizeof map / sizeof map[0]; m++)
        ck_assert_int_ge(col[map[m].ch], 0);
    for (size_t m = 0; m < sizeof map / sizeof map[0]; m++)
        ck_assert_int_eq(trip_raw_add_channel(raw, map[m].ch), TW_OK);
    raw->time_absolute = 1;
    while (fgets(line, sizeof line, f)) {
        nf = split(line, fld, MAX_FIELDS);
        double t;
        const char *ts = col[TRIP_CH_TIME] < nf ? fld[col[TRIP_CH_TIME]] : "";
        if (tripio_parse_iso8601(ts, strlen(ts), &t) != TW_OK)
            continue;
        ck_assert_int_eq(trip_raw_reserve(raw, raw->n + 1), TW_OK);
        for (size_t m = 0; m < sizeof map / sizeof map[0]; m++) {
            int k = col[map[m].ch];
            raw->ch[map[m].ch][raw->n] =
                map[m].ch == TRIP_CH_TIME ? t : cell(k < nf ? fld[k] : NULL);
        }
        raw->n++;
    }
    fclose(f);
    return raw->n > 0 ? 0 : -1;
}

/* "Field| value" of a spec_*.csv (OUT *value, the first number). */
static int spec_number(const char *path, const char *field, double *value)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    char line[512];
    int rc = -1;
    while (fgets(line, sizeof line, f)) {
        char *bar = strchr(line, '|');
        if (!bar || (size_t)(bar - line) != strlen(field) || strncmp(line, field, strlen(field)))
            continue;
        *value = cell(bar + 1);
        rc = isnan(*value) ? -1 : 0;
        break;
    }
    fclose(f);
    return rc;
}

/* rider_weight of a *_meta.csv (OUT *kg). */
static int meta_rider(const char *path, double *kg)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    char head[512], row[512];
    char *h[MAX_FIELDS], *r[MAX_FIELDS];
    int rc = -1;
    if (fgets(head, sizeof head, f) && fgets(row, sizeof row, f)) {
        int nh = split(head, h, MAX_FIELDS), nr = split(row, r, MAX_FIELDS);
        for (int k = 0; k < nh && k < nr; k++)
            if (strcmp(h[k], "rider_weight") == 0) {
                *kg = cell(r[k]);
                rc = isnan(*kg) ? -1 : 0;
            }
    }
    fclose(f);
    return rc;
}

static int cmp_dbl(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Median battery power V I of the samples at rest (speed < 0.5 km/h). */
static double rest_power_w(const trip_raw *raw)
{
    double *p = malloc(raw->n * sizeof *p);
    size_t n = 0;
    for (size_t k = 0; k < raw->n; k++) {
        double v = raw->ch[TRIP_CH_SPEED][k], u = raw->ch[TRIP_CH_VOLT][k];
        double i = raw->ch[TRIP_CH_CURR][k];
        if (v < 0.5 && isfinite(u) && isfinite(i))
            p[n++] = u * i;
    }
    qsort(p, n, sizeof *p, cmp_dbl);
    double med = n ? p[n / 2] : 0.0;
    free(p);
    return med > 0.0 ? med : 0.0;
}

/* A direct-drive unicycle (OUT *v) from its spec file and the rider mass. */
static int unicycle(vehicle *v, const char *spec, double rider_kg, double aux_w)
{
    double wheel_in, net_kg, volt;
    if (spec_number(spec, "Wheel diameter", &wheel_in) || spec_number(spec, "Net weight", &net_kg) ||
        spec_number(spec, "Tension", &volt))
        return -1;
    vehicle_default(v);
    snprintf(v->id, sizeof v->id, "euc");
    v->wheel_radius_m = wheel_in * 0.0254 / 2.0; /* m */
    v->sprocket_ratio = 1.0;                     /* hub motor */
    v->chain_efficiency = 1.0;
    v->curb_mass_kg = net_kg;
    v->payload_kg = rider_kg;
    /* not published, assumed as tests/slow_doctor.c does: a standing rider's
     * Cd A 0.9 x 0.6 m^2, small tyres' Crr 0.012 */
    v->frontal_area_m2 = 0.6;
    v->drag_coefficient = 0.9;
    v->rolling_resistance = 0.012;
    v->air_density = 1.18;        /* summer, low altitude */
    v->aux_power_w = aux_w;       /* controller, balancing at rest, lights */
    v->nominal_voltage_v = volt;
    v->regen_max_torque_nm = 1000.0; /* the motor is the only brake */
    v->regen_base_speed_rpm = 100000.0;
    return 0;
}

static void report(const char *name, const drivemap_result *r)
{
    const drivemap_grid *g = &r->traction;
    printf("drivemap real %s: %zu s, traction %zu used %zu (near rest %zu, low power %zu, "
           "implausible %zu), grid %d x %d: %d estimated (%d well covered), %d interpolated, "
           "%d border, %d rejected\n",
           name, r->counts.seconds, r->counts.traction, r->counts.used_traction,
           r->counts.near_rest, r->counts.low_power, r->counts.implausible, g->n_torque,
           g->n_speed, g->n_estimated, g->n_well_covered, g->n_interpolated, g->n_border,
           g->n_rejected);
    if (r->has_regen)
        printf("drivemap real %s: regen %zu used, %d estimated (%d well covered)\n", name,
               r->counts.used_regen, r->regen.n_estimated, r->regen.n_well_covered);
    printf("drivemap real %s: held out: estimated map current %.2f %% energy %+.2f %%; default "
           "maps current %.2f %% energy %+.2f %%; fitting trips energy %+.2f %%\n",
           name, r->validation.current_error_pct, r->validation.energy_error_pct,
           r->validation_current.current_error_pct, r->validation_current.energy_error_pct,
           r->fit_validation.energy_error_pct);
    double lo = 1.0, hi = 0.0;
    for (int i = 0; i < g->n_torque; i++)
        for (int j = 0; j < g->n_speed; j++)
            if (g->source[IDX(i, j)] == DRIVEMAP_ESTIMATED) {
                double e = g->eff[IDX(i, j)];
                lo = e < lo ? e : lo;
                hi = e > hi ? e : hi;
            }
    printf("drivemap real %s: estimated efficiencies %.2f .. %.2f\n", name, lo, hi);
}

/* Estimate on fit, validate on hold (pipeline with veh and their payloads). */
static void real_case(const char *name, vehicle *veh, trip_raw *fit, double fit_kg,
                      trip_raw *hold, double hold_kg)
{
    pipeline_result rf, rh;
    pipeline_result_init(&rf);
    pipeline_result_init(&rh);
    tw_error err;
    ck_assert_msg(pipeline_run(fit, veh, fit_kg, &rf, &err) == TW_OK, "%s", err.message);
    ck_assert_msg(pipeline_run(hold, veh, hold_kg, &rh, &err) == TW_OK, "%s", err.message);
    drivemap_trip tf = {&rf, fit_kg}, th = {&rh, hold_kg};
    drivemap_options o;
    drivemap_options_default(&o);
    /* a hub motor turns at wheel speed (0..600 rpm) and a light vehicle
     * needs little torque (mostly 0..20 Nm): a finer grid than the default */
    o.speed_step_rpm = 25.0;
    o.torque_step_nm = 2.5;
    drivemap_result *r = NULL;
    tw_status st = drivemap_estimate(veh, &tf, 1, &th, 1, &o, &r, &err);
    ck_assert_msg(st == TW_OK, "%s: %s", name, err.message);
    report(name, r);
    ck_assert_int_ge(r->traction.n_estimated, 1);
    ck_assert(isfinite(r->validation.energy_error_pct));
    drivemap_result_free(r);
    pipeline_result_free(&rf);
    pipeline_result_free(&rh);
}

/* First or second half of a trip by sample count (OUT *out). */
static void half(const trip_raw *in, int second, trip_raw *out)
{
    trip_raw_init(out);
    size_t mid = in->n / 2, from = second ? mid : 0, to = second ? in->n : mid;
    for (int c = 0; c < TRIP_CH_COUNT; c++)
        if (in->ch[c])
            ck_assert_int_eq(trip_raw_add_channel(out, (trip_channel)c), TW_OK);
    ck_assert_int_eq(trip_raw_reserve(out, to - from), TW_OK);
    for (int c = 0; c < TRIP_CH_COUNT; c++)
        if (in->ch[c])
            memcpy(out->ch[c], in->ch[c] + from, (to - from) * sizeof(double));
    out->n = to - from;
    out->time_absolute = in->time_absolute;
}

START_TEST(test_real_inmotion_v9)
{
    trip_raw a, b;
    double ka, kb;
    if (load_euc(DATA_DIR "inmotion_v9_0.csv", &a) || load_euc(DATA_DIR "inmotion_v9_1.csv", &b) ||
        meta_rider(DATA_DIR "inmotion_v9_0_meta.csv", &ka) ||
        meta_rider(DATA_DIR "inmotion_v9_1_meta.csv", &kb)) {
        printf("drivemap real inmotion_v9: data absent, skipped\n");
        return;
    }
    vehicle *v = malloc(sizeof *v);
    double aux = 0.5 * (rest_power_w(&a) + rest_power_w(&b));
    ck_assert_int_eq(unicycle(v, DATA_DIR "spec_v9.csv", ka, aux), 0);
    printf("drivemap real inmotion_v9: wheel radius %.4f m, mass %.1f + %.0f / %.0f kg, aux %.1f W\n",
           v->wheel_radius_m, v->curb_mass_kg, ka, kb, aux);
    real_case("inmotion_v9 fit 0 hold 1", v, &a, ka, &b, kb);
    real_case("inmotion_v9 fit 1 hold 0", v, &b, kb, &a, ka);
    trip_raw_free(&a);
    trip_raw_free(&b);
    free(v);
}
END_TEST

START_TEST(test_real_begode_blitz)
{
    trip_raw all, a, b;
    double kg;
    if (load_euc(DATA_DIR "begode_blitz_2.csv", &all) ||
        meta_rider(DATA_DIR "begode_blitz_2_meta.csv", &kg)) {
        printf("drivemap real begode_blitz: data absent, skipped\n");
        return;
    }
    vehicle *v = malloc(sizeof *v);
    ck_assert_int_eq(unicycle(v, DATA_DIR "spec_blitz.csv", kg, rest_power_w(&all)), 0);
    printf("drivemap real begode_blitz: wheel radius %.4f m, mass %.1f + %.0f kg, aux %.1f W\n",
           v->wheel_radius_m, v->curb_mass_kg, kg, v->aux_power_w);
    half(&all, 0, &a);
    half(&all, 1, &b);
    real_case("begode_blitz first half, hold second", v, &a, kg, &b, kg);
    trip_raw_free(&all);
    trip_raw_free(&a);
    trip_raw_free(&b);
    free(v);
}
END_TEST

static Suite *slow_suite(void)
{
    Suite *s = suite_create("drivemap-slow");
    TCase *tc = tcase_create("sweeps");
    tcase_set_timeout(tc, 600);
    tcase_add_loop_test(tc, test_sweep, 0, (int)(sizeof cases / sizeof cases[0]));
    suite_add_tcase(s, tc);
    TCase *tr = tcase_create("real");
    tcase_set_timeout(tr, 600);
    tcase_add_test(tr, test_real_inmotion_v9);
    tcase_add_test(tr, test_real_begode_blitz);
    suite_add_tcase(s, tr);
    return s;
}

int main(void)
{
    setvbuf(stdout, NULL, _IOLBF, 0);
    SRunner *sr = srunner_create(slow_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
