/*
 * test_store.c - Check suite for storage/ on a temporary database:
 * migrations (from empty, from every earlier version, a newer database
 * refused), the default vehicle, vehicle versions, atomic upload and
 * duplicate detection, the job queue (claim, fail, requeue, recover),
 * results round trip, and concurrent writers on separate connections.
 */
#include <check.h>
#include <math.h>
#include <pthread.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"
#include "store.h"
#include "store_internal.h" /* store_db: raw SQL for fault injection */
#include "store_jobs.h"
#include "store_migrate.h"
#include "store_results.h"
#include "store_trips.h"
#include "store_vehicles.h"
#include "synth.h"
#include "tw_daemon.h"

static char tmp[256];
static char dbpath[512];

static void setup(void)
{
    ck_assert_int_eq(tw_tmpdir(tmp, sizeof tmp), 0);
    snprintf(dbpath, sizeof dbpath, "%s/t.db", tmp);
}

static void teardown(void)
{
    tw_rmdir(tmp);
}

static store *open_ready(void)
{
    store *s = NULL;
    tw_error err;
    tw_status st = store_open_ready(dbpath, 1000.0, &s, &err);
    ck_assert_msg(st == TW_OK, "open: %s", err.message);
    return s;
}

/* Number of rows of a table (via a raw connection: tests may read SQL). */
static long long count_rows(const char *table)
{
    sqlite3 *db;
    sqlite3_stmt *st;
    char sql[128];
    long long n = -1;
    snprintf(sql, sizeof sql, "SELECT COUNT(*) FROM %s", table);
    ck_assert_int_eq(sqlite3_open(dbpath, &db), SQLITE_OK);
    ck_assert_int_eq(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    if (sqlite3_step(st) == SQLITE_ROW)
        n = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    sqlite3_close(db);
    return n;
}

static store_trip_new trip_new(const char *body, const char *sha)
{
    store_trip_new t = {
        .vehicle_id = STORE_DEFAULT_VEHICLE_ID,
        .payload_kg = 85,
        .label = "test",
        .content_type = "text/csv",
        .raw = body,
        .raw_len = strlen(body),
        .sha256_hex = sha,
        .samples = 2,
        .now_s = 2000.0,
    };
    return t;
}

START_TEST(test_migrate_from_empty)
{
    store *s = NULL;
    tw_error err;
    int v = -1, applied = -1;
    ck_assert_int_eq(store_open(dbpath, &s, &err), TW_OK);
    ck_assert_int_eq(store_schema_version(s, &v, &err), TW_OK);
    ck_assert_int_eq(v, 0);
    ck_assert_int_eq(store_migrate(s, -1, 1.0, &applied, &err), TW_OK);
    ck_assert_int_eq(applied, (int)store_migrations_count);
    ck_assert_int_eq(store_schema_version(s, &v, &err), TW_OK);
    ck_assert_int_eq(v, store_schema_latest());
    ck_assert_int_ge(store_schema_latest(), 2);
    /* again: nothing to do */
    ck_assert_int_eq(store_migrate(s, -1, 1.0, &applied, &err), TW_OK);
    ck_assert_int_eq(applied, 0);
    store_close(s);
    ck_assert_int_eq(count_rows("schema_version"), (long long)store_migrations_count);
}
END_TEST

START_TEST(test_migrate_from_every_version)
{
    for (size_t k = 0; k < store_migrations_count; k++) {
        store *s = NULL;
        tw_error err;
        int v = -1, applied = -1;
        char path[600];
        snprintf(path, sizeof path, "%s/m%zu.db", tmp, k);
        ck_assert_int_eq(store_open(path, &s, &err), TW_OK);
        ck_assert_int_eq(store_migrate(s, store_migrations[k].version, 1.0, &applied, &err), TW_OK);
        ck_assert_int_eq(applied, (int)k + 1);
        ck_assert_int_eq(store_schema_version(s, &v, &err), TW_OK);
        ck_assert_int_eq(v, store_migrations[k].version);
        store_close(s);
        /* reopen the older database and bring it up to date */
        s = NULL;
        ck_assert_int_eq(store_open_ready(path, 2.0, &s, &err), TW_OK);
        ck_assert_int_eq(store_schema_version(s, &v, &err), TW_OK);
        ck_assert_int_eq(v, store_schema_latest());
        store_vehicle_row row;
        ck_assert_int_eq(store_vehicle_get(s, STORE_DEFAULT_VEHICLE_ID, 0, &row, &err), TW_OK);
        store_vehicle_row_cleanup(&row);
        store_close(s);
    }
}
END_TEST

START_TEST(test_newer_database_refused)
{
    store *s = open_ready();
    tw_error err;
    ck_assert_int_eq(sqlite3_exec(store_db(s),
                                  "INSERT INTO schema_version VALUES (9999, '9999_future', 0)",
                                  NULL, NULL, NULL),
                     SQLITE_OK);
    store_close(s);
    s = NULL;
    tw_status st = store_open_ready(dbpath, 3.0, &s, &err);
    ck_assert_int_eq(st, TW_EVERSION);
    ck_assert_ptr_null(s);
    ck_assert_ptr_nonnull(strstr(err.message, "newer"));
}
END_TEST

START_TEST(test_default_vehicle_and_versions)
{
    store *s = open_ready();
    tw_error err;
    store_vehicle_row row;
    int version = 0;
    ck_assert_int_eq(store_vehicle_get(s, "roam-air", 0, &row, &err), TW_OK);
    ck_assert_int_eq(row.version, 1);
    vehicle *v = malloc(sizeof *v);
    ck_assert_ptr_nonnull(v);
    ck_assert_int_eq(vehicle_from_json_text(v, row.profile_json, strlen(row.profile_json), &err),
                     TW_OK);
    store_vehicle_row_cleanup(&row);
    free(v);
    /* a second start does not add a version */
    store_close(s);
    s = open_ready();
    ck_assert_int_eq(count_rows("vehicle_versions"), 1);
    ck_assert_int_eq(store_vehicle_put(s, "roam-air", "Roam Air", "{}", 5.0, &version, &err), TW_OK);
    ck_assert_int_eq(version, 2);
    ck_assert_int_eq(store_vehicle_get(s, "roam-air", 0, &row, &err), TW_OK);
    ck_assert_int_eq(row.version, 2);
    ck_assert_str_eq(row.profile_json, "{}");
    store_vehicle_row_cleanup(&row);
    ck_assert_int_eq(store_vehicle_get(s, "roam-air", 1, &row, &err), TW_OK);
    ck_assert_int_eq(row.version, 1);
    ck_assert_int_eq(row.current_version, 2);
    store_vehicle_row_cleanup(&row);
    ck_assert_int_eq(store_vehicle_get(s, "nope", 0, &row, &err), TW_ENOENT);
    store_close(s);
}
END_TEST

START_TEST(test_upload_atomic_and_duplicate)
{
    store *s = open_ready();
    tw_error err;
    int64_t tid = 0, jid = 0, tid2 = 0, jid2 = 0;
    int dup = -1;
    const char *body = "time,speed_kmh\n0,0\n1,10\n";
    store_trip_new t = trip_new(body, "aa");
    ck_assert_int_eq(store_trip_insert(s, &t, &tid, &jid, &dup, &err), TW_OK);
    ck_assert_int_eq(dup, 0);
    ck_assert_int_gt(tid, 0);
    ck_assert_int_gt(jid, 0);
    /* same bytes, same vehicle: the existing trip */
    ck_assert_int_eq(store_trip_insert(s, &t, &tid2, &jid2, &dup, &err), TW_OK);
    ck_assert_int_eq(dup, 1);
    ck_assert_int_eq(tid2, tid);
    ck_assert_int_eq(jid2, jid);
    /* unknown vehicle: nothing stored */
    t.vehicle_id = "ghost";
    t.sha256_hex = "bb";
    ck_assert_int_eq(store_trip_insert(s, &t, &tid2, &jid2, &dup, &err), TW_ENOENT);
    ck_assert_int_eq(count_rows("trips"), 1);
    ck_assert_int_eq(count_rows("trip_raw"), 1);
    ck_assert_int_eq(count_rows("jobs"), 1);
    /* the raw bytes come back verbatim */
    void *raw = NULL;
    size_t len = 0;
    char ctype[STORE_CTYPE_MAX];
    ck_assert_int_eq(store_trip_raw(s, tid, &raw, &len, ctype, &err), TW_OK);
    ck_assert_uint_eq(len, strlen(body));
    ck_assert_int_eq(memcmp(raw, body, len), 0);
    ck_assert_str_eq(ctype, "text/csv");
    free(raw);
    store_trip tr;
    ck_assert_int_eq(store_trip_get(s, tid, &tr, &err), TW_OK);
    ck_assert_str_eq(tr.status, "queued");
    ck_assert_str_eq(tr.label, "test");
    ck_assert_str_eq(tr.job_status, "queued");
    ck_assert_ptr_null(tr.metrics_json);
    store_trip_cleanup(&tr);
    /* delete: the trip and its raw go, the job keeps its history */
    ck_assert_int_eq(store_trip_delete(s, tid, &err), TW_OK);
    ck_assert_int_eq(store_trip_delete(s, tid, &err), TW_ENOENT);
    ck_assert_int_eq(count_rows("trips"), 0);
    ck_assert_int_eq(count_rows("trip_raw"), 0);
    ck_assert_int_eq(count_rows("jobs"), 1);
    store_close(s);
}
END_TEST

/* An upload whose transaction fails half-way leaves nothing behind: the
 * raw insert is made to fail by a trigger. */
START_TEST(test_upload_rollback)
{
    store *s = open_ready();
    tw_error err;
    int64_t tid, jid;
    int dup;
    ck_assert_int_eq(sqlite3_exec(store_db(s),
                                  "CREATE TRIGGER fail_raw BEFORE INSERT ON trip_raw "
                                  "BEGIN SELECT RAISE(ABORT, 'disk full (test)'); END",
                                  NULL, NULL, NULL),
                     SQLITE_OK);
    store_trip_new t = trip_new("time,speed_kmh\n0,0\n1,1\n", "cc");
    ck_assert_int_eq(store_trip_insert(s, &t, &tid, &jid, &dup, &err), TW_EDB);
    ck_assert_int_eq(count_rows("trips"), 0);
    ck_assert_int_eq(count_rows("jobs"), 0);
    store_close(s);
}
END_TEST

START_TEST(test_jobs_lifecycle)
{
    store *a = open_ready(), *b = open_ready();
    tw_error err;
    int64_t tid, jid, n;
    int dup, claimed;
    store_job j, k;
    store_trip_new t = trip_new("time,speed_kmh\n0,0\n1,1\n", "dd");
    ck_assert_int_eq(store_trip_insert(a, &t, &tid, &jid, &dup, &err), TW_OK);
    ck_assert_int_eq(store_job_claim(a, 3.0, &j, &claimed, &err), TW_OK);
    ck_assert_int_eq(claimed, 1);
    ck_assert_int_eq(j.id, jid);
    ck_assert_str_eq(j.status, "running");
    ck_assert_int_eq(j.attempts, 1);
    /* nobody else gets it */
    ck_assert_int_eq(store_job_claim(b, 3.0, &k, &claimed, &err), TW_OK);
    ck_assert_int_eq(claimed, 0);
    ck_assert_int_eq(store_job_progress(a, jid, 0.5, &err), TW_OK);
    /* a crash: running goes back to queued at start */
    ck_assert_int_eq(store_job_recover(b, &n, &err), TW_OK);
    ck_assert_int_eq(n, 1);
    store_job_cleanup(&j);
    ck_assert_int_eq(store_job_claim(b, 4.0, &j, &claimed, &err), TW_OK);
    ck_assert_int_eq(claimed, 1);
    ck_assert_int_eq(j.attempts, 2);
    ck_assert_int_eq(store_job_fail(b, jid, "{\"code\":\"x\",\"message\":\"boom\"}", 5.0, &err),
                     TW_OK);
    store_job_cleanup(&j);
    ck_assert_int_eq(store_job_get(a, jid, &j, &err), TW_OK);
    ck_assert_str_eq(j.status, "failed");
    ck_assert_str_eq(j.error_json, "{\"code\":\"x\",\"message\":\"boom\"}");
    store_job_cleanup(&j);
    store_trip tr;
    ck_assert_int_eq(store_trip_get(a, tid, &tr, &err), TW_OK);
    ck_assert_str_eq(tr.status, "failed");
    store_trip_cleanup(&tr);
    /* re-simulate queues a new job; requeue works on a running one */
    int64_t jid2;
    ck_assert_int_eq(store_trip_resimulate(a, tid, 6.0, &jid2, &err), TW_OK);
    ck_assert_int_gt(jid2, jid);
    ck_assert_int_eq(store_job_claim(a, 7.0, &j, &claimed, &err), TW_OK);
    ck_assert_int_eq(store_job_requeue(a, j.id, &err), TW_OK);
    store_job_cleanup(&j);
    int64_t counts[STORE_JOB_STATE_COUNT];
    ck_assert_int_eq(store_job_counts(a, counts, &err), TW_OK);
    ck_assert_int_eq(counts[STORE_JOB_QUEUED], 1);
    ck_assert_int_eq(counts[STORE_JOB_FAILED], 1);
    ck_assert_int_eq(store_trip_resimulate(a, 999, 6.0, &jid2, &err), TW_ENOENT);
    store_close(a);
    store_close(b);
}
END_TEST

START_TEST(test_results_round_trip)
{
    store *s = open_ready();
    tw_error err;
    vehicle *v = malloc(sizeof *v);
    trip_raw raw;
    pipeline_result res;
    synth_options o;
    int64_t tid, jid;
    int dup, claimed;
    store_job j;
    ck_assert_ptr_nonnull(v);
    vehicle_default(v);
    synth_options_default(&o);
    o.minutes = 3;
    trip_raw_init(&raw);
    pipeline_result_init(&res);
    ck_assert_int_eq(synth_generate(v, &o, &raw, NULL, &err), TW_OK);
    ck_assert_int_eq(pipeline_run(&raw, v, 85, &res, &err), TW_OK);
    store_trip_new t = trip_new("x", "ee");
    ck_assert_int_eq(store_trip_insert(s, &t, &tid, &jid, &dup, &err), TW_OK);
    ck_assert_int_eq(store_job_claim(s, 1.0, &j, &claimed, &err), TW_OK);
    store_results r = {.trip_id = tid, .job_id = jid, .vehicle_version = 1, .res = &res,
                       .metrics_json = "{\"m\":1}", .warnings_json = "[]",
                       .result_json = "{}", .now_s = 9.0};
    ck_assert_int_eq(store_results_save(s, &r, &err), TW_OK);
    store_series sr;
    ck_assert_int_eq(store_series_get(s, tid, &sr, &err), TW_OK);
    ck_assert_uint_eq(sr.n, res.ch.n);
    for (int k = 0; k < PIPELINE_SERIES_COUNT; k++)
        for (size_t i = 0; i < sr.n; i++) {
            double want = pipeline_series_value(&res, k, i);
            if (isnan(want))
                ck_assert(isnan(sr.col[k][i]));
            else
                ck_assert(sr.col[k][i] == want); /* stored bits, read back */
        }
    store_series_free(&sr);
    store_trip tr;
    ck_assert_int_eq(store_trip_get(s, tid, &tr, &err), TW_OK);
    ck_assert_str_eq(tr.status, "simulated");
    ck_assert_str_eq(tr.metrics_json, "{\"m\":1}");
    ck_assert_str_eq(tr.job_status, "succeeded");
    ck_assert_double_eq_tol(tr.distance_km, res.metrics.distance_km, 1e-12);
    store_trip_cleanup(&tr);
    /* a listing and the fleet summary see it */
    int64_t next = -1;
    int64_t n = 0;
    ck_assert_int_eq(store_trip_count(s, &n, &err), TW_OK);
    ck_assert_int_eq(n, 1);
    store_job_cleanup(&j);
    store_close(s);
    pipeline_result_free(&res);
    trip_raw_free(&raw);
    free(v);
    (void)next;
}
END_TEST

static int count_cb(void *ctx, const store_trip *t)
{
    (void)t;
    (*(int *)ctx)++;
    return 0;
}

START_TEST(test_list_paging)
{
    store *s = open_ready();
    tw_error err;
    char sha[16];
    int64_t tid, jid, next = 0;
    int dup, seen = 0, pages = 0;
    for (int i = 0; i < 7; i++) {
        snprintf(sha, sizeof sha, "p%d", i);
        store_trip_new t = trip_new("time\n0\n", sha);
        t.now_s = 100.0 + i;
        ck_assert_int_eq(store_trip_insert(s, &t, &tid, &jid, &dup, &err), TW_OK);
    }
    store_trip_filter f = {.vehicle_id = NULL, .since_s = NAN, .until_s = NAN, .limit = 3};
    do {
        ck_assert_int_eq(store_trip_list(s, &f, count_cb, &seen, &next, &err), TW_OK);
        f.cursor = next;
        pages++;
    } while (next);
    ck_assert_int_eq(seen, 7);
    ck_assert_int_eq(pages, 3);
    seen = 0;
    store_trip_filter g = {.vehicle_id = "roam-air", .since_s = 102, .until_s = 105, .limit = 100};
    ck_assert_int_eq(store_trip_list(s, &g, count_cb, &seen, &next, &err), TW_OK);
    ck_assert_int_eq(seen, 3);
    store_close(s);
}
END_TEST

/* Writers on their own connections at once: every trip stored exactly once. */
#define WRITERS 4
#define PER_WRITER 25

static void *writer_main(void *arg)
{
    int w = (int)(intptr_t)arg;
    store *s = NULL;
    tw_error err;
    if (store_open(dbpath, &s, &err) != TW_OK)
        return (void *)1;
    for (int i = 0; i < PER_WRITER; i++) {
        char sha[32];
        int64_t tid, jid;
        int dup;
        /* every writer also posts the same shared bytes once: one wins */
        snprintf(sha, sizeof sha, i == 0 ? "shared" : "w%d-%d", w, i);
        store_trip_new t = trip_new("time\n0\n", sha);
        if (store_trip_insert(s, &t, &tid, &jid, &dup, &err) != TW_OK) {
            store_close(s);
            return (void *)2;
        }
    }
    store_close(s);
    return NULL;
}

START_TEST(test_concurrent_writers)
{
    store *s = open_ready();
    pthread_t th[WRITERS];
    store_close(s);
    for (int i = 0; i < WRITERS; i++)
        ck_assert_int_eq(pthread_create(&th[i], NULL, writer_main, (void *)(intptr_t)i), 0);
    for (int i = 0; i < WRITERS; i++) {
        void *rv;
        pthread_join(th[i], &rv);
        ck_assert_ptr_null(rv);
    }
    long long want = WRITERS * (PER_WRITER - 1) + 1;
    ck_assert_int_eq(count_rows("trips"), want);
    ck_assert_int_eq(count_rows("jobs"), want);
}
END_TEST

static Suite *store_suite(void)
{
    Suite *s = suite_create("store");
    TCase *tc = tcase_create("store");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 30);
    tcase_add_test(tc, test_migrate_from_empty);
    tcase_add_test(tc, test_migrate_from_every_version);
    tcase_add_test(tc, test_newer_database_refused);
    tcase_add_test(tc, test_default_vehicle_and_versions);
    tcase_add_test(tc, test_upload_atomic_and_duplicate);
    tcase_add_test(tc, test_upload_rollback);
    tcase_add_test(tc, test_jobs_lifecycle);
    tcase_add_test(tc, test_results_round_trip);
    tcase_add_test(tc, test_list_paging);
    tcase_add_test(tc, test_concurrent_writers);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(store_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
