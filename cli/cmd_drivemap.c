/*
 * cmd_drivemap.c - `tripwatt drive-map estimate`: an on-road electric-drive
 * efficiency map (paper 001) from trip logs, offline (core/drivemap.h).
 *
 *   tripwatt drive-map estimate [--vehicle PROFILE.json] TRIP... [--holdout TRIP...]
 *       [--torque-step NM] [--speed-step RPM] [--torque-max NM] [--speed-max RPM]
 *       [--min-samples N] [--settle-s S] [--max-accel A] [--min-power W]
 *       [--estimator ratio|mean] [--no-regen] [--payload-kg KG]
 *       [--json] [--apply-out PROFILE.json]
 *
 * Every file after --holdout is a held-out trip. Exit status 0 on success, 2
 * on bad input ("FILE:LINE: what"), 1 on other failures.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "client.h"
#include "commands.h"
#include "drivemap.h"
#include "pipeline.h"
#include "tripio.h"
#include "util.h"
#include "vehicle.h"

#define MAX_TRIP_FILES 10000 /* fitting + held-out trips on one command line */

static void usage(FILE *f)
{
    fputs("usage: tripwatt drive-map estimate [--vehicle PROFILE.json] TRIP... [--holdout TRIP...]\n"
          "         [--torque-step NM (5)] [--speed-step RPM (250)] [--torque-max NM] [--speed-max RPM]\n"
          "         [--min-samples N (5)] [--settle-s S (5)] [--max-accel A (off)] [--min-power W (50)]\n"
          "         [--estimator ratio|mean] [--no-regen] [--payload-kg KG] [--json]\n"
          "         [--apply-out PROFILE.json]\n"
          "Estimates the electric-drive efficiency map (motor and inverter together) from\n"
          "the trips' battery voltage and current (paper 001); files after --holdout are\n"
          "held out for validation. --apply-out writes the profile with the map as its\n"
          "drive_map.\n",
          f);
}

/* ---- arguments ---------------------------------------------------------- */

typedef struct dm_args {
    const char *vehicle_file;
    const char *apply_out;
    const char **files;  /* n_fit fitting trips, then n_holdout held-out */
    size_t n_fit, n_holdout;
    double payload_kg;   /* NaN = each trip's own, else the vehicle's */
    int json;
    drivemap_options opt;
} dm_args;

/* Parse argv into *a (OUT; on success a->files is a heap array the caller
 * frees, on failure it is NULL). Returns the exit status of a failure, or 0. */
static int parse_args(int argc, char **argv, dm_args *a)
{
    memset(a, 0, sizeof *a);
    a->payload_kg = NAN;
    drivemap_options_default(&a->opt);
    /* fitting trips fill a->files from the front, held-out ones hold[] */
    a->files = malloc((size_t)argc * sizeof *a->files);
    const char **hold = malloc((size_t)argc * sizeof *hold);
    int rc = EXIT_BAD_INPUT, holdout_mode = 0;
    if (!a->files || !hold) {
        rc = 1;
        goto out_free;
    }
    for (int i = 2; i < argc; i++) {
        const char *s = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
        double x = 0.0;
        double *num = strcmp(s, "--torque-step") == 0   ? &a->opt.torque_step_nm
                      : strcmp(s, "--speed-step") == 0  ? &a->opt.speed_step_rpm
                      : strcmp(s, "--torque-max") == 0  ? &a->opt.torque_max_nm
                      : strcmp(s, "--speed-max") == 0   ? &a->opt.speed_max_rpm
                      : strcmp(s, "--settle-s") == 0    ? &a->opt.settle_s
                      : strcmp(s, "--max-accel") == 0   ? &a->opt.max_accel_mps2
                      : strcmp(s, "--min-power") == 0   ? &a->opt.min_power_w
                      : strcmp(s, "--payload-kg") == 0  ? &a->payload_kg
                      : strcmp(s, "--min-samples") == 0 ? &x
                                                        : NULL;
        if (num) {
            if (!val || cli_parse_double(val, num) != 0) {
                fprintf(stderr, "tripwatt drive-map: %s needs a number\n", s);
                goto out_free;
            }
            if (num == &x) {
                if (x < 1 || x > 1000000 || x != floor(x)) {
                    fprintf(stderr, "tripwatt drive-map: --min-samples needs a whole number >= 1\n");
                    goto out_free;
                }
                a->opt.min_samples = (int)x;
                if (a->opt.well_covered_samples < a->opt.min_samples)
                    a->opt.well_covered_samples = a->opt.min_samples;
            }
            i++;
        } else if (strcmp(s, "--vehicle") == 0 || strcmp(s, "--apply-out") == 0 ||
                   strcmp(s, "--estimator") == 0) {
            if (!val) {
                fprintf(stderr, "tripwatt drive-map: %s needs a value\n", s);
                goto out_free;
            }
            if (strcmp(s, "--vehicle") == 0)
                a->vehicle_file = val;
            else if (strcmp(s, "--apply-out") == 0)
                a->apply_out = val;
            else if (strcmp(val, "ratio") == 0)
                a->opt.estimator = DRIVEMAP_RATIO;
            else if (strcmp(val, "mean") == 0)
                a->opt.estimator = DRIVEMAP_MEAN;
            else {
                fprintf(stderr, "tripwatt drive-map: --estimator is ratio or mean\n");
                goto out_free;
            }
            i++;
        } else if (strcmp(s, "--holdout") == 0) {
            holdout_mode = 1;
        } else if (strcmp(s, "--no-regen") == 0) {
            a->opt.regen = 0;
        } else if (strcmp(s, "--json") == 0) {
            a->json = 1;
        } else if (s[0] == '-' && s[1] != '\0') {
            fprintf(stderr, "tripwatt drive-map: unexpected argument '%s'\n", s);
            usage(stderr);
            goto out_free;
        } else if (a->n_fit + a->n_holdout >= MAX_TRIP_FILES) {
            fprintf(stderr, "tripwatt drive-map: more than %d trip files\n", MAX_TRIP_FILES);
            goto out_free;
        } else if (holdout_mode) {
            hold[a->n_holdout++] = s;
        } else {
            a->files[a->n_fit++] = s;
        }
    }
    if (a->n_fit == 0) {
        fprintf(stderr, "tripwatt drive-map: no fitting trip given\n");
        usage(stderr);
        goto out_free;
    }
    if (!isnan(a->payload_kg) && !(a->payload_kg >= 0.0)) {
        fprintf(stderr, "tripwatt drive-map: --payload-kg needs a number >= 0\n");
        goto out_free;
    }
    tw_error err;
    tw_error_clear(&err);
    if (drivemap_options_validate(&a->opt, &err) != TW_OK) {
        fprintf(stderr, "tripwatt drive-map: %s\n", err.message);
        goto out_free;
    }
    memcpy(a->files + a->n_fit, hold, a->n_holdout * sizeof *hold);
    rc = 0;
out_free:
    free(hold);
    if (rc) {
        free(a->files);
        a->files = NULL;
    }
    return rc;
}

/* ---- text output -------------------------------------------------------- */

static void print_diff(const char *label, const drivemap_diff *d)
{
    if (d->cells == 0) {
        printf("  %-14s no grid point\n", label);
        return;
    }
    printf("  %-14s mean %5.2f  std %5.2f  max %5.2f points over %d grid points\n", label,
           100.0 * d->mean_abs_diff, 100.0 * d->std_abs_diff, 100.0 * d->max_abs_diff, d->cells);
}

/* A text rendering: efficiency in % per grid point, highest torque first;
 * suffix ' ' estimated, '~' interpolated, '.' border. */
static void print_grid(const char *title, const drivemap_grid *g)
{
    printf("%s (efficiency %%; ' ' estimated, '~' interpolated, '.' border)\n", title);
    printf("%8s", "Nm\\rpm");
    for (int j = 0; j < g->n_speed; j++)
        printf(" %4.0f", g->speed_rpm[j]);
    printf("\n");
    for (int i = g->n_torque - 1; i >= 0; i--) {
        printf("%8.1f", g->torque_nm[i]);
        for (int j = 0; j < g->n_speed; j++) {
            int c = i * EFFMAP_MAX_AXIS + j;
            char mark = g->source[c] == DRIVEMAP_INTERPOLATED ? '~'
                        : g->source[c] == DRIVEMAP_BORDER     ? '.'
                                                              : ' ';
            double e = 100.0 * g->eff[c];
            printf(" %3.0f%c", e > 99.0 ? 99.0 : e, mark);
        }
        printf("\n");
    }
}

static void print_coverage(const char *what, const drivemap_grid *g, const drivemap_options *o)
{
    printf("%-15s %d x %d grid points (0..%g Nm by %g, 0..%g rpm by %g)\n", what, g->n_torque,
           g->n_speed, g->torque_nm[g->n_torque - 1], o->torque_step_nm,
           g->speed_rpm[g->n_speed - 1], o->speed_step_rpm);
    printf("%-15s %d estimated (%d with >= %d samples), %d interpolated, %d border; "
           "%zu samples, %zu outliers removed",
           "", g->n_estimated, g->n_well_covered, o->well_covered_samples, g->n_interpolated,
           g->n_border, g->n_points, g->n_outliers);
    if (g->n_rejected)
        printf(", %d implausible grid points", g->n_rejected);
    printf("\n");
}

static void print_validation(const char *label, const drivemap_validation *v)
{
    if (v->trips == 0) {
        printf("  %-14s no trip with measured power\n", label);
        return;
    }
    printf("  %-14s current error %5.2f %%, energy error %+6.2f %% (mean |trip| %.2f %%), "
           "%zu trips\n",
           label, v->current_error_pct, v->energy_error_pct, v->mean_abs_trip_energy_error_pct,
           v->trips);
}

static void print_text(const drivemap_result *r)
{
    const drivemap_counts *c = &r->counts;
    printf("trips           %zu fitting (%zu without measured power), %zu held out\n", c->trips,
           c->trips_without_power, r->n_holdout);
    printf("seconds         %zu: traction %zu, braking %zu; used %zu traction, %zu regeneration\n",
           c->seconds, c->traction, c->regen, c->used_traction, c->used_regen);
    printf("left out        %zu near rest, %zu regen-limited, %zu transient, %zu low power, "
           "%zu implausible, %zu out of range\n",
           c->near_rest, c->regen_limited, c->transient, c->low_power, c->implausible,
           c->out_of_range);
    print_coverage("traction map", &r->traction, &r->options);
    printf("vs current maps (%s), |difference| in efficiency points (zero row/column excluded):\n",
           r->reference_is_drive_map ? "drive_map" : "motor_map x inverter_map");
    print_diff("all", &r->comparison.all);
    print_diff("well covered", &r->comparison.well_covered);
    print_diff("sparse", &r->comparison.sparse);
    print_diff("filled", &r->comparison.filled);
    printf("validation (paper 001 4.1):\n");
    if (r->n_holdout) {
        print_validation("held out", &r->validation);
        print_validation("  current maps", &r->validation_current);
    } else {
        printf("  %-14s no held-out trip (--holdout)\n", "held out");
    }
    print_validation("fitting trips", &r->fit_validation);
    if (r->has_regen) {
        print_coverage("regen map", &r->regen, &r->options);
        printf("regen vs the current maps' regeneration (model.md 3.8):\n");
        print_diff("all", &r->regen_comparison.all);
        print_diff("well covered", &r->regen_comparison.well_covered);
    } else if (r->options.regen) {
        printf("regen map       not enough braking samples within the regeneration limit\n");
    }
    printf("note            motor and inverter together: battery-side data cannot separate them\n");
    print_grid("\ntraction map", &r->traction);
    if (r->has_regen)
        print_grid("\nregen map", &r->regen);
}

/* Write the profile with the estimated drive map to path. */
static int write_profile(const char *path, const vehicle *veh, const drivemap_result *r)
{
    vehicle *nv = malloc(sizeof *nv);
    cJSON *o = NULL;
    char *text = NULL;
    int rc = 1;
    tw_error err;
    tw_error_clear(&err);
    if (!nv)
        goto out_free;
    if (drivemap_apply(veh, r, nv, &err) != TW_OK) {
        fprintf(stderr, "tripwatt drive-map: %s\n", err.message);
        goto out_free;
    }
    if (vehicle_to_json(nv, &o) != TW_OK || !(text = cJSON_Print(o)))
        goto out_free;
    FILE *f = fopen(path, "wb");
    if (!f) {
        fprintf(stderr, "%s: cannot write: %s\n", path, strerror(errno));
        goto out_free;
    }
    int bad = fputs(text, f) < 0 || fputc('\n', f) == EOF;
    bad |= fclose(f) != 0;
    if (bad) {
        fprintf(stderr, "%s: write error\n", path);
        goto out_free;
    }
    rc = 0;
out_free:
    cJSON_free(text);
    cJSON_Delete(o);
    free(nv);
    return rc;
}

/* ---- the command -------------------------------------------------------- */

static int cmd_estimate(int argc, char **argv)
{
    dm_args a;
    int rc = parse_args(argc, argv, &a);
    if (rc)
        return rc;
    const size_t n = a.n_fit + a.n_holdout;
    vehicle *veh = malloc(sizeof *veh);
    pipeline_result *res = calloc(n, sizeof *res);
    drivemap_trip *trips = calloc(n, sizeof *trips);
    drivemap_result *r = NULL;
    rc = 1;
    if (!veh || !res || !trips)
        goto out_free;
    for (size_t t = 0; t < n; t++)
        pipeline_result_init(&res[t]);
    rc = cli_load_vehicle(a.vehicle_file, veh);
    if (rc)
        goto out_free;
    for (size_t t = 0; t < n; t++) {
        trip_raw raw;
        trip_meta meta = {.payload_kg = NAN};
        trip_raw_init(&raw);
        rc = cli_load_trip(a.files[t], &raw, &meta);
        if (!rc) {
            double payload = !isnan(a.payload_kg) ? a.payload_kg : meta.payload_kg;
            tw_error err;
            tw_error_clear(&err);
            trips[t].res = &res[t];
            trips[t].payload_kg = isnan(payload) ? veh->payload_kg : payload;
            if (pipeline_run(&raw, veh, trips[t].payload_kg, &res[t], &err) != TW_OK)
                rc = cli_bad_input(a.files[t], &err);
        }
        trip_raw_free(&raw);
        if (rc)
            goto out_free;
    }
    tw_error err;
    tw_error_clear(&err);
    tw_status st = drivemap_estimate(veh, trips, a.n_fit, trips + a.n_fit, a.n_holdout, &a.opt,
                                     &r, &err);
    if (st) {
        fprintf(stderr, "tripwatt drive-map: %s\n", err.message);
        rc = st == TW_ENOMEM || st == TW_EINTERNAL ? 1 : EXIT_BAD_INPUT;
        goto out_free;
    }
    if (a.json) {
        cJSON *o = NULL;
        if (drivemap_result_to_json(r, &o) != TW_OK) {
            rc = 1;
            goto out_free;
        }
        cli_print_json(o);
        cJSON_Delete(o);
    } else {
        print_text(r);
    }
    rc = a.apply_out ? write_profile(a.apply_out, veh, r) : 0;
    if (!rc && a.apply_out && !a.json)
        printf("\nwrote %s (the profile with drive_map, version %d)\n", a.apply_out,
               veh->version + 1);
    if (fflush(stdout) != 0)
        rc = 1;
out_free:
    drivemap_result_free(r);
    for (size_t t = 0; res && t < n; t++)
        pipeline_result_free(&res[t]);
    free(res);
    free(trips);
    free(veh);
    free(a.files);
    return rc;
}

int cmd_drive_map(int argc, char **argv)
{
    if (argc >= 2 && (strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0)) {
        usage(stdout);
        return 0;
    }
    if (argc < 2 || strcmp(argv[1], "estimate") != 0) {
        usage(stderr);
        return EXIT_BAD_INPUT;
    }
    for (int i = 2; i < argc; i++) /* against the daemon: the client command */
        if (strcmp(argv[i], "--server") == 0)
            return client_main(argc, argv);
    return cmd_estimate(argc, argv);
}
