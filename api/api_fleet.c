/* api_fleet.c - GET /v1/fleet/summary?since=&until=&group_by=vehicle|day. */
#include <math.h>
#include <string.h>

#include "api_internal.h"
#include "store_trips.h"

typedef struct api_fleet_ctx {
    cJSON *groups;
    const char *key_name; /* "vehicle" | "day" */
    int failed;
} api_fleet_ctx;

static int api_fleet_one(void *ctx, const store_fleet_group *g)
{
    api_fleet_ctx *c = ctx;
    cJSON *o = cJSON_CreateObject();
    cJSON *e = NULL, *w = NULL;
    if (!o || !cJSON_AddStringToObject(o, c->key_name, g->key) ||
        !cJSON_AddNumberToObject(o, "trips", (double)g->trips) ||
        !cJSON_AddNumberToObject(o, "simulated", (double)g->simulated) ||
        api_add_number(o, "distance_km", g->distance_km) != 0 ||
        api_add_number(o, "duration_s", g->duration_s) != 0 ||
        !(e = cJSON_AddObjectToObject(o, "energy_wh")) ||
        !(w = cJSON_AddObjectToObject(o, "wh_per_km")) ||
        api_add_number(e, "simulated", g->sim_wh) != 0 ||
        api_add_number(e, "measured", g->meas_wh) != 0 ||
        api_add_number(w, "simulated", g->sim_wh_per_km) != 0 ||
        api_add_number(w, "measured", g->meas_wh_per_km) != 0 ||
        api_add_number(w, "error_pct", g->error_pct) != 0 ||
        !cJSON_AddItemToArray(c->groups, o)) {
        cJSON_Delete(o);
        c->failed = 1;
        return 1;
    }
    return 0;
}

void api_fleet_summary(api_req *req, api_response *res)
{
    const char *since = api_query(req, "since");
    const char *until = api_query(req, "until");
    const char *by = api_query(req, "group_by");
    double s = NAN, u = NAN;
    tw_error err;
    store_fleet_by gb = STORE_FLEET_BY_VEHICLE;
    if (since && api_parse_time(since, &s) != 0) {
        api_error(res, 400, "invalid_argument", "since must be ISO 8601 or epoch seconds", NULL);
        return;
    }
    if (until && api_parse_time(until, &u) != 0) {
        api_error(res, 400, "invalid_argument", "until must be ISO 8601 or epoch seconds", NULL);
        return;
    }
    if (by && strcmp(by, "day") == 0)
        gb = STORE_FLEET_BY_DAY;
    else if (by && strcmp(by, "vehicle") != 0) {
        api_error(res, 400, "invalid_argument", "group_by must be vehicle or day", NULL);
        return;
    }
    cJSON *o = cJSON_CreateObject();
    api_fleet_ctx c = {.key_name = gb == STORE_FLEET_BY_DAY ? "day" : "vehicle"};
    if (!o || !cJSON_AddStringToObject(o, "group_by", c.key_name) ||
        api_add_time(o, "since", s) != 0 || api_add_time(o, "until", u) != 0 ||
        !(c.groups = cJSON_AddArrayToObject(o, "groups"))) {
        cJSON_Delete(o);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    tw_status st = store_fleet_summary(req->db, s, u, gb, api_fleet_one, &c, &err);
    if (st != TW_OK || c.failed) {
        cJSON_Delete(o);
        if (st != TW_OK)
            api_error_tw(res, st, &err);
        else
            api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    api_json(res, 200, o);
}
