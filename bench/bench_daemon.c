/*
 * bench_daemon.c - benchmarks of tripwattd (make bench), loopback only:
 *   ingest: rows/s of a 7200-row CSV posted over HTTP until stored (201),
 *           next to sqlite3's own .import of the same rows (the floor);
 *   reads:  requests/s of GET /v1/trips/{id} under wrk (32 connections,
 *           3 s) next to GET /healthz of the same daemon, and p99 latency;
 *   memory: peak RSS of the daemon after the ingest runs.
 * Prints lines "bench NAME VALUE UNIT".
 */
#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "tw_daemon.h"

#define BENCH_INGEST_RUNS 5
#define BENCH_WRK_SECONDS "3s"

static void bench_line(const char *name, double value, const char *unit)
{
    printf("bench %s %.6g %s\n", name, value, unit);
    fflush(stdout);
}

/* Rows of a CSV (lines that are neither comments nor the header). */
static size_t bench_rows(const tw_bytes *b)
{
    size_t rows = 0, lines = 0;
    const char *p = b->data;
    while (p && *p) {
        const char *nl = strchr(p, '\n');
        if (*p != '#')
            lines++;
        p = nl ? nl + 1 : NULL;
    }
    rows = lines ? lines - 1 : 0;
    return rows;
}

/* Best time of BENCH_INGEST_RUNS sqlite3 .import runs of csv_path (no
 * comment lines) into a fresh WAL + synchronous=FULL database. */
static double bench_sqlite_import_s(const char *dir, const char *csv_path)
{
    double best = -1;
    for (int r = 0; r < BENCH_INGEST_RUNS; r++) {
        char db[600], script[600], cmd[2048];
        snprintf(db, sizeof db, "%s/import%d.db", dir, r);
        snprintf(script, sizeof script, "%s/import.sql", dir);
        FILE *f = fopen(script, "w");
        if (!f)
            return -1;
        fprintf(f, "PRAGMA journal_mode=WAL;\nPRAGMA synchronous=FULL;\n.mode csv\n.import %s samples\n",
                csv_path);
        fclose(f);
        snprintf(cmd, sizeof cmd, "sqlite3 %s < %s > /dev/null", db, script);
        double t0 = tw_now_s();
        if (system(cmd) != 0)
            return -1;
        double t = tw_now_s() - t0;
        if (best < 0 || t < best)
            best = t;
    }
    return best;
}

/* Run wrk on url; OUT requests/s and p99 in ms. 0 on success. */
static int bench_wrk(const char *url, double *rps, double *p99_ms)
{
    char cmd[512], line[512];
    snprintf(cmd, sizeof cmd, "wrk -t2 -c32 -d%s --latency %s 2>&1", BENCH_WRK_SECONDS, url);
    FILE *p = popen(cmd, "r");
    *rps = -1;
    *p99_ms = -1;
    if (!p)
        return -1;
    while (fgets(line, sizeof line, p)) {
        char unit[8];
        double v;
        if (sscanf(line, " Requests/sec: %lf", &v) == 1)
            *rps = v;
        else if (sscanf(line, " 99%% %lf%7s", &v, unit) == 2)
            *p99_ms = strcmp(unit, "us") == 0 ? v / 1000 : strcmp(unit, "s") == 0 ? v * 1000 : v;
    }
    int rc = pclose(p);
    return rc == 0 && *rps > 0 ? 0 : -1;
}

int main(void)
{
    char dir[256], db[512], log[512], csv_path[600], url[256];
    tw_bytes csv = {0};
    tw_daemon d;
    static const char *const args[] = {"--log-level", "info", "--workers", "2", NULL};
    if (tw_tmpdir(dir, sizeof dir) != 0 || tw_synth("city", 120, 1, &csv) != 0) {
        fprintf(stderr, "bench_daemon: cannot make the test trip (is bin/tripwatt built?)\n");
        return 1;
    }
    size_t rows = bench_rows(&csv);
    snprintf(db, sizeof db, "%s/bench.db", dir);
    snprintf(log, sizeof log, "/dev/null");
    if (tw_daemon_start(&d, db, log, args, NULL) != 0) {
        fprintf(stderr, "bench_daemon: tripwattd did not start\n");
        return 1;
    }

    /* ingest: distinct bytes each run (a comment line), or it is a duplicate */
    double best = -1;
    long long first_trip = 0, last_job = 0;
    snprintf(url, sizeof url, "%s/v1/trips?payload_kg=85", d.url);
    for (int r = 0; r < BENCH_INGEST_RUNS; r++) {
        tw_bytes body = {0};
        char head[64];
        int n = snprintf(head, sizeof head, "# bench run %d\n", r);
        body.data = malloc(csv.len + (size_t)n + 1);
        memcpy(body.data, head, (size_t)n);
        memcpy(body.data + n, csv.data, csv.len + 1);
        body.len = csv.len + (size_t)n;
        tw_http_resp resp;
        double t0 = tw_now_s();
        long st = tw_http("POST", url, "text/csv", body.data, body.len, NULL, 0, &resp);
        double t = tw_now_s() - t0;
        if (st != 201) {
            fprintf(stderr, "bench_daemon: upload answered %ld: %s\n", st, resp.body.data);
            tw_daemon_kill(&d);
            return 1;
        }
        cJSON *j = cJSON_ParseWithLength(resp.body.data, resp.body.len);
        if (!first_trip)
            first_trip = (long long)cJSON_GetObjectItemCaseSensitive(j, "id")->valuedouble;
        last_job = (long long)cJSON_GetObjectItemCaseSensitive(
                       cJSON_GetObjectItemCaseSensitive(j, "job"), "id")->valuedouble;
        cJSON_Delete(j);
        tw_http_resp_free(&resp);
        tw_bytes_free(&body);
        if (best < 0 || t < best)
            best = t;
    }
    long rss_kib = tw_daemon_peak_rss_kib(&d);

    /* the floor: sqlite3 .import of the same rows (no comment lines) */
    snprintf(csv_path, sizeof csv_path, "%s/trip.csv", dir);
    FILE *f = fopen(csv_path, "w");
    for (const char *p = csv.data; f && p && *p;) {
        const char *nl = strchr(p, '\n');
        size_t n = nl ? (size_t)(nl - p + 1) : strlen(p);
        if (*p != '#')
            fwrite(p, 1, n, f);
        p += n;
    }
    if (f)
        fclose(f);
    double floor_s = bench_sqlite_import_s(dir, csv_path);

    bench_line("daemon_ingest_rows_per_s", (double)rows / best, "rows/s");
    if (floor_s > 0) {
        bench_line("sqlite3_import_rows_per_s", (double)rows / floor_s, "rows/s");
        bench_line("daemon_ingest_vs_sqlite3_import", floor_s / best, "ratio");
    } else {
        fprintf(stderr, "bench_daemon: sqlite3 .import failed (is sqlite3 installed?)\n");
    }
    bench_line("daemon_ingest_peak_rss", rss_kib > 0 ? (double)rss_kib / 1024.0 : -1, "MiB");

    /* reads: wait for the simulations, then wrk */
    if (tw_wait_job(d.url, last_job, 120) != 1)
        fprintf(stderr, "bench_daemon: the last simulation did not succeed\n");
    double rps_trip, p99_trip, rps_h, p99_h;
    char trip_url[256], health_url[256];
    snprintf(trip_url, sizeof trip_url, "%s/v1/trips/%lld", d.url, first_trip);
    snprintf(health_url, sizeof health_url, "%s/healthz", d.url);
    if (bench_wrk(health_url, &rps_h, &p99_h) == 0 && bench_wrk(trip_url, &rps_trip, &p99_trip) == 0) {
        bench_line("daemon_get_trip_req_per_s", rps_trip, "req/s");
        bench_line("daemon_healthz_req_per_s", rps_h, "req/s");
        bench_line("daemon_get_trip_vs_healthz", rps_trip / rps_h, "ratio");
        bench_line("daemon_get_trip_p99", p99_trip, "ms");
        bench_line("daemon_healthz_p99", p99_h, "ms");
    } else {
        fprintf(stderr, "bench_daemon: wrk failed or is missing: read benchmarks skipped\n");
    }
    int rc = tw_daemon_stop(&d, 15);
    tw_rmdir(dir);
    tw_bytes_free(&csv);
    return rc == 0 ? 0 : 1;
}
