/* api_jobs.c - GET /v1/jobs/{id}. */
#include <stdio.h>

#include "api_internal.h"
#include "store_jobs.h"

void api_jobs_get(api_req *req, api_response *res)
{
    int64_t id;
    store_job j;
    tw_error err;
    if (api_parse_id(req->params[0], &id) != 0) {
        api_error(res, 404, "not_found", "no such job", NULL);
        return;
    }
    tw_status st = store_job_get(req->db, id, &j, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    cJSON *o = cJSON_CreateObject();
    if (!o || !cJSON_AddNumberToObject(o, "id", (double)j.id) ||
        !cJSON_AddStringToObject(o, "kind", j.kind) ||
        !cJSON_AddStringToObject(o, "status", j.status) ||
        !cJSON_AddNumberToObject(o, "progress", j.progress) ||
        !(j.trip_id > 0 ? cJSON_AddNumberToObject(o, "trip", (double)j.trip_id)
                        : cJSON_AddNullToObject(o, "trip")) ||
        !cJSON_AddNumberToObject(o, "attempts", j.attempts) ||
        api_add_time(o, "created_at", j.created_at_s) != 0 ||
        api_add_time(o, "started_at", j.started_at_s) != 0 ||
        api_add_time(o, "finished_at", j.finished_at_s) != 0 ||
        api_add_raw(o, "params", j.params_json) != 0 ||
        api_add_raw(o, "result", j.result_json) != 0 ||
        api_add_raw(o, "error", j.error_json) != 0) {
        cJSON_Delete(o);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
    } else {
        api_json(res, 200, o);
    }
    store_job_cleanup(&j);
}
