/*
 * srv_workers.h - the worker pool: N threads, each with its own database
 * connection, claim queued jobs (store_job_claim) and run them by kind
 * (srv_jobs.h). A failing job is recorded as failed; nothing a job does
 * stops the pool. On stop, running jobs finish (or, when a job gives up
 * because of the stop, go back to the queue).
 */
#ifndef TW_SRV_WORKERS_H
#define TW_SRV_WORKERS_H

#include <stdint.h>

#include "status.h"
#include "store.h"

typedef struct srv_workers srv_workers;

/* Start n workers on the (migrated) database at db_path. delay_ms: test hook,
 * wait that long (interruptibly) after claiming each job. OUT *out. */
tw_status srv_workers_start(const char *db_path, int n, int delay_ms, srv_workers **out,
                            tw_error *err);

/* Wake the workers: a job was queued. ctx is the srv_workers. Thread-safe. */
void srv_workers_notify(void *ctx);

/* Called by the worker after each job that ended (succeeded or failed; not
 * after one handed back to the queue), with the worker's connection. */
typedef void (*srv_workers_done_fn)(void *ctx, store *s, int64_t job_id);
void srv_workers_on_done(srv_workers *w, srv_workers_done_fn fn, void *ctx);

/* Stop: no new claims, wait for running jobs, join, close, free. NULL no-op. */
void srv_workers_stop(srv_workers *w);

#endif /* TW_SRV_WORKERS_H */
