/* store_json.c - an exact JSON printer for stored profiles. */
#include "store_json.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STORE_JSON_MAX_DEPTH 64 /* nesting accepted */

typedef struct store_json_buf {
    char *p;
    size_t len, cap;
    int failed;
} store_json_buf;

static void store_json_add(store_json_buf *b, const char *s, size_t n)
{
    if (b->failed)
        return;
    if (b->len + n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 1024;
        while (cap < b->len + n + 1)
            cap *= 2;
        char *q = realloc(b->p, cap);
        if (!q) {
            b->failed = 1;
            return;
        }
        b->p = q;
        b->cap = cap;
    }
    memcpy(b->p + b->len, s, n);
    b->len += n;
    b->p[b->len] = '\0';
}

static void store_json_number(store_json_buf *b, double v)
{
    char num[40];
    int n = 0;
    if (!isfinite(v)) {
        store_json_add(b, "null", 4);
        return;
    }
    for (int prec = 15; prec <= 17; prec++) {
        n = snprintf(num, sizeof num, "%.*g", prec, v);
        if (strtod(num, NULL) == v)
            break;
    }
    store_json_add(b, num, (size_t)n);
}

static void store_json_string(store_json_buf *b, const char *s)
{
    store_json_add(b, "\"", 1);
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        char esc[8];
        if (*p == '"' || *p == '\\') {
            esc[0] = '\\';
            esc[1] = (char)*p;
            store_json_add(b, esc, 2);
        } else if (*p < 0x20) {
            int n = snprintf(esc, sizeof esc, "\\u%04x", *p);
            store_json_add(b, esc, (size_t)n);
        } else {
            store_json_add(b, (const char *)p, 1);
        }
    }
    store_json_add(b, "\"", 1);
}

static void store_json_item(store_json_buf *b, const cJSON *it, int depth)
{
    if (depth > STORE_JSON_MAX_DEPTH) {
        b->failed = 1;
        return;
    }
    if (cJSON_IsNumber(it)) {
        store_json_number(b, it->valuedouble);
    } else if (cJSON_IsString(it)) {
        store_json_string(b, it->valuestring ? it->valuestring : "");
    } else if (cJSON_IsTrue(it)) {
        store_json_add(b, "true", 4);
    } else if (cJSON_IsFalse(it)) {
        store_json_add(b, "false", 5);
    } else if (cJSON_IsRaw(it)) {
        store_json_add(b, it->valuestring, strlen(it->valuestring));
    } else if (cJSON_IsArray(it) || cJSON_IsObject(it)) {
        int obj = cJSON_IsObject(it);
        store_json_add(b, obj ? "{" : "[", 1);
        for (const cJSON *c = it->child; c; c = c->next) {
            if (c != it->child)
                store_json_add(b, ",", 1);
            if (obj) {
                store_json_string(b, c->string ? c->string : "");
                store_json_add(b, ":", 1);
            }
            store_json_item(b, c, depth + 1);
        }
        store_json_add(b, obj ? "}" : "]", 1);
    } else {
        store_json_add(b, "null", 4);
    }
}

tw_status store_json_print(const cJSON *item, char **out)
{
    store_json_buf b = {NULL, 0, 0, 0};
    store_json_item(&b, item, 0);
    if (b.failed || !b.p) {
        free(b.p);
        return TW_ENOMEM;
    }
    *out = b.p;
    return TW_OK;
}
