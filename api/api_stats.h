/*
 * api_stats.h - request counters and latency histograms by route and status,
 * for the Prometheus exposition of GET /metrics. Lock-free (relaxed atomic
 * counters): the server records every finished request from its threads.
 */
#ifndef TW_API_STATS_H
#define TW_API_STATS_H

#include <stddef.h>

#include "api_buf.h"
#include "status.h"

#define API_STATS_MAX_ROUTES 48 /* router routes + 1 for "no route" */
#define API_STATS_NO_ROUTE (API_STATS_MAX_ROUTES - 1)

typedef struct api_stats api_stats;

/* New counters, all 0. OUT *out: api_stats_free it. */
tw_status api_stats_new(api_stats **out);
void api_stats_free(api_stats *st); /* NULL no-op */

/* Count one request of route (router index or API_STATS_NO_ROUTE) answered
 * with HTTP status after duration_s seconds. Thread-safe. */
void api_stats_record(api_stats *st, int route, int status, double duration_s);

/* Append the counters as Prometheus text to b. route_name(i) names route i
 * (NULL past the end). */
tw_status api_stats_write(const api_stats *st, const char *(*route_name)(int i), api_buf *b);

/* Total requests recorded (all routes). */
unsigned long long api_stats_total(const api_stats *st);

#endif /* TW_API_STATS_H */
