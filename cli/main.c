/*
 * main.c - bin/tripwatt: offline commands over core/ (simulate, sweep, synth,
 * vehicle default), and the client commands of client.c for the daemon.
 *
 * Exit status: 0 success, 2 bad input ("FILE:LINE: what" on stderr), 1 other
 * failures (interfaces.md section 3).
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "analysis.h"
#include "client.h"
#include "doctor.h"
#include "commands.h"
#include "metrics.h"
#include "pipeline.h"
#include "sim.h"
#include "synth.h"
#include "tripio.h"
#include "util.h"
#include "vehicle.h"


static void usage(FILE *f)
{
    fputs("usage: tripwatt COMMAND [ARGS]\n"
          "offline:\n"
          "  simulate FILE|- [--vehicle PROFILE.json] [--payload-kg KG] [--json | --series]\n"
          "  sweep [--speeds 10,20,...] [--vehicle F] [--payload-kg KG] [--json]\n"
          "  synth --kind city|highway --minutes M --seed S [--payload-kg KG]\n"
          "        [--effect PARAM=VALUE]... [--noise-a A] [--gps-jitter-m M]\n"
          "        [--start ISO8601|EPOCH] [--hilliness H]\n"
          "  vehicle default\n"
          "  sensitivity FILE [--params a,b] [--delta 0.1] [--vehicle F] [--json]\n"
          "  scenarios TRIP... [--scenarios hilly,passenger,low_drag,gravel] [--json]\n"
          "  diagnose [--vehicle F] TRIP... [--holdout TRIP...] [--payload-kg KG]\n"
          "        [--preprocess diagnostic|profile] [--json] [--apply-out PROFILE.json]\n"
          "  drive-map estimate --vehicle F TRIP... [--holdout TRIP...] [--json]\n"
          "daemon client (--server URL or TRIPWATT_SERVER):\n"
          "  upload FILE [--vehicle ID] [--payload-kg KG], trips, trip ID,\n"
          "  series ID [--csv], job ID [--wait], fleet\n",
          f);
}

/* The value of --payload-kg for command cmd ("simulate"): a number >= 0,
 * OUT *kg. 0, or EXIT_BAD_INPUT with the reason on stderr. */
static int parse_payload_kg(const char *cmd, const char *text, double *kg)
{
    if (cli_parse_double(text, kg) != 0 || *kg < 0) {
        fprintf(stderr, "tripwatt %s: --payload-kg needs a number >= 0\n", cmd);
        return EXIT_BAD_INPUT;
    }
    return 0;
}

static void print_metrics_text(const char *file, const trip_metrics *m, const trip_channels *ch)
{
    printf("trip            %s\n", file);
    printf("distance        %.3f km in %.0f s (%.1f km/h average)\n", m->distance_km,
           m->duration_s, m->avg_speed_kmh);
    printf("energy          simulated %.1f Wh", m->sim_wh);
    if (m->has_measured)
        printf(", measured %.1f Wh", m->meas_wh);
    printf("\nWh/km           simulated %.2f", m->sim_wh_per_km);
    if (m->has_measured)
        printf(", measured %.2f, error %+.2f %%", m->meas_wh_per_km, m->error_pct);
    printf("\n  propulsion    simulated %.2f", m->sim_propulsion_wh_per_km);
    if (m->has_measured)
        printf(", measured %.2f", m->meas_propulsion_wh_per_km);
    printf("\n  regeneration  simulated %.2f", m->sim_regen_wh_per_km);
    if (m->has_measured)
        printf(", measured %.2f", m->meas_regen_wh_per_km);
    printf("\n");
    if (m->has_measured)
        printf("power           MAE %.1f W, RMSE %.1f W, NRMSE %.4f, r %.4f (p %.3g)\n", m->mae_w,
               m->rmse_w, m->nrmse, m->r, m->p);
    for (int w = 0; w < PP_WARN_COUNT; w++)
        if (ch->warnings & (1u << w))
            printf("warning         %s: %s\n", preprocess_warning_code((preprocess_warning)w),
                   preprocess_warning_text((preprocess_warning)w));
}

static int cmd_simulate(int argc, char **argv)
{
    const char *file = NULL, *vfile = NULL;
    double payload = NAN;
    int json = 0, series = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--vehicle") == 0 && i + 1 < argc)
            vfile = argv[++i];
        else if (strcmp(argv[i], "--series") == 0)
            series = 1;
        else if (strcmp(argv[i], "--payload-kg") == 0 && i + 1 < argc) {
            if (parse_payload_kg("simulate", argv[++i], &payload) != 0)
                return EXIT_BAD_INPUT;
        } else if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (!file && (argv[i][0] != '-' || strcmp(argv[i], "-") == 0))
            file = argv[i];
        else {
            fprintf(stderr, "tripwatt simulate: unexpected argument '%s'\n", argv[i]);
            return EXIT_BAD_INPUT;
        }
    }
    if (!file) {
        fprintf(stderr, "usage: tripwatt simulate FILE|- [--vehicle F] [--payload-kg KG] [--json]\n");
        return EXIT_BAD_INPUT;
    }
    int rc = 1;
    vehicle *veh = malloc(sizeof *veh);
    trip_raw raw;
    trip_meta meta = {.payload_kg = NAN};
    pipeline_result res;
    trip_raw_init(&raw);
    pipeline_result_init(&res);
    if (!veh)
        goto out_free;
    rc = cli_load_vehicle(vfile, veh);
    if (rc)
        goto out_free;
    rc = cli_load_trip(file, &raw, &meta);
    if (rc)
        goto out_free;
    if (isnan(payload))
        payload = meta.payload_kg; /* NaN when absent: the vehicle's default */
    tw_error err;
    tw_error_clear(&err);
    if (pipeline_run(&raw, veh, payload, &res, &err) != TW_OK) {
        rc = cli_bad_input(file, &err);
        goto out_free;
    }
    if (series) {
        for (int k = 0; k < PIPELINE_SERIES_COUNT; k++)
            printf("%s%s", k ? "," : "", pipeline_series_name(k));
        printf("\n");
        for (size_t i = 0; i < res.ch.n; i++)
            for (int k = 0; k < PIPELINE_SERIES_COUNT; k++) {
                double x = pipeline_series_value(&res, k, i);
                printf(isnan(x) ? "%s" : "%s%.6g", k ? "," : "", x);
                printf(k == PIPELINE_SERIES_COUNT - 1 ? "\n" : "");
            }
    } else if (json) {
        cJSON *o = cJSON_CreateObject(), *m = NULL, *w = NULL;
        if (!o || metrics_to_json(&res.metrics, &m) || !cJSON_AddItemToObject(o, "metrics", m) ||
            pipeline_warnings_json(&res.ch, &w) || !cJSON_AddItemToObject(o, "warnings", w)) {
            cJSON_Delete(o);
            rc = 1;
            goto out_free;
        }
        cli_print_json(o);
        cJSON_Delete(o);
    } else {
        print_metrics_text(file, &res.metrics, &res.ch);
    }
    rc = 0;
out_free:
    pipeline_result_free(&res);
    trip_raw_free(&raw);
    free(veh);
    return rc;
}

static int cmd_sweep(int argc, char **argv)
{
    const char *vfile = NULL, *speeds = "10,20,30,40,50,60,70,80,90,100";
    double payload = NAN;
    int json = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--vehicle") == 0 && i + 1 < argc)
            vfile = argv[++i];
        else if (strcmp(argv[i], "--speeds") == 0 && i + 1 < argc)
            speeds = argv[++i];
        else if (strcmp(argv[i], "--payload-kg") == 0 && i + 1 < argc) {
            if (parse_payload_kg("sweep", argv[++i], &payload) != 0)
                return EXIT_BAD_INPUT;
        } else if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else {
            fprintf(stderr, "tripwatt sweep: unexpected argument '%s'\n", argv[i]);
            return EXIT_BAD_INPUT;
        }
    }
    vehicle *veh = malloc(sizeof *veh);
    if (!veh)
        return 1;
    int rc = cli_load_vehicle(vfile, veh);
    if (rc) {
        free(veh);
        return rc;
    }
    cJSON *root = cJSON_CreateObject();
    cJSON *rows = root ? cJSON_AddArrayToObject(root, "rows") : NULL;
    if (!rows) {
        rc = 1;
        goto out_free;
    }
    if (!json)
        printf("%10s %10s %10s %10s %8s %8s\n", "speed_kmh", "wh_per_km", "motor_rpm",
               "torque_nm", "eta_m", "eta_inv");
    const char *p = speeds;
    while (*p) {
        char *end;
        errno = 0;
        double s = strtod(p, &end);
        if (end == p || errno || !(s > 0.0) || !isfinite(s) || (*end && *end != ',')) {
            fprintf(stderr, "tripwatt sweep: --speeds must be positive numbers separated by commas\n");
            rc = EXIT_BAD_INPUT;
            goto out_free;
        }
        tw_error err;
        tw_error_clear(&err);
        if (analysis_sweep_json(veh, payload, &s, 1, rows, &err) != TW_OK) {
            fprintf(stderr, "tripwatt sweep: %s\n", err.message);
            rc = EXIT_BAD_INPUT;
            goto out_free;
        }
        if (!json) {
            cJSON *row = cJSON_GetArrayItem(rows, cJSON_GetArraySize(rows) - 1);
#define ROWF(k) cJSON_GetObjectItemCaseSensitive(row, k)->valuedouble
            printf("%10.1f %10.3f %10.1f %10.3f %8.4f %8.4f\n", ROWF("speed_kmh"),
                   ROWF("wh_per_km"), ROWF("motor_rpm"), ROWF("motor_torque_nm"),
                   ROWF("eta_motor"), ROWF("eta_inverter"));
#undef ROWF
        }
        p = *end ? end + 1 : end;
    }
    if (json)
        cli_print_json(root);
out_free:
    cJSON_Delete(root);
    free(veh);
    return rc;
}

static int cmd_synth(int argc, char **argv)
{
    synth_options o;
    synth_options_default(&o);
    const char *vfile = NULL;
    char effects_text[512] = "";
    size_t eff_len = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
        double x = 0.0;
        if (!val && strncmp(a, "--", 2) == 0) {
            fprintf(stderr, "tripwatt synth: %s needs a value\n", a);
            return EXIT_BAD_INPUT;
        }
        if (strcmp(a, "--kind") == 0) {
            if (strcmp(val, "city") == 0)
                o.kind = SYNTH_CITY;
            else if (strcmp(val, "highway") == 0)
                o.kind = SYNTH_HIGHWAY;
            else {
                fprintf(stderr, "tripwatt synth: --kind is city or highway\n");
                return EXIT_BAD_INPUT;
            }
        } else if (strcmp(a, "--vehicle") == 0) {
            vfile = val;
        } else if (strcmp(a, "--effect") == 0) {
            const char *eq = strchr(val, '=');
            char name[64];
            if (!eq || (size_t)(eq - val) >= sizeof name || cli_parse_double(eq + 1, &x) != 0) {
                fprintf(stderr, "tripwatt synth: --effect takes PARAM=VALUE (e.g. inertial_mass_kg=20)\n");
                return EXIT_BAD_INPUT;
            }
            memcpy(name, val, (size_t)(eq - val));
            name[eq - val] = '\0';
            const vehicle_effect_info *e = vehicle_effect_find(name);
            if (!e) {
                fprintf(stderr, "tripwatt synth: unknown effect '%s' (model.md section 6 names)\n", name);
                return EXIT_BAD_INPUT;
            }
            if (x < e->min || x > e->max) {
                fprintf(stderr, "tripwatt synth: %s = %g is outside [%g, %g] %s\n", e->parameter, x,
                        e->min, e->max, e->unit);
                return EXIT_BAD_INPUT;
            }
            *(double *)((char *)&o.effects + e->offset) = x;
            int w = snprintf(effects_text + eff_len, sizeof effects_text - eff_len, " %s=%g",
                             e->parameter, x);
            if (w > 0 && (size_t)w < sizeof effects_text - eff_len)
                eff_len += (size_t)w;
        } else if (strcmp(a, "--start") == 0) {
            if (cli_parse_double(val, &o.start_epoch_s) != 0 &&
                tripio_parse_iso8601(val, strlen(val), &o.start_epoch_s) != TW_OK) {
                fprintf(stderr, "tripwatt synth: --start takes ISO 8601 or epoch seconds\n");
                return EXIT_BAD_INPUT;
            }
        } else {
            double *dst = strcmp(a, "--minutes") == 0        ? &o.minutes
                          : strcmp(a, "--payload-kg") == 0   ? &o.payload_kg
                          : strcmp(a, "--noise-a") == 0      ? &o.noise_a
                          : strcmp(a, "--gps-jitter-m") == 0 ? &o.gps_jitter_m
                          : strcmp(a, "--hilliness") == 0    ? &o.hilliness
                          : strcmp(a, "--seed") == 0         ? &x
                                                             : NULL;
            if (!dst) {
                fprintf(stderr, "tripwatt synth: unexpected argument '%s'\n", a);
                return EXIT_BAD_INPUT;
            }
            if (cli_parse_double(val, dst) != 0) {
                fprintf(stderr, "tripwatt synth: %s needs a number\n", a);
                return EXIT_BAD_INPUT;
            }
            if (dst == &x) {
                if (x < 0 || x != floor(x) || x > 9007199254740992.0) {
                    fprintf(stderr, "tripwatt synth: --seed needs a whole number >= 0\n");
                    return EXIT_BAD_INPUT;
                }
                o.seed = (uint64_t)x;
            }
        }
        i++;
    }
    vehicle *veh = malloc(sizeof *veh);
    if (!veh)
        return 1;
    int rc = cli_load_vehicle(vfile, veh);
    if (rc) {
        free(veh);
        return rc;
    }
    trip_raw raw;
    synth_truth truth;
    tw_error err;
    tw_error_clear(&err);
    tw_status st = synth_generate(veh, &o, &raw, &truth, &err);
    free(veh);
    if (st) {
        fprintf(stderr, "tripwatt synth: %s\n", err.message);
        return st == TW_EINVAL ? EXIT_BAD_INPUT : 1;
    }
    char c0[256], c1[256], c2[600];
    snprintf(c0, sizeof c0,
             "tripwatt synth kind=%s minutes=%g seed=%llu payload_kg=%g noise_a=%g "
             "gps_jitter_m=%g hilliness=%g",
             o.kind == SYNTH_CITY ? "city" : "highway", o.minutes, (unsigned long long)o.seed,
             o.payload_kg, o.noise_a, o.gps_jitter_m, o.hilliness);
    snprintf(c1, sizeof c1,
             "truth distance_km=%.4f duration_s=%.0f avg_speed_kmh=%.2f wh=%.3f "
             "wh_per_km=%.4f base_wh_per_km=%.4f",
             truth.distance_km, truth.duration_s, truth.avg_speed_kmh, truth.wh, truth.wh_per_km,
             truth.base_wh_per_km);
    snprintf(c2, sizeof c2, "hidden effects:%s", eff_len ? effects_text : " none");
    const char *comments[] = {c0, c1, c2};
    st = tripio_write_csv(&raw, comments, 3, cli_stdout_sink, NULL);
    trip_raw_free(&raw);
    if (st || fflush(stdout) != 0) {
        fprintf(stderr, "tripwatt synth: write error\n");
        return 1;
    }
    return 0;
}

/* Split "a,b,c" into at most max names (pointers into a copy, OUT). */
static size_t split_names(char *list, const char **names, size_t max)
{
    size_t n = 0;
    for (char *p = list; *p && n < max;) {
        char *comma = strchr(p, ',');
        if (comma)
            *comma = '\0';
        if (*p)
            names[n++] = p;
        if (!comma)
            break;
        p = comma + 1;
    }
    return n;
}

static int cmd_sensitivity(int argc, char **argv)
{
    const char *file = NULL, *vfile = NULL;
    char plist[512] = "";
    double delta = 0.1, payload = NAN;
    int json = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--vehicle") == 0 && i + 1 < argc)
            vfile = argv[++i];
        else if (strcmp(argv[i], "--params") == 0 && i + 1 < argc)
            snprintf(plist, sizeof plist, "%s", argv[++i]);
        else if (strcmp(argv[i], "--delta") == 0 && i + 1 < argc) {
            if (cli_parse_double(argv[++i], &delta) != 0) {
                fprintf(stderr, "tripwatt sensitivity: --delta needs a number\n");
                return EXIT_BAD_INPUT;
            }
        } else if (strcmp(argv[i], "--payload-kg") == 0 && i + 1 < argc) {
            if (parse_payload_kg("sensitivity", argv[++i], &payload) != 0)
                return EXIT_BAD_INPUT;
        } else if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (!file && (argv[i][0] != '-' || strcmp(argv[i], "-") == 0))
            file = argv[i];
        else {
            fprintf(stderr, "tripwatt sensitivity: unexpected argument '%s'\n", argv[i]);
            return EXIT_BAD_INPUT;
        }
    }
    if (!file) {
        fprintf(stderr, "usage: tripwatt sensitivity FILE [--params a,b] [--delta 0.1] "
                        "[--vehicle F] [--payload-kg KG] [--json]\n");
        return EXIT_BAD_INPUT;
    }
    static const char *const defaults[] = ANALYSIS_DEFAULT_PARAMS;
    const char *names[32];
    size_t n = plist[0] ? split_names(plist, names, 32) : 0;
    if (!n) {
        memcpy(names, defaults, sizeof defaults);
        n = ANALYSIS_N_DEFAULT_PARAMS;
    }
    int rc = 1;
    vehicle *veh = malloc(sizeof *veh);
    sensitivity_row *rows = calloc(n, sizeof *rows);
    trip_raw raw;
    trip_meta meta = {.payload_kg = NAN};
    trip_raw_init(&raw);
    if (!veh || !rows)
        goto out_free;
    if ((rc = cli_load_vehicle(vfile, veh)) != 0 || (rc = cli_load_trip(file, &raw, &meta)) != 0)
        goto out_free;
    tw_error err;
    tw_error_clear(&err);
    if (analysis_sensitivity(veh, &raw, isnan(payload) ? meta.payload_kg : payload, names, n,
                             delta, rows, &err) != TW_OK) {
        rc = cli_bad_input(file, &err);
        goto out_free;
    }
    analysis_sensitivity_sort(rows, n);
    if (json) {
        cJSON *o = cJSON_CreateObject();
        cJSON *arr = o ? cJSON_AddArrayToObject(o, "rows") : NULL;
        rc = !arr || analysis_sensitivity_json(file, rows, n, arr) != TW_OK;
        if (!rc)
            cli_print_json(o);
        cJSON_Delete(o);
        goto out_free;
    }
    printf("baseline %.3f Wh/km (%s), one at a time at -/+%g %%\n", rows[0].baseline_wh_per_km,
           file, delta * 100.0);
    printf("%-22s %12s %12s %12s %12s\n", "parameter", "low value", "dWh/km", "high value",
           "dWh/km");
    for (size_t i = 0; i < n; i++)
        printf("%-22s %12.5g %+12.3f %12.5g %+12.3f\n", rows[i].parameter, rows[i].low.value,
               rows[i].low.delta_wh_per_km, rows[i].high.value, rows[i].high.delta_wh_per_km);
    rc = 0;
out_free:
    trip_raw_free(&raw);
    free(rows);
    free(veh);
    return rc;
}

static int cmd_scenarios(int argc, char **argv)
{
    const char *vfile = NULL, *files[64];
    char slist[512] = "hilly,passenger,low_drag,gravel";
    size_t n_files = 0;
    double payload = NAN;
    int json = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--vehicle") == 0 && i + 1 < argc)
            vfile = argv[++i];
        else if (strcmp(argv[i], "--scenarios") == 0 && i + 1 < argc)
            snprintf(slist, sizeof slist, "%s", argv[++i]);
        else if (strcmp(argv[i], "--payload-kg") == 0 && i + 1 < argc) {
            if (parse_payload_kg("scenarios", argv[++i], &payload) != 0)
                return EXIT_BAD_INPUT;
        } else if (strcmp(argv[i], "--json") == 0)
            json = 1;
        else if (argv[i][0] != '-' && n_files < 64)
            files[n_files++] = argv[i];
        else {
            fprintf(stderr, "tripwatt scenarios: unexpected argument '%s'\n", argv[i]);
            return EXIT_BAD_INPUT;
        }
    }
    if (!n_files) {
        fprintf(stderr, "usage: tripwatt scenarios TRIP.csv... [--scenarios hilly,passenger,"
                        "low_drag,gravel] [--vehicle F] [--payload-kg KG] [--json]\n");
        return EXIT_BAD_INPUT;
    }
    const char *names[16];
    size_t n_sc = split_names(slist, names, 16);
    scenario sc[16];
    for (size_t s = 0; s < n_sc; s++)
        if (analysis_scenario_builtin(names[s], &sc[s]) != TW_OK) {
            fprintf(stderr, "tripwatt scenarios: unknown scenario '%s' (hilly, passenger, "
                            "low_drag, gravel)\n", names[s]);
            return EXIT_BAD_INPUT;
        }
    int rc = 1;
    vehicle *veh = malloc(sizeof *veh);
    cJSON *o = cJSON_CreateObject();
    cJSON *arr = o ? cJSON_AddArrayToObject(o, "rows") : NULL;
    pipeline_result res;
    pipeline_result_init(&res);
    if (!veh || !arr)
        goto out_free;
    if ((rc = cli_load_vehicle(vfile, veh)) != 0)
        goto out_free;
    if (!json)
        printf("%-24s %-12s %12s %12s %12s %9s\n", "trip", "scenario", "base Wh/km", "Wh/km",
               "dWh/km", "d%");
    for (size_t f = 0; f < n_files; f++) {
        trip_raw raw;
        trip_meta meta = {.payload_kg = NAN};
        trip_raw_init(&raw);
        tw_error err;
        tw_error_clear(&err);
        rc = cli_load_trip(files[f], &raw, &meta);
        double pl = isnan(payload) ? meta.payload_kg : payload;
        if (!rc && pipeline_run(&raw, veh, pl, &res, &err) != TW_OK)
            rc = cli_bad_input(files[f], &err);
        trip_raw_free(&raw);
        if (rc)
            goto out_free;
        for (size_t s = 0; s < n_sc; s++) {
            scenario_row row;
            if (analysis_scenario_run(veh, &res.ch, pl, &sc[s], &row, &err) != TW_OK) {
                rc = cli_bad_input(files[f], &err);
                goto out_free;
            }
            if (analysis_scenario_json(files[f], &row, arr) != TW_OK) {
                rc = 1;
                goto out_free;
            }
            if (!json)
                printf("%-24s %-12s %12.3f %12.3f %+12.3f %+8.1f%%\n", files[f], row.scenario,
                       row.baseline_wh_per_km, row.wh_per_km, row.delta_wh_per_km,
                       row.delta_pct);
        }
    }
    if (json)
        cli_print_json(o);
    rc = 0;
out_free:
    pipeline_result_free(&res);
    cJSON_Delete(o);
    free(veh);
    return rc;
}

/* tripwatt diagnose --vehicle F TRIP... [--holdout TRIP...] [--payload-kg KG]
 * (applies to the trips after it) [--preprocess diagnostic|profile]
 * [--json] [--apply-out PROFILE.json] */
static int cmd_diagnose(int argc, char **argv)
{
    enum { MAX_TRIPS = 64 };
    const char *vfile = NULL, *apply_out = NULL;
    doctor_trip trips[MAX_TRIPS];
    trip_raw raws[MAX_TRIPS];
    size_t n = 0;
    int json = 0, holdout = 0, rc = 1;
    double payload = NAN;
    doctor_options opt;
    doctor_options_default(&opt);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--vehicle") == 0 && i + 1 < argc)
            vfile = argv[++i];
        else if (strcmp(a, "--apply-out") == 0 && i + 1 < argc)
            apply_out = argv[++i];
        else if (strcmp(a, "--holdout") == 0)
            holdout = 1;
        else if (strcmp(a, "--fit") == 0)
            holdout = 0;
        else if (strcmp(a, "--json") == 0)
            json = 1;
        else if (strcmp(a, "--preprocess") == 0 && i + 1 < argc) {
            const char *m = argv[++i];
            if (strcmp(m, "diagnostic") == 0)
                opt.preprocess = DOCTOR_PP_DIAGNOSTIC;
            else if (strcmp(m, "profile") == 0)
                opt.preprocess = DOCTOR_PP_PROFILE;
            else {
                fprintf(stderr, "tripwatt diagnose: --preprocess is diagnostic or profile\n");
                return EXIT_BAD_INPUT;
            }
        } else if (strcmp(a, "--payload-kg") == 0 && i + 1 < argc) {
            if (parse_payload_kg("diagnose", argv[++i], &payload) != 0)
                return EXIT_BAD_INPUT;
        } else if (a[0] != '-' && n < MAX_TRIPS) {
            trips[n].id = a;
            trips[n].payload_kg = payload;
            trips[n].holdout = holdout;
            n++;
        } else {
            fprintf(stderr, "tripwatt diagnose: unexpected argument '%s'\n", a);
            return EXIT_BAD_INPUT;
        }
    }
    if (n == 0) {
        fprintf(stderr, "usage: tripwatt diagnose [--vehicle F] TRIP.csv... [--holdout TRIP.csv...]\n"
                        "       [--payload-kg KG (for the trips after it)] [--preprocess "
                        "diagnostic|profile]\n       [--json] [--apply-out PROFILE.json]\n");
        return EXIT_BAD_INPUT;
    }
    vehicle *veh = malloc(sizeof *veh), *cal = malloc(sizeof *cal);
    cJSON *report = NULL;
    size_t loaded = 0;
    if (!veh || !cal)
        goto out_free;
    if ((rc = cli_load_vehicle(vfile, veh)) != 0)
        goto out_free;
    for (; loaded < n; loaded++) {
        trip_meta meta = {.payload_kg = NAN};
        trip_raw_init(&raws[loaded]);
        if ((rc = cli_load_trip(trips[loaded].id, &raws[loaded], &meta)) != 0) {
            trip_raw_free(&raws[loaded]);
            goto out_free;
        }
        if (isnan(trips[loaded].payload_kg))
            trips[loaded].payload_kg = meta.payload_kg;
        trips[loaded].raw = &raws[loaded];
    }
    tw_error err;
    tw_error_clear(&err);
    if (doctor_run(veh, trips, n, &opt, &report, cal, &err) != TW_OK) {
        fprintf(stderr, "tripwatt diagnose: %s\n", err.message);
        rc = EXIT_BAD_INPUT;
        goto out_free;
    }
    if (json)
        cli_print_json(report);
    else
        doctor_format_text(report, cli_stdout_sink, NULL);
    if (apply_out) {
        cJSON *pj = NULL;
        FILE *f = fopen(apply_out, "w");
        char *text = NULL;
        cal->version = veh->version + 1;
        if (!f || vehicle_to_json(cal, &pj) != TW_OK || !(text = cJSON_Print(pj)) ||
            fputs(text, f) < 0 || fputc('\n', f) < 0) {
            fprintf(stderr, "tripwatt diagnose: cannot write %s\n", apply_out);
            rc = 1;
        } else if (!json) {
            printf("\nwrote the calibrated profile (version %d) to %s\n", cal->version, apply_out);
        }
        if (f && fclose(f) != 0)
            rc = 1;
        cJSON_free(text);
        cJSON_Delete(pj);
        if (rc)
            goto out_free;
    }
    rc = 0;
out_free:
    for (size_t i = 0; i < loaded; i++)
        trip_raw_free(&raws[i]);
    cJSON_Delete(report);
    free(veh);
    free(cal);
    return rc;
}

static int cmd_vehicle(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], "default") != 0) {
        fprintf(stderr, "usage: tripwatt vehicle default\n");
        return EXIT_BAD_INPUT;
    }
    vehicle *veh = malloc(sizeof *veh);
    cJSON *o = NULL;
    if (!veh)
        return 1;
    vehicle_default(veh);
    int rc = vehicle_to_json(veh, &o) == TW_OK ? 0 : 1;
    if (!rc)
        cli_print_json(o);
    cJSON_Delete(o);
    free(veh);
    return rc;
}

/* 1 when the arguments ask for the daemon: --server URL, or TRIPWATT_SERVER
 * set and no argument naming a readable file (trip ids, not trip files).
 * The client commands then handle analyses that also exist offline. */
/* 1 when --server appears (sweep needs no files, so only the flag decides). */
static int has_server_flag(int argc, char **argv)
{
    for (int i = 1; i < argc; i++)
        if (strcmp(argv[i], "--server") == 0)
            return 1;
    return 0;
}

static int client_wants(int argc, char **argv)
{
    int names_a_file = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--server") == 0)
            return 1;
        if (strcmp(argv[i], "-") == 0 || (argv[i][0] != '-' && access(argv[i], R_OK) == 0))
            names_a_file = 1;
    }
    /* TRIPWATT_SERVER set and no argument is a file: trip ids on the daemon */
    const char *env = getenv("TRIPWATT_SERVER");
    return env && *env && !names_a_file;
}

int main(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0 ||
        strcmp(argv[1], "help") == 0) {
        usage(argc < 2 ? stderr : stdout);
        return argc < 2 ? EXIT_BAD_INPUT : 0;
    }
    const char *cmd = argv[1];
    if (strcmp(cmd, "simulate") == 0)
        return cmd_simulate(argc - 1, argv + 1);
    if (strcmp(cmd, "sweep") == 0 && !has_server_flag(argc - 1, argv + 1))
        return cmd_sweep(argc - 1, argv + 1);
    if (strcmp(cmd, "synth") == 0)
        return cmd_synth(argc - 1, argv + 1);
    if (strcmp(cmd, "vehicle") == 0)
        return cmd_vehicle(argc - 1, argv + 1);
    if (strcmp(cmd, "sensitivity") == 0 && !client_wants(argc - 1, argv + 1))
        return cmd_sensitivity(argc - 1, argv + 1);
    if (strcmp(cmd, "scenarios") == 0 && !client_wants(argc - 1, argv + 1))
        return cmd_scenarios(argc - 1, argv + 1);
    if (strcmp(cmd, "diagnose") == 0 && !client_wants(argc - 1, argv + 1))
        return cmd_diagnose(argc - 1, argv + 1);
    if (strcmp(cmd, "drive-map") == 0)
        return cmd_drive_map(argc - 1, argv + 1);
    int rc = client_main(argc - 1, argv + 1);
    if (rc >= 0)
        return rc;
    fprintf(stderr, "tripwatt: unknown command '%s'\n", cmd);
    usage(stderr);
    return EXIT_BAD_INPUT;
}
