/* srv_jobs.c - job kinds. */
#include "srv_jobs.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pipeline.h"
#include "store_results.h"
#include "store_trips.h"
#include "store_vehicles.h"
#include "tripio.h"

static const srv_job_kind srv_job_kinds[] = {
    {"simulate", srv_job_simulate},
    {"sensitivity", srv_job_sensitivity}, /* srv_analyses.c */
    {"scenarios", srv_job_scenarios},
    {"diagnose", srv_job_diagnose},
    {"drive_map", srv_job_drive_map},
};

srv_job_fn srv_jobs_find(const char *kind)
{
    for (size_t i = 0; i < sizeof srv_job_kinds / sizeof srv_job_kinds[0]; i++)
        if (strcmp(srv_job_kinds[i].kind, kind) == 0)
            return srv_job_kinds[i].run;
    return NULL;
}

/* The job's result: {"trip", "vehicle", "vehicle_version", "samples",
 * "metrics"} (metrics object borrowed into a copy). OUT *out (cJSON_free). */
static tw_status srv_job_simulate_result(const store_trip *t, int version, size_t n,
                                         const char *metrics_json, char **out)
{
    cJSON *o = cJSON_CreateObject();
    if (!o || !cJSON_AddNumberToObject(o, "trip", (double)t->id) ||
        !cJSON_AddStringToObject(o, "vehicle", t->vehicle_id) ||
        !cJSON_AddNumberToObject(o, "vehicle_version", version) ||
        !cJSON_AddNumberToObject(o, "samples", (double)n) ||
        !cJSON_AddRawToObject(o, "metrics", metrics_json)) {
        cJSON_Delete(o);
        return TW_ENOMEM;
    }
    *out = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    return *out ? TW_OK : TW_ENOMEM;
}

tw_status srv_job_simulate(store *s, const store_job *job, const srv_job_env *env, tw_error *err)
{
    store_trip t;
    store_vehicle_row row;
    trip_raw raw;
    pipeline_result res;
    void *bytes = NULL;
    size_t len = 0;
    char ctype[STORE_CTYPE_MAX];
    cJSON *mj = NULL, *wj = NULL;
    char *mtext = NULL, *wtext = NULL, *result = NULL;
    vehicle *v = NULL;
    tw_status st;
    (void)env;
    trip_raw_init(&raw);
    pipeline_result_init(&res);
    memset(&row, 0, sizeof row);
    store_trip_init(&t);

    if (job->trip_id <= 0)
        return tw_error_set(err, TW_EINVAL, 0, NULL, "simulate job without a trip");
    if ((st = store_trip_get(s, job->trip_id, &t, err)) != TW_OK)
        return st;
    if ((st = store_trip_raw(s, job->trip_id, &bytes, &len, ctype, err)) != TW_OK)
        goto out_free;
    if ((st = store_job_progress(s, job->id, 0.1, err)) != TW_OK)
        goto out_free;
    st = strcmp(ctype, "application/json") == 0
             ? tripio_parse_json(bytes, len, &raw, NULL, err)
             : tripio_parse_csv(bytes, len, &raw, err);
    if (st != TW_OK)
        goto out_free;
    free(bytes);
    bytes = NULL;
    if ((st = store_vehicle_get(s, t.vehicle_id, 0, &row, err)) != TW_OK)
        goto out_free;
    if (!(v = malloc(sizeof *v))) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (vehicle)");
        goto out_free;
    }
    if ((st = vehicle_from_json_text(v, row.profile_json, strlen(row.profile_json), err)) != TW_OK)
        goto out_free;
    v->version = row.version;
    if ((st = store_job_progress(s, job->id, 0.3, err)) != TW_OK)
        goto out_free;
    if ((st = pipeline_run(&raw, v, t.payload_kg, &res, err)) != TW_OK)
        goto out_free;
    if ((st = store_job_progress(s, job->id, 0.8, err)) != TW_OK)
        goto out_free;
    if ((st = metrics_to_json(&res.metrics, &mj)) != TW_OK ||
        (st = pipeline_warnings_json(&res.ch, &wj)) != TW_OK ||
        !(mtext = cJSON_PrintUnformatted(mj)) || !(wtext = cJSON_PrintUnformatted(wj))) {
        st = tw_error_set(err, st != TW_OK ? st : TW_ENOMEM, 0, NULL, "cannot write the metrics");
        goto out_free;
    }
    if ((st = srv_job_simulate_result(&t, row.version, res.ch.n, mtext, &result)) != TW_OK) {
        tw_error_set(err, st, 0, NULL, "cannot write the job result");
        goto out_free;
    }
    store_results r = {
        .trip_id = t.id,
        .job_id = job->id,
        .vehicle_version = row.version,
        .res = &res,
        .metrics_json = mtext,
        .warnings_json = wtext,
        .result_json = result,
        .now_s = store_now_s(),
    };
    st = store_results_save(s, &r, err);
out_free:
    cJSON_free(result);
    cJSON_free(mtext);
    cJSON_free(wtext);
    cJSON_Delete(mj);
    cJSON_Delete(wj);
    free(v);
    free(bytes);
    store_vehicle_row_cleanup(&row);
    pipeline_result_free(&res);
    trip_raw_free(&raw);
    store_trip_cleanup(&t);
    return st;
}
