/*
 * main.c - tripwattd: configuration, database, workers, HTTP, signals.
 *
 * Start: parse flags/env, open the database (migrations, default vehicle),
 * return jobs left running by a crash to the queue, start the workers and the
 * HTTP server. SIGTERM/SIGINT: stop accepting, finish the requests in flight,
 * let running jobs finish (or requeue them), close the database; a watchdog
 * ends the process if that takes longer than 10 s.
 */
#include <curl/curl.h>
#include <errno.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api.h"
#include "api_stats.h"
#include "srv_config.h"
#include "srv_http.h"
#include "srv_log.h"
#include "srv_webhook.h"
#include "srv_workers.h"
#include "store.h"
#include "store_jobs.h"
#include "store_migrate.h"

#define SRV_SHUTDOWN_LIMIT_S 10 /* s from the signal to exit, at most */

/* mkdir -p of the directory part of path. 0 on success. */
static int srv_make_parent_dir(const char *path)
{
    char dir[PATH_MAX];
    const char *slash = strrchr(path, '/');
    if (!slash)
        return 0;
    size_t n = (size_t)(slash - path);
    if (n == 0 || n >= sizeof dir)
        return n == 0 ? 0 : -1;
    memcpy(dir, path, n);
    dir[n] = '\0';
    for (char *p = dir + 1; *p; p++) {
        if (*p != '/')
            continue;
        *p = '\0';
        if (mkdir(dir, 0755) != 0 && errno != EEXIST)
            return -1;
        *p = '/';
    }
    if (mkdir(dir, 0755) != 0 && errno != EEXIST)
        return -1;
    return 0;
}

/* Open, migrate, seed the default vehicle, recover jobs; then close: the
 * threads have connections of their own. */
static tw_status srv_prepare_db(const srv_config *cfg, tw_error *err)
{
    store *s = NULL;
    int64_t requeued = 0;
    int version = 0;
    tw_status st = store_open_ready(cfg->db_path, store_now_s(), &s, err);
    if (st != TW_OK)
        return st;
    if ((st = store_job_recover(s, &requeued, err)) == TW_OK)
        st = store_schema_version(s, &version, err);
    store_close(s);
    if (st == TW_OK) {
        srv_log_line l;
        srv_log_begin(&l, SRV_LOG_INFO, "database ready");
        srv_log_str(&l, "db", cfg->db_path);
        srv_log_int(&l, "schema_version", version);
        srv_log_int(&l, "jobs_requeued", (long long)requeued);
        srv_log_end(&l);
    }
    return st;
}

int main(int argc, char **argv)
{
    srv_config cfg;
    tw_error err;
    sigset_t sigs;
    int sig = 0, code = 1;
    store_pool *pool = NULL;
    api_stats *stats = NULL;
    api_app *app = NULL;
    srv_workers *workers = NULL;
    srv_webhook *hooks = NULL;
    srv_http *http = NULL;
    tw_error_clear(&err);

    if (srv_config_parse(argc, argv, &cfg, &err) != TW_OK) {
        fprintf(stderr, "tripwattd: %s\n%s", err.message, srv_config_usage());
        return 2;
    }
    if (cfg.help) {
        fputs(srv_config_usage(), stdout);
        return 0;
    }
    if (srv_config_check(&cfg, &err) != TW_OK) {
        fprintf(stderr, "tripwattd: %s\n", err.message);
        return 2;
    }
    srv_log_set_level(cfg.log_level);

    /* every thread inherits this mask: the signals are taken by sigwait */
    sigemptyset(&sigs);
    sigaddset(&sigs, SIGTERM);
    sigaddset(&sigs, SIGINT);
    sigaddset(&sigs, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &sigs, NULL);

    if (srv_make_parent_dir(cfg.db_path) != 0) {
        fprintf(stderr, "tripwattd: cannot create the directory of %s: %s\n", cfg.db_path,
                strerror(errno));
        return 1;
    }
    if (srv_prepare_db(&cfg, &err) != TW_OK) {
        srv_log_msg(SRV_LOG_ERROR, "cannot open the database", err.message);
        fprintf(stderr, "tripwattd: %s\n", err.message);
        return 1;
    }
    if (curl_global_init(CURL_GLOBAL_DEFAULT) != CURLE_OK) {
        fprintf(stderr, "tripwattd: cannot initialise libcurl\n");
        return 1;
    }
    if (store_pool_new(cfg.db_path, (size_t)cfg.http_threads + 1, &pool, &err) != TW_OK ||
        api_stats_new(&stats) != TW_OK ||
        srv_webhook_start(cfg.webhook_secret, &hooks, &err) != TW_OK ||
        srv_workers_start(cfg.db_path, cfg.workers, cfg.job_delay_ms, &workers, &err) != TW_OK)
        goto out_log;
    srv_workers_on_done(workers, srv_webhook_job_done, hooks);
    api_app_config acfg = {
        .pool = pool,
        .stats = stats,
        .max_upload_bytes = cfg.max_upload_bytes,
        .jobs_queued = srv_workers_notify,
        .jobs_queued_ctx = workers,
    };
    if (api_app_new(&acfg, &app, &err) != TW_OK ||
        srv_http_start(&cfg, app, stats, &http, &err) != TW_OK)
        goto out_log;
    {
        srv_log_line l;
        srv_log_begin(&l, SRV_LOG_INFO, "listening");
        srv_log_str(&l, "host", cfg.host);
        srv_log_int(&l, "port", srv_http_port(http));
        srv_log_int(&l, "workers", cfg.workers);
        srv_log_int(&l, "http_threads", cfg.http_threads);
        srv_log_int(&l, "max_upload_bytes", (long long)cfg.max_upload_bytes);
        srv_log_end(&l);
    }

    while (sig != SIGTERM && sig != SIGINT)
        if (sigwait(&sigs, &sig) != 0)
            break;
    alarm(SRV_SHUTDOWN_LIMIT_S); /* watchdog: SIGALRM ends the process */
    {
        srv_log_line l;
        srv_log_begin(&l, SRV_LOG_INFO, "shutting down");
        srv_log_str(&l, "signal", sig == SIGINT ? "SIGINT" : "SIGTERM");
        srv_log_end(&l);
    }
    code = 0;
    goto out_stop;
out_log:
    srv_log_msg(SRV_LOG_ERROR, "cannot start", err.message[0] ? err.message : "out of memory");
    fprintf(stderr, "tripwattd: %s\n", err.message[0] ? err.message : "out of memory");
out_stop:
    srv_http_quiesce(http);
    srv_http_stop(http);     /* requests in flight finish first */
    srv_workers_stop(workers); /* running jobs finish or go back to the queue */
    srv_webhook_stop(hooks);   /* pending callbacks are logged */
    api_app_free(app);
    store_pool_free(pool);   /* the last connections: WAL checkpointed on close */
    api_stats_free(stats);
    curl_global_cleanup();
    if (code == 0)
        srv_log_msg(SRV_LOG_INFO, "stopped", NULL);
    return code;
}
