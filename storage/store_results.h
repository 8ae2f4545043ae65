/*
 * store_results.h - what a simulation produces: the 1 Hz series (the columns
 * of PIPELINE_SERIES_MAP as per-trip float64 blobs) and the metrics (JSON and
 * headline columns), saved together with the job's completion.
 */
#ifndef TW_STORE_RESULTS_H
#define TW_STORE_RESULTS_H

#include <stddef.h>
#include <stdint.h>

#include "pipeline.h"
#include "status.h"
#include "store.h"

/* Results of one simulate job. Borrowed by store_results_save. */
typedef struct store_results {
    int64_t trip_id;
    int64_t job_id;
    int vehicle_version;        /* profile version simulated */
    const pipeline_result *res; /* series and metrics */
    const char *metrics_json;   /* metrics_to_json text */
    const char *warnings_json;  /* pipeline_warnings_json text */
    const char *result_json;    /* the job's result */
    double now_s;
} store_results;

/* Replace the trip's series and metrics, mark it simulated, and mark the job
 * succeeded, in one transaction. TW_ENOENT when the trip is gone. */
tw_status store_results_save(store *s, const store_results *r, tw_error *err);

/* A trip's series read back: col[k] holds n values of PIPELINE_SERIES_MAP
 * column k (NaN = no value). Owned by the struct: store_series_free. */
typedef struct store_series {
    size_t n;
    double dt_s;
    double *col[PIPELINE_SERIES_COUNT];
} store_series;

void store_series_init(store_series *sr);
void store_series_free(store_series *sr); /* NULL no-op */

/* Series of trip id. OUT *out; TW_ENOENT when the trip has none (yet). */
tw_status store_series_get(store *s, int64_t trip_id, store_series *out, tw_error *err);

#endif /* TW_STORE_RESULTS_H */
