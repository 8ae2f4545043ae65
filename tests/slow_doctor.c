/*
 * slow_doctor.c - the wider hidden-effect sweep of the model doctor (issue 5,
 * docs/doctor.md), run by `make test-slow`.
 *
 * It prints, and does not judge except for two stated bounds:
 *  1. a recovery table: effect x size (realistic, half) x condition (clean,
 *     light / heavy current noise, 10-minute trips, GPS jitter 0.3 / 1 / 2 m,
 *     the profile's own pre-processing) over TW_SLOW_SEEDS seeds (5): named
 *     correctly (named == [truth]), runs with a false name, runs where the
 *     truth was reported ambiguous / fragile / not found, the median and
 *     largest parameter error of the correct runs, and runs where the
 *     held-out RMSE and |Wh/km error| shrank;
 *  2. controls (nothing hidden) per condition, 2 x the seeds;
 *  3. pairs in clean conditions and with 0.3 m jitter;
 *  4. the default pre-processing (DOCTOR_PP_PROFILE) on clean data: the
 *     inertia and payload it reports with nothing hidden;
 *  5. the real logs of ../shared/data where present: EUC World (three
 *     logs), BMW i3 (14), Nissan Leaf (one LeafSpy log in six chunks).
 *
 * The bounds (exit 1 when broken): with one effect or none hidden, the
 * doctor's diagnostic pre-processing and GPS jitter of at most 0.3 m, no run
 * names an effect that is not hidden (false-name rate 0): a false name is
 * worse than none. And issue 5's proof: every effect at its realistic size,
 * clean (2 A) and under 0.3 m of jitter, is named alone within 15 % with
 * the held-out RMSE and |Wh/km error| shrinking, in every seed set. Under strong jitter (1-2 m), with the profile's
 * pre-processing, and for pairs the false names are counted and printed,
 * not failed on: pairs DO produce false names today (forward selection
 * keeps a first pick that stands in for the two; docs/doctor.md).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "doctor.h"
#include "drivemap.h"
#include "pipeline.h"
#include "synth.h"
#include "tripio.h"
#include "vehicle.h"

#include "hidden_effects.h" /* the effects and their realistic sizes */

#define NTRIP 6
#define MAXRUN 64

static vehicle veh;


typedef struct condition {
    const char *name;
    double noise_a, jitter_m, minutes;
    doctor_preprocess pp;
    int bounded; /* the false-name bound applies */
    int proof;   /* issue 5's proof: every effect at its realistic size named, every seed set */
} condition;

static const condition conds[] = {
    {"clean 2A", 2.0, 0.0, 40.0, DOCTOR_PP_DIAGNOSTIC, 1, 1},
    {"noise 1A", 1.0, 0.0, 40.0, DOCTOR_PP_DIAGNOSTIC, 1, 0},
    {"noise 6A", 6.0, 0.0, 40.0, DOCTOR_PP_DIAGNOSTIC, 1, 0},
    {"10 min", 2.0, 0.0, 10.0, DOCTOR_PP_DIAGNOSTIC, 1, 0},
    {"jit 0.3m", 2.0, 0.3, 40.0, DOCTOR_PP_DIAGNOSTIC, 1, 1},
    {"jit 0.3m 6A", 6.0, 0.3, 40.0, DOCTOR_PP_DIAGNOSTIC, 1, 0},
    {"jit 1m", 2.0, 1.0, 40.0, DOCTOR_PP_DIAGNOSTIC, 0, 0},
    {"jit 2m", 2.0, 2.0, 40.0, DOCTOR_PP_DIAGNOSTIC, 0, 0},
    {"profile pp", 2.0, 0.0, 40.0, DOCTOR_PP_PROFILE, 0, 0},
};
#define N_CONDS (int)(sizeof conds / sizeof conds[0])

static int n_seeds = 5;
static long n_runs = 0, bounded_false = 0, n_worse = 0, pair_false = 0, n_final_moved = 0;
static long proof_missed = 0; /* proof cells (realistic size, clean or 0.3 m jitter) missed */
static int proof_ran = 0;     /* the recovery table ran: the proof bound was checked */

static int in_pairs = 0; /* pairs: false names counted, not bounded */
static double run_seconds = 0.0;

/* ---- running the doctor on a synthetic set ----------------------------- */

typedef struct outcome {
    int n_named, correct, false_names, truth_named;
    int ambiguous, fragile; /* a truth (or a confounder of it) reported so */
    double err_pct[4];      /* per truth, when named */
    int gap_shrinks;
    int worse;              /* applying the named effects worsens the fitting RMSE */
    char steps[400];
} outcome;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double jnum(const cJSON *o, const char *k)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(x) ? x->valuedouble : NAN;
}

static double blk(const cJSON *rep, const char *b, const char *k)
{
    return jnum(cJSON_GetObjectItemCaseSensitive(rep, b), k);
}

/* A report that names nothing must leave "final" at "baseline" (final is
 * what applying the report gives); counts the reports where it does not. */
static void check_final(const cJSON *rep)
{
    if (cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(rep, "named")) == 0 &&
        fabs(blk(rep, "final", "rmse_w") - blk(rep, "baseline", "rmse_w")) > 1e-9)
        n_final_moved++;
}

static int named_has(const cJSON *rep, const char *id)
{
    const cJSON *it;
    cJSON_ArrayForEach(it, cJSON_GetObjectItemCaseSensitive(rep, "named"))
        if (cJSON_IsString(it) && strcmp(it->valuestring, id) == 0)
            return 1;
    return 0;
}

static void steps_text(const cJSON *rep, char *buf, size_t size)
{
    size_t len = 0;
    buf[0] = '\0';
    const cJSON *s;
    cJSON_ArrayForEach(s, cJSON_GetObjectItemCaseSensitive(rep, "steps"))
    {
        const cJSON *e = cJSON_GetObjectItemCaseSensitive(s, "effect");
#define FLAG_(key, mark) (cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(s, key)) ? mark : "")
        int w = snprintf(buf + len, size - len, "%s%s=%.4g%s%s%s%s", len ? " " : "",
                         cJSON_IsString(e) ? e->valuestring : "?", jnum(s, "value"),
                         FLAG_("ambiguous", "(A)"), FLAG_("fragile", "(F)"),
                         FLAG_("weak_alone", "(W)"), FLAG_("implausible", "(I)"));
#undef FLAG_
        if (w < 0 || (size_t)w >= size - len)
            break;
        len += (size_t)w;
    }
}

static double rel_err_pct(const char *param, double got, double truth)
{
    double base = vehicle_effect_find(param)->baseline;
    return 100.0 * fabs((got - base) - (truth - base)) / fabs(truth - base);
}

/* Generate the standard set (trip k = 1..6: city when odd, highway when even,
 * payload 70 + 15 k, seed base + k, trips 5 and 6 held out) with the hidden
 * effects h[0..nh) scaled by `scale`, run the doctor, classify. Returns 0, or
 * -1 on a failure (printed). */
static int run_set(const condition *c, uint64_t base, const hidden *h, int nh, double scale,
                   outcome *oc, cJSON **keep)
{
    static trip_raw raw[NTRIP];
    doctor_trip tr[NTRIP];
    vehicle_effects fx;
    vehicle_effects_baseline(&fx);
    for (int i = 0; i < nh; i++) {
        const vehicle_effect_info *e = vehicle_effect_find(h[i].param);
        *(double *)((char *)&fx + e->offset) = e->baseline + scale * (h[i].value - e->baseline);
    }
    for (int i = 0; i < NTRIP; i++) {
        int k = i + 1;
        synth_options o;
        synth_options_default(&o);
        o.kind = k % 2 ? SYNTH_CITY : SYNTH_HIGHWAY;
        o.minutes = c->minutes;
        o.seed = base + (uint64_t)k;
        o.payload_kg = 70.0 + 15.0 * k;
        o.effects = fx;
        o.noise_a = c->noise_a;
        o.gps_jitter_m = c->jitter_m;
        tw_error err;
        if (synth_generate(&veh, &o, &raw[i], NULL, &err) != TW_OK) {
            fprintf(stderr, "synth_generate: %s\n", err.message);
            for (int j = 0; j < i; j++)
                trip_raw_free(&raw[j]);
            return -1;
        }
        tr[i].id = "synth";
        tr[i].raw = &raw[i];
        tr[i].payload_kg = o.payload_kg;
        tr[i].holdout = i >= 4;
    }
    doctor_options opt;
    doctor_options_default(&opt);
    opt.preprocess = c->pp;
    cJSON *rep = NULL;
    tw_error err;
    tw_error_clear(&err);
    double t0 = now_s();
    tw_status st = doctor_run(&veh, tr, NTRIP, &opt, &rep, NULL, &err);
    run_seconds += now_s() - t0;
    n_runs++;
    for (int i = 0; i < NTRIP; i++)
        trip_raw_free(&raw[i]);
    if (st != TW_OK) {
        fprintf(stderr, "doctor_run: %s (%s)\n", tw_strerror(st), err.message);
        return -1;
    }
    memset(oc, 0, sizeof *oc);
    const cJSON *it;
    cJSON_ArrayForEach(it, cJSON_GetObjectItemCaseSensitive(rep, "named"))
    {
        oc->n_named++;
        int ok = 0;
        for (int i = 0; i < nh; i++)
            ok |= strcmp(it->valuestring, h[i].id) == 0;
        oc->false_names += !ok;
    }
    oc->truth_named = 1;
    for (int i = 0; i < nh; i++) {
        const vehicle_effect_info *e = vehicle_effect_find(h[i].param);
        double truth = e->baseline + scale * (h[i].value - e->baseline);
        oc->err_pct[i] = NAN;
        if (!named_has(rep, h[i].id)) {
            oc->truth_named = 0;
        } else {
            const cJSON *pe = cJSON_GetObjectItemCaseSensitive(rep, "profile_effects");
            oc->err_pct[i] = rel_err_pct(h[i].param, jnum(pe, h[i].param), truth);
        }
        /* reported but not named: ambiguous group or fragile step naming it */
        const cJSON *g, *x;
        cJSON_ArrayForEach(g, cJSON_GetObjectItemCaseSensitive(rep, "ambiguous"))
            cJSON_ArrayForEach(x, cJSON_GetObjectItemCaseSensitive(g, "effects"))
                if (!named_has(rep, h[i].id) && strcmp(x->valuestring, h[i].id) == 0)
                    oc->ambiguous = 1;
        cJSON_ArrayForEach(g, cJSON_GetObjectItemCaseSensitive(rep, "steps"))
        {
            const cJSON *e2 = cJSON_GetObjectItemCaseSensitive(g, "effect");
            if (cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(g, "fragile")) &&
                strcmp(e2->valuestring, h[i].id) == 0)
                oc->fragile = 1;
        }
    }
    oc->correct = oc->truth_named && oc->n_named == nh && oc->false_names == 0;
    if (nh > 0)
        for (int i = 0; i < nh; i++)
            if (!(oc->err_pct[i] <= 15.0))
                oc->correct = 0;
    double h0 = blk(rep, "baseline", "holdout_rmse_w"), h1 = blk(rep, "final", "holdout_rmse_w");
    double e0 = blk(rep, "baseline", "holdout_wh_per_km_error_pct");
    double e1 = blk(rep, "final", "holdout_wh_per_km_error_pct");
    oc->gap_shrinks = h1 < h0 && fabs(e1) < fabs(e0);
    oc->worse = blk(rep, "final", "rmse_w") > blk(rep, "baseline", "rmse_w") + 1e-9;
    if (oc->worse)
        n_worse++;
    check_final(rep);
    steps_text(rep, oc->steps, sizeof oc->steps);
    if (c->bounded && oc->false_names) {
        if (in_pairs)
            pair_false++;
        else
            bounded_false++;
    }
    if (keep)
        *keep = rep;
    else
        cJSON_Delete(rep);
    return 0;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double median(double *v, int n)
{
    if (n == 0)
        return NAN;
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static uint64_t seed_base(int s) { return 100u * (uint64_t)s; }

/* ---- 1. recovery table ------------------------------------------------------ */

static int recovery_table(void)
{
    printf("\n## Recovery: one effect hidden (%d seeds per cell; 6 trips, 4 fit + 2 held out)\n\n",
           n_seeds);
    printf("| effect | size | condition | named correctly | named, > 15 %% off | false names | "
           "ambiguous | fragile | not found | median err %% | max err %% | held-out gap shrinks "
           "|\n");
    printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    proof_ran = 1;
    for (int e = 0; e < N_EFFECTS; e++) {
        for (int sz = 0; sz < 2; sz++) {
            double scale = sz == 0 ? 1.0 : 0.5;
            const vehicle_effect_info *ei = vehicle_effect_find(effects[e].param);
            double size = ei->baseline + scale * (effects[e].value - ei->baseline);
            for (int ci = 0; ci < N_CONDS; ci++) {
                int correct = 0, off = 0, fals = 0, amb = 0, frag = 0, nf = 0, shr = 0, ne = 0;
                double errs[MAXRUN], maxe = 0.0;
                char example[480] = "";
                for (int s = 0; s < n_seeds; s++) {
                    outcome oc;
                    if (run_set(&conds[ci], seed_base(s), &effects[e], 1, scale, &oc, NULL))
                        return -1;
                    correct += oc.correct;
                    proof_missed += sz == 0 && conds[ci].proof && !(oc.correct && oc.gap_shrinks);
                    off += oc.truth_named && !(oc.err_pct[0] <= 15.0);
                    fals += oc.false_names > 0;
                    amb += !oc.truth_named && oc.ambiguous;
                    frag += !oc.truth_named && oc.fragile;
                    nf += !oc.truth_named && !oc.ambiguous && !oc.fragile;
                    shr += oc.gap_shrinks;
                    if (oc.truth_named) {
                        errs[ne++] = oc.err_pct[0];
                        if (oc.err_pct[0] > maxe)
                            maxe = oc.err_pct[0];
                    }
                    if (!oc.correct && !example[0])
                        snprintf(example, sizeof example, "seed base %d: %s",
                                 (int)seed_base(s), oc.steps[0] ? oc.steps : "no steps");
                }
                double med = median(errs, ne);
                printf("| %s | %g %s | %s | %d/%d | %d | %d | %d | %d | %d | ", effects[e].id, size,
                       ei->unit, conds[ci].name, correct, n_seeds, off, fals, amb, frag, nf);
                if (ne)
                    printf("%.1f | %.1f | ", med, maxe);
                else
                    printf("- | - | ");
                printf("%d/%d |\n", shr, n_seeds);
                if (example[0])
                    fprintf(stderr, "   %s %g %s [%s] %s\n", effects[e].id, size, ei->unit,
                            conds[ci].name, example);
                fflush(stdout);
            }
        }
    }
    return 0;
}

/* ---- 2. controls ------------------------------------------------------------ */

static int controls(void)
{
    printf("\n## Controls: nothing hidden (%d seeds per condition)\n\n", 2 * n_seeds);
    printf("| condition | runs naming anything | effects falsely named | runs with an "
           "ambiguous or fragile step | example steps |\n|---|---|---|---|---|\n");
    for (int ci = 0; ci < N_CONDS; ci++) {
        int any = 0, names = 0, flagged = 0;
        char example[400] = "-";
        for (int s = 0; s < 2 * n_seeds; s++) {
            outcome oc;
            if (run_set(&conds[ci], 1000u + seed_base(s), NULL, 0, 1.0, &oc, NULL))
                return -1;
            any += oc.n_named > 0;
            names += oc.n_named;
            flagged += oc.steps[0] && oc.n_named == 0;
            if (oc.steps[0] && example[0] == '-')
                snprintf(example, sizeof example, "%s", oc.steps);
        }
        printf("| %s | %d/%d | %d | %d | %s |\n", conds[ci].name, any, 2 * n_seeds, names,
               flagged, example);
        fflush(stdout);
    }
    return 0;
}

/* ---- 3. pairs ---------------------------------------------------------------- */

static int pairs(void)
{
    static const int pr[][2] = {{0, 3}, {2, 4}, {1, 6}, {5, 7}, {0, 8}, {3, 4}, {1, 2}};
    static const int pc[] = {0, 4}; /* clean, jitter 0.3 m */
    printf("\n## Pairs hidden together (%d seeds)\n\n", n_seeds);
    printf("| pair | condition | both named, within 15 %% | false names | median err %% "
           "(first, second) | example of a miss |\n|---|---|---|---|---|---|\n");
    for (size_t p = 0; p < sizeof pr / sizeof pr[0]; p++) {
        hidden h[2] = {effects[pr[p][0]], effects[pr[p][1]]};
        for (size_t q = 0; q < sizeof pc / sizeof pc[0]; q++) {
            const condition *c = &conds[pc[q]];
            int ok = 0, fals = 0, n0 = 0, n1 = 0;
            double e0[MAXRUN], e1[MAXRUN];
            char example[400] = "-";
            for (int s = 0; s < n_seeds; s++) {
                outcome oc;
                if (run_set(c, seed_base(s), h, 2, 1.0, &oc, NULL))
                    return -1;
                ok += oc.correct;
                fals += oc.false_names > 0;
                if (!isnan(oc.err_pct[0]))
                    e0[n0++] = oc.err_pct[0];
                if (!isnan(oc.err_pct[1]))
                    e1[n1++] = oc.err_pct[1];
                if (!oc.correct && example[0] == '-')
                    snprintf(example, sizeof example, "%s", oc.steps[0] ? oc.steps : "no steps");
            }
            printf("| %s + %s | %s | %d/%d | %d | %.1f, %.1f | %s |\n", h[0].id, h[1].id,
                   c->name, ok, n_seeds, fals, median(e0, n0), median(e1, n1), example);
            fflush(stdout);
        }
    }
    return 0;
}

/* ---- 4. the profile's pre-processing, nothing hidden --------------------------- */

static int profile_preprocessing(void)
{
    condition c = conds[0];
    c.bounded = 0; /* the profile's pre-processing: counted, not bounded */
    printf("\n## The default (profile) pre-processing on clean data, nothing hidden\n\n");
    printf("What speed smoothing (sigma 1 s) and time-domain grade smoothing (sigma 4 s / "
           "10 s) leave in the residual (model.md section 4), seen by the doctor with "
           "preprocess = DOCTOR_PP_PROFILE, and the same trips with the doctor's diagnostic "
           "pre-processing.\n\n");
    printf("| seeds | pre-processing | named | steps (value; A ambiguous, F fragile) |\n"
           "|---|---|---|---|\n");
    for (int s = 0; s < n_seeds; s++) {
        for (int pp = 1; pp >= 0; pp--) {
            c.pp = (doctor_preprocess)pp;
            outcome oc;
            cJSON *rep = NULL;
            if (run_set(&c, 2000u + seed_base(s), NULL, 0, 1.0, &oc, &rep))
                return -1;
            char named[200] = "";
            size_t len = 0;
            const cJSON *it;
            cJSON_ArrayForEach(it, cJSON_GetObjectItemCaseSensitive(rep, "named"))
            {
                int w = snprintf(named + len, sizeof named - len, "%s%s", len ? ", " : "",
                                 it->valuestring);
                if (w > 0 && (size_t)w < sizeof named - len)
                    len += (size_t)w;
            }
            printf("| %d..%d | %s | %s | %s |\n", 2000 + (int)seed_base(s) + 1,
                   2000 + (int)seed_base(s) + 6, pp ? "profile" : "diagnostic",
                   len ? named : "-", oc.steps[0] ? oc.steps : "-");
            cJSON_Delete(rep);
        }
        fflush(stdout);
    }
    return 0;
}

/* Least-squares value of one effect alone on the residual of a set (no
 * selection): sum r s / sum s^2 with s the finite-difference signature.
 * OUT *rss (may be NULL): the baseline residual sum of squares, W^2. */
static int ls_single(const vehicle *v, trip_raw *raw, const double *payload, int n,
                     const char *param, double h, double *value, double *rss)
{
    vehicle *w = malloc(sizeof *w);
    pipeline_result a, b;
    pipeline_result_init(&a);
    pipeline_result_init(&b);
    double rs = 0.0, ss = 0.0, rr = 0.0;
    int rc = w ? 0 : -1;
    for (int i = 0; i < n && !rc; i++) {
        tw_error err;
        *w = *v;
        double x0 = 0.0;
        vehicle_get(w, param, &x0);
        vehicle_set(w, param, x0 + h);
        if (pipeline_run(&raw[i], v, payload[i], &a, &err) != TW_OK ||
            pipeline_run(&raw[i], w, payload[i], &b, &err) != TW_OK) {
            rc = -1;
            break;
        }
        for (size_t t = 0; t < a.ch.n; t++) {
            double sg = (b.p_bat_w[t] - a.p_bat_w[t]) / h;
            double r = a.ch.p_meas_w[t] - a.p_bat_w[t];
            rs += r * sg;
            ss += sg * sg;
            rr += r * r;
        }
    }
    pipeline_result_free(&a);
    pipeline_result_free(&b);
    free(w);
    *value = ss > 0.0 ? rs / ss : NAN;
    if (rss)
        *rss = rr;
    return rc;
}

/* The 4 fitting trips of seed set s with nothing hidden (city when odd,
 * payload 70 + 15 k kg, noise 2 A, seeds 2000 + base + k) and GPS jitter
 * jitter_m: OUT raw[4] (caller frees on 0) and their payloads pl[4]. Returns
 * 0, or -1 (nothing left allocated). */
static int fit_set(int s, double jitter_m, trip_raw *raw, double *pl)
{
    for (int i = 0; i < 4; i++) {
        synth_options o;
        synth_options_default(&o);
        o.kind = (i + 1) % 2 ? SYNTH_CITY : SYNTH_HIGHWAY;
        o.minutes = 40.0;
        o.seed = 2000u + seed_base(s) + (uint64_t)i + 1;
        o.payload_kg = pl[i] = 70.0 + 15.0 * (i + 1);
        o.noise_a = 2.0;
        o.gps_jitter_m = jitter_m;
        tw_error err;
        if (synth_generate(&veh, &o, &raw[i], NULL, &err) != TW_OK) {
            for (int q = 0; q < i; q++)
                trip_raw_free(&raw[q]);
            return -1;
        }
    }
    return 0;
}

/* model.md section 4's two biases apart: on nothing-hidden clean sets, the
 * least-squares rotational inertia and payload (each alone) for exact
 * pre-processing, speed smoothing only, grade smoothing only, and the
 * profile's defaults. */
static int bias_decomposition(void)
{
    static const struct {
        const char *name;
        double sv, sd, se;
    } pp[] = {{"all smoothing off", 0, 0, 0},
              {"speed sigma 1 s only", 1, 0, 0},
              {"grade only (distance 4 s, elevation 10 s)", 0, 4, 10},
              {"profile defaults (1, 4, 10 s)", 1, 4, 10}};
    printf("\n## The two biases of the default pre-processing, apart\n\n");
    printf("Nothing hidden, noise 2 A, exact GPS, the 4 fitting trips of %d seed sets; each "
           "effect fitted alone by least squares on the residual (no selection): mean "
           "(min..max) over the sets.\n\n",
           n_seeds);
    printf("| pre-processing | inertial_mass_kg | payload_delta_kg |\n|---|---|---|\n");
    vehicle *v = malloc(sizeof *v);
    if (!v)
        return -1;
    for (size_t k = 0; k < sizeof pp / sizeof pp[0]; k++) {
        double sum[2] = {0, 0}, lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
        for (int s = 0; s < n_seeds; s++) {
            trip_raw raw[4];
            double pl[4];
            if (fit_set(s, 0.0, raw, pl)) {
                free(v);
                return -1;
            }
            *v = veh;
            v->preprocess.speed_sigma_s = pp[k].sv;
            v->preprocess.distance_sigma_s = pp[k].sd;
            v->preprocess.elevation_sigma_s = pp[k].se;
            double x[2];
            int rc = ls_single(v, raw, pl, 4, "inertial_mass_kg", 5.0, &x[0], NULL) ||
                     ls_single(v, raw, pl, 4, "payload_delta_kg", 5.0, &x[1], NULL);
            for (int i = 0; i < 4; i++)
                trip_raw_free(&raw[i]);
            if (rc) {
                free(v);
                return -1;
            }
            for (int j = 0; j < 2; j++) {
                sum[j] += x[j];
                lo[j] = x[j] < lo[j] ? x[j] : lo[j];
                hi[j] = x[j] > hi[j] ? x[j] : hi[j];
            }
        }
        printf("| %s | %+.2f (%+.2f..%+.2f) | %+.2f (%+.2f..%+.2f) |\n", pp[k].name,
               sum[0] / n_seeds, lo[0], hi[0], sum[1] / n_seeds, lo[1], hi[1]);
        fflush(stdout);
    }
    free(v);
    return 0;
}

/* Why the diagnostic view's grade sigma sits one step below the residual's
 * best (core/doctor.c choose_slope_sigma): nothing hidden, noise 2 A, the 4
 * fitting trips of each seed set with altitude noise; grade over distance
 * at each sigma of the doctor's grid; payload fitted alone (no selection),
 * the mean over the sets, and the baseline RSS against the smallest. */
static int grade_sigma_table(void)
{
    static const double sig[] = {25.0, 37.5, 56.25, 84.375, 126.5625, 189.84375, 284.765625,
                                 427.1484375};
    static const double jit[] = {0.3, 1.0, 2.0};
    enum { NS = sizeof sig / sizeof sig[0], NJ = sizeof jit / sizeof jit[0] };
    double pay[NJ][NS] = {{0}}, rss[NJ][NS] = {{0}};
    vehicle *v = malloc(sizeof *v);
    if (!v)
        return -1;
    for (int j = 0; j < NJ; j++)
        for (int s = 0; s < n_seeds; s++) {
            trip_raw raw[4];
            double pl[4];
            if (fit_set(s, jit[j], raw, pl)) {
                free(v);
                return -1;
            }
            int rc = 0;
            for (int k = 0; k < NS && !rc; k++) {
                *v = veh;
                v->preprocess.speed_sigma_s = v->preprocess.distance_sigma_s = 0.0;
                v->preprocess.slope_sigma_m = sig[k];
                double x, r;
                rc = ls_single(v, raw, pl, 4, "payload_delta_kg", 5.0, &x, &r);
                pay[j][k] += x / n_seeds;
                rss[j][k] += r;
            }
            for (int i = 0; i < 4; i++)
                trip_raw_free(&raw[i]);
            if (rc) {
                free(v);
                return -1;
            }
        }
    free(v);
    printf("\n## Grade over distance: which sigma, and what it does to the mass signature\n\n");
    printf("Nothing hidden, noise 2 A, 4 fitting trips x %d seed sets. Each cell: payload_delta_kg "
           "fitted alone (mean over the sets; 0 is right), then the baseline RSS as %% above the "
           "smallest of its column. B marks the residual's best sigma, D the doctor's choice (one "
           "step below B).\n\n| grade sigma m |",
           n_seeds);
    for (int j = 0; j < NJ; j++)
        printf(" jitter %.1f m |", jit[j]);
    printf("\n|---|");
    for (int j = 0; j < NJ; j++)
        printf("---|");
    printf("\n");
    int best[NJ];
    for (int j = 0; j < NJ; j++) {
        best[j] = 0;
        for (int k = 1; k < NS; k++)
            if (rss[j][k] < rss[j][best[j]])
                best[j] = k;
    }
    for (int k = 0; k < NS; k++) {
        printf("| %.1f |", sig[k]);
        for (int j = 0; j < NJ; j++)
            printf(" %+.2f kg, +%.1f %%%s |", pay[j][k],
                   100.0 * (rss[j][k] / rss[j][best[j]] - 1.0),
                   k == best[j] ? " B" : k + 1 == best[j] ? " D" : "");
        printf("\n");
    }
    fflush(stdout);
    return 0;
}

/* ---- 5. real trips: EUC World logs ---------------------------------------------- */

#define DATA_DIR "../shared/data/euc_world/"

static char *read_text(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    size_t cap = 1 << 16, n = 0;
    char *b = malloc(cap + 1);
    while (b) {
        size_t r = fread(b + n, 1, cap - n, f);
        n += r;
        if (n < cap)
            break;
        char *nb = realloc(b, 2 * cap + 1);
        if (!nb) {
            free(b);
            b = NULL;
            break;
        }
        b = nb;
        cap *= 2;
    }
    fclose(f);
    if (b) {
        b[n] = '\0';
        *len = n;
    }
    return b;
}

/* The next line of a text being read in place: terminated (a trailing \r
 * dropped) and returned; *cur moves past it (NULL after the last). NULL at
 * the end or at an empty line. */
static char *take_line(char **cur)
{
    char *line = *cur;
    if (!line || !*line)
        return NULL;
    char *nl = strchr(line, '\n');
    if (nl) {
        *nl = '\0';
        if (nl > line && nl[-1] == '\r')
            nl[-1] = '\0';
    }
    *cur = nl ? nl + 1 : NULL;
    return line;
}

/* Split line (modified in place) on sep into at most max fields; returns the
 * count. */
static int split(char *line, char sep, char **f, int max)
{
    int n = 0;
    char *p = line;
    while (n < max) {
        f[n++] = p;
        char *c = strchr(p, sep);
        if (!c)
            break;
        *c = '\0';
        p = c + 1;
    }
    return n;
}

static int col_index(char **hdr, int n, const char *name)
{
    for (int i = 0; i < n; i++)
        if (strcmp(hdr[i], name) == 0)
            return i;
    return -1;
}

static double cell(char **f, int nf, int i)
{
    if (i < 0 || i >= nf || !f[i][0])
        return NAN;
    char *end;
    double v = strtod(f[i], &end);
    return end != f[i] ? v : NAN;
}

/* An EUC World log as a trip_raw: datetime -> time (epoch s), speed (km/h)
 * -> speed_kmh, voltage, current (positive = discharge, as ours), gps_lat,
 * gps_lon, gps_alt. rpm_per_kmh > 0: the wheel speed goes into motor_rpm
 * instead (a unicycle's speed is the hub motor's, ratio 1), so that the
 * doctor's diagnostic view turns speed smoothing off as for rpm logs.
 * Returns 0, or -1 when the file is absent or malformed. */
static int load_euc(const char *path, double rpm_per_kmh, trip_raw *r)
{
    size_t len;
    char *text = read_text(path, &len);
    if (!text)
        return -1;
    trip_raw_init(r);
    static const trip_channel chans[] = {TRIP_CH_TIME, TRIP_CH_LAT, TRIP_CH_LON, TRIP_CH_ALT,
                                         TRIP_CH_SPEED, TRIP_CH_VOLT, TRIP_CH_CURR};
    static const char *const names[] = {"datetime", "gps_lat", "gps_lon", "gps_alt",
                                        "speed",    "voltage", "current"};
    int idx[7];
    for (size_t c = 0; c < 7; c++)
        if (trip_raw_add_channel(r, chans[c]) != TW_OK)
            goto fail;
    char *cur = text, *f[64];
    int header = 1, ok = 1;
    for (char *line; (line = take_line(&cur));) {
        int nf = split(line, ',', f, 64);
        if (header) {
            for (int c = 0; c < 7; c++)
                if ((idx[c] = col_index(f, nf, names[c])) < 0)
                    ok = 0;
            header = 0;
            if (!ok)
                goto fail;
        } else if (nf > 1) {
            double t;
            if (tripio_parse_iso8601(f[idx[0]], strlen(f[idx[0]]), &t) == TW_OK) {
                if (trip_raw_reserve(r, r->n + 1) != TW_OK)
                    goto fail;
                r->ch[TRIP_CH_TIME][r->n] = t;
                for (int c = 1; c < 7; c++)
                    r->ch[chans[c]][r->n] = cell(f, nf, idx[c]);
                /* GPS (0, 0) is "no fix" */
                if (r->ch[TRIP_CH_LAT][r->n] == 0.0 && r->ch[TRIP_CH_LON][r->n] == 0.0)
                    r->ch[TRIP_CH_LAT][r->n] = r->ch[TRIP_CH_LON][r->n] = NAN;
                r->n++;
            }
        }
    }
    r->time_absolute = 1;
    free(text);
    if (rpm_per_kmh > 0.0 && r->n >= 2) {
        if (trip_raw_add_channel(r, TRIP_CH_RPM) != TW_OK) {
            trip_raw_free(r);
            return -1;
        }
        for (size_t i = 0; i < r->n; i++)
            r->ch[TRIP_CH_RPM][i] = r->ch[TRIP_CH_SPEED][i] * rpm_per_kmh;
        free(r->ch[TRIP_CH_SPEED]);
        r->ch[TRIP_CH_SPEED] = NULL;
    }
    return r->n >= 2 ? 0 : -1;
fail:
    free(text);
    trip_raw_free(r);
    return -1;
}

/* "Field| value" of a spec_*.csv; the number at the start of value. */
static double spec_value(const char *path, const char *field)
{
    size_t len;
    char *text = read_text(path, &len);
    if (!text)
        return NAN;
    double v = NAN;
    size_t fl = strlen(field);
    for (char *line = text; line && *line;) {
        char *nl = strchr(line, '\n');
        if (strncmp(line, field, fl) == 0 && line[fl] == '|') {
            v = strtod(line + fl + 1, NULL);
            break;
        }
        line = nl ? nl + 1 : NULL;
    }
    free(text);
    return v;
}

/* rider_weight of a *_meta.csv (header line, then values). */
static double meta_rider_kg(const char *path)
{
    size_t len;
    char *text = read_text(path, &len);
    if (!text)
        return NAN;
    char *nl = strchr(text, '\n');
    double v = NAN;
    if (nl) {
        *nl = '\0';
        char *h[32], *f[32];
        int nh = split(text, ',', h, 32);
        char *vals = nl + 1;
        char *nl2 = strchr(vals, '\n');
        if (nl2)
            *nl2 = '\0';
        int nf = split(vals, ',', f, 32);
        v = cell(f, nf, col_index(h, nh, "rider_weight"));
    }
    free(text);
    return v;
}

typedef struct euc_wheel {
    const char *id, *spec;
    const char *logs[2];
    int n_logs;
} euc_wheel;

/*
 * The unicycle's profile: the default vehicle with the spec's net mass, the
 * wheel radius of its nominal diameter, direct drive (ratio 1, no chain),
 * the pack's nominal voltage, 7 W of electronics (the logs' standstill
 * power), a standing rider's drag (Cd A about 0.54 m^2: Cd 0.9, A 0.6 m^2,
 * assumed: none is published) and rolling resistance 0.012 (small tyres,
 * assumed), air 1.18 kg/m^3 (Brittany in July). The efficiency maps are
 * the defaults: the wheels' are unknown.
 */
static void euc_vehicle(vehicle *v, const char *spec_path, const char *id)
{
    vehicle_default(v);
    snprintf(v->id, sizeof v->id, "%s", id);
    snprintf(v->name, sizeof v->name, "%s (EUC World log; default maps)", id);
    v->curb_mass_kg = spec_value(spec_path, "Net weight");
    v->wheel_radius_m = spec_value(spec_path, "Wheel diameter") * 0.0254 / 2.0;
    v->nominal_voltage_v = spec_value(spec_path, "Tension");
    v->sprocket_ratio = 1.0;
    v->chain_efficiency = 1.0;
    v->aux_power_w = 7.0;
    v->frontal_area_m2 = 0.6;
    v->drag_coefficient = 0.9;
    v->rolling_resistance = 0.012;
    v->air_density = 1.18;
    v->regen_max_torque_nm = 60.0;
    v->regen_base_speed_rpm = 300.0;
}

static void print_report_lines(const cJSON *rep)
{
    char steps[400];
    steps_text(rep, steps, sizeof steps);
    check_final(rep);
    printf("  named: ");
    const cJSON *it;
    int any = 0;
    cJSON_ArrayForEach(it, cJSON_GetObjectItemCaseSensitive(rep, "named"))
    {
        printf("%s%s", any ? ", " : "", it->valuestring);
        any = 1;
    }
    printf("%s\n  steps: %s\n", any ? "" : "none (no missing effect found)",
           steps[0] ? steps : "-");
    const cJSON *nc = cJSON_GetObjectItemCaseSensitive(rep, "next_candidate");
    if (nc)
        printf("  next candidate: %s (t = %.1f): %s\n",
               cJSON_GetObjectItemCaseSensitive(nc, "effect")->valuestring, jnum(nc, "t"),
               cJSON_GetObjectItemCaseSensitive(nc, "rejected_because")->valuestring);
    printf("  RMSE %.1f -> %.1f W (held-out %.1f -> %.1f W); Wh/km error %+.2f -> %+.2f %% "
           "(held-out %+.2f -> %+.2f %%); grade sigma %g m\n",
           blk(rep, "baseline", "rmse_w"), blk(rep, "final", "rmse_w"),
           blk(rep, "baseline", "holdout_rmse_w"), blk(rep, "final", "holdout_rmse_w"),
           blk(rep, "baseline", "wh_per_km_error_pct"), blk(rep, "final", "wh_per_km_error_pct"),
           blk(rep, "baseline", "holdout_wh_per_km_error_pct"),
           blk(rep, "final", "holdout_wh_per_km_error_pct"),
           jnum(cJSON_GetObjectItemCaseSensitive(rep, "method"), "slope_sigma_m"));
    const cJSON *w;
    int nw = 0;
    cJSON_ArrayForEach(w, cJSON_GetObjectItemCaseSensitive(rep, "where"))
    {
        if (nw++ < 6)
            printf("  where: %s\n", cJSON_GetObjectItemCaseSensitive(w, "text")->valuestring);
    }
}

static int real_trips(void)
{
    static const euc_wheel wheels[] = {
        {"inmotion-v9", DATA_DIR "spec_v9.csv", {"inmotion_v9_0", "inmotion_v9_1"}, 2},
        {"begode-blitz", DATA_DIR "spec_blitz.csv", {"begode_blitz_2", NULL}, 1},
    };
    printf("\n## Real trips: EUC World logs (%s)\n\n", DATA_DIR);
    FILE *probe = fopen(DATA_DIR "spec_v9.csv", "r");
    if (!probe) {
        printf("skipped: %s is absent\n", DATA_DIR);
        return 0;
    }
    fclose(probe);
    vehicle *v = malloc(sizeof *v);
    if (!v)
        return -1;
    for (size_t w = 0; w < sizeof wheels / sizeof wheels[0]; w++) {
        const euc_wheel *wh = &wheels[w];
        trip_raw raw[2];
        doctor_trip tr[2];
        int loaded = 0;
        euc_vehicle(v, wh->spec, wh->id);
        tw_error err;
        if (vehicle_validate(v, &err) != TW_OK) {
            printf("%s: profile from the spec is invalid (%s): skipped\n", wh->id, err.message);
            continue;
        }
        printf("### %s: curb %.1f kg, wheel radius %.4f m, %g V nominal\n", wh->id,
               v->curb_mass_kg, v->wheel_radius_m, v->nominal_voltage_v);
        for (int variant = 0; variant < 2; variant++) {
            /* 0: the speed column as speed_kmh; 1: as motor_rpm (ratio 1) */
            double rpm_per_kmh = variant ? 1.0 / 3.6 / v->wheel_radius_m * 30.0 / M_PI : 0.0;
            printf("\n%s\n\n", variant ? "#### speed as motor_rpm (hub motor, ratio 1): speed "
                                         "smoothing off in the diagnostic view"
                                       : "#### speed column as speed_kmh");
            loaded = 0;
            for (int i = 0; i < wh->n_logs; i++) {
                char path[256], meta[256];
                snprintf(path, sizeof path, DATA_DIR "%s.csv", wh->logs[i]);
                snprintf(meta, sizeof meta, DATA_DIR "%s_meta.csv", wh->logs[i]);
                if (load_euc(path, rpm_per_kmh, &raw[loaded]) != 0) {
                    printf("%s: absent or unreadable: skipped\n", path);
                    continue;
                }
                tr[loaded].id = wh->logs[i];
                tr[loaded].raw = &raw[loaded];
                tr[loaded].payload_kg = meta_rider_kg(meta);
                tr[loaded].holdout = 0;
                /* what the pipeline makes of it with the profile as given */
                pipeline_result pr;
                pipeline_result_init(&pr);
                if (pipeline_run(&raw[loaded], v, tr[loaded].payload_kg, &pr, &err) == TW_OK)
                    printf("- %s: %zu raw samples, %zu s at 1 Hz, rider %.0f kg, %.2f km, "
                           "measured %.2f Wh/km, simulated %.2f Wh/km, RMSE %.1f W, r %.3f\n",
                           wh->logs[i], raw[loaded].n, pr.ch.n, tr[loaded].payload_kg,
                           pr.metrics.distance_km, pr.metrics.meas_wh_per_km,
                           pr.metrics.sim_wh_per_km, pr.metrics.rmse_w, pr.metrics.r);
                pipeline_result_free(&pr);
                loaded++;
            }
            printf("\n");
            for (int single = 0; single < loaded; single++) {
                cJSON *rep = NULL;
                tw_error_clear(&err);
                tw_status st = doctor_run(v, &tr[single], 1, NULL, &rep, NULL, &err);
                printf("doctor on %s alone (three blocks):\n", tr[single].id);
                if (st != TW_OK)
                    printf("  error: %s (%s)\n", tw_strerror(st), err.message);
                else
                    print_report_lines(rep);
                cJSON_Delete(rep);
            }
            if (loaded == 2) {
                cJSON *rep = NULL;
                tw_error_clear(&err);
                tw_status st = doctor_run(v, tr, 2, NULL, &rep, NULL, &err);
                printf("doctor on both %s trips (leave one trip out):\n", wh->id);
                if (st != TW_OK)
                    printf("  error: %s (%s)\n", tw_strerror(st), err.message);
                else
                    print_report_lines(rep);
                cJSON_Delete(rep);
            }
            for (int i = 0; i < loaded; i++)
                trip_raw_free(&raw[i]);
        }
        printf("\n");
    }
    free(v);
    return 0;
}

/* ---- real logs with a drive map estimated from them (the i3, the Leaf) ---- */

/* Columns of a delimited log, found by name in its header line: OUT
 * col[c][0..*n) for names[c] (NaN where a cell is empty or not a number),
 * parsed by parse (NULL: strtod). Rows with fewer fields than needed, or
 * whose first named column is not a number, are skipped. The caller frees
 * each col[c]. Returns 0, or -1 (absent, a column missing, no memory). */
static int read_columns(const char *path, char sep, const char *const *names, int ncol,
                        double (*parse)(int c, const char *cell), double **col, size_t *n)
{
    enum { MAXF = 256 };
    size_t len, cap = 0;
    char *text = read_text(path, &len), *cur = text, *f[MAXF];
    int idx[16], need = 0, rc = -1, header = 1;
    *n = 0;
    for (int c = 0; c < ncol; c++)
        col[c] = NULL;
    if (!text || ncol > 16)
        goto out_free;
    for (char *line; (line = take_line(&cur));) {
        int nf = split(line, sep, f, MAXF);
        if (header) {
            for (int c = 0; c < ncol; c++) {
                if ((idx[c] = col_index(f, nf, names[c])) < 0)
                    goto out_free;
                if (idx[c] >= need)
                    need = idx[c] + 1;
            }
            header = 0;
            continue;
        }
        if (nf < need || !isfinite(cell(f, nf, idx[0])))
            continue;
        if (*n == cap) {
            cap = cap ? 2 * cap : 4096;
            for (int c = 0; c < ncol; c++) {
                double *g = realloc(col[c], cap * sizeof *g);
                if (!g)
                    goto out_free;
                col[c] = g;
            }
        }
        for (int c = 0; c < ncol; c++)
            col[c][*n] = parse ? parse(c, f[idx[c]]) : cell(f, nf, idx[c]);
        (*n)++;
    }
    rc = *n >= 2 ? 0 : -1;
out_free:
    free(text);
    if (rc)
        for (int c = 0; c < ncol; c++) {
            free(col[c]);
            col[c] = NULL;
        }
    return rc;
}

/* A trip_raw with the channels chans[0..nch), n samples reserved. Returns
 * 0, or -1 (no memory; r left empty). */
static int raw_with(trip_raw *r, const trip_channel *chans, int nch, size_t n)
{
    trip_raw_init(r);
    for (int c = 0; c < nch; c++)
        if (trip_raw_add_channel(r, chans[c]) != TW_OK)
            goto fail;
    if (trip_raw_reserve(r, n) == TW_OK)
        return 0;
fail:
    trip_raw_free(r);
    return -1;
}

/* A car as a profile: the figures that differ from the default vehicle. The
 * speed comes from the wheel (motor rpm) and is not smoothed, nor is the
 * per-second distance; the grade is taken over slope_m of road. */
typedef struct car_spec {
    const char *id, *name;
    double curb_kg, driver_kg, area_m2, cd, crr, air_kgm3, radius_m, ratio, eta;
    double aux_w, regen_nm, regen_rpm, volt_v, slope_m;
} car_spec;

static void car_vehicle(const car_spec *c, vehicle *v)
{
    vehicle_default(v);
    snprintf(v->id, sizeof v->id, "%s", c->id);
    snprintf(v->name, sizeof v->name, "%s", c->name);
    v->curb_mass_kg = c->curb_kg;
    v->payload_kg = c->driver_kg;
    v->frontal_area_m2 = c->area_m2;
    v->drag_coefficient = c->cd;
    v->rolling_resistance = c->crr;
    v->air_density = c->air_kgm3;
    v->wheel_radius_m = c->radius_m;
    v->sprocket_ratio = c->ratio;
    v->chain_efficiency = c->eta;
    v->aux_power_w = c->aux_w;
    v->regen_max_torque_nm = c->regen_nm;
    v->regen_base_speed_rpm = c->regen_rpm;
    v->nominal_voltage_v = c->volt_v;
    v->preprocess.speed_sigma_s = 0.0;
    v->preprocess.distance_sigma_s = 0.0;
    v->preprocess.slope_sigma_m = c->slope_m;
}

/* n logs, each loaded twice: drive[i] the drive-only power (the logged
 * climate load taken out), raw[i] the battery power as logged; aux[i] the
 * climate load's mean, W. v is the profile, vm that profile with the drive
 * map estimated on the even-indexed logs (logset_map). Owned:
 * logset_alloc / logset_free. */
typedef struct logset {
    int n;
    vehicle *v, *vm;
    trip_raw *drive, *raw;
    pipeline_result *pr;
    double *aux;
    int *ok;
    drivemap_result *dm;
    int n_fit;
} logset;

static void logset_free(logset *ls)
{
    drivemap_result_free(ls->dm);
    for (int i = 0; i < ls->n && ls->raw && ls->drive && ls->pr; i++) {
        trip_raw_free(&ls->raw[i]);
        trip_raw_free(&ls->drive[i]);
        pipeline_result_free(&ls->pr[i]);
    }
    free(ls->raw);
    free(ls->drive);
    free(ls->pr);
    free(ls->aux);
    free(ls->ok);
    free(ls->v);
    free(ls->vm);
    memset(ls, 0, sizeof *ls);
}

/* Returns 0, or -1 out of memory (ls freed). */
static int logset_alloc(logset *ls, int n)
{
    memset(ls, 0, sizeof *ls);
    ls->n = n;
    ls->v = malloc(sizeof *ls->v);
    ls->vm = malloc(sizeof *ls->vm);
    ls->drive = calloc((size_t)n, sizeof *ls->drive);
    ls->raw = calloc((size_t)n, sizeof *ls->raw);
    ls->pr = calloc((size_t)n, sizeof *ls->pr);
    ls->aux = calloc((size_t)n, sizeof *ls->aux);
    ls->ok = calloc((size_t)n, sizeof *ls->ok);
    if (!ls->v || !ls->vm || !ls->drive || !ls->raw || !ls->pr || !ls->aux || !ls->ok) {
        logset_free(ls);
        return -1;
    }
    for (int i = 0; i < n; i++)
        pipeline_result_init(&ls->pr[i]);
    return 0;
}

/* The drive map (10 Nm x 500 rpm) from the drive-only power of the logs at
 * even indices, applied to ls->v into ls->vm. Returns 0, or -1 when it
 * cannot be estimated (printed: the caller skips the section). */
static int logset_map(logset *ls, const char *const *label)
{
    drivemap_trip *fit = calloc((size_t)ls->n, sizeof *fit);
    if (!fit)
        return -1;
    tw_error err;
    ls->n_fit = 0;
    for (int i = 0; i < ls->n; i += 2) {
        if (!ls->ok[i])
            continue;
        if (pipeline_run(&ls->drive[i], ls->v, NAN, &ls->pr[i], &err) != TW_OK) {
            printf("%s: %s: skipped\n", label[i], err.message);
            continue;
        }
        fit[ls->n_fit].res = &ls->pr[i];
        fit[ls->n_fit++].payload_kg = NAN;
    }
    drivemap_options mo;
    drivemap_options_default(&mo);
    mo.torque_step_nm = 10.0;
    mo.speed_step_rpm = 500.0;
    int rc = 0;
    if (drivemap_estimate(ls->v, fit, (size_t)ls->n_fit, NULL, 0, &mo, &ls->dm, &err) != TW_OK ||
        drivemap_apply(ls->v, ls->dm, ls->vm, &err) != TW_OK) {
        printf("drive map estimate failed (%s): skipped\n", err.message);
        rc = -1;
    }
    free(fit);
    return rc;
}

/* One line per log: the pipeline with the estimated map on the power as
 * logged; M marks the logs the map was estimated on. aux_name names the
 * climate load. */
static void logset_print_pipeline(const logset *ls, const char *const *label,
                                  const char *aux_name)
{
    printf("The pipeline with that map, battery power as logged (M: the map was estimated on "
           "it):\n\n");
    for (int i = 0; i < ls->n; i++) {
        pipeline_result q;
        pipeline_result_init(&q);
        tw_error err;
        if (ls->ok[i] && pipeline_run(&ls->raw[i], ls->vm, NAN, &q, &err) == TW_OK)
            printf("- %s%s: %.1f min, %.2f km, %s %.0f W, measured %.1f Wh/km, simulated "
                   "%.1f Wh/km, RMSE %.0f W, r %.2f\n",
                   label[i], i % 2 ? "" : " (M)", (double)q.ch.n / 60.0, q.metrics.distance_km,
                   aux_name, ls->aux[i], q.metrics.meas_wh_per_km, q.metrics.sim_wh_per_km,
                   q.metrics.rmse_w, q.metrics.r);
        pipeline_result_free(&q);
    }
    printf("\n");
}

/* ---- 6. real trips: BMW i3, TUM "Battery and Heating Data in Real Driving
 * Cycles" (../shared/data/bmw_i3, skipped when absent) ------------------------- */

#define I3_DIR "../shared/data/bmw_i3/"
#define I3_RADIUS_M 0.35   /* tyre rolling radius (SOURCES.md) */
#define I3_RATIO 9.665     /* single reduction */

/* A trip of the dataset as a trip_raw: Time [s] -> time, Velocity [km/h] ->
 * motor_rpm (wheel speed through the reduction, so the doctor's diagnostic
 * view keeps speed unsmoothed), Elevation [m] -> altitude, Battery Voltage,
 * Battery Current with the sign turned (the log's negative is discharge).
 * drive_only: the logged heater and air-conditioning power (Heating Power
 * CAN, AirCon Power, kW) is taken out of the current, leaving the drive and
 * the base load. OUT *aux_w: their mean over the log, W. 10 Hz, ';',
 * Latin-1; columns found by name. Returns 0, or -1 (absent, malformed). */
static int load_i3(const char *path, int drive_only, trip_raw *r, double *aux_w)
{
    static const char *const names[] = {"Time [s]", "Velocity [km/h]", "Elevation [m]",
                                        "Battery Voltage [V]", "Battery Current [A]",
                                        "Heating Power CAN [kW]", "AirCon Power [kW]"};
    static const trip_channel chans[] = {TRIP_CH_TIME, TRIP_CH_RPM, TRIP_CH_ALT, TRIP_CH_VOLT,
                                         TRIP_CH_CURR};
    enum { NCOL = sizeof names / sizeof names[0], NCH = sizeof chans / sizeof chans[0] };
    double *x[NCOL];
    size_t n;
    if (read_columns(path, ';', names, NCOL, NULL, x, &n))
        return -1;
    int rc = raw_with(r, chans, NCH, n);
    const double rpm_per_kmh = I3_RATIO / (3.6 * I3_RADIUS_M) * 30.0 / M_PI;
    double aux_sum = 0.0;
    for (size_t k = 0; !rc && k < n; k++) {
        double aux = 1000.0 * ((isfinite(x[5][k]) ? x[5][k] : 0.0) +
                               (isfinite(x[6][k]) ? x[6][k] : 0.0));
        aux_sum += aux;
        r->ch[TRIP_CH_TIME][k] = x[0][k];
        r->ch[TRIP_CH_RPM][k] = x[1][k] * rpm_per_kmh;
        r->ch[TRIP_CH_ALT][k] = x[2][k];
        r->ch[TRIP_CH_VOLT][k] = x[3][k];
        r->ch[TRIP_CH_CURR][k] =
            -x[4][k] - (drive_only && x[3][k] > 0.0 ? aux / x[3][k] : 0.0);
    }
    if (!rc) {
        r->n = n;
        *aux_w = aux_sum / (double)n;
    }
    for (int c = 0; c < NCOL; c++)
        free(x[c]);
    return rc;
}

/* The i3 as a profile (SOURCES.md: manufacturer figures). Assumed: a 80 kg
 * driver, Crr 0.008, air 1.17 kg/m^3 (Munich, 520 m), reduction efficiency
 * 0.97, regen limit 87 Nm (the logs' lowest motor torque) with a 50 kW
 * ceiling above 5500 rpm. Measured: the base load, 580 W (the median
 * standstill power of the winter logs once heater and air-conditioning are
 * taken out). The maps: none published; the drive map comes from the logs
 * (drivemap_estimate). Pre-processing: below. */
static const car_spec i3_car = {
    .id = "bmw-i3", .name = "BMW i3 60 Ah", .curb_kg = 1195.0, .driver_kg = 80.0,
    .area_m2 = 2.38, .cd = 0.29, .crr = 0.008, .air_kgm3 = 1.17, .radius_m = I3_RADIUS_M,
    .ratio = I3_RATIO, .eta = 0.97, .aux_w = 580.0, .regen_nm = 87.0, .regen_rpm = 5500.0,
    .volt_v = 360.0,
    /* the CAN wheel speed is clean (10 Hz averaged to 1 Hz) and the driver
     * modulates the pedal within seconds: smoothing it would invent
     * residuals; the elevation is logged in whole metres: grade over 100 m of
     * road (docs/model.md section 4, step 6b) */
    .slope_m = 100.0};

static int i3_trips(void)
{
    /* the drive map is estimated on the first seven (odd positions of the
     * list), the doctor runs on the other seven, which the map never saw */
    static const char *const logs[] = {"TripA01", "TripA03", "TripA04", "TripA13", "TripA17",
                                       "TripA24", "TripB02", "TripB11", "TripB13", "TripB16",
                                       "TripB18", "TripB21", "TripB26", "TripB32"};
    enum { NL = sizeof logs / sizeof logs[0] };
    printf("\n## Real trips: BMW i3 (%s)\n\n", I3_DIR);
    FILE *probe = fopen(I3_DIR "TripA01.csv", "r");
    if (!probe) {
        printf("skipped: %s is absent\n", I3_DIR);
        return 0;
    }
    fclose(probe);
    logset ls;
    if (logset_alloc(&ls, NL))
        return -1;
    car_vehicle(&i3_car, ls.v);
    tw_error err;
    if (vehicle_validate(ls.v, &err) != TW_OK) {
        printf("the i3 profile is invalid (%s): skipped\n", err.message);
        goto out_free;
    }
    for (int i = 0; i < NL; i++) {
        char path[256];
        snprintf(path, sizeof path, I3_DIR "%s.csv", logs[i]);
        double a2;
        ls.ok[i] = load_i3(path, 1, &ls.drive[i], &ls.aux[i]) == 0 &&
                   load_i3(path, 0, &ls.raw[i], &a2) == 0;
        if (!ls.ok[i])
            printf("%s: absent or unreadable: skipped\n", path);
    }
    /* 1. the drive map from the drive-only power of the fitting half */
    if (logset_map(&ls, logs))
        goto out_free;
    const drivemap_result *dm = ls.dm;
    int n_fit = ls.n_fit;
    printf("Profile: 1195 kg + 80 kg driver, Cd 0.29 x 2.38 m^2, Crr 0.008 (assumed), r 0.35 m, "
           "reduction 9.665, regen 87 Nm, base load 580 W (measured at standstill). Drive map "
           "estimated (tripwatt drive-map) on the drive-only power of %d logs (heater and "
           "air-conditioning taken out): %d traction and %d regeneration seconds used; fitting-trip energy error %+.2f %%.\n\n",
           n_fit, (int)dm->counts.used_traction, (int)dm->counts.used_regen,
           dm->fit_validation.energy_error_pct);
    logset_print_pipeline(&ls, logs, "heater + A/C");
    printf("The doctor on each of the other logs alone (three blocks), once on the drive-only "
           "power (nothing should be missing) and once on the battery power as logged (the "
           "heater and air-conditioning are a hidden auxiliary load; their logged mean is the "
           "truth):\n\n");
    printf("| log | min | logged heater + A/C W | power | named | aux_power_delta_w | steps | "
           "RMSE W before -> after | Wh/km error before -> after |\n"
           "|---|---|---|---|---|---|---|---|---|\n");
    for (int i = 1; i < NL; i += 2) {
        if (!ls.ok[i])
            continue;
        for (int as_logged = 0; as_logged < 2; as_logged++) {
            doctor_trip t = {.id = logs[i], .raw = as_logged ? &ls.raw[i] : &ls.drive[i],
                             .payload_kg = NAN, .holdout = 0};
            cJSON *rep = NULL;
            tw_error_clear(&err);
            if (doctor_run(ls.vm, &t, 1, NULL, &rep, NULL, &err) != TW_OK) {
                printf("| %s | | | %s | error: %s | | | | |\n", logs[i],
                       as_logged ? "as logged" : "drive only", err.message);
                continue;
            }
            check_final(rep);
            char steps[400], named[200] = "";
            steps_text(rep, steps, sizeof steps);
            size_t len = 0;
            const cJSON *it;
            cJSON_ArrayForEach(it, cJSON_GetObjectItemCaseSensitive(rep, "named"))
            {
                int w = snprintf(named + len, sizeof named - len, "%s%s", len ? ", " : "",
                                 it->valuestring);
                if (w > 0 && (size_t)w < sizeof named - len)
                    len += (size_t)w;
            }
            const cJSON *pe = cJSON_GetObjectItemCaseSensitive(rep, "profile_effects");
            const cJSON *ax = cJSON_GetObjectItemCaseSensitive(pe, "aux_power_delta_w");
            char axs[32] = "-";
            if (cJSON_IsNumber(ax))
                snprintf(axs, sizeof axs, "%.0f", ax->valuedouble);
            printf("| %s | %.0f | %.0f | %s | %s | %s | %s | %.0f -> %.0f | %+.1f -> %+.1f |\n",
                   logs[i],
                   ls.raw[i].n > 1 ? ls.raw[i].ch[TRIP_CH_TIME][ls.raw[i].n - 1] / 60.0 : 0.0,
                   ls.aux[i],
                   as_logged ? "as logged" : "drive only", len ? named : "none", axs,
                   steps[0] ? steps : "-", blk(rep, "baseline", "rmse_w"),
                   blk(rep, "final", "rmse_w"), blk(rep, "baseline", "wh_per_km_error_pct"),
                   blk(rep, "final", "wh_per_km_error_pct"));
            fflush(stdout);
            cJSON_Delete(rep);
        }
    }
out_free:
    logset_free(&ls);
    return 0;
}

/* ---- 7. real trip: Nissan Leaf, a LeafSpy Pro log (../shared/data/leafspy,
 * skipped when absent) ------------------------------------------------------ */

#define LEAF_LOG "../shared/data/leafspy/tripviewer_Log.csv"
#define LEAF_CHUNKS 6
#define LEAF_RADIUS_M 0.3216 /* from the log: median of speed over RPM above 20 mph */
#define LEAF_RATIO 8.193

/* "34 11.28809" (degrees, minutes) -> decimal degrees; NaN when malformed
 * (minutes outside 0..60). */
static double leaf_degrees(const char *s)
{
    while (*s == ' ')
        s++;
    char *end;
    double deg = strtod(s, &end);
    if (end == s)
        return NAN;
    const char *m = end;
    double min = strtod(m, &end);
    if (end == m || !(min >= 0.0 && min < 60.0))
        return NAN;
    return s[0] == '-' ? deg - min / 60.0 : deg + min / 60.0;
}

/* Columns 1 and 2 (Lat, Long) are "DD MM.mmmmm" strings: decimal degrees. */
static double leaf_cell(int c, const char *cellv)
{
    if (c == 1 || c == 2)
        return leaf_degrees(cellv);
    char *end;
    double v = strtod(cellv, &end);
    return end != cellv ? v : NAN;
}

enum { LEAF_NCOL = 8 };

/* The log's columns, read once: OUT x[0..LEAF_NCOL) of *n rows (epoch time,
 * Lat, Long, Elv, RPM, Pack Volts, Pack Amps, A/C Pwr), the caller frees
 * each. Returns 0, or -1 (absent, malformed). */
static int read_leaf(double **x, size_t *n)
{
    static const char *const names[LEAF_NCOL] = {"epoch time", "Lat",       "Long",
                                                 "Elv",        "RPM",       "Pack Volts",
                                                 "Pack Amps",  "A/C Pwr(250w)"};
    return read_columns(LEAF_LOG, ',', names, LEAF_NCOL, leaf_cell, x, n);
}

/* Chunk `chunk` of LEAF_CHUNKS equal stretches of time of the log as a
 * trip_raw: epoch time -> time (from the log's start), Lat / Long (degrees
 * and minutes), Elv (ft) -> altitude, RPM -> motor_rpm, Pack Volts, Pack
 * Amps (positive = discharge, as ours). drive_only: the climate power (A/C
 * Pwr, in 250 W steps) is taken out of the current. It is taken as the
 * whole climate load: it tracks the log's two estimates, Est Pwr A/C plus
 * Est Pwr Htr (correlation 0.86, means 366 and 390 W), better than the A/C
 * estimate alone (0.71), so adding the heater estimate would count it twice.
 * OUT *climate_w: its mean over the chunk, W. x: the columns of read_leaf,
 * n rows (0.2 Hz). Returns 0, or -1 (no memory, fewer than 2 samples). */
static int load_leaf(double *const *x, size_t n, int chunk, int drive_only, trip_raw *r,
                     double *climate_w)
{
    static const trip_channel chans[] = {TRIP_CH_TIME, TRIP_CH_LAT, TRIP_CH_LON, TRIP_CH_ALT,
                                         TRIP_CH_RPM,  TRIP_CH_VOLT, TRIP_CH_CURR};
    enum { NCH = sizeof chans / sizeof chans[0] };
    if (raw_with(r, chans, NCH, n))
        return -1;
    double t0 = x[0][0], span = (x[0][n - 1] - t0) / LEAF_CHUNKS, climate_sum = 0.0;
    for (size_t k = 0; k < n; k++) {
        double t = x[0][k] - t0;
        if (!(t >= chunk * span) || (chunk < LEAF_CHUNKS - 1 && !(t < (chunk + 1) * span)))
            continue;
        double climate = 250.0 * x[7][k], volt = x[5][k];
        if (!isfinite(climate))
            climate = 0.0;
        climate_sum += climate;
        size_t m = r->n++;
        r->ch[TRIP_CH_TIME][m] = t;
        r->ch[TRIP_CH_LAT][m] = x[1][k];
        r->ch[TRIP_CH_LON][m] = x[2][k];
        r->ch[TRIP_CH_ALT][m] = 0.3048 * x[3][k];
        r->ch[TRIP_CH_RPM][m] = x[4][k];
        r->ch[TRIP_CH_VOLT][m] = volt;
        r->ch[TRIP_CH_CURR][m] = x[6][k] - (drive_only && volt > 0.0 ? climate / volt : 0.0);
    }
    if (r->n < 2) {
        trip_raw_free(r);
        return -1;
    }
    *climate_w = climate_sum / (double)r->n;
    return 0;
}

/* The Leaf as a profile. From public figures (verify before relying on
 * them): 40 kWh ZE1, 1580 kg, Cd 0.28, frontal area 2.27 m^2, reduction
 * 8.193, 350 V. From the log: the wheel radius (the median of speed over
 * RPM), the 12 V auxiliary load (Aux Pwr: 300 W throughout), the regen limit
 * (the lowest Torque Nm, -92.75). Assumed: an 80 kg driver, Crr 0.009, air 1.16 kg/m^3
 * (southern California, 0-600 m), reduction efficiency 0.97. The maps: the
 * drive map comes from the log (drivemap_estimate). The speed is the motor
 * rpm (unsmoothed); the elevation is in whole feet at one sample per
 * 140 m of freeway: grade over 300 m of road. */
static const car_spec leaf_car = {
    .id = "nissan-leaf", .name = "Nissan Leaf 40 kWh", .curb_kg = 1580.0, .driver_kg = 80.0,
    .area_m2 = 2.27, .cd = 0.28, .crr = 0.009, .air_kgm3 = 1.16, .radius_m = LEAF_RADIUS_M,
    .ratio = LEAF_RATIO, .eta = 0.97, .aux_w = 300.0, .regen_nm = 93.0, .regen_rpm = 5000.0,
    .volt_v = 350.0, .slope_m = 300.0};

static int leaf_trip(void)
{
    printf("\n## Real trip: Nissan Leaf (%s)\n\n", LEAF_LOG);
    FILE *probe = fopen(LEAF_LOG, "r");
    if (!probe) {
        printf("skipped: %s is absent\n", LEAF_LOG);
        return 0;
    }
    fclose(probe);
    enum { NC = LEAF_CHUNKS };
    static const char *const label[NC] = {"chunk 1", "chunk 2", "chunk 3",
                                          "chunk 4", "chunk 5", "chunk 6"};
    logset ls;
    if (logset_alloc(&ls, NC))
        return -1;
    car_vehicle(&leaf_car, ls.v);
    tw_error err;
    if (vehicle_validate(ls.v, &err) != TW_OK) {
        printf("the Leaf profile is invalid (%s): skipped\n", err.message);
        goto out_free;
    }
    double *x[LEAF_NCOL];
    size_t n;
    if (read_leaf(x, &n)) {
        printf("%s: unreadable: skipped\n", LEAF_LOG);
        goto out_free;
    }
    for (int i = 0; i < NC; i++) {
        double c2;
        ls.ok[i] = load_leaf(x, n, i, 1, &ls.drive[i], &ls.aux[i]) == 0 &&
                   load_leaf(x, n, i, 0, &ls.raw[i], &c2) == 0;
        if (!ls.ok[i])
            printf("%s: unreadable: skipped\n", label[i]);
    }
    for (int c = 0; c < LEAF_NCOL; c++)
        free(x[c]);
    /* 1. the drive map from the drive-only power of chunks 1, 3, 5 */
    if (logset_map(&ls, label))
        goto out_free;
    printf("The log: 84 min, 143 km of freeway at 0.2 Hz, split into %d chunks of equal time. "
           "Profile: 1580 kg + 80 kg driver, Cd 0.28 x 2.27 m^2, Crr 0.009 (assumed), r %.4f m "
           "(the median of speed over RPM), reduction 8.193, regen 93 Nm, 12 V load 300 W (logged). "
           "Drive map estimated on the drive-only power (climate taken out) of chunks 1, 3, 5: "
           "%d traction and %d regeneration seconds used; fitting energy error %+.2f %%.\n\n",
           NC, LEAF_RADIUS_M, (int)ls.dm->counts.used_traction, (int)ls.dm->counts.used_regen,
           ls.dm->fit_validation.energy_error_pct);
    logset_print_pipeline(&ls, label, "climate");
    /* 2. the doctor on chunks 2 and 4, chunk 6 held out */
    printf("The doctor on chunks 2 and 4 (fitting) and 6 (held out), once on the drive-only "
           "power and once as logged (the climate power is a hidden auxiliary load; the truth is "
           "its logged mean on chunks 2 and 4, %.0f W):\n\n",
           0.5 * (ls.aux[1] + ls.aux[3]));
    for (int as_logged = 0; as_logged < 2; as_logged++) {
        doctor_trip t[NC];
        int nt = 0;
        for (int i = 1; i < NC; i += 2)
            if (ls.ok[i])
                t[nt++] = (doctor_trip){.id = label[i],
                                        .raw = as_logged ? &ls.raw[i] : &ls.drive[i],
                                        .payload_kg = NAN,
                                        .holdout = i == NC - 1};
        cJSON *rep = NULL;
        tw_error_clear(&err);
        printf("### %s\n\n", as_logged ? "as logged" : "drive only");
        if (doctor_run(ls.vm, t, (size_t)nt, NULL, &rep, NULL, &err) != TW_OK) {
            printf("error: %s\n\n", err.message);
            continue;
        }
        print_report_lines(rep);
        printf("\n");
        fflush(stdout);
        cJSON_Delete(rep);
    }
out_free:
    logset_free(&ls);
    return 0;
}

int main(void)
{
    const char *s = getenv("TW_SLOW_SEEDS");
    long ns = s ? strtol(s, NULL, 10) : 0;
    if (ns > 0 && ns <= MAXRUN / 2)
        n_seeds = (int)ns;
    vehicle_default(&veh);
    double t0 = now_s();
    printf("# slow_doctor: hidden-effect sweep of the model doctor (docs/doctor.md)\n");
    const char *only = getenv("TW_SLOW_ONLY"); /* e.g. "real" while iterating */
    int rc = 0;
    if (!rc && (!only || strstr(only, "recovery")))
        rc = recovery_table();
    if (!rc && (!only || strstr(only, "controls")))
        rc = controls();
    in_pairs = 1;
    if (!rc && (!only || strstr(only, "pairs")))
        rc = pairs();
    in_pairs = 0;
    if (!rc && (!only || strstr(only, "profile")))
        rc = profile_preprocessing();
    if (!rc && (!only || strstr(only, "bias")))
        rc = bias_decomposition();
    if (!rc && (!only || strstr(only, "grade")))
        rc = grade_sigma_table();
    if (!rc && (!only || strstr(only, "real")))
        rc = real_trips();
    if (!rc && (!only || strstr(only, "i3")))
        rc = i3_trips();
    if (!rc && (!only || strstr(only, "leaf")))
        rc = leaf_trip();
    printf("\nsynthetic runs where applying the named effects worsened the fitting RMSE: %ld\n",
           n_worse);
    printf("\n%ld doctor runs, %.2f s in doctor_run (%.3f s each), %.1f s in all\n", n_runs,
           run_seconds, n_runs ? run_seconds / (double)n_runs : 0.0, now_s() - t0);
    if (rc) {
        printf("slow_doctor: FAILED (a run failed)\n");
        return 1;
    }
    printf("pair runs with a false name (diagnostic pre-processing, jitter <= 0.3 m; "
           "reported, not bounded): %ld\n", pair_false);
    if (n_final_moved > 0) {
        printf("slow_doctor: FAILED: %ld reports name nothing but their final metrics differ "
               "from the baseline\n", n_final_moved);
        return 1;
    }
    if (bounded_false > 0) {
        printf("slow_doctor: FAILED: %ld runs with a false name where the bound is 0 "
               "(one effect or none, diagnostic pre-processing, jitter <= 0.3 m)\n",
               bounded_false);
        return 1;
    }
    if (proof_missed > 0) {
        printf("slow_doctor: FAILED: %ld proof runs (realistic size, clean 2A or jit 0.3m) where "
               "the hidden effect was not named alone within 15 %% with the held-out gap "
               "shrinking\n",
               proof_missed);
        return 1;
    }
    printf("slow_doctor: ok (no false name under the bound%s)\n",
           proof_ran ? "; every proof run named its effect" : "");
    return 0;
}
