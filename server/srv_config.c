/* srv_config.c - flags and environment of tripwattd. */
#include "srv_config.h"

#include <arpa/inet.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include "api.h"

const char *srv_config_usage(void)
{
    return "usage: tripwattd [--listen ADDR:PORT] [--db PATH] [--workers N] [--http-threads N]\n"
           "                 [--log-level debug|info|warn|error] [--max-upload-mb N]\n"
           "                 [--webhook-secret S] --no-auth\n"
           "Each flag is also an environment variable: TRIPWATT_LISTEN, TRIPWATT_DB,\n"
           "TRIPWATT_WORKERS, TRIPWATT_HTTP_THREADS, TRIPWATT_LOG_LEVEL, TRIPWATT_MAX_UPLOAD_MB,\n"
           "TRIPWATT_WEBHOOK_SECRET, TRIPWATT_NO_AUTH=1. Until authentication exists tripwattd\n"
           "runs only with --no-auth and on a loopback address.\n";
}

/* Integer in [lo, hi] from s (whole string). 0 on success. */
static int srv_config_int(const char *s, long lo, long hi, long *v)
{
    char *end;
    if (!s || !*s)
        return -1;
    errno = 0;
    long x = strtol(s, &end, 10);
    if (errno || *end || x < lo || x > hi)
        return -1;
    *v = x;
    return 0;
}

static int srv_config_truthy(const char *s)
{
    return s && (strcmp(s, "1") == 0 || strcasecmp(s, "true") == 0 || strcasecmp(s, "yes") == 0 ||
                 strcasecmp(s, "on") == 0);
}

/* "host:port", "[v6]:port", ":port" (loopback) into c. */
static tw_status srv_config_listen(const char *s, srv_config *c, tw_error *err)
{
    const char *colon;
    size_t hn;
    long port;
    if (s[0] == '[') {
        const char *close = strchr(s, ']');
        if (!close || close[1] != ':')
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--listen %s: want [ADDR]:PORT", s);
        hn = (size_t)(close - s - 1);
        if (hn == 0 || hn >= sizeof c->host)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--listen %s: bad address", s);
        memcpy(c->host, s + 1, hn);
        c->host[hn] = '\0';
        colon = close + 1;
    } else {
        colon = strrchr(s, ':');
        if (!colon)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--listen %s: want ADDR:PORT", s);
        hn = (size_t)(colon - s);
        if (hn >= sizeof c->host)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--listen %s: address too long", s);
        if (hn == 0) {
            snprintf(c->host, sizeof c->host, "127.0.0.1");
        } else {
            memcpy(c->host, s, hn);
            c->host[hn] = '\0';
        }
    }
    if (srv_config_int(colon + 1, 0, 65535, &port) != 0)
        return tw_error_set(err, TW_EINVAL, 0, NULL, "--listen %s: port must be 0..65535", s);
    c->port = (unsigned)port;
    return TW_OK;
}

/* Apply one setting by its flag name (without "--"). */
static tw_status srv_config_set(srv_config *c, const char *name, const char *value, tw_error *err)
{
    long v;
    if (strcmp(name, "listen") == 0)
        return srv_config_listen(value, c, err);
    if (strcmp(name, "db") == 0) {
        if (!*value || strlen(value) >= sizeof c->db_path)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--db: empty or too long path");
        snprintf(c->db_path, sizeof c->db_path, "%s", value);
        return TW_OK;
    }
    if (strcmp(name, "workers") == 0) {
        if (srv_config_int(value, 1, 64, &v) != 0)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--workers %s: want 1..64", value);
        c->workers = (int)v;
        return TW_OK;
    }
    if (strcmp(name, "http-threads") == 0) {
        if (srv_config_int(value, 1, 64, &v) != 0)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--http-threads %s: want 1..64", value);
        c->http_threads = (int)v;
        return TW_OK;
    }
    if (strcmp(name, "log-level") == 0) {
        if (srv_log_parse_level(value, &c->log_level) != 0)
            return tw_error_set(err, TW_EINVAL, 0, NULL,
                                "--log-level %s: want debug, info, warn or error", value);
        return TW_OK;
    }
    if (strcmp(name, "max-upload-mb") == 0) {
        if (srv_config_int(value, 1, 4096, &v) != 0)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--max-upload-mb %s: want 1..4096", value);
        c->max_upload_bytes = (size_t)v << 20;
        return TW_OK;
    }
    if (strcmp(name, "webhook-secret") == 0) {
        if (strlen(value) >= sizeof c->webhook_secret)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "--webhook-secret: at most %zu bytes",
                                sizeof c->webhook_secret - 1);
        snprintf(c->webhook_secret, sizeof c->webhook_secret, "%s", value);
        return TW_OK;
    }
    return tw_error_set(err, TW_EINVAL, 0, NULL, "unknown option --%s", name);
}

tw_status srv_config_parse(int argc, char **argv, srv_config *c, tw_error *err)
{
    static const struct {
        const char *flag, *env;
    } vars[] = {{"listen", "TRIPWATT_LISTEN"},         {"db", "TRIPWATT_DB"},
                {"workers", "TRIPWATT_WORKERS"},       {"http-threads", "TRIPWATT_HTTP_THREADS"},
                {"log-level", "TRIPWATT_LOG_LEVEL"},   {"max-upload-mb", "TRIPWATT_MAX_UPLOAD_MB"},
                {"webhook-secret", "TRIPWATT_WEBHOOK_SECRET"}};
    tw_status st;
    long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
    memset(c, 0, sizeof *c);
    snprintf(c->host, sizeof c->host, "127.0.0.1");
    c->port = 8080;
    snprintf(c->db_path, sizeof c->db_path, "./var/tripwatt.db");
    c->workers = 2;
    c->http_threads = ncpu < 1 ? 2 : ncpu > 64 ? 64 : (int)ncpu;
    c->log_level = SRV_LOG_INFO;
    c->max_upload_bytes = API_MAX_UPLOAD_DEFAULT;
    c->conn_limit = 512;
    c->per_ip_limit = 256;
    c->conn_timeout_s = 30;
    c->conn_memory_bytes = 128 * 1024;

    for (size_t i = 0; i < sizeof vars / sizeof vars[0]; i++) {
        const char *e = getenv(vars[i].env);
        if (e && *e && (st = srv_config_set(c, vars[i].flag, e, err)) != TW_OK) {
            tw_error_set(err, st, 0, NULL, "%s=%s: %s", vars[i].env, e, err ? err->message : "");
            return st;
        }
    }
    c->no_auth = srv_config_truthy(getenv("TRIPWATT_NO_AUTH"));
    {
        long d;
        const char *e = getenv("TRIPWATT_TEST_JOB_DELAY_MS");
        if (e && srv_config_int(e, 0, 600000, &d) == 0)
            c->job_delay_ms = (int)d;
    }

    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--no-auth") == 0) {
            c->no_auth = 1;
            continue;
        }
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            c->help = 1;
            continue;
        }
        if (strncmp(a, "--", 2) != 0)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "unexpected argument %s", a);
        char name[32];
        const char *eq = strchr(a + 2, '=');
        const char *value;
        size_t n = eq ? (size_t)(eq - a - 2) : strlen(a + 2);
        if (n >= sizeof name)
            return tw_error_set(err, TW_EINVAL, 0, NULL, "unknown option %s", a);
        memcpy(name, a + 2, n);
        name[n] = '\0';
        if (eq) {
            value = eq + 1;
        } else {
            if (i + 1 >= argc)
                return tw_error_set(err, TW_EINVAL, 0, NULL, "option %s needs a value", a);
            value = argv[++i];
        }
        if ((st = srv_config_set(c, name, value, err)) != TW_OK)
            return st;
    }
    return TW_OK;
}

/* 1 when host names a loopback address. */
static int srv_config_is_loopback(const char *host)
{
    struct in_addr a4;
    struct in6_addr a6;
    if (strcmp(host, "localhost") == 0)
        return 1;
    if (inet_pton(AF_INET, host, &a4) == 1)
        return (ntohl(a4.s_addr) >> 24) == 127;
    if (inet_pton(AF_INET6, host, &a6) == 1)
        return IN6_IS_ADDR_LOOPBACK(&a6);
    return 0;
}

tw_status srv_config_check(const srv_config *c, tw_error *err)
{
    if (!c->no_auth)
        return tw_error_set(err, TW_EINVAL, 0, NULL,
                            "authentication is not implemented yet: run with --no-auth "
                            "(or TRIPWATT_NO_AUTH=1), which serves loopback addresses only");
    if (!srv_config_is_loopback(c->host))
        return tw_error_set(err, TW_EINVAL, 0, NULL,
                            "refusing to listen on %s without authentication: --no-auth serves "
                            "loopback addresses only (127.0.0.0/8, ::1, localhost)",
                            c->host);
    return TW_OK;
}
