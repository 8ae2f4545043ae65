/* store_jobs.c - the durable job queue. */
#include "store_jobs.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "store_internal.h"

static const char *const store_job_state_names[STORE_JOB_STATE_COUNT] = {
    "queued", "running", "succeeded", "failed"};

const char *store_job_state_name(store_job_state st)
{
    return (unsigned)st < STORE_JOB_STATE_COUNT ? store_job_state_names[st] : "unknown";
}

void store_job_init(store_job *j)
{
    memset(j, 0, sizeof *j);
    j->created_at_s = j->started_at_s = j->finished_at_s = NAN;
}

void store_job_cleanup(store_job *j)
{
    if (!j)
        return;
    free(j->params_json);
    free(j->result_json);
    free(j->error_json);
    store_job_init(j);
}

/* Row of JOB_GET / JOB_CLAIM (same columns) into *j. */
static tw_status store_job_read(sqlite3_stmt *st, store_job *j, tw_error *err)
{
    tw_status ret;
    j->id = sqlite3_column_int64(st, 0);
    store_col_text(st, 1, j->kind, sizeof j->kind);
    store_col_text(st, 2, j->status, sizeof j->status);
    j->progress = sqlite3_column_double(st, 3);
    j->trip_id = sqlite3_column_int64(st, 4);
    j->attempts = sqlite3_column_int(st, 5);
    j->created_at_s = store_col_double(st, 6);
    j->started_at_s = store_col_double(st, 7);
    j->finished_at_s = store_col_double(st, 8);
    if ((ret = store_col_strdup(st, 9, &j->params_json, err)) != TW_OK)
        return ret;
    if ((ret = store_col_strdup(st, 10, &j->result_json, err)) != TW_OK)
        return ret;
    return store_col_strdup(st, 11, &j->error_json, err);
}

tw_status store_job_enqueue(store *s, const char *kind, int64_t trip_id, const char *params_json,
                            double now_s, int64_t *job_id, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_JOB_INSERT, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_text(st, 1, kind, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 2, params_json ? params_json : "{}", -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = trip_id > 0 ? sqlite3_bind_int64(st, 3, trip_id) : sqlite3_bind_null(st, 3);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 4, now_s);
    if ((ret = store_exec_bound(s, st, rc, "bind job", "insert job", err)) != TW_OK)
        return ret;
    *job_id = sqlite3_last_insert_rowid(store_db(s));
    return TW_OK;
}

/* Set the status of trip_id (no-op for 0), inside the caller's transaction. */
static tw_status store_job_trip_status(store *s, int64_t trip_id, const char *status,
                                       tw_error *err)
{
    if (trip_id <= 0) /* a job without a trip */
        return TW_OK;
    return store_trip_set_status(s, trip_id, status, err);
}

tw_status store_job_claim(store *s, double now_s, store_job *out, int *claimed, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    store_job j;
    store_job_init(&j);
    *claimed = 0;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_stmt(s, STORE_SQL_JOB_CLAIM, &st, err)) != TW_OK)
        goto out_rollback;
    int rc = sqlite3_bind_double(st, 1, now_s);
    if (rc != SQLITE_OK) {
        store_stmt_done(st);
        ret = store_fail(s, rc, "bind claim", err);
        goto out_rollback;
    }
    rc = sqlite3_step(st);
    if (rc == SQLITE_DONE) {
        store_stmt_done(st);
        store_rollback(s);
        return TW_OK;
    }
    if (rc != SQLITE_ROW) {
        store_stmt_done(st);
        ret = store_fail(s, rc, "claim job", err);
        goto out_rollback;
    }
    ret = store_job_read(st, &j, err);
    /* step to the end so the UPDATE completes before the statement resets */
    while (ret == TW_OK && (rc = sqlite3_step(st)) == SQLITE_ROW)
        ;
    if (ret == TW_OK && rc != SQLITE_DONE)
        ret = store_fail(s, rc, "claim job", err);
    store_stmt_done(st);
    if (ret != TW_OK)
        goto out_rollback;
    if ((ret = store_job_trip_status(s, j.trip_id, "processing", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    *out = j;
    *claimed = 1;
    return TW_OK;
out_rollback:
    store_job_cleanup(&j);
    store_rollback(s);
    return ret;
}

tw_status store_job_progress(store *s, int64_t id, double progress, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_JOB_PROGRESS, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_int64(st, 1, id);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 2, progress < 0 ? 0 : progress > 1 ? 1 : progress);
    return store_exec_bound(s, st, rc, "bind progress", "job progress", err);
}

/* Run a job-update statement that RETURNING trip_id; OUT *trip_id (0 none).
 * bind_rc and bind_what as for store_exec_bound; st is reset either way. */
static tw_status store_job_update_returning(store *s, sqlite3_stmt *st, int bind_rc,
                                            const char *bind_what, int64_t *trip_id,
                                            const char *what, tw_error *err)
{
    tw_status ret = TW_OK;
    int rc;
    *trip_id = 0;
    if (bind_rc != SQLITE_OK) {
        store_stmt_done(st);
        return store_fail(s, bind_rc, bind_what, err);
    }
    while ((rc = sqlite3_step(st)) == SQLITE_ROW)
        *trip_id = sqlite3_column_int64(st, 0);
    if (rc != SQLITE_DONE)
        ret = store_fail(s, rc, what, err);
    store_stmt_done(st);
    return ret;
}

tw_status store_job_fail(store *s, int64_t id, const char *error_json, double now_s,
                         tw_error *err)
{
    sqlite3_stmt *st = NULL;
    int64_t trip_id;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_stmt(s, STORE_SQL_JOB_FAIL, &st, err)) != TW_OK)
        goto out_rollback;
    int rc = sqlite3_bind_int64(st, 1, id);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 2, error_json, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 3, now_s);
    if ((ret = store_job_update_returning(s, st, rc, "bind job failure", &trip_id, "fail job",
                                          err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_job_trip_status(s, trip_id, "failed", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

tw_status store_job_succeed(store *s, int64_t id, const char *result_json, double now_s,
                            tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_JOB_SUCCEED, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_int64(st, 1, id);
    if (rc == SQLITE_OK)
        rc = store_bind_text(st, 2, result_json, 0);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 3, now_s);
    return store_exec_bound(s, st, rc, "bind job result", "complete job", err);
}

tw_status store_job_requeue(store *s, int64_t id, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    int64_t trip_id;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_stmt(s, STORE_SQL_JOB_REQUEUE, &st, err)) != TW_OK)
        goto out_rollback;
    int rc = sqlite3_bind_int64(st, 1, id);
    if ((ret = store_job_update_returning(s, st, rc, "bind job", &trip_id, "requeue job",
                                          err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_job_trip_status(s, trip_id, "queued", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

tw_status store_job_recover(store *s, int64_t *n, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    int changed = 0;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_stmt(s, STORE_SQL_JOB_RECOVER, &st, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_exec_stmt(s, st, "recover jobs", err)) != TW_OK)
        goto out_rollback;
    changed = sqlite3_changes(store_db(s));
    if ((ret = store_stmt(s, STORE_SQL_JOB_TRIPS_RECOVER, &st, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_exec_stmt(s, st, "recover trips", err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    if (n)
        *n = changed;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

tw_status store_job_get(store *s, int64_t id, store_job *out, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    store_job_init(out);
    tw_status ret = store_row_by_id(s, STORE_SQL_JOB_GET, id, "job", "read job", &st, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_job_read(st, out, err)) != TW_OK)
        store_job_cleanup(out);
    store_stmt_done(st);
    return ret;
}

tw_status store_job_latest(store *s, const char *kind, double before_s, store_job *out,
                           int *found, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_JOB_LATEST_KIND, &st, err);
    if (ret != TW_OK)
        return ret;
    *found = 0;
    int rc = sqlite3_bind_text(st, 1, kind, -1, SQLITE_TRANSIENT);
    if (rc == SQLITE_OK)
        rc = isnan(before_s) ? sqlite3_bind_null(st, 2) : sqlite3_bind_double(st, 2, before_s);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "bind job", err);
        goto out_reset;
    }
    rc = sqlite3_step(st);
    if (rc == SQLITE_DONE)
        goto out_reset;
    if (rc != SQLITE_ROW) {
        ret = store_fail(s, rc, "read job", err);
        goto out_reset;
    }
    store_job_init(out);
    if ((ret = store_job_read(st, out, err)) != TW_OK)
        store_job_cleanup(out);
    else
        *found = 1;
out_reset:
    store_stmt_done(st);
    return ret;
}

tw_status store_job_counts(store *s, int64_t *counts, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_JOB_COUNTS, &st, err);
    if (ret != TW_OK)
        return ret;
    for (int i = 0; i < STORE_JOB_STATE_COUNT; i++)
        counts[i] = 0;
    for (;;) {
        int rc = sqlite3_step(st);
        if (rc == SQLITE_DONE)
            break;
        if (rc != SQLITE_ROW) {
            ret = store_fail(s, rc, "count jobs", err);
            break;
        }
        const char *name = (const char *)sqlite3_column_text(st, 0);
        for (int i = 0; name && i < STORE_JOB_STATE_COUNT; i++)
            if (strcmp(name, store_job_state_names[i]) == 0)
                counts[i] = sqlite3_column_int64(st, 1);
    }
    store_stmt_done(st);
    return ret;
}
