/*
 * srv_log.h - logs: one JSON object per line on stderr, written with one
 * write(2) so that lines from different threads never interleave.
 *   {"time":"2026-03-02T07:15:04.123Z","level":"info","message":"request",
 *    "request_id":17,"method":"GET","path":"/v1/trips/3","status":200,
 *    "duration_ms":0.41}
 */
#ifndef TW_SRV_LOG_H
#define TW_SRV_LOG_H

#include "api_buf.h"

typedef enum srv_log_level {
    SRV_LOG_DEBUG = 0,
    SRV_LOG_INFO,
    SRV_LOG_WARN,
    SRV_LOG_ERROR
} srv_log_level;

/* Lines below level are dropped (process-wide setting; default info). */
void srv_log_set_level(srv_log_level level);
int srv_log_enabled(srv_log_level level);
/* "debug" | "info" | "warn" | "error" -> OUT *level; 0 on success. */
int srv_log_parse_level(const char *s, srv_log_level *level);

/* One line under construction (on the caller's stack). */
typedef struct srv_log_line {
    api_buf b;
    int on; /* 0: level filtered out, every call is a no-op */
} srv_log_line;

/* Start a line with time, level and message. */
void srv_log_begin(srv_log_line *l, srv_log_level level, const char *message);
void srv_log_str(srv_log_line *l, const char *key, const char *value);
void srv_log_int(srv_log_line *l, const char *key, long long value);
void srv_log_num(srv_log_line *l, const char *key, double value);
/* Write the line and free it. */
void srv_log_end(srv_log_line *l);

/* A line with just a message (and an optional "error" text). */
void srv_log_msg(srv_log_level level, const char *message, const char *error);

#endif /* TW_SRV_LOG_H */
