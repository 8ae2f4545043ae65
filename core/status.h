/*
 * status.h - one status type for the whole project, made from one table.
 *
 * TW_STATUS_MAP(XX) generates both the enum and tw_strerror(), as libuv's
 * UV_ERRNO_MAP does. A tw_error carries the detail of a failure (a message,
 * and for input errors the line and column where it happened) from the CSV
 * parser up to the HTTP response.
 */
#ifndef TW_STATUS_H
#define TW_STATUS_H

#include <stddef.h>

#define TW_STATUS_MAP(XX)                                                  \
    XX(OK, "ok", "success")                                                \
    XX(EINVAL, "invalid_argument", "invalid argument")                     \
    XX(ENOMEM, "out_of_memory", "out of memory")                           \
    XX(EPARSE, "malformed_input", "malformed input")                       \
    XX(ERANGE, "out_of_range", "value out of range")                       \
    XX(ETOOBIG, "too_large", "input exceeds a stated limit")               \
    XX(ENOENT, "not_found", "not found")                                   \
    XX(EEXIST, "already_exists", "already exists")                         \
    XX(EIO, "io_error", "input/output error")                              \
    XX(EDB, "storage_error", "storage error")                              \
    XX(ENODATA, "no_data", "not enough data")                              \
    XX(ECONFLICT, "conflict", "conflicting state")                         \
    XX(EVERSION, "unsupported_version", "unsupported version")             \
    XX(EINTERNAL, "internal_error", "internal error")

typedef enum tw_status {
#define TW_STATUS_ENUM_(name, code, text) TW_##name,
    TW_STATUS_MAP(TW_STATUS_ENUM_)
#undef TW_STATUS_ENUM_
    TW_STATUS_COUNT_
} tw_status;

/* Human text of a status ("malformed input"). Static storage; never NULL. */
const char *tw_strerror(tw_status st);

/* Stable snake_case code of a status ("malformed_input"), used in the JSON
 * error shape of the API. Static storage; never NULL. */
const char *tw_status_code(tw_status st);

#define TW_ERROR_MESSAGE_MAX 256
#define TW_ERROR_COLUMN_MAX 64

/* Detail of one failure. Caller owns it (usually on the stack); functions that
 * fail fill it when a non-NULL pointer is given. line is 1-based, 0 when the
 * failure is not tied to a line; column is "" when not tied to a column. */
typedef struct tw_error {
    long line;
    char column[TW_ERROR_COLUMN_MAX];
    char message[TW_ERROR_MESSAGE_MAX];
} tw_error;

/* Reset err to "no error". err may be NULL (no-op). */
void tw_error_clear(tw_error *err);

/* Fill err (may be NULL: no-op) with line, column (may be NULL) and a
 * printf-style message, truncated to the buffer. Returns st so that callers
 * can write `return tw_error_set(err, TW_EPARSE, ...)`. */
tw_status tw_error_set(tw_error *err, tw_status st, long line, const char *column,
                       const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));

#endif /* TW_STATUS_H */
