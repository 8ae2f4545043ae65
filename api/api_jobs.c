/* api_jobs.c - GET /v1/jobs/{id}; the job's JSON (also for webhooks). */
#include <stdio.h>
#include <string.h>

#include "api_internal.h"
#include "store_jobs.h"

tw_status api_job_to_json(const store_job *j, cJSON **out)
{
    cJSON *o = cJSON_CreateObject();
    if (!o || !cJSON_AddNumberToObject(o, "id", (double)j->id) ||
        !cJSON_AddStringToObject(o, "kind", j->kind) ||
        !cJSON_AddStringToObject(o, "status", j->status) ||
        !cJSON_AddNumberToObject(o, "progress", j->progress) ||
        !(j->trip_id > 0 ? cJSON_AddNumberToObject(o, "trip", (double)j->trip_id)
                         : cJSON_AddNullToObject(o, "trip")) ||
        !cJSON_AddNumberToObject(o, "attempts", j->attempts) ||
        api_add_time(o, "created_at", j->created_at_s) != 0 ||
        api_add_time(o, "started_at", j->started_at_s) != 0 ||
        api_add_time(o, "finished_at", j->finished_at_s) != 0 ||
        api_add_raw(o, "params", j->params_json) != 0 ||
        api_add_raw(o, "result", j->result_json) != 0 ||
        api_add_raw(o, "error", j->error_json) != 0) {
        cJSON_Delete(o);
        return TW_ENOMEM;
    }
    *out = o;
    return TW_OK;
}

tw_status api_job_json_text(store *s, int64_t id, char **out, tw_error *err)
{
    store_job j;
    cJSON *o = NULL;
    tw_status st = store_job_get(s, id, &j, err);
    if (st != TW_OK)
        return st;
    if ((st = api_job_to_json(&j, &o)) == TW_OK && !(*out = cJSON_PrintUnformatted(o)))
        st = TW_ENOMEM;
    if (st != TW_OK)
        tw_error_set(err, st, 0, NULL, "cannot write the job");
    cJSON_Delete(o);
    store_job_cleanup(&j);
    return st;
}

/* Answer job id (path parameter 0) when its kind is kind (NULL: any). */
void api_jobs_answer(api_req *req, api_response *res, const char *kind)
{
    int64_t id;
    store_job j;
    tw_error err;
    cJSON *o = NULL;
    if (api_parse_id(req->params[0], &id) != 0) {
        api_error(res, 404, "not_found", "no such job", NULL);
        return;
    }
    tw_status st = store_job_get(req->db, id, &j, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    if (kind && strcmp(j.kind, kind) != 0) {
        char msg[96];
        snprintf(msg, sizeof msg, "job %lld is not a %s job", (long long)id, kind);
        api_error(res, 404, "not_found", msg, NULL);
    } else if (api_job_to_json(&j, &o) != TW_OK) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
    } else {
        api_json(res, 200, o);
    }
    store_job_cleanup(&j);
}

void api_jobs_get(api_req *req, api_response *res)
{
    api_jobs_answer(req, res, NULL);
}
