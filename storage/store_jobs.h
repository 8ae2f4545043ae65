/*
 * store_jobs.h - the durable job queue: jobs are rows that go
 * queued -> running -> succeeded | failed. Workers claim them with one atomic
 * UPDATE ... RETURNING, so two workers never run the same job.
 */
#ifndef TW_STORE_JOBS_H
#define TW_STORE_JOBS_H

#include <stdint.h>

#include "status.h"
#include "store.h"

#define STORE_JOB_KIND_MAX 32

typedef enum store_job_state {
    STORE_JOB_QUEUED = 0,
    STORE_JOB_RUNNING,
    STORE_JOB_SUCCEEDED,
    STORE_JOB_FAILED,
    STORE_JOB_STATE_COUNT
} store_job_state;

/* "queued", "running", "succeeded", "failed". */
const char *store_job_state_name(store_job_state st);

/* One job. Heap text members owned by the struct (store_job_cleanup):
 * params_json (never NULL after a read), result_json and error_json (NULL
 * when absent). */
typedef struct store_job {
    int64_t id;
    char kind[STORE_JOB_KIND_MAX];
    char status[16];
    double progress;        /* 0..1 */
    int64_t trip_id;        /* 0 when none */
    int attempts;           /* times claimed */
    double created_at_s, started_at_s, finished_at_s; /* epoch s, NaN if not yet */
    char *params_json;
    char *result_json;
    char *error_json;
} store_job;

void store_job_init(store_job *j);
void store_job_cleanup(store_job *j); /* NULL no-op; reusable after */

/* Queue a job (own transaction). trip_id 0 = none. OUT *job_id. */
tw_status store_job_enqueue(store *s, const char *kind, int64_t trip_id, const char *params_json,
                            double now_s, int64_t *job_id, tw_error *err);

/* Claim the oldest queued job: running, attempts + 1, started now. OUT *out
 * and *claimed (0 when the queue is empty; *out untouched then). */
tw_status store_job_claim(store *s, double now_s, store_job *out, int *claimed, tw_error *err);

/* Record progress 0..1 of a running job. */
tw_status store_job_progress(store *s, int64_t id, double progress, tw_error *err);

/* Mark a running job failed with error_json ({"code","message","details"})
 * and its trip failed, in one transaction. */
tw_status store_job_fail(store *s, int64_t id, const char *error_json, double now_s,
                         tw_error *err);

/* Mark a running job succeeded with result_json (own transaction; jobs whose
 * results live elsewhere use their own completion, e.g.
 * store_results_save). */
tw_status store_job_succeed(store *s, int64_t id, const char *result_json, double now_s,
                            tw_error *err);

/* Put a running job back in the queue (shutdown before it finished). */
tw_status store_job_requeue(store *s, int64_t id, tw_error *err);

/* At start: every job left running (by a crash) goes back to queued.
 * OUT *n (may be NULL): jobs requeued. */
tw_status store_job_recover(store *s, int64_t *n, tw_error *err);

/* Job id. OUT *out; TW_ENOENT when missing. */
tw_status store_job_get(store *s, int64_t id, store_job *out, tw_error *err);

/* The most recently finished succeeded job of kind, finished before
 * before_s (NaN = any time). OUT *out and *found (0: none; *out untouched). */
tw_status store_job_latest(store *s, const char *kind, double before_s, store_job *out,
                           int *found, tw_error *err);

/* Jobs per state (OUT counts[STORE_JOB_STATE_COUNT]). */
tw_status store_job_counts(store *s, int64_t *counts, tw_error *err);

#endif /* TW_STORE_JOBS_H */
