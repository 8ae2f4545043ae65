/* api_stats.c - Prometheus counters of the HTTP API. */
#include "api_stats.h"

#include <stdatomic.h>
#include <stdlib.h>

/* HTTP statuses counted by name; anything else lands in "other". */
static const int api_stats_codes[] = {200, 201, 202, 204, 400, 404, 405, 409,
                                      413, 415, 422, 500, 503};
#define API_STATS_NCODES (sizeof api_stats_codes / sizeof api_stats_codes[0])
#define API_STATS_OTHER API_STATS_NCODES

/* Histogram bounds in seconds (Prometheus `le`), +Inf implied. */
static const double api_stats_bounds[] = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                          0.05,   0.1,   0.25,   0.5,   1,    2.5, 10};
#define API_STATS_NBUCKETS (sizeof api_stats_bounds / sizeof api_stats_bounds[0])

struct api_stats {
    atomic_ullong count[API_STATS_MAX_ROUTES][API_STATS_NCODES + 1];
    atomic_ullong bucket[API_STATS_MAX_ROUTES][API_STATS_NBUCKETS + 1]; /* non-cumulative */
    atomic_ullong sum_us[API_STATS_MAX_ROUTES];                        /* microseconds */
};

tw_status api_stats_new(api_stats **out)
{
    api_stats *st = calloc(1, sizeof *st); /* all-zero bits are 0 for atomics here */
    if (!st)
        return TW_ENOMEM;
    *out = st;
    return TW_OK;
}

void api_stats_free(api_stats *st)
{
    free(st);
}

void api_stats_record(api_stats *st, int route, int status, double duration_s)
{
    if (!st)
        return;
    if (route < 0 || route >= API_STATS_MAX_ROUTES)
        route = API_STATS_NO_ROUTE;
    size_t c = API_STATS_OTHER;
    for (size_t i = 0; i < API_STATS_NCODES; i++)
        if (api_stats_codes[i] == status)
            c = i;
    size_t b = API_STATS_NBUCKETS;
    for (size_t i = 0; i < API_STATS_NBUCKETS; i++)
        if (duration_s <= api_stats_bounds[i]) {
            b = i;
            break;
        }
    atomic_fetch_add_explicit(&st->count[route][c], 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&st->bucket[route][b], 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&st->sum_us[route],
                              (unsigned long long)(duration_s > 0 ? duration_s * 1e6 : 0),
                              memory_order_relaxed);
}

unsigned long long api_stats_total(const api_stats *st)
{
    unsigned long long n = 0;
    for (int r = 0; r < API_STATS_MAX_ROUTES; r++)
        for (size_t c = 0; c <= API_STATS_NCODES; c++)
            n += atomic_load_explicit(&st->count[r][c], memory_order_relaxed);
    return n;
}

static const char *api_stats_route(const char *(*route_name)(int i), int r)
{
    if (r == API_STATS_NO_ROUTE)
        return "none";
    return route_name(r);
}

tw_status api_stats_write(const api_stats *st, const char *(*route_name)(int i), api_buf *b)
{
    tw_status ret = api_buf_str(b, "# HELP tripwatt_http_requests_total HTTP requests by route and status.\n"
                                   "# TYPE tripwatt_http_requests_total counter\n");
    for (int r = 0; ret == TW_OK && r < API_STATS_MAX_ROUTES; r++) {
        const char *name = api_stats_route(route_name, r);
        if (!name)
            continue;
        for (size_t c = 0; ret == TW_OK && c <= API_STATS_NCODES; c++) {
            unsigned long long n = atomic_load_explicit(&st->count[r][c], memory_order_relaxed);
            if (n == 0)
                continue;
            if (c == API_STATS_OTHER)
                ret = api_buf_printf(b, "tripwatt_http_requests_total{route=\"%s\",status=\"other\"} %llu\n",
                                     name, n);
            else
                ret = api_buf_printf(b, "tripwatt_http_requests_total{route=\"%s\",status=\"%d\"} %llu\n",
                                     name, api_stats_codes[c], n);
        }
    }
    if (ret == TW_OK)
        ret = api_buf_str(b, "# HELP tripwatt_http_request_duration_seconds Time from the request's "
                             "first byte to its response, by route.\n"
                             "# TYPE tripwatt_http_request_duration_seconds histogram\n");
    for (int r = 0; ret == TW_OK && r < API_STATS_MAX_ROUTES; r++) {
        const char *name = api_stats_route(route_name, r);
        unsigned long long cum = 0;
        if (!name)
            continue;
        for (size_t k = 0; k <= API_STATS_NBUCKETS; k++)
            cum += atomic_load_explicit(&st->bucket[r][k], memory_order_relaxed);
        if (cum == 0)
            continue;
        unsigned long long total = cum;
        cum = 0;
        for (size_t k = 0; ret == TW_OK && k < API_STATS_NBUCKETS; k++) {
            cum += atomic_load_explicit(&st->bucket[r][k], memory_order_relaxed);
            ret = api_buf_printf(b, "tripwatt_http_request_duration_seconds_bucket{route=\"%s\",le=\"%g\"} %llu\n",
                                 name, api_stats_bounds[k], cum);
        }
        if (ret == TW_OK)
            ret = api_buf_printf(b,
                                 "tripwatt_http_request_duration_seconds_bucket{route=\"%s\",le=\"+Inf\"} %llu\n"
                                 "tripwatt_http_request_duration_seconds_sum{route=\"%s\"} %.6f\n"
                                 "tripwatt_http_request_duration_seconds_count{route=\"%s\"} %llu\n",
                                 name, total, name,
                                 (double)atomic_load_explicit(&st->sum_us[r], memory_order_relaxed) * 1e-6,
                                 name, total);
    }
    return ret;
}
