/*
 * test_doctor.c - Check suite for core/doctor: the hidden-effect proof of
 * issue 5 (docs/doctor.md) and unit-level checks of the report.
 *
 * Ground: synth_generate trips of the default vehicle (Roam Air) carrying a
 * model.md section 6 effect in their "measured" power, run through
 * doctor_run directly. The standard set is six 40-minute rides, city and
 * highway alternating, payloads 85, 100, 115, 130 kg fitted and 145, 160 kg
 * held out (doctor_trip.holdout = 1), seeds base+1 .. base+6, current noise
 * 2 A unless stated.
 *
 * Claims (each a test below):
 *  1. clean (exact GPS): each effect at its realistic size (docs/doctor.md
 *     table) is the only name, its value is within 15 % of the truth
 *     (regen_torque_scale: of its departure from 1), and the held-out RMSE
 *     and |Wh/km error| shrink;
 *  2. controls: nothing hidden names nothing (3 seeds x 1 A / 6 A x GPS
 *     jitter 0 / 0.3 / 1 m);
 *  3. pairs hidden together are both named, each within 15 % (five pairs);
 *     aux_power + aero_drag only partly (asserted as measured, no false
 *     name) - pairs are the doctor's weak spot (docs/doctor.md section 5);
 *  4. GPS jitter 0.3 m: every effect is the only name, within 15 %, the gap
 *     shrinking (grade over distance in the diagnostic view); two pairs;
 *  5. the profile's own pre-processing, nothing hidden: the payload bias of
 *     model.md section 4 shows up (the diagnostic default names nothing);
 *  6. unit checks with hand-derived values (noise-free aux power), apply,
 *     re-simulation, automatic splits, bad input, the text form.
 */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "doctor.h"
#include "pipeline.h"
#include "synth.h"
#include "vehicle.h"

#include "hidden_effects.h"

#define NTRIP 6
#define MINUTES 40.0
#define TOL_REL 0.15 /* issue 5: recover the parameter within 15 % */

static vehicle veh; /* the default profile (its smoothing as shipped) */

static void setup(void) { vehicle_default(&veh); }

/* The effects and their realistic sizes: hidden_effects.h (docs/doctor.md). */

/* ---- trips ------------------------------------------------------------------ */

typedef struct tripset {
    size_t n;
    trip_raw raw[NTRIP];
    doctor_trip trip[NTRIP];
    char id[NTRIP][16];
} tripset;

typedef struct setopts {
    vehicle_effects fx;
    double noise_a, jitter_m, minutes;
    uint64_t seed_base;
    size_t n;       /* trips (NTRIP) */
    int holdout_from; /* trips with index >= this are held out (4); n = none */
} setopts;

static void setopts_default(setopts *s)
{
    vehicle_effects_baseline(&s->fx);
    s->noise_a = 2.0;
    s->jitter_m = 0.0;
    s->minutes = MINUTES;
    s->seed_base = 0;
    s->n = NTRIP;
    s->holdout_from = 4;
}

static void hide(setopts *s, const char *param, double value)
{
    ck_assert_msg(vehicle_effect_find(param) != NULL, "unknown effect %s", param);
    *(double *)((char *)&s->fx + vehicle_effect_find(param)->offset) = value;
}

/* Trip s (1-based): city when odd, highway when even; payload 70 + 15 s kg. */
static void make_trips(const setopts *s, tripset *ts)
{
    ts->n = s->n;
    for (size_t i = 0; i < s->n; i++) {
        int k = (int)i + 1;
        synth_options o;
        synth_options_default(&o);
        o.kind = k % 2 ? SYNTH_CITY : SYNTH_HIGHWAY;
        o.minutes = s->minutes;
        o.seed = s->seed_base + (uint64_t)k;
        o.payload_kg = 70.0 + 15.0 * k;
        o.effects = s->fx;
        o.noise_a = s->noise_a;
        o.gps_jitter_m = s->jitter_m;
        tw_error err;
        tw_status st = synth_generate(&veh, &o, &ts->raw[i], NULL, &err);
        ck_assert_msg(st == TW_OK, "synth_generate: %s", err.message);
        snprintf(ts->id[i], sizeof ts->id[i], "t%d", k);
        ts->trip[i].id = ts->id[i];
        ts->trip[i].raw = &ts->raw[i];
        ts->trip[i].payload_kg = o.payload_kg;
        ts->trip[i].holdout = (int)i >= s->holdout_from;
    }
}

static void free_trips(tripset *ts)
{
    for (size_t i = 0; i < ts->n; i++)
        trip_raw_free(&ts->raw[i]);
}

static cJSON *diagnose(const tripset *ts, const doctor_options *opt, vehicle *cal)
{
    cJSON *rep = NULL;
    tw_error err;
    tw_error_clear(&err);
    tw_status st = doctor_run(&veh, ts->trip, ts->n, opt, &rep, cal, &err);
    ck_assert_msg(st == TW_OK, "doctor_run: %s (%s)", tw_strerror(st), err.message);
    ck_assert_ptr_nonnull(rep);
    /* every step's 95 % interval is centred on its value (value +- 1.96 se) */
    const cJSON *step;
    cJSON_ArrayForEach(step, cJSON_GetObjectItemCaseSensitive(rep, "steps"))
    {
        const cJSON *v = cJSON_GetObjectItemCaseSensitive(step, "value");
        const cJSON *ci = cJSON_GetObjectItemCaseSensitive(step, "ci95");
        ck_assert(cJSON_IsNumber(v) && cJSON_GetArraySize(ci) == 2);
        double lo = cJSON_GetArrayItem(ci, 0)->valuedouble;
        double hi = cJSON_GetArrayItem(ci, 1)->valuedouble;
        ck_assert_msg(lo < v->valuedouble && v->valuedouble < hi &&
                          fabs(0.5 * (lo + hi) - v->valuedouble) <= 1e-9 * (hi - lo),
                      "step interval [%g, %g] not centred on its value %g", lo, hi,
                      v->valuedouble);
    }
    return rep;
}

/* ---- reading the report ----------------------------------------------------- */

static double num(const cJSON *o, const char *k)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, k);
    ck_assert_msg(cJSON_IsNumber(x), "report: '%s' is not a number", k);
    return x->valuedouble;
}

static double block(const cJSON *rep, const char *blk, const char *k)
{
    const cJSON *b = cJSON_GetObjectItemCaseSensitive(rep, blk);
    ck_assert_msg(cJSON_IsObject(b), "report: no '%s' block", blk);
    return num(b, k);
}

static int n_named(const cJSON *rep)
{
    const cJSON *a = cJSON_GetObjectItemCaseSensitive(rep, "named");
    ck_assert_msg(cJSON_IsArray(a), "report: no 'named' array");
    return cJSON_GetArraySize(a);
}

static int is_named(const cJSON *rep, const char *id)
{
    const cJSON *it;
    cJSON_ArrayForEach(it, cJSON_GetObjectItemCaseSensitive(rep, "named"))
        if (cJSON_IsString(it) && strcmp(it->valuestring, id) == 0)
            return 1;
    return 0;
}

/* The step of effect id, or NULL. */
static const cJSON *step_of(const cJSON *rep, const char *id)
{
    const cJSON *s;
    cJSON_ArrayForEach(s, cJSON_GetObjectItemCaseSensitive(rep, "steps"))
    {
        const cJSON *e = cJSON_GetObjectItemCaseSensitive(s, "effect");
        if (cJSON_IsString(e) && strcmp(e->valuestring, id) == 0)
            return s;
    }
    return NULL;
}

static int flag(const cJSON *o, const char *k)
{
    return cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(o, k));
}

/* 1 if some ambiguous group of the report lists effect id. */
static int in_ambiguous(const cJSON *rep, const char *id)
{
    const cJSON *g, *e;
    cJSON_ArrayForEach(g, cJSON_GetObjectItemCaseSensitive(rep, "ambiguous"))
        cJSON_ArrayForEach(e, cJSON_GetObjectItemCaseSensitive(g, "effects"))
            if (cJSON_IsString(e) && strcmp(e->valuestring, id) == 0)
                return 1;
    return 0;
}

/* One line per step for failure messages: "effect=value[A][F]; ..." */
static const char *summary(const cJSON *rep, char *buf, size_t size)
{
    size_t len = 0;
    buf[0] = '\0';
    const cJSON *s;
    cJSON_ArrayForEach(s, cJSON_GetObjectItemCaseSensitive(rep, "steps"))
    {
        const cJSON *e = cJSON_GetObjectItemCaseSensitive(s, "effect");
        const cJSON *v = cJSON_GetObjectItemCaseSensitive(s, "value");
        int w = snprintf(buf + len, size - len, "%s=%.5g%s%s; ",
                         cJSON_IsString(e) ? e->valuestring : "?",
                         cJSON_IsNumber(v) ? v->valuedouble : NAN,
                         flag(s, "ambiguous") ? "[ambiguous]" : "",
                         flag(s, "fragile") ? "[fragile]" : "");
        if (w < 0 || (size_t)w >= size - len)
            break;
        len += (size_t)w;
    }
    if (len == 0)
        snprintf(buf, size, "no steps");
    return buf;
}

/* Relative error of a recovered value (regen_torque_scale: of its departure
 * from the baseline 1). */
static double rel_err(const char *param, double got, double truth)
{
    double base = vehicle_effect_find(param)->baseline;
    return fabs((got - base) - (truth - base)) / fabs(truth - base);
}

/* named == exactly {ids[0..k)}, each value within TOL_REL of its truth. */
static void assert_named_exactly(const cJSON *rep, const hidden *h, int k, const char *what)
{
    char buf[512];
    ck_assert_msg(n_named(rep) == k, "%s: %d named, expected %d (%s)", what, n_named(rep), k,
                  summary(rep, buf, sizeof buf));
    for (int i = 0; i < k; i++) {
        ck_assert_msg(is_named(rep, h[i].id), "%s: %s not named (%s)", what, h[i].id,
                      summary(rep, buf, sizeof buf));
        const cJSON *s = step_of(rep, h[i].id);
        ck_assert_ptr_nonnull(s);
        double v = num(s, "value");
        ck_assert_msg(rel_err(h[i].param, v, h[i].value) <= TOL_REL,
                      "%s: %s = %.5g, truth %.5g (error %.1f %% > 15 %%)", what, h[i].param, v,
                      h[i].value, 100.0 * rel_err(h[i].param, v, h[i].value));
        /* the 95 % interval brackets the value and profile_effects carries it */
        const cJSON *ci = cJSON_GetObjectItemCaseSensitive(s, "ci95");
        ck_assert(cJSON_GetArraySize(ci) == 2);
        ck_assert(cJSON_GetArrayItem(ci, 0)->valuedouble <= v);
        ck_assert(cJSON_GetArrayItem(ci, 1)->valuedouble >= v);
        const cJSON *pe = cJSON_GetObjectItemCaseSensitive(rep, "profile_effects");
        ck_assert_msg(fabs(num(pe, h[i].param) - v) <= 1e-12 * fabs(v) + 1e-15,
                      "profile_effects.%s differs from the step value", h[i].param);
    }
}

/* The gap shrinks: fitting and held-out RMSE, and |held-out Wh/km error|. */
static void assert_gap_shrinks(const cJSON *rep, const char *what)
{
    double r0 = block(rep, "baseline", "rmse_w"), r1 = block(rep, "final", "rmse_w");
    double h0 = block(rep, "baseline", "holdout_rmse_w"), h1 = block(rep, "final", "holdout_rmse_w");
    double e0 = block(rep, "baseline", "holdout_wh_per_km_error_pct");
    double e1 = block(rep, "final", "holdout_wh_per_km_error_pct");
    ck_assert_msg(r1 < r0, "%s: fitting RMSE %.2f -> %.2f W", what, r0, r1);
    ck_assert_msg(h1 < h0, "%s: held-out RMSE %.2f -> %.2f W", what, h0, h1);
    ck_assert_msg(fabs(e1) < fabs(e0), "%s: held-out Wh/km error %+.3f -> %+.3f %%", what, e0,
                  e1);
}

static void assert_nothing_named(const cJSON *rep, const char *what)
{
    char buf[512];
    ck_assert_msg(n_named(rep) == 0, "%s: named %d effects (%s)", what, n_named(rep),
                  summary(rep, buf, sizeof buf));
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(rep, "message");
    ck_assert_msg(cJSON_IsString(m) && strcmp(m->valuestring, "no missing effect found") == 0,
                  "%s: message", what);
    const cJSON *pe = cJSON_GetObjectItemCaseSensitive(rep, "profile_effects");
    ck_assert(cJSON_IsObject(pe) && pe->child == NULL);
}

/* ---- 1. each effect alone, clean conditions --------------------------------- */

START_TEST(test_clean_single_effect)
{
    setup();
    const hidden *h = &effects[_i];
    setopts so;
    setopts_default(&so);
    hide(&so, h->param, h->value);
    tripset ts;
    make_trips(&so, &ts);
    vehicle *cal = malloc(sizeof *cal);
    ck_assert_ptr_nonnull(cal);
    cJSON *rep = diagnose(&ts, NULL, cal);
    char what[96];
    snprintf(what, sizeof what, "clean %s = %g", h->param, h->value);
    assert_named_exactly(rep, h, 1, what);
    assert_gap_shrinks(rep, what);
    /* the calibrated vehicle carries exactly the named value */
    double v = 0.0;
    ck_assert_int_eq(vehicle_get(cal, h->param, &v), TW_OK);
    ck_assert(v == num(step_of(rep, h->id), "value"));
    /* nothing else was ambiguous or fragile on clean data */
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(rep, "ambiguous")), 0);
    cJSON_Delete(rep);
    free(cal);
    free_trips(&ts);
}
END_TEST

/* ---- 2. controls ------------------------------------------------------------ */

/* _i = seed (3) x noise (1 A, 6 A) x jitter (0, 0.3, 1 m) */
START_TEST(test_controls)
{
    setup();
    static const double noise[] = {1.0, 6.0}, jitter[] = {0.0, 0.3, 1.0};
    int seed = _i % 3, ni = (_i / 3) % 2, ji = _i / 6;
    setopts so;
    setopts_default(&so);
    so.seed_base = 100u * (uint64_t)(seed + 1);
    so.noise_a = noise[ni];
    so.jitter_m = jitter[ji];
    so.minutes = 30.0;
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char what[96];
    snprintf(what, sizeof what, "control seeds %d.. noise %g A jitter %g m",
             (int)so.seed_base + 1, so.noise_a, so.jitter_m);
    assert_nothing_named(rep, what);
    /* final = baseline when nothing is named */
    ck_assert(block(rep, "final", "rmse_w") == block(rep, "baseline", "rmse_w"));
    ck_assert(block(rep, "final", "holdout_rmse_w") == block(rep, "baseline", "holdout_rmse_w"));
    /* with 6 trips and their current noise the residual is noise: RMSE about
     * noise_a x the voltage (60-84 V): 60-90 W at 1 A, 360-510 W at 6 A, plus
     * what the GPS jitter does to the slope */
    double r = block(rep, "baseline", "rmse_w");
    ck_assert_msg(r > 55.0 * so.noise_a, "%s: RMSE %.1f W below the noise", what, r);
    if (so.jitter_m == 0.0)
        ck_assert_msg(r < 90.0 * so.noise_a, "%s: RMSE %.1f W above the noise", what, r);
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

/* ---- 3. pairs --------------------------------------------------------------- */

/*
 * Pairs hidden together on the standard set (seeds 1..6, clean): both named,
 * each within 15 %. payload + regen_limit, aux_power + drivetrain_drag,
 * dc_resistance + rotational_inertia and rotational_inertia +
 * rolling_resistance (issue 5's example) hold on every seed set of
 * slow_doctor; dc_resistance + headwind on 3 of 5: on the other two
 * aero_drag is picked for the headwind and reported ambiguous with it, and
 * the constant force it then needs (drivetrain_drag) is ambiguous too, so
 * only dc_resistance is named (no false name).
 */
/* Hide effects[a] and effects[b] together on the standard set (GPS jitter
 * jitter_m): both are named, each within 15 %, and the gap shrinks. */
static void check_pair(int a, int b, double jitter_m)
{
    setup();
    const hidden h[2] = {effects[a], effects[b]};
    setopts so;
    setopts_default(&so);
    so.jitter_m = jitter_m;
    hide(&so, h[0].param, h[0].value);
    hide(&so, h[1].param, h[1].value);
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char what[128];
    snprintf(what, sizeof what, "jitter %g m, pair %s + %s", jitter_m, h[0].id, h[1].id);
    assert_named_exactly(rep, h, 2, what);
    assert_gap_shrinks(rep, what);
    cJSON_Delete(rep);
    free_trips(&ts);
}

START_TEST(test_pairs)
{
    static const int pairs[][2] = {{1, 6}, {5, 7}, {0, 8}, {1, 2}, {2, 4}};
    check_pair(pairs[_i][0], pairs[_i][1], 0.0);
}
END_TEST

/*
 * Pairs under 0.3 m GPS jitter: dc_resistance + rotational_inertia and
 * aux_power + aero_drag, both named within 15 % and the gap shrinking (each
 * on 5 of 5 seed sets in slow_doctor, which prints the other pairs).
 */
START_TEST(test_jitter_pairs)
{
    static const int pairs[][2] = {{1, 2}, {0, 3}};
    check_pair(pairs[_i][0], pairs[_i][1], 0.3);
}
END_TEST

/*
 * aux_power + aero_drag (issue 5's example) is NOT fully recovered on clean
 * data: forward selection first picks headwind (its 2 k w v + k w^2 stands in
 * for a constant plus aero_drag's v^2), which is AMBIGUOUS with aero_drag and
 * a constant force, then aux_power. Measured on seeds 1..6: named =
 * [aux_power] (57.7 W), headwind 2.0 m/s ambiguous with aero_drag +
 * rolling_resistance. What holds, and is asserted: no false name, the named
 * one within 15 %, aero_drag reported (in an ambiguous group), not dropped.
 * (With 0.3 m jitter both are named on these seeds: test_jitter_pairs.)
 */
START_TEST(test_pair_aux_aero_partial)
{
    setup();
    setopts so;
    setopts_default(&so);
    hide(&so, "aux_power_delta_w", 60.0);
    hide(&so, "cda_delta_m2", 0.05);
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char buf[512];
    const cJSON *it;
    cJSON_ArrayForEach(it, cJSON_GetObjectItemCaseSensitive(rep, "named"))
        ck_assert_msg(strcmp(it->valuestring, "aux_power") == 0 ||
                          strcmp(it->valuestring, "aero_drag") == 0,
                      "FALSE NAME %s (%s)", it->valuestring, summary(rep, buf, sizeof buf));
    ck_assert_msg(is_named(rep, "aux_power"), "%s", summary(rep, buf, sizeof buf));
    ck_assert(rel_err("aux_power_delta_w", num(step_of(rep, "aux_power"), "value"), 60.0) <=
              TOL_REL);
    ck_assert_msg(is_named(rep, "aero_drag") || in_ambiguous(rep, "aero_drag"), "%s",
                  summary(rep, buf, sizeof buf));
    const cJSON *aero = step_of(rep, "aero_drag");
    if (aero) /* selected itself, not only listed as another step's alternative */
        ck_assert(rel_err("cda_delta_m2", num(aero, "value"), 0.05) <= TOL_REL);
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

/* ---- 4. GPS jitter 0.3 m ------------------------------------------------------ */

/*
 * GPS jitter 0.3 m (AR(1), correlation 0.95; 0.45 m of altitude noise) on the
 * standard set: each of the 9 effects is named alone, within 15 %, and the
 * gap shrinks. That needs the grade over distance travelled in the
 * diagnostic view (preprocess slope_sigma_m, docs/doctor.md section 1):
 * with the time-domain grade of model.md section 4, payload came out +16 %,
 * rotational_inertia fragile and drivetrain_drag ambiguous.
 */
START_TEST(test_jitter_single_effect)
{
    setup();
    const hidden *h = &effects[_i];
    setopts so;
    setopts_default(&so);
    so.jitter_m = 0.3;
    hide(&so, h->param, h->value);
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char what[96];
    snprintf(what, sizeof what, "jitter 0.3 m, %s = %g", h->param, h->value);
    assert_named_exactly(rep, h, 1, what);
    assert_gap_shrinks(rep, what);
    /* noisy altitude: the view smooths the grade over some tens of metres */
    ck_assert(num(cJSON_GetObjectItemCaseSensitive(rep, "method"), "slope_sigma_m") >= 25.0);
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

/*
 * The drag family near its floor: a 2 m/s headwind (2/5 of the proof size)
 * under 0.3 m of jitter is reported AMBIGUOUS, with aero_drag and a constant
 * force (drivetrain_drag) as the pair that could stand in for it, and
 * nothing is named. The model's wind adds 2 k w v + k w^2, a force linear in
 * speed plus a constant; between 30 and 80 km/h a v^2 term plus a constant
 * matches it to within the noise once the grades are noisy (measured on
 * seeds 1..6: likelihood ratio 2.5 on the fitting data, 13 held out, against
 * the 25 needed; clean, 56). The separating part grows with w: at 5 m/s it
 * is told apart on every seed set of slow_doctor. Asserted: no name, the
 * ambiguity reported, the value still within 15 % (measured on these
 * seeds); or, should the doctor ever tell it apart, headwind named alone.
 */
START_TEST(test_jitter_small_headwind_ambiguous)
{
    setup();
    setopts so;
    setopts_default(&so);
    so.jitter_m = 0.3;
    hide(&so, "headwind_ms", 2.0);
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char buf[512];
    if (is_named(rep, "headwind")) {
        /* a better doctor may tell it apart one day: then named alone */
        const hidden h = {"headwind", "headwind_ms", 2.0};
        assert_named_exactly(rep, &h, 1, "jitter 0.3 m, headwind 2 m/s");
    } else {
        ck_assert_msg(n_named(rep) == 0 && in_ambiguous(rep, "headwind") &&
                          in_ambiguous(rep, "aero_drag"),
                      "expected headwind ambiguous with aero_drag, nothing named (%s)",
                      summary(rep, buf, sizeof buf));
        ck_assert(rel_err("headwind_ms", num(step_of(rep, "headwind"), "value"), 2.0) <=
                  TOL_REL);
    }
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

/* ---- the default pre-processing -------------------------------------------- */

/*
 * What the profile's own pre-processing (speed sigma 1 s, distance 4 s,
 * elevation 10 s) does to the doctor, model.md section 4: with NOTHING
 * hidden, clean data, DOCTOR_PP_PROFILE finds payload of about +8 kg
 * (measured 7.76 kg on seeds 1..6; slow_doctor: 8.7-10 kg on other seeds)
 * - grade smoothing in time makes grade errors around stops and starts that
 * look like extra mass, and speed smoothing flattens acceleration peaks.
 * The doctor says the evidence does not survive the diagnostic
 * pre-processing (yet names it in this mode: docs/doctor.md). The default
 * mode (diagnostic) names nothing on the same trips. Asserted: the payload
 * step exists at 4..15 kg with that remark; diagnostic names nothing.
 */
START_TEST(test_profile_preprocessing_bias)
{
    setup();
    setopts so;
    setopts_default(&so);
    tripset ts;
    make_trips(&so, &ts);
    doctor_options opt;
    doctor_options_default(&opt);
    opt.preprocess = DOCTOR_PP_PROFILE;
    cJSON *rep = diagnose(&ts, &opt, NULL);
    char buf[512];
    const cJSON *p = step_of(rep, "payload");
    ck_assert_msg(p != NULL, "profile pre-processing: %s", summary(rep, buf, sizeof buf));
    double v = num(p, "value");
    ck_assert_msg(v >= 4.0 && v <= 15.0, "payload %.2f kg", v);
    const cJSON *ev = cJSON_GetObjectItemCaseSensitive(p, "evidence");
    ck_assert(cJSON_IsString(ev) &&
              strstr(ev->valuestring, "does NOT survive a change of pre-processing") != NULL);
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(
                         cJSON_GetObjectItemCaseSensitive(rep, "method"), "preprocess")
                         ->valuestring,
                     "profile");
    cJSON_Delete(rep);
    rep = diagnose(&ts, NULL, NULL);
    assert_nothing_named(rep, "diagnostic pre-processing, nothing hidden");
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

/* ---- 5. unit-level checks --------------------------------------------------- */

/*
 * Hand-derived: no current noise, exact GPS, aux_power_delta_w = 60 W. The
 * generator reproduces the simulator exactly (synth.h), and the diagnostic
 * view chooses slope sigma 0 (exact grades leave the smallest residual), so
 * the baseline residual is 60 W at every sample: baseline RMSE 60 W, Wh/km
 * error -100 x 60 n / sum P_meas (n samples of the fitting trips), the aux
 * signature is the constant 1, least squares gives 60 W and the final
 * residual is 0. "Exactly" up to the current column's print rounding: the
 * residual left is a few mW (2.3 mW rms measured), so the tolerances are
 * 1e-3 W and, for the energy, 1e-4 % (60 W +- 1 mW is 2e-5 relative).
 */
START_TEST(test_noise_free_aux_hand_derived)
{
    setup();
    setopts so;
    setopts_default(&so);
    so.noise_a = 0.0;
    so.minutes = 20.0;
    hide(&so, "aux_power_delta_w", 60.0);
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char buf[512];
    ck_assert_msg(n_named(rep) == 1 && is_named(rep, "aux_power"), "%s",
                  summary(rep, buf, sizeof buf));
    ck_assert_msg(fabs(num(step_of(rep, "aux_power"), "value") - 60.0) < 1e-3, "%s",
                  summary(rep, buf, sizeof buf));
    ck_assert(num(cJSON_GetObjectItemCaseSensitive(rep, "method"), "slope_sigma_m") == 0.0);
    ck_assert(fabs(block(rep, "baseline", "rmse_w") - 60.0) < 1e-3);
    ck_assert(fabs(block(rep, "baseline", "holdout_rmse_w") - 60.0) < 1e-3);
    ck_assert(block(rep, "final", "rmse_w") < 1e-2);
    ck_assert(block(rep, "final", "holdout_rmse_w") < 1e-2);
    /* energy error of the fitting trips, from the measured power itself */
    vehicle *off = malloc(sizeof *off);
    ck_assert_ptr_nonnull(off);
    *off = veh;
    off->preprocess.speed_sigma_s = off->preprocess.distance_sigma_s =
        off->preprocess.elevation_sigma_s = 0.0;
    double sum_p = 0.0, n = 0.0;
    pipeline_result pr;
    pipeline_result_init(&pr);
    for (size_t i = 0; i < 4; i++) {
        tw_error err;
        ck_assert_int_eq(pipeline_run(&ts.raw[i], off, ts.trip[i].payload_kg, &pr, &err), TW_OK);
        for (size_t t = 0; t < pr.ch.n; t++)
            sum_p += pr.ch.p_meas_w[t];
        n += (double)pr.ch.n;
    }
    pipeline_result_free(&pr);
    free(off);
    double want = -100.0 * 60.0 * n / sum_p;
    ck_assert_msg(fabs(block(rep, "baseline", "wh_per_km_error_pct") - want) < 1e-4,
                  "baseline Wh/km error %.6f %%, hand-derived %.6f %%",
                  block(rep, "baseline", "wh_per_km_error_pct"), want);
    ck_assert(fabs(block(rep, "final", "wh_per_km_error_pct")) < 1e-4);
    /* where: every speed bin under-predicts by 60 W */
    const cJSON *w;
    int n_where = 0;
    cJSON_ArrayForEach(w, cJSON_GetObjectItemCaseSensitive(rep, "where"))
    {
        ck_assert(fabs(num(w, "mean_residual_w") - 60.0) < 1e-3);
        n_where++;
    }
    ck_assert_int_ge(n_where, 5);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(rep, "where_after")), 0);
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

/*
 * A size the vehicle cannot plausibly have is reported, not named: 130 kg of
 * hidden payload on the Roam Air is beyond half the vehicle with its rider,
 * 0.5 x (153 + 85) = 119 kg (docs/doctor.md section 1, step 6c). The fit
 * still finds it (within 15 %) and says why it is not named.
 */
START_TEST(test_implausible_size)
{
    setup();
    setopts so;
    setopts_default(&so);
    so.minutes = 20.0;
    hide(&so, "payload_delta_kg", 130.0);
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char buf[512];
    ck_assert_msg(n_named(rep) == 0, "%s", summary(rep, buf, sizeof buf));
    const cJSON *st = step_of(rep, "payload");
    ck_assert_ptr_nonnull(st);
    ck_assert(flag(st, "implausible"));
    ck_assert(rel_err("payload_delta_kg", num(st, "value"), 130.0) <= TOL_REL);
    const cJSON *ev = cJSON_GetObjectItemCaseSensitive(st, "evidence");
    ck_assert(cJSON_IsString(ev) && strstr(ev->valuestring, "IMPLAUSIBLE") &&
              strstr(ev->valuestring, "119 kg"));
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

/* No effect: the message, an empty profile_effects, and nothing to apply. */
START_TEST(test_no_effect_report)
{
    setup();
    setopts so;
    setopts_default(&so);
    so.minutes = 20.0;
    tripset ts;
    make_trips(&so, &ts);
    vehicle *cal = malloc(sizeof *cal), *v = malloc(sizeof *v);
    ck_assert(cal && v);
    cJSON *rep = diagnose(&ts, NULL, cal);
    assert_nothing_named(rep, "no effect");
    ck_assert(vehicle_effects_are_baseline(&cal->effects));
    *v = veh;
    tw_error err;
    ck_assert_int_eq(doctor_apply(v, rep, &err), TW_ENODATA);
    /* method block */
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(rep, "method");
    ck_assert(num(m, "fitting_trips") == 4.0 && num(m, "heldout_trips") == 2.0);
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(m, "holdout")->valuestring,
                     "given held-out trips");
    cJSON_Delete(rep);
    free(cal);
    free(v);
    free_trips(&ts);
}
END_TEST

/* doctor_apply on hand-written reports. */
START_TEST(test_apply)
{
    setup();
    vehicle *v = malloc(sizeof *v);
    ck_assert_ptr_nonnull(v);
    *v = veh;
    tw_error err;
    cJSON *r = cJSON_Parse("{\"profile_effects\": {\"aux_power_delta_w\": 42.5, "
                           "\"crr_delta\": 0.003, \"regen_torque_scale\": 0.7}}");
    ck_assert_ptr_nonnull(r);
    ck_assert_int_eq(doctor_apply(v, r, &err), TW_OK);
    ck_assert(v->effects.aux_power_delta_w == 42.5);
    ck_assert(v->effects.crr_delta == 0.003);
    ck_assert(v->effects.regen_torque_scale == 0.7);
    ck_assert(v->effects.inertial_mass_kg == 0.0 && v->effects.drag_torque_nm == 0.0);
    ck_assert(v->curb_mass_kg == veh.curb_mass_kg);
    cJSON_Delete(r);
    /* by id too (vehicle_effect_find accepts either) */
    r = cJSON_Parse("{\"profile_effects\": {\"headwind\": 1.5}}");
    ck_assert_int_eq(doctor_apply(v, r, &err), TW_OK);
    ck_assert(v->effects.headwind_ms == 1.5);
    cJSON_Delete(r);
    /* unknown effect, a non-number, out of its physical bounds, nothing */
    r = cJSON_Parse("{\"profile_effects\": {\"flux_capacitor\": 1}}");
    ck_assert_int_eq(doctor_apply(v, r, &err), TW_EINVAL);
    cJSON_Delete(r);
    r = cJSON_Parse("{\"profile_effects\": {\"crr_delta\": \"high\"}}");
    ck_assert_int_eq(doctor_apply(v, r, &err), TW_EINVAL);
    cJSON_Delete(r);
    r = cJSON_Parse("{\"profile_effects\": {\"dc_resistance_ohm\": -0.1}}");
    ck_assert_int_eq(doctor_apply(v, r, &err), TW_ERANGE);
    cJSON_Delete(r);
    r = cJSON_Parse("{\"profile_effects\": {}}");
    ck_assert_int_eq(doctor_apply(v, r, &err), TW_ENODATA);
    cJSON_Delete(r);
    r = cJSON_Parse("{\"named\": []}");
    ck_assert_int_eq(doctor_apply(v, r, &err), TW_ENODATA);
    cJSON_Delete(r);
    free(v);
}
END_TEST

static double holdout_rmse_sim(const tripset *ts, const vehicle *v)
{
    double rss = 0.0, n = 0.0;
    pipeline_result pr;
    pipeline_result_init(&pr);
    for (size_t i = 0; i < ts->n; i++) {
        if (!ts->trip[i].holdout)
            continue;
        tw_error err;
        ck_assert_int_eq(pipeline_run(&ts->raw[i], v, ts->trip[i].payload_kg, &pr, &err), TW_OK);
        for (size_t t = 0; t < pr.ch.n; t++) {
            double r = pr.ch.p_meas_w[t] - pr.p_bat_w[t];
            rss += r * r;
        }
        n += (double)pr.ch.n;
    }
    pipeline_result_free(&pr);
    return sqrt(rss / n);
}

/* Apply the report, re-simulate with the calibrated profile (its own
 * pre-processing, as a later simulation would): held-out RMSE shrinks, and
 * doctor_apply gives what doctor_run's calibrated vehicle holds. */
START_TEST(test_apply_and_resimulate)
{
    setup();
    setopts so;
    setopts_default(&so);
    hide(&so, "dc_resistance_ohm", 0.15);
    hide(&so, "cda_delta_m2", 0.05);
    tripset ts;
    make_trips(&so, &ts);
    vehicle *cal = malloc(sizeof *cal), *app = malloc(sizeof *app);
    ck_assert(cal && app);
    cJSON *rep = diagnose(&ts, NULL, cal);
    *app = veh;
    tw_error err;
    ck_assert_int_eq(doctor_apply(app, rep, &err), TW_OK);
    ck_assert(memcmp(&app->effects, &cal->effects, sizeof app->effects) == 0);
    ck_assert(app->effects.dc_resistance_ohm > 0.0 && app->effects.cda_delta_m2 > 0.0);
    double before = holdout_rmse_sim(&ts, &veh), after = holdout_rmse_sim(&ts, app);
    ck_assert_msg(after < 0.8 * before, "held-out RMSE %.1f -> %.1f W", before, after);
    /* the calibrated profile round-trips through JSON with its effects */
    cJSON *pj = NULL;
    ck_assert_int_eq(vehicle_to_json(app, &pj), TW_OK);
    vehicle *back = malloc(sizeof *back);
    ck_assert_ptr_nonnull(back);
    ck_assert_int_eq(vehicle_from_json(back, pj, &err), TW_OK);
    ck_assert(fabs(back->effects.dc_resistance_ohm - app->effects.dc_resistance_ohm) <= 1e-12);
    ck_assert(fabs(back->effects.cda_delta_m2 - app->effects.cda_delta_m2) <= 1e-12);
    cJSON_Delete(pj);
    free(back);
    cJSON_Delete(rep);
    free(cal);
    free(app);
    free_trips(&ts);
}
END_TEST

/* One trip, nothing held out: three contiguous blocks. Two trips: leave one
 * out. Both still find a clear effect. */
START_TEST(test_automatic_splits)
{
    setup();
    setopts so;
    setopts_default(&so);
    so.n = 2;
    so.holdout_from = 2;
    hide(&so, "aux_power_delta_w", 60.0);
    tripset ts;
    make_trips(&so, &ts);
    char buf[512];
    /* one trip */
    tripset one = ts;
    one.n = 1;
    cJSON *rep = diagnose(&one, NULL, NULL);
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(rep, "method");
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(m, "holdout")->valuestring,
                     "three contiguous blocks of the trip (linearised)");
    ck_assert(num(m, "fitting_trips") == 1.0 && num(m, "heldout_trips") == 0.0);
    ck_assert_msg(n_named(rep) == 1 && is_named(rep, "aux_power"), "one trip: %s",
                  summary(rep, buf, sizeof buf));
    ck_assert(rel_err("aux_power_delta_w", num(step_of(rep, "aux_power"), "value"), 60.0) <=
              TOL_REL);
    ck_assert(isfinite(block(rep, "baseline", "holdout_rmse_w")));
    ck_assert(block(rep, "final", "holdout_rmse_w") < block(rep, "baseline", "holdout_rmse_w"));
    cJSON_Delete(rep);
    /* two trips */
    rep = diagnose(&ts, NULL, NULL);
    m = cJSON_GetObjectItemCaseSensitive(rep, "method");
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(m, "holdout")->valuestring,
                     "leave-one-trip-out (linearised)");
    ck_assert(num(m, "fitting_trips") == 2.0);
    ck_assert_msg(n_named(rep) == 1 && is_named(rep, "aux_power"), "two trips: %s",
                  summary(rep, buf, sizeof buf));
    ck_assert(block(rep, "final", "holdout_rmse_w") < block(rep, "baseline", "holdout_rmse_w"));
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

START_TEST(test_bad_input)
{
    setup();
    setopts so;
    setopts_default(&so);
    so.n = 2;
    so.minutes = 5.0;
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = NULL;
    tw_error err;
    /* zero trips */
    ck_assert_int_eq(doctor_run(&veh, ts.trip, 0, NULL, &rep, NULL, &err), TW_EINVAL);
    ck_assert_ptr_null(rep);
    /* every trip held out */
    ts.trip[0].holdout = ts.trip[1].holdout = 1;
    ck_assert_int_eq(doctor_run(&veh, ts.trip, 2, NULL, &rep, NULL, &err), TW_EINVAL);
    ck_assert_ptr_null(rep);
    ck_assert_ptr_nonnull(strstr(err.message, "held out"));
    ts.trip[0].holdout = ts.trip[1].holdout = 0;
    /* a trip without measured power: drop voltage, current (and power) */
    trip_raw *r = &ts.raw[1];
    free(r->ch[TRIP_CH_VOLT]);
    free(r->ch[TRIP_CH_CURR]);
    free(r->ch[TRIP_CH_POWER]);
    r->ch[TRIP_CH_VOLT] = r->ch[TRIP_CH_CURR] = r->ch[TRIP_CH_POWER] = NULL;
    tw_error_clear(&err);
    ck_assert_int_eq(doctor_run(&veh, ts.trip, 2, NULL, &rep, NULL, &err), TW_ENODATA);
    ck_assert_ptr_null(rep);
    ck_assert_msg(strstr(err.message, "t2") != NULL, "message names the trip: %s", err.message);
    free_trips(&ts);
}
END_TEST

static int sink_buf(void *ctx, const char *data, size_t len)
{
    char *b = ctx;
    size_t have = strlen(b);
    if (have + len >= 8192)
        return -1;
    memcpy(b + have, data, len);
    b[have + len] = '\0';
    return 0;
}

/* The readable report names the effect and says "no missing effect found"
 * when nothing is named. */
START_TEST(test_format_text)
{
    setup();
    setopts so;
    setopts_default(&so);
    so.minutes = 20.0;
    hide(&so, "dc_resistance_ohm", 0.15);
    tripset ts;
    make_trips(&so, &ts);
    cJSON *rep = diagnose(&ts, NULL, NULL);
    char *text = calloc(8192, 1);
    ck_assert_ptr_nonnull(text);
    ck_assert_int_eq(doctor_format_text(rep, sink_buf, text), TW_OK);
    ck_assert_msg(strstr(text, "3. Named: dc_resistance\n") != NULL, "%s", text);
    ck_assert(strstr(text, "dc_resistance_ohm = ") != NULL);
    cJSON_Delete(rep);
    free_trips(&ts);
    setopts_default(&so);
    so.minutes = 20.0;
    make_trips(&so, &ts);
    rep = diagnose(&ts, NULL, NULL);
    text[0] = '\0';
    ck_assert_int_eq(doctor_format_text(rep, sink_buf, text), TW_OK);
    ck_assert_msg(strstr(text, "3. Named: none (no missing effect found)") != NULL, "%s", text);
    free(text);
    cJSON_Delete(rep);
    free_trips(&ts);
}
END_TEST

static Suite *doctor_suite(void)
{
    Suite *s = suite_create("doctor");
    /* one doctor_run of 6 x 40 min takes about 0.2 s at -O2 (the suite
     * about 7 s; 23 s under ASan + UBSan). Timeouts are per test or loop
     * iteration; make sanitize multiplies them by CK_TIMEOUT_MULTIPLIER=10 */
    TCase *tc = tcase_create("clean");
    tcase_set_timeout(tc, 30);
    tcase_add_loop_test(tc, test_clean_single_effect, 0, N_EFFECTS);
    suite_add_tcase(s, tc);

    TCase *tk = tcase_create("controls");
    tcase_set_timeout(tk, 30);
    tcase_add_loop_test(tk, test_controls, 0, 18);
    suite_add_tcase(s, tk);

    TCase *tp = tcase_create("pairs");
    tcase_set_timeout(tp, 30);
    tcase_add_loop_test(tp, test_pairs, 0, 5);
    tcase_add_test(tp, test_pair_aux_aero_partial);
    suite_add_tcase(s, tp);

    TCase *tj = tcase_create("gps_jitter");
    tcase_set_timeout(tj, 30);
    tcase_add_loop_test(tj, test_jitter_single_effect, 0, N_EFFECTS);
    tcase_add_loop_test(tj, test_jitter_pairs, 0, 2);
    tcase_add_test(tj, test_jitter_small_headwind_ambiguous);
    suite_add_tcase(s, tj);

    TCase *tb = tcase_create("preprocessing");
    tcase_set_timeout(tb, 30);
    tcase_add_test(tb, test_profile_preprocessing_bias);
    suite_add_tcase(s, tb);

    TCase *tu = tcase_create("unit");
    tcase_set_timeout(tu, 30);
    tcase_add_test(tu, test_noise_free_aux_hand_derived);
    tcase_add_test(tu, test_no_effect_report);
    tcase_add_test(tu, test_implausible_size);
    tcase_add_test(tu, test_apply);
    tcase_add_test(tu, test_apply_and_resimulate);
    tcase_add_test(tu, test_automatic_splits);
    tcase_add_test(tu, test_bad_input);
    tcase_add_test(tu, test_format_text);
    suite_add_tcase(s, tu);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(doctor_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
