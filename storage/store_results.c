/* store_results.c - series blobs and metrics, saved with the job's completion. */
#include "store_results.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "store_internal.h"

void store_series_init(store_series *sr)
{
    memset(sr, 0, sizeof *sr);
}

void store_series_free(store_series *sr)
{
    if (!sr)
        return;
    free(sr->col[0]); /* one allocation holds every column */
    store_series_init(sr);
}

/* Write the series of r->res as one row of blobs (inside a transaction). The
 * columns are laid out in one malloc'd buffer of PIPELINE_SERIES_COUNT x n
 * doubles, host byte order (little-endian on the supported platforms). */
static tw_status store_series_put(store *s, const store_results *r, tw_error *err)
{
    const pipeline_result *res = r->res;
    size_t n = res->ch.n;
    sqlite3_stmt *st = NULL;
    double *buf = malloc((n ? n : 1) * PIPELINE_SERIES_COUNT * sizeof *buf);
    tw_status ret;
    if (!buf)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (series of %zu samples)", n);
    for (int k = 0; k < PIPELINE_SERIES_COUNT; k++)
        for (size_t i = 0; i < n; i++)
            buf[(size_t)k * n + i] = pipeline_series_value(res, k, i);
    if ((ret = store_stmt(s, STORE_SQL_SERIES_UPSERT, &st, err)) != TW_OK)
        goto out_free;
    int rc = sqlite3_bind_int64(st, 1, r->trip_id);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_int64(st, 2, (sqlite3_int64)n);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 3, res->ch.dt_s > 0 ? res->ch.dt_s : 1.0);
    for (int k = 0; rc == SQLITE_OK && k < PIPELINE_SERIES_COUNT; k++)
        rc = sqlite3_bind_blob64(st, 4 + k, buf + (size_t)k * n, (sqlite3_uint64)(n * sizeof *buf),
                                 SQLITE_STATIC);
    ret = store_exec_bound(s, st, rc, "bind series", "write series", err);
out_free:
    free(buf);
    return ret;
}

static tw_status store_metrics_put(store *s, const store_results *r, tw_error *err)
{
    const trip_metrics *m = &r->res->metrics;
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_METRICS_UPSERT, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_int64(st, 1, r->trip_id);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_int(st, 2, r->vehicle_version);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 3, isfinite(m->distance_km) ? m->distance_km : 0);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 4, isfinite(m->duration_s) ? m->duration_s : 0);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 5, m->avg_speed_kmh);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 6, m->sim_wh);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 7, m->sim_wh_per_km);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 8, m->has_measured ? m->meas_wh : NAN);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 9, m->has_measured ? m->meas_wh_per_km : NAN);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 10, m->has_measured ? m->error_pct : NAN);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 11, m->has_measured ? m->rmse_w : NAN);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 12, r->metrics_json, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 13, r->now_s);
    return store_exec_bound(s, st, rc, "bind metrics", "write metrics", err);
}

static tw_status store_results_trip(store *s, const store_results *r, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_TRIP_SIMULATED, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_int64(st, 1, r->trip_id);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_int(st, 2, r->vehicle_version);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 3, r->warnings_json ? r->warnings_json : "[]", -1,
                               SQLITE_STATIC);
    if ((ret = store_exec_bound(s, st, rc, "bind trip", "mark trip simulated", err)) != TW_OK)
        return ret;
    if (sqlite3_changes(store_db(s)) == 0)
        return tw_error_set(err, TW_ENOENT, 0, NULL, "trip %lld was deleted",
                            (long long)r->trip_id);
    return TW_OK;
}

tw_status store_results_save(store *s, const store_results *r, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_results_trip(s, r, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_series_put(s, r, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_metrics_put(s, r, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_stmt(s, STORE_SQL_JOB_SUCCEED, &st, err)) != TW_OK)
        goto out_rollback;
    int rc = sqlite3_bind_int64(st, 1, r->job_id);
    if (rc == SQLITE_OK)
        rc = store_bind_text(st, 2, r->result_json, 0);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 3, r->now_s);
    if ((ret = store_exec_bound(s, st, rc, "bind job result", "complete job", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

tw_status store_series_get(store *s, int64_t trip_id, store_series *out, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    store_series_init(out);
    tw_status ret =
        store_row_by_id(s, STORE_SQL_SERIES_GET, trip_id, "trip", "read series", &st, err);
    if (ret == TW_ENOENT) /* the trip may exist: say what is missing */
        return tw_error_set(err, TW_ENOENT, 0, NULL, "trip %lld has no series (not simulated yet)",
                            (long long)trip_id);
    if (ret != TW_OK)
        return ret;
    sqlite3_int64 n = sqlite3_column_int64(st, 0);
    if (n < 0 || (sqlite3_uint64)n > SIZE_MAX / (PIPELINE_SERIES_COUNT * sizeof(double))) {
        ret = tw_error_set(err, TW_EDB, 0, NULL, "trip %lld: corrupt series length",
                           (long long)trip_id);
        goto out_reset;
    }
    double *buf = malloc(((size_t)n ? (size_t)n : 1) * PIPELINE_SERIES_COUNT * sizeof *buf);
    if (!buf) {
        ret = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (series)");
        goto out_reset;
    }
    out->n = (size_t)n;
    out->dt_s = sqlite3_column_double(st, 1);
    for (int k = 0; k < PIPELINE_SERIES_COUNT; k++) {
        const void *b = sqlite3_column_blob(st, 2 + k);
        size_t bytes = (size_t)sqlite3_column_bytes(st, 2 + k);
        out->col[k] = buf + (size_t)k * (size_t)n;
        if (bytes != (size_t)n * sizeof(double)) {
            free(buf);
            store_series_init(out);
            ret = tw_error_set(err, TW_EDB, 0, NULL, "trip %lld: corrupt series column %d",
                               (long long)trip_id, k);
            goto out_reset;
        }
        if (bytes)
            memcpy(out->col[k], b, bytes);
    }
out_reset:
    store_stmt_done(st);
    return ret;
}
