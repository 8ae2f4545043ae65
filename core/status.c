/* status.c - tw_strerror, tw_status_code and the error detail helpers. */
#include "status.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

const char *tw_strerror(tw_status st)
{
    switch (st) {
#define TW_STATUS_TEXT_(name, code, text) \
    case TW_##name:                       \
        return text;
        TW_STATUS_MAP(TW_STATUS_TEXT_)
#undef TW_STATUS_TEXT_
    default:
        return "unknown status";
    }
}

const char *tw_status_code(tw_status st)
{
    switch (st) {
#define TW_STATUS_CODE_(name, code, text) \
    case TW_##name:                       \
        return code;
        TW_STATUS_MAP(TW_STATUS_CODE_)
#undef TW_STATUS_CODE_
    default:
        return "unknown";
    }
}

void tw_error_clear(tw_error *err)
{
    if (!err)
        return;
    err->line = 0;
    err->column[0] = '\0';
    err->message[0] = '\0';
}

tw_status tw_error_set(tw_error *err, tw_status st, long line, const char *column,
                       const char *fmt, ...)
{
    if (!err)
        return st;
    err->line = line;
    snprintf(err->column, sizeof err->column, "%s", column ? column : "");
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->message, sizeof err->message, fmt, ap);
    va_end(ap);
    return st;
}
