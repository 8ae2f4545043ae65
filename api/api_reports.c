/*
 * api_reports.c - GET /v1/reports/nightly?date=YYYY-MM-DD: one UTC day's
 * trips per vehicle (Wh/km simulated, measured, error), the trips that stand
 * out from their vehicle's usual, and the latest scenario results; JSON, or
 * CSV with Accept: text/csv (or format=csv).
 *
 * A trip's day is its started_at: the first sample's epoch when the log has
 * absolute times, else the upload time (storage/store_trips.h).
 *
 * Outliers: robust z-scores against the same vehicle's trips of the 30 days
 * before the report's day: z = (x - median) / s with s = max(1.4826 MAD,
 * floor), for consumption (measured Wh/km, else simulated; floor 1 % of the
 * median) and for the error % (floor 0.5 points), over at least 5 earlier
 * trips (else z is null). |z| > 3 flags the trip.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api_internal.h"
#include "store_jobs.h"
#include "store_trips.h"
#include "tripio.h"

#define API_REP_DAY_S 86400.0
#define API_REP_HISTORY_DAYS 30
#define API_REP_MIN_HISTORY 5
#define API_REP_Z 3.0

/* One trip of the report (copied out of a listing). */
typedef struct api_rep_trip {
    int64_t id;
    char vehicle[VEHICLE_ID_MAX];
    char status[STORE_STATUS_MAX];
    double started_at_s, distance_km, sim, meas, error_pct;
    double z_cons, z_err; /* NaN: no history */
    char flags[96];
} api_rep_trip;

typedef struct api_rep_list {
    api_rep_trip *t;
    size_t n, cap;
    int failed;
} api_rep_list;

static int api_rep_add(void *ctx, const store_trip *t)
{
    api_rep_list *l = ctx;
    if (l->n == l->cap) {
        size_t cap = l->cap ? 2 * l->cap : 64;
        api_rep_trip *p = realloc(l->t, cap * sizeof *p);
        if (!p) {
            l->failed = 1;
            return 1;
        }
        l->t = p;
        l->cap = cap;
    }
    api_rep_trip *r = &l->t[l->n++];
    memset(r, 0, sizeof *r);
    r->id = t->id;
    snprintf(r->vehicle, sizeof r->vehicle, "%s", t->vehicle_id);
    snprintf(r->status, sizeof r->status, "%s", t->status);
    r->started_at_s = t->started_at_s;
    r->distance_km = t->distance_km;
    r->sim = t->sim_wh_per_km;
    r->meas = t->meas_wh_per_km;
    r->error_pct = t->error_pct;
    r->z_cons = r->z_err = NAN;
    return 0;
}

/* Every trip of vehicle (NULL = any) with started_at in [since, until). */
static tw_status api_rep_collect(store *s, const char *veh_id, double since, double until,
                                 api_rep_list *l, tw_error *err)
{
    store_trip_filter f = {.vehicle_id = veh_id, .since_s = since, .until_s = until, .limit = 1000};
    for (;;) {
        int64_t next = 0;
        tw_status st = store_trip_list(s, &f, api_rep_add, l, &next, err);
        if (st != TW_OK)
            return st;
        if (l->failed)
            return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (report)");
        if (!next)
            return TW_OK;
        f.cursor = next;
    }
}

static int api_rep_cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Median (OUT *med) and robust scale max(1.4826 MAD, floor_abs + floor_rel
 * |median|) (OUT *scale) of x[0..n) (reordered). */
static void api_rep_robust(double *x, size_t n, double floor_rel, double floor_abs, double *med,
                           double *scale)
{
    qsort(x, n, sizeof *x, api_rep_cmp);
    double m = n % 2 ? x[n / 2] : 0.5 * (x[n / 2 - 1] + x[n / 2]);
    for (size_t i = 0; i < n; i++)
        x[i] = fabs(x[i] - m);
    qsort(x, n, sizeof *x, api_rep_cmp);
    double mad = n % 2 ? x[n / 2] : 0.5 * (x[n / 2 - 1] + x[n / 2]);
    double fl = floor_abs + floor_rel * fabs(m);
    *med = m;
    *scale = 1.4826 * mad > fl ? 1.4826 * mad : fl;
}

static double api_rep_consumption(const api_rep_trip *t)
{
    return isfinite(t->meas) ? t->meas : t->sim;
}

/* z-scores and flags of the day's trips of one vehicle against its history. */
static tw_status api_rep_score(store *s, const char *veh_id, double day0, api_rep_trip *day,
                               size_t n_day, size_t *n_history, tw_error *err)
{
    api_rep_list h = {0};
    tw_status st = api_rep_collect(s, veh_id, day0 - API_REP_HISTORY_DAYS * API_REP_DAY_S, day0,
                                   &h, err);
    double *c = NULL, *e = NULL;
    size_t nc = 0, ne = 0;
    *n_history = 0;
    if (st != TW_OK)
        goto out_free;
    c = malloc((h.n ? h.n : 1) * sizeof *c);
    e = malloc((h.n ? h.n : 1) * sizeof *e);
    if (!c || !e) {
        st = tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (report)");
        goto out_free;
    }
    for (size_t i = 0; i < h.n; i++) {
        double x = api_rep_consumption(&h.t[i]);
        if (isfinite(x))
            c[nc++] = x;
        if (isfinite(h.t[i].error_pct))
            e[ne++] = h.t[i].error_pct;
    }
    *n_history = nc;
    double cm = NAN, cs = NAN, em = NAN, es = NAN;
    if (nc >= API_REP_MIN_HISTORY)
        api_rep_robust(c, nc, 0.01, 0.0, &cm, &cs);
    if (ne >= API_REP_MIN_HISTORY)
        api_rep_robust(e, ne, 0.0, 0.5, &em, &es);
    for (size_t i = 0; i < n_day; i++) {
        api_rep_trip *t = &day[i];
        if (strcmp(t->vehicle, veh_id) != 0)
            continue;
        double x = api_rep_consumption(t);
        size_t used = 0;
        if (isfinite(cm) && isfinite(x))
            t->z_cons = (x - cm) / cs;
        if (isfinite(em) && isfinite(t->error_pct))
            t->z_err = (t->error_pct - em) / es;
        if (fabs(t->z_cons) > API_REP_Z)
            used += (size_t)snprintf(t->flags + used, sizeof t->flags - used, "%s",
                                     t->z_cons > 0 ? "consumption_high" : "consumption_low");
        if (fabs(t->z_err) > API_REP_Z && used < sizeof t->flags)
            snprintf(t->flags + used, sizeof t->flags - used, "%s%s", used ? ";" : "",
                     t->z_err > 0 ? "error_high" : "error_low");
    }
out_free:
    free(c);
    free(e);
    free(h.t);
    return st;
}

/* Energy-weighted Wh/km of the vehicle's day (OUT fields). */
typedef struct api_rep_total {
    char vehicle[VEHICLE_ID_MAX];
    size_t trips, simulated, history;
    double distance_km, sim_wh, meas_wh, meas_dist, sim_wh_measured;
} api_rep_total;

static void api_rep_total_add(api_rep_total *v, const api_rep_trip *t)
{
    v->trips++;
    if (!isfinite(t->sim) || !isfinite(t->distance_km))
        return;
    v->simulated++;
    v->distance_km += t->distance_km;
    v->sim_wh += t->sim * t->distance_km;
    if (isfinite(t->meas)) {
        v->meas_wh += t->meas * t->distance_km;
        v->meas_dist += t->distance_km;
        v->sim_wh_measured += t->sim * t->distance_km;
    }
}

static double api_rep_sim(const api_rep_total *v)
{
    return v->distance_km > 0 ? v->sim_wh / v->distance_km : NAN;
}
static double api_rep_meas(const api_rep_total *v)
{
    return v->meas_dist > 0 ? v->meas_wh / v->meas_dist : NAN;
}
static double api_rep_err(const api_rep_total *v)
{
    return v->meas_wh > 0 ? (v->sim_wh_measured - v->meas_wh) / v->meas_wh * 100.0 : NAN;
}

/* YYYY-MM-DD (UTC) to the epoch of its midnight. 0 on success. */
static int api_rep_parse_date(const char *s, double *day0)
{
    char iso[32];
    if (strlen(s) != 10 || s[4] != '-' || s[7] != '-')
        return -1;
    for (int i = 0; i < 10; i++)
        if (i != 4 && i != 7 && (s[i] < '0' || s[i] > '9'))
            return -1;
    snprintf(iso, sizeof iso, "%sT00:00:00Z", s);
    return tripio_parse_iso8601(iso, strlen(iso), day0) == TW_OK ? 0 : -1;
}

/* ---- output -------------------------------------------------------------- */

static int api_rep_trip_json(cJSON *arr, const api_rep_trip *t)
{
    cJSON *o = cJSON_CreateObject(), *w = NULL, *z = NULL, *f = NULL;
    if (!o || !cJSON_AddNumberToObject(o, "trip", (double)t->id) ||
        !cJSON_AddStringToObject(o, "vehicle", t->vehicle) ||
        !cJSON_AddStringToObject(o, "status", t->status) ||
        api_add_time(o, "started_at", t->started_at_s) != 0 ||
        api_add_number(o, "distance_km", t->distance_km) != 0 ||
        !(w = cJSON_AddObjectToObject(o, "wh_per_km")) ||
        api_add_number(w, "simulated", t->sim) != 0 ||
        api_add_number(w, "measured", t->meas) != 0 ||
        api_add_number(w, "error_pct", t->error_pct) != 0 || !(z = cJSON_AddObjectToObject(o, "z")) ||
        api_add_number(z, "wh_per_km", t->z_cons) != 0 ||
        api_add_number(z, "error_pct", t->z_err) != 0 ||
        !cJSON_AddBoolToObject(o, "outlier", t->flags[0] != '\0') ||
        !(f = cJSON_AddArrayToObject(o, "flags")))
        goto out_delete;
    for (const char *p = t->flags; *p;) {
        const char *e = strchr(p, ';');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        char one[48];
        snprintf(one, sizeof one, "%.*s", (int)n, p);
        if (!cJSON_AddItemToArray(f, cJSON_CreateString(one)))
            goto out_delete;
        p += n + (e ? 1 : 0);
    }
    if (cJSON_AddItemToArray(arr, o))
        return 0;
out_delete:
    cJSON_Delete(o);
    return -1;
}

/* %.10g of v into buf, "" for NaN. */
static const char *api_rep_num(char *buf, size_t size, double v)
{
    if (!isfinite(v))
        buf[0] = '\0';
    else
        snprintf(buf, size, "%.10g", v);
    return buf;
}

static int api_rep_csv_line(api_buf *b, const char *record, const char *date, const char *veh_id,
                            long long trip, double started, double dist, double sim, double meas,
                            double err, double zc, double ze, const char *flags,
                            const char *scenario, double base, double swh, double dwh, double dpct)
{
    char n[12][32], tbuf[32] = "", trip_s[24] = "", line[1024];
    if (isfinite(started)) {
        cJSON *tmp = cJSON_CreateObject();
        const cJSON *ts;
        if (!tmp || api_add_time(tmp, "t", started) != 0 ||
            !cJSON_IsString(ts = cJSON_GetObjectItemCaseSensitive(tmp, "t"))) {
            cJSON_Delete(tmp);
            return -1;
        }
        snprintf(tbuf, sizeof tbuf, "%s", ts->valuestring);
        cJSON_Delete(tmp);
    }
    if (trip > 0)
        snprintf(trip_s, sizeof trip_s, "%lld", trip);
    int len = snprintf(line, sizeof line, "%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s,%s\r\n",
                       record, date, veh_id, trip_s, tbuf, api_rep_num(n[0], 32, dist),
                       api_rep_num(n[1], 32, sim), api_rep_num(n[2], 32, meas),
                       api_rep_num(n[3], 32, err), api_rep_num(n[4], 32, zc),
                       api_rep_num(n[5], 32, ze), flags, scenario, api_rep_num(n[6], 32, base),
                       api_rep_num(n[7], 32, swh), api_rep_num(n[8], 32, dwh),
                       api_rep_num(n[9], 32, dpct));
    if (len < 0 || (size_t)len >= sizeof line)
        return -1;
    return api_buf_add(b, line, (size_t)len) == TW_OK ? 0 : -1;
}

static double api_rep_field(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(v) ? v->valuedouble : NAN;
}

void api_reports_nightly(api_req *req, api_response *res)
{
    const char *date = api_query(req, "date");
    const char *fmt = api_query(req, "format");
    char day[16];
    double day0;
    tw_error err;
    tw_status st;
    api_rep_list l = {0};
    api_rep_total *tot = NULL;
    size_t n_tot = 0;
    store_job sj;
    int have_sc = 0;
    cJSON *sc_result = NULL, *o = NULL;
    api_buf b;
    api_buf_init(&b, 64u << 20);
    store_job_init(&sj);
    int csv = fmt ? strcmp(fmt, "csv") == 0 : api_accepts_csv(req);
    if (fmt && strcmp(fmt, "csv") != 0 && strcmp(fmt, "json") != 0) {
        api_error(res, 400, "invalid_argument", "format must be json or csv", NULL);
        return;
    }
    if (date) {
        if (api_rep_parse_date(date, &day0) != 0) {
            api_error(res, 400, "invalid_argument", "date must be YYYY-MM-DD", NULL);
            return;
        }
    } else {
        day0 = floor(store_now_s() / API_REP_DAY_S) * API_REP_DAY_S - API_REP_DAY_S;
    }
    {
        cJSON *tmp = cJSON_CreateObject();
        const cJSON *ts;
        if (!tmp || api_add_time(tmp, "t", day0) != 0 ||
            !cJSON_IsString(ts = cJSON_GetObjectItemCaseSensitive(tmp, "t"))) {
            cJSON_Delete(tmp);
            api_error(res, 503, "out_of_memory", "out of memory", NULL);
            return;
        }
        snprintf(day, sizeof day, "%.10s", ts->valuestring);
        cJSON_Delete(tmp);
    }
    if ((st = api_rep_collect(req->db, NULL, day0, day0 + API_REP_DAY_S, &l, &err)) != TW_OK) {
        api_error_tw(res, st, &err);
        goto out_free;
    }
    /* oldest first within the day */
    for (size_t i = 0; i < l.n / 2; i++) {
        api_rep_trip t = l.t[i];
        l.t[i] = l.t[l.n - 1 - i];
        l.t[l.n - 1 - i] = t;
    }
    tot = calloc(l.n ? l.n : 1, sizeof *tot);
    if (!tot) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    for (size_t i = 0; i < l.n; i++) {
        size_t k = 0;
        while (k < n_tot && strcmp(tot[k].vehicle, l.t[i].vehicle) != 0)
            k++;
        if (k == n_tot) {
            snprintf(tot[k].vehicle, sizeof tot[k].vehicle, "%s", l.t[i].vehicle);
            n_tot++;
            if ((st = api_rep_score(req->db, tot[k].vehicle, day0, l.t, l.n, &tot[k].history,
                                    &err)) != TW_OK) {
                api_error_tw(res, st, &err);
                goto out_free;
            }
        }
        api_rep_total_add(&tot[k], &l.t[i]);
    }
    if ((st = store_job_latest(req->db, "scenarios", day0 + API_REP_DAY_S, &sj, &have_sc, &err)) !=
        TW_OK) {
        api_error_tw(res, st, &err);
        goto out_free;
    }
    if (have_sc) {
        sc_result = sj.result_json ? cJSON_Parse(sj.result_json) : NULL;
        if (!sc_result)
            have_sc = 0;
    }
    const cJSON *sc_rows = cJSON_GetObjectItemCaseSensitive(sc_result, "rows"), *row;

    if (csv) {
        static const char header[] =
            "record,date,vehicle,trip,started_at,distance_km,sim_wh_per_km,meas_wh_per_km,"
            "error_pct,z_wh_per_km,z_error_pct,flags,scenario,baseline_wh_per_km,"
            "scenario_wh_per_km,delta_wh_per_km,delta_pct\r\n";
        int bad = api_buf_add(&b, header, sizeof header - 1) != TW_OK;
        for (size_t k = 0; !bad && k < n_tot; k++) {
            for (size_t i = 0; !bad && i < l.n; i++)
                if (strcmp(l.t[i].vehicle, tot[k].vehicle) == 0)
                    bad = api_rep_csv_line(&b, "trip", day, l.t[i].vehicle, (long long)l.t[i].id,
                                           l.t[i].started_at_s, l.t[i].distance_km, l.t[i].sim,
                                           l.t[i].meas, l.t[i].error_pct, l.t[i].z_cons,
                                           l.t[i].z_err, l.t[i].flags, "", NAN, NAN, NAN, NAN);
            if (!bad)
                bad = api_rep_csv_line(&b, "vehicle", day, tot[k].vehicle, 0, NAN,
                                       tot[k].distance_km, api_rep_sim(&tot[k]),
                                       api_rep_meas(&tot[k]), api_rep_err(&tot[k]), NAN, NAN, "",
                                       "", NAN, NAN, NAN, NAN);
        }
        cJSON_ArrayForEach(row, sc_rows)
        {
            if (bad)
                break;
            const cJSON *sn = cJSON_GetObjectItemCaseSensitive(row, "scenario");
            const cJSON *sv = cJSON_GetObjectItemCaseSensitive(row, "vehicle");
            char name[64];
            /* a scenario name is free text: keep it CSV-safe */
            snprintf(name, sizeof name, "%s", cJSON_IsString(sn) ? sn->valuestring : "");
            for (char *p = name; *p; p++)
                if (*p == ',' || *p == '"' || *p == '\r' || *p == '\n')
                    *p = '_';
            bad = api_rep_csv_line(&b, "scenario", day, cJSON_IsString(sv) ? sv->valuestring : "",
                                   (long long)api_rep_field(row, "trip"), NAN, NAN, NAN, NAN, NAN,
                                   NAN, NAN, "", name, api_rep_field(row, "baseline_wh_per_km"),
                                   api_rep_field(row, "wh_per_km"),
                                   api_rep_field(row, "delta_wh_per_km"),
                                   api_rep_field(row, "delta_pct"));
        }
        if (bad) {
            api_error(res, 503, "out_of_memory", "out of memory", NULL);
            goto out_free;
        }
        api_body(res, 200, "text/csv", &b);
        goto out_free;
    }

    o = cJSON_CreateObject();
    cJSON *vs = NULL, *outl = NULL, *rule = NULL;
    if (!o || !cJSON_AddStringToObject(o, "date", day) || api_add_time(o, "since", day0) != 0 ||
        api_add_time(o, "until", day0 + API_REP_DAY_S) != 0 ||
        !(vs = cJSON_AddArrayToObject(o, "vehicles")) ||
        !(outl = cJSON_AddArrayToObject(o, "outliers")) ||
        !(rule = cJSON_AddObjectToObject(o, "outlier_rule")) ||
        !cJSON_AddStringToObject(rule, "method",
                                 "robust z = (x - median) / max(1.4826 MAD, floor) against the "
                                 "vehicle's trips of the 30 days before; |z| > 3 stands out") ||
        !cJSON_AddNumberToObject(rule, "history_days", API_REP_HISTORY_DAYS) ||
        !cJSON_AddNumberToObject(rule, "min_history_trips", API_REP_MIN_HISTORY) ||
        !cJSON_AddNumberToObject(rule, "z_threshold", API_REP_Z)) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    for (size_t k = 0; k < n_tot; k++) {
        cJSON *v = cJSON_CreateObject(), *w = NULL, *ts = NULL;
        if (v && !cJSON_AddItemToArray(vs, v)) {
            cJSON_Delete(v);
            v = NULL;
        }
        if (!v ||
            !cJSON_AddStringToObject(v, "vehicle", tot[k].vehicle) ||
            !cJSON_AddNumberToObject(v, "trip_count", (double)tot[k].trips) ||
            !cJSON_AddNumberToObject(v, "simulated", (double)tot[k].simulated) ||
            !cJSON_AddNumberToObject(v, "history_trips", (double)tot[k].history) ||
            api_add_number(v, "distance_km", tot[k].distance_km) != 0 ||
            !(w = cJSON_AddObjectToObject(v, "wh_per_km")) ||
            api_add_number(w, "simulated", api_rep_sim(&tot[k])) != 0 ||
            api_add_number(w, "measured", api_rep_meas(&tot[k])) != 0 ||
            api_add_number(w, "error_pct", api_rep_err(&tot[k])) != 0 ||
            !(ts = cJSON_AddArrayToObject(v, "trips"))) {
            api_error(res, 503, "out_of_memory", "out of memory", NULL);
            goto out_free;
        }
        for (size_t i = 0; i < l.n; i++)
            if (strcmp(l.t[i].vehicle, tot[k].vehicle) == 0 &&
                (api_rep_trip_json(ts, &l.t[i]) != 0 ||
                 (l.t[i].flags[0] && api_rep_trip_json(outl, &l.t[i]) != 0))) {
                api_error(res, 503, "out_of_memory", "out of memory", NULL);
                goto out_free;
            }
    }
    if (have_sc) {
        cJSON *s = cJSON_AddObjectToObject(o, "scenarios");
        if (!s || !cJSON_AddNumberToObject(s, "job", (double)sj.id) ||
            api_add_time(s, "finished_at", sj.finished_at_s) != 0 ||
            !cJSON_AddItemToObject(s, "rows", cJSON_Duplicate(sc_rows, 1))) {
            api_error(res, 503, "out_of_memory", "out of memory", NULL);
            goto out_free;
        }
    } else if (!cJSON_AddNullToObject(o, "scenarios")) {
        api_error(res, 503, "out_of_memory", "out of memory", NULL);
        goto out_free;
    }
    api_json(res, 200, o);
    o = NULL;
out_free:
    cJSON_Delete(o);
    cJSON_Delete(sc_result);
    store_job_cleanup(&sj);
    api_buf_free(&b);
    free(tot);
    free(l.t);
}
