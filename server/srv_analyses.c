/*
 * srv_analyses.c - the analysis job kinds (issues 4, 5, 6): sensitivity,
 * scenarios, diagnose, drive-map estimation. Each reads its params_json
 * (validated by the API before it was queued, checked again here), loads the
 * trips' stored raw uploads and the vehicle's current profile, runs the core
 * and completes the job with its result (store_job_succeed). A failure
 * returns its status; the worker records it. Analysis jobs carry no trip
 * (trip_id 0): a failed analysis never marks a trip failed.
 */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "analysis.h"
#include "doctor.h"
#include "drivemap.h"
#include "pipeline.h"
#include "srv_jobs.h"
#include "store_jobs.h"
#include "store_trips.h"
#include "store_vehicles.h"
#include "tripio.h"

#define SRV_AN_MAX_TRIPS 256

/* The current profile of vehicle id. OUT *out (malloc'd, caller frees). */
static tw_status srv_an_vehicle(store *s, const char *id, vehicle **out, tw_error *err)
{
    store_vehicle_row row;
    memset(&row, 0, sizeof row);
    tw_status st = store_vehicle_get(s, id, 0, &row, err);
    if (st != TW_OK)
        return st;
    vehicle *v = malloc(sizeof *v);
    if (!v) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (vehicle)");
        goto out_row;
    }
    st = vehicle_from_json_text(v, row.profile_json, strlen(row.profile_json), err);
    if (st != TW_OK) {
        free(v);
        goto out_row;
    }
    v->version = row.version;
    *out = v;
out_row:
    store_vehicle_row_cleanup(&row);
    return st;
}

/* Trip id's metadata (OUT *t, store_trip_cleanup) and its raw upload parsed
 * again (OUT *raw, trip_raw_free). */
static tw_status srv_an_trip(store *s, int64_t id, store_trip *t, trip_raw *raw, tw_error *err)
{
    void *bytes = NULL;
    size_t len = 0;
    char ctype[STORE_CTYPE_MAX];
    tw_status st = store_trip_get(s, id, t, err);
    if (st != TW_OK)
        return st;
    if ((st = store_trip_raw(s, id, &bytes, &len, ctype, err)) != TW_OK)
        return st;
    st = strcmp(ctype, "application/json") == 0 ? tripio_parse_json(bytes, len, raw, NULL, err)
                                                : tripio_parse_csv(bytes, len, raw, err);
    free(bytes);
    return st;
}

/* Integer ids of array key of params (OUT ids[], *n <= max). */
static tw_status srv_an_ids(const cJSON *params, const char *key, int64_t *ids, size_t max,
                            size_t *n, tw_error *err)
{
    const cJSON *a = cJSON_GetObjectItemCaseSensitive(params, key), *it;
    *n = 0;
    if (!a)
        return TW_OK;
    if (!cJSON_IsArray(a))
        return tw_error_set(err, TW_EINVAL, 0, key, "%s must be an array of trip ids", key);
    cJSON_ArrayForEach(it, a)
    {
        if (!cJSON_IsNumber(it) || it->valuedouble < 1 || it->valuedouble != floor(it->valuedouble))
            return tw_error_set(err, TW_EINVAL, 0, key, "%s must hold trip ids", key);
        if (*n >= max)
            return tw_error_set(err, TW_ERANGE, 0, key, "at most %zu trips", max);
        ids[(*n)++] = (int64_t)it->valuedouble;
    }
    return TW_OK;
}

/* Replace every row's "trip" (a string label) with the numeric id. */
static tw_status srv_an_number_trips(cJSON *rows, size_t from, int64_t trip)
{
    for (cJSON *r = cJSON_GetArrayItem(rows, (int)from); r; r = r->next) {
        cJSON *n = cJSON_CreateNumber((double)trip);
        if (!n || !cJSON_ReplaceItemInObjectCaseSensitive(r, "trip", n)) {
            cJSON_Delete(n);
            return TW_ENOMEM;
        }
    }
    return TW_OK;
}

/* Complete the job with o (borrowed) as its result. */
static tw_status srv_an_succeed(store *s, const store_job *job, const cJSON *o, tw_error *err)
{
    char *text = cJSON_PrintUnformatted(o);
    if (!text)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "cannot write the job result");
    tw_status st = store_job_succeed(s, job->id, text, store_now_s(), err);
    cJSON_free(text);
    return st;
}

static int srv_an_stopping(const srv_job_env *env)
{
    return env && env->stopping && env->stopping(env->ctx);
}

/* ---- sensitivity --------------------------------------------------------- */

tw_status srv_job_sensitivity(store *s, const store_job *job, const srv_job_env *env,
                              tw_error *err)
{
    static const char *const defaults[] = ANALYSIS_DEFAULT_PARAMS;
    const char *names[64];
    size_t n = 0;
    double delta = 0.1;
    store_trip t;
    trip_raw raw;
    vehicle *v = NULL;
    sensitivity_row *rows = NULL;
    cJSON *out = NULL;
    tw_status st;
    store_trip_init(&t);
    trip_raw_init(&raw);
    cJSON *p = cJSON_Parse(job->params_json);
    const cJSON *jt = cJSON_GetObjectItemCaseSensitive(p, "trip");
    const cJSON *jp = cJSON_GetObjectItemCaseSensitive(p, "parameters");
    const cJSON *jd = cJSON_GetObjectItemCaseSensitive(p, "delta");
    if (!cJSON_IsNumber(jt)) {
        st = tw_error_set(err, TW_EINVAL, 0, "trip", "sensitivity job without a trip");
        goto out_params;
    }
    if (cJSON_IsNumber(jd))
        delta = jd->valuedouble;
    if (cJSON_IsArray(jp)) {
        const cJSON *it;
        cJSON_ArrayForEach(it, jp) if (cJSON_IsString(it) && n < 64) names[n++] = it->valuestring;
    }
    if (n == 0) {
        for (; n < ANALYSIS_N_DEFAULT_PARAMS; n++)
            names[n] = defaults[n];
    }
    int64_t trip = (int64_t)jt->valuedouble;
    if ((st = srv_an_trip(s, trip, &t, &raw, err)) != TW_OK)
        goto out_params;
    if ((st = srv_an_vehicle(s, t.vehicle_id, &v, err)) != TW_OK)
        goto out_trip;
    if (!(rows = calloc(n, sizeof *rows))) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (rows)");
        goto out_trip;
    }
    if ((st = store_job_progress(s, job->id, 0.05, err)) != TW_OK)
        goto out_trip;
    for (size_t i = 0; i < n; i++) {
        if (srv_an_stopping(env)) {
            st = tw_error_set(err, TW_ECONFLICT, 0, NULL, "stopping");
            goto out_trip;
        }
        if ((st = analysis_sensitivity(v, &raw, t.payload_kg, &names[i], 1, delta, &rows[i],
                                       err)) != TW_OK)
            goto out_trip;
        if ((st = store_job_progress(s, job->id, 0.05 + 0.9 * (double)(i + 1) / (double)n,
                                     err)) != TW_OK)
            goto out_trip;
    }
    analysis_sensitivity_sort(rows, n);
    char label[32];
    snprintf(label, sizeof label, "%lld", (long long)trip);
    out = cJSON_CreateObject();
    cJSON *arr = out ? cJSON_CreateArray() : NULL;
    if (!arr || !cJSON_AddNumberToObject(out, "trip", (double)trip) ||
        !cJSON_AddStringToObject(out, "vehicle", t.vehicle_id) ||
        !cJSON_AddNumberToObject(out, "vehicle_version", v->version) ||
        !cJSON_AddNumberToObject(out, "delta", delta) || !cJSON_AddItemToObject(out, "rows", arr)) {
        cJSON_Delete(arr);
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "cannot write the job result");
        goto out_trip;
    }
    if (analysis_sensitivity_json(label, rows, n, arr) != TW_OK ||
        srv_an_number_trips(arr, 0, trip) != TW_OK) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "cannot write the job result");
        goto out_trip;
    }
    st = srv_an_succeed(s, job, out, err);
out_trip:
    cJSON_Delete(out);
    free(rows);
    free(v);
    trip_raw_free(&raw);
    store_trip_cleanup(&t);
out_params:
    cJSON_Delete(p);
    return st;
}

/* ---- scenarios ------------------------------------------------------------- */

tw_status srv_job_scenarios(store *s, const store_job *job, const srv_job_env *env, tw_error *err)
{
    enum { MAX_SC = 32 };
    int64_t ids[SRV_AN_MAX_TRIPS];
    size_t n_trips = 0, n_sc = 0;
    scenario *sc = calloc(MAX_SC, sizeof *sc);
    cJSON *out = cJSON_CreateObject();
    cJSON *arr = out ? cJSON_AddArrayToObject(out, "rows") : NULL;
    pipeline_result res;
    tw_status st;
    pipeline_result_init(&res);
    cJSON *p = cJSON_Parse(job->params_json);
    if (!sc || !arr) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (scenarios)");
        goto out_free;
    }
    if ((st = srv_an_ids(p, "trips", ids, SRV_AN_MAX_TRIPS, &n_trips, err)) != TW_OK)
        goto out_free;
    const cJSON *js = cJSON_GetObjectItemCaseSensitive(p, "scenarios"), *it;
    if (js) {
        cJSON_ArrayForEach(it, js)
        {
            if (n_sc >= MAX_SC) {
                st = tw_error_set(err, TW_ERANGE, 0, "scenarios", "at most %d scenarios", MAX_SC);
                goto out_free;
            }
            if ((st = analysis_scenario_from_json(it, &sc[n_sc], err)) != TW_OK)
                goto out_free;
            n_sc++;
        }
    }
    if (n_sc == 0) {
        static const char *const builtin[] = {"hilly", "passenger", "low_drag", "gravel"};
        for (; n_sc < 4; n_sc++)
            analysis_scenario_builtin(builtin[n_sc], &sc[n_sc]);
    }
    if (n_trips == 0) {
        st = tw_error_set(err, TW_EINVAL, 0, "trips", "scenarios need at least one trip");
        goto out_free;
    }
    for (size_t k = 0; k < n_trips; k++) {
        store_trip t;
        trip_raw raw;
        vehicle *v = NULL;
        store_trip_init(&t);
        trip_raw_init(&raw);
        if (srv_an_stopping(env))
            st = tw_error_set(err, TW_ECONFLICT, 0, NULL, "stopping");
        else if ((st = srv_an_trip(s, ids[k], &t, &raw, err)) == TW_OK &&
                 (st = srv_an_vehicle(s, t.vehicle_id, &v, err)) == TW_OK)
            st = pipeline_run(&raw, v, t.payload_kg, &res, err);
        for (size_t i = 0; st == TW_OK && i < n_sc; i++) {
            scenario_row row;
            int before = cJSON_GetArraySize(arr);
            char label[32];
            snprintf(label, sizeof label, "%lld", (long long)ids[k]);
            if ((st = analysis_scenario_run(v, &res.ch, t.payload_kg, &sc[i], &row, err)) != TW_OK)
                break;
            if (analysis_scenario_json(label, &row, arr) != TW_OK ||
                srv_an_number_trips(arr, (size_t)before, ids[k]) != TW_OK) {
                st = tw_error_set(err, TW_ENOMEM, 0, NULL, "cannot write the job result");
                break;
            }
            cJSON *last = cJSON_GetArrayItem(arr, cJSON_GetArraySize(arr) - 1);
            if (!cJSON_AddStringToObject(last, "vehicle", t.vehicle_id)) {
                st = tw_error_set(err, TW_ENOMEM, 0, NULL, "cannot write the job result");
                break;
            }
        }
        free(v);
        trip_raw_free(&raw);
        store_trip_cleanup(&t);
        if (st != TW_OK)
            goto out_free;
        if ((st = store_job_progress(s, job->id, 0.95 * (double)(k + 1) / (double)n_trips,
                                     err)) != TW_OK)
            goto out_free;
    }
    st = srv_an_succeed(s, job, out, err);
out_free:
    cJSON_Delete(p);
    pipeline_result_free(&res);
    cJSON_Delete(out);
    free(sc);
    return st;
}

/* ---- trips of one vehicle for diagnose and drive-map -------------------- */

typedef struct srv_an_set {
    size_t n;                 /* trips loaded */
    int64_t ids[SRV_AN_MAX_TRIPS];
    int holdout[SRV_AN_MAX_TRIPS];
    double payload_kg[SRV_AN_MAX_TRIPS];
    char label[SRV_AN_MAX_TRIPS][24];
    trip_raw raw[SRV_AN_MAX_TRIPS];
} srv_an_set;

static void srv_an_set_free(srv_an_set *set)
{
    if (!set)
        return;
    for (size_t i = 0; i < set->n; i++)
        trip_raw_free(&set->raw[i]);
    free(set);
}

/* The "trips" then "holdout" of params, loaded. OUT *out (srv_an_set_free). */
static tw_status srv_an_set_load(store *s, const cJSON *p, srv_an_set **out, tw_error *err)
{
    int64_t fit[SRV_AN_MAX_TRIPS], hold[SRV_AN_MAX_TRIPS];
    size_t nf = 0, nh = 0;
    tw_status st;
    if ((st = srv_an_ids(p, "trips", fit, SRV_AN_MAX_TRIPS, &nf, err)) != TW_OK ||
        (st = srv_an_ids(p, "holdout", hold, SRV_AN_MAX_TRIPS, &nh, err)) != TW_OK)
        return st;
    if (nf == 0)
        return tw_error_set(err, TW_EINVAL, 0, "trips", "at least one fitting trip is needed");
    if (nf + nh > SRV_AN_MAX_TRIPS)
        return tw_error_set(err, TW_ERANGE, 0, "trips", "at most %d trips", SRV_AN_MAX_TRIPS);
    srv_an_set *set = calloc(1, sizeof *set);
    if (!set)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (trips)");
    for (size_t i = 0; i < nf + nh; i++) {
        store_trip t;
        store_trip_init(&t);
        trip_raw_init(&set->raw[i]);
        set->ids[i] = i < nf ? fit[i] : hold[i - nf];
        set->holdout[i] = i >= nf;
        st = srv_an_trip(s, set->ids[i], &t, &set->raw[i], err);
        set->payload_kg[i] = t.payload_kg;
        store_trip_cleanup(&t);
        set->n = i + 1;
        if (st != TW_OK) {
            srv_an_set_free(set);
            return st;
        }
        snprintf(set->label[i], sizeof set->label[i], "%lld", (long long)set->ids[i]);
    }
    *out = set;
    return TW_OK;
}

/* Add "vehicle" and "vehicle_version" (the profile analysed) to o. */
static tw_status srv_an_add_vehicle(cJSON *o, const char *id, int version)
{
    cJSON_DeleteItemFromObjectCaseSensitive(o, "vehicle");
    cJSON_DeleteItemFromObjectCaseSensitive(o, "vehicle_version");
    return cJSON_AddStringToObject(o, "vehicle", id) &&
                   cJSON_AddNumberToObject(o, "vehicle_version", version)
               ? TW_OK
               : TW_ENOMEM;
}

/* ---- diagnose ------------------------------------------------------------- */

tw_status srv_job_diagnose(store *s, const store_job *job, const srv_job_env *env, tw_error *err)
{
    srv_an_set *set = NULL;
    vehicle *v = NULL;
    doctor_trip *dt = NULL;
    cJSON *report = NULL;
    doctor_options opt;
    tw_status st;
    (void)env;
    cJSON *p = cJSON_Parse(job->params_json);
    const cJSON *jv = cJSON_GetObjectItemCaseSensitive(p, "vehicle");
    if (!cJSON_IsString(jv)) {
        st = tw_error_set(err, TW_EINVAL, 0, "vehicle", "diagnose job without a vehicle");
        goto out_params;
    }
    if ((st = srv_an_vehicle(s, jv->valuestring, &v, err)) != TW_OK ||
        (st = srv_an_set_load(s, p, &set, err)) != TW_OK)
        goto out_free;
    if ((st = store_job_progress(s, job->id, 0.1, err)) != TW_OK)
        goto out_free;
    if (!(dt = calloc(set->n, sizeof *dt))) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (trips)");
        goto out_free;
    }
    for (size_t i = 0; i < set->n; i++) {
        dt[i].id = set->label[i];
        dt[i].raw = &set->raw[i];
        dt[i].payload_kg = set->payload_kg[i];
        dt[i].holdout = set->holdout[i];
    }
    doctor_options_default(&opt);
    if ((st = doctor_run(v, dt, set->n, &opt, &report, NULL, err)) != TW_OK)
        goto out_free;
    if (srv_an_add_vehicle(report, jv->valuestring, v->version) != TW_OK) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "cannot write the job result");
        goto out_free;
    }
    st = srv_an_succeed(s, job, report, err);
out_free:
    cJSON_Delete(report);
    free(dt);
    srv_an_set_free(set);
    free(v);
out_params:
    cJSON_Delete(p);
    return st;
}

/* ---- drive-map estimate ------------------------------------------------- */

tw_status srv_job_drive_map(store *s, const store_job *job, const srv_job_env *env, tw_error *err)
{
    srv_an_set *set = NULL;
    vehicle *v = NULL;
    pipeline_result *res = NULL;
    drivemap_trip *dt = NULL;
    drivemap_result *r = NULL;
    cJSON *o = NULL;
    drivemap_options opt;
    size_t n_done = 0;
    tw_status st;
    cJSON *p = cJSON_Parse(job->params_json);
    const cJSON *jv = cJSON_GetObjectItemCaseSensitive(p, "vehicle");
    const cJSON *jts = cJSON_GetObjectItemCaseSensitive(p, "torque_step_nm");
    const cJSON *jss = cJSON_GetObjectItemCaseSensitive(p, "speed_step_rpm");
    drivemap_options_default(&opt);
    if (cJSON_IsNumber(jts))
        opt.torque_step_nm = jts->valuedouble;
    if (cJSON_IsNumber(jss))
        opt.speed_step_rpm = jss->valuedouble;
    if (!cJSON_IsString(jv)) {
        st = tw_error_set(err, TW_EINVAL, 0, "vehicle", "drive-map job without a vehicle");
        goto out_params;
    }
    if ((st = drivemap_options_validate(&opt, err)) != TW_OK ||
        (st = srv_an_vehicle(s, jv->valuestring, &v, err)) != TW_OK ||
        (st = srv_an_set_load(s, p, &set, err)) != TW_OK)
        goto out_free;
    res = calloc(set->n, sizeof *res);
    dt = calloc(set->n, sizeof *dt);
    if (!res || !dt) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (trips)");
        goto out_free;
    }
    size_t n_fit = 0;
    for (size_t i = 0; i < set->n; i++)
        n_fit += !set->holdout[i];
    for (; n_done < set->n; n_done++) {
        size_t i = n_done;
        pipeline_result_init(&res[i]);
        if (srv_an_stopping(env)) {
            st = tw_error_set(err, TW_ECONFLICT, 0, NULL, "stopping");
            n_done++;
            goto out_free;
        }
        if ((st = pipeline_run(&set->raw[i], v, set->payload_kg[i], &res[i], err)) != TW_OK) {
            n_done++;
            goto out_free;
        }
        dt[i].res = &res[i];
        dt[i].payload_kg = set->payload_kg[i];
        if ((st = store_job_progress(s, job->id, 0.7 * (double)(i + 1) / (double)set->n, err)) !=
            TW_OK) {
            n_done++;
            goto out_free;
        }
    }
    /* srv_an_set_load put the fitting trips first */
    if ((st = drivemap_estimate(v, dt, n_fit, dt + n_fit, set->n - n_fit, &opt, &r, err)) != TW_OK)
        goto out_free;
    if (drivemap_result_to_json(r, &o) != TW_OK ||
        srv_an_add_vehicle(o, jv->valuestring, v->version) != TW_OK) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "cannot write the job result");
        goto out_free;
    }
    st = srv_an_succeed(s, job, o, err);
out_free:
    cJSON_Delete(o);
    drivemap_result_free(r);
    for (size_t i = 0; res && i < n_done; i++)
        pipeline_result_free(&res[i]);
    free(res);
    free(dt);
    srv_an_set_free(set);
    free(v);
out_params:
    cJSON_Delete(p);
    return st;
}
