/* api_http.c - response and request helpers shared by the handlers. */
#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_internal.h"
#include "tripio.h"

int api_http_status(tw_status st)
{
    switch (st) {
    case TW_OK: return 200;
    case TW_EINVAL:
    case TW_EPARSE:
    case TW_ERANGE:
    case TW_ENODATA:
    case TW_EVERSION: return 400;
    case TW_ETOOBIG: return 413;
    case TW_ENOENT: return 404;
    case TW_EEXIST:
    case TW_ECONFLICT: return 409;
    case TW_ENOMEM: return 503;
    default: return 500;
    }
}

/* The fixed reply when even the error cannot be built. */
static void api_error_fallback(api_response *res)
{
    static const char body[] =
        "{\"error\":{\"code\":\"out_of_memory\",\"message\":\"out of memory\",\"details\":{}}}";
    free(res->body);
    res->body = malloc(sizeof body);
    res->status = 503;
    res->content_type = "application/json";
    if (res->body) {
        memcpy(res->body, body, sizeof body - 1);
        res->len = sizeof body - 1;
    } else {
        res->len = 0;
    }
}

void api_error(api_response *res, int status, const char *code, const char *message,
               cJSON *details)
{
    cJSON *root = cJSON_CreateObject();
    cJSON *e = root ? cJSON_AddObjectToObject(root, "error") : NULL;
    if (!details)
        details = cJSON_CreateObject();
    if (!e || !details || !cJSON_AddStringToObject(e, "code", code) ||
        !cJSON_AddStringToObject(e, "message", message)) {
        cJSON_Delete(details);
        cJSON_Delete(root);
        api_error_fallback(res);
        return;
    }
    cJSON_AddItemToObject(e, "details", details);
    api_json(res, status, root);
}

void api_error_tw(api_response *res, tw_status st, const tw_error *err)
{
    cJSON *d = cJSON_CreateObject();
    const char *msg = err && err->message[0] ? err->message : tw_strerror(st);
    if (d && err && err->line > 0) {
        if (!cJSON_AddNumberToObject(d, "line", (double)err->line) ||
            !(err->column[0] ? cJSON_AddStringToObject(d, "column", err->column)
                             : cJSON_AddNullToObject(d, "column"))) {
            cJSON_Delete(d);
            d = NULL;
        }
    } else if (d && err && err->column[0] && !cJSON_AddStringToObject(d, "column", err->column)) {
        cJSON_Delete(d);
        d = NULL;
    }
    api_error(res, api_http_status(st), tw_status_code(st), msg, d);
}

void api_json(api_response *res, int status, cJSON *obj)
{
    char *text = obj ? cJSON_PrintUnformatted(obj) : NULL;
    cJSON_Delete(obj);
    if (!text) {
        api_error_fallback(res);
        return;
    }
    free(res->body);
    res->status = status;
    res->content_type = "application/json";
    res->body = text; /* cJSON's default allocator is malloc */
    res->len = strlen(text);
}

void api_body(api_response *res, int status, const char *content_type, api_buf *b)
{
    free(res->body);
    res->status = status;
    res->content_type = content_type;
    api_buf_take(b, &res->body, &res->len);
}

const char *api_query(const api_req *req, const char *key)
{
    return req->lookup ? req->lookup(req->conn, API_LOOKUP_QUERY, key) : NULL;
}

const char *api_header(const api_req *req, const char *key)
{
    return req->lookup ? req->lookup(req->conn, API_LOOKUP_HEADER, key) : NULL;
}

int api_parse_id(const char *s, int64_t *id)
{
    char *end;
    if (!s || !*s || !isdigit((unsigned char)s[0]))
        return -1;
    errno = 0;
    long long v = strtoll(s, &end, 10);
    if (errno || *end || v <= 0)
        return -1;
    *id = v;
    return 0;
}

int api_parse_number(const char *s, double *v)
{
    char *end;
    if (!s || !*s)
        return -1;
    errno = 0;
    double x = strtod(s, &end);
    if (errno || *end || !isfinite(x))
        return -1;
    *v = x;
    return 0;
}

int api_parse_time(const char *s, double *epoch_s)
{
    if (!s || !*s)
        return -1;
    if (api_parse_number(s, epoch_s) == 0)
        return 0;
    return tripio_parse_iso8601(s, strlen(s), epoch_s) == TW_OK ? 0 : -1;
}

void api_media_type(const char *header, char *buf, size_t size)
{
    size_t n = 0;
    if (!size)
        return;
    if (header) {
        while (*header == ' ')
            header++;
        for (; header[n] && header[n] != ';' && header[n] != ' ' && n + 1 < size; n++)
            buf[n] = (char)tolower((unsigned char)header[n]);
    }
    buf[n] = '\0';
}

int api_accepts_csv(const api_req *req)
{
    const char *a = api_header(req, "Accept");
    return a && strstr(a, "text/csv") != NULL;
}

int api_add_time(cJSON *obj, const char *name, double epoch_s)
{
    char buf[32];
    if (!isfinite(epoch_s))
        return cJSON_AddNullToObject(obj, name) ? 0 : -1;
    tripio_format_iso8601(epoch_s, buf, sizeof buf);
    return cJSON_AddStringToObject(obj, name, buf) ? 0 : -1;
}

int api_add_number(cJSON *obj, const char *name, double v)
{
    if (!isfinite(v))
        return cJSON_AddNullToObject(obj, name) ? 0 : -1;
    return cJSON_AddNumberToObject(obj, name, v) ? 0 : -1;
}

int api_add_raw(cJSON *obj, const char *name, const char *json)
{
    if (!json)
        return cJSON_AddNullToObject(obj, name) ? 0 : -1;
    return cJSON_AddRawToObject(obj, name, json) ? 0 : -1;
}
