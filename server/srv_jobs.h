/*
 * srv_jobs.h - the kinds of job the workers run, as a dispatch table.
 * A job function does its work and completes the job itself (storing its
 * results and the job's success in one transaction); on failure it returns
 * the status and the worker records the error. New kinds (sensitivity,
 * scenarios, diagnose, drive-map estimation) are one row more.
 */
#ifndef TW_SRV_JOBS_H
#define TW_SRV_JOBS_H

#include "status.h"
#include "store.h"
#include "store_jobs.h"

/* What a job function may consult while it runs. */
typedef struct srv_job_env {
    /* 1 when the daemon is stopping: a long job should return
     * TW_ECONFLICT (it is then put back in the queue). */
    int (*stopping)(void *ctx);
    void *ctx;
} srv_job_env;

typedef tw_status (*srv_job_fn)(store *s, const store_job *job, const srv_job_env *env,
                                tw_error *err);

typedef struct srv_job_kind {
    const char *kind; /* jobs.kind */
    srv_job_fn run;
} srv_job_kind;

/* The function of kind, or NULL when unknown. */
srv_job_fn srv_jobs_find(const char *kind);

/* `simulate`: parse the trip's raw upload, load the vehicle's current
 * profile, run pipeline_run, store series + metrics + warnings with the
 * job's completion. */
tw_status srv_job_simulate(store *s, const store_job *job, const srv_job_env *env, tw_error *err);

/* The analyses (srv_analyses.c); params_json as the API queued it, result
 * the interfaces.md shape; no trip (trip_id 0).
 * `sensitivity`: {"trip", "parameters", "delta"} -> {"trip", "vehicle",
 *   "vehicle_version", "delta", "rows"} (tornado order); progress per parameter.
 * `scenarios`: {"trips", "scenarios"} -> {"rows"}; progress per trip.
 * `diagnose`: {"vehicle", "trips", "holdout"} -> the discrepancy report with
 *   "vehicle" and "vehicle_version" (the profile it diagnosed).
 * `drive_map`: {"vehicle", "trips", "holdout", "torque_step_nm",
 *   "speed_step_rpm"} -> drivemap_result_to_json with "vehicle",
 *   "vehicle_version"; progress per trip simulated. */
tw_status srv_job_sensitivity(store *s, const store_job *job, const srv_job_env *env,
                              tw_error *err);
tw_status srv_job_scenarios(store *s, const store_job *job, const srv_job_env *env, tw_error *err);
tw_status srv_job_diagnose(store *s, const store_job *job, const srv_job_env *env, tw_error *err);
tw_status srv_job_drive_map(store *s, const store_job *job, const srv_job_env *env, tw_error *err);

#endif /* TW_SRV_JOBS_H */
