/*
 * api.h - the REST API of interfaces.md section 2, independent of the HTTP
 * library: the server hands each request to an api_call (method, URL, a
 * lookup for headers and query arguments, the body in chunks as it streams
 * in) and sends back the api_response it gets.
 *
 *   api_call_begin   headers are in: route, check them (413 from
 *                    Content-Length, 415 ...); the answer may be decided now
 *   api_call_body    each chunk of the body (uploads are parsed here)
 *   api_call_finish  the body is complete: run the handler, get the response
 *   api_call_free
 */
#ifndef TW_API_H
#define TW_API_H

#include <stddef.h>
#include <stdint.h>

#include "api_stats.h"
#include "status.h"
#include "store.h"

#define API_MAX_UPLOAD_DEFAULT (64u * 1024u * 1024u) /* bytes of one trip upload */
#define API_MAX_JSON_BODY (4u * 1024u * 1024u)       /* bytes of other JSON bodies */

typedef struct api_app_config {
    store_pool *pool;        /* borrowed: connections for handlers */
    api_stats *stats;        /* borrowed: read by GET /metrics */
    size_t max_upload_bytes; /* 0 = API_MAX_UPLOAD_DEFAULT */
    /* called (from a request thread) after a job was queued; may be NULL */
    void (*jobs_queued)(void *ctx);
    void *jobs_queued_ctx;
} api_app_config;

typedef struct api_app api_app;

/* New application over cfg (copied; its pointers are borrowed and must
 * outlive the app). OUT *out: api_app_free it. */
tw_status api_app_new(const api_app_config *cfg, api_app **out, tw_error *err);
void api_app_free(api_app *app); /* NULL no-op */

/* Where a request's headers and query arguments come from. Returns the
 * value (borrowed, valid until api_call_free) or NULL when absent; header
 * names are case-insensitive. */
typedef enum api_lookup_kind { API_LOOKUP_HEADER = 0, API_LOOKUP_QUERY = 1 } api_lookup_kind;
typedef const char *(*api_lookup_fn)(void *conn, api_lookup_kind kind, const char *key);

/* A response. body is malloc'd and owned by the struct (api_response_cleanup);
 * content_type and the header strings are static or inside the struct. */
typedef struct api_response {
    int status;               /* HTTP status */
    const char *content_type; /* static string */
    char *body;
    size_t len;
    char location[128];       /* Location header, "" when none */
    char allow[64];           /* Allow header (405), "" when none */
} api_response;

void api_response_init(api_response *r);
void api_response_cleanup(api_response *r); /* NULL no-op; reusable after */

typedef struct api_call api_call;

/* Start request `method url` (url: path without query). lookup/conn stay
 * valid until api_call_free. OUT *out (never NULL on TW_OK). */
tw_status api_call_begin(api_app *app, const char *method, const char *url, api_lookup_fn lookup,
                         void *conn, api_call **out);

/* 1 when the response is decided already (an error found in the headers or
 * in the body so far): the rest of the body is ignored. */
int api_call_decided(const api_call *c);

/* Feed the next len bytes of the body. */
void api_call_body(api_call *c, const char *data, size_t len);

/* The body is complete: run the handler. OUT *res (api_response_cleanup). */
void api_call_finish(api_call *c, api_response *res);

/* The decided response of api_call_decided (for answering early). OUT *res. */
void api_call_take_response(api_call *c, api_response *res);

/* The decided response, borrowed (valid until it is taken or the call is
 * freed); NULL when none is decided yet. */
const api_response *api_call_peek(const api_call *c);

/* Route index of the call for statistics (api_stats), or API_STATS_NO_ROUTE. */
int api_call_route(const api_call *c);

void api_call_free(api_call *c); /* NULL no-op */

/* The JSON text of job id as GET /v1/jobs/{id} answers it (the body of a job
 * webhook). OUT *out (cJSON_free). TW_ENOENT when there is no such job. */
tw_status api_job_json_text(store *s, int64_t id, char **out, tw_error *err);

#endif /* TW_API_H */
