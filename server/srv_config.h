/*
 * srv_config.h - tripwattd's configuration from flags and environment
 * (interfaces.md section 3). A flag wins over its environment variable:
 *   --listen ADDR:PORT   TRIPWATT_LISTEN        127.0.0.1:8080
 *   --db PATH            TRIPWATT_DB            ./var/tripwatt.db
 *   --workers N          TRIPWATT_WORKERS       2
 *   --http-threads N     TRIPWATT_HTTP_THREADS  number of CPUs (1..64)
 *   --log-level L        TRIPWATT_LOG_LEVEL     info (debug|info|warn|error)
 *   --no-auth            TRIPWATT_NO_AUTH=1     required until authentication
 *                                               exists; loopback addresses only
 *   --max-upload-mb N    TRIPWATT_MAX_UPLOAD_MB 64
 *   --webhook-secret S   TRIPWATT_WEBHOOK_SECRET  (none: callbacks go unsigned)
 */
#ifndef TW_SRV_CONFIG_H
#define TW_SRV_CONFIG_H

#include <stddef.h>

#include "srv_log.h"
#include "status.h"

typedef struct srv_config {
    char host[256];           /* listen address: "127.0.0.1", "::1", "localhost" */
    unsigned port;            /* 0 = any free port */
    char db_path[4096];
    int workers;              /* job worker threads, 1..64 */
    int http_threads;         /* libmicrohttpd thread pool, 1..64 */
    srv_log_level log_level;
    int no_auth;
    size_t max_upload_bytes;
    unsigned conn_limit;      /* connections in total */
    unsigned per_ip_limit;    /* connections per client address */
    unsigned conn_timeout_s;  /* idle connection timeout, s */
    size_t conn_memory_bytes; /* libmicrohttpd memory per connection */
    char webhook_secret[256]; /* HMAC-SHA256 key of job callbacks, "" = unsigned */
    int job_delay_ms;         /* test hook TRIPWATT_TEST_JOB_DELAY_MS: wait before each job */
    int help;                 /* --help was given */
} srv_config;

/* Fill *c (OUT) from argv (argv[0] is the program) and the environment.
 * TW_EINVAL with a message in err for a bad flag or value. */
tw_status srv_config_parse(int argc, char **argv, srv_config *c, tw_error *err);

/* TW_OK when the configuration may run: until authentication exists, that
 * means --no-auth and a loopback listen address. */
tw_status srv_config_check(const srv_config *c, tw_error *err);

/* The usage text. */
const char *srv_config_usage(void);

#endif /* TW_SRV_CONFIG_H */
