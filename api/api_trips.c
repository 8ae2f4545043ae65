/*
 * api_trips.c - /v1/trips: upload (streamed: the CSV parser and SHA-256 see
 * each chunk as it arrives; the one body buffer keeps the raw bytes for
 * storage), list, get, series, delete, re-simulate.
 */
#include <ctype.h>
#include <math.h>
#include <openssl/evp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_internal.h"
#include "store_jobs.h"
#include "store_results.h"
#include "store_trips.h"
#include "store_vehicles.h"
#include "tripio.h"

#define API_PAYLOAD_MAX_KG 2000.0 /* accepted payload_kg: 0 .. this */
#define API_LIST_DEFAULT 50

/* Streaming state of one upload (req->upload). */
typedef struct api_upload {
    char ctype[STORE_CTYPE_MAX];  /* "text/csv" | "application/json" */
    tripio_csv *csv;              /* CSV only */
    EVP_MD_CTX *sha;              /* SHA-256 of the raw bytes so far */
} api_upload;

/* 0 when id is a usable vehicle id: 1..63 of [A-Za-z0-9._-]. */
static int api_vehicle_id_ok(const char *id)
{
    size_t n = strlen(id);
    if (n == 0 || n >= VEHICLE_ID_MAX)
        return -1;
    for (size_t i = 0; i < n; i++)
        if (!isalnum((unsigned char)id[i]) && id[i] != '-' && id[i] != '_' && id[i] != '.')
            return -1;
    return 0;
}

static void api_bad_param(api_response *res, const char *name, const char *message)
{
    cJSON *d = cJSON_CreateObject();
    if (d && !cJSON_AddStringToObject(d, "parameter", name)) {
        cJSON_Delete(d);
        d = NULL;
    }
    api_error(res, 400, "invalid_argument", message, d);
}

/* Check the query of an upload; 1 and res decided when it is wrong. */
static int api_upload_check_query(api_req *req, api_response *res)
{
    const char *v = api_query(req, "vehicle");
    const char *p = api_query(req, "payload_kg");
    const char *l = api_query(req, "label");
    double kg;
    if (v && api_vehicle_id_ok(v) != 0) {
        api_bad_param(res, "vehicle", "vehicle must be 1..63 characters of A-Z a-z 0-9 . _ -");
        return 1;
    }
    if (p && (api_parse_number(p, &kg) != 0 || kg < 0 || kg > API_PAYLOAD_MAX_KG)) {
        api_bad_param(res, "payload_kg", "payload_kg must be a number from 0 to 2000");
        return 1;
    }
    if (l && strlen(l) >= STORE_LABEL_MAX) {
        api_bad_param(res, "label", "label must be shorter than 256 bytes");
        return 1;
    }
    return 0;
}

int api_trips_upload_begin(api_req *req, api_response *res)
{
    char mt[STORE_CTYPE_MAX];
    api_media_type(api_header(req, "Content-Type"), mt, sizeof mt);
    if (strcmp(mt, "text/csv") != 0 && strcmp(mt, "application/json") != 0) {
        cJSON *d = cJSON_CreateObject();
        cJSON *acc = d ? cJSON_AddArrayToObject(d, "accepted") : NULL;
        if (!acc || !cJSON_AddItemToArray(acc, cJSON_CreateString("text/csv")) ||
            !cJSON_AddItemToArray(acc, cJSON_CreateString("application/json")) ||
            !cJSON_AddStringToObject(d, "content_type", mt)) {
            cJSON_Delete(d);
            d = NULL;
        }
        api_error(res, 415, "unsupported_media_type",
                  "Content-Type must be text/csv or application/json", d);
        return 1;
    }
    if (api_upload_check_query(req, res))
        return 1;
    api_upload *u = calloc(1, sizeof *u);
    if (!u)
        goto out_nomem;
    req->upload = u;
    memcpy(u->ctype, mt, sizeof u->ctype);
    u->sha = EVP_MD_CTX_new();
    if (!u->sha || EVP_DigestInit_ex(u->sha, EVP_sha256(), NULL) != 1)
        goto out_nomem;
    if (strcmp(mt, "text/csv") == 0 && tripio_csv_new(&u->csv) != TW_OK)
        goto out_nomem;
    return 0;
out_nomem:
    api_error(res, 503, "out_of_memory", "cannot start the upload", NULL);
    return 1;
}

int api_trips_upload_chunk(api_req *req, const char *data, size_t len, api_response *res)
{
    api_upload *u = req->upload;
    tw_error err;
    tw_error_clear(&err);
    if (EVP_DigestUpdate(u->sha, data, len) != 1) {
        api_error(res, 500, "internal_error", "SHA-256 failed", NULL);
        return 1;
    }
    if (u->csv) {
        tw_status st = tripio_csv_feed(u->csv, data, len, &err);
        if (st != TW_OK) {
            api_error_tw(res, st, &err);
            return 1;
        }
    }
    return 0;
}

void api_trips_upload_release(api_req *req)
{
    api_upload *u = req->upload;
    if (!u)
        return;
    tripio_csv_free(u->csv);
    EVP_MD_CTX_free(u->sha);
    free(u);
    req->upload = NULL;
}

/* Earliest finite time of an absolute-time log (OUT *t0); 0 when found. */
static int api_trip_t0(const trip_raw *raw, double *t0)
{
    const double *t = raw->ch[TRIP_CH_TIME];
    int found = 0;
    if (!raw->time_absolute || !t)
        return -1;
    for (size_t i = 0; i < raw->n; i++)
        if (isfinite(t[i]) && (!found || t[i] < *t0)) {
            *t0 = t[i];
            found = 1;
        }
    return found ? 0 : -1;
}

/* {"id": job, "status": ...} under name. 0 ok. */
static int api_add_job_ref(cJSON *obj, int64_t job_id, const char *status)
{
    cJSON *j = cJSON_AddObjectToObject(obj, "job");
    if (!j)
        return -1;
    if (job_id <= 0)
        return cJSON_AddNullToObject(j, "id") && cJSON_AddNullToObject(j, "status") ? 0 : -1;
    return cJSON_AddNumberToObject(j, "id", (double)job_id) &&
                   cJSON_AddStringToObject(j, "status", status)
               ? 0
               : -1;
}

void api_trips_post(api_req *req, api_response *res)
{
    api_upload *u = req->upload;
    trip_raw raw;
    trip_meta meta;
    tw_error err;
    tw_status st;
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int md_len = 0;
    char sha_hex[STORE_SHA256_HEX];
    int64_t trip_id = 0, job_id = 0;
    int duplicate = 0;
    trip_raw_init(&raw);
    memset(&meta, 0, sizeof meta);
    meta.payload_kg = NAN;
    tw_error_clear(&err);

    if (req->body.len == 0) {
        api_error_tw(res, tw_error_set(&err, TW_EPARSE, 1, NULL, "empty upload: no header line"),
                     &err);
        return;
    }
    if (u->csv) {
        st = tripio_csv_finish(u->csv, &raw, &err);
        tripio_csv_free(u->csv);
        u->csv = NULL;
    } else {
        st = tripio_parse_json(req->body.data, req->body.len, &raw, &meta, &err);
    }
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        goto out_raw;
    }
    if (raw.n == 0) {
        api_error_tw(res, tw_error_set(&err, TW_ENODATA, 1, NULL, "no samples"), &err);
        goto out_raw;
    }
    if (EVP_DigestFinal_ex(u->sha, md, &md_len) != 1 || md_len != 32) {
        api_error(res, 500, "internal_error", "SHA-256 failed", NULL);
        goto out_raw;
    }
    for (unsigned i = 0; i < md_len; i++)
        snprintf(sha_hex + 2 * i, 3, "%02x", md[i]);

    const char *vq = api_query(req, "vehicle");
    const char *pq = api_query(req, "payload_kg");
    const char *lq = api_query(req, "label");
    const char *veh_id = vq ? vq : meta.vehicle[0] ? meta.vehicle : STORE_DEFAULT_VEHICLE_ID;
    double payload_kg = meta.payload_kg;
    if (pq && api_parse_number(pq, &payload_kg) != 0)
        payload_kg = NAN; /* checked at begin */
    if (api_vehicle_id_ok(veh_id) != 0) {
        api_bad_param(res, "vehicle", "vehicle must be 1..63 characters of A-Z a-z 0-9 . _ -");
        goto out_raw;
    }
    if (isfinite(payload_kg) && (payload_kg < 0 || payload_kg > API_PAYLOAD_MAX_KG)) {
        api_bad_param(res, "payload_kg", "payload_kg must be a number from 0 to 2000");
        goto out_raw;
    }
    store_trip_new t = {
        .vehicle_id = veh_id,
        .payload_kg = payload_kg,
        .label = lq ? lq : meta.label,
        .content_type = u->ctype,
        .raw = req->body.data,
        .raw_len = req->body.len,
        .sha256_hex = sha_hex,
        .samples = raw.n,
        .now_s = store_now_s(),
    };
    t.has_t0 = api_trip_t0(&raw, &t.t0_epoch_s) == 0;
    st = store_trip_insert(req->db, &t, &trip_id, &job_id, &duplicate, &err);
    if (st == TW_ENOENT) {
        cJSON *d = cJSON_CreateObject();
        if (d && !cJSON_AddStringToObject(d, "vehicle", veh_id)) {
            cJSON_Delete(d);
            d = NULL;
        }
        api_error(res, 404, "vehicle_not_found", err.message, d);
        goto out_raw;
    }
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        goto out_raw;
    }
    {
        char job_status[16] = "queued";
        int64_t samples = (int64_t)raw.n;
        if (duplicate) {
            store_trip old;
            if (store_trip_get(req->db, trip_id, &old, &err) == TW_OK) {
                snprintf(job_status, sizeof job_status, "%s", old.job_status);
                samples = old.samples;
                store_trip_cleanup(&old);
            }
        }
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddNumberToObject(o, "id", (double)trip_id) ||
            !cJSON_AddNumberToObject(o, "samples", (double)samples) ||
            !cJSON_AddBoolToObject(o, "duplicate", duplicate) ||
            !cJSON_AddStringToObject(o, "sha256", sha_hex) ||
            api_add_job_ref(o, job_id, job_status) != 0) {
            cJSON_Delete(o);
            api_error(res, 503, "out_of_memory", "out of memory", NULL);
            goto out_raw;
        }
        snprintf(res->location, sizeof res->location, "/v1/trips/%lld", (long long)trip_id);
        api_json(res, duplicate ? 200 : 201, o);
    }
    if (!duplicate)
        api_jobs_queued(req->app);
out_raw:
    trip_raw_free(&raw);
}

/* The JSON of a trip (full: with metrics and warnings; else the listing
 * form with headline metrics). OUT *out. */
static tw_status api_trip_json(const store_trip *t, int full, cJSON **out)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return TW_ENOMEM;
    if (!cJSON_AddNumberToObject(o, "id", (double)t->id) ||
        !cJSON_AddStringToObject(o, "vehicle", t->vehicle_id) ||
        !(t->vehicle_version > 0 ? cJSON_AddNumberToObject(o, "vehicle_version", t->vehicle_version)
                                 : cJSON_AddNullToObject(o, "vehicle_version")) ||
        api_add_number(o, "payload_kg", t->payload_kg) != 0 ||
        !cJSON_AddStringToObject(o, "label", t->label) ||
        !cJSON_AddStringToObject(o, "status", t->status) ||
        !cJSON_AddNumberToObject(o, "samples", (double)t->samples) ||
        api_add_time(o, "created_at", t->created_at_s) != 0 ||
        api_add_time(o, "started_at", t->started_at_s) != 0 ||
        api_add_job_ref(o, t->job_id, t->job_status) != 0)
        goto out_delete;
    if (full) {
        if (!cJSON_AddStringToObject(o, "content_type", t->content_type) ||
            !cJSON_AddNumberToObject(o, "bytes", (double)t->raw_bytes) ||
            !cJSON_AddStringToObject(o, "sha256", t->sha256_hex) ||
            api_add_time(o, "first_sample_at", t->has_t0 ? t->t0_epoch_s : NAN) != 0 ||
            api_add_raw(o, "warnings", t->warnings_json ? t->warnings_json : "[]") != 0 ||
            api_add_raw(o, "metrics", t->metrics_json) != 0)
            goto out_delete;
    } else if (isnan(t->distance_km)) {
        if (!cJSON_AddNullToObject(o, "metrics"))
            goto out_delete;
    } else {
        cJSON *m = cJSON_AddObjectToObject(o, "metrics");
        cJSON *w = m ? cJSON_AddObjectToObject(m, "wh_per_km") : NULL;
        if (!w || api_add_number(m, "distance_km", t->distance_km) != 0 ||
            api_add_number(m, "duration_s", t->duration_s) != 0 ||
            api_add_number(w, "simulated", t->sim_wh_per_km) != 0 ||
            api_add_number(w, "measured", t->meas_wh_per_km) != 0 ||
            api_add_number(w, "error_pct", t->error_pct) != 0)
            goto out_delete;
    }
    *out = o;
    return TW_OK;
out_delete:
    cJSON_Delete(o);
    return TW_ENOMEM;
}

/* The {id} of the path as a trip id; 404 decided on a bad one. 0 ok. */
static int api_trip_id(api_req *req, api_response *res, int64_t *id)
{
    if (api_parse_id(req->params[0], id) != 0) {
        api_error(res, 404, "not_found", "no such trip", NULL);
        return -1;
    }
    return 0;
}

void api_trips_get(api_req *req, api_response *res)
{
    int64_t id;
    store_trip t;
    tw_error err;
    cJSON *o = NULL;
    if (api_trip_id(req, res, &id) != 0)
        return;
    tw_status st = store_trip_get(req->db, id, &t, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    if (api_trip_json(&t, 1, &o) != TW_OK)
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
    else
        api_json(res, 200, o);
    store_trip_cleanup(&t);
}

typedef struct api_list_ctx {
    cJSON *items;
    int failed;
} api_list_ctx;

static int api_trips_list_one(void *ctx, const store_trip *t)
{
    api_list_ctx *c = ctx;
    cJSON *o;
    if (api_trip_json(t, 0, &o) != TW_OK || !cJSON_AddItemToArray(c->items, o)) {
        c->failed = 1;
        return 1;
    }
    return 0;
}

void api_trips_list(api_req *req, api_response *res)
{
    const char *v = api_query(req, "vehicle");
    const char *since = api_query(req, "since");
    const char *until = api_query(req, "until");
    const char *lim = api_query(req, "limit");
    const char *cur = api_query(req, "cursor");
    store_trip_filter f = {.vehicle_id = v, .since_s = NAN, .until_s = NAN, .limit = API_LIST_DEFAULT};
    double x;
    int64_t next = 0;
    tw_error err;
    if (since && api_parse_time(since, &f.since_s) != 0) {
        api_bad_param(res, "since", "since must be ISO 8601 or epoch seconds");
        return;
    }
    if (until && api_parse_time(until, &f.until_s) != 0) {
        api_bad_param(res, "until", "until must be ISO 8601 or epoch seconds");
        return;
    }
    if (lim) {
        if (api_parse_number(lim, &x) != 0 || x < 1 || x > 1000 || x != floor(x)) {
            api_bad_param(res, "limit", "limit must be an integer from 1 to 1000");
            return;
        }
        f.limit = (int)x;
    }
    if (cur && *cur && api_parse_id(cur, &f.cursor) != 0) {
        api_bad_param(res, "cursor", "cursor must be the next_cursor of a previous page");
        return;
    }
    cJSON *o = cJSON_CreateObject();
    api_list_ctx c = {.items = o ? cJSON_AddArrayToObject(o, "items") : NULL};
    if (!c.items) {
        cJSON_Delete(o);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    tw_status st = store_trip_list(req->db, &f, api_trips_list_one, &c, &next, &err);
    if (st != TW_OK) {
        cJSON_Delete(o);
        api_error_tw(res, st, &err);
        return;
    }
    char cbuf[32];
    snprintf(cbuf, sizeof cbuf, "%lld", (long long)next);
    if (c.failed || !(next ? cJSON_AddStringToObject(o, "next_cursor", cbuf)
                           : cJSON_AddNullToObject(o, "next_cursor"))) {
        cJSON_Delete(o);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    api_json(res, 200, o);
}

/* Write series columns every stride samples as JSON or CSV into b. */
static tw_status api_series_write(const store_series *sr, int64_t trip_id, size_t stride,
                                  int csv, api_buf *b)
{
    tw_status st = TW_OK;
    size_t m = sr->n ? (sr->n - 1) / stride + 1 : 0;
    if (csv) {
        for (int k = 0; st == TW_OK && k < PIPELINE_SERIES_COUNT; k++)
            st = api_buf_printf(b, "%s%s", k ? "," : "", pipeline_series_name(k));
        if (st == TW_OK)
            st = api_buf_add(b, "\n", 1);
        for (size_t i = 0; st == TW_OK && i < sr->n; i += stride) {
            for (int k = 0; st == TW_OK && k < PIPELINE_SERIES_COUNT; k++) {
                if (k)
                    st = api_buf_add(b, ",", 1);
                if (st == TW_OK)
                    st = api_buf_number(b, sr->col[k][i], "");
            }
            if (st == TW_OK)
                st = api_buf_add(b, "\n", 1);
        }
        return st;
    }
    st = api_buf_printf(b, "{\"trip\":%lld,\"step_s\":", (long long)trip_id);
    if (st == TW_OK)
        st = api_buf_number(b, (double)stride * (sr->dt_s > 0 ? sr->dt_s : 1.0), "null");
    if (st == TW_OK)
        st = api_buf_printf(b, ",\"n\":%zu", m);
    for (int k = 0; st == TW_OK && k < PIPELINE_SERIES_COUNT; k++) {
        st = api_buf_printf(b, ",\"%s\":[", pipeline_series_name(k));
        for (size_t i = 0; st == TW_OK && i < sr->n; i += stride) {
            if (i)
                st = api_buf_add(b, ",", 1);
            if (st == TW_OK)
                st = api_buf_number(b, sr->col[k][i], "null");
        }
        if (st == TW_OK)
            st = api_buf_add(b, "]", 1);
    }
    if (st == TW_OK)
        st = api_buf_add(b, "}", 1);
    return st;
}

void api_trips_series(api_req *req, api_response *res)
{
    int64_t id;
    store_series sr;
    tw_error err;
    double step = 1;
    const char *sq = api_query(req, "step");
    if (api_trip_id(req, res, &id) != 0)
        return;
    if (sq && (api_parse_number(sq, &step) != 0 || step <= 0 || step > 86400)) {
        api_bad_param(res, "step", "step must be a number of seconds from 1 to 86400");
        return;
    }
    tw_status st = store_series_get(req->db, id, &sr, &err);
    if (st == TW_ENOENT) {
        store_trip t;
        tw_error e2;
        if (store_trip_get(req->db, id, &t, &e2) != TW_OK) {
            api_error_tw(res, TW_ENOENT, &e2);
            return;
        }
        cJSON *d = cJSON_CreateObject();
        if (d && !cJSON_AddStringToObject(d, "status", t.status)) {
            cJSON_Delete(d);
            d = NULL;
        }
        store_trip_cleanup(&t);
        api_error(res, 409, "not_simulated", "the trip has no series yet (see its status)", d);
        return;
    }
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    double dt = sr.dt_s > 0 ? sr.dt_s : 1.0;
    size_t stride = (size_t)llround(step / dt);
    if (stride < 1)
        stride = 1;
    int csv = api_accepts_csv(req);
    api_buf b;
    api_buf_init(&b, (size_t)1 << 30);
    if (api_buf_reserve(&b, sr.n / stride * PIPELINE_SERIES_COUNT * 12 + 256) != TW_OK ||
        api_series_write(&sr, id, stride, csv, &b) != TW_OK)
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
    else
        api_body(res, 200, csv ? "text/csv" : "application/json", &b);
    api_buf_free(&b);
    store_series_free(&sr);
}

void api_trips_delete(api_req *req, api_response *res)
{
    int64_t id;
    tw_error err;
    if (api_trip_id(req, res, &id) != 0)
        return;
    tw_status st = store_trip_delete(req->db, id, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    free(res->body);
    res->body = NULL;
    res->len = 0;
    res->status = 204;
}

void api_trips_simulate(api_req *req, api_response *res)
{
    int64_t id, job_id;
    tw_error err;
    if (api_trip_id(req, res, &id) != 0)
        return;
    tw_status st = store_trip_resimulate(req->db, id, store_now_s(), &job_id, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    cJSON *o = cJSON_CreateObject();
    if (!o || !cJSON_AddNumberToObject(o, "trip", (double)id) ||
        api_add_job_ref(o, job_id, "queued") != 0) {
        cJSON_Delete(o);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    snprintf(res->location, sizeof res->location, "/v1/jobs/%lld", (long long)job_id);
    api_json(res, 202, o);
    api_jobs_queued(req->app);
}
