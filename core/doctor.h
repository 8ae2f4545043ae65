/*
 * doctor.h - the model doctor: where simulation and measurement disagree,
 * which missing physical effect (model.md section 6) explains it, its value
 * with a 95 % interval, and the gap before and after (issue 5, docs/doctor.md).
 *
 * 1. Where: residual r = P_meas - P_sim binned by speed, acceleration, slope,
 *    power state and time in trip; bins whose mean is significant (t on the
 *    effective sample size of autocorrelated 1 Hz residuals) in plain words.
 * 2. Name: each effect's signature dP_sim/dtheta by finite differences
 *    through the full simulator; forward selection by least squares with
 *    HAC (Newey-West) t-statistics, BIC on the effective sample size,
 *    physical bounds, and improvement on held-out data; effects the data
 *    cannot tell apart are reported together as ambiguous, never named.
 * 3. Add: the named effects and values (report "profile_effects") become a
 *    new profile version (the daemon's apply; the CLI's --apply-out).
 * 4. Show: metrics before and after on fitting and held-out trips, and the
 *    residual bins after; a joint Gauss-Newton refit of the named effects.
 *
 * Pure (no I/O, no globals); allocates per call; thread-safe.
 */
#ifndef TW_DOCTOR_H
#define TW_DOCTOR_H

#include <cjson/cJSON.h>
#include <stddef.h>

#include "status.h"
#include "tripio.h"
#include "vehicle.h"

/* One trip for the doctor. raw is borrowed; it must carry measured power. */
typedef struct doctor_trip {
    const char *id;       /* label in the report (file name, trip id) */
    const trip_raw *raw;
    double payload_kg;    /* NaN = the vehicle's default */
    int holdout;          /* 1: held out (never fitted) */
} doctor_trip;

/* Which pre-processing the selection runs on. */
typedef enum doctor_preprocess {
    /* default: speed smoothing off when speed comes from motor rpm, distance
     * and elevation differences smoothed with one sigma (the profile's
     * distance sigma): removes the two known biases of model.md section 4 */
    DOCTOR_PP_DIAGNOSTIC = 0,
    DOCTOR_PP_PROFILE = 1 /* the profile's own settings */
} doctor_preprocess;

typedef struct doctor_options {
    int max_effects;        /* most effects to add (4) */
    double t_min;           /* |t| (HAC) an effect needs (5) */
    double min_gain;        /* relative RSS reduction an effect needs (0.002) */
    double lr_distinct;     /* n_eff ln(RSS_alt / RSS_best) above which the best
                               candidate is told apart from an alternative (25) */
    int hac_lags_s;         /* Newey-West lags (30 s) */
    int refit_iterations;   /* Gauss-Newton iterations of the joint refit (4) */
    doctor_preprocess preprocess;
} doctor_options;

void doctor_options_default(doctor_options *o);

/* Run the workflow on n trips (at least one not held out, each with measured
 * power). Held-out trips are given (holdout = 1) or, when none is, chosen
 * automatically: leave-one-trip-out over two or more trips, or three
 * contiguous blocks of a single trip. OUT *report: the discrepancy report of
 * interfaces.md (caller owns: cJSON_Delete). OUT *calibrated (may be NULL):
 * veh with the named effects set. */
tw_status doctor_run(const vehicle *veh, const doctor_trip *trips, size_t n,
                     const doctor_options *opt, cJSON **report, vehicle *calibrated,
                     tw_error *err);

/* Apply a report's "profile_effects" to *veh (in place): the named effects
 * with their fitted values. TW_ENODATA when the report names nothing. */
tw_status doctor_apply(vehicle *veh, const cJSON *report, tw_error *err);

/* Print a readable report into buf via the sink (no I/O here). */
tw_status doctor_format_text(const cJSON *report, int (*sink)(void *, const char *, size_t),
                             void *ctx);

#endif /* TW_DOCTOR_H */
