/*
 * preprocess.h - raw trip channels to 1 Hz channels (model.md section 4).
 *
 * Sort, drop duplicate timestamps, haversine distance, resampling to whole
 * seconds, speed source, Gaussian smoothing, slope with outlier rules, and the
 * measured battery power. Allocation happens here (once per trip, reusing the
 * capacity of a trip_channels across runs), never in the simulator.
 */
#ifndef TW_PREPROCESS_H
#define TW_PREPROCESS_H

#include <stddef.h>

#include "status.h"
#include "tripio.h"
#include "vehicle.h"

#define EARTH_RADIUS_M 6371008.8 /* mean Earth radius (model.md 4.2) */
#define SLOPE_MAX_RAD (19.0 * 3.14159265358979323846 / 180.0) /* 19 degrees */
#define SLOPE_MIN_DX_M 0.1 /* m per second below which theta = 0 */

/* Warnings a trip can carry: stable snake_case codes for the API. */
#define PREPROCESS_WARNING_MAP(XX)                                        \
    XX(NO_ELEVATION, "no_elevation", "no altitude column: flat road assumed") \
    XX(NO_MEASURED_POWER, "no_measured_power", "no battery voltage/current or power: measured fields are null") \
    XX(NO_VOLTAGE, "no_voltage", "no battery voltage: nominal voltage used") \
    XX(GAP_SPLIT, "gap_split", "gaps longer than max_gap_s split the trip") \
    XX(UNSORTED_TIME, "unsorted_time", "samples were not in time order and were sorted") \
    XX(DUPLICATE_TIME, "duplicate_time", "samples with a repeated timestamp were dropped") \
    XX(SLOPE_OUTLIERS, "slope_outliers", "slopes steeper than 19 degrees were set to 0") \
    XX(SPEED_FROM_GPS_SPEED, "speed_from_gps_speed", "no motor_rpm: speed from the speed_kmh column") \
    XX(SPEED_FROM_DISTANCE, "speed_from_distance", "no motor_rpm or speed_kmh: speed from GPS distance") \
    XX(NEGATIVE_SPEED, "negative_speed", "negative speeds were set to 0") \
    XX(DOWNSAMPLED, "downsampled", "the log was faster than 1 Hz and was averaged per second") \
    XX(UPSAMPLED, "upsampled", "the log was slower than 1 Hz and was interpolated")

typedef enum preprocess_warning {
#define PREPROCESS_WARNING_ENUM_(E, code, text) PP_WARN_##E,
    PREPROCESS_WARNING_MAP(PREPROCESS_WARNING_ENUM_)
#undef PREPROCESS_WARNING_ENUM_
    PP_WARN_COUNT
} preprocess_warning;

const char *preprocess_warning_code(preprocess_warning w); /* "no_elevation" */
const char *preprocess_warning_text(preprocess_warning w);

/* 1 Hz channels of one trip. Every array holds n values (voltage_v and
 * p_meas_w only when has_voltage / has_p_meas). Owned by the struct:
 * trip_channels_init / trip_channels_free; preprocess_run reuses capacity. */
typedef struct trip_channels {
    size_t n;
    size_t cap;
    double dt_s;              /* s, 1 */
    int time_absolute;        /* 1: t0_epoch_s is meaningful */
    double t0_epoch_s;        /* s, epoch of the first sample (absolute logs) */
    double *time_s;           /* s since the first sample */
    double *speed_mps;        /* m/s, smoothed */
    double *dist_m;           /* m, per-second distance, smoothed */
    double *elev_m;           /* m, resampled altitude (0 without altitude) */
    double *dh_m;             /* m, per-second elevation difference, smoothed */
    double *slope_rad;        /* rad */
    double *voltage_v;        /* V; valid only when has_voltage */
    double *p_meas_w;         /* W, V*I or bat_power_w; valid only when has_p_meas */
    int has_voltage;
    int has_p_meas;
    unsigned char *seg_start; /* 1 at the first sample of each segment */
    size_t n_segments;
    unsigned warnings;        /* bit (1u << preprocess_warning) */
    size_t n_slope_outliers;
    size_t n_dropped_duplicates;
} trip_channels;

void trip_channels_init(trip_channels *c);
void trip_channels_free(trip_channels *c); /* NULL is a no-op */

/* Optional elevation source for logs without altitude (e.g. DEM tiles). The
 * callback returns 0 and writes *alt_m on success. It is called during
 * preprocess_run only. */
typedef int (*preprocess_elevation_fn)(void *ctx, double lat_deg, double lon_deg, double *alt_m);

/* raw + the profile's geometry and preprocess settings -> *out (OUT, reused).
 * raw is not modified. Fails (TW_EPARSE) on non-finite times, TW_ENODATA
 * when fewer than 2 distinct timestamps or no speed source exists. */
tw_status preprocess_run(const trip_raw *raw, const vehicle *veh,
                         preprocess_elevation_fn elevation, void *elevation_ctx,
                         trip_channels *out, tw_error *err);

/* Great-circle distance between two points (degrees) in metres. */
double preprocess_haversine_m(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg);

/* Gaussian kernel of model.md 4.5: half-width h = ceil(3 sigma) (length
 * 6 sigma + 1 for whole sigma), normalised to sum 1. Writes 2h+1 weights to
 * w (capacity cap). Returns the length, or 0 when sigma <= 0 or cap is too
 * small. */
size_t preprocess_gaussian_kernel(double sigma, double *w, size_t cap);

/* Smooth x[0..n) into y (may not alias x) with a Gaussian of sigma samples;
 * at the ends the truncated kernel is renormalised. sigma <= 0 copies. */
void preprocess_smooth(const double *x, size_t n, double sigma, double *y);

#endif /* TW_PREPROCESS_H */
