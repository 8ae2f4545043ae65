/*
 * srv_http.h - the HTTP front of tripwattd: libmicrohttpd with its internal
 * epoll thread pool, bounded resources (connections in total and per client,
 * idle timeout, memory per connection), handing each request to api/ and
 * logging it.
 */
#ifndef TW_SRV_HTTP_H
#define TW_SRV_HTTP_H

#include "api.h"
#include "srv_config.h"
#include "status.h"

typedef struct srv_http srv_http;

/* Listen on cfg->host:cfg->port and serve app; stats (borrowed) counts every
 * request. OUT *out: srv_http_stop it. */
tw_status srv_http_start(const srv_config *cfg, api_app *app, api_stats *stats, srv_http **out,
                         tw_error *err);

/* The port actually bound (useful with port 0). */
unsigned srv_http_port(const srv_http *h);

/* Stop accepting new connections (requests in flight go on). */
void srv_http_quiesce(srv_http *h);

/* Finish requests in flight, close every connection, free. NULL no-op. */
void srv_http_stop(srv_http *h);

#endif /* TW_SRV_HTTP_H */
