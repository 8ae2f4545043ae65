/* srv_http.c - libmicrohttpd adapter: access handler -> api_call. */
#include "srv_http.h"

#include <arpa/inet.h>
#include <math.h>
#include <stdarg.h>
#include <microhttpd.h>
#include <netdb.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

#include "srv_log.h"

#define SRV_HTTP_DISCARD_MIN ((size_t)64 << 20) /* bytes, see discard_max */

struct srv_http {
    struct MHD_Daemon *d;
    api_app *app;
    api_stats *stats;
    size_t discard_max;    /* bytes of a rejected body read before dropping the connection */
    unsigned port;
    atomic_ullong next_id; /* request ids */
    int quiesced;
};

/* State of one request, from its first access-handler call to completion. */
typedef struct srv_request {
    unsigned long long id;
    double t0_s;           /* monotonic s */
    api_call *call;
    int status;            /* sent status, 0 before */
    size_t discarded;      /* body bytes ignored after the answer was decided */
    int tried_early;       /* tried to answer before the end of the body */
    char method[16];
    char path[256];
} srv_request;

static double srv_http_mono_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static const char *srv_http_lookup(void *conn, api_lookup_kind kind, const char *key)
{
    return MHD_lookup_connection_value((struct MHD_Connection *)conn,
                                       kind == API_LOOKUP_HEADER ? MHD_HEADER_KIND
                                                                 : MHD_GET_ARGUMENT_KIND,
                                       key);
}

/* Queue a copy of res, leaving res as it is (an early answer that
 * libmicrohttpd may refuse in the middle of a body). */
static enum MHD_Result srv_http_send_copy(struct MHD_Connection *conn, srv_request *r,
                                          const api_response *res);

/* Send res (its body is handed to libmicrohttpd). */
static enum MHD_Result srv_http_send(struct MHD_Connection *conn, srv_request *r,
                                     api_response *res)
{
    struct MHD_Response *mr;
    char rid[32];
    if (res->status <= 0) { /* a response already sent or lost: nothing to say */
        api_response_cleanup(res);
        return MHD_NO;
    }
    if (res->body && res->len) {
        mr = MHD_create_response_from_buffer(res->len, res->body, MHD_RESPMEM_MUST_FREE);
        if (mr)
            res->body = NULL; /* libmicrohttpd frees it */
    } else {
        mr = MHD_create_response_from_buffer(0, (void *)"", MHD_RESPMEM_PERSISTENT);
    }
    if (!mr) {
        api_response_cleanup(res);
        return MHD_NO;
    }
    snprintf(rid, sizeof rid, "%llu", r->id);
    if ((res->len && MHD_add_response_header(mr, MHD_HTTP_HEADER_CONTENT_TYPE, res->content_type) != MHD_YES) ||
        MHD_add_response_header(mr, "X-Request-Id", rid) != MHD_YES ||
        (res->location[0] && MHD_add_response_header(mr, MHD_HTTP_HEADER_LOCATION, res->location) != MHD_YES) ||
        (res->allow[0] && MHD_add_response_header(mr, MHD_HTTP_HEADER_ALLOW, res->allow) != MHD_YES)) {
        MHD_destroy_response(mr);
        api_response_cleanup(res);
        return MHD_NO;
    }
    enum MHD_Result ok = MHD_queue_response(conn, (unsigned)res->status, mr);
    if (ok == MHD_YES)
        r->status = res->status;
    MHD_destroy_response(mr);
    api_response_cleanup(res);
    return ok;
}

static enum MHD_Result srv_http_send_copy(struct MHD_Connection *conn, srv_request *r,
                                          const api_response *res)
{
    api_response copy = *res;
    copy.body = NULL;
    if (res->len) {
        copy.body = malloc(res->len);
        if (!copy.body)
            return MHD_NO;
        memcpy(copy.body, res->body, res->len);
    }
    return srv_http_send(conn, r, &copy);
}

static enum MHD_Result srv_http_access(void *cls, struct MHD_Connection *conn, const char *url,
                                       const char *method, const char *version,
                                       const char *upload_data, size_t *upload_data_size,
                                       void **con_cls)
{
    srv_http *h = cls;
    srv_request *r = *con_cls;
    api_response res;
    (void)version;
    if (!r) {
        r = calloc(1, sizeof *r);
        if (!r)
            return MHD_NO;
        r->id = atomic_fetch_add(&h->next_id, 1) + 1;
        r->t0_s = srv_http_mono_s();
        snprintf(r->method, sizeof r->method, "%s", method);
        snprintf(r->path, sizeof r->path, "%s", url);
        *con_cls = r;
        if (api_call_begin(h->app, method, url, srv_http_lookup, conn, &r->call) != TW_OK)
            return MHD_NO;
        if (api_call_decided(r->call)) {
            /* answered from the headers alone (404, 405, 413 from
             * Content-Length, 415 ...): the body is never read */
            api_call_take_response(r->call, &res);
            return srv_http_send(conn, r, &res);
        }
        return MHD_YES;
    }
    if (r->status) { /* answered already: drain what the client still sends */
        *upload_data_size = 0;
        return MHD_YES;
    }
    if (*upload_data_size) {
        size_t n = *upload_data_size;
        *upload_data_size = 0;
        if (!api_call_decided(r->call))
            api_call_body(r->call, upload_data, n);
        if (api_call_decided(r->call)) {
            /* too large or malformed while streaming: answer now when
             * libmicrohttpd lets us, else ignore the rest and answer at the
             * end; drop a client that keeps sending far past the limit */
            if (!r->tried_early) {
                r->tried_early = 1;
                if (srv_http_send_copy(conn, r, api_call_peek(r->call)) == MHD_YES)
                    return MHD_YES;
            }
            r->discarded += n;
            return r->discarded > h->discard_max ? MHD_NO : MHD_YES;
        }
        return MHD_YES;
    }
    api_call_finish(r->call, &res);
    return srv_http_send(conn, r, &res);
}

static void srv_http_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
                               enum MHD_RequestTerminationCode toe)
{
    srv_http *h = cls;
    srv_request *r = *con_cls;
    (void)conn;
    if (!r)
        return;
    double ms = (srv_http_mono_s() - r->t0_s) * 1e3;
    int route = r->call ? api_call_route(r->call) : API_STATS_NO_ROUTE;
    api_stats_record(h->stats, route, r->status, ms * 1e-3);
    srv_log_level lvl = r->status >= 500 || r->status == 0 ? SRV_LOG_WARN : SRV_LOG_INFO;
    if (srv_log_enabled(lvl)) {
        srv_log_line l;
        srv_log_begin(&l, lvl, toe == MHD_REQUEST_TERMINATED_COMPLETED_OK ? "request" : "request aborted");
        srv_log_int(&l, "request_id", (long long)r->id);
        srv_log_str(&l, "method", r->method);
        srv_log_str(&l, "path", r->path);
        srv_log_int(&l, "status", r->status);
        srv_log_num(&l, "duration_ms", round(ms * 1e3) / 1e3);
        srv_log_end(&l);
    }
    api_call_free(r->call);
    free(r);
    *con_cls = NULL;
}

static void srv_http_mhd_log(void *cls, const char *fmt, va_list ap)
{
    char msg[512];
    (void)cls;
    vsnprintf(msg, sizeof msg, fmt, ap);
    size_t n = strlen(msg);
    while (n && (msg[n - 1] == '\n' || msg[n - 1] == '\r'))
        msg[--n] = '\0';
    srv_log_msg(SRV_LOG_WARN, "libmicrohttpd", msg);
}

tw_status srv_http_start(const srv_config *cfg, api_app *app, api_stats *stats, srv_http **out,
                         tw_error *err)
{
    struct addrinfo hints, *ai = NULL;
    char port[16];
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_NUMERICSERV;
    snprintf(port, sizeof port, "%u", cfg->port);
    int gai = getaddrinfo(cfg->host, port, &hints, &ai);
    if (gai != 0)
        return tw_error_set(err, TW_EINVAL, 0, NULL, "listen address %s: %s", cfg->host,
                            gai_strerror(gai));
    srv_http *h = calloc(1, sizeof *h);
    if (!h) {
        freeaddrinfo(ai);
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (http)");
    }
    h->app = app;
    h->stats = stats;
    /* libmicrohttpd takes no response in the middle of a body: a rejected
     * upload is read and dropped (no memory held) up to this many bytes more,
     * then the connection is closed without an answer */
    h->discard_max = cfg->max_upload_bytes * 4 > SRV_HTTP_DISCARD_MIN ? cfg->max_upload_bytes * 4
                                                                      : SRV_HTTP_DISCARD_MIN;
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL | MHD_USE_ERROR_LOG | MHD_USE_ITC;
    if (ai->ai_family == AF_INET6)
        flags |= MHD_USE_IPv6;
    h->d = MHD_start_daemon(flags, (uint16_t)cfg->port, NULL, NULL, srv_http_access, h,
                            MHD_OPTION_EXTERNAL_LOGGER, srv_http_mhd_log, NULL, /* first */
                            MHD_OPTION_SOCK_ADDR, ai->ai_addr,
                            MHD_OPTION_THREAD_POOL_SIZE, (unsigned)cfg->http_threads,
                            MHD_OPTION_CONNECTION_LIMIT, cfg->conn_limit,
                            MHD_OPTION_PER_IP_CONNECTION_LIMIT, cfg->per_ip_limit,
                            MHD_OPTION_CONNECTION_TIMEOUT, cfg->conn_timeout_s,
                            MHD_OPTION_CONNECTION_MEMORY_LIMIT, cfg->conn_memory_bytes,
                            MHD_OPTION_LISTEN_BACKLOG_SIZE, 256u,
                            MHD_OPTION_NOTIFY_COMPLETED, srv_http_completed, h,
                            MHD_OPTION_END);
    freeaddrinfo(ai);
    if (!h->d) {
        free(h);
        return tw_error_set(err, TW_EIO, 0, NULL, "cannot listen on %s:%u (in use, or not permitted)",
                            cfg->host, cfg->port);
    }
    const union MHD_DaemonInfo *info = MHD_get_daemon_info(h->d, MHD_DAEMON_INFO_BIND_PORT);
    h->port = info ? info->port : cfg->port;
    *out = h;
    return TW_OK;
}

unsigned srv_http_port(const srv_http *h)
{
    return h->port;
}

void srv_http_quiesce(srv_http *h)
{
    if (h && !h->quiesced) {
        MHD_quiesce_daemon(h->d);
        h->quiesced = 1;
    }
}

void srv_http_stop(srv_http *h)
{
    if (!h)
        return;
    MHD_stop_daemon(h->d);
    free(h);
}
