/* store_migrate.c - apply the embedded migrations in order. */
#include "store_migrate.h"

#include <sqlite3.h>

#include "store_internal.h"

/* The runner's own table; created outside any migration so that version 0
 * (an empty database) is representable. */
static const char store_schema_table_sql[] =
    "CREATE TABLE IF NOT EXISTS schema_version ("
    " version INTEGER PRIMARY KEY,"
    " name TEXT NOT NULL,"
    " applied_at REAL NOT NULL)";

int store_schema_latest(void)
{
    int v = 0;
    for (size_t i = 0; i < store_migrations_count; i++)
        if (store_migrations[i].version > v)
            v = store_migrations[i].version;
    return v;
}

/* One-off SQL of the runner (not in the statement cache: run a few times per
 * process). */
static tw_status store_migrate_exec(store *s, const char *sql, const char *what, tw_error *err)
{
    char *msg = NULL;
    int rc = sqlite3_exec(store_db(s), sql, NULL, NULL, &msg);
    if (rc != SQLITE_OK) {
        tw_error_set(err, TW_EDB, 0, NULL, "%s: %s", what, msg ? msg : sqlite3_errstr(rc));
        sqlite3_free(msg);
        return TW_EDB;
    }
    return TW_OK;
}

tw_status store_schema_version(store *s, int *version, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = TW_OK;
    int rc = sqlite3_prepare_v2(store_db(s), "SELECT COALESCE(MAX(version), 0) FROM schema_version",
                                -1, &st, NULL);
    if (rc != SQLITE_OK) {
        /* no table yet: an empty database */
        *version = 0;
        return TW_OK;
    }
    rc = sqlite3_step(st);
    if (rc != SQLITE_ROW) {
        ret = store_fail(s, rc, "read schema version", err);
        goto out_finalize;
    }
    *version = sqlite3_column_int(st, 0);
out_finalize:
    sqlite3_finalize(st);
    return ret;
}

static tw_status store_migrate_record(store *s, const store_migration *m, double now_s,
                                      tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = TW_OK;
    int rc = sqlite3_prepare_v2(store_db(s),
                                "INSERT INTO schema_version (version, name, applied_at) "
                                "VALUES (?1, ?2, ?3)",
                                -1, &st, NULL);
    if (rc != SQLITE_OK)
        return store_fail(s, rc, "prepare schema_version insert", err);
    if ((rc = sqlite3_bind_int(st, 1, m->version)) != SQLITE_OK ||
        (rc = sqlite3_bind_text(st, 2, m->name, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_double(st, 3, now_s)) != SQLITE_OK) {
        ret = store_fail(s, rc, "bind schema_version", err);
        goto out_finalize;
    }
    rc = sqlite3_step(st);
    if (rc != SQLITE_DONE)
        ret = store_fail(s, rc, "record schema version", err);
out_finalize:
    sqlite3_finalize(st);
    return ret;
}

tw_status store_migrate(store *s, int target, double now_s, int *applied, tw_error *err)
{
    int latest = store_schema_latest();
    int n_applied = 0;
    tw_status ret;
    if (target < 0 || target > latest)
        target = latest;
    if (applied)
        *applied = 0;
    if ((ret = store_migrate_exec(s, store_schema_table_sql, "create schema_version", err)) != TW_OK)
        return ret;
    for (size_t i = 0; i < store_migrations_count; i++) {
        const store_migration *m = &store_migrations[i];
        int current;
        if (m->version > target)
            break;
        if ((ret = store_begin(s, err)) != TW_OK)
            return ret;
        /* read the version inside the write transaction: another process
         * migrating the same file at the same time waits, then sees its work */
        if ((ret = store_schema_version(s, &current, err)) != TW_OK)
            goto out_rollback;
        if (current > latest) {
            ret = tw_error_set(err, TW_EVERSION, 0, NULL,
                               "database schema version %d is newer than this tripwattd "
                               "(which knows up to %d): upgrade tripwattd or use another --db",
                               current, latest);
            goto out_rollback;
        }
        if (m->version <= current) {
            store_rollback(s);
            continue;
        }
        if ((ret = store_migrate_exec(s, m->sql, m->name, err)) != TW_OK)
            goto out_rollback;
        if ((ret = store_migrate_record(s, m, now_s, err)) != TW_OK)
            goto out_rollback;
        if ((ret = store_commit(s, err)) != TW_OK)
            goto out_rollback;
        n_applied++;
    }
    /* a database ahead of us with nothing left to apply */
    {
        int current;
        if ((ret = store_schema_version(s, &current, err)) != TW_OK)
            return ret;
        if (current > latest)
            return tw_error_set(err, TW_EVERSION, 0, NULL,
                                "database schema version %d is newer than this tripwattd "
                                "(which knows up to %d): upgrade tripwattd or use another --db",
                                current, latest);
    }
    if (applied)
        *applied = n_applied;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}
