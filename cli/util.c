/* util.c - helpers shared by bin/tripwatt's commands: errors, numbers,
 * reading files, loading profiles and trip logs, printing JSON. */
#include "util.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define READ_CHUNK 65536

/* "FILE:LINE: message" (LINE omitted when 0), returns EXIT_BAD_INPUT. */
int cli_bad_input(const char *file, const tw_error *err)
{
    if (err->line > 0)
        fprintf(stderr, "%s:%ld: %s\n", file, err->line, err->message);
    else
        fprintf(stderr, "%s: %s\n", file, err->message);
    return EXIT_BAD_INPUT;
}

int cli_parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !isfinite(x))
        return -1;
    *out = x;
    return 0;
}

/* Read a whole file (or stdin for "-") into a NUL-terminated heap buffer
 * (OUT *data, caller frees; OUT *len). */
int cli_read_all(const char *path, char **data, size_t *len, size_t max)
{
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    if (!f)
        return -1;
    size_t cap = 1 << 16, n = 0;
    char *buf = malloc(cap + 1);
    int rc = -1;
    if (!buf)
        goto out_close;
    for (;;) {
        if (n == cap) {
            if (cap >= max)
                goto out_free;
            cap *= 2;
            char *nb = realloc(buf, cap + 1);
            if (!nb)
                goto out_free;
            buf = nb;
        }
        size_t got = fread(buf + n, 1, cap - n, f);
        n += got;
        if (got == 0)
            break;
    }
    if (ferror(f))
        goto out_free;
    buf[n] = '\0';
    *data = buf;
    *len = n;
    buf = NULL;
    rc = 0;
out_free:
    free(buf);
out_close:
    if (f != stdin)
        fclose(f);
    return rc;
}

/* Load a vehicle profile file into *v (OUT), or the default when path NULL. */
int cli_load_vehicle(const char *path, vehicle *v)
{
    if (!path) {
        vehicle_default(v);
        return 0;
    }
    char *text;
    size_t len;
    if (cli_read_all(path, &text, &len, MAX_JSON_FILE) != 0) {
        fprintf(stderr, "%s: cannot read: %s\n", path, strerror(errno));
        return 1;
    }
    tw_error err;
    tw_error_clear(&err);
    tw_status st = vehicle_from_json_text(v, text, len, &err);
    free(text);
    if (st)
        return cli_bad_input(path, &err);
    return 0;
}

/* Parse a trip file (CSV streamed in chunks, or JSON when it starts with
 * '{') into *raw (OUT). */
int cli_load_trip(const char *path, trip_raw *raw, trip_meta *meta)
{
    tw_error err;
    tw_error_clear(&err);
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "%s: cannot open: %s\n", path, strerror(errno));
        return 1;
    }
    char *chunk = malloc(READ_CHUNK);
    tripio_csv *p = NULL;
    int rc = 1;
    tw_status st = TW_OK;
    if (!chunk || tripio_csv_new(&p) != TW_OK)
        goto out_free;
    size_t got = fread(chunk, 1, READ_CHUNK, f);
    size_t lead = 0;
    while (lead < got && (chunk[lead] == ' ' || chunk[lead] == '\n' || chunk[lead] == '\r' ||
                          chunk[lead] == '\t'))
        lead++;
    if (lead < got && chunk[lead] == '{') { /* columnar JSON */
        size_t cap = READ_CHUNK, n = got;
        char *all = chunk;
        chunk = NULL;
        while (got > 0) {
            if (n == cap) {
                if (cap >= MAX_JSON_FILE) {
                    fprintf(stderr, "%s: larger than %u bytes\n", path, MAX_JSON_FILE);
                    free(all);
                    goto out_free;
                }
                char *nb = realloc(all, cap * 2);
                if (!nb) {
                    free(all);
                    goto out_free;
                }
                all = nb;
                cap *= 2;
            }
            got = fread(all + n, 1, cap - n, f);
            n += got;
        }
        st = tripio_parse_json(all, n, raw, meta, &err);
        free(all);
    } else {
        while (got > 0 && st == TW_OK) {
            st = tripio_csv_feed(p, chunk, got, &err);
            got = fread(chunk, 1, READ_CHUNK, f);
        }
        if (st == TW_OK)
            st = tripio_csv_finish(p, raw, &err);
    }
    if (ferror(f)) {
        fprintf(stderr, "%s: read error\n", path);
        goto out_free;
    }
    rc = st ? cli_bad_input(path, &err) : 0;
out_free:
    tripio_csv_free(p);
    free(chunk);
    if (f != stdin)
        fclose(f);
    return rc;
}

void cli_print_json(cJSON *o)
{
    char *s = cJSON_Print(o);
    if (s) {
        fputs(s, stdout);
        fputc('\n', stdout);
        cJSON_free(s);
    }
}

int cli_stdout_sink(void *ctx, const char *data, size_t len)
{
    (void)ctx;
    return fwrite(data, 1, len, stdout) == len ? 0 : -1;
}
