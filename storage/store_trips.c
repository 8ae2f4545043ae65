/* store_trips.c - trips, their raw uploads, listings, the fleet summary. */
#include "store_trips.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "store_internal.h"
#include "store_jobs.h"

void store_trip_init(store_trip *t)
{
    memset(t, 0, sizeof *t);
}

void store_trip_cleanup(store_trip *t)
{
    if (!t)
        return;
    free(t->warnings_json);
    free(t->metrics_json);
    store_trip_init(t);
}

/* Insert the simulate job of trip_id inside the caller's transaction. */
static tw_status store_trip_job(store *s, int64_t trip_id, double now_s, int64_t *job_id,
                                tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_JOB_INSERT, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_text(st, 1, "simulate", -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 2, "{}", -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_int64(st, 3, trip_id);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 4, now_s);
    if ((ret = store_exec_bound(s, st, rc, "bind job", "insert job", err)) != TW_OK)
        return ret;
    *job_id = sqlite3_last_insert_rowid(store_db(s));
    return TW_OK;
}

/* Existing trip with the same bytes for the vehicle: OUT *found. */
static tw_status store_trip_find_sha(store *s, const char *vehicle_id, const char *sha,
                                     int64_t *trip_id, int64_t *job_id, int *found, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_TRIP_FIND_SHA, &st, err);
    if (ret != TW_OK)
        return ret;
    *found = 0;
    int rc = sqlite3_bind_text(st, 1, vehicle_id, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 2, sha, -1, SQLITE_STATIC);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "bind sha256", err);
        goto out_reset;
    }
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        *found = 1;
        *trip_id = sqlite3_column_int64(st, 0);
        *job_id = sqlite3_column_int64(st, 1);
    } else if (rc != SQLITE_DONE) {
        ret = store_fail(s, rc, "find duplicate", err);
    }
out_reset:
    store_stmt_done(st);
    return ret;
}

static tw_status store_trip_vehicle_exists(store *s, const char *id, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_VEH_CURRENT, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "bind vehicle", err);
        goto out_reset;
    }
    rc = sqlite3_step(st);
    if (rc == SQLITE_DONE)
        ret = tw_error_set(err, TW_ENOENT, 0, NULL, "no vehicle %s", id);
    else if (rc != SQLITE_ROW)
        ret = store_fail(s, rc, "read vehicle", err);
out_reset:
    store_stmt_done(st);
    return ret;
}

tw_status store_trip_insert(store *s, const store_trip_new *t, int64_t *trip_id, int64_t *job_id,
                            int *duplicate, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    int found = 0, rc;
    int64_t id = 0, jid = 0;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_trip_vehicle_exists(s, t->vehicle_id, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_trip_find_sha(s, t->vehicle_id, t->sha256_hex, &id, &jid, &found, err)) != TW_OK)
        goto out_rollback;
    if (found) {
        store_rollback(s);
        *trip_id = id;
        *job_id = jid;
        *duplicate = 1;
        return TW_OK;
    }
    if ((ret = store_stmt(s, STORE_SQL_TRIP_INSERT, &st, err)) != TW_OK)
        goto out_rollback;
    rc = sqlite3_bind_text(st, 1, t->vehicle_id, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 2, t->payload_kg);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 3, t->label ? t->label : "", -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 4, t->now_s);
    if (rc == SQLITE_OK)
        rc = t->has_t0 ? sqlite3_bind_double(st, 5, t->t0_epoch_s) : sqlite3_bind_null(st, 5);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 6, t->has_t0 ? t->t0_epoch_s : t->now_s);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 7, t->content_type, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_int64(st, 8, (sqlite3_int64)t->samples);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_int64(st, 9, (sqlite3_int64)t->raw_len);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 10, t->sha256_hex, -1, SQLITE_STATIC);
    if ((ret = store_exec_bound(s, st, rc, "bind trip", "insert trip", err)) != TW_OK)
        goto out_rollback;
    id = sqlite3_last_insert_rowid(store_db(s));

    if ((ret = store_stmt(s, STORE_SQL_TRIP_RAW_INSERT, &st, err)) != TW_OK)
        goto out_rollback;
    rc = sqlite3_bind_int64(st, 1, id);
    if (rc == SQLITE_OK) /* SQLITE_STATIC: the upload buffer outlives the step */
        rc = sqlite3_bind_blob64(st, 2, t->raw_len ? t->raw : "", (sqlite3_uint64)t->raw_len,
                                 SQLITE_STATIC);
    if ((ret = store_exec_bound(s, st, rc, "bind raw upload", "insert raw upload", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_trip_job(s, id, t->now_s, &jid, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    *trip_id = id;
    *job_id = jid;
    *duplicate = 0;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

/* Row of TRIP_GET / TRIP_LIST into *t (heap members malloc'd). */
static tw_status store_trip_read(sqlite3_stmt *st, store_trip *t, tw_error *err)
{
    tw_status ret;
    t->id = sqlite3_column_int64(st, 0);
    store_col_text(st, 1, t->vehicle_id, sizeof t->vehicle_id);
    t->vehicle_version = sqlite3_column_int(st, 2);
    t->payload_kg = store_col_double(st, 3);
    store_col_text(st, 4, t->label, sizeof t->label);
    store_col_text(st, 5, t->status, sizeof t->status);
    store_col_text(st, 6, t->content_type, sizeof t->content_type);
    store_col_text(st, 7, t->sha256_hex, sizeof t->sha256_hex);
    store_col_text(st, 8, t->fleet, sizeof t->fleet);
    t->created_at_s = sqlite3_column_double(st, 9);
    t->started_at_s = sqlite3_column_double(st, 10);
    t->t0_epoch_s = store_col_double(st, 11);
    t->has_t0 = !isnan(t->t0_epoch_s);
    t->samples = sqlite3_column_int64(st, 12);
    t->raw_bytes = sqlite3_column_int64(st, 13);
    if ((ret = store_col_strdup(st, 14, &t->warnings_json, err)) != TW_OK)
        return ret;
    t->distance_km = store_col_double(st, 15);
    t->duration_s = store_col_double(st, 16);
    t->sim_wh_per_km = store_col_double(st, 17);
    t->meas_wh_per_km = store_col_double(st, 18);
    t->error_pct = store_col_double(st, 19);
    t->job_id = sqlite3_column_int64(st, 20);
    store_col_text(st, 21, t->job_status, sizeof t->job_status);
    return store_col_strdup(st, 22, &t->metrics_json, err);
}

tw_status store_trip_get(store *s, int64_t id, store_trip *out, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    store_trip_init(out);
    tw_status ret = store_row_by_id(s, STORE_SQL_TRIP_GET, id, "trip", "read trip", &st, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_trip_read(st, out, err)) != TW_OK)
        store_trip_cleanup(out);
    store_stmt_done(st);
    return ret;
}

tw_status store_trip_raw(store *s, int64_t id, void **data, size_t *len, char *ctype,
                         tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret =
        store_row_by_id(s, STORE_SQL_TRIP_RAW_GET, id, "trip", "read raw upload", &st, err);
    if (ret != TW_OK)
        return ret;
    const void *b = sqlite3_column_blob(st, 0);
    size_t n = (size_t)sqlite3_column_bytes(st, 0);
    void *copy = malloc(n ? n : 1);
    if (!copy) {
        ret = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (raw upload)");
        goto out_reset;
    }
    if (n)
        memcpy(copy, b, n);
    store_col_text(st, 1, ctype, STORE_CTYPE_MAX);
    *data = copy;
    *len = n;
out_reset:
    store_stmt_done(st);
    return ret;
}

tw_status store_trip_list(store *s, const store_trip_filter *f, store_trip_fn fn, void *ctx,
                          int64_t *next_cursor, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    int limit = f->limit < 1 ? 1 : f->limit > 1000 ? 1000 : f->limit;
    int n = 0;
    int64_t last = 0;
    tw_status ret = store_stmt(s, STORE_SQL_TRIP_LIST, &st, err);
    if (ret != TW_OK)
        return ret;
    *next_cursor = 0;
    int rc = store_bind_text(st, 1, f->vehicle_id, 1);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 2, f->since_s);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 3, f->until_s);
    if (rc == SQLITE_OK)
        rc = f->cursor > 0 ? sqlite3_bind_int64(st, 4, f->cursor) : sqlite3_bind_null(st, 4);
    if (rc == SQLITE_OK) /* one more than asked: tells whether a next page exists */
        rc = sqlite3_bind_int(st, 5, limit + 1);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "bind trip filter", err);
        goto out_reset;
    }
    for (;;) {
        rc = sqlite3_step(st);
        if (rc == SQLITE_DONE)
            break;
        if (rc != SQLITE_ROW) {
            ret = store_fail(s, rc, "list trips", err);
            break;
        }
        if (n == limit) {
            *next_cursor = last;
            break;
        }
        store_trip t;
        store_trip_init(&t);
        if ((ret = store_trip_read(st, &t, err)) != TW_OK) {
            store_trip_cleanup(&t);
            break;
        }
        last = t.id;
        n++;
        int stop = fn(ctx, &t);
        store_trip_cleanup(&t);
        if (stop)
            break;
    }
out_reset:
    store_stmt_done(st);
    return ret;
}

/* 1 if trip id exists (inside the caller's transaction). */
static tw_status store_trip_exists(store *s, int64_t id, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_row_by_id(s, STORE_SQL_TRIP_EXISTS, id, "trip", "read trip", &st, err);
    if (ret == TW_OK)
        store_stmt_done(st);
    return ret;
}

tw_status store_trip_delete(store *s, int64_t id, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_trip_exists(s, id, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_stmt(s, STORE_SQL_TRIP_DELETE, &st, err)) != TW_OK)
        goto out_rollback;
    int rc = sqlite3_bind_int64(st, 1, id);
    if ((ret = store_exec_bound(s, st, rc, "bind trip", "delete trip", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

tw_status store_trip_set_status(store *s, int64_t trip_id, const char *status, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_TRIP_SET_STATUS, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_int64(st, 1, trip_id);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 2, status, -1, SQLITE_STATIC);
    return store_exec_bound(s, st, rc, "bind trip status", "set trip status", err);
}

tw_status store_trip_resimulate(store *s, int64_t id, double now_s, int64_t *job_id,
                                tw_error *err)
{
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_trip_exists(s, id, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_trip_job(s, id, now_s, job_id, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_trip_set_status(s, id, "queued", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

tw_status store_trip_count(store *s, int64_t *n, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_TRIP_COUNT, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_step(st);
    if (rc == SQLITE_ROW)
        *n = sqlite3_column_int64(st, 0);
    else
        ret = store_fail(s, rc, "count trips", err);
    store_stmt_done(st);
    return ret;
}

tw_status store_fleet_summary(store *s, double since_s, double until_s, store_fleet_by by,
                              store_fleet_fn fn, void *ctx, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, by == STORE_FLEET_BY_DAY ? STORE_SQL_FLEET_BY_DAY
                                                           : STORE_SQL_FLEET_BY_VEHICLE,
                               &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = store_bind_double_or_null(st, 1, since_s);
    if (rc == SQLITE_OK)
        rc = store_bind_double_or_null(st, 2, until_s);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "bind fleet filter", err);
        goto out_reset;
    }
    for (;;) {
        rc = sqlite3_step(st);
        if (rc == SQLITE_DONE)
            break;
        if (rc != SQLITE_ROW) {
            ret = store_fail(s, rc, "fleet summary", err);
            break;
        }
        store_fleet_group g;
        memset(&g, 0, sizeof g);
        store_col_text(st, 0, g.key, sizeof g.key);
        g.trips = sqlite3_column_int64(st, 1);
        g.simulated = sqlite3_column_int64(st, 2);
        g.distance_km = sqlite3_column_double(st, 3);
        g.duration_s = sqlite3_column_double(st, 4);
        g.sim_wh = sqlite3_column_double(st, 5);
        g.meas_wh = sqlite3_column_double(st, 6);
        double meas_km = sqlite3_column_double(st, 7);
        double sim_wh_measured = sqlite3_column_double(st, 8);
        int64_t n_meas = sqlite3_column_int64(st, 9);
        g.sim_wh_per_km = g.distance_km > 0 ? g.sim_wh / g.distance_km : NAN;
        g.meas_wh_per_km = n_meas > 0 && meas_km > 0 ? g.meas_wh / meas_km : NAN;
        g.error_pct = n_meas > 0 && g.meas_wh != 0
                          ? (sim_wh_measured - g.meas_wh) / g.meas_wh * 100.0
                          : NAN;
        if (n_meas == 0)
            g.meas_wh = NAN;
        if (fn(ctx, &g))
            break;
    }
out_reset:
    store_stmt_done(st);
    return ret;
}
