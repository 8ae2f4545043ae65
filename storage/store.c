/* store.c - connections, pragmas, the statement cache, transactions, pool. */
#include "store.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "store_internal.h"
#include "store_migrate.h"
#include "store_vehicles.h"

struct store {
    sqlite3 *db;
    sqlite3_stmt *stmt[STORE_SQL_COUNT_]; /* prepared on first use */
};

static const char *const store_sql_text[STORE_SQL_COUNT_] = {
#define STORE_SQL_TEXT_(name, sql) sql,
    STORE_SQL_MAP(STORE_SQL_TEXT_)
#undef STORE_SQL_TEXT_
};

double store_now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

sqlite3 *store_db(store *s)
{
    return s->db;
}

tw_status store_fail(store *s, int rc, const char *what, tw_error *err)
{
    const char *msg = (s && s->db) ? sqlite3_errmsg(s->db) : sqlite3_errstr(rc);
    return tw_error_set(err, TW_EDB, 0, NULL, "%s: %s (sqlite %d)", what, msg, rc);
}

/* Apply one pragma and check it answers `expect` (when non-NULL). */
static tw_status store_pragma(store *s, const char *sql, const char *expect, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = TW_OK;
    int rc = sqlite3_prepare_v2(s->db, sql, -1, &st, NULL);
    if (rc != SQLITE_OK)
        return store_fail(s, rc, sql, err);
    rc = sqlite3_step(st);
    if (rc != SQLITE_ROW && rc != SQLITE_DONE) {
        ret = store_fail(s, rc, sql, err);
        goto out_finalize;
    }
    if (expect) {
        const unsigned char *got = rc == SQLITE_ROW ? sqlite3_column_text(st, 0) : NULL;
        if (!got || strcmp((const char *)got, expect) != 0) {
            ret = tw_error_set(err, TW_EDB, 0, NULL, "%s: got %s, want %s", sql,
                               got ? (const char *)got : "nothing", expect);
            goto out_finalize;
        }
    }
out_finalize:
    sqlite3_finalize(st);
    return ret;
}

tw_status store_open(const char *path, store **out, tw_error *err)
{
    tw_status ret;
    store *s = calloc(1, sizeof *s);
    if (!s)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory opening %s", path);
    int rc = sqlite3_open_v2(path, &s->db,
                             SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                             NULL);
    if (rc != SQLITE_OK) {
        ret = tw_error_set(err, TW_EDB, 0, NULL, "cannot open database %s: %s", path,
                           s->db ? sqlite3_errmsg(s->db) : sqlite3_errstr(rc));
        goto out_close;
    }
    rc = sqlite3_busy_timeout(s->db, STORE_BUSY_TIMEOUT_MS);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "busy_timeout", err);
        goto out_close;
    }
    sqlite3_extended_result_codes(s->db, 1);
    if ((ret = store_pragma(s, "PRAGMA journal_mode=WAL", "wal", err)) != TW_OK)
        goto out_close;
    if ((ret = store_pragma(s, "PRAGMA synchronous=FULL", NULL, err)) != TW_OK)
        goto out_close;
    if ((ret = store_pragma(s, "PRAGMA foreign_keys=ON", NULL, err)) != TW_OK)
        goto out_close;
    if ((ret = store_pragma(s, "PRAGMA foreign_keys", "1", err)) != TW_OK)
        goto out_close;
    *out = s;
    return TW_OK;
out_close:
    store_close(s);
    return ret;
}

void store_close(store *s)
{
    if (!s)
        return;
    for (int i = 0; i < STORE_SQL_COUNT_; i++)
        sqlite3_finalize(s->stmt[i]);
    sqlite3_close_v2(s->db);
    free(s);
}

tw_status store_open_ready(const char *path, double now_s, store **out, tw_error *err)
{
    store *s = NULL;
    tw_status ret = store_open(path, &s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_migrate(s, -1, now_s, NULL, err)) != TW_OK)
        goto out_close;
    if ((ret = store_vehicle_ensure_default(s, now_s, err)) != TW_OK)
        goto out_close;
    *out = s;
    return TW_OK;
out_close:
    store_close(s);
    return ret;
}

tw_status store_stmt(store *s, store_sql id, sqlite3_stmt **out, tw_error *err)
{
    if (!s->stmt[id]) {
        int rc = sqlite3_prepare_v3(s->db, store_sql_text[id], -1, SQLITE_PREPARE_PERSISTENT,
                                    &s->stmt[id], NULL);
        if (rc != SQLITE_OK) {
            s->stmt[id] = NULL;
            return store_fail(s, rc, "prepare", err);
        }
    }
    *out = s->stmt[id];
    return TW_OK;
}

void store_stmt_done(sqlite3_stmt *st)
{
    if (!st)
        return;
    sqlite3_reset(st);
    sqlite3_clear_bindings(st);
}

tw_status store_exec_stmt(store *s, sqlite3_stmt *st, const char *what, tw_error *err)
{
    int rc = sqlite3_step(st);
    tw_status ret = TW_OK;
    if (rc != SQLITE_DONE && rc != SQLITE_ROW)
        ret = store_fail(s, rc, what, err);
    store_stmt_done(st);
    return ret;
}

tw_status store_row_by_id(store *s, store_sql sql, int64_t row_id, const char *what,
                          const char *reading, sqlite3_stmt **out, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    char binding[64];
    *out = NULL;
    tw_status ret = store_stmt(s, sql, &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_int64(st, 1, row_id);
    if (rc != SQLITE_OK) {
        snprintf(binding, sizeof binding, "bind %s", what);
        ret = store_fail(s, rc, binding, err);
        goto out_reset;
    }
    rc = sqlite3_step(st);
    if (rc == SQLITE_DONE) {
        ret = tw_error_set(err, TW_ENOENT, 0, NULL, "no %s %lld", what, (long long)row_id);
        goto out_reset;
    }
    if (rc != SQLITE_ROW) {
        ret = store_fail(s, rc, reading, err);
        goto out_reset;
    }
    *out = st;
    return TW_OK;
out_reset:
    store_stmt_done(st);
    return ret;
}

tw_status store_exec_bound(store *s, sqlite3_stmt *st, int bind_rc, const char *bind_what,
                           const char *what, tw_error *err)
{
    if (bind_rc != SQLITE_OK) {
        store_stmt_done(st);
        return store_fail(s, bind_rc, bind_what, err);
    }
    return store_exec_stmt(s, st, what, err);
}

static tw_status store_simple(store *s, store_sql id, const char *what, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, id, &st, err);
    if (ret != TW_OK)
        return ret;
    return store_exec_stmt(s, st, what, err);
}

tw_status store_begin(store *s, tw_error *err)
{
    return store_simple(s, STORE_SQL_BEGIN, "begin", err);
}

tw_status store_commit(store *s, tw_error *err)
{
    return store_simple(s, STORE_SQL_COMMIT, "commit", err);
}

void store_rollback(store *s)
{
    if (sqlite3_get_autocommit(s->db))
        return; /* nothing open (SQLite may have rolled back itself) */
    (void)store_simple(s, STORE_SQL_ROLLBACK, "rollback", NULL);
}

int store_bind_double_or_null(sqlite3_stmt *st, int i, double v)
{
    return isnan(v) ? sqlite3_bind_null(st, i) : sqlite3_bind_double(st, i, v);
}

int store_bind_text(sqlite3_stmt *st, int i, const char *text, int empty_is_null)
{
    if (!text || (empty_is_null && !text[0]))
        return sqlite3_bind_null(st, i);
    return sqlite3_bind_text(st, i, text, -1, SQLITE_STATIC);
}

double store_col_double(sqlite3_stmt *st, int i)
{
    if (sqlite3_column_type(st, i) == SQLITE_NULL)
        return NAN;
    return sqlite3_column_double(st, i);
}

void store_col_text(sqlite3_stmt *st, int i, char *buf, size_t size)
{
    const unsigned char *t = sqlite3_column_text(st, i);
    size_t n = t ? (size_t)sqlite3_column_bytes(st, i) : 0;
    if (size == 0)
        return;
    if (n >= size)
        n = size - 1;
    if (n)
        memcpy(buf, t, n);
    buf[n] = '\0';
}

tw_status store_col_strdup(sqlite3_stmt *st, int i, char **out, tw_error *err)
{
    *out = NULL;
    if (sqlite3_column_type(st, i) == SQLITE_NULL)
        return TW_OK;
    const unsigned char *t = sqlite3_column_text(st, i);
    size_t n = (size_t)sqlite3_column_bytes(st, i);
    char *p = malloc(n + 1);
    if (!p)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory reading a column");
    if (n)
        memcpy(p, t, n);
    p[n] = '\0';
    *out = p;
    return TW_OK;
}

/* ---- pool ------------------------------------------------------------------ */

struct store_pool {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    size_t n;       /* connections */
    size_t n_free;  /* entries of free_[] in use */
    store **all;    /* n */
    store **free_;  /* n */
};

tw_status store_pool_new(const char *path, size_t n, store_pool **out, tw_error *err)
{
    tw_status ret = TW_OK;
    if (n == 0)
        n = 1;
    store_pool *p = calloc(1, sizeof *p);
    if (!p)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (pool)");
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->cv, NULL);
    p->all = calloc(n, sizeof *p->all);
    p->free_ = calloc(n, sizeof *p->free_);
    if (!p->all || !p->free_) {
        ret = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (pool)");
        goto out_free;
    }
    for (size_t i = 0; i < n; i++) {
        if ((ret = store_open(path, &p->all[i], err)) != TW_OK)
            goto out_free;
        p->n++;
        p->free_[p->n_free++] = p->all[i];
    }
    *out = p;
    return TW_OK;
out_free:
    store_pool_free(p);
    return ret;
}

store *store_pool_acquire(store_pool *p)
{
    pthread_mutex_lock(&p->mu);
    while (p->n_free == 0)
        pthread_cond_wait(&p->cv, &p->mu);
    store *s = p->free_[--p->n_free];
    pthread_mutex_unlock(&p->mu);
    return s;
}

void store_pool_release(store_pool *p, store *s)
{
    if (!s)
        return;
    store_rollback(s); /* never hand on an open transaction */
    pthread_mutex_lock(&p->mu);
    p->free_[p->n_free++] = s;
    pthread_cond_signal(&p->cv);
    pthread_mutex_unlock(&p->mu);
}

void store_pool_free(store_pool *p)
{
    if (!p)
        return;
    for (size_t i = 0; i < p->n; i++)
        store_close(p->all[i]);
    pthread_mutex_destroy(&p->mu);
    pthread_cond_destroy(&p->cv);
    free(p->all);
    free(p->free_);
    free(p);
}
