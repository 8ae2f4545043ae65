/*
 * test_api.c - Check suite for api/ without a network: the OpenAPI document
 * and the router table stay in step (every route documented, every
 * documented operation routed), path matching, and calls decided from the
 * headers alone (404, 405, 413 from Content-Length, 415) with the error shape.
 */
#include <check.h>
#include <cjson/cJSON.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "api.h"
#include "api_internal.h"

START_TEST(test_openapi_matches_router)
{
    cJSON *doc = NULL;
    ck_assert_int_eq(api_openapi_build(&doc), TW_OK);
    ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(doc, "openapi")->valuestring, "3.1.0");
    const cJSON *paths = cJSON_GetObjectItemCaseSensitive(doc, "paths");
    size_t ops = 0;
    /* every documented operation routes to the route it names */
    for (const cJSON *p = paths->child; p; p = p->next) {
        for (const cJSON *m = p->child; m; m = m->next) {
            char method[16], params[API_MAX_PATH_PARAMS][128], allow[64], path[256];
            size_t n = strlen(m->string);
            ck_assert_uint_lt(n, sizeof method);
            for (size_t k = 0; k <= n; k++)
                method[k] = (char)(m->string[k] >= 'a' && m->string[k] <= 'z' ? m->string[k] - 32
                                                                               : m->string[k]);
            /* a concrete path: {x} -> 1 */
            size_t o = 0;
            for (const char *c = p->string; *c && o + 2 < sizeof path; c++) {
                if (*c == '{') {
                    path[o++] = '1';
                    c = strchr(c, '}');
                } else {
                    path[o++] = *c;
                }
            }
            path[o] = '\0';
            int i = api_route_find(method, path, params, allow, sizeof allow);
            ck_assert_msg(i >= 0, "%s %s not routed", method, p->string);
            ck_assert_str_eq(api_routes[i].pattern, p->string);
            ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(m, "operationId")->valuestring,
                             api_routes[i].name);
            ck_assert(cJSON_IsObject(cJSON_GetObjectItemCaseSensitive(m, "responses")));
            ops++;
        }
    }
    /* and every route is documented */
    ck_assert_uint_eq(ops, api_routes_count);
    for (size_t i = 0; i < api_routes_count; i++) {
        char lower[16];
        size_t n = strlen(api_routes[i].method);
        for (size_t k = 0; k <= n; k++)
            lower[k] = (char)(api_routes[i].method[k] >= 'A' && api_routes[i].method[k] <= 'Z'
                                  ? api_routes[i].method[k] + 32
                                  : api_routes[i].method[k]);
        const cJSON *item = cJSON_GetObjectItemCaseSensitive(paths, api_routes[i].pattern);
        ck_assert_msg(item && cJSON_GetObjectItemCaseSensitive(item, lower), "%s %s undocumented",
                      api_routes[i].method, api_routes[i].pattern);
    }
    cJSON_Delete(doc);
}
END_TEST

START_TEST(test_route_matching)
{
    char params[API_MAX_PATH_PARAMS][128], allow[64];
    int i = api_route_find("GET", "/v1/trips/42/series", params, allow, sizeof allow);
    ck_assert_int_ge(i, 0);
    ck_assert_str_eq(api_routes[i].name, "trips_series");
    ck_assert_str_eq(params[0], "42");
    ck_assert_int_eq(api_route_find("GET", "/v1/trips//series", params, allow, sizeof allow), -1);
    ck_assert_int_eq(api_route_find("PATCH", "/v1/trips/1", params, allow, sizeof allow), -2);
    ck_assert_str_eq(allow, "GET, DELETE");
    ck_assert_int_ge(api_route_find("GET", "/v1/trips/", params, allow, sizeof allow), 0);
    ck_assert_int_eq(api_route_find("GET", "/v1/tripsx", params, allow, sizeof allow), -1);
}
END_TEST

/* A fake request: headers and query from a small table. */
typedef struct fake_conn {
    const char *ctype;
    const char *clen;
} fake_conn;

static const char *fake_lookup(void *conn, api_lookup_kind kind, const char *key)
{
    fake_conn *f = conn;
    if (kind != API_LOOKUP_HEADER)
        return NULL;
    if (strcasecmp(key, "Content-Type") == 0)
        return f->ctype;
    if (strcasecmp(key, "Content-Length") == 0)
        return f->clen;
    return NULL;
}

typedef struct early_case {
    const char *method, *path, *ctype, *clen;
    int status;
    const char *code;
} early_case;

static const early_case early_cases[] = {
    {"GET", "/nope", NULL, NULL, 404, "not_found"},
    {"PUT", "/v1/trips", NULL, NULL, 405, "method_not_allowed"},
    {"POST", "/v1/trips", "text/plain", "10", 415, "unsupported_media_type"},
    {"POST", "/v1/trips", "text/csv", "67108865", 413, "too_large"},
    {"POST", "/v1/trips", "text/csv; charset=utf-8", "999999999999", 413, "too_large"},
};

START_TEST(test_decided_from_headers)
{
    api_app *app = NULL;
    api_app_config cfg = {0};
    tw_error err;
    ck_assert_int_eq(api_app_new(&cfg, &app, &err), TW_OK);
    for (size_t c = 0; c < sizeof early_cases / sizeof early_cases[0]; c++) {
        const early_case *e = &early_cases[c];
        fake_conn f = {e->ctype, e->clen};
        api_call *call = NULL;
        api_response res;
        ck_assert_int_eq(api_call_begin(app, e->method, e->path, fake_lookup, &f, &call), TW_OK);
        ck_assert_msg(api_call_decided(call), "%s %s: not decided", e->method, e->path);
        api_call_take_response(call, &res);
        ck_assert_int_eq(res.status, e->status);
        cJSON *j = cJSON_ParseWithLength(res.body, res.len);
        const cJSON *er = cJSON_GetObjectItemCaseSensitive(j, "error");
        ck_assert_str_eq(cJSON_GetObjectItemCaseSensitive(er, "code")->valuestring, e->code);
        ck_assert(cJSON_IsString(cJSON_GetObjectItemCaseSensitive(er, "message")));
        ck_assert(cJSON_IsObject(cJSON_GetObjectItemCaseSensitive(er, "details")));
        cJSON_Delete(j);
        api_response_cleanup(&res);
        api_call_free(call);
    }
    api_app_free(app);
}
END_TEST

START_TEST(test_buf_numbers)
{
    api_buf b;
    api_buf_init(&b, 1024);
    ck_assert_int_eq(api_buf_number(&b, 0.1, "null"), TW_OK);
    ck_assert_int_eq(api_buf_add(&b, ",", 1), TW_OK);
    ck_assert_int_eq(api_buf_number(&b, 1.0 / 3.0, "null"), TW_OK);
    ck_assert_int_eq(api_buf_add(&b, ",", 1), TW_OK);
    ck_assert_int_eq(api_buf_number(&b, 0.0 / 0.0, "null"), TW_OK);
    ck_assert_int_eq(api_buf_add(&b, ",", 1), TW_OK);
    ck_assert_int_eq(api_buf_number(&b, 600, "null"), TW_OK);
    ck_assert_str_eq(b.data, "0.1,0.3333333333333333,null,600");
    api_buf_free(&b);
    api_buf_init(&b, 4);
    ck_assert_int_eq(api_buf_add(&b, "abcd", 4), TW_OK);
    ck_assert_int_eq(api_buf_add(&b, "e", 1), TW_ETOOBIG);
    ck_assert_uint_eq(b.len, 4);
    api_buf_free(&b);
}
END_TEST

static Suite *api_suite(void)
{
    Suite *s = suite_create("api");
    TCase *tc = tcase_create("api");
    tcase_add_test(tc, test_openapi_matches_router);
    tcase_add_test(tc, test_route_matching);
    tcase_add_test(tc, test_decided_from_headers);
    tcase_add_test(tc, test_buf_numbers);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(api_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
