/*
 * drivemap.h - on-road electric-drive efficiency maps (paper 001, section
 * 2.3 and 4; docs/drivemap.md).
 *
 * From a vehicle's ordinary trip logs (speed, slope, battery voltage and
 * current) and its road-load model, estimate the efficiency of the electric
 * drive over the torque-speed plane:
 *   - motor speed from vehicle speed (eq. 11) and drive torque from the
 *     road-load model in traction (eq. 12): the pipeline's motor_rpm and
 *     motor_torque_nm (model.md section 3, forces and chain);
 *   - efficiency per 1 Hz sample (eq. 13): eta = T Omega / P_in with
 *     P_in = V I - P_aux, the battery power the drive takes once the
 *     profile's auxiliary load (and any calibrated battery-side effect:
 *     aux_power_delta_w, dc_resistance_ohm) is removed;
 *   - the five steps: quantise onto the grid, average per grid point,
 *     remove outliers, fill gaps by linear interpolation, complete the
 *     borders with the nearest values.
 * Beyond the paper: the regeneration quadrant as a second map, a combined
 * drive map a profile can use in place of its motor and inverter maps
 * (vehicle.has_drive_map), comparison of two maps (eq. 17, Table 3) split by
 * coverage, and validation on held-out trips (section 4.1).
 *
 * Battery-side data see the motor and the inverter as one: the estimate is
 * their product eta_m x eta_inv, and nothing here can separate them.
 *
 * Pure: no I/O, no globals, no clock. Functions allocate their scratch per
 * call (never per sample) and are thread-safe on distinct outputs.
 */
#ifndef TW_DRIVEMAP_H
#define TW_DRIVEMAP_H

#include <cjson/cJSON.h>
#include <stddef.h>

#include "effmap.h"
#include "pipeline.h"
#include "status.h"
#include "vehicle.h"

#define DRIVEMAP_MAX_CELLS (EFFMAP_MAX_AXIS * EFFMAP_MAX_AXIS)
#define DRIVEMAP_ETA_MIN 0.05          /* a grid point's value must be in (0.05, 1] */
#define DRIVEMAP_SAMPLE_ETA_MAX 1.5    /* a sample's eta must be in (0, 1.5]: noise on the
                                          current lifts single samples above 1 */
#define DRIVEMAP_REST_MPS 0.5          /* m/s, below: the vehicle is at rest */
#define DRIVEMAP_MAD_SCALE 1.4826      /* MAD -> std of a normal distribution */
#define DRIVEMAP_MAD_FLOOR 0.005       /* eta, smallest robust spread used by step 3 */
#define DRIVEMAP_MAX_TRIPS 100000      /* trips per estimate */

/* How a cell's samples become its value (step 2). */
typedef enum drivemap_estimator {
    DRIVEMAP_RATIO = 0, /* sum(P_out) / sum(P_in) of the kept samples: the
                           power-weighted mean of eta (default; unbiased by
                           noise on the current, which a mean of ratios is not) */
    DRIVEMAP_MEAN = 1   /* arithmetic mean of the samples' eta (paper 001 as written) */
} drivemap_estimator;

typedef struct drivemap_options {
    double torque_step_nm;     /* Nm, grid step (5) */
    double speed_step_rpm;     /* rpm, grid step (250) */
    double torque_max_nm;      /* Nm, last grid torque; 0 = the data's max rounded up
                                  to a step; samples above are left out */
    double speed_max_rpm;      /* rpm, last grid speed; 0 = from the data (as torque) */
    int min_samples;           /* kept samples for a grid point to count as estimated (5) */
    int well_covered_samples;  /* kept samples for "well covered" in comparisons (20) */
    double outlier_k;          /* step 3: keep |eta - median| <= k * 1.4826 MAD (3) */
    double max_accel_mps2;     /* m/s^2, |a| above: transient, left out (0 = keep all) */
    double settle_s;           /* s, samples this close after a rest (v < 0.5 m/s, or a
                                  segment start) are left out (5; 0 = keep all) */
    double min_power_w;        /* W, |T Omega| below: left out (50) */
    drivemap_estimator estimator; /* step 2 (DRIVEMAP_RATIO) */
    int centroid_correction;   /* 1: step 2 refers each cell's value to its grid point
                                  by a local linear fit in (torque, speed) (1) */
    int regen;                 /* 1: also estimate the regeneration quadrant (1) */
} drivemap_options;

/* Defaults above (OUT *o). */
void drivemap_options_default(drivemap_options *o);
/* Check ranges: steps > 0, maxima >= 0, 1 <= min_samples <= well_covered,
 * outlier_k > 0, max_accel >= 0, min_power >= 0. */
tw_status drivemap_options_validate(const drivemap_options *o, tw_error *err);

/* One operating point: torque magnitude, speed, and the two powers whose
 * ratio is the efficiency. Traction: p_out = T Omega (shaft), p_in = V I -
 * P_aux (battery side). Regeneration: p_out = -(V I - P_aux) (battery side),
 * p_in = -T Omega (shaft). Both powers > 0; eta = p_out / p_in. */
typedef struct drivemap_point {
    double torque_nm; /* Nm, |T| >= 0 */
    double speed_rpm; /* rpm, >= 0 */
    double p_out_w;   /* W */
    double p_in_w;    /* W */
} drivemap_point;

/* Where a grid point's value comes from. */
typedef enum drivemap_source {
    DRIVEMAP_UNDEFINED = 0,    /* only before step 5 */
    DRIVEMAP_ESTIMATED = 1,    /* >= min_samples kept samples */
    DRIVEMAP_INTERPOLATED = 2, /* step 4 */
    DRIVEMAP_BORDER = 3        /* step 5 */
} drivemap_source;

/* One estimated map with its statistics. Grid point (i, j) is at torque
 * torque_nm[i], speed speed_rpm[j], index i * EFFMAP_MAX_AXIS + j (as in
 * effmap). Plain data (about 170 KB): heap-allocate, copy with `=`. */
typedef struct drivemap_grid {
    int n_torque, n_speed;              /* grid points per axis, 2..64 */
    double torque_nm[EFFMAP_MAX_AXIS];  /* Nm, 0, step, 2 step, ... */
    double speed_rpm[EFFMAP_MAX_AXIS];  /* rpm, 0, step, ... */
    double eff[DRIVEMAP_MAX_CELLS];     /* final value (after steps 4-5) */
    double cell_eta[DRIVEMAP_MAX_CELLS];/* step 2 value of cells with kept samples, else NaN */
    double mean_eta[DRIVEMAP_MAX_CELLS];/* arithmetic mean eta of the kept samples, else NaN */
    double std_eta[DRIVEMAP_MAX_CELLS]; /* sample std of kept eta (n - 1), NaN below 2 */
    int samples[DRIVEMAP_MAX_CELLS];    /* kept samples (after step 3) */
    int outliers[DRIVEMAP_MAX_CELLS];   /* samples step 3 removed */
    unsigned char source[DRIVEMAP_MAX_CELLS]; /* drivemap_source */
    int n_estimated, n_interpolated, n_border, n_well_covered; /* grid points */
    int n_rejected;                     /* grid points with min_samples whose value is
                                           outside (0.05, 1]: left to steps 4-5 */
    size_t n_points;                    /* samples given to steps 1-5 */
    size_t n_outliers;                  /* removed by step 3 */
} drivemap_grid;

/* ---- the five steps --------------------------------------------------- */

/* Step 1 for one value: the grid index round(x / step) (halves up), step > 0;
 * -1 for a negative x or NaN, INT_MAX beyond. */
int drivemap_quantize(double x, double step);

/* Step 3 rule on n values x (reordered in place): with n >= 3, keep the
 * values within median +- k * max(1.4826 MAD, DRIVEMAP_MAD_FLOOR); fewer than
 * 3 are all kept. The kept values end up first, in their original relative
 * order. Returns the number kept; OUT *median (NaN when n == 0). Allocates n
 * doubles of scratch (freed before return); without memory it keeps all and
 * *median is NaN. */
size_t drivemap_robust_keep(double *x, size_t n, double k, double *median);

/* Steps 1-5 on n points (borrowed; n may be 0 only with both maxima set).
 * The grid runs from 0 to torque_max_nm / speed_max_rpm, or to the largest
 * point rounded up to a step; at least 2 points per axis; more than 64 is
 * TW_ERANGE (use a larger step). OUT *g. TW_ENODATA when no grid point is
 * estimated (then *g holds the counts, and eff is all NaN). */
tw_status drivemap_build(const drivemap_point *pts, size_t n, const drivemap_options *o,
                         drivemap_grid *g, tw_error *err);

/* Steps 4 and 5 on g in place. Reads the grid points whose source is
 * DRIVEMAP_ESTIMATED (their eff); every other point is rewritten:
 *   4. along speed within each torque row, linear between the estimated
 *      points either side; then along torque within each speed column,
 *      linear between the points defined so far either side;
 *   5. each point still undefined takes the value of the nearest defined
 *      point in grid-index units (squared index distance; ties: lower torque,
 *      then lower speed - effmap's rule, so a completed border point equals
 *      what effmap_lookup returns there from the map with holes).
 * TW_ENODATA when no point is estimated. */
tw_status drivemap_fill(drivemap_grid *g, tw_error *err);

/* The final map of g as an effmap (OUT *m), e.g. for vehicle.drive_map. */
tw_status drivemap_grid_to_effmap(const drivemap_grid *g, effmap *m, tw_error *err);

/* ---- samples from trips (eq. 11-13) ------------------------------------ */

/* A trip as estimation and validation see it. */
typedef struct drivemap_trip {
    const pipeline_result *res; /* borrowed: pipeline_run of the trip with a vehicle of the
                                   same mechanics (the maps do not matter) */
    double payload_kg;          /* kg, the payload it ran with (NaN = the vehicle's default);
                                   validation re-simulates with it */
} drivemap_trip;

/* What happened to the seconds of the fitting trips. */
typedef struct drivemap_counts {
    size_t trips;               /* fitting trips */
    size_t trips_without_power; /* without a measured battery power: not used */
    size_t seconds;             /* 1 Hz samples of the trips with power */
    size_t traction;            /* F > 0 with the motor turning */
    size_t regen;               /* F < 0 with the motor turning */
    size_t regen_limited;       /* braking beyond the regen limit (mechanical brakes): left out */
    size_t near_rest;           /* within settle_s after a rest: left out */
    size_t transient;           /* |a| > max_accel_mps2: left out */
    size_t low_power;           /* |T Omega| < min_power_w: left out */
    size_t implausible;         /* eta outside (0.05, 1] or P_in of the wrong sign */
    size_t out_of_range;        /* beyond torque_max_nm / speed_max_rpm */
    size_t used_traction;       /* given to steps 1-5, traction map */
    size_t used_regen;          /* given to steps 1-5, regeneration map */
} drivemap_counts;

/* Drive-side input power of one sample (eq. 13 denominator): the battery
 * power p_meas_w with the simulator's battery-side terms undone (model.md 3.8
 * and section 6: - aux_power_delta_w, the dc_resistance_ohm term inverted at
 * voltage_v (<= 0: nominal), - aux_power_w). W. */
double drivemap_drive_input_w(const vehicle *veh, double p_meas_w, double voltage_v);

/* The samples of one trip (eq. 11-13 and the selection of docs/drivemap.md)
 * appended to traction[*n_traction ...] and regen[*n_regen ...] (OUT; each
 * needs room for trip->res->ch.n more points; regen may be NULL when
 * o->regen is 0), *counts updated (OUT, accumulating: zero it first). */
void drivemap_extract(const vehicle *veh, const drivemap_trip *trip, const drivemap_options *o,
                      drivemap_point *traction, size_t *n_traction, drivemap_point *regen,
                      size_t *n_regen, drivemap_counts *counts);

/* ---- comparison (eq. 17, Table 3) -------------------------------------- */

/* Statistics of |a - b| over a set of grid points (population std). */
typedef struct drivemap_diff {
    int cells;
    double mean_abs_diff; /* efficiency fraction; NaN when cells == 0 */
    double std_abs_diff;
    double max_abs_diff;
} drivemap_diff;

/* Grid points are compared where both values exist, excluding the zero-torque
 * row and the zero-speed column (eta = 0/0 there: any value is a
 * convention). Classes follow the estimate's kept samples n: well covered
 * n >= well_covered_samples, sparse min_samples <= n < well_covered, filled
 * n < min_samples (interpolated or border). */
typedef struct drivemap_comparison {
    drivemap_diff all, well_covered, sparse, filled;
    double signed_diff[DRIVEMAP_MAX_CELLS]; /* estimate - reference, NaN where not compared */
} drivemap_comparison;

/* Statistics of n absolute differences (OUT *d). */
void drivemap_diff_of(const double *abs_diff, size_t n, drivemap_diff *d);

/* est against reference values ref[i * EFFMAP_MAX_AXIS + j] at est's grid
 * points (NaN = no reference; ref may be c->signed_diff itself). OUT *c. */
void drivemap_compare_values(const drivemap_grid *est, const double *ref, const drivemap_options *o,
                             drivemap_comparison *c);

/* Drive efficiency the simulator gets from veh at (|torque|, rpm): traction
 * clamp(s_m eta_m) x clamp(s_inv eta_inv), or clamp(s_m drive_map) with a
 * drive map; regeneration (regen != 0) the battery-side share of shaft power
 * of model.md 3.8, (2 - 1/eta_m)(2 - 1/eta_inv) (eta_inv = 1 with a drive map). */
double drivemap_vehicle_eta(const vehicle *veh, double torque_nm, double speed_rpm, int regen);

/* est against the vehicle's current maps evaluated at est's grid points
 * (drivemap_vehicle_eta). OUT *c. */
void drivemap_compare_vehicle(const drivemap_grid *est, const vehicle *veh, int regen,
                              const drivemap_options *o, drivemap_comparison *c);

/* Two estimates on the same axes, over the grid points estimated in both
 * (classes by the smaller sample count). OUT *c. TW_EINVAL when the axes
 * differ. */
tw_status drivemap_compare_grids(const drivemap_grid *a, const drivemap_grid *b,
                                 const drivemap_options *o, drivemap_comparison *c,
                                 tw_error *err);

/* ---- validation (section 4.1) ------------------------------------------ */

typedef struct drivemap_validation {
    size_t trips;             /* trips with a measured power */
    size_t samples;
    double current_error_pct; /* 100 sum|I_sim - I_meas| / sum|I_meas| (I = P / V) */
    double energy_error_pct;  /* 100 (sum E_sim - sum E_meas) / sum E_meas, pooled */
    double mean_abs_trip_energy_error_pct; /* mean over trips of |E_sim / E_meas - 1| x 100 */
} drivemap_validation;

/* Per-trip figures of a validation. */
typedef struct drivemap_trip_check {
    double energy_error_pct;  /* (E_sim - E_meas) / E_meas x 100 */
    double current_error_pct;
    double meas_wh, sim_wh;
} drivemap_trip_check;

/* Simulate each trip (its 1 Hz channels and payload) with veh and compare
 * with the measured power. OUT *v; per_trip (n entries, may be NULL) OUT.
 * Trips without measured power are skipped (NaN in per_trip). */
tw_status drivemap_validate(const vehicle *veh, const drivemap_trip *trips, size_t n,
                            drivemap_validation *v, drivemap_trip_check *per_trip,
                            tw_error *err);

/* ---- the whole estimate ------------------------------------------------ */

typedef struct drivemap_result {
    drivemap_options options;
    drivemap_counts counts;
    drivemap_grid traction;          /* the map (and the drive map a profile can take) */
    int has_regen;                   /* 1: the regeneration quadrant has an estimated point */
    drivemap_grid regen;
    int reference_is_drive_map;      /* 1: the vehicle's current drive efficiency is its
                                        drive_map, 0: motor_map x inverter_map */
    drivemap_comparison comparison;  /* traction map vs the current maps */
    drivemap_comparison regen_comparison; /* when has_regen */
    size_t n_holdout;
    drivemap_validation validation;  /* held-out trips, estimated drive map */
    drivemap_validation validation_current; /* held-out trips, current maps */
    drivemap_validation fit_validation;     /* fitting trips, estimated drive map */
    drivemap_trip_check *holdout_checks;         /* n_holdout, estimated map */
    drivemap_trip_check *holdout_checks_current; /* n_holdout, current maps */
} drivemap_result;

/* Estimate from n_fit trips, compare with veh's current maps, validate on
 * n_holdout trips (may be 0, holdout then may be NULL). veh, fit and holdout
 * are borrowed; the fitting trips' results must come from pipeline_run with
 * veh's mechanics and pre-processing. OUT *out:
 * a new result, free with drivemap_result_free. TW_ENODATA when the trips
 * give no estimated traction grid point. */
tw_status drivemap_estimate(const vehicle *veh, const drivemap_trip *fit, size_t n_fit,
                            const drivemap_trip *holdout, size_t n_holdout,
                            const drivemap_options *o, drivemap_result **out, tw_error *err);

/* Free a result; NULL is a no-op. */
void drivemap_result_free(drivemap_result *r);

/* A copy of veh (OUT *out, caller-owned) carrying the estimated traction map
 * as its drive map, version + 1, motor_map_scale 1 (the estimate already is
 * the effective efficiency). The motor and inverter maps stay as they were
 * (unused while the drive map is present). */
tw_status drivemap_apply(const vehicle *veh, const drivemap_result *r, vehicle *out,
                         tw_error *err);

/* The same from a result's JSON (drivemap_result_to_json, e.g. a stored job
 * result): its "map" object is read as an effmap (torque_nm, speed_rpm,
 * efficiency; other keys ignored). result is borrowed; OUT *out. */
tw_status drivemap_apply_json(const vehicle *veh, const cJSON *result, vehicle *out,
                              tw_error *err);

/* The interfaces.md result shape {"map", "comparison", "validation"} plus
 * regen_map, regen_comparison, counts and options (docs/drivemap.md).
 * OUT *out, caller owns it (cJSON_Delete). */
tw_status drivemap_result_to_json(const drivemap_result *r, cJSON **out);

/* One grid as {"torque_nm", "speed_rpm", "efficiency", "samples", "std",
 * "source", "coverage"} (OUT *out, caller owns it). */
tw_status drivemap_grid_to_json(const drivemap_grid *g, cJSON **out);

#endif /* TW_DRIVEMAP_H */
