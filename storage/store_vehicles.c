/* store_vehicles.c - versioned vehicle profiles. */
#include "store_vehicles.h"

#include <stdlib.h>
#include <string.h>

#include "store_internal.h"
#include "store_json.h"

void store_vehicle_row_cleanup(store_vehicle_row *r)
{
    if (!r)
        return;
    free(r->profile_json);
    r->profile_json = NULL;
}

/* Row of a VEH_GET_* / VEH_LIST statement into *out (profile_json malloc'd). */
static tw_status store_vehicle_read(sqlite3_stmt *st, store_vehicle_row *out, tw_error *err)
{
    store_col_text(st, 0, out->id, sizeof out->id);
    store_col_text(st, 1, out->name, sizeof out->name);
    out->version = sqlite3_column_int(st, 2);
    out->current_version = sqlite3_column_int(st, 3);
    out->created_at_s = sqlite3_column_double(st, 4);
    return store_col_strdup(st, 5, &out->profile_json, err);
}

tw_status store_vehicle_get(store *s, const char *id, int version, store_vehicle_row *out,
                            tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, version > 0 ? STORE_SQL_VEH_GET_VERSION : STORE_SQL_VEH_GET_CURRENT,
                               &st, err);
    if (ret != TW_OK)
        return ret;
    memset(out, 0, sizeof *out);
    int rc = sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK && version > 0)
        rc = sqlite3_bind_int(st, 2, version);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "bind vehicle", err);
        goto out_reset;
    }
    rc = sqlite3_step(st);
    if (rc == SQLITE_DONE) {
        ret = version > 0 ? tw_error_set(err, TW_ENOENT, 0, NULL, "vehicle %s has no version %d", id,
                                         version)
                          : tw_error_set(err, TW_ENOENT, 0, NULL, "no vehicle %s", id);
        goto out_reset;
    }
    if (rc != SQLITE_ROW) {
        ret = store_fail(s, rc, "read vehicle", err);
        goto out_reset;
    }
    ret = store_vehicle_read(st, out, err);
out_reset:
    store_stmt_done(st);
    return ret;
}

/* Current version of id inside a transaction: OUT *version, 0 when absent. */
static tw_status store_vehicle_current(store *s, const char *id, int *version, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_VEH_CURRENT, &st, err);
    if (ret != TW_OK)
        return ret;
    *version = 0;
    int rc = sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    if (rc != SQLITE_OK) {
        ret = store_fail(s, rc, "bind vehicle", err);
        goto out_reset;
    }
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW)
        *version = sqlite3_column_int(st, 0);
    else if (rc != SQLITE_DONE)
        ret = store_fail(s, rc, "read vehicle version", err);
out_reset:
    store_stmt_done(st);
    return ret;
}

/* Insert a vehicle row or move its current version (inside a transaction). */
static tw_status store_vehicle_head(store *s, const char *id, const char *name, int version,
                                    double now_s, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, version == 1 ? STORE_SQL_VEH_INSERT : STORE_SQL_VEH_SET_CURRENT,
                               &st, err);
    if (ret != TW_OK)
        return ret;
    int rc = sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, version == 1 ? 2 : 3, name, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = version == 1 ? sqlite3_bind_double(st, 3, now_s) : sqlite3_bind_int(st, 2, version);
    return store_exec_bound(s, st, rc, "bind vehicle", "write vehicle", err);
}

tw_status store_vehicle_put(store *s, const char *id, const char *name, const char *profile_json,
                            double now_s, int *version, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    int current;
    tw_status ret = store_begin(s, err);
    if (ret != TW_OK)
        return ret;
    if ((ret = store_vehicle_current(s, id, &current, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_vehicle_head(s, id, name, current + 1, now_s, err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_stmt(s, STORE_SQL_VEH_VERSION_INSERT, &st, err)) != TW_OK)
        goto out_rollback;
    int rc = sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_int(st, 2, current + 1);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_text(st, 3, profile_json, -1, SQLITE_STATIC);
    if (rc == SQLITE_OK)
        rc = sqlite3_bind_double(st, 4, now_s);
    if ((ret = store_exec_bound(s, st, rc, "bind vehicle version", "insert vehicle version",
                                err)) != TW_OK)
        goto out_rollback;
    if ((ret = store_commit(s, err)) != TW_OK)
        goto out_rollback;
    *version = current + 1;
    return TW_OK;
out_rollback:
    store_rollback(s);
    return ret;
}

tw_status store_vehicle_list(store *s, store_vehicle_fn fn, void *ctx, tw_error *err)
{
    sqlite3_stmt *st = NULL;
    tw_status ret = store_stmt(s, STORE_SQL_VEH_LIST, &st, err);
    if (ret != TW_OK)
        return ret;
    for (;;) {
        int rc = sqlite3_step(st);
        if (rc == SQLITE_DONE)
            break;
        if (rc != SQLITE_ROW) {
            ret = store_fail(s, rc, "list vehicles", err);
            break;
        }
        store_vehicle_row row;
        memset(&row, 0, sizeof row);
        if ((ret = store_vehicle_read(st, &row, err)) != TW_OK)
            break;
        int stop = fn(ctx, &row);
        store_vehicle_row_cleanup(&row);
        if (stop)
            break;
    }
    store_stmt_done(st);
    return ret;
}

tw_status store_vehicle_ensure_default(store *s, double now_s, tw_error *err)
{
    int current;
    tw_status ret = store_vehicle_current(s, STORE_DEFAULT_VEHICLE_ID, &current, err);
    if (ret != TW_OK || current > 0)
        return ret;
    vehicle *v = malloc(sizeof *v); /* about 270 KB: never on the stack */
    cJSON *obj = NULL;
    char *text = NULL;
    int version;
    if (!v)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (default vehicle)");
    vehicle_default(v);
    if ((ret = vehicle_to_json(v, &obj)) != TW_OK) {
        tw_error_set(err, ret, 0, NULL, "cannot write the default vehicle profile");
        goto out_free;
    }
    if (store_json_print(obj, &text) != TW_OK) {
        ret = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (default vehicle)");
        goto out_free;
    }
    ret = store_vehicle_put(s, STORE_DEFAULT_VEHICLE_ID, v->name[0] ? v->name : "Roam Air", text,
                            now_s, &version, err);
out_free:
    free(text);
    cJSON_Delete(obj);
    free(v);
    return ret;
}
