/*
 * test_analyses.c - the analysis routes end to end against bin/tripwattd
 * (ephemeral loopback port, temporary database): constant-speed sweep
 * (paper 000 operating points), sensitivity (Table 6 signs), scenarios
 * (directions, gravel magnitude), the nightly report (CSV = JSON, outliers),
 * job webhooks (signature, retry after a 500), the model doctor (a hidden
 * rotational inertia named, applied, the gap shrinks) and a drive-map
 * estimate applied as a profile version.
 */
#include <arpa/inet.h>
#include <check.h>
#include <cjson/cJSON.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "analysis.h"
#include "srv_webhook.h"
#include "tw_daemon.h"

#define SECRET "test-secret"

static char tmp[256];
static char dbpath[512];
static char logpath[512];
static tw_daemon dmn;

static const char *const daemon_args[] = {"--log-level", "info", "--workers", "2",
                                          "--webhook-secret", SECRET, NULL};

static void setup(void)
{
    ck_assert_int_eq(tw_tmpdir(tmp, sizeof tmp), 0);
    snprintf(dbpath, sizeof dbpath, "%s/db/tripwatt.db", tmp);
    snprintf(logpath, sizeof logpath, "%s/daemon.log", tmp);
    ck_assert_msg(tw_daemon_start(&dmn, dbpath, logpath, daemon_args, NULL) == 0,
                  "tripwattd did not start (log %s)", logpath);
}

static void teardown(void)
{
    if (dmn.pid > 0) {
        int rc = tw_daemon_stop(&dmn, 15);
        if (rc != 0) {
            char *argv[] = {"/bin/cat", logpath, NULL};
            tw_run(argv, NULL, 0, NULL);
        }
        ck_assert_msg(rc == 0, "tripwattd exited %d on SIGTERM", rc);
    }
    tw_rmdir(tmp);
}

/* ---- helpers ----------------------------------------------------------- */

static long req(const char *method, const char *path, const char *body, cJSON **json)
{
    char url[512];
    tw_http_resp r;
    snprintf(url, sizeof url, "%s%s", dmn.url, path);
    long st = tw_http(method, url, body ? "application/json" : NULL, body, body ? strlen(body) : 0,
                      NULL, 0, &r);
    if (json)
        *json = r.body.len ? cJSON_ParseWithLength(r.body.data, r.body.len) : NULL;
    tw_http_resp_free(&r);
    return st;
}

static double num(const cJSON *o, const char *key)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
    ck_assert_msg(cJSON_IsNumber(v), "no number %s", key);
    return v->valuedouble;
}

static const cJSON *get(const cJSON *o, const char *key)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, key);
    ck_assert_msg(v != NULL, "no %s", key);
    return v;
}

/* `tripwatt synth ...` (extra args NULL-ended) into *out. */
static void synth(tw_bytes *out, const char *kind, int minutes, int seed, const char *payload,
                  const char *const *extra)
{
    char bin[512], m[16], s[16];
    char *argv[32];
    int n = 0;
    tw_bin("tripwatt", bin, sizeof bin);
    snprintf(m, sizeof m, "%d", minutes);
    snprintf(s, sizeof s, "%d", seed);
    argv[n++] = bin;
    argv[n++] = "synth";
    argv[n++] = "--kind";
    argv[n++] = (char *)kind;
    argv[n++] = "--minutes";
    argv[n++] = m;
    argv[n++] = "--seed";
    argv[n++] = s;
    if (payload) {
        argv[n++] = "--payload-kg";
        argv[n++] = (char *)payload;
    }
    for (; extra && *extra && n < 30; extra++)
        argv[n++] = (char *)*extra;
    argv[n] = NULL;
    ck_assert_int_eq(tw_run(argv, NULL, 0, out), 0);
}

/* Upload CSV (query may be ""), wait for its simulation; the trip id. */
static long long upload(const tw_bytes *csv, const char *query)
{
    char url[512];
    tw_http_resp r;
    snprintf(url, sizeof url, "%s/v1/trips%s", dmn.url, query);
    long st = tw_http("POST", url, "text/csv", csv->data, csv->len, NULL, 0, &r);
    ck_assert_msg(st == 201, "upload: %ld %s", st, r.body.data ? r.body.data : "");
    cJSON *j = cJSON_ParseWithLength(r.body.data, r.body.len);
    long long id = (long long)num(j, "id");
    long long job = (long long)num(get(j, "job"), "id");
    cJSON_Delete(j);
    tw_http_resp_free(&r);
    ck_assert_int_eq(tw_wait_job(dmn.url, job, 30), 1);
    return id;
}

static long long upload_synth(const char *kind, int minutes, int seed)
{
    tw_bytes b = {0};
    synth(&b, kind, minutes, seed, NULL, NULL);
    long long id = upload(&b, "");
    tw_bytes_free(&b);
    return id;
}

/* POST a job request, expect 202, wait for success; the job JSON (caller
 * deletes). */
static cJSON *run_job(const char *path, const char *body)
{
    cJSON *j = NULL;
    char p[64];
    long st = req("POST", path, body, &j);
    ck_assert_msg(st == 202, "%s: HTTP %ld", path, st);
    long long id = (long long)num(get(j, "job"), "id");
    cJSON_Delete(j);
    int ok = tw_wait_job(dmn.url, id, 60);
    snprintf(p, sizeof p, "/v1/jobs/%lld", id);
    ck_assert_int_eq(req("GET", p, NULL, &j), 200);
    ck_assert_msg(ok == 1, "job %lld did not succeed: %s", id,
                  cJSON_PrintUnformatted(cJSON_GetObjectItemCaseSensitive(j, "error")));
    return j;
}

static const cJSON *row_of(const cJSON *rows, const char *key, const char *value, double trip)
{
    const cJSON *r;
    cJSON_ArrayForEach(r, rows)
    {
        const cJSON *k = cJSON_GetObjectItemCaseSensitive(r, key);
        if (cJSON_IsString(k) && strcmp(k->valuestring, value) == 0 &&
            (isnan(trip) || num(r, "trip") == trip))
            return r;
    }
    ck_abort_msg("no row %s=%s", key, value);
    return NULL;
}

/* ---- sweep ----------------------------------------------------------------- */

START_TEST(test_sweep_operating_points)
{
    cJSON *j = NULL;
    ck_assert_int_eq(req("POST", "/v1/sweeps/constant-speed",
                         "{\"vehicle\": \"roam-air\", \"payload_kg\": 85, \"speeds_kmh\": [10, 20]}",
                         &j),
                     200);
    const cJSON *rows = get(j, "rows");
    ck_assert_int_eq(cJSON_GetArraySize(rows), 2);
    const cJSON *r10 = cJSON_GetArrayItem(rows, 0), *r20 = cJSON_GetArrayItem(rows, 1);
    /* paper 000: 472.3 rpm / 1.50 Nm at 10 km/h, 944.7 rpm / 1.76 Nm at 20 km/h */
    ck_assert_double_eq_tol(num(r10, "motor_rpm"), 472.3, 0.5);
    ck_assert_double_eq_tol(num(r10, "motor_torque_nm"), 1.50, 0.01);
    ck_assert_double_eq_tol(num(r20, "motor_rpm"), 944.7, 0.5);
    ck_assert_double_eq_tol(num(r20, "motor_torque_nm"), 1.76, 0.01);
    ck_assert(num(r10, "eta_motor") > 0 && num(r10, "eta_motor") < 1);
    ck_assert(num(r10, "eta_inverter") > 0 && num(r10, "eta_inverter") < 1);
    cJSON_Delete(j);
    /* default speeds 10..100 */
    ck_assert_int_eq(req("POST", "/v1/sweeps/constant-speed", "{}", &j), 200);
    ck_assert_int_eq(cJSON_GetArraySize(get(j, "rows")), 10);
    ck_assert_double_eq(num(cJSON_GetArrayItem(get(j, "rows"), 9), "speed_kmh"), 100);
    cJSON_Delete(j);
    ck_assert_int_eq(req("POST", "/v1/sweeps/constant-speed", "{\"speeds_kmh\": [-1]}", NULL), 400);
    ck_assert_int_eq(req("POST", "/v1/sweeps/constant-speed", "{\"vehicle\": \"nope\"}", NULL), 404);
    ck_assert_int_eq(req("POST", "/v1/sweeps/constant-speed", "[1", NULL), 400);
}
END_TEST

/* ---- sensitivity ------------------------------------------------------------- */

START_TEST(test_sensitivity_table6_signs)
{
    long long trip = upload_synth("city", 10, 3);
    char body[256];
    /* validation before anything is queued */
    snprintf(body, sizeof body, "{\"trip\": %lld, \"parameters\": [\"warp_factor\"]}", trip);
    ck_assert_int_eq(req("POST", "/v1/sensitivity", body, NULL), 400);
    snprintf(body, sizeof body, "{\"trip\": %lld, \"delta\": 0}", trip);
    ck_assert_int_eq(req("POST", "/v1/sensitivity", body, NULL), 400);
    snprintf(body, sizeof body, "{\"trip\": %lld, \"delta\": 0.9}", trip);
    ck_assert_int_eq(req("POST", "/v1/sensitivity", body, NULL), 400);
    ck_assert_int_eq(req("POST", "/v1/sensitivity", "{\"trip\": 999}", NULL), 404);
    snprintf(body, sizeof body, "{\"trip\": %lld, \"callback_url\": \"ftp://127.0.0.1/x\"}", trip);
    ck_assert_int_eq(req("POST", "/v1/sensitivity", body, NULL), 400);
    snprintf(body, sizeof body, "{\"trip\": %lld, \"callback_url\": \"file:///etc/passwd\"}", trip);
    ck_assert_int_eq(req("POST", "/v1/sensitivity", body, NULL), 400);

    snprintf(body, sizeof body, "{\"trip\": %lld}", trip);
    cJSON *job = run_job("/v1/sensitivity", body);
    const cJSON *rows = get(get(job, "result"), "rows");
    ck_assert_int_eq(cJSON_GetArraySize(rows), ANALYSIS_N_DEFAULT_PARAMS);
    /* Table 6: +1 means Wh/km rises when the parameter is lowered */
    static const struct {
        const char *name;
        int low_sign;
    } want[] = {{"sprocket_ratio", +1}, {"wheel_radius_m", -1}, {"drag_coefficient", -1},
                {"inverter_map_scale", +1}, {"motor_map_scale", +1}};
    for (size_t i = 0; i < sizeof want / sizeof want[0]; i++) {
        const cJSON *r = row_of(rows, "parameter", want[i].name, (double)trip);
        double lo = num(get(r, "low"), "delta_wh_per_km"), hi = num(get(r, "high"), "delta_wh_per_km");
        ck_assert_msg(lo * want[i].low_sign > 0 && hi * want[i].low_sign < 0,
                      "%s: low %+.3f high %+.3f", want[i].name, lo, hi);
        /* km/kWh moves the other way */
        ck_assert(num(get(r, "low"), "delta_km_per_kwh") * lo < 0);
    }
    /* tornado order */
    double prev = INFINITY;
    const cJSON *r;
    cJSON_ArrayForEach(r, rows)
    {
        double m = fmax(fabs(num(get(r, "low"), "delta_wh_per_km")),
                        fabs(num(get(r, "high"), "delta_wh_per_km")));
        ck_assert(m <= prev + 1e-12);
        prev = m;
    }
    ck_assert_double_eq(num(job, "progress"), 1);
    cJSON_Delete(job);
}
END_TEST

/* ---- scenarios ------------------------------------------------------------- */

START_TEST(test_scenarios_directions_and_gravel)
{
    long long city = upload_synth("city", 15, 5);
    long long hwy = upload_synth("highway", 15, 6);
    char body[512];
    snprintf(body, sizeof body, "{\"trips\": [%lld], \"scenarios\": [\"mud\"]}", city);
    ck_assert_int_eq(req("POST", "/v1/scenarios", body, NULL), 400);
    ck_assert_int_eq(req("POST", "/v1/scenarios", "{\"trips\": [12345]}", NULL), 404);
    ck_assert_int_eq(req("POST", "/v1/scenarios", "{\"trips\": []}", NULL), 400);

    snprintf(body, sizeof body,
             "{\"trips\": [%lld, %lld], \"scenarios\": [\"hilly\", \"passenger\", \"low_drag\", "
             "\"gravel\", {\"name\": \"heavy\", \"overrides\": {\"payload_kg\": 200}}]}",
             city, hwy);
    cJSON *job = run_job("/v1/scenarios", body);
    const cJSON *rows = get(get(job, "result"), "rows");
    ck_assert_int_eq(cJSON_GetArraySize(rows), 10);
    double d[2][5];
    static const char *const names[] = {"hilly", "passenger", "low_drag", "gravel", "heavy"};
    for (int t = 0; t < 2; t++)
        for (int k = 0; k < 5; k++)
            d[t][k] = num(row_of(rows, "scenario", names[k], (double)(t ? hwy : city)),
                          "delta_wh_per_km");
    for (int t = 0; t < 2; t++) {
        ck_assert_msg(d[t][0] > 0, "hilly %+.3f", d[t][0]);
        ck_assert_msg(d[t][1] > 0, "passenger %+.3f", d[t][1]);
        ck_assert_msg(d[t][2] < 0, "low_drag %+.3f", d[t][2]);
        ck_assert_msg(d[t][3] > 0, "gravel %+.3f", d[t][3]);
        ck_assert_msg(d[t][4] > d[t][1], "200 kg above 160 kg");
    }
    /* low_drag matters more on the highway, the passenger more in the city */
    ck_assert_msg(fabs(d[1][2]) > fabs(d[0][2]), "low_drag city %.3f highway %.3f", d[0][2], d[1][2]);
    double pc = num(row_of(rows, "scenario", "passenger", (double)city), "delta_pct");
    double ph = num(row_of(rows, "scenario", "passenger", (double)hwy), "delta_pct");
    ck_assert_msg(pc > ph, "passenger city %.2f %% highway %.2f %%", pc, ph);
    /* gravel: dF = m g dCrr = 238 x 9.81 x 0.02 N = 46.7 N, i.e. 12.97 Wh/km at
     * the wheel; the battery pays that divided by the drive efficiency (< 1,
     * and above 0.5 on these trips): 12.97 <= dWh/km <= 25.9 */
    double wheel = 238.0 * 9.81 * 0.02 / 3.6;
    for (int t = 0; t < 2; t++)
        ck_assert_msg(d[t][3] >= wheel && d[t][3] <= wheel / 0.5, "gravel %+.3f vs %.2f", d[t][3],
                      wheel);
    /* the paper's +15.99 (city) and +17.35 (highway) within 25 % */
    ck_assert_msg(fabs(d[0][3] / 15.99 - 1) <= 0.25, "gravel city %+.3f", d[0][3]);
    ck_assert_msg(fabs(d[1][3] / 17.35 - 1) <= 0.25, "gravel highway %+.3f", d[1][3]);

    /* GET /v1/scenarios/{id} is the job; another kind is 404 there */
    char p[64];
    cJSON *again = NULL;
    snprintf(p, sizeof p, "/v1/scenarios/%.0f", num(job, "id"));
    ck_assert_int_eq(req("GET", p, NULL, &again), 200);
    ck_assert_int_eq(cJSON_GetArraySize(get(get(again, "result"), "rows")), 10);
    cJSON_Delete(again);
    ck_assert_int_eq(req("GET", "/v1/scenarios/1", NULL, NULL), 404); /* job 1: a simulate */
    cJSON_Delete(job);
}
END_TEST

START_TEST(test_hilly_definition)
{
    scenario sc;
    ck_assert_int_eq(analysis_scenario_builtin("hilly", &sc), TW_OK);
    ck_assert_int_eq(sc.hilly, 1);
    ck_assert_double_eq(sc.hill_slope_deg, 5.0);
    ck_assert(sc.hill_section_m > 0);
    /* alternating +5 / -5 degree sections of equal length: net climb zero */
    double climb = 0;
    for (int k = 0; k < 10; k++)
        climb += (k % 2 ? -1 : 1) * sc.hill_section_m * tan(sc.hill_slope_deg * M_PI / 180.0);
    ck_assert_double_eq_tol(climb, 0.0, 1e-9);
    ck_assert_int_eq(analysis_scenario_builtin("gravel", &sc), TW_OK);
    ck_assert_int_eq(analysis_scenario_builtin("passenger", &sc), TW_OK);
    ck_assert_int_eq(analysis_scenario_builtin("low_drag", &sc), TW_OK);
}
END_TEST

/* ---- nightly report ------------------------------------------------------ */

/* Minimal RFC 4180 reader: fields of one record starting at *p (quotes,
 * doubled quotes, CRLF). OUT fields (malloc'd strings), returns the count
 * (0 at the end). */
static int csv_record(const char **p, char **fields, int max)
{
    const char *s = *p;
    int n = 0;
    if (!*s)
        return 0;
    for (;;) {
        char buf[512];
        size_t k = 0;
        if (*s == '"') {
            s++;
            while (*s && !(*s == '"' && s[1] != '"')) {
                if (*s == '"')
                    s++;
                if (k < sizeof buf - 1)
                    buf[k++] = *s;
                s++;
            }
            if (*s == '"')
                s++;
        } else {
            while (*s && *s != ',' && *s != '\r' && *s != '\n')
                if (k < sizeof buf - 1)
                    buf[k++] = *s++;
                else
                    s++;
        }
        buf[k] = '\0';
        if (n < max)
            fields[n++] = strdup(buf);
        if (*s == ',') {
            s++;
            continue;
        }
        if (*s == '\r')
            s++;
        if (*s == '\n')
            s++;
        break;
    }
    *p = s;
    return n;
}

/* Rewrite a synth CSV's relative times as epoch times from t0. */
static void absolute_times(const tw_bytes *in, double t0, tw_bytes *out)
{
    size_t cap = in->len * 2 + 64, len = 0;
    char *o = malloc(cap);
    const char *s = in->data;
    int header = 1;
    ck_assert_ptr_nonnull(o);
    while (*s) {
        const char *e = strchr(s, '\n');
        size_t n = e ? (size_t)(e - s + 1) : strlen(s);
        if (header || *s == '#') {
            memcpy(o + len, s, n);
            len += n;
            header = 0;
        } else {
            char *end;
            double t = strtod(s, &end);
            len += (size_t)snprintf(o + len, cap - len, "%.3f", t0 + t);
            memcpy(o + len, end, n - (size_t)(end - s));
            len += n - (size_t)(end - s);
        }
        s += n;
    }
    o[len] = '\0';
    out->data = o;
    out->len = len;
}

START_TEST(test_nightly_report_csv_matches_json)
{
    /* a day 10 days ago: five ordinary trips on the days before it, then
     * on the day one ordinary trip and one with a large hidden auxiliary load */
    double day0 = floor((double)time(NULL) / 86400.0) * 86400.0 - 10 * 86400.0;
    char date[16], q[128];
    time_t d0 = (time_t)day0;
    struct tm tmv;
    gmtime_r(&d0, &tmv);
    strftime(date, sizeof date, "%Y-%m-%d", &tmv);
    char old_date[16];
    snprintf(old_date, sizeof old_date, "%s", date);
    for (int k = 1; k <= 6; k++) {
        tw_bytes b = {0}, a = {0};
        synth(&b, "city", 5, 20 + k, NULL, NULL);
        absolute_times(&b, day0 - 86400.0 * (k <= 5 ? k : 0) + 3600.0 * 8, &a);
        upload(&a, "");
        tw_bytes_free(&b);
        tw_bytes_free(&a);
    }
    static const char *const hot[] = {"--effect", "aux_power_delta_w=400", NULL};
    tw_bytes b = {0}, a = {0};
    synth(&b, "city", 5, 40, NULL, hot);
    absolute_times(&b, day0 + 3600.0 * 12, &a);
    long long odd = upload(&a, "");
    tw_bytes_free(&b);
    tw_bytes_free(&a);
    /* a scenario job so that the report has its rows */
    char body[128];
    snprintf(body, sizeof body, "{\"trips\": [%lld], \"scenarios\": [\"gravel\"]}", odd);
    cJSON_Delete(run_job("/v1/scenarios", body));

    cJSON *j = NULL;
    snprintf(q, sizeof q, "/v1/reports/nightly?date=%s", date);
    ck_assert_int_eq(req("GET", q, NULL, &j), 200);
    ck_assert_str_eq(get(j, "date")->valuestring, date);
    const cJSON *vs = get(j, "vehicles");
    ck_assert_int_eq(cJSON_GetArraySize(vs), 1);
    const cJSON *v = cJSON_GetArrayItem(vs, 0);
    ck_assert_int_eq((int)num(v, "trip_count"), 2);
    ck_assert_int_eq((int)num(v, "history_trips"), 5);
    const cJSON *outl = get(j, "outliers");
    ck_assert_int_eq(cJSON_GetArraySize(outl), 1);
    ck_assert_int_eq((long long)num(cJSON_GetArrayItem(outl, 0), "trip"), odd);
    /* the latest scenarios finished by the end of that day: none (it ran today) */
    ck_assert(cJSON_IsNull(get(j, "scenarios")));

    /* the CSV, read with an RFC 4180 reader, says the same */
    char url[512];
    tw_http_resp r;
    snprintf(url, sizeof url, "%s%s", dmn.url, q);
    ck_assert_int_eq(tw_http("GET", url, NULL, NULL, 0, "text/csv", 0, &r), 200);
    ck_assert(strstr(r.content_type, "text/csv") != NULL);
    const char *p = r.body.data;
    char *hdr[32], *f[32];
    int nh = csv_record(&p, hdr, 32), trips = 0, vehicles = 0, scen = 0, nf;
    ck_assert_int_eq(nh, 17);
    ck_assert_str_eq(hdr[0], "record");
    while ((nf = csv_record(&p, f, 32)) > 0) {
        ck_assert_int_eq(nf, nh);
        if (strcmp(f[0], "trip") == 0) {
            trips++;
            long long id = strtoll(f[3], NULL, 10);
            const cJSON *t = NULL, *it;
            cJSON_ArrayForEach(it, get(v, "trips")) if ((long long)num(it, "trip") == id) t = it;
            ck_assert_ptr_nonnull(t);
            const cJSON *w = get(t, "wh_per_km");
            ck_assert_double_eq_tol(strtod(f[6], NULL), num(w, "simulated"), 1e-6);
            ck_assert_double_eq_tol(strtod(f[7], NULL), num(w, "measured"), 1e-6);
            ck_assert_double_eq_tol(strtod(f[8], NULL), num(w, "error_pct"), 1e-6);
            ck_assert_int_eq(f[10][0] != '\0' || f[9][0] != '\0', 1);
            ck_assert_int_eq(f[11][0] != '\0', id == odd);
        } else if (strcmp(f[0], "vehicle") == 0) {
            vehicles++;
            ck_assert_double_eq_tol(strtod(f[6], NULL), num(get(v, "wh_per_km"), "simulated"), 1e-6);
            ck_assert_double_eq_tol(strtod(f[5], NULL), num(v, "distance_km"), 1e-6);
        } else {
            ck_assert_str_eq(f[0], "scenario");
            ck_assert_str_eq(f[12], "gravel");
            scen++;
        }
        for (int i = 0; i < nf; i++)
            free(f[i]);
    }
    for (int i = 0; i < nh; i++)
        free(hdr[i]);
    ck_assert_int_eq(trips, 2);
    ck_assert_int_eq(vehicles, 1);
    ck_assert_int_eq(scen, 0);
    tw_http_resp_free(&r);
    cJSON_Delete(j);
    /* today's report has no trips but the scenario job of today */
    time_t now = time(NULL);
    gmtime_r(&now, &tmv);
    strftime(date, sizeof date, "%Y-%m-%d", &tmv);
    snprintf(q, sizeof q, "/v1/reports/nightly?date=%s", date);
    ck_assert_int_eq(req("GET", q, NULL, &j), 200);
    ck_assert_int_eq(cJSON_GetArraySize(get(j, "vehicles")), 0);
    ck_assert_int_eq(cJSON_GetArraySize(get(get(j, "scenarios"), "rows")), 1);
    cJSON_Delete(j);
    snprintf(url, sizeof url, "%s%s&format=csv", dmn.url, q);
    ck_assert_int_eq(tw_http("GET", url, NULL, NULL, 0, NULL, 0, &r), 200);
    p = r.body.data;
    nh = csv_record(&p, hdr, 32);
    scen = 0;
    while ((nf = csv_record(&p, f, 32)) > 0) {
        ck_assert_int_eq(nf, nh);
        scen += strcmp(f[0], "scenario") == 0 && strcmp(f[12], "gravel") == 0;
        for (int i = 0; i < nf; i++)
            free(f[i]);
    }
    for (int i = 0; i < nh; i++)
        free(hdr[i]);
    ck_assert_int_eq(scen, 1);
    tw_http_resp_free(&r);
    ck_assert_int_eq(req("GET", "/v1/reports/nightly?date=2026-13-01", NULL, NULL), 400);

    /* the fleet summary by day sees the same day */
    snprintf(q, sizeof q, "/v1/fleet/summary?group_by=day&since=%.0f&until=%.0f", day0,
             day0 + 86400);
    ck_assert_int_eq(req("GET", q, NULL, &j), 200);
    ck_assert_int_eq(cJSON_GetArraySize(get(j, "groups")), 1);
    ck_assert_str_eq(get(cJSON_GetArrayItem(get(j, "groups"), 0), "day")->valuestring, old_date);
    cJSON_Delete(j);
}
END_TEST

/* ---- webhooks ---------------------------------------------------------------- */

typedef struct receiver {
    int fd;
    unsigned port;
    int hits;            /* requests received */
    int fail_first;      /* answer 500 to this many */
    char sig[128];       /* X-Tripwatt-Signature of the last request */
    char *body;          /* last body (malloc'd) */
    pthread_t thread;
} receiver;

static void *receiver_main(void *arg)
{
    receiver *rv = arg;
    while (rv->hits < 2) {
        int c = accept(rv->fd, NULL, NULL);
        if (c < 0)
            break;
        char buf[1 << 16];
        size_t len = 0;
        long clen = -1;
        char *hend = NULL;
        for (;;) {
            ssize_t k = read(c, buf + len, sizeof buf - 1 - len);
            if (k <= 0)
                break;
            len += (size_t)k;
            buf[len] = '\0';
            if (!hend && (hend = strstr(buf, "\r\n\r\n"))) {
                char *cl = strstr(buf, "\r\nContent-Length:");
                clen = cl ? strtol(cl + 17, NULL, 10) : 0;
                char *sg = strstr(buf, "\r\nX-Tripwatt-Signature:");
                if (sg) {
                    sg += 23;
                    while (*sg == ' ')
                        sg++;
                    size_t n = strcspn(sg, "\r\n");
                    snprintf(rv->sig, sizeof rv->sig, "%.*s", (int)n, sg);
                }
            }
            if (hend && (long)(len - (size_t)(hend + 4 - buf)) >= clen)
                break;
        }
        free(rv->body);
        rv->body = hend ? strndup(hend + 4, (size_t)clen) : NULL;
        rv->hits++;
        const char *ans = rv->hits <= rv->fail_first
                              ? "HTTP/1.1 500 Internal Server Error\r\nContent-Length: 0\r\n"
                                "Connection: close\r\n\r\n"
                              : "HTTP/1.1 200 OK\r\nContent-Length: 0\r\nConnection: close\r\n\r\n";
        ck_assert(write(c, ans, strlen(ans)) > 0);
        close(c);
    }
    return NULL;
}

START_TEST(test_webhook_signed_and_retried)
{
    receiver rv = {.fail_first = 1};
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    socklen_t al = sizeof a;
    rv.fd = socket(AF_INET, SOCK_STREAM, 0);
    ck_assert(rv.fd >= 0);
    ck_assert_int_eq(bind(rv.fd, (struct sockaddr *)&a, sizeof a), 0);
    ck_assert_int_eq(listen(rv.fd, 4), 0);
    ck_assert_int_eq(getsockname(rv.fd, (struct sockaddr *)&a, &al), 0);
    rv.port = ntohs(a.sin_port);
    ck_assert_int_eq(pthread_create(&rv.thread, NULL, receiver_main, &rv), 0);

    long long trip = upload_synth("city", 3, 9);
    char body[256];
    snprintf(body, sizeof body,
             "{\"trip\": %lld, \"parameters\": [\"drag_coefficient\"], "
             "\"callback_url\": \"http://127.0.0.1:%u/hook\"}",
             trip, rv.port);
    cJSON *job = run_job("/v1/sensitivity", body);
    double t0 = tw_now_s();
    while (rv.hits < 2 && tw_now_s() - t0 < 10) {
        struct timespec ts = {0, 50 * 1000 * 1000};
        nanosleep(&ts, NULL);
    }
    ck_assert_int_eq(rv.hits, 2); /* 500 first, then the retry 1 s later */
    ck_assert_ptr_nonnull(rv.body);
    char want[80];
    ck_assert_int_eq(srv_webhook_sign(SECRET, rv.body, strlen(rv.body), want, sizeof want), 0);
    ck_assert_str_eq(rv.sig, want);
    cJSON *got = cJSON_Parse(rv.body);
    ck_assert_ptr_nonnull(got);
    ck_assert_double_eq(num(got, "id"), num(job, "id"));
    ck_assert_str_eq(get(got, "status")->valuestring, "succeeded");
    ck_assert_int_eq(cJSON_GetArraySize(get(get(got, "result"), "rows")), 1);
    cJSON_Delete(got);
    cJSON_Delete(job);
    pthread_join(rv.thread, NULL);
    close(rv.fd);
    free(rv.body);
}
END_TEST

/* ---- model doctor ---------------------------------------------------------- */

static double trip_rmse(long long id)
{
    char p[64];
    cJSON *j = NULL;
    snprintf(p, sizeof p, "/v1/trips/%lld", id);
    ck_assert_int_eq(req("GET", p, NULL, &j), 200);
    double v = num(get(get(j, "metrics"), "power"), "rmse_w");
    cJSON_Delete(j);
    return v;
}

START_TEST(test_diagnose_names_hidden_inertia_and_apply)
{
    static const struct {
        const char *kind, *payload;
        int seed;
    } trips[] = {{"city", "70", 101}, {"highway", "110", 102}, {"city", "120", 103},
                 {"highway", "80", 104}, {"city", "95", 105}, {"highway", "100", 106}};
    static const char *const hide[] = {"--effect", "inertial_mass_kg=20", "--noise-a", "2", NULL};
    long long id[6];
    for (int i = 0; i < 6; i++) {
        tw_bytes b = {0};
        char q[64];
        synth(&b, trips[i].kind, 12, trips[i].seed, trips[i].payload, hide);
        snprintf(q, sizeof q, "?payload_kg=%s", trips[i].payload);
        id[i] = upload(&b, q);
        tw_bytes_free(&b);
    }
    char body[256];
    snprintf(body, sizeof body,
             "{\"vehicle\": \"roam-air\", \"trips\": [%lld, %lld, %lld, %lld], \"holdout\": [%lld, "
             "%lld]}",
             id[0], id[1], id[2], id[3], id[4], id[5]);
    /* validation: a trip both fitted and held out */
    char bad[128];
    snprintf(bad, sizeof bad, "{\"trips\": [%lld], \"holdout\": [%lld]}", id[0], id[0]);
    ck_assert_int_eq(req("POST", "/v1/diagnose", bad, NULL), 400);
    ck_assert_int_eq(req("POST", "/v1/diagnose", "{\"trips\": [777]}", NULL), 404);

    cJSON *job = run_job("/v1/diagnose", body);
    const cJSON *rep = get(job, "result");
    const cJSON *named = get(rep, "named");
    ck_assert_msg(cJSON_GetArraySize(named) >= 1 &&
                      strcmp(cJSON_GetArrayItem(named, 0)->valuestring, "rotational_inertia") == 0,
                  "named %s", cJSON_PrintUnformatted(named));
    double before = trip_rmse(id[4]);

    /* apply: a new profile version with the effect */
    char p[64];
    cJSON *prof = NULL;
    snprintf(p, sizeof p, "/v1/diagnose/%.0f/apply", num(job, "id"));
    ck_assert_int_eq(req("POST", p, NULL, &prof), 201);
    ck_assert_int_eq((int)num(prof, "version"), 2);
    double m = num(get(prof, "effects"), "inertial_mass_kg");
    ck_assert_msg(fabs(m / 20.0 - 1) <= 0.15, "inertial_mass_kg %.2f", m);
    cJSON_Delete(prof);
    /* a job of another kind cannot be applied */
    ck_assert_int_eq(req("POST", "/v1/diagnose/1/apply", NULL, NULL), 409);

    /* re-simulate a held-out trip: the gap shrinks */
    cJSON *sj = NULL;
    snprintf(p, sizeof p, "/v1/trips/%lld/simulate", id[4]);
    ck_assert_int_eq(req("POST", p, NULL, &sj), 202);
    ck_assert_int_eq(tw_wait_job(dmn.url, (long long)num(get(sj, "job"), "id"), 30), 1);
    cJSON_Delete(sj);
    double after = trip_rmse(id[4]);
    ck_assert_msg(after < before, "RMSE %.1f W -> %.1f W", before, after);
    fprintf(stderr, "diagnose: inertial_mass_kg %.2f, held-out RMSE %.1f -> %.1f W\n", m, before,
            after);
    cJSON_Delete(job);
}
END_TEST

/* ---- drive map ---------------------------------------------------------------- */

START_TEST(test_drive_map_estimate_and_apply)
{
    long long a = upload_synth("city", 10, 61), b = upload_synth("highway", 10, 62);
    long long c = upload_synth("city", 5, 63);
    char body[256];
    snprintf(body, sizeof body,
             "{\"vehicle\": \"roam-air\", \"trips\": [%lld, %lld], \"holdout\": [%lld], "
             "\"torque_step_nm\": 5, \"speed_step_rpm\": 250}",
             a, b, c);
    ck_assert_int_eq(req("POST", "/v1/drive-maps/estimate",
                         "{\"trips\": [1], \"torque_step_nm\": -5}", NULL),
                     400);
    cJSON *job = run_job("/v1/drive-maps/estimate", body);
    const cJSON *res = get(job, "result");
    ck_assert(cJSON_IsArray(get(get(res, "map"), "efficiency")));
    ck_assert(cJSON_IsObject(get(res, "comparison")));
    ck_assert(cJSON_IsObject(get(res, "validation")));
    char p[64];
    cJSON *prof = NULL;
    snprintf(p, sizeof p, "/v1/drive-maps/%.0f/apply", num(job, "id"));
    ck_assert_int_eq(req("POST", p, NULL, &prof), 201);
    ck_assert_int_eq((int)num(prof, "version"), 2);
    ck_assert(cJSON_IsObject(get(prof, "drive_map")));
    cJSON_Delete(prof);
    cJSON_Delete(job);
}
END_TEST

static Suite *analyses_suite(void)
{
    Suite *s = suite_create("analyses");
    TCase *tc = tcase_create("daemon");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, test_sweep_operating_points);
    tcase_add_test(tc, test_sensitivity_table6_signs);
    tcase_add_test(tc, test_scenarios_directions_and_gravel);
    tcase_add_test(tc, test_nightly_report_csv_matches_json);
    tcase_add_test(tc, test_webhook_signed_and_retried);
    tcase_add_test(tc, test_diagnose_names_hidden_inertia_and_apply);
    tcase_add_test(tc, test_drive_map_estimate_and_apply);
    suite_add_tcase(s, tc);
    TCase *tu = tcase_create("definitions");
    tcase_add_test(tu, test_hilly_definition);
    suite_add_tcase(s, tu);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(analyses_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
