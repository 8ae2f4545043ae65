/*
 * api_internal.h - shared by the api/ sources: the request a handler sees,
 * the router table, response helpers. Handlers are named api_RESOURCE_VERB.
 */
#ifndef TW_API_INTERNAL_H
#define TW_API_INTERNAL_H

#include <cjson/cJSON.h>
#include <stdint.h>

#include "api.h"
#include "api_buf.h"
#include "store.h"

struct api_app {
    api_app_config cfg;
};

#define API_MAX_PATH_PARAMS 2

typedef struct api_route api_route;

/* One request as a handler sees it. Everything is borrowed for the call. */
typedef struct api_req {
    api_app *app;
    const api_route *route;
    const char *method;
    const char *path;
    char params[API_MAX_PATH_PARAMS][128]; /* {id} segments, in pattern order */
    api_lookup_fn lookup;
    void *conn;
    store *db;           /* a pooled connection, during finish only */
    api_buf body;        /* the body (capped) */
    void *upload;        /* the route's streaming state (api_trips.c) */
    long long content_length; /* -1 when the header is absent */
} api_req;

/* A handler: fill res (status, body) from req. */
typedef void (*api_handler_fn)(api_req *req, api_response *res);
/* Streaming hooks of upload routes. begin: headers are in; may decide res
 * (return 1 when it did). chunk: the next bytes (after the body buffer took
 * them); may decide res. release: free req->upload. */
typedef int (*api_begin_fn)(api_req *req, api_response *res);
typedef int (*api_chunk_fn)(api_req *req, const char *data, size_t len, api_response *res);
typedef void (*api_release_fn)(api_req *req);

typedef enum api_body_kind {
    API_BODY_NONE = 0, /* a body is ignored */
    API_BODY_JSON,     /* buffered up to API_MAX_JSON_BODY */
    API_BODY_UPLOAD    /* a trip log: buffered up to max_upload_bytes and streamed */
} api_body_kind;

/* A query parameter or path parameter, for the OpenAPI document. */
typedef struct api_param {
    const char *name;
    const char *type;        /* "string" | "integer" | "number" */
    const char *description;
} api_param;

struct api_route {
    const char *method;
    const char *pattern;     /* "/v1/trips/{id}" */
    const char *name;        /* "trips_get": operationId and metrics label */
    const char *summary;
    api_handler_fn handler;
    api_body_kind body;
    api_begin_fn begin;      /* NULL unless streaming */
    api_chunk_fn chunk;
    api_release_fn release;
    int ok_status;           /* documented success status */
    const char *const *content_types; /* request bodies accepted, NULL-ended */
    const api_param *query;  /* {NULL} ended, may be NULL */
};

/* The router table (api_router.c). */
extern const api_route api_routes[];
extern const size_t api_routes_count;

/* Find the route of method + path; OUT params (API_MAX_PATH_PARAMS). Returns
 * the route index, -1 when no path matches, -2 when the path matches with
 * another method (then allow receives the methods, e.g. "GET, POST"). */
int api_route_find(const char *method, const char *path,
                   char params[API_MAX_PATH_PARAMS][128], char *allow, size_t allow_size);

/* ---- responses ---------------------------------------------------------- */

/* The error shape {"error": {"code", "message", "details"}}; details is
 * taken over (may be NULL). */
void api_error(api_response *res, int status, const char *code, const char *message,
               cJSON *details);
/* Error from a tw_status and its tw_error: code = tw_status_code(st),
 * HTTP status from api_http_status(st), details.line/column when set. */
void api_error_tw(api_response *res, tw_status st, const tw_error *err);
/* HTTP status of a failure status. */
int api_http_status(tw_status st);
/* JSON body from obj (taken over and deleted). 500 when printing fails. */
void api_json(api_response *res, int status, cJSON *obj);
/* Body from a buffer (taken over). */
void api_body(api_response *res, int status, const char *content_type, api_buf *b);

/* ---- request helpers ---------------------------------------------------- */

const char *api_query(const api_req *req, const char *key);
const char *api_header(const api_req *req, const char *key);
/* Parse a path/query integer id > 0. 0 on success. */
int api_parse_id(const char *s, int64_t *id);
/* Parse a finite number (whole string). 0 on success. */
int api_parse_number(const char *s, double *v);
/* Parse a time: epoch seconds or ISO 8601. 0 on success. */
int api_parse_time(const char *s, double *epoch_s);
/* Media type of a Content-Type header without parameters, lowercased, into
 * buf ("" when absent). */
void api_media_type(const char *header, char *buf, size_t size);
/* 1 if the Accept header asks for text/csv. */
int api_accepts_csv(const api_req *req);
/* ISO 8601 text of epoch seconds, or a JSON null for NaN: add to obj. 0 ok. */
int api_add_time(cJSON *obj, const char *name, double epoch_s);
/* Add a number, or null for NaN. 0 ok. */
int api_add_number(cJSON *obj, const char *name, double v);
/* Add raw JSON text (trusted: written by this service), or null. 0 ok. */
int api_add_raw(cJSON *obj, const char *name, const char *json);

/* ---- handlers ------------------------------------------------------------- */

void api_meta_healthz(api_req *req, api_response *res);
void api_meta_metrics(api_req *req, api_response *res);
void api_meta_openapi(api_req *req, api_response *res);
void api_vehicles_list(api_req *req, api_response *res);
void api_vehicles_get(api_req *req, api_response *res);
void api_vehicles_post(api_req *req, api_response *res);
int api_trips_upload_begin(api_req *req, api_response *res);
int api_trips_upload_chunk(api_req *req, const char *data, size_t len, api_response *res);
void api_trips_upload_release(api_req *req);
void api_trips_post(api_req *req, api_response *res);
void api_trips_list(api_req *req, api_response *res);
void api_trips_get(api_req *req, api_response *res);
void api_trips_series(api_req *req, api_response *res);
void api_trips_delete(api_req *req, api_response *res);
void api_trips_simulate(api_req *req, api_response *res);
void api_jobs_get(api_req *req, api_response *res);
void api_fleet_summary(api_req *req, api_response *res);

void api_sensitivity_post(api_req *req, api_response *res);
void api_scenarios_post(api_req *req, api_response *res);
void api_scenarios_get(api_req *req, api_response *res);
void api_sweeps_post(api_req *req, api_response *res);
void api_diagnose_post(api_req *req, api_response *res);
void api_diagnose_apply(api_req *req, api_response *res);
void api_drive_maps_post(api_req *req, api_response *res);
void api_drive_maps_apply(api_req *req, api_response *res);
void api_reports_nightly(api_req *req, api_response *res);

/* A job as GET /v1/jobs/{id} shows it. OUT *out (cJSON_Delete). */
struct store_job;
tw_status api_job_to_json(const struct store_job *j, cJSON **out);
/* Answer the job of path parameter 0 when its kind is kind (NULL: any). */
void api_jobs_answer(api_req *req, api_response *res, const char *kind);
/* A vehicle version as the API shows it (full: with the profile). OUT *out. */
struct store_vehicle_row;
tw_status api_vehicle_json(const struct store_vehicle_row *row, int full, cJSON **out);

/* Request bodies documented in the OpenAPI description, by route name. */
typedef struct api_body_doc {
    const char *route;
    const char *description;
} api_body_doc;
extern const api_body_doc api_body_docs[]; /* {NULL, NULL} ended */

/* The OpenAPI 3.1 document of the router table (OUT *out, caller owns). */
tw_status api_openapi_build(cJSON **out);

/* Tell the app's workers that a job was queued. */
void api_jobs_queued(api_app *app);

#endif /* TW_API_INTERNAL_H */
