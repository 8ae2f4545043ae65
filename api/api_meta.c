/* api_meta.c - /healthz, /metrics (Prometheus text) and /v1/openapi.json,
 * the last generated from the router table. */
#include <stdio.h>
#include <string.h>

#include "api_internal.h"
#include "store_jobs.h"
#include "store_migrate.h"
#include "store_trips.h"

void api_meta_healthz(api_req *req, api_response *res)
{
    (void)req; /* the daemon serves only after the database is open and migrated */
    static const char body[] = "{\"status\":\"ok\"}";
    api_buf b;
    api_buf_init(&b, sizeof body);
    if (api_buf_add(&b, body, sizeof body - 1) != TW_OK) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    api_body(res, 200, "application/json", &b);
}

static const char *api_meta_route_name(int i)
{
    return i >= 0 && (size_t)i < api_routes_count ? api_routes[i].name : NULL;
}

void api_meta_metrics(api_req *req, api_response *res)
{
    api_buf b;
    int64_t counts[STORE_JOB_STATE_COUNT];
    int64_t trips = 0;
    tw_error err;
    tw_status st;
    api_buf_init(&b, (size_t)16 << 20);
    if ((st = store_job_counts(req->db, counts, &err)) != TW_OK ||
        (st = store_trip_count(req->db, &trips, &err)) != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    st = req->app->cfg.stats ? api_stats_write(req->app->cfg.stats, api_meta_route_name, &b) : TW_OK;
    if (st == TW_OK)
        st = api_buf_printf(&b,
                            "# HELP tripwatt_job_queue_depth Jobs waiting for a worker.\n"
                            "# TYPE tripwatt_job_queue_depth gauge\n"
                            "tripwatt_job_queue_depth %lld\n"
                            "# HELP tripwatt_jobs Jobs by state.\n"
                            "# TYPE tripwatt_jobs gauge\n",
                            (long long)counts[STORE_JOB_QUEUED]);
    for (int i = 0; st == TW_OK && i < STORE_JOB_STATE_COUNT; i++)
        st = api_buf_printf(&b, "tripwatt_jobs{state=\"%s\"} %lld\n",
                            store_job_state_name((store_job_state)i), (long long)counts[i]);
    if (st == TW_OK)
        st = api_buf_printf(&b,
                            "# HELP tripwatt_trips_stored Trips in the database.\n"
                            "# TYPE tripwatt_trips_stored gauge\n"
                            "tripwatt_trips_stored %lld\n"
                            "# HELP tripwatt_schema_version Database schema version.\n"
                            "# TYPE tripwatt_schema_version gauge\n"
                            "tripwatt_schema_version %d\n",
                            (long long)trips, store_schema_latest());
    if (st != TW_OK) {
        api_buf_free(&b);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    api_body(res, 200, "text/plain; version=0.0.4; charset=utf-8", &b);
}

/* {"$ref": "#/components/schemas/NAME"} */
static cJSON *api_openapi_ref(const char *name)
{
    char ref[96];
    snprintf(ref, sizeof ref, "#/components/schemas/%s", name);
    cJSON *o = cJSON_CreateObject();
    if (o && !cJSON_AddStringToObject(o, "$ref", ref)) {
        cJSON_Delete(o);
        return NULL;
    }
    return o;
}

/* {"description": d, "content": {ctype: {"schema": schema}}} (schema taken). */
static cJSON *api_openapi_response(const char *description, const char *ctype, cJSON *schema)
{
    cJSON *r = cJSON_CreateObject();
    cJSON *c = r ? cJSON_AddObjectToObject(r, "content") : NULL;
    cJSON *m = c ? cJSON_AddObjectToObject(c, ctype) : NULL;
    if (!m || !schema || !cJSON_AddStringToObject(r, "description", description)) {
        cJSON_Delete(schema);
        cJSON_Delete(r);
        return NULL;
    }
    cJSON_AddItemToObject(m, "schema", schema);
    return r;
}

static cJSON *api_openapi_param(const char *name, const char *in, const char *type,
                                const char *description, int required)
{
    cJSON *p = cJSON_CreateObject();
    cJSON *s = p ? cJSON_AddObjectToObject(p, "schema") : NULL;
    if (!s || !cJSON_AddStringToObject(p, "name", name) || !cJSON_AddStringToObject(p, "in", in) ||
        !cJSON_AddBoolToObject(p, "required", required) ||
        !cJSON_AddStringToObject(p, "description", description) ||
        !cJSON_AddStringToObject(s, "type", type)) {
        cJSON_Delete(p);
        return NULL;
    }
    return p;
}

/* The operation object of route r. */
static cJSON *api_openapi_operation(const api_route *r)
{
    char code[8];
    cJSON *op = cJSON_CreateObject();
    cJSON *params = op ? cJSON_AddArrayToObject(op, "parameters") : NULL;
    cJSON *resp = op ? cJSON_AddObjectToObject(op, "responses") : NULL;
    if (!resp || !cJSON_AddStringToObject(op, "operationId", r->name) ||
        !cJSON_AddStringToObject(op, "summary", r->summary))
        goto out_delete;
    for (const char *p = strchr(r->pattern, '{'); p; p = strchr(p + 1, '{')) {
        char name[64];
        const char *e = strchr(p, '}');
        size_t n = e ? (size_t)(e - p - 1) : 0;
        if (!e || n == 0 || n >= sizeof name)
            goto out_delete;
        memcpy(name, p + 1, n);
        name[n] = '\0';
        if (!cJSON_AddItemToArray(params, api_openapi_param(name, "path", "string", "identifier", 1)))
            goto out_delete;
    }
    for (const api_param *q = r->query; q && q->name; q++)
        if (!cJSON_AddItemToArray(params, api_openapi_param(q->name, "query", q->type,
                                                            q->description, 0)))
            goto out_delete;
    if (r->content_types) {
        cJSON *rb = cJSON_AddObjectToObject(op, "requestBody");
        cJSON *c = rb ? cJSON_AddObjectToObject(rb, "content") : NULL;
        if (!c || !cJSON_AddBoolToObject(rb, "required", 1))
            goto out_delete;
        for (const api_body_doc *d = api_body_docs; d->route; d++)
            if (strcmp(d->route, r->name) == 0 &&
                !cJSON_AddStringToObject(rb, "description", d->description))
                goto out_delete;
        for (const char *const *ct = r->content_types; *ct; ct++) {
            cJSON *m = cJSON_AddObjectToObject(c, *ct);
            cJSON *s = m ? cJSON_AddObjectToObject(m, "schema") : NULL;
            if (!s || !cJSON_AddStringToObject(s, "type", strcmp(*ct, "text/csv") ? "object" : "string"))
                goto out_delete;
        }
    }
    snprintf(code, sizeof code, "%d", r->ok_status);
    if (r->ok_status == 204) {
        cJSON *ok = cJSON_AddObjectToObject(resp, code);
        if (!ok || !cJSON_AddStringToObject(ok, "description", "done"))
            goto out_delete;
    } else {
        const char *ct = strcmp(r->name, "metrics") == 0 ? "text/plain" : "application/json";
        cJSON *schema = cJSON_CreateObject();
        if (!schema || !cJSON_AddStringToObject(schema, "type", strcmp(ct, "text/plain") ? "object" : "string")) {
            cJSON_Delete(schema);
            goto out_delete;
        }
        cJSON *ok = api_openapi_response("success", ct, schema);
        if (!ok)
            goto out_delete;
        cJSON_AddItemToObject(resp, code, ok);
    }
    if (strcmp(r->name, "trips_post") == 0) { /* a duplicate answers 200 */
        cJSON *schema = cJSON_CreateObject();
        if (!schema || !cJSON_AddStringToObject(schema, "type", "object")) {
            cJSON_Delete(schema);
            goto out_delete;
        }
        cJSON *dup = api_openapi_response("the same bytes were stored before: duplicate true",
                                          "application/json", schema);
        if (!dup)
            goto out_delete;
        cJSON_AddItemToObject(resp, "200", dup);
    }
    cJSON *e = api_openapi_response("error", "application/json", api_openapi_ref("Error"));
    if (!e)
        goto out_delete;
    cJSON_AddItemToObject(resp, "default", e);
    return op;
out_delete:
    cJSON_Delete(op);
    return NULL;
}

/* components.schemas.Error */
static int api_openapi_error_schema(cJSON *schemas)
{
    const char *text =
        "{\"type\":\"object\",\"required\":[\"error\"],\"properties\":{\"error\":{\"type\":"
        "\"object\",\"required\":[\"code\",\"message\",\"details\"],\"properties\":{\"code\":{"
        "\"type\":\"string\"},\"message\":{\"type\":\"string\"},\"details\":{\"type\":\"object\","
        "\"properties\":{\"line\":{\"type\":\"integer\"},\"column\":{\"type\":[\"string\","
        "\"null\"]}}}}}}}";
    cJSON *e = cJSON_ParseWithLength(text, strlen(text));
    if (!e)
        return -1;
    cJSON_AddItemToObject(schemas, "Error", e);
    return 0;
}

tw_status api_openapi_build(cJSON **out)
{
    cJSON *doc = cJSON_CreateObject();
    cJSON *info = doc ? cJSON_AddObjectToObject(doc, "info") : NULL;
    cJSON *paths = doc ? cJSON_AddObjectToObject(doc, "paths") : NULL;
    cJSON *comp = doc ? cJSON_AddObjectToObject(doc, "components") : NULL;
    cJSON *schemas = comp ? cJSON_AddObjectToObject(comp, "schemas") : NULL;
    if (!schemas || !cJSON_AddStringToObject(doc, "openapi", "3.1.0") ||
        !cJSON_AddStringToObject(info, "title", "tripwatt") ||
        !cJSON_AddStringToObject(info, "version", "1") ||
        !cJSON_AddStringToObject(info, "description",
                                 "Electric-motorcycle energy use from trip logs "
                                 "(interfaces.md section 2)") ||
        api_openapi_error_schema(schemas) != 0)
        goto out_delete;
    for (size_t i = 0; i < api_routes_count; i++) {
        const api_route *r = &api_routes[i];
        cJSON *item = cJSON_GetObjectItemCaseSensitive(paths, r->pattern);
        char method[16];
        size_t n = strlen(r->method);
        if (n >= sizeof method)
            goto out_delete;
        for (size_t k = 0; k <= n; k++)
            method[k] = (char)(r->method[k] >= 'A' && r->method[k] <= 'Z' ? r->method[k] + 32 : r->method[k]);
        if (!item && !(item = cJSON_AddObjectToObject(paths, r->pattern)))
            goto out_delete;
        cJSON *op = api_openapi_operation(r);
        if (!op)
            goto out_delete;
        if (!cJSON_AddItemToObject(item, method, op)) {
            cJSON_Delete(op);
            goto out_delete;
        }
    }
    *out = doc;
    return TW_OK;
out_delete:
    cJSON_Delete(doc);
    return TW_ENOMEM;
}

void api_meta_openapi(api_req *req, api_response *res)
{
    cJSON *doc;
    (void)req;
    if (api_openapi_build(&doc) != TW_OK) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    api_json(res, 200, doc);
}
