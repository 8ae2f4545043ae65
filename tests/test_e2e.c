/*
 * test_e2e.c - end to end against bin/tripwattd (started per test on a free
 * loopback port with a temporary database), over libcurl: uploads of
 * `tripwatt synth` trips as CSV and JSON whose metrics equal those of the
 * offline `tripwatt simulate`, series, the malformed-upload table, restart,
 * a job interrupted by SIGKILL, concurrent uploads, and the other routes.
 */
#include <check.h>
#include <cjson/cJSON.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tripio.h"
#include "tw_daemon.h"

static char tmp[256];
static char dbpath[512];
static char logpath[512];
static tw_daemon dmn;

/* Every daemon of this suite: 1 MiB upload cap (the too-large cases), quiet. */
static const char *const daemon_args[] = {"--max-upload-mb", "1", "--log-level", "warn",
                                          "--workers", "2", NULL};

static void start_daemon(const char *const *env)
{
    int rc = tw_daemon_start(&dmn, dbpath, logpath, daemon_args, env);
    ck_assert_msg(rc == 0, "tripwattd did not start (log %s)", logpath);
}

static void setup(void)
{
    ck_assert_int_eq(tw_tmpdir(tmp, sizeof tmp), 0);
    snprintf(dbpath, sizeof dbpath, "%s/db/tripwatt.db", tmp);
    snprintf(logpath, sizeof logpath, "%s/daemon.log", tmp);
    start_daemon(NULL);
}

static void teardown(void)
{
    if (dmn.pid > 0) {
        int rc = tw_daemon_stop(&dmn, 15);
        if (rc != 0) {
            fprintf(stderr, "tripwattd exit status %d; log:\n", rc);
            char *argv[] = {"/bin/cat", logpath, NULL};
            tw_run(argv, NULL, 0, NULL);
        }
        ck_assert_msg(rc == 0, "tripwattd exited %d on SIGTERM", rc);
    }
    tw_rmdir(tmp);
}

/* ---- helpers ----------------------------------------------------------- */

static long req(const char *method, const char *path, const char *ctype, const void *body,
                size_t len, cJSON **json)
{
    char url[512];
    tw_http_resp r;
    snprintf(url, sizeof url, "%s%s", dmn.url, path);
    long st = tw_http(method, url, ctype, body, len, NULL, 0, &r);
    if (json)
        *json = r.body.len ? cJSON_ParseWithLength(r.body.data, r.body.len) : NULL;
    tw_http_resp_free(&r);
    return st;
}

static double num(const cJSON *o, const char *key)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
    ck_assert_msg(cJSON_IsNumber(v), "no number %s", key);
    return v->valuedouble;
}

static const char *str(const cJSON *o, const char *key)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
    ck_assert_msg(cJSON_IsString(v), "no string %s", key);
    return v->valuestring;
}

static long long job_id_of(const cJSON *o)
{
    return (long long)num(cJSON_GetObjectItemCaseSensitive(o, "job"), "id");
}

/* Post a trip; OUT trip id and job id; returns the status. */
static long upload(const char *query, const char *ctype, const tw_bytes *body, long long *trip,
                   long long *job)
{
    char path[256];
    cJSON *j = NULL;
    snprintf(path, sizeof path, "/v1/trips%s", query);
    long st = req("POST", path, ctype, body->data, body->len, &j);
    if ((st == 201 || st == 200) && j) {
        *trip = (long long)num(j, "id");
        *job = job_id_of(j);
    }
    cJSON_Delete(j);
    return st;
}

/* Same structure and numbers (exactly: the daemon and the CLI run one
 * pipeline on the same bits and print with the same printer). */
static void assert_json_same(const cJSON *a, const cJSON *b, const char *where)
{
    ck_assert_msg(a && b, "%s: missing", where);
    ck_assert_msg(a->type == b->type, "%s: types differ", where);
    if (cJSON_IsNumber(a)) {
        ck_assert_msg(a->valuedouble == b->valuedouble, "%s: %.17g != %.17g", where, a->valuedouble,
                      b->valuedouble);
    } else if (cJSON_IsString(a)) {
        ck_assert_str_eq(a->valuestring, b->valuestring);
    } else if (cJSON_IsObject(a) || cJSON_IsArray(a)) {
        ck_assert_int_eq(cJSON_GetArraySize(a), cJSON_GetArraySize(b));
        const cJSON *cb = b->child;
        for (const cJSON *ca = a->child; ca; ca = ca->next, cb = cb->next) {
            char w[256];
            snprintf(w, sizeof w, "%s.%s", where, ca->string ? ca->string : "[]");
            if (ca->string)
                ck_assert_str_eq(ca->string, cb->string);
            assert_json_same(ca, cb, w);
        }
    }
}

/* Metrics of `tripwatt simulate FILE --payload-kg 85 --json`. Caller deletes. */
static cJSON *offline_metrics(const char *file)
{
    char bin[512];
    tw_bytes out = {0};
    tw_bin("tripwatt", bin, sizeof bin);
    char *argv[] = {bin, "simulate", (char *)file, "--payload-kg", "85", "--json", NULL};
    ck_assert_int_eq(tw_run(argv, NULL, 0, &out), 0);
    cJSON *j = cJSON_ParseWithLength(out.data, out.len);
    tw_bytes_free(&out);
    ck_assert_ptr_nonnull(j);
    cJSON *m = cJSON_DetachItemFromObjectCaseSensitive(j, "metrics");
    cJSON_Delete(j);
    ck_assert_ptr_nonnull(m);
    return m;
}

/* GET /v1/trips/ID's metrics (detached; caller deletes). */
static cJSON *daemon_metrics(long long trip)
{
    char path[64];
    cJSON *t = NULL;
    snprintf(path, sizeof path, "/v1/trips/%lld", trip);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &t), 200);
    ck_assert_str_eq(str(t, "status"), "simulated");
    cJSON *m = cJSON_DetachItemFromObjectCaseSensitive(t, "metrics");
    cJSON_Delete(t);
    ck_assert(cJSON_IsObject(m));
    return m;
}

/* The CSV as a columnar JSON upload (interfaces.md section 1). */
static void csv_to_json(const tw_bytes *csv, tw_bytes *json)
{
    trip_raw raw;
    tw_error err;
    trip_raw_init(&raw);
    ck_assert_int_eq(tripio_parse_csv(csv->data, csv->len, &raw, &err), TW_OK);
    cJSON *o = cJSON_CreateObject();
    cJSON *s = cJSON_AddObjectToObject(o, "samples");
    ck_assert_ptr_nonnull(cJSON_AddStringToObject(o, "label", "json upload"));
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        if (!raw.ch[c])
            continue;
        cJSON *a = cJSON_AddArrayToObject(s, trip_channel_name((trip_channel)c));
        for (size_t i = 0; i < raw.n; i++) {
            char num_text[40];
            snprintf(num_text, sizeof num_text, "%.17g", raw.ch[c][i]); /* exact */
            ck_assert(cJSON_AddItemToArray(a, cJSON_CreateRaw(num_text)));
        }
    }
    char *text = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    json->data = text;
    json->len = strlen(text);
    trip_raw_free(&raw);
}

static long long trips_stored(void)
{
    cJSON *l = NULL;
    ck_assert_int_eq(req("GET", "/v1/trips?limit=1000", NULL, NULL, 0, &l), 200);
    long long n = cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(l, "items"));
    cJSON_Delete(l);
    return n;
}

/* ---- tests ------------------------------------------------------------- */

START_TEST(test_csv_and_json_match_offline)
{
    tw_bytes csv = {0}, csv2 = {0}, json = {0};
    char f1[600], f2[600];
    long long trip, job, trip2, job2, trip3, job3;
    ck_assert_int_eq(tw_synth("city", 10, 1, &csv), 0);
    ck_assert_int_eq(tw_synth("city", 10, 2, &csv2), 0);
    snprintf(f1, sizeof f1, "%s/a.csv", tmp);
    snprintf(f2, sizeof f2, "%s/b.csv", tmp);
    ck_assert_int_eq(tw_write_file(f1, csv.data, csv.len), 0);
    ck_assert_int_eq(tw_write_file(f2, csv2.data, csv2.len), 0);

    ck_assert_int_eq(upload("?vehicle=roam-air&payload_kg=85", "text/csv", &csv, &trip, &job), 201);
    csv_to_json(&csv2, &json);
    ck_assert_int_eq(upload("?payload_kg=85", "application/json", &json, &trip2, &job2), 201);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 30), 1);
    ck_assert_int_eq(tw_wait_job(dmn.url, job2, 30), 1);

    cJSON *a = daemon_metrics(trip), *b = offline_metrics(f1);
    assert_json_same(a, b, "metrics");
    cJSON_Delete(a);
    cJSON_Delete(b);
    a = daemon_metrics(trip2);
    b = offline_metrics(f2);
    assert_json_same(a, b, "metrics");
    cJSON_Delete(a);
    cJSON_Delete(b);

    /* the same bytes again: the existing trip */
    cJSON *d = NULL;
    ck_assert_int_eq(req("POST", "/v1/trips?vehicle=roam-air&payload_kg=85", "text/csv", csv.data,
                         csv.len, &d),
                     200);
    ck_assert(cJSON_IsTrue(cJSON_GetObjectItemCaseSensitive(d, "duplicate")));
    ck_assert_int_eq((long long)num(d, "id"), trip);
    cJSON_Delete(d);
    ck_assert_int_eq(upload("?payload_kg=85", "application/json", &json, &trip3, &job3), 200);
    ck_assert_int_eq(trip3, trip2);
    ck_assert_int_eq(trips_stored(), 2);

    /* the job's record */
    char path[64];
    cJSON *j = NULL;
    snprintf(path, sizeof path, "/v1/jobs/%lld", job);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &j), 200);
    ck_assert_str_eq(str(j, "kind"), "simulate");
    ck_assert_str_eq(str(j, "status"), "succeeded");
    ck_assert(num(j, "progress") == 1.0);
    ck_assert(cJSON_IsObject(cJSON_GetObjectItemCaseSensitive(j, "result")));
    ck_assert(cJSON_IsNull(cJSON_GetObjectItemCaseSensitive(j, "error")));
    cJSON_Delete(j);
    tw_bytes_free(&csv);
    tw_bytes_free(&csv2);
    free(json.data);
}
END_TEST

START_TEST(test_series)
{
    tw_bytes csv = {0};
    long long trip, job;
    char path[128], url[256];
    ck_assert_int_eq(tw_synth("city", 10, 3, &csv), 0);
    ck_assert_int_eq(upload("?payload_kg=85", "text/csv", &csv, &trip, &job), 201);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 30), 1);
    cJSON *m = daemon_metrics(trip);
    size_t n = (size_t)num(m, "samples");
    cJSON_Delete(m);
    ck_assert_uint_gt(n, 500);

    cJSON *s = NULL;
    snprintf(path, sizeof path, "/v1/trips/%lld/series", trip);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &s), 200);
    static const char *const cols[] = {"time_s", "speed_kmh", "slope_deg", "p_measured_w",
                                       "p_simulated_w", "motor_rpm", "motor_torque_nm"};
    for (size_t k = 0; k < 7; k++) {
        const cJSON *a = cJSON_GetObjectItemCaseSensitive(s, cols[k]);
        ck_assert_msg(cJSON_IsArray(a), "no %s", cols[k]);
        ck_assert_int_eq((size_t)cJSON_GetArraySize(a), n);
    }
    ck_assert(num(s, "n") == (double)n);
    ck_assert(cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(s, "time_s"), 1)->valuedouble == 1.0);
    cJSON_Delete(s);

    snprintf(path, sizeof path, "/v1/trips/%lld/series?step=10", trip);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &s), 200);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(s, "speed_kmh")),
                     (int)((n - 1) / 10 + 1));
    ck_assert(cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(s, "time_s"), 1)->valuedouble == 10.0);
    cJSON_Delete(s);

    tw_http_resp r;
    snprintf(url, sizeof url, "%s/v1/trips/%lld/series", dmn.url, trip);
    ck_assert_int_eq(tw_http("GET", url, NULL, NULL, 0, "text/csv", 0, &r), 200);
    ck_assert_ptr_nonnull(strstr(r.content_type, "text/csv"));
    static const char header[] =
        "time_s,speed_kmh,slope_deg,p_measured_w,p_simulated_w,motor_rpm,motor_torque_nm\n";
    ck_assert_int_eq(strncmp(r.body.data, header, sizeof header - 1), 0);
    size_t lines = 0;
    for (size_t i = 0; i < r.body.len; i++)
        lines += r.body.data[i] == '\n';
    ck_assert_uint_eq(lines, n + 1);
    tw_http_resp_free(&r);

    ck_assert_int_eq(req("GET", "/v1/trips/999/series", NULL, NULL, 0, NULL), 404);
    snprintf(path, sizeof path, "/v1/trips/%lld/series?step=0", trip);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, NULL), 400);
    tw_bytes_free(&csv);
}
END_TEST

/* ---- malformed uploads: a table of cases ----------------------------------- */

typedef enum mutation { M_BAD_CELL, M_RAGGED, M_NO_TIME, M_NAN, M_EMPTY, M_NONE } mutation;

typedef struct bad_case {
    const char *name;
    mutation mut;
    const char *ctype;
    int chunked;
    int too_large;       /* pad the body past the 1 MiB cap */
    long status;
    const char *code;
    int line_offset;     /* expected line: 0 the header's, k the k-th data line's;
                            -1 not checked, -2 line 1 */
    const char *column;  /* expected details.column, NULL: not checked */
} bad_case;

static const bad_case bad_cases[] = {
    {"bad cell", M_BAD_CELL, "text/csv", 0, 0, 400, "malformed_input", 5, "lon"},
    {"bad cell, chunked", M_BAD_CELL, "text/csv", 1, 0, 400, "malformed_input", 5, "lon"},
    {"ragged row", M_RAGGED, "text/csv", 0, 0, 400, "malformed_input", 7, NULL},
    {"missing time column", M_NO_TIME, "text/csv", 0, 0, 400, "malformed_input", 0, "time"},
    {"NaN", M_NAN, "text/csv", 0, 0, 400, "malformed_input", 9, "bat_current_a"},
    {"empty", M_EMPTY, "text/csv", 0, 0, 400, "malformed_input", -2, NULL},
    {"wrong content type", M_NONE, "text/plain", 0, 0, 415, "unsupported_media_type", -1, NULL},
    {"too large", M_NONE, "text/csv", 0, 1, 413, "too_large", -1, NULL},
    {"too large, chunked", M_NONE, "text/csv", 1, 1, 413, "too_large", -1, NULL},
};

/* Lines of text (OUT, pointers into a copy the caller frees via *copy). */
static size_t split_lines(const tw_bytes *b, char **copy, char ***lines)
{
    size_t n = 0, cap = 1024;
    *copy = strdup(b->data);
    *lines = malloc(cap * sizeof **lines);
    for (char *p = *copy, *nl; p && *p; p = nl ? nl + 1 : NULL) {
        nl = strchr(p, '\n');
        if (nl)
            *nl = '\0';
        if (n == cap)
            *lines = realloc(*lines, (cap *= 2) * sizeof **lines);
        (*lines)[n++] = p;
    }
    return n;
}

/* Cell k of line replaced by (or, when rep is NULL, dropped from) text. */
static void put_line(tw_bytes *out, const char *line, int k, const char *rep, int drop_first)
{
    char buf[4096];
    size_t o = 0;
    int cell = 0;
    const char *p = line;
    for (;;) {
        const char *c = strchr(p, ',');
        size_t len = c ? (size_t)(c - p) : strlen(p);
        int skip = (drop_first && cell == 0) || (!rep && k == cell && k >= 0);
        if (!skip) {
            if (o && buf[o - 1] != '\0' && !(drop_first && cell == 1) && o > 0)
                buf[o++] = ',';
            const char *src = (rep && cell == k) ? rep : p;
            size_t sl = (rep && cell == k) ? strlen(rep) : len;
            memcpy(buf + o, src, sl);
            o += sl;
        }
        if (!c)
            break;
        p = c + 1;
        cell++;
    }
    buf[o++] = '\n';
    size_t old = out->len;
    out->data = realloc(out->data, old + o + 1);
    memcpy(out->data + old, buf, o);
    out->len = old + o;
    out->data[out->len] = '\0';
}

START_TEST(test_malformed_uploads)
{
    tw_bytes csv = {0};
    char *copy;
    char **lines;
    ck_assert_int_eq(tw_synth("city", 10, 4, &csv), 0);
    size_t nl = split_lines(&csv, &copy, &lines);
    size_t h = 0; /* 0-based index of the header line */
    while (h < nl && lines[h][0] == '#')
        h++;
    ck_assert_uint_lt(h + 20, nl);
    ck_assert_int_eq(strncmp(lines[h], "time,lat,lon", 12), 0);
    size_t d0 = h + 1; /* first data line: comments may follow the header */
    while (d0 < nl && lines[d0][0] == '#')
        d0++;
    ck_assert_uint_lt(d0 + 20, nl);
    for (size_t c = 0; c < sizeof bad_cases / sizeof bad_cases[0]; c++) {
        const bad_case *bc = &bad_cases[c];
        tw_bytes body = {0};
        if (bc->mut != M_EMPTY) {
            for (size_t i = 0; i < nl; i++) {
                size_t row = i >= d0 ? i - d0 + 1 : 0; /* 1 = first data line */
                if (lines[i][0] == '#') {
                    put_line(&body, lines[i], -1, NULL, 0); /* comments verbatim */
                } else if (bc->mut == M_NO_TIME) {
                    put_line(&body, lines[i], -1, NULL, 1);
                } else if (bc->mut == M_BAD_CELL && row == 5) {
                    put_line(&body, lines[i], 2, "abc", 0);
                } else if (bc->mut == M_RAGGED && row == 7) {
                    put_line(&body, lines[i], 6, NULL, 0);
                } else if (bc->mut == M_NAN && row == 9) {
                    put_line(&body, lines[i], 6, "NaN", 0);
                } else {
                    put_line(&body, lines[i], -1, NULL, 0);
                }
            }
        }
        if (bc->too_large)
            while (body.len <= (1u << 20))
                for (size_t i = h + 1; i < nl; i++)
                    put_line(&body, lines[i], -1, NULL, 0);
        char url[256];
        tw_http_resp r;
        snprintf(url, sizeof url, "%s/v1/trips?vehicle=roam-air", dmn.url);
        long st = tw_http("POST", url, bc->ctype, body.data ? body.data : "", body.len, NULL,
                          bc->chunked, &r);
        ck_assert_msg(st == bc->status, "%s: status %ld, want %ld: %s", bc->name, st, bc->status,
                      r.body.data);
        cJSON *j = cJSON_ParseWithLength(r.body.data, r.body.len);
        const cJSON *e = cJSON_GetObjectItemCaseSensitive(j, "error");
        ck_assert_msg(cJSON_IsObject(e), "%s: no error object", bc->name);
        ck_assert_msg(strcmp(str(e, "code"), bc->code) == 0, "%s: code %s", bc->name, str(e, "code"));
        ck_assert(cJSON_IsString(cJSON_GetObjectItemCaseSensitive(e, "message")));
        const cJSON *d = cJSON_GetObjectItemCaseSensitive(e, "details");
        ck_assert_msg(cJSON_IsObject(d), "%s: no details", bc->name);
        if (bc->line_offset >= 0 || bc->line_offset == -2) {
            /* the header's line for header errors, else the data line's */
            long want = bc->line_offset == -2  ? 1
                        : bc->line_offset == 0 ? (long)h + 1
                                               : (long)d0 + bc->line_offset;
            ck_assert_msg(num(d, "line") == (double)want, "%s: line %g, want %ld", bc->name,
                          num(d, "line"), want);
        }
        if (bc->column)
            ck_assert_msg(strcmp(str(d, "column"), bc->column) == 0, "%s: column %s", bc->name,
                          str(d, "column"));
        cJSON_Delete(j);
        tw_http_resp_free(&r);
        tw_bytes_free(&body);
        ck_assert_msg(trips_stored() == 0, "%s: something was stored", bc->name);
    }
    /* a bad JSON upload and a bad query are refused too, storing nothing */
    const char *bad_json = "{\"samples\": {\"time\": [0, 1, 2], \"speed_kmh\": [1, 2]}}";
    ck_assert_int_eq(req("POST", "/v1/trips", "application/json", bad_json, strlen(bad_json), NULL),
                     400);
    ck_assert_int_eq(req("POST", "/v1/trips?payload_kg=-3", "text/csv", csv.data, csv.len, NULL), 400);
    cJSON *j = NULL;
    ck_assert_int_eq(req("POST", "/v1/trips?vehicle=ghost", "text/csv", csv.data, csv.len, &j), 404);
    ck_assert_str_eq(str(cJSON_GetObjectItemCaseSensitive(j, "error"), "code"), "vehicle_not_found");
    cJSON_Delete(j);
    ck_assert_int_eq(trips_stored(), 0);
    free(lines);
    free(copy);
    tw_bytes_free(&csv);
}
END_TEST

START_TEST(test_restart_keeps_everything)
{
    tw_bytes csv = {0};
    long long trip, job;
    char path[64];
    cJSON *before = NULL, *after = NULL;
    ck_assert_int_eq(tw_synth("highway", 5, 5, &csv), 0);
    ck_assert_int_eq(upload("?payload_kg=70&label=commute", "text/csv", &csv, &trip, &job), 201);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 30), 1);
    snprintf(path, sizeof path, "/v1/trips/%lld", trip);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &before), 200);
    ck_assert_int_eq(tw_daemon_stop(&dmn, 15), 0);
    start_daemon(NULL);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &after), 200);
    assert_json_same(before, after, "trip");
    ck_assert_str_eq(str(after, "label"), "commute");
    ck_assert(num(after, "payload_kg") == 70.0);
    cJSON_Delete(before);
    cJSON_Delete(after);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 1), 1);
    tw_bytes_free(&csv);
}
END_TEST

/* Start a daemon whose workers hold each job 20 s, upload, wait until the
 * job runs. OUT trip and job ids. */
static void start_slow_job(int seed, long long *trip, long long *job)
{
    static const char *const slow[] = {"TRIPWATT_TEST_JOB_DELAY_MS=20000", NULL};
    tw_bytes csv = {0};
    char path[64];
    ck_assert_int_eq(tw_daemon_stop(&dmn, 15), 0);
    start_daemon(slow);
    ck_assert_int_eq(tw_synth("city", 5, seed, &csv), 0);
    ck_assert_int_eq(upload("", "text/csv", &csv, trip, job), 201);
    snprintf(path, sizeof path, "/v1/jobs/%lld", *job);
    double t0 = tw_now_s();
    int running = 0;
    while (!running && tw_now_s() - t0 < 10) {
        cJSON *j = NULL;
        ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &j), 200);
        running = strcmp(str(j, "status"), "running") == 0;
        cJSON_Delete(j);
    }
    ck_assert(running);
    tw_bytes_free(&csv);
}

/* SIGTERM while a job runs: the daemon stops within 10 s, the job goes back
 * to the queue and completes after the restart. */
START_TEST(test_sigterm_requeues_running_job)
{
    long long trip, job;
    char path[64];
    start_slow_job(9, &trip, &job);
    double t0 = tw_now_s();
    ck_assert_int_eq(tw_daemon_stop(&dmn, 15), 0);
    ck_assert_msg(tw_now_s() - t0 < 10.0, "shutdown took %.1f s", tw_now_s() - t0);
    start_daemon(NULL);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 30), 1);
    cJSON *j = NULL;
    snprintf(path, sizeof path, "/v1/jobs/%lld", job);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &j), 200);
    ck_assert(num(j, "attempts") == 2.0);
    cJSON_Delete(j);
    cJSON_Delete(daemon_metrics(trip));
}
END_TEST

START_TEST(test_sigkill_job_resumes)
{
    tw_bytes csv = {0};
    long long trip, job;
    char path[64];
    start_slow_job(6, &trip, &job);
    snprintf(path, sizeof path, "/v1/jobs/%lld", job);
    tw_daemon_kill(&dmn); /* SIGKILL while the job runs */
    start_daemon(NULL);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 30), 1);
    cJSON *j = NULL;
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &j), 200);
    ck_assert(num(j, "attempts") == 2.0);
    cJSON_Delete(j);
    cJSON_Delete(daemon_metrics(trip));
    tw_bytes_free(&csv);
}
END_TEST

#define UPLOADERS 16

typedef struct uploader {
    const tw_bytes *body;
    long status;
    long long trip, job;
} uploader;

static void *uploader_main(void *arg)
{
    uploader *u = arg;
    u->status = upload("?payload_kg=85", "text/csv", u->body, &u->trip, &u->job);
    return NULL;
}

START_TEST(test_concurrent_uploads)
{
    tw_bytes bodies[UPLOADERS];
    uploader u[2 * UPLOADERS];
    pthread_t th[2 * UPLOADERS];
    for (int i = 0; i < UPLOADERS; i++)
        ck_assert_int_eq(tw_synth("city", 3, 100 + i, &bodies[i]), 0);
    /* every body twice, at once: each stored exactly once */
    for (int i = 0; i < 2 * UPLOADERS; i++) {
        u[i] = (uploader){.body = &bodies[i % UPLOADERS]};
        ck_assert_int_eq(pthread_create(&th[i], NULL, uploader_main, &u[i]), 0);
    }
    for (int i = 0; i < 2 * UPLOADERS; i++)
        pthread_join(th[i], NULL);
    int created = 0, dups = 0;
    for (int i = 0; i < 2 * UPLOADERS; i++) {
        ck_assert_msg(u[i].status == 201 || u[i].status == 200, "upload %d: %ld", i, u[i].status);
        created += u[i].status == 201;
        dups += u[i].status == 200;
    }
    ck_assert_int_eq(created, UPLOADERS);
    ck_assert_int_eq(dups, UPLOADERS);
    for (int i = 0; i < UPLOADERS; i++) {
        ck_assert_int_eq(u[i].trip, u[i + UPLOADERS].trip);
        for (int k = 0; k < i; k++)
            ck_assert_int_ne(u[i].trip, u[k].trip);
    }
    ck_assert_int_eq(trips_stored(), UPLOADERS);
    for (int i = 0; i < UPLOADERS; i++)
        ck_assert_int_eq(tw_wait_job(dmn.url, u[i].job, 60), 1);
    for (int i = 0; i < UPLOADERS; i++)
        tw_bytes_free(&bodies[i]);
}
END_TEST

START_TEST(test_other_routes)
{
    cJSON *j = NULL;
    tw_bytes csv = {0};
    long long trip, job;
    char path[128];
    /* vehicles: the default, a new one, a new version */
    ck_assert_int_eq(req("GET", "/v1/vehicles/roam-air", NULL, NULL, 0, &j), 200);
    ck_assert(num(j, "version") == 1.0);
    cJSON_ReplaceItemInObjectCaseSensitive(j, "id", cJSON_CreateString("roam-heavy"));
    cJSON_ReplaceItemInObjectCaseSensitive(j, "curb_mass_kg", cJSON_CreateNumber(200));
    char *text = cJSON_PrintUnformatted(j);
    cJSON_Delete(j);
    ck_assert_int_eq(req("POST", "/v1/vehicles", "application/json", text, strlen(text), &j), 201);
    ck_assert_str_eq(str(j, "id"), "roam-heavy");
    ck_assert(num(j, "version") == 1.0);
    ck_assert(num(j, "curb_mass_kg") == 200.0);
    cJSON_Delete(j);
    ck_assert_int_eq(req("POST", "/v1/vehicles", "application/json", text, strlen(text), &j), 201);
    ck_assert(num(j, "version") == 2.0);
    cJSON_Delete(j);
    free(text);
    ck_assert_int_eq(req("POST", "/v1/vehicles", "application/json", "{\"id\":\"x\",\"nope\":1}", 20,
                         NULL),
                     400);
    ck_assert_int_eq(req("GET", "/v1/vehicles", NULL, NULL, 0, &j), 200);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(j, "items")), 2);
    cJSON_Delete(j);
    ck_assert_int_eq(req("GET", "/v1/vehicles/ghost", NULL, NULL, 0, NULL), 404);

    /* a trip on the new vehicle; re-simulate; fleet summary; delete */
    ck_assert_int_eq(tw_synth("city", 5, 7, &csv), 0);
    ck_assert_int_eq(upload("?vehicle=roam-heavy&payload_kg=85", "text/csv", &csv, &trip, &job), 201);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 30), 1);
    snprintf(path, sizeof path, "/v1/trips/%lld/simulate", trip);
    ck_assert_int_eq(req("POST", path, NULL, NULL, 0, &j), 202);
    ck_assert_str_eq(str(cJSON_GetObjectItemCaseSensitive(j, "job"), "status"), "queued");
    long long job2 = job_id_of(j);
    cJSON_Delete(j);
    ck_assert_int_gt(job2, job);
    ck_assert_int_eq(tw_wait_job(dmn.url, job2, 30), 1);
    snprintf(path, sizeof path, "/v1/trips/%lld", trip);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, &j), 200);
    ck_assert(num(j, "vehicle_version") == 2.0);
    ck_assert(num(cJSON_GetObjectItemCaseSensitive(j, "job"), "id") == (double)job2);
    ck_assert(cJSON_IsArray(cJSON_GetObjectItemCaseSensitive(j, "warnings")));
    cJSON_Delete(j);

    ck_assert_int_eq(req("GET", "/v1/fleet/summary", NULL, NULL, 0, &j), 200);
    const cJSON *g = cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(j, "groups"), 0);
    ck_assert_str_eq(str(g, "vehicle"), "roam-heavy");
    ck_assert(num(g, "trips") == 1.0);
    ck_assert(num(cJSON_GetObjectItemCaseSensitive(g, "wh_per_km"), "simulated") > 0);
    cJSON_Delete(j);
    ck_assert_int_eq(req("GET", "/v1/fleet/summary?group_by=day", NULL, NULL, 0, &j), 200);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(j, "groups")), 1);
    cJSON_Delete(j);
    ck_assert_int_eq(req("GET", "/v1/fleet/summary?group_by=week", NULL, NULL, 0, NULL), 400);
    ck_assert_int_eq(req("GET", "/v1/trips?vehicle=roam-heavy&since=2000-01-01T00:00:00Z", NULL,
                         NULL, 0, &j),
                     200);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(j, "items")), 1);
    cJSON_Delete(j);
    ck_assert_int_eq(req("GET", "/v1/trips?vehicle=roam-air", NULL, NULL, 0, &j), 200);
    ck_assert_int_eq(cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(j, "items")), 0);
    cJSON_Delete(j);

    ck_assert_int_eq(req("DELETE", path, NULL, NULL, 0, NULL), 204);
    ck_assert_int_eq(req("GET", path, NULL, NULL, 0, NULL), 404);
    ck_assert_int_eq(req("DELETE", path, NULL, NULL, 0, NULL), 404);

    /* the edges of the router */
    ck_assert_int_eq(req("GET", "/v1/nothing", NULL, NULL, 0, &j), 404);
    ck_assert_str_eq(str(cJSON_GetObjectItemCaseSensitive(j, "error"), "code"), "not_found");
    cJSON_Delete(j);
    ck_assert_int_eq(req("PUT", "/v1/trips", NULL, NULL, 0, NULL), 405);
    ck_assert_int_eq(req("GET", "/v1/jobs/abc", NULL, NULL, 0, NULL), 404);
    ck_assert_int_eq(req("GET", "/v1/openapi.json", NULL, NULL, 0, &j), 200);
    ck_assert_str_eq(str(j, "openapi"), "3.1.0");
    cJSON_Delete(j);
    char url[128];
    tw_http_resp r;
    snprintf(url, sizeof url, "%s/metrics", dmn.url);
    ck_assert_int_eq(tw_http("GET", url, NULL, NULL, 0, NULL, 0, &r), 200);
    ck_assert_ptr_nonnull(strstr(r.body.data, "tripwatt_http_requests_total{route=\"trips_post\",status=\"201\"} 1"));
    ck_assert_ptr_nonnull(strstr(r.body.data, "tripwatt_trips_stored 0"));
    ck_assert_ptr_nonnull(strstr(r.body.data, "tripwatt_jobs{state=\"succeeded\"} 2"));
    ck_assert_ptr_nonnull(strstr(r.body.data, "tripwatt_http_request_duration_seconds_bucket"));
    tw_http_resp_free(&r);
    tw_bytes_free(&csv);
}
END_TEST

/* The client commands of bin/tripwatt against the daemon. */
START_TEST(test_client_commands)
{
    char bin[512], file[600], bad[600];
    tw_bytes csv = {0}, out = {0};
    ck_assert_int_eq(tw_synth("city", 3, 8, &csv), 0);
    snprintf(file, sizeof file, "%s/c.csv", tmp);
    snprintf(bad, sizeof bad, "%s/bad.csv", tmp);
    ck_assert_int_eq(tw_write_file(file, csv.data, csv.len), 0);
    ck_assert_int_eq(tw_write_file(bad, "time,speed_kmh\n0,1\n1,x\n", 23), 0);
    tw_bin("tripwatt", bin, sizeof bin);
    char *up[] = {bin, "upload", file, "--payload-kg", "85", "--server", dmn.url, NULL};
    ck_assert_int_eq(tw_run(up, NULL, 0, &out), 0);
    cJSON *j = cJSON_ParseWithLength(out.data, out.len);
    char id[32];
    snprintf(id, sizeof id, "%.0f", num(cJSON_GetObjectItemCaseSensitive(j, "job"), "id"));
    cJSON_Delete(j);
    tw_bytes_free(&out);
    char *wait[] = {bin, "job", id, "--wait", "--server", dmn.url, NULL};
    ck_assert_int_eq(tw_run(wait, NULL, 0, NULL), 0);
    char *series[] = {bin, "series", "1", "--csv", "--server", dmn.url, NULL};
    ck_assert_int_eq(tw_run(series, NULL, 0, &out), 0);
    ck_assert_int_eq(strncmp(out.data, "time_s,", 7), 0);
    tw_bytes_free(&out);
    char *badup[] = {bin, "upload", bad, "--server", dmn.url, NULL};
    ck_assert_int_eq(tw_run(badup, NULL, 0, NULL), 2);
    char *missing[] = {bin, "trip", "999", "--server", dmn.url, NULL};
    ck_assert_int_eq(tw_run(missing, NULL, 0, NULL), 2);
    char *fleet[] = {bin, "fleet", "--group-by", "day", "--server", dmn.url, NULL};
    ck_assert_int_eq(tw_run(fleet, NULL, 0, NULL), 0);
    tw_bytes_free(&csv);
}
END_TEST

static Suite *e2e_suite(void)
{
    Suite *s = suite_create("e2e");
    TCase *tc = tcase_create("daemon");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 90);
    tcase_add_test(tc, test_csv_and_json_match_offline);
    tcase_add_test(tc, test_series);
    tcase_add_test(tc, test_malformed_uploads);
    tcase_add_test(tc, test_restart_keeps_everything);
    tcase_add_test(tc, test_sigkill_job_resumes);
    tcase_add_test(tc, test_sigterm_requeues_running_job);
    tcase_add_test(tc, test_concurrent_uploads);
    tcase_add_test(tc, test_other_routes);
    tcase_add_test(tc, test_client_commands);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(e2e_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
