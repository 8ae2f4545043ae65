/*
 * synth.h - synthetic trips with known truth (and hidden effects).
 *
 * A deterministic generator (same options and seed, same bytes) of city and
 * highway rides: drive cycles with stops and smooth, jerk-limited
 * accelerations, rolling terrain, a GPS track, motor rpm, and battery voltage
 * and current produced by the simulator carrying any model.md section 6
 * effect at a chosen size, with optional current noise and GPS jitter.
 *
 * Truth is computed from exactly the values written (rounded as printed),
 * pre-processed with smoothing off, so that with smoothing off and no jitter
 * a simulation of the log reproduces the generator's power sample for sample.
 */
#ifndef TW_SYNTH_H
#define TW_SYNTH_H

#include <stdint.h>

#include "status.h"
#include "tripio.h"
#include "vehicle.h"

typedef enum synth_kind { SYNTH_CITY = 0, SYNTH_HIGHWAY = 1 } synth_kind;

typedef struct synth_options {
    synth_kind kind;
    double minutes;          /* ride length, 1 .. 1440 */
    uint64_t seed;
    double payload_kg;       /* kg, rider + cargo */
    vehicle_effects effects; /* hidden in the measured power (start at baseline) */
    double noise_a;          /* A, std of white noise on the current (0) */
    double gps_jitter_m;     /* m, std of jitter on each horizontal coordinate
                                (and 1.5x that on altitude) (0) */
    double start_epoch_s;    /* > 0: time column in Unix epoch seconds */
    double hilliness;        /* scale of terrain amplitude (1 = about
                                0.024 rad rms slope; 0 = flat) */
} synth_options;

/* Defaults: city, 30 min, seed 1, payload 85 kg, no effects, no noise,
 * relative time, hilliness 1. OUT *o. */
void synth_options_default(synth_options *o);

/* What the generator knows. */
typedef struct synth_truth {
    double duration_s;
    double distance_km;      /* from the speed trace, as metrics_compute does */
    double wh;               /* measured-power energy before noise */
    double wh_per_km;
    double base_wh_per_km;   /* the same trip with every effect at baseline */
    double avg_speed_kmh;
} synth_truth;

/* Generate a trip for veh (OUT *out: trip_raw_free it; OUT *truth, may be
 * NULL). The vehicle's own effects are ignored: the hidden ones come from
 * opt->effects. */
tw_status synth_generate(const vehicle *veh, const synth_options *opt, trip_raw *out,
                         synth_truth *truth, tw_error *err);

#endif /* TW_SYNTH_H */
