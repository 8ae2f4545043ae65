/*
 * store_trips.h - trips: metadata, the raw upload kept verbatim, listing with
 * cursor paging, deletion, and the fleet summary.
 */
#ifndef TW_STORE_TRIPS_H
#define TW_STORE_TRIPS_H

#include <stddef.h>
#include <stdint.h>

#include "status.h"
#include "store.h"
#include "vehicle.h"

#define STORE_LABEL_MAX 256
#define STORE_CTYPE_MAX 64
#define STORE_STATUS_MAX 16
#define STORE_SHA256_HEX 65 /* 64 hex digits + NUL */

/* A new trip as the upload handler has it. Every pointer is borrowed. */
typedef struct store_trip_new {
    const char *vehicle_id;
    double payload_kg;        /* kg, NaN = the vehicle's default */
    const char *label;        /* "" when none */
    const char *content_type; /* "text/csv" | "application/json" */
    const void *raw;          /* the upload, verbatim */
    size_t raw_len;           /* bytes */
    const char *sha256_hex;   /* of raw */
    size_t samples;
    int has_t0;               /* 1: t0_epoch_s is the first sample's epoch */
    double t0_epoch_s;
    double now_s;             /* upload time, epoch s */
} store_trip_new;

/* Store trip + raw bytes + a queued `simulate` job in one transaction. When
 * the same bytes were stored before for the same vehicle, nothing is written
 * and *duplicate is 1 with the existing trip and its latest job.
 * TW_ENOENT when the vehicle does not exist. OUT *trip_id, *job_id,
 * *duplicate. */
tw_status store_trip_insert(store *s, const store_trip_new *t, int64_t *trip_id, int64_t *job_id,
                            int *duplicate, tw_error *err);

/* A stored trip with its results. Heap text members are owned by the struct
 * (store_trip_cleanup): warnings_json (never NULL after a get) and
 * metrics_json (NULL until simulated). */
typedef struct store_trip {
    int64_t id;
    char vehicle_id[VEHICLE_ID_MAX];
    int vehicle_version;      /* 0 until simulated */
    double payload_kg;        /* kg, NaN = vehicle default */
    char label[STORE_LABEL_MAX];
    char status[STORE_STATUS_MAX]; /* queued | processing | simulated | failed */
    char content_type[STORE_CTYPE_MAX];
    char sha256_hex[STORE_SHA256_HEX];
    char fleet[64];
    double created_at_s;      /* epoch s */
    double started_at_s;      /* epoch s: first sample, else upload time */
    int has_t0;
    double t0_epoch_s;
    int64_t samples;
    int64_t raw_bytes;
    int64_t job_id;           /* latest job, 0 if none */
    char job_status[STORE_STATUS_MAX];
    /* headline metrics, NaN until simulated / without a measurement */
    double distance_km, duration_s, sim_wh_per_km, meas_wh_per_km, error_pct;
    char *warnings_json;
    char *metrics_json;
} store_trip;

void store_trip_init(store_trip *t);
void store_trip_cleanup(store_trip *t); /* NULL no-op; reusable after */

/* Trip id with its results. OUT *out; TW_ENOENT when missing. */
tw_status store_trip_get(store *s, int64_t id, store_trip *out, tw_error *err);

/* The raw upload (OUT *data: malloc'd, caller frees; *len bytes) and its
 * content type (OUT ctype, STORE_CTYPE_MAX bytes). TW_ENOENT when missing. */
tw_status store_trip_raw(store *s, int64_t id, void **data, size_t *len, char *ctype,
                         tw_error *err);

/* Filters of a listing; NaN / "" / 0 mean "any". */
typedef struct store_trip_filter {
    const char *vehicle_id;  /* NULL or "" = any */
    double since_s, until_s; /* epoch s on started_at: since <= t < until */
    int64_t cursor;          /* list ids below this (0 = from the newest) */
    int limit;               /* 1..1000 */
} store_trip_filter;

/* Trips newest first; fn is called per trip (borrowed row; the metrics_json
 * member is NULL in listings). *next_cursor (OUT) is 0 at the end, else the
 * cursor for the next page. */
typedef int (*store_trip_fn)(void *ctx, const store_trip *t);
tw_status store_trip_list(store *s, const store_trip_filter *f, store_trip_fn fn, void *ctx,
                          int64_t *next_cursor, tw_error *err);

/* Delete trip id and everything it owns (raw, series, metrics; its jobs keep
 * their history with no trip). TW_ENOENT when missing. */
tw_status store_trip_delete(store *s, int64_t id, tw_error *err);

/* Queue a `simulate` job for trip id (re-simulation with the vehicle's
 * current profile version) and mark the trip queued, in one transaction.
 * OUT *job_id. TW_ENOENT when the trip is missing. */
tw_status store_trip_resimulate(store *s, int64_t id, double now_s, int64_t *job_id,
                                tw_error *err);

/* Number of stored trips. OUT *n. */
tw_status store_trip_count(store *s, int64_t *n, tw_error *err);

/* One group of the fleet summary. key is the vehicle id or the day
 * (YYYY-MM-DD, UTC); Wh/km are energy-weighted over the group's simulated
 * trips (NaN when the group has no measurement). */
typedef struct store_fleet_group {
    char key[VEHICLE_ID_MAX];
    int64_t trips;            /* trips in the group */
    int64_t simulated;        /* of which simulated */
    double distance_km;
    double duration_s;
    double sim_wh, meas_wh;   /* Wh; meas over trips with a measurement */
    double sim_wh_per_km, meas_wh_per_km;
    double error_pct;         /* (sim - meas) / meas x 100 over measured trips */
} store_fleet_group;

typedef enum store_fleet_by { STORE_FLEET_BY_VEHICLE = 0, STORE_FLEET_BY_DAY = 1 } store_fleet_by;

typedef int (*store_fleet_fn)(void *ctx, const store_fleet_group *g);
/* Groups of the trips whose started_at is in [since_s, until_s) (NaN = open). */
tw_status store_fleet_summary(store *s, double since_s, double until_s, store_fleet_by by,
                              store_fleet_fn fn, void *ctx, tw_error *err);

#endif /* TW_STORE_TRIPS_H */
