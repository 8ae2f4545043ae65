/*
 * client.c - tripwatt's client commands for the daemon, over libcurl:
 *   upload FILE|- [--vehicle ID] [--payload-kg KG] [--label TEXT]
 *   trips [--vehicle ID] [--since T] [--until T] [--limit N] [--cursor C]
 *   trip ID
 *   series ID [--csv] [--step S]
 *   job ID [--wait]
 *   fleet [--group-by vehicle|day] [--since T] [--until T]
 *   sensitivity TRIP_ID [--params a,b] [--delta d] [--wait|--no-wait] [--json]
 *   scenarios TRIP_ID... [--scenarios hilly,passenger,low_drag,gravel] [--json]
 *   diagnose [--vehicle ID] TRIP_ID... [--holdout TRIP_ID...] [--json] [--apply]
 *   sweep [--speeds 10,20,...] [--vehicle ID] [--payload-kg KG] [--json]
 *   report [--date YYYY-MM-DD] [--csv]
 * (job commands wait for the result and print it; --no-wait prints the job)
 * Every command takes --server URL (default $TRIPWATT_SERVER, else
 * http://127.0.0.1:8080) and prints the daemon's answer on stdout.
 * Exit status: 0 ok, 2 bad input (usage, or the daemon answered 4xx), 1 other.
 */
#include "client.h"

#include "doctor.h"

#include <cjson/cJSON.h>
#include <curl/curl.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define CLIENT_OK 0
#define CLIENT_FAIL 1
#define CLIENT_BAD_INPUT 2
#define CLIENT_MAX_FILE (64L * 1024 * 1024) /* bytes of one upload (the daemon's cap) */
#define CLIENT_DEFAULT_SERVER "http://127.0.0.1:8080"
#define CLIENT_WAIT_S 600 /* s, job --wait gives up after this */

/* A growable byte buffer (owned; free data). */
typedef struct client_buf {
    char *data;
    size_t len;
} client_buf;

static int client_buf_add(client_buf *b, const void *p, size_t n)
{
    char *q = realloc(b->data, b->len + n + 1);
    if (!q)
        return -1;
    memcpy(q + b->len, p, n);
    b->data = q;
    b->len += n;
    b->data[b->len] = '\0';
    return 0;
}

static size_t client_write(char *p, size_t size, size_t n, void *ctx)
{
    return client_buf_add(ctx, p, size * n) == 0 ? size * n : 0;
}

/* One "--name value" option of a parser: where its value goes in the
 * parser's args struct (client_args or client_an_args). */
typedef struct client_opt {
    const char *name;
    size_t off;
} client_opt;

/* When argv[*i] is one of opts[0..n), point that member of args at the next
 * argument (borrowed from argv) and step *i past it. 1 when taken, 0 when
 * argv[*i] is none of them, -1 (the reason on stderr) when its value is
 * missing. */
static int client_take_option(int argc, char **argv, int *i, const client_opt *opts, size_t n,
                              void *args)
{
    const char *s = argv[*i];
    for (size_t k = 0; k < n; k++) {
        if (strcmp(s, opts[k].name) != 0)
            continue;
        if (*i + 1 >= argc) {
            fprintf(stderr, "tripwatt %s: %s needs a value\n", argv[0], s);
            return -1;
        }
        *(const char **)((char *)args + opts[k].off) = argv[++*i];
        return 1;
    }
    return 0;
}

/* The daemon's URL: given (--server), else $TRIPWATT_SERVER, else the
 * default; an empty one counts as none. Borrowed. */
static const char *client_server(const char *given)
{
    if (!given)
        given = getenv("TRIPWATT_SERVER");
    if (!given || !*given)
        given = CLIENT_DEFAULT_SERVER;
    return given;
}

/* Parsed options of one command: positional args and --name value pairs. */
typedef struct client_args {
    const char *pos[4];
    int npos;
    const char *server;
    const char *vehicle, *payload_kg, *label, *since, *until, *limit, *cursor, *step, *group_by;
    int csv, wait;
} client_args;

/* Fill *a from argv[1..]; 0 on success, else prints why and returns -1. */
static int client_parse(int argc, char **argv, client_args *a)
{
    static const client_opt opts[] = {
        {"--server", offsetof(client_args, server)},
        {"--vehicle", offsetof(client_args, vehicle)},
        {"--payload-kg", offsetof(client_args, payload_kg)},
        {"--label", offsetof(client_args, label)},
        {"--since", offsetof(client_args, since)},
        {"--until", offsetof(client_args, until)},
        {"--limit", offsetof(client_args, limit)},
        {"--cursor", offsetof(client_args, cursor)},
        {"--step", offsetof(client_args, step)},
        {"--group-by", offsetof(client_args, group_by)},
    };
    memset(a, 0, sizeof *a);
    for (int i = 1; i < argc; i++) {
        const char *s = argv[i];
        if (strcmp(s, "--csv") == 0) {
            a->csv = 1;
            continue;
        }
        if (strcmp(s, "--wait") == 0) {
            a->wait = 1;
            continue;
        }
        int taken = client_take_option(argc, argv, &i, opts, sizeof opts / sizeof opts[0], a);
        if (taken < 0)
            return -1;
        if (taken)
            continue;
        if (s[0] == '-' && s[1] == '-') {
            fprintf(stderr, "tripwatt %s: unknown option %s\n", argv[0], s);
            return -1;
        }
        if (a->npos >= 4) {
            fprintf(stderr, "tripwatt %s: unexpected argument %s\n", argv[0], s);
            return -1;
        }
        a->pos[a->npos++] = s;
    }
    a->server = client_server(a->server);
    return 0;
}

/* Append "&name=escaped(value)" (or "?" first) when value is set. */
static int client_query(CURL *c, client_buf *url, const char *name, const char *value)
{
    if (!value)
        return 0;
    char *esc = curl_easy_escape(c, value, 0);
    if (!esc)
        return -1;
    int rc = client_buf_add(url, strchr(url->data, '?') ? "&" : "?", 1) ||
             client_buf_add(url, name, strlen(name)) || client_buf_add(url, "=", 1) ||
             client_buf_add(url, esc, strlen(esc));
    curl_free(esc);
    return rc ? -1 : 0;
}

/* One exchange. OUT *status (0 when the transfer failed) and *body. */
static int client_http(CURL *c, const char *method, const char *url, const char *ctype,
                       const char *accept, const void *body, size_t len, long *status,
                       client_buf *out)
{
    struct curl_slist *h = NULL;
    char line[160];
    CURLcode rc;
    *status = 0;
    curl_easy_reset(c);
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, client_write);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, out);
    curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT, 10L);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, 300L);
    h = curl_slist_append(h, "Expect:");
    if (ctype) {
        snprintf(line, sizeof line, "Content-Type: %s", ctype);
        h = curl_slist_append(h, line);
    }
    if (accept) {
        snprintf(line, sizeof line, "Accept: %s", accept);
        h = curl_slist_append(h, line);
    }
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, h);
    if (body) {
        curl_easy_setopt(c, CURLOPT_POSTFIELDS, body);
        curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)len);
    }
    rc = curl_easy_perform(c);
    curl_slist_free_all(h);
    if (rc != CURLE_OK) {
        fprintf(stderr, "tripwatt: %s: %s\n", url, curl_easy_strerror(rc));
        return -1;
    }
    curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, status);
    return 0;
}

/* Print the daemon's error shape on stderr, prefixed by where (a file for
 * uploads: "FILE:LINE: message"). Returns the exit status for it. */
static int client_report(const char *where, long status, const client_buf *body)
{
    cJSON *j = body->data ? cJSON_ParseWithLength(body->data, body->len) : NULL;
    const cJSON *e = cJSON_GetObjectItemCaseSensitive(j, "error");
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(e, "message");
    const cJSON *c = cJSON_GetObjectItemCaseSensitive(e, "code");
    const cJSON *l = cJSON_GetObjectItemCaseSensitive(cJSON_GetObjectItemCaseSensitive(e, "details"), "line");
    if (cJSON_IsNumber(l))
        fprintf(stderr, "%s:%.0f: %s (%s, HTTP %ld)\n", where, l->valuedouble,
                cJSON_IsString(m) ? m->valuestring : "error",
                cJSON_IsString(c) ? c->valuestring : "?", status);
    else
        fprintf(stderr, "%s: %s (%s, HTTP %ld)\n", where,
                cJSON_IsString(m) ? m->valuestring : (body->data ? body->data : "error"),
                cJSON_IsString(c) ? c->valuestring : "?", status);
    cJSON_Delete(j);
    return status >= 400 && status < 500 ? CLIENT_BAD_INPUT : CLIENT_FAIL;
}

/* Print body, ending with a newline. */
static void client_print(const client_buf *b)
{
    if (!b->len)
        return;
    fwrite(b->data, 1, b->len, stdout);
    if (b->data[b->len - 1] != '\n')
        fputc('\n', stdout);
}

/* Read FILE or "-" (stdin), at most CLIENT_MAX_FILE bytes. 0 on success. */
static int client_read_file(const char *path, client_buf *out)
{
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    char chunk[65536];
    size_t n;
    if (!f) {
        fprintf(stderr, "tripwatt upload: cannot open %s\n", path);
        return -1;
    }
    while ((n = fread(chunk, 1, sizeof chunk, f)) > 0) {
        if (out->len + n > (size_t)CLIENT_MAX_FILE || client_buf_add(out, chunk, n) != 0) {
            fprintf(stderr, "tripwatt upload: %s is larger than 64 MiB\n", path);
            if (f != stdin)
                fclose(f);
            return -1;
        }
    }
    if (f != stdin)
        fclose(f);
    if (!out->data)
        client_buf_add(out, "", 0);
    return 0;
}

/* The content type of an upload from its name or its first byte. */
static const char *client_upload_type(const char *path, const client_buf *b)
{
    size_t n = strlen(path);
    if (n > 5 && strcmp(path + n - 5, ".json") == 0)
        return "application/json";
    for (size_t i = 0; i < b->len; i++) {
        if (b->data[i] == ' ' || b->data[i] == '\n' || b->data[i] == '\r' || b->data[i] == '\t')
            continue;
        return b->data[i] == '{' ? "application/json" : "text/csv";
    }
    return "text/csv";
}

/* GET base+path with query already in url; print; map the status. */
static int client_get_print(CURL *c, const char *url, const char *accept, const char *what)
{
    client_buf body = {0};
    long status;
    int rc = CLIENT_FAIL;
    if (client_http(c, "GET", url, NULL, accept, NULL, 0, &status, &body) == 0) {
        if (status == 200) {
            client_print(&body);
            rc = CLIENT_OK;
        } else {
            rc = client_report(what, status, &body);
        }
    }
    free(body.data);
    return rc;
}

/* Start url as "SERVER/path" (without a trailing slash on SERVER). */
static int client_url(client_buf *url, const char *server, const char *path)
{
    size_t n = strlen(server);
    while (n && server[n - 1] == '/')
        n--;
    return client_buf_add(url, server, n) || client_buf_add(url, path, strlen(path)) ? -1 : 0;
}

static int client_upload(CURL *c, const client_args *a)
{
    client_buf file = {0}, url = {0}, body = {0};
    long status;
    int rc = CLIENT_FAIL;
    if (a->npos != 1) {
        fprintf(stderr, "usage: tripwatt upload FILE|- [--vehicle ID] [--payload-kg KG] [--label TEXT] [--server URL]\n");
        return CLIENT_BAD_INPUT;
    }
    if (client_read_file(a->pos[0], &file) != 0)
        return CLIENT_BAD_INPUT;
    if (client_url(&url, a->server, "/v1/trips") != 0 ||
        client_query(c, &url, "vehicle", a->vehicle) != 0 ||
        client_query(c, &url, "payload_kg", a->payload_kg) != 0 ||
        client_query(c, &url, "label", a->label) != 0)
        goto out_free;
    if (client_http(c, "POST", url.data, client_upload_type(a->pos[0], &file), NULL, file.data,
                    file.len, &status, &body) != 0)
        goto out_free;
    if (status == 201 || status == 200) {
        client_print(&body);
        rc = CLIENT_OK;
    } else {
        rc = client_report(a->pos[0], status, &body);
    }
out_free:
    free(file.data);
    free(url.data);
    free(body.data);
    return rc;
}

/* A path id: digits only (trip and job ids). */
static int client_id_ok(const char *s)
{
    if (!s || !*s)
        return 0;
    for (; *s; s++)
        if (*s < '0' || *s > '9')
            return 0;
    return 1;
}

static int client_job_wait(CURL *c, const char *url)
{
    time_t t0 = time(NULL);
    for (;;) {
        client_buf body = {0};
        long status;
        if (client_http(c, "GET", url, NULL, NULL, NULL, 0, &status, &body) != 0) {
            free(body.data);
            return CLIENT_FAIL;
        }
        if (status != 200) {
            int rc = client_report("job", status, &body);
            free(body.data);
            return rc;
        }
        cJSON *j = cJSON_ParseWithLength(body.data, body.len);
        const cJSON *st = cJSON_GetObjectItemCaseSensitive(j, "status");
        int done = cJSON_IsString(st) && (strcmp(st->valuestring, "succeeded") == 0 ||
                                          strcmp(st->valuestring, "failed") == 0);
        int ok = done && strcmp(st->valuestring, "succeeded") == 0;
        cJSON_Delete(j);
        if (done || time(NULL) - t0 > CLIENT_WAIT_S) {
            client_print(&body);
            free(body.data);
            if (!done)
                fprintf(stderr, "tripwatt job: still not finished after %d s\n", CLIENT_WAIT_S);
            return ok ? CLIENT_OK : CLIENT_FAIL;
        }
        free(body.data);
        struct timespec ts = {0, 200 * 1000 * 1000};
        nanosleep(&ts, NULL);
    }
}

/* ---- analyses against the daemon (issues 4, 5) --------------------------- */

/* Options of the analysis commands. */
typedef struct client_an_args {
    const char *pos[64];
    int npos;
    const char *holdout[64];
    int nholdout;
    const char *server, *params, *delta, *scenarios, *speeds, *vehicle, *payload_kg, *date,
        *callback_url, *torque_step, *speed_step;
    int json, csv, no_wait, apply;
} client_an_args;

static int client_an_parse(int argc, char **argv, client_an_args *a)
{
    static const client_opt opts[] = {
        {"--server", offsetof(client_an_args, server)},
        {"--params", offsetof(client_an_args, params)},
        {"--delta", offsetof(client_an_args, delta)},
        {"--scenarios", offsetof(client_an_args, scenarios)},
        {"--speeds", offsetof(client_an_args, speeds)},
        {"--vehicle", offsetof(client_an_args, vehicle)},
        {"--payload-kg", offsetof(client_an_args, payload_kg)},
        {"--date", offsetof(client_an_args, date)},
        {"--callback-url", offsetof(client_an_args, callback_url)},
        {"--torque-step", offsetof(client_an_args, torque_step)},
        {"--speed-step", offsetof(client_an_args, speed_step)},
    };
    int in_holdout = 0;
    memset(a, 0, sizeof *a);
    for (int i = 1; i < argc; i++) {
        const char *s = argv[i];
        if (strcmp(s, "--json") == 0 || strcmp(s, "--csv") == 0 || strcmp(s, "--wait") == 0 ||
            strcmp(s, "--no-wait") == 0 || strcmp(s, "--apply") == 0) {
            a->json |= strcmp(s, "--json") == 0;
            a->csv |= strcmp(s, "--csv") == 0;
            a->no_wait |= strcmp(s, "--no-wait") == 0;
            a->apply |= strcmp(s, "--apply") == 0;
            continue;
        }
        if (strcmp(s, "--holdout") == 0) {
            in_holdout = 1;
            continue;
        }
        if (strcmp(s, "--fit") == 0) {
            in_holdout = 0;
            continue;
        }
        int taken = client_take_option(argc, argv, &i, opts, sizeof opts / sizeof opts[0], a);
        if (taken < 0)
            return -1;
        if (taken)
            continue;
        if (s[0] == '-') {
            fprintf(stderr, "tripwatt %s: unknown option %s\n", argv[0], s);
            return -1;
        }
        if (!client_id_ok(s)) {
            fprintf(stderr, "tripwatt %s: %s is not a trip id\n", argv[0], s);
            return -1;
        }
        if (in_holdout ? a->nholdout >= 64 : a->npos >= 64) {
            fprintf(stderr, "tripwatt %s: at most 64 trips\n", argv[0]);
            return -1;
        }
        if (in_holdout)
            a->holdout[a->nholdout++] = s;
        else
            a->pos[a->npos++] = s;
    }
    a->server = client_server(a->server);
    return 0;
}

/* Add an array of ids (decimal strings) to o under key. 0 ok. */
static int client_an_ids(cJSON *o, const char *key, const char *const *ids, int n)
{
    cJSON *a = cJSON_AddArrayToObject(o, key);
    if (!a)
        return -1;
    for (int i = 0; i < n; i++)
        if (!cJSON_AddItemToArray(a, cJSON_CreateNumber(strtod(ids[i], NULL))))
            return -1;
    return 0;
}

/* Add "a,b,c" as an array under key: strings, or numbers (numeric). 0 ok. */
static int client_an_list(cJSON *o, const char *key, const char *list, int numeric)
{
    cJSON *a = cJSON_AddArrayToObject(o, key);
    if (!a)
        return -1;
    for (const char *p = list; *p;) {
        size_t n = strcspn(p, ",");
        char one[128];
        if (n == 0 || n >= sizeof one) {
            fprintf(stderr, "tripwatt: bad list '%s'\n", list);
            return -1;
        }
        memcpy(one, p, n);
        one[n] = '\0';
        cJSON *it;
        if (numeric) {
            char *end;
            double x = strtod(one, &end);
            if (*end || end == one) {
                fprintf(stderr, "tripwatt: '%s' is not a number\n", one);
                return -1;
            }
            it = cJSON_CreateNumber(x);
        } else {
            it = cJSON_CreateString(one);
        }
        if (!cJSON_AddItemToArray(a, it))
            return -1;
        p += n + (p[n] == ',');
    }
    return 0;
}

/* POST body (JSON of o) to SERVER path. OUT *status and *out. 0 when the
 * exchange happened. */
static int client_an_post(CURL *c, const char *server, const char *path, const cJSON *o,
                          long *status, client_buf *out)
{
    client_buf url = {0};
    char *text = o ? cJSON_PrintUnformatted(o) : NULL;
    int rc = -1;
    if ((!o || text) && client_url(&url, server, path) == 0)
        rc = client_http(c, "POST", url.data, o ? "application/json" : NULL, NULL,
                         text ? text : "", text ? strlen(text) : 0, status, out);
    cJSON_free(text);
    free(url.data);
    return rc;
}

/* Wait for job id; OUT *job (the job JSON, cJSON_Delete). Status as exit. */
static int client_an_wait(CURL *c, const char *server, long long id, cJSON **job)
{
    client_buf url = {0};
    char path[64];
    time_t t0 = time(NULL);
    int rc = CLIENT_FAIL;
    *job = NULL;
    snprintf(path, sizeof path, "/v1/jobs/%lld", id);
    if (client_url(&url, server, path) != 0)
        return CLIENT_FAIL;
    for (;;) {
        client_buf body = {0};
        long status;
        if (client_http(c, "GET", url.data, NULL, NULL, NULL, 0, &status, &body) != 0) {
            free(body.data);
            break;
        }
        if (status != 200) {
            rc = client_report("job", status, &body);
            free(body.data);
            break;
        }
        cJSON *j = cJSON_ParseWithLength(body.data, body.len);
        free(body.data);
        const cJSON *st = cJSON_GetObjectItemCaseSensitive(j, "status");
        if (cJSON_IsString(st) && strcmp(st->valuestring, "succeeded") == 0) {
            *job = j;
            rc = CLIENT_OK;
            break;
        }
        if (cJSON_IsString(st) && strcmp(st->valuestring, "failed") == 0) {
            const cJSON *m = cJSON_GetObjectItemCaseSensitive(
                cJSON_GetObjectItemCaseSensitive(j, "error"), "message");
            fprintf(stderr, "tripwatt: job %lld failed: %s\n", id,
                    cJSON_IsString(m) ? m->valuestring : "?");
            cJSON_Delete(j);
            break;
        }
        cJSON_Delete(j);
        if (time(NULL) - t0 > CLIENT_WAIT_S) {
            fprintf(stderr, "tripwatt: job %lld still not finished after %d s\n", id,
                    CLIENT_WAIT_S);
            break;
        }
        struct timespec ts = {0, 200 * 1000 * 1000};
        nanosleep(&ts, NULL);
    }
    free(url.data);
    return rc;
}

static void client_an_print_json(const cJSON *o)
{
    char *t = cJSON_Print(o);
    if (t)
        printf("%s\n", t);
    cJSON_free(t);
}

static double client_an_num(const cJSON *o, const char *k)
{
    const cJSON *v = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(v) ? v->valuedouble : NAN;
}

static int client_an_sink(void *ctx, const char *data, size_t len)
{
    (void)ctx;
    return fwrite(data, 1, len, stdout) == len ? 0 : -1;
}

/* Print a finished job's result as text (by kind) or JSON. */
static void client_an_show(const char *cmd, const cJSON *result, int json)
{
    const cJSON *rows = cJSON_GetObjectItemCaseSensitive(result, "rows"), *r;
    if (json) {
        client_an_print_json(result);
        return;
    }
    if (strcmp(cmd, "diagnose") == 0) {
        doctor_format_text(result, client_an_sink, NULL);
        return;
    }
    if (strcmp(cmd, "estimate") == 0) {
        const cJSON *cmp = cJSON_GetObjectItemCaseSensitive(result, "comparison");
        const cJSON *val = cJSON_GetObjectItemCaseSensitive(result, "validation");
        const cJSON *map = cJSON_GetObjectItemCaseSensitive(result, "map");
        printf("on-road drive map: %d torque x %d speed points\n",
               cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(map, "torque_nm")),
               cJSON_GetArraySize(cJSON_GetObjectItemCaseSensitive(map, "speed_rpm")));
        printf("vs the current maps: mean |diff| %.4f, std %.4f, max %.4f over %.0f points\n",
               client_an_num(cmp, "mean_abs_diff"), client_an_num(cmp, "std_abs_diff"),
               client_an_num(cmp, "max_abs_diff"), client_an_num(cmp, "cells_compared"));
        printf("held-out validation: current error %.2f %%, energy error %+.2f %%\n",
               client_an_num(val, "current_error_pct"), client_an_num(val, "energy_error_pct"));
        return;
    }
    if (strcmp(cmd, "sensitivity") == 0) {
        const cJSON *first = cJSON_GetArrayItem(rows, 0);
        printf("trip %.0f: baseline %.3f Wh/km, one at a time at -/+%g %%\n",
               client_an_num(result, "trip"), client_an_num(first, "baseline_wh_per_km"),
               client_an_num(result, "delta") * 100.0);
        printf("%-22s %12s %12s %12s %12s\n", "parameter", "low value", "dWh/km", "high value",
               "dWh/km");
        cJSON_ArrayForEach(r, rows)
        {
            const cJSON *lo = cJSON_GetObjectItemCaseSensitive(r, "low");
            const cJSON *hi = cJSON_GetObjectItemCaseSensitive(r, "high");
            const cJSON *p = cJSON_GetObjectItemCaseSensitive(r, "parameter");
            printf("%-22s %12.5g %+12.3f %12.5g %+12.3f\n", cJSON_IsString(p) ? p->valuestring : "?",
                   client_an_num(lo, "value"), client_an_num(lo, "delta_wh_per_km"),
                   client_an_num(hi, "value"), client_an_num(hi, "delta_wh_per_km"));
        }
        return;
    }
    printf("%-8s %-12s %12s %12s %12s %9s\n", "trip", "scenario", "base Wh/km", "Wh/km", "dWh/km",
           "d%");
    cJSON_ArrayForEach(r, rows)
    {
        const cJSON *s = cJSON_GetObjectItemCaseSensitive(r, "scenario");
        printf("%-8.0f %-12s %12.3f %12.3f %+12.3f %+8.1f%%\n", client_an_num(r, "trip"),
               cJSON_IsString(s) ? s->valuestring : "?", client_an_num(r, "baseline_wh_per_km"),
               client_an_num(r, "wh_per_km"), client_an_num(r, "delta_wh_per_km"),
               client_an_num(r, "delta_pct"));
    }
}

static int client_an_usage(const char *cmd)
{
    if (strcmp(cmd, "sensitivity") == 0)
        fprintf(stderr, "usage: tripwatt sensitivity --server URL TRIP_ID [--params a,b] [--delta d] "
                        "[--wait|--no-wait] [--json] [--callback-url URL]\n");
    else if (strcmp(cmd, "scenarios") == 0)
        fprintf(stderr, "usage: tripwatt scenarios --server URL TRIP_ID... [--scenarios "
                        "hilly,passenger,low_drag,gravel] [--no-wait] [--json]\n");
    else if (strcmp(cmd, "estimate") == 0)
        fprintf(stderr, "usage: tripwatt drive-map estimate --server URL [--vehicle ID] "
                        "TRIP_ID... [--holdout TRIP_ID...] [--torque-step NM] [--speed-step RPM] "
                        "[--json] [--apply] [--no-wait]\n");
    else if (strcmp(cmd, "diagnose") == 0)
        fprintf(stderr, "usage: tripwatt diagnose --server URL [--vehicle ID] TRIP_ID... "
                        "[--holdout TRIP_ID...] [--json] [--apply] [--no-wait]\n");
    else if (strcmp(cmd, "sweep") == 0)
        fprintf(stderr, "usage: tripwatt sweep --server URL [--speeds 10,20,...] [--vehicle ID] "
                        "[--payload-kg KG] [--json]\n");
    else
        fprintf(stderr, "usage: tripwatt report [--date YYYY-MM-DD] [--csv] [--server URL]\n");
    return CLIENT_BAD_INPUT;
}

/* sensitivity, scenarios, diagnose, sweep, report. */
static int client_an_main(int argc, char **argv)
{
    const char *cmd = argv[0];
    client_an_args a;
    client_buf body = {0}, url = {0};
    cJSON *o = NULL, *job = NULL;
    long status = 0;
    int rc = CLIENT_FAIL;
    if (client_an_parse(argc, argv, &a) != 0)
        return client_an_usage(cmd);
    int is_job = strcmp(cmd, "sweep") != 0 && strcmp(cmd, "report") != 0;
    if ((strcmp(cmd, "sensitivity") == 0 && a.npos != 1) ||
        ((strcmp(cmd, "scenarios") == 0 || strcmp(cmd, "diagnose") == 0 ||
          strcmp(cmd, "estimate") == 0) &&
         a.npos < 1) ||
        (!is_job && (a.npos || a.nholdout)))
        return client_an_usage(cmd);
    if (curl_global_init(CURL_GLOBAL_DEFAULT) != CURLE_OK)
        return CLIENT_FAIL;
    CURL *c = curl_easy_init();
    if (!c)
        goto out_global;
    if (strcmp(cmd, "report") == 0) {
        if (client_url(&url, a.server, "/v1/reports/nightly") == 0 &&
            client_query(c, &url, "date", a.date) == 0)
            rc = client_get_print(c, url.data, a.csv ? "text/csv" : NULL, cmd);
        goto out_free;
    }
    o = cJSON_CreateObject();
    if (!o)
        goto out_free;
    const char *path = "/v1/sensitivity";
    int bad = 0;
    if (a.callback_url && !cJSON_AddStringToObject(o, "callback_url", a.callback_url))
        bad = 1;
    if (strcmp(cmd, "sensitivity") == 0) {
        bad |= !cJSON_AddNumberToObject(o, "trip", strtod(a.pos[0], NULL)) ||
               (a.params && client_an_list(o, "parameters", a.params, 0) != 0) ||
               (a.delta && !cJSON_AddNumberToObject(o, "delta", strtod(a.delta, NULL)));
    } else if (strcmp(cmd, "scenarios") == 0) {
        path = "/v1/scenarios";
        bad |= client_an_ids(o, "trips", a.pos, a.npos) != 0 ||
               (a.scenarios && client_an_list(o, "scenarios", a.scenarios, 0) != 0);
    } else if (strcmp(cmd, "estimate") == 0) { /* drive-map estimate */
        path = "/v1/drive-maps/estimate";
        bad |= client_an_ids(o, "trips", a.pos, a.npos) != 0 ||
               (a.nholdout && client_an_ids(o, "holdout", a.holdout, a.nholdout) != 0) ||
               (a.vehicle && !cJSON_AddStringToObject(o, "vehicle", a.vehicle)) ||
               (a.torque_step &&
                !cJSON_AddNumberToObject(o, "torque_step_nm", strtod(a.torque_step, NULL))) ||
               (a.speed_step &&
                !cJSON_AddNumberToObject(o, "speed_step_rpm", strtod(a.speed_step, NULL)));
    } else if (strcmp(cmd, "diagnose") == 0) {
        path = "/v1/diagnose";
        bad |= client_an_ids(o, "trips", a.pos, a.npos) != 0 ||
               (a.nholdout && client_an_ids(o, "holdout", a.holdout, a.nholdout) != 0) ||
               (a.vehicle && !cJSON_AddStringToObject(o, "vehicle", a.vehicle));
    } else {
        path = "/v1/sweeps/constant-speed";
        bad |= (a.speeds && client_an_list(o, "speeds_kmh", a.speeds, 1) != 0) ||
               (a.vehicle && !cJSON_AddStringToObject(o, "vehicle", a.vehicle)) ||
               (a.payload_kg && !cJSON_AddNumberToObject(o, "payload_kg", strtod(a.payload_kg, NULL)));
    }
    if (bad) {
        rc = CLIENT_BAD_INPUT;
        goto out_free;
    }
    if (client_an_post(c, a.server, path, o, &status, &body) != 0)
        goto out_free;
    if (status != (is_job ? 202 : 200)) {
        rc = client_report(cmd, status, &body);
        goto out_free;
    }
    cJSON *ans = cJSON_ParseWithLength(body.data, body.len);
    if (!is_job) {
        const cJSON *rows = cJSON_GetObjectItemCaseSensitive(ans, "rows"), *r;
        if (a.json) {
            client_an_print_json(ans);
        } else {
            printf("%10s %10s %10s %10s %8s %8s\n", "speed_kmh", "wh_per_km", "motor_rpm",
                   "torque_nm", "eta_m", "eta_inv");
            cJSON_ArrayForEach(r, rows)
            printf("%10.1f %10.3f %10.1f %10.3f %8.4f %8.4f\n", client_an_num(r, "speed_kmh"),
                   client_an_num(r, "wh_per_km"), client_an_num(r, "motor_rpm"),
                   client_an_num(r, "motor_torque_nm"), client_an_num(r, "eta_motor"),
                   client_an_num(r, "eta_inverter"));
        }
        cJSON_Delete(ans);
        rc = CLIENT_OK;
        goto out_free;
    }
    long long id = (long long)client_an_num(cJSON_GetObjectItemCaseSensitive(ans, "job"), "id");
    cJSON_Delete(ans);
    if (a.no_wait) {
        client_print(&body);
        rc = CLIENT_OK;
        goto out_free;
    }
    if ((rc = client_an_wait(c, a.server, id, &job)) != CLIENT_OK)
        goto out_free;
    client_an_show(cmd, cJSON_GetObjectItemCaseSensitive(job, "result"), a.json);
    if ((strcmp(cmd, "diagnose") == 0 || strcmp(cmd, "estimate") == 0) && a.apply) {
        char ap[64];
        client_buf ab = {0};
        snprintf(ap, sizeof ap,
                 strcmp(cmd, "diagnose") == 0 ? "/v1/diagnose/%lld/apply"
                                              : "/v1/drive-maps/%lld/apply",
                 id);
        rc = CLIENT_FAIL;
        if (client_an_post(c, a.server, ap, NULL, &status, &ab) == 0) {
            if (status == 201) {
                cJSON *p = cJSON_ParseWithLength(ab.data, ab.len);
                const cJSON *vid = cJSON_GetObjectItemCaseSensitive(p, "id");
                fprintf(a.json ? stderr : stdout,
                        "\napplied: vehicle %s is now at profile version %.0f\n",
                        cJSON_IsString(vid) ? vid->valuestring : "?", client_an_num(p, "version"));
                cJSON_Delete(p);
                rc = CLIENT_OK;
            } else {
                rc = client_report("diagnose --apply", status, &ab);
            }
        }
        free(ab.data);
    }
out_free:
    cJSON_Delete(job);
    cJSON_Delete(o);
    free(body.data);
    free(url.data);
    curl_easy_cleanup(c);
out_global:
    curl_global_cleanup();
    return rc;
}

int client_main(int argc, char **argv)
{
    static const char *const analyses[] = {"report", "sensitivity", "scenarios", "diagnose",
                                           "sweep"};
    static const char *const known[] = {"upload", "trips", "trip", "series", "job", "fleet"};
    client_args a;
    client_buf url = {0};
    char path[128];
    int rc = CLIENT_FAIL, is_known = 0;
    if (argc < 1)
        return -1;
    for (size_t i = 0; i < sizeof analyses / sizeof analyses[0]; i++)
        if (strcmp(argv[0], analyses[i]) == 0)
            return client_an_main(argc, argv);
    if (strcmp(argv[0], "drive-map") == 0) { /* drive-map estimate --server ... */
        if (argc < 2 || strcmp(argv[1], "estimate") != 0)
            return client_an_usage("estimate");
        return client_an_main(argc - 1, argv + 1);
    }
    for (size_t i = 0; i < sizeof known / sizeof known[0]; i++)
        is_known |= strcmp(argv[0], known[i]) == 0;
    if (!is_known)
        return -1;
    if (client_parse(argc, argv, &a) != 0)
        return CLIENT_BAD_INPUT;
    if (curl_global_init(CURL_GLOBAL_DEFAULT) != CURLE_OK)
        return CLIENT_FAIL;
    CURL *c = curl_easy_init();
    if (!c) {
        curl_global_cleanup();
        return CLIENT_FAIL;
    }
    const char *cmd = argv[0];
    if (strcmp(cmd, "upload") == 0) {
        rc = client_upload(c, &a);
    } else if (strcmp(cmd, "trips") == 0 || strcmp(cmd, "fleet") == 0) {
        int trips = strcmp(cmd, "trips") == 0;
        if (a.npos != 0) {
            fprintf(stderr, trips ? "usage: tripwatt trips [--vehicle ID] [--since T] [--until T] "
                                    "[--limit N] [--cursor C] [--server URL]\n"
                                  : "usage: tripwatt fleet [--group-by vehicle|day] [--since T] "
                                    "[--until T] [--server URL]\n");
            rc = CLIENT_BAD_INPUT;
        } else if (client_url(&url, a.server, trips ? "/v1/trips" : "/v1/fleet/summary") == 0 &&
                   client_query(c, &url, "vehicle", trips ? a.vehicle : NULL) == 0 &&
                   client_query(c, &url, "since", a.since) == 0 &&
                   client_query(c, &url, "until", a.until) == 0 &&
                   client_query(c, &url, "limit", trips ? a.limit : NULL) == 0 &&
                   client_query(c, &url, "cursor", trips ? a.cursor : NULL) == 0 &&
                   client_query(c, &url, "group_by", trips ? NULL : a.group_by) == 0) {
            rc = client_get_print(c, url.data, NULL, cmd);
        }
    } else {
        /* trip ID, series ID, job ID */
        if (a.npos != 1 || !client_id_ok(a.pos[0])) {
            fprintf(stderr, "usage: tripwatt %s ID%s [--server URL]\n", cmd,
                    strcmp(cmd, "series") == 0 ? " [--csv] [--step S]"
                    : strcmp(cmd, "job") == 0  ? " [--wait]"
                                               : "");
            rc = CLIENT_BAD_INPUT;
        } else {
            snprintf(path, sizeof path, strcmp(cmd, "trip") == 0     ? "/v1/trips/%s"
                                        : strcmp(cmd, "series") == 0 ? "/v1/trips/%s/series"
                                                                     : "/v1/jobs/%s",
                     a.pos[0]);
            if (client_url(&url, a.server, path) == 0 &&
                client_query(c, &url, "step", strcmp(cmd, "series") == 0 ? a.step : NULL) == 0) {
                if (strcmp(cmd, "job") == 0 && a.wait)
                    rc = client_job_wait(c, url.data);
                else
                    rc = client_get_print(c, url.data, a.csv ? "text/csv" : NULL, cmd);
            }
        }
    }
    free(url.data);
    curl_easy_cleanup(c);
    curl_global_cleanup();
    return rc;
}
