/* srv_workers.c - job worker threads. */
#include "srv_workers.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "srv_jobs.h"
#include "srv_log.h"
#include "store.h"
#include "store_jobs.h"

#define SRV_WORKERS_POLL_MS 500 /* ms between queue checks without a wake-up */

typedef struct srv_worker {
    struct srv_workers *pool;
    pthread_t thread;
    store *db;
    int index;
    int started;
} srv_worker;

struct srv_workers {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int stop;          /* under mu */
    unsigned wakeups;  /* under mu: notifications not yet consumed */
    int delay_ms;
    int n;
    srv_workers_done_fn done; /* under mu */
    void *done_ctx;
    srv_worker *w;
};

static int srv_workers_stopping(void *ctx)
{
    srv_workers *p = ctx;
    pthread_mutex_lock(&p->mu);
    int s = p->stop;
    pthread_mutex_unlock(&p->mu);
    return s;
}

/* Wait up to ms for a notification or stop. Returns 1 when stopping. */
static int srv_workers_wait(srv_workers *p, int ms, int for_wakeup)
{
    struct timespec until;
    clock_gettime(CLOCK_REALTIME, &until);
    until.tv_sec += ms / 1000;
    until.tv_nsec += (long)(ms % 1000) * 1000000L;
    if (until.tv_nsec >= 1000000000L) {
        until.tv_sec++;
        until.tv_nsec -= 1000000000L;
    }
    pthread_mutex_lock(&p->mu);
    while (!p->stop && !(for_wakeup && p->wakeups)) {
        if (pthread_cond_timedwait(&p->cv, &p->mu, &until) == ETIMEDOUT)
            break;
    }
    if (for_wakeup && p->wakeups)
        p->wakeups--;
    int s = p->stop;
    pthread_mutex_unlock(&p->mu);
    return s;
}

/* {"code", "message", "details": {"line", "column"}} of a failure. OUT text. */
static char *srv_workers_error_json(tw_status st, const tw_error *err)
{
    cJSON *o = cJSON_CreateObject();
    cJSON *d = o ? cJSON_AddObjectToObject(o, "details") : NULL;
    char *text = NULL;
    if (!d || !cJSON_AddStringToObject(o, "code", tw_status_code(st)) ||
        !cJSON_AddStringToObject(o, "message", err->message[0] ? err->message : tw_strerror(st)) ||
        (err->line > 0 && !cJSON_AddNumberToObject(d, "line", (double)err->line)) ||
        (err->column[0] && !cJSON_AddStringToObject(d, "column", err->column)))
        goto out_delete;
    text = cJSON_PrintUnformatted(o);
out_delete:
    cJSON_Delete(o);
    return text;
}

static void srv_workers_run_one(srv_worker *w, store_job *job)
{
    srv_workers *p = w->pool;
    tw_error err;
    tw_status st;
    struct timespec t0, t1;
    srv_job_env env = {srv_workers_stopping, p};
    tw_error_clear(&err);
    clock_gettime(CLOCK_MONOTONIC, &t0);

    if (p->delay_ms > 0 && srv_workers_wait(p, p->delay_ms, 0)) {
        st = TW_ECONFLICT; /* stopping during the test delay: back to the queue */
    } else {
        srv_job_fn fn = srv_jobs_find(job->kind);
        st = fn ? fn(w->db, job, &env, &err)
                : tw_error_set(&err, TW_EINVAL, 0, NULL, "unknown job kind %s", job->kind);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double ms = (double)(t1.tv_sec - t0.tv_sec) * 1e3 + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-6;

    srv_log_line l;
    if (st == TW_OK) {
        srv_log_begin(&l, SRV_LOG_INFO, "job succeeded");
    } else if (st == TW_ECONFLICT && srv_workers_stopping(p)) {
        tw_error e2;
        if (store_job_requeue(w->db, job->id, &e2) != TW_OK)
            srv_log_msg(SRV_LOG_ERROR, "cannot requeue job", e2.message);
        srv_log_begin(&l, SRV_LOG_INFO, "job returned to the queue");
    } else {
        char *ej = srv_workers_error_json(st, &err);
        tw_error e2;
        if (store_job_fail(w->db, job->id, ej ? ej : "{\"code\":\"internal_error\"}",
                           store_now_s(), &e2) != TW_OK)
            srv_log_msg(SRV_LOG_ERROR, "cannot record job failure", e2.message);
        cJSON_free(ej);
        srv_log_begin(&l, SRV_LOG_WARN, "job failed");
        srv_log_str(&l, "error", err.message);
        srv_log_str(&l, "code", tw_status_code(st));
    }
    srv_log_int(&l, "job", (long long)job->id);
    srv_log_str(&l, "kind", job->kind);
    srv_log_int(&l, "trip", (long long)job->trip_id);
    srv_log_int(&l, "worker", w->index);
    srv_log_num(&l, "duration_ms", round(ms * 1e3) / 1e3);
    srv_log_end(&l);
    if (!(st == TW_ECONFLICT && srv_workers_stopping(p))) {
        pthread_mutex_lock(&p->mu);
        srv_workers_done_fn done = p->done;
        void *ctx = p->done_ctx;
        pthread_mutex_unlock(&p->mu);
        if (done)
            done(ctx, w->db, job->id);
    }
}

static void *srv_workers_main(void *arg)
{
    srv_worker *w = arg;
    srv_workers *p = w->pool;
    while (!srv_workers_stopping(p)) {
        store_job job;
        int claimed = 0;
        tw_error err;
        store_job_init(&job);
        if (store_job_claim(w->db, store_now_s(), &job, &claimed, &err) != TW_OK) {
            srv_log_msg(SRV_LOG_ERROR, "cannot claim a job", err.message);
            if (srv_workers_wait(p, SRV_WORKERS_POLL_MS, 0))
                break;
            continue;
        }
        if (!claimed) {
            if (srv_workers_wait(p, SRV_WORKERS_POLL_MS, 1))
                break;
            continue;
        }
        srv_workers_run_one(w, &job);
        store_job_cleanup(&job);
    }
    return NULL;
}

tw_status srv_workers_start(const char *db_path, int n, int delay_ms, srv_workers **out,
                            tw_error *err)
{
    tw_status ret;
    srv_workers *p = calloc(1, sizeof *p);
    if (!p)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (workers)");
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->cv, NULL);
    p->delay_ms = delay_ms;
    p->w = calloc((size_t)(n > 0 ? n : 1), sizeof *p->w);
    if (!p->w) {
        ret = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (workers)");
        goto out_stop;
    }
    for (int i = 0; i < n; i++) {
        srv_worker *w = &p->w[i];
        w->pool = p;
        w->index = i;
        if ((ret = store_open(db_path, &w->db, err)) != TW_OK)
            goto out_stop;
        p->n = i + 1;
        if (pthread_create(&w->thread, NULL, srv_workers_main, w) != 0) {
            ret = tw_error_set(err, TW_EINTERNAL, 0, NULL, "cannot start worker thread %d", i);
            goto out_stop;
        }
        w->started = 1;
    }
    *out = p;
    return TW_OK;
out_stop:
    srv_workers_stop(p);
    return ret;
}

void srv_workers_notify(void *ctx)
{
    srv_workers *p = ctx;
    pthread_mutex_lock(&p->mu);
    p->wakeups++;
    pthread_cond_signal(&p->cv);
    pthread_mutex_unlock(&p->mu);
}

void srv_workers_on_done(srv_workers *p, srv_workers_done_fn fn, void *ctx)
{
    pthread_mutex_lock(&p->mu);
    p->done = fn;
    p->done_ctx = ctx;
    pthread_mutex_unlock(&p->mu);
}

void srv_workers_stop(srv_workers *p)
{
    if (!p)
        return;
    pthread_mutex_lock(&p->mu);
    p->stop = 1;
    pthread_cond_broadcast(&p->cv);
    pthread_mutex_unlock(&p->mu);
    for (int i = 0; i < p->n; i++) {
        if (p->w[i].started)
            pthread_join(p->w[i].thread, NULL);
        store_close(p->w[i].db);
    }
    free(p->w);
    pthread_mutex_destroy(&p->mu);
    pthread_cond_destroy(&p->cv);
    free(p);
}
