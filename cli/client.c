/*
 * client.c - tripwatt's client commands for the daemon, over libcurl:
 *   upload FILE|- [--vehicle ID] [--payload-kg KG] [--label TEXT]
 *   trips [--vehicle ID] [--since T] [--until T] [--limit N] [--cursor C]
 *   trip ID
 *   series ID [--csv] [--step S]
 *   job ID [--wait]
 *   fleet [--group-by vehicle|day] [--since T] [--until T]
 * Every command takes --server URL (default $TRIPWATT_SERVER, else
 * http://127.0.0.1:8080) and prints the daemon's answer on stdout.
 * Exit status: 0 ok, 2 bad input (usage, or the daemon answered 4xx), 1 other.
 */
#include "client.h"

#include <cjson/cJSON.h>
#include <curl/curl.h>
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
    static const struct {
        const char *name;
        size_t off;
    } opts[] = {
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
        int matched = 0;
        if (strcmp(s, "--csv") == 0) {
            a->csv = 1;
            continue;
        }
        if (strcmp(s, "--wait") == 0) {
            a->wait = 1;
            continue;
        }
        for (size_t k = 0; k < sizeof opts / sizeof opts[0]; k++) {
            if (strcmp(s, opts[k].name) != 0)
                continue;
            if (i + 1 >= argc) {
                fprintf(stderr, "tripwatt %s: %s needs a value\n", argv[0], s);
                return -1;
            }
            *(const char **)((char *)a + opts[k].off) = argv[++i];
            matched = 1;
        }
        if (matched)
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
    if (!a->server)
        a->server = getenv("TRIPWATT_SERVER");
    if (!a->server || !*a->server)
        a->server = CLIENT_DEFAULT_SERVER;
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

int client_main(int argc, char **argv)
{
    static const char *const later[] = {"report", "sensitivity", "scenarios", "diagnose"};
    static const char *const known[] = {"upload", "trips", "trip", "series", "job", "fleet"};
    client_args a;
    client_buf url = {0};
    char path[128];
    int rc = CLIENT_FAIL, is_known = 0;
    if (argc < 1)
        return -1;
    for (size_t i = 0; i < sizeof later / sizeof later[0]; i++)
        if (strcmp(argv[0], later[i]) == 0) {
            fprintf(stderr, "tripwatt %s: the daemon does not offer this yet\n", argv[0]);
            return CLIENT_FAIL;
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
