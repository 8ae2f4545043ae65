/* api_vehicles.c - /v1/vehicles: list, get (any version), create. */
#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_internal.h"
#include "store_json.h"
#include "store_vehicles.h"
#include "vehicle.h"

/* The profile of row as the API shows it: the stored JSON with id, name,
 * version and created_at set. OUT *out. */
tw_status api_vehicle_json(const store_vehicle_row *row, int full, cJSON **out)
{
    cJSON *o = full && row->profile_json ? cJSON_ParseWithLength(row->profile_json,
                                                                 strlen(row->profile_json))
                                         : cJSON_CreateObject();
    if (!o || !cJSON_IsObject(o)) {
        cJSON_Delete(o);
        return TW_EDB;
    }
    static const char *const keys[] = {"id", "name", "version", "current_version", "created_at"};
    for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++)
        cJSON_DeleteItemFromObjectCaseSensitive(o, keys[i]);
    /* identity first: rebuild with those keys at the front */
    cJSON *head = cJSON_CreateObject();
    if (!head || !cJSON_AddStringToObject(head, "id", row->id) ||
        !cJSON_AddStringToObject(head, "name", row->name) ||
        !cJSON_AddNumberToObject(head, "version", row->version) ||
        !cJSON_AddNumberToObject(head, "current_version", row->current_version) ||
        api_add_time(head, "created_at", row->created_at_s) != 0) {
        cJSON_Delete(head);
        cJSON_Delete(o);
        return TW_ENOMEM;
    }
    while (o->child) {
        cJSON *item = cJSON_DetachItemViaPointer(o, o->child);
        if (!cJSON_AddItemToObject(head, item->string, item)) { /* copies the key */
            cJSON_Delete(item);
            cJSON_Delete(head);
            cJSON_Delete(o);
            return TW_ENOMEM;
        }
    }
    cJSON_Delete(o);
    *out = head;
    return TW_OK;
}

typedef struct api_vlist_ctx {
    cJSON *items;
    int failed;
} api_vlist_ctx;

static int api_vehicles_list_one(void *ctx, const store_vehicle_row *row)
{
    api_vlist_ctx *c = ctx;
    cJSON *o;
    if (api_vehicle_json(row, 0, &o) != TW_OK || !cJSON_AddItemToArray(c->items, o)) {
        c->failed = 1;
        return 1;
    }
    return 0;
}

void api_vehicles_list(api_req *req, api_response *res)
{
    tw_error err;
    cJSON *o = cJSON_CreateObject();
    api_vlist_ctx c = {.items = o ? cJSON_AddArrayToObject(o, "items") : NULL};
    if (!c.items || !cJSON_AddNullToObject(o, "next_cursor")) {
        cJSON_Delete(o);
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        return;
    }
    tw_status st = store_vehicle_list(req->db, api_vehicles_list_one, &c, &err);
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

void api_vehicles_get(api_req *req, api_response *res)
{
    store_vehicle_row row;
    tw_error err;
    double v = 0;
    const char *vq = api_query(req, "version");
    cJSON *o;
    if (vq && (api_parse_number(vq, &v) != 0 || v < 1 || v != floor(v) || v > 1e9)) {
        api_error(res, 400, "invalid_argument", "version must be a positive integer", NULL);
        return;
    }
    tw_status st = store_vehicle_get(req->db, req->params[0], (int)v, &row, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        return;
    }
    if (api_vehicle_json(&row, 1, &o) != TW_OK)
        api_error(res, 500, "storage_error", "stored profile is not valid JSON", NULL);
    else
        api_json(res, 200, o);
    store_vehicle_row_cleanup(&row);
}

void api_vehicles_post(api_req *req, api_response *res)
{
    tw_error err;
    tw_status st;
    cJSON *in = NULL, *norm = NULL;
    char *text = NULL;
    char id[VEHICLE_ID_MAX], name[VEHICLE_NAME_MAX];
    int version = 0;
    vehicle *v = NULL;
    char mt[64];
    tw_error_clear(&err);
    api_media_type(api_header(req, "Content-Type"), mt, sizeof mt);
    if (strcmp(mt, "application/json") != 0) {
        api_error(res, 415, "unsupported_media_type", "Content-Type must be application/json", NULL);
        return;
    }
    in = cJSON_ParseWithLength(req->body.data ? req->body.data : "", req->body.len);
    if (!cJSON_IsObject(in)) {
        api_error(res, 400, "malformed_input", "the body must be a JSON object (a vehicle profile)",
                  NULL);
        goto out_free;
    }
    const cJSON *jid = cJSON_GetObjectItemCaseSensitive(in, "id");
    const cJSON *jname = cJSON_GetObjectItemCaseSensitive(in, "name");
    if (!cJSON_IsString(jid) || !jid->valuestring[0] || strlen(jid->valuestring) >= VEHICLE_ID_MAX) {
        api_error(res, 400, "invalid_argument", "id must be a string of 1..63 characters", NULL);
        goto out_free;
    }
    for (const char *p = jid->valuestring; *p; p++)
        if (!isalnum((unsigned char)*p) && *p != '-' && *p != '_' && *p != '.') {
            api_error(res, 400, "invalid_argument", "id may hold only A-Z a-z 0-9 . _ -", NULL);
            goto out_free;
        }
    snprintf(id, sizeof id, "%s", jid->valuestring);
    snprintf(name, sizeof name, "%s", cJSON_IsString(jname) ? jname->valuestring : id);
    /* what GET returns may be posted back: drop the keys the store owns */
    cJSON_DeleteItemFromObjectCaseSensitive(in, "version");
    cJSON_DeleteItemFromObjectCaseSensitive(in, "current_version");
    cJSON_DeleteItemFromObjectCaseSensitive(in, "created_at");
    v = malloc(sizeof *v);
    if (!v) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    if ((st = vehicle_from_json(v, in, &err)) != TW_OK ||
        (st = vehicle_validate(v, &err)) != TW_OK) {
        api_error_tw(res, st, &err);
        goto out_free;
    }
    snprintf(v->id, sizeof v->id, "%s", id);
    snprintf(v->name, sizeof v->name, "%s", name);
    if ((st = vehicle_to_json(v, &norm)) != TW_OK || store_json_print(norm, &text) != TW_OK) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    st = store_vehicle_put(req->db, id, name, text, store_now_s(), &version, &err);
    if (st != TW_OK) {
        api_error_tw(res, st, &err);
        goto out_free;
    }
    {
        store_vehicle_row row;
        cJSON *o;
        if ((st = store_vehicle_get(req->db, id, version, &row, &err)) != TW_OK) {
            api_error_tw(res, st, &err);
            goto out_free;
        }
        if (api_vehicle_json(&row, 1, &o) != TW_OK) {
            api_error(res, 500, "storage_error", "stored profile is not valid JSON", NULL);
        } else {
            snprintf(res->location, sizeof res->location, "/v1/vehicles/%s", id);
            api_json(res, 201, o);
        }
        store_vehicle_row_cleanup(&row);
    }
out_free:
    free(text);
    cJSON_Delete(norm);
    cJSON_Delete(in);
    free(v);
}
