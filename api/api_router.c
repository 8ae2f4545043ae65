/* api_router.c - the router table and the life of one call. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "api_internal.h"

#define API_PRERESERVE_MAX ((size_t)16 << 20) /* bytes reserved from Content-Length */

static const char *const api_ct_upload[] = {"text/csv", "application/json", NULL};
static const char *const api_ct_json[] = {"application/json", NULL};

static const api_param api_q_upload[] = {
    {"vehicle", "string", "vehicle id (default: the JSON body's vehicle, else roam-air)"},
    {"payload_kg", "number", "rider + cargo in kg (default: the vehicle's payload_kg)"},
    {"label", "string", "free text, at most 255 bytes"},
    {NULL, NULL, NULL}};
static const api_param api_q_list[] = {
    {"vehicle", "string", "only this vehicle's trips"},
    {"since", "string", "trips starting at or after this time (ISO 8601 or epoch s)"},
    {"until", "string", "trips starting before this time (ISO 8601 or epoch s)"},
    {"limit", "integer", "items per page, 1..1000 (50)"},
    {"cursor", "string", "next_cursor of the previous page"},
    {NULL, NULL, NULL}};
static const api_param api_q_series[] = {
    {"step", "number", "seconds between returned samples (1)"}, {NULL, NULL, NULL}};
static const api_param api_q_vehicle[] = {
    {"version", "integer", "profile version (default: the current one)"}, {NULL, NULL, NULL}};
static const api_param api_q_fleet[] = {
    {"since", "string", "trips starting at or after this time (ISO 8601 or epoch s)"},
    {"until", "string", "trips starting before this time (ISO 8601 or epoch s)"},
    {"group_by", "string", "vehicle (default) or day"},
    {NULL, NULL, NULL}};

static const api_param api_q_nightly[] = {
    {"date", "string", "the day, YYYY-MM-DD (UTC; default: yesterday)"},
    {"format", "string", "json (default) or csv (same as Accept: text/csv)"},
    {NULL, NULL, NULL}};

/* Request bodies, for the OpenAPI description (docs/api.md has the detail). */
const api_body_doc api_body_docs[] = {
    {"vehicles_post", "a vehicle profile (interfaces.md section 2)"},
    {"trips_post", "a trip log: CSV or columnar JSON (interfaces.md section 1)"},
    {"sensitivity_post",
     "{\"trip\": ID, \"parameters\": [names] (default: paper 000 Table 5's sprocket_ratio, "
     "wheel_radius_m, drag_coefficient, inverter_map_scale, motor_map_scale), \"delta\": 0.1 "
     "(0 < delta <= 0.5), \"callback_url\": optional http(s) URL}"},
    {"scenarios_post",
     "{\"trips\": [IDs], \"scenarios\": [\"hilly\" | \"passenger\" | \"low_drag\" | "
     "\"gravel\" | {\"name\", \"overrides\": {param: value}}] (default: the four built-ins), "
     "\"callback_url\"?}"},
    {"sweeps_post",
     "{\"vehicle\": ID (roam-air), \"payload_kg\": kg (the vehicle's), \"speeds_kmh\": "
     "[speeds] (10, 20, ..., 100)}"},
    {"diagnose_post",
     "{\"vehicle\": ID (default: the first trip's), \"trips\": [IDs] (1..64), "
     "\"holdout\": [IDs] (default: leave-one-trip-out), \"callback_url\"?}"},
    {"drive_maps_post",
     "{\"vehicle\": ID, \"trips\": [IDs], \"holdout\": [IDs], \"torque_step_nm\": 5, "
     "\"speed_step_rpm\": 250, \"callback_url\"?}"},
    {NULL, NULL}};

/* Every route of the API. /metrics and the OpenAPI document are generated
 * from this table; tests/test_api_router.c keeps them in step. */
const api_route api_routes[] = {
    {"GET", "/healthz", "healthz", "Liveness: the database is open and migrated",
     api_meta_healthz, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, NULL},
    {"GET", "/metrics", "metrics", "Prometheus text exposition", api_meta_metrics,
     API_BODY_NONE, NULL, NULL, NULL, 200, NULL, NULL},
    {"GET", "/v1/openapi.json", "openapi", "This API description (OpenAPI 3.1)",
     api_meta_openapi, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, NULL},
    {"GET", "/v1/vehicles", "vehicles_list", "List vehicles (current profile versions)",
     api_vehicles_list, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, NULL},
    {"POST", "/v1/vehicles", "vehicles_post",
     "Create a vehicle profile, or a new version of an existing one", api_vehicles_post,
     API_BODY_JSON, NULL, NULL, NULL, 201, api_ct_json, NULL},
    {"GET", "/v1/vehicles/{id}", "vehicles_get", "A vehicle profile with its version",
     api_vehicles_get, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, api_q_vehicle},
    {"POST", "/v1/trips", "trips_post", "Upload one trip log (CSV or JSON); queues a simulation",
     api_trips_post, API_BODY_UPLOAD, api_trips_upload_begin, api_trips_upload_chunk,
     api_trips_upload_release, 201, api_ct_upload, api_q_upload},
    {"GET", "/v1/trips", "trips_list", "List trips with their headline metrics",
     api_trips_list, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, api_q_list},
    {"GET", "/v1/trips/{id}", "trips_get", "A trip: metadata, status, warnings, metrics",
     api_trips_get, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, NULL},
    {"DELETE", "/v1/trips/{id}", "trips_delete", "Remove a trip and its results",
     api_trips_delete, API_BODY_NONE, NULL, NULL, NULL, 204, NULL, NULL},
    {"GET", "/v1/trips/{id}/series", "trips_series",
     "The 1 Hz series (JSON arrays; Accept: text/csv gives CSV)", api_trips_series,
     API_BODY_NONE, NULL, NULL, NULL, 200, NULL, api_q_series},
    {"POST", "/v1/trips/{id}/simulate", "trips_simulate",
     "Re-simulate with the vehicle's current profile version", api_trips_simulate,
     API_BODY_NONE, NULL, NULL, NULL, 202, NULL, NULL},
    {"GET", "/v1/jobs/{id}", "jobs_get", "A job: kind, status, progress, result, error",
     api_jobs_get, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, NULL},
    {"GET", "/v1/fleet/summary", "fleet_summary", "Wh/km simulated and measured per group",
     api_fleet_summary, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, api_q_fleet},
    {"GET", "/v1/reports/nightly", "reports_nightly",
     "One day's trips per vehicle, outliers and the latest scenarios (Accept: text/csv gives CSV)",
     api_reports_nightly, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, api_q_nightly},
    {"POST", "/v1/sensitivity", "sensitivity_post",
     "Queue a one-at-a-time sensitivity analysis of one trip (tornado rows)",
     api_sensitivity_post, API_BODY_JSON, NULL, NULL, NULL, 202, api_ct_json, NULL},
    {"POST", "/v1/scenarios", "scenarios_post",
     "Queue riding scenarios on trips against the flat-road baseline", api_scenarios_post,
     API_BODY_JSON, NULL, NULL, NULL, 202, api_ct_json, NULL},
    {"GET", "/v1/scenarios/{id}", "scenarios_get", "A scenarios job (by job id) with its rows",
     api_scenarios_get, API_BODY_NONE, NULL, NULL, NULL, 200, NULL, NULL},
    {"POST", "/v1/sweeps/constant-speed", "sweeps_post",
     "Constant-speed sweep: Wh/km, motor rpm and torque, efficiencies (answered directly)",
     api_sweeps_post, API_BODY_JSON, NULL, NULL, NULL, 200, api_ct_json, NULL},
    {"POST", "/v1/diagnose", "diagnose_post",
     "Queue the model doctor on a vehicle's trips (the discrepancy report)", api_diagnose_post,
     API_BODY_JSON, NULL, NULL, NULL, 202, api_ct_json, NULL},
    {"POST", "/v1/diagnose/{id}/apply", "diagnose_apply",
     "Make a diagnose job's named effects the vehicle's new profile version", api_diagnose_apply,
     API_BODY_NONE, NULL, NULL, NULL, 201, NULL, NULL},
    {"POST", "/v1/drive-maps/estimate", "drive_maps_post",
     "Queue an on-road drive-map estimate (paper 001) with comparison and validation",
     api_drive_maps_post, API_BODY_JSON, NULL, NULL, NULL, 202, api_ct_json, NULL},
    {"POST", "/v1/drive-maps/{id}/apply", "drive_maps_apply",
     "Make a drive-map job's estimated map part of the vehicle's new profile version",
     api_drive_maps_apply, API_BODY_NONE, NULL, NULL, NULL, 201, NULL, NULL},
};
const size_t api_routes_count = sizeof api_routes / sizeof api_routes[0];

_Static_assert(sizeof api_routes / sizeof api_routes[0] < API_STATS_MAX_ROUTES,
               "raise API_STATS_MAX_ROUTES");

/* Match path against pattern; OUT params. 1 on a match. */
static int api_route_match(const char *pattern, const char *path,
                           char params[API_MAX_PATH_PARAMS][128])
{
    int np = 0;
    const char *p = pattern, *s = path;
    while (*p && *s) {
        if (*p == '{') {
            const char *pe = strchr(p, '}');
            const char *se = strchr(s, '/');
            size_t n = se ? (size_t)(se - s) : strlen(s);
            if (!pe || n == 0 || n >= 128 || np >= API_MAX_PATH_PARAMS)
                return 0;
            memcpy(params[np], s, n);
            params[np][n] = '\0';
            np++;
            p = pe + 1;
            s += n;
            continue;
        }
        if (*p != *s)
            return 0;
        p++;
        s++;
    }
    if (*s == '/' && s[1] == '\0') /* tolerate one trailing slash */
        s++;
    return *p == '\0' && *s == '\0';
}

int api_route_find(const char *method, const char *path,
                   char params[API_MAX_PATH_PARAMS][128], char *allow, size_t allow_size)
{
    int path_matched = 0;
    size_t used = 0;
    if (allow_size)
        allow[0] = '\0';
    for (size_t i = 0; i < api_routes_count; i++) {
        if (!api_route_match(api_routes[i].pattern, path, params))
            continue;
        if (strcmp(api_routes[i].method, method) == 0 ||
            (strcmp(method, "HEAD") == 0 && strcmp(api_routes[i].method, "GET") == 0))
            return (int)i;
        path_matched = 1;
        size_t n = strlen(api_routes[i].method);
        if (allow_size && used + n + 3 < allow_size) {
            if (used) {
                memcpy(allow + used, ", ", 2);
                used += 2;
            }
            memcpy(allow + used, api_routes[i].method, n);
            used += n;
            allow[used] = '\0';
        }
    }
    return path_matched ? -2 : -1;
}

/* ---- the app ------------------------------------------------------------- */

tw_status api_app_new(const api_app_config *cfg, api_app **out, tw_error *err)
{
    api_app *app = calloc(1, sizeof *app);
    if (!app)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (api)");
    app->cfg = *cfg;
    if (app->cfg.max_upload_bytes == 0)
        app->cfg.max_upload_bytes = API_MAX_UPLOAD_DEFAULT;
    *out = app;
    return TW_OK;
}

void api_app_free(api_app *app)
{
    free(app);
}

void api_jobs_queued(api_app *app)
{
    if (app->cfg.jobs_queued)
        app->cfg.jobs_queued(app->cfg.jobs_queued_ctx);
}

/* ---- one call -------------------------------------------------------------- */

struct api_call {
    api_req req;
    int route;          /* index, or API_STATS_NO_ROUTE */
    int decided;        /* res holds the answer already */
    api_response res;
};

void api_response_init(api_response *r)
{
    memset(r, 0, sizeof *r);
    r->content_type = "application/json";
}

void api_response_cleanup(api_response *r)
{
    if (!r)
        return;
    free(r->body);
    api_response_init(r);
}

tw_status api_call_begin(api_app *app, const char *method, const char *url, api_lookup_fn lookup,
                         void *conn, api_call **out)
{
    api_call *c = calloc(1, sizeof *c);
    char allow[64];
    if (!c)
        return TW_ENOMEM;
    api_response_init(&c->res);
    c->req.app = app;
    c->req.method = method;
    c->req.path = url;
    c->req.lookup = lookup;
    c->req.conn = conn;
    c->req.content_length = -1;
    c->route = API_STATS_NO_ROUTE;
    *out = c;

    int i = api_route_find(method, url, c->req.params, allow, sizeof allow);
    if (i == -1) {
        api_error(&c->res, 404, "not_found", "no such resource", NULL);
        c->decided = 1;
        return TW_OK;
    }
    if (i == -2) {
        api_error(&c->res, 405, "method_not_allowed", "method not allowed on this resource", NULL);
        snprintf(c->res.allow, sizeof c->res.allow, "%s", allow);
        c->decided = 1;
        return TW_OK;
    }
    c->route = i;
    c->req.route = &api_routes[i];
    const api_route *r = c->req.route;
    size_t cap = r->body == API_BODY_UPLOAD ? app->cfg.max_upload_bytes
                 : r->body == API_BODY_JSON ? API_MAX_JSON_BODY
                                            : 0;
    api_buf_init(&c->req.body, cap);

    const char *cl = api_header(&c->req, "Content-Length");
    if (cl) {
        char *end;
        errno = 0;
        long long v = strtoll(cl, &end, 10);
        if (end != cl && *end == '\0' && v >= 0 && errno == 0)
            c->req.content_length = v;
    }
    if (r->body != API_BODY_NONE && c->req.content_length > (long long)cap) {
        cJSON *d = cJSON_CreateObject();
        if (d && (!cJSON_AddNumberToObject(d, "max_bytes", (double)cap) ||
                  !cJSON_AddNumberToObject(d, "content_length", (double)c->req.content_length))) {
            cJSON_Delete(d);
            d = NULL;
        }
        api_error(&c->res, 413, "too_large", "request body exceeds the upload limit", d);
        c->decided = 1;
        return TW_OK;
    }
    if (r->body != API_BODY_NONE && c->req.content_length > 0) {
        /* one allocation up front for the body (up to a bound, so that a
         * client announcing a big body and sending nothing holds little) */
        size_t want = (size_t)c->req.content_length;
        if (want > API_PRERESERVE_MAX)
            want = API_PRERESERVE_MAX;
        if (api_buf_reserve(&c->req.body, want) != TW_OK) {
            api_error(&c->res, 503, "out_of_memory", "cannot hold the request body", NULL);
            c->decided = 1;
            return TW_OK;
        }
    }
    if (r->begin && r->begin(&c->req, &c->res))
        c->decided = 1;
    return TW_OK;
}

int api_call_decided(const api_call *c)
{
    return c->decided;
}

int api_call_route(const api_call *c)
{
    return c->route;
}

void api_call_body(api_call *c, const char *data, size_t len)
{
    const api_route *r = c->req.route;
    if (c->decided || !r || r->body == API_BODY_NONE || len == 0)
        return;
    tw_status st = api_buf_add(&c->req.body, data, len);
    if (st == TW_ETOOBIG) {
        cJSON *d = cJSON_CreateObject();
        if (d && !cJSON_AddNumberToObject(d, "max_bytes", (double)c->req.body.max)) {
            cJSON_Delete(d);
            d = NULL;
        }
        api_error(&c->res, 413, "too_large", "request body exceeds the upload limit", d);
        c->decided = 1;
        api_buf_free(&c->req.body);
        return;
    }
    if (st != TW_OK) {
        api_error(&c->res, 503, "out_of_memory", "cannot hold the request body", NULL);
        c->decided = 1;
        api_buf_free(&c->req.body);
        return;
    }
    if (r->chunk && r->chunk(&c->req, data, len, &c->res)) {
        c->decided = 1;
        api_buf_free(&c->req.body);
    }
}

const api_response *api_call_peek(const api_call *c)
{
    return c->decided ? &c->res : NULL;
}

void api_call_take_response(api_call *c, api_response *res)
{
    *res = c->res;
    api_response_init(&c->res);
}

void api_call_finish(api_call *c, api_response *res)
{
    if (!c->decided) {
        store_pool *pool = c->req.app->cfg.pool;
        c->req.db = pool ? store_pool_acquire(pool) : NULL;
        c->req.route->handler(&c->req, &c->res);
        if (pool)
            store_pool_release(pool, c->req.db);
        c->req.db = NULL;
        c->decided = 1;
    }
    api_call_take_response(c, res);
}

void api_call_free(api_call *c)
{
    if (!c)
        return;
    if (c->req.route && c->req.route->release)
        c->req.route->release(&c->req);
    api_buf_free(&c->req.body);
    api_response_cleanup(&c->res);
    free(c);
}
