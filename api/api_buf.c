/* api_buf.c - growable, capped byte buffer. */
#include "api_buf.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void api_buf_init(api_buf *b, size_t max)
{
    b->data = NULL;
    b->len = 0;
    b->alloc = 0;
    b->max = max;
}

void api_buf_free(api_buf *b)
{
    if (!b)
        return;
    free(b->data);
    b->data = NULL;
    b->len = 0;
    b->alloc = 0;
}

tw_status api_buf_reserve(api_buf *b, size_t n)
{
    if (n > b->max)
        return TW_ETOOBIG;
    if (n + 1 <= b->alloc)
        return TW_OK;
    size_t want = b->alloc ? b->alloc : 256;
    while (want < n + 1)
        want = want > SIZE_MAX / 2 ? n + 1 : want * 2;
    if (want > b->max + 1)
        want = b->max + 1; /* room for the NUL past a full buffer */
    char *p = realloc(b->data, want);
    if (!p)
        return TW_ENOMEM;
    b->data = p;
    b->alloc = want;
    return TW_OK;
}

tw_status api_buf_add(api_buf *b, const void *data, size_t len)
{
    if (len > b->max - b->len)
        return TW_ETOOBIG;
    tw_status st = api_buf_reserve(b, b->len + len);
    if (st != TW_OK)
        return st;
    if (len)
        memcpy(b->data + b->len, data, len);
    b->len += len;
    b->data[b->len] = '\0';
    return TW_OK;
}

tw_status api_buf_str(api_buf *b, const char *s)
{
    return api_buf_add(b, s, strlen(s));
}

tw_status api_buf_printf(api_buf *b, const char *fmt, ...)
{
    char small[256];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(small, sizeof small, fmt, ap);
    va_end(ap);
    if (n < 0)
        return TW_EINVAL;
    if ((size_t)n < sizeof small)
        return api_buf_add(b, small, (size_t)n);
    tw_status st = api_buf_reserve(b, b->len + (size_t)n);
    if (st != TW_OK)
        return st;
    va_start(ap, fmt);
    vsnprintf(b->data + b->len, (size_t)n + 1, fmt, ap);
    va_end(ap);
    b->len += (size_t)n;
    return TW_OK;
}

tw_status api_buf_number(api_buf *b, double v, const char *null_text)
{
    char num[32];
    if (!isfinite(v))
        return api_buf_str(b, null_text);
    if (v == floor(v) && fabs(v) < 1e15) {
        int n = snprintf(num, sizeof num, "%.0f", v);
        return api_buf_add(b, num, (size_t)n);
    }
    int n = 0;
    for (int prec = 15; prec <= 17; prec++) { /* shortest that reads back exactly */
        n = snprintf(num, sizeof num, "%.*g", prec, v);
        if (strtod(num, NULL) == v)
            break;
    }
    return api_buf_add(b, num, (size_t)n);
}

tw_status api_buf_json_string(api_buf *b, const char *s)
{
    tw_status st = api_buf_add(b, "\"", 1);
    const unsigned char *p = (const unsigned char *)s;
    const unsigned char *run = p;
    for (; st == TW_OK && *p; p++) {
        if (*p >= 0x20 && *p != '"' && *p != '\\')
            continue;
        if (p > run && (st = api_buf_add(b, run, (size_t)(p - run))) != TW_OK)
            return st;
        switch (*p) {
        case '"': st = api_buf_add(b, "\\\"", 2); break;
        case '\\': st = api_buf_add(b, "\\\\", 2); break;
        case '\n': st = api_buf_add(b, "\\n", 2); break;
        case '\r': st = api_buf_add(b, "\\r", 2); break;
        case '\t': st = api_buf_add(b, "\\t", 2); break;
        default: st = api_buf_printf(b, "\\u%04x", *p); break;
        }
        run = p + 1;
    }
    if (st == TW_OK && p > run)
        st = api_buf_add(b, run, (size_t)(p - run));
    if (st == TW_OK)
        st = api_buf_add(b, "\"", 1);
    return st;
}

void api_buf_take(api_buf *b, char **data, size_t *len)
{
    *data = b->data;
    *len = b->len;
    b->data = NULL;
    b->len = 0;
    b->alloc = 0;
}
