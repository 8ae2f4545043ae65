/* srv_log.c - JSON lines on stderr. */
#include "srv_log.h"

#include <stdatomic.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define SRV_LOG_LINE_MAX 8192 /* bytes of one line; longer lines are cut */

static atomic_int srv_log_min = SRV_LOG_INFO;
static const char *const srv_log_names[] = {"debug", "info", "warn", "error"};

void srv_log_set_level(srv_log_level level)
{
    atomic_store(&srv_log_min, (int)level);
}

int srv_log_enabled(srv_log_level level)
{
    return (int)level >= atomic_load_explicit(&srv_log_min, memory_order_relaxed);
}

int srv_log_parse_level(const char *s, srv_log_level *level)
{
    for (int i = 0; i < 4; i++)
        if (strcmp(s, srv_log_names[i]) == 0) {
            *level = (srv_log_level)i;
            return 0;
        }
    if (strcmp(s, "warning") == 0) {
        *level = SRV_LOG_WARN;
        return 0;
    }
    return -1;
}

void srv_log_begin(srv_log_line *l, srv_log_level level, const char *message)
{
    struct timespec ts;
    struct tm tm;
    char when[40];
    l->on = srv_log_enabled(level);
    api_buf_init(&l->b, SRV_LOG_LINE_MAX);
    if (!l->on)
        return;
    clock_gettime(CLOCK_REALTIME, &ts);
    gmtime_r(&ts.tv_sec, &tm);
    strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%S", &tm);
    (void)api_buf_printf(&l->b, "{\"time\":\"%s.%03ldZ\",\"level\":\"%s\",\"message\":", when,
                         ts.tv_nsec / 1000000L, srv_log_names[level]);
    (void)api_buf_json_string(&l->b, message);
}

void srv_log_str(srv_log_line *l, const char *key, const char *value)
{
    if (!l->on)
        return;
    (void)api_buf_printf(&l->b, ",\"%s\":", key);
    (void)api_buf_json_string(&l->b, value ? value : "");
}

void srv_log_int(srv_log_line *l, const char *key, long long value)
{
    if (l->on)
        (void)api_buf_printf(&l->b, ",\"%s\":%lld", key, value);
}

void srv_log_num(srv_log_line *l, const char *key, double value)
{
    if (!l->on)
        return;
    (void)api_buf_printf(&l->b, ",\"%s\":", key);
    (void)api_buf_number(&l->b, value, "null");
}

void srv_log_end(srv_log_line *l)
{
    if (l->on && api_buf_add(&l->b, "}\n", 2) == TW_OK) {
        const char *p = l->b.data;
        size_t left = l->b.len;
        while (left) {
            ssize_t n = write(STDERR_FILENO, p, left);
            if (n <= 0)
                break;
            p += n;
            left -= (size_t)n;
        }
    }
    api_buf_free(&l->b);
}

void srv_log_msg(srv_log_level level, const char *message, const char *error)
{
    srv_log_line l;
    srv_log_begin(&l, level, message);
    if (error)
        srv_log_str(&l, "error", error);
    srv_log_end(&l);
}
