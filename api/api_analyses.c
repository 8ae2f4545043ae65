/*
 * api_analyses.c - the analysis routes (issues 4, 5, 6):
 *   POST /v1/sensitivity, POST /v1/scenarios, GET /v1/scenarios/{id},
 *   POST /v1/sweeps/constant-speed (answered directly),
 *   POST /v1/diagnose, POST /v1/diagnose/{job}/apply,
 *   POST /v1/drive-maps/estimate, POST /v1/drive-maps/{job}/apply.
 * Every job request is validated completely (trips exist, names known,
 * ranges, callback_url) before its job is queued; the job itself runs in
 * server/srv_analyses.c.
 */
#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "analysis.h"
#include "api_internal.h"
#include "doctor.h"
#include "drivemap.h"
#include "store_jobs.h"
#include "store_json.h"
#include "store_trips.h"
#include "store_vehicles.h"
#include "vehicle.h"

#define API_AN_MAX_TRIPS 256      /* trips of one analysis request */
#define API_AN_MAX_PARAMS 64      /* sensitivity parameters */
#define API_AN_MAX_SCENARIOS 32
#define API_AN_MAX_SPEEDS 200
#define API_AN_URL_MAX 2048

/* The request's JSON object body. OUT *out (cJSON_Delete). 0 on success;
 * else res holds the error. */
static int api_an_body(api_req *req, api_response *res, cJSON **out)
{
    char mt[64];
    api_media_type(api_header(req, "Content-Type"), mt, sizeof mt);
    if (req->body.len && strcmp(mt, "application/json") != 0) {
        api_error(res, 415, "unsupported_media_type", "Content-Type must be application/json",
                  NULL);
        return -1;
    }
    cJSON *in = cJSON_ParseWithLength(req->body.len ? req->body.data : "{}",
                                      req->body.len ? req->body.len : 2);
    if (!cJSON_IsObject(in)) {
        cJSON_Delete(in);
        api_error(res, 400, "malformed_input", "the body must be a JSON object", NULL);
        return -1;
    }
    *out = in;
    return 0;
}

static void api_an_bad(api_response *res, const char *field, const char *message)
{
    cJSON *d = cJSON_CreateObject();
    if (d && !cJSON_AddStringToObject(d, "field", field)) {
        cJSON_Delete(d);
        d = NULL;
    }
    api_error(res, 400, "invalid_argument", message, d);
}

/* 1 when url may receive a job callback: http:// or https://, a host, no
 * spaces or control characters, shorter than API_AN_URL_MAX. */
static int api_an_callback_ok(const char *url)
{
    size_t n = strlen(url);
    size_t skip = strncasecmp(url, "http://", 7) == 0    ? 7
                  : strncasecmp(url, "https://", 8) == 0 ? 8
                                                         : 0;
    if (!skip || n <= skip || n >= API_AN_URL_MAX || url[skip] == '/')
        return 0;
    for (const char *p = url; *p; p++)
        if ((unsigned char)*p <= ' ' || *p == 0x7f)
            return 0;
    return 1;
}

/* Copy a valid "callback_url" of in into params. 0 on success, else res. */
static int api_an_callback(const cJSON *in, cJSON *params, api_response *res)
{
    const cJSON *cb = cJSON_GetObjectItemCaseSensitive(in, "callback_url");
    if (!cb || cJSON_IsNull(cb))
        return 0;
    if (!cJSON_IsString(cb) || !api_an_callback_ok(cb->valuestring)) {
        api_an_bad(res, "callback_url", "callback_url must be an http:// or https:// URL");
        return -1;
    }
    if (!cJSON_AddStringToObject(params, "callback_url", cb->valuestring)) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return -1;
    }
    return 0;
}

/* Queue a job of kind with params (borrowed) and answer 202 {"job": {...}}. */
static void api_an_enqueue(api_req *req, api_response *res, const char *kind, const cJSON *params)
{
    tw_error err;
    int64_t id = 0;
    char *text = cJSON_PrintUnformatted(params);
    if (!text) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    tw_status st = store_job_enqueue(req->db, kind, 0, text, store_now_s(), &id, &err);
    cJSON_free(text);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    api_jobs_queued(req->app);
    cJSON *o = cJSON_CreateObject();
    cJSON *j = o ? cJSON_AddObjectToObject(o, "job") : NULL;
    if (!j || !cJSON_AddNumberToObject(j, "id", (double)id) ||
        !cJSON_AddStringToObject(j, "kind", kind) ||
        !cJSON_AddStringToObject(j, "status", "queued")) {
        cJSON_Delete(o);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    snprintf(res->location, sizeof res->location, "/v1/jobs/%lld", (long long)id);
    api_json(res, 202, o);
}

/* Trip id of a JSON number (integer >= 1). 0 on success. */
static int api_an_id(const cJSON *it, int64_t *id)
{
    if (!cJSON_IsNumber(it) || !(it->valuedouble >= 1) || it->valuedouble > 9e15 ||
        it->valuedouble != floor(it->valuedouble))
        return -1;
    *id = (int64_t)it->valuedouble;
    return 0;
}

/* Check that trip id exists (and, when vehicle is non-empty, belongs to
 * it); OUT vehicle_out (VEHICLE_ID_MAX, may be NULL) its vehicle. 0 ok. */
static int api_an_trip_ok(api_req *req, api_response *res, int64_t id, const char *veh_id,
                          char *vehicle_out)
{
    store_trip t;
    tw_error err;
    store_trip_init(&t);
    tw_status st = store_trip_get(req->db, id, &t, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return -1;
    }
    int rc = 0;
    if (veh_id && *veh_id && strcmp(veh_id, t.vehicle_id) != 0) {
        char msg[192];
        snprintf(msg, sizeof msg, "trip %lld belongs to vehicle %s, not %s", (long long)id,
                 t.vehicle_id, veh_id);
        api_an_bad(res, "trips", msg);
        rc = -1;
    } else if (vehicle_out) {
        snprintf(vehicle_out, VEHICLE_ID_MAX, "%s", t.vehicle_id);
    }
    store_trip_cleanup(&t);
    return rc;
}

/* An array of existing trip ids (key of in, at most max, at least min)
 * copied into params; every trip of vehicle (when set; else the first
 * trip's vehicle goes into vehicle). 0 ok. */
static int api_an_trips(api_req *req, api_response *res, const cJSON *in, const char *key,
                        size_t min, size_t max, char *veh_id, cJSON *params)
{
    const cJSON *a = cJSON_GetObjectItemCaseSensitive(in, key), *it;
    char msg[128];
    if (!a && min == 0)
        return 0;
    if (!cJSON_IsArray(a) || (size_t)cJSON_GetArraySize(a) < min ||
        (size_t)cJSON_GetArraySize(a) > max) {
        snprintf(msg, sizeof msg, "%s must be an array of %zu..%zu trip ids", key, min, max);
        api_an_bad(res, key, msg);
        return -1;
    }
    cJSON *out = cJSON_AddArrayToObject(params, key);
    if (!out) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return -1;
    }
    cJSON_ArrayForEach(it, a)
    {
        int64_t id;
        char v[VEHICLE_ID_MAX];
        if (api_an_id(it, &id) != 0) {
            snprintf(msg, sizeof msg, "%s must hold trip ids (integers >= 1)", key);
            api_an_bad(res, key, msg);
            return -1;
        }
        if (api_an_trip_ok(req, res, id, veh_id, v) != 0)
            return -1;
        if (veh_id && !*veh_id)
            snprintf(veh_id, VEHICLE_ID_MAX, "%s", v);
        cJSON *n = cJSON_CreateNumber((double)id);
        if (!n || !cJSON_AddItemToArray(out, n)) {
            cJSON_Delete(n);
            api_error(res, 503, "out_of_memory", "out of memory", NULL);
            return -1;
        }
    }
    return 0;
}

/* The current profile of vehicle id. OUT *v (malloc'd) and *row
 * (store_vehicle_row_cleanup). 0 ok, else res. */
static int api_an_vehicle(api_req *req, api_response *res, const char *id, vehicle **v,
                          store_vehicle_row *row)
{
    tw_error err;
    tw_status st;
    memset(row, 0, sizeof *row);
    if ((st = store_vehicle_get(req->db, id, 0, row, &err)) != TW_OK) {
        api_error_tw(res, st, &err);
        return -1;
    }
    *v = malloc(sizeof **v);
    if (!*v) {
        store_vehicle_row_cleanup(row);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return -1;
    }
    if ((st = vehicle_from_json_text(*v, row->profile_json, strlen(row->profile_json), &err)) !=
        TW_OK) {
        free(*v);
        *v = NULL;
        store_vehicle_row_cleanup(row);
        api_error(res, 500, "storage_error", "stored profile cannot be read", NULL);
        return -1;
    }
    (*v)->version = row->version;
    return 0;
}

/* ---- POST /v1/sensitivity --------------------------------------------------- */

void api_sensitivity_post(api_req *req, api_response *res)
{
    static const char *const defaults[] = ANALYSIS_DEFAULT_PARAMS;
    cJSON *in = NULL, *params = cJSON_CreateObject();
    vehicle *probe = malloc(sizeof *probe);
    int64_t trip;
    if (!params || !probe) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    if (api_an_body(req, res, &in) != 0)
        goto out_free;
    if (api_an_id(cJSON_GetObjectItemCaseSensitive(in, "trip"), &trip) != 0) {
        api_an_bad(res, "trip", "trip must be a trip id (integer >= 1)");
        goto out_free;
    }
    const cJSON *jd = cJSON_GetObjectItemCaseSensitive(in, "delta");
    double delta = 0.1;
    if (jd && !cJSON_IsNull(jd)) {
        if (!cJSON_IsNumber(jd) || !(jd->valuedouble > 0) || jd->valuedouble > 0.5) {
            api_an_bad(res, "delta", "delta must be a number in (0, 0.5]");
            goto out_free;
        }
        delta = jd->valuedouble;
    }
    cJSON *names = cJSON_AddArrayToObject(params, "parameters");
    if (!names || !cJSON_AddNumberToObject(params, "trip", (double)trip) ||
        !cJSON_AddNumberToObject(params, "delta", delta)) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    const cJSON *jp = cJSON_GetObjectItemCaseSensitive(in, "parameters"), *it;
    vehicle_default(probe);
    if (jp && !cJSON_IsNull(jp)) {
        if (!cJSON_IsArray(jp) || cJSON_GetArraySize(jp) < 1 ||
            cJSON_GetArraySize(jp) > API_AN_MAX_PARAMS) {
            api_an_bad(res, "parameters", "parameters must be an array of 1..64 parameter names");
            goto out_free;
        }
        cJSON_ArrayForEach(it, jp)
        {
            double x;
            if (!cJSON_IsString(it) || strlen(it->valuestring) >= 64 ||
                vehicle_get(probe, it->valuestring, &x) != TW_OK) {
                cJSON *d = cJSON_CreateObject();
                if (d && !cJSON_AddStringToObject(d, "parameter",
                                                  cJSON_IsString(it) ? it->valuestring : "?")) {
                    cJSON_Delete(d);
                    d = NULL;
                }
                api_error(res, 400, "unknown_parameter",
                          "unknown parameter (a numeric vehicle profile parameter, e.g. "
                          "sprocket_ratio, drag_coefficient, motor_map_scale)",
                          d);
                goto out_free;
            }
            if (!cJSON_AddItemToArray(names, cJSON_CreateString(it->valuestring))) {
                api_error(res, 503, "out_of_memory", "out of memory", NULL);
                goto out_free;
            }
        }
    } else {
        for (size_t i = 0; i < ANALYSIS_N_DEFAULT_PARAMS; i++)
            if (!cJSON_AddItemToArray(names, cJSON_CreateString(defaults[i]))) {
                api_error(res, 503, "out_of_memory", "out of memory", NULL);
                goto out_free;
            }
    }
    if (api_an_callback(in, params, res) != 0 || api_an_trip_ok(req, res, trip, NULL, NULL) != 0)
        goto out_free;
    api_an_enqueue(req, res, "sensitivity", params);
out_free:
    free(probe);
    cJSON_Delete(in);
    cJSON_Delete(params);
}

/* ---- scenarios ------------------------------------------------------------- */

void api_scenarios_post(api_req *req, api_response *res)
{
    cJSON *in = NULL, *params = cJSON_CreateObject();
    if (!params) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    if (api_an_body(req, res, &in) != 0)
        goto out_free;
    const cJSON *js = cJSON_GetObjectItemCaseSensitive(in, "scenarios"), *it;
    cJSON *sc = cJSON_AddArrayToObject(params, "scenarios");
    if (!sc) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    if (js && !cJSON_IsNull(js)) {
        if (!cJSON_IsArray(js) || cJSON_GetArraySize(js) < 1 ||
            cJSON_GetArraySize(js) > API_AN_MAX_SCENARIOS) {
            api_an_bad(res, "scenarios", "scenarios must be an array of 1..32 scenarios");
            goto out_free;
        }
        cJSON_ArrayForEach(it, js)
        {
            scenario s;
            tw_error err;
            tw_error_clear(&err);
            if (analysis_scenario_from_json(it, &s, &err) != TW_OK) {
                cJSON *d = cJSON_CreateObject();
                if (d && !cJSON_AddStringToObject(d, "field", "scenarios")) {
                    cJSON_Delete(d);
                    d = NULL;
                }
                api_error(res, 400, "unknown_scenario",
                          err.message[0] ? err.message
                                         : "unknown scenario (hilly, passenger, low_drag, gravel, "
                                           "or {\"name\", \"overrides\"})",
                          d);
                goto out_free;
            }
            if (!cJSON_AddItemToArray(sc, cJSON_Duplicate(it, 1))) {
                api_error(res, 503, "out_of_memory", "out of memory", NULL);
                goto out_free;
            }
        }
    } else {
        static const char *const builtin[] = {"hilly", "passenger", "low_drag", "gravel"};
        for (size_t i = 0; i < 4; i++)
            if (!cJSON_AddItemToArray(sc, cJSON_CreateString(builtin[i]))) {
                api_error(res, 503, "out_of_memory", "out of memory", NULL);
                goto out_free;
            }
    }
    if (api_an_callback(in, params, res) != 0 ||
        api_an_trips(req, res, in, "trips", 1, API_AN_MAX_TRIPS, NULL, params) != 0)
        goto out_free;
    api_an_enqueue(req, res, "scenarios", params);
out_free:
    cJSON_Delete(in);
    cJSON_Delete(params);
}

void api_scenarios_get(api_req *req, api_response *res)
{
    api_jobs_answer(req, res, "scenarios");
}

/* ---- POST /v1/sweeps/constant-speed ------------------------------------- */

void api_sweeps_post(api_req *req, api_response *res)
{
    static const double defaults[] = {10, 20, 30, 40, 50, 60, 70, 80, 90, 100};
    double speeds[API_AN_MAX_SPEEDS];
    size_t n = 0;
    cJSON *in = NULL, *o = NULL;
    vehicle *v = NULL;
    store_vehicle_row row;
    tw_error err;
    memset(&row, 0, sizeof row);
    if (api_an_body(req, res, &in) != 0)
        return;
    const cJSON *jv = cJSON_GetObjectItemCaseSensitive(in, "vehicle");
    const cJSON *jp = cJSON_GetObjectItemCaseSensitive(in, "payload_kg");
    const cJSON *js = cJSON_GetObjectItemCaseSensitive(in, "speeds_kmh"), *it;
    double payload = NAN;
    if (jv && !cJSON_IsNull(jv) && !cJSON_IsString(jv)) {
        api_an_bad(res, "vehicle", "vehicle must be a vehicle id");
        goto out_free;
    }
    if (jp && !cJSON_IsNull(jp)) {
        if (!cJSON_IsNumber(jp) || !(jp->valuedouble >= 0) || jp->valuedouble > 1000) {
            api_an_bad(res, "payload_kg", "payload_kg must be a number in 0..1000");
            goto out_free;
        }
        payload = jp->valuedouble;
    }
    if (js && !cJSON_IsNull(js)) {
        if (!cJSON_IsArray(js) || cJSON_GetArraySize(js) < 1 ||
            cJSON_GetArraySize(js) > API_AN_MAX_SPEEDS) {
            api_an_bad(res, "speeds_kmh", "speeds_kmh must be an array of 1..200 speeds");
            goto out_free;
        }
        cJSON_ArrayForEach(it, js)
        {
            if (!cJSON_IsNumber(it) || !(it->valuedouble > 0) || it->valuedouble > 250) {
                api_an_bad(res, "speeds_kmh", "each speed must be a number in (0, 250] km/h");
                goto out_free;
            }
            speeds[n++] = it->valuedouble;
        }
    } else {
        memcpy(speeds, defaults, sizeof defaults);
        n = sizeof defaults / sizeof defaults[0];
    }
    const char *vid = cJSON_IsString(jv) ? jv->valuestring : STORE_DEFAULT_VEHICLE_ID;
    if (api_an_vehicle(req, res, vid, &v, &row) != 0)
        goto out_free;
    o = cJSON_CreateObject();
    cJSON *rows = o ? cJSON_CreateArray() : NULL;
    if (!rows || !cJSON_AddStringToObject(o, "vehicle", row.id) ||
        !cJSON_AddNumberToObject(o, "vehicle_version", row.version) ||
        api_add_number(o, "payload_kg", isnan(payload) ? v->payload_kg : payload) != 0 ||
        !cJSON_AddItemToObject(o, "rows", rows)) {
        cJSON_Delete(rows);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    tw_error_clear(&err);
    tw_status st = analysis_sweep_json(v, payload, speeds, n, rows, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        goto out_free;
    }
    api_json(res, 200, o);
    o = NULL;
out_free:
    cJSON_Delete(o);
    free(v);
    store_vehicle_row_cleanup(&row);
    cJSON_Delete(in);
}

/* ---- diagnose and drive-map estimate: a vehicle and its trips ------------- */

/* "vehicle" (or the first trip's), "trips" (1..max), "holdout" (0..max,
 * disjoint from trips) of in into params. 0 ok. */
static int api_an_vehicle_trips(api_req *req, api_response *res, const cJSON *in, size_t max,
                                cJSON *params)
{
    char veh_id[VEHICLE_ID_MAX] = "";
    const cJSON *jv = cJSON_GetObjectItemCaseSensitive(in, "vehicle");
    if (jv && !cJSON_IsNull(jv)) {
        store_vehicle_row row;
        tw_error err;
        tw_status st;
        if (!cJSON_IsString(jv) || strlen(jv->valuestring) >= VEHICLE_ID_MAX) {
            api_an_bad(res, "vehicle", "vehicle must be a vehicle id");
            return -1;
        }
        memset(&row, 0, sizeof row);
        if ((st = store_vehicle_get(req->db, jv->valuestring, 0, &row, &err)) != TW_OK) {
            api_error_tw(res, st, &err);
            return -1;
        }
        store_vehicle_row_cleanup(&row);
        snprintf(veh_id, sizeof veh_id, "%s", jv->valuestring);
    }
    if (api_an_trips(req, res, in, "trips", 1, max, veh_id, params) != 0 ||
        api_an_trips(req, res, in, "holdout", 0, max, veh_id, params) != 0)
        return -1;
    const cJSON *f = cJSON_GetObjectItemCaseSensitive(params, "trips"), *a, *b;
    const cJSON *h = cJSON_GetObjectItemCaseSensitive(params, "holdout");
    cJSON_ArrayForEach(a, f) cJSON_ArrayForEach(b, h) if (a->valuedouble == b->valuedouble)
    {
        api_an_bad(res, "holdout", "a trip cannot be both fitted and held out");
        return -1;
    }
    if (cJSON_GetArraySize(f) + cJSON_GetArraySize(h) > (int)max) {
        api_an_bad(res, "trips", "too many trips in one request");
        return -1;
    }
    if (!cJSON_AddStringToObject(params, "vehicle", veh_id)) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return -1;
    }
    return 0;
}

void api_diagnose_post(api_req *req, api_response *res)
{
    cJSON *in = NULL, *params = cJSON_CreateObject();
    if (!params) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    if (api_an_body(req, res, &in) != 0 || api_an_callback(in, params, res) != 0 ||
        api_an_vehicle_trips(req, res, in, 64, params) != 0)
        goto out_free;
    api_an_enqueue(req, res, "diagnose", params);
out_free:
    cJSON_Delete(in);
    cJSON_Delete(params);
}

void api_drive_maps_post(api_req *req, api_response *res)
{
    cJSON *in = NULL, *params = cJSON_CreateObject();
    drivemap_options o;
    tw_error err;
    drivemap_options_default(&o);
    if (!params) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    if (api_an_body(req, res, &in) != 0)
        goto out_free;
    const cJSON *jt = cJSON_GetObjectItemCaseSensitive(in, "torque_step_nm");
    const cJSON *js = cJSON_GetObjectItemCaseSensitive(in, "speed_step_rpm");
    if (jt && !cJSON_IsNull(jt)) {
        if (!cJSON_IsNumber(jt) || !(jt->valuedouble >= 0.5) || jt->valuedouble > 100) {
            api_an_bad(res, "torque_step_nm", "torque_step_nm must be a number in [0.5, 100]");
            goto out_free;
        }
        o.torque_step_nm = jt->valuedouble;
    }
    if (js && !cJSON_IsNull(js)) {
        if (!cJSON_IsNumber(js) || !(js->valuedouble >= 10) || js->valuedouble > 5000) {
            api_an_bad(res, "speed_step_rpm", "speed_step_rpm must be a number in [10, 5000]");
            goto out_free;
        }
        o.speed_step_rpm = js->valuedouble;
    }
    tw_error_clear(&err);
    if (drivemap_options_validate(&o, &err) != TW_OK) {
        api_an_bad(res, "torque_step_nm", err.message);
        goto out_free;
    }
    if (!cJSON_AddNumberToObject(params, "torque_step_nm", o.torque_step_nm) ||
        !cJSON_AddNumberToObject(params, "speed_step_rpm", o.speed_step_rpm)) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    if (api_an_callback(in, params, res) != 0 ||
        api_an_vehicle_trips(req, res, in, API_AN_MAX_TRIPS, params) != 0)
        goto out_free;
    api_an_enqueue(req, res, "drive_map", params);
out_free:
    cJSON_Delete(in);
    cJSON_Delete(params);
}

/* ---- apply: a new profile version from a finished job ------------------- */

/* The succeeded job of path parameter 0 of kind. OUT *result (cJSON_Delete).
 * 0 ok, else res. */
static int api_an_job_result(api_req *req, api_response *res, const char *kind, cJSON **result)
{
    int64_t id;
    store_job j;
    tw_error err;
    char msg[128];
    int rc = -1;
    if (api_parse_id(req->params[0], &id) != 0) {
        api_error(res, 404, "not_found", "no such job", NULL);
        return -1;
    }
    tw_status st = store_job_get(req->db, id, &j, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return -1;
    }
    if (strcmp(j.kind, kind) != 0) {
        snprintf(msg, sizeof msg, "job %lld is a %s job, not %s", (long long)id, j.kind, kind);
        api_error(res, 409, "wrong_job_kind", msg, NULL);
    } else if (strcmp(j.status, "succeeded") != 0 || !j.result_json) {
        snprintf(msg, sizeof msg, "job %lld is %s; only a succeeded job can be applied",
                 (long long)id, j.status);
        api_error(res, 409, "job_not_succeeded", msg, NULL);
    } else if (!(*result = cJSON_Parse(j.result_json))) {
        api_error(res, 500, "storage_error", "the job's result cannot be read", NULL);
    } else {
        rc = 0;
    }
    store_job_cleanup(&j);
    return rc;
}

/* Store v (the vehicle of row) as its next version and answer 201 with it. */
static void api_an_put_version(api_req *req, api_response *res, const store_vehicle_row *row,
                               vehicle *v)
{
    tw_error err;
    tw_status st;
    cJSON *norm = NULL, *o = NULL;
    char *text = NULL;
    int version = 0;
    store_vehicle_row nrow;
    memset(&nrow, 0, sizeof nrow);
    tw_error_clear(&err);
    if ((st = vehicle_validate(v, &err)) != TW_OK) {
        api_error(res, 422, "invalid_profile", err.message, NULL);
        return;
    }
    snprintf(v->id, sizeof v->id, "%s", row->id);
    snprintf(v->name, sizeof v->name, "%s", row->name);
    if (vehicle_to_json(v, &norm) != TW_OK || store_json_print(norm, &text) != TW_OK) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    if ((st = store_vehicle_put(req->db, row->id, row->name, text, store_now_s(), &version,
                                &err)) != TW_OK ||
        (st = store_vehicle_get(req->db, row->id, version, &nrow, &err)) != TW_OK) {
        api_error_tw(res, st, &err);
        goto out_free;
    }
    if (api_vehicle_json(&nrow, 1, &o) != TW_OK) {
        api_error(res, 500, "storage_error", "stored profile is not valid JSON", NULL);
        goto out_free;
    }
    snprintf(res->location, sizeof res->location, "/v1/vehicles/%s", row->id);
    api_json(res, 201, o);
out_free:
    store_vehicle_row_cleanup(&nrow);
    free(text);
    cJSON_Delete(norm);
}

void api_diagnose_apply(api_req *req, api_response *res)
{
    cJSON *report = NULL;
    vehicle *v = NULL;
    store_vehicle_row row;
    tw_error err;
    memset(&row, 0, sizeof row);
    if (api_an_job_result(req, res, "diagnose", &report) != 0)
        return;
    const cJSON *jv = cJSON_GetObjectItemCaseSensitive(report, "vehicle");
    if (!cJSON_IsString(jv)) {
        api_error(res, 500, "storage_error", "the report names no vehicle", NULL);
        goto out_free;
    }
    if (api_an_vehicle(req, res, jv->valuestring, &v, &row) != 0)
        goto out_free;
    tw_error_clear(&err);
    tw_status st = doctor_apply(v, report, &err);
    if (st == TW_ENODATA) {
        api_error(res, 422, "nothing_to_apply",
                  "the report names no missing effect (named: []): there is nothing to apply",
                  NULL);
        goto out_free;
    }
    if (st != TW_OK) {
        api_error(res, 422, "invalid_profile", err.message, NULL);
        goto out_free;
    }
    api_an_put_version(req, res, &row, v);
out_free:
    free(v);
    store_vehicle_row_cleanup(&row);
    cJSON_Delete(report);
}

void api_drive_maps_apply(api_req *req, api_response *res)
{
    cJSON *result = NULL, *grid = NULL;
    vehicle *v = NULL;
    store_vehicle_row row;
    tw_error err;
    memset(&row, 0, sizeof row);
    if (api_an_job_result(req, res, "drive_map", &result) != 0)
        return;
    const cJSON *jv = cJSON_GetObjectItemCaseSensitive(result, "vehicle");
    const cJSON *map = cJSON_GetObjectItemCaseSensitive(result, "map");
    static const char *const keys[] = {"torque_nm", "speed_rpm", "efficiency"};
    if (!cJSON_IsString(jv) || !cJSON_IsObject(map) || !(grid = cJSON_CreateObject())) {
        api_error(res, 500, "storage_error", "the estimate names no vehicle or map", NULL);
        goto out_free;
    }
    for (size_t i = 0; i < 3; i++) {
        const cJSON *it = cJSON_GetObjectItemCaseSensitive(map, keys[i]);
        if (!it || !cJSON_AddItemToObject(grid, keys[i], cJSON_Duplicate(it, 1))) {
            api_error(res, 500, "storage_error", "the estimated map is incomplete", NULL);
            goto out_free;
        }
    }
    if (api_an_vehicle(req, res, jv->valuestring, &v, &row) != 0)
        goto out_free;
    tw_error_clear(&err);
    if (effmap_from_json(&v->drive_map, grid, "drive_map", &err) != TW_OK) {
        api_error(res, 422, "invalid_profile", err.message, NULL);
        goto out_free;
    }
    v->has_drive_map = 1;
    v->motor_map_scale = 1.0; /* the estimate already is the effective efficiency */
    api_an_put_version(req, res, &row, v);
out_free:
    cJSON_Delete(grid);
    free(v);
    store_vehicle_row_cleanup(&row);
    cJSON_Delete(result);
}
