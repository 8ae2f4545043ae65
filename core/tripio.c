/*
 * tripio.c - trip logs in and out: streaming CSV, columnar JSON, CSV writer.
 *
 * Formats, limits and every error message: docs/formats.md (interfaces.md
 * section 1). The CSV parser keeps only the current partial line (at most
 * TRIPIO_MAX_LINE bytes) plus the channels parsed so far, so an upload can be
 * fed chunk by chunk as it arrives. Errors carry the 1-based physical line
 * (comments, blank lines and the header count) and the column name.
 *
 * Numbers are read with strtod and assume the C locale for LC_NUMERIC (the
 * service never calls setlocale); cells are checked against a digit/sign/
 * point/exponent alphabet first, so hex, NaN and infinity never get through.
 */
#include "tripio.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#define RAW_INITIAL_CAP 64     /* first allocation of a channel, samples */
#define EPOCH_THRESHOLD_S 1e8  /* numeric time >= this: Unix epoch seconds */
#define SHOW_MAX 40            /* bytes of an offending cell quoted in a message */

static const char *const channel_names[TRIP_CH_COUNT] = {
#define TRIP_CHANNEL_NAME_(E, f, name) name,
    TRIP_CHANNEL_MAP(TRIP_CHANNEL_NAME_)
#undef TRIP_CHANNEL_NAME_
};

const char *trip_channel_name(trip_channel ch)
{
    if ((int)ch < 0 || ch >= TRIP_CH_COUNT)
        return "";
    return channel_names[ch];
}

/* Channel whose name equals s[0..len) ignoring ASCII case, or -1. */
static int channel_lookup(const char *s, size_t len)
{
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        const char *name = channel_names[c];
        size_t i = 0;
        while (i < len && name[i]) {
            char a = s[i], b = name[i];
            if (a >= 'A' && a <= 'Z')
                a = (char)(a - 'A' + 'a');
            if (a != b)
                break;
            i++;
        }
        if (i == len && name[i] == '\0')
            return c;
    }
    return -1;
}

/* ---- trip_raw ------------------------------------------------------------
 * Invariant: every present array (ch[c] != NULL, line != NULL) holds at least
 * cap elements; with cap == 0 no array is present. */

void trip_raw_init(trip_raw *r)
{
    if (!r)
        return;
    memset(r, 0, sizeof *r);
    for (int c = 0; c < TRIP_CH_COUNT; c++)
        r->ch[c] = NULL;
    r->line = NULL;
}

void trip_raw_free(trip_raw *r)
{
    if (!r)
        return;
    for (int c = 0; c < TRIP_CH_COUNT; c++)
        free(r->ch[c]);
    free(r->line);
    trip_raw_init(r);
}

tw_status trip_raw_reserve(trip_raw *r, size_t n)
{
    if (!r)
        return TW_EINVAL;
    if (n > TRIPIO_MAX_SAMPLES)
        return TW_ETOOBIG;
    if (n <= r->cap)
        return TW_OK;
    size_t cap = r->cap ? r->cap : RAW_INITIAL_CAP;
    while (cap < n)
        cap *= 2;
    if (cap > TRIPIO_MAX_SAMPLES)
        cap = TRIPIO_MAX_SAMPLES;
    /* A failed realloc leaves the old block (of at least r->cap) in place, and
     * r->cap only moves once all succeeded, so the invariant holds either way. */
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        if (!r->ch[c])
            continue;
        double *p = realloc(r->ch[c], cap * sizeof *p);
        if (!p)
            return TW_ENOMEM;
        r->ch[c] = p;
    }
    if (r->line) {
        long *p = realloc(r->line, cap * sizeof *p);
        if (!p)
            return TW_ENOMEM;
        r->line = p;
    }
    r->cap = cap;
    return TW_OK;
}

tw_status trip_raw_add_channel(trip_raw *r, trip_channel ch)
{
    if (!r || (int)ch < 0 || ch >= TRIP_CH_COUNT)
        return TW_EINVAL;
    if (r->ch[ch])
        return TW_OK;
    if (r->cap == 0)
        r->cap = RAW_INITIAL_CAP; /* nothing is present yet: nothing to grow */
    double *p = malloc(r->cap * sizeof *p);
    if (!p)
        return TW_ENOMEM;
    for (size_t i = 0; i < r->n; i++)
        p[i] = NAN;
    r->ch[ch] = p;
    return TW_OK;
}

/* Make the per-sample line array present (values of existing samples 0). */
static tw_status raw_add_lines(trip_raw *r)
{
    if (r->line)
        return TW_OK;
    if (r->cap == 0)
        r->cap = RAW_INITIAL_CAP;
    r->line = calloc(r->cap, sizeof *r->line);
    return r->line ? TW_OK : TW_ENOMEM;
}

/* ---- ISO 8601 ------------------------------------------------------------ */

/* Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's
 * days_from_civil; exact for every year representable in long). */
static long days_from_civil(long y, int m, int d)
{
    y -= m <= 2;
    long era = (y >= 0 ? y : y - 399) / 400;
    long yoe = y - era * 400;                               /* [0, 399] */
    long doy = (153L * (m > 2 ? m - 3 : m + 9) + 2) / 5 + d - 1; /* [0, 365] */
    long doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;       /* [0, 146096] */
    return era * 146097 + doe - 719468;
}

/* Inverse of days_from_civil. */
static void civil_from_days(long z, long *y, int *m, int *d)
{
    z += 719468;
    long era = (z >= 0 ? z : z - 146096) / 146097;
    long doe = z - era * 146097;
    long yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    long doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    long mp = (5 * doy + 2) / 153;
    *d = (int)(doy - (153 * mp + 2) / 5 + 1);
    *m = (int)(mp < 10 ? mp + 3 : mp - 9);
    *y = yoe + era * 400 + (*m <= 2);
}

static int is_leap(long y)
{
    return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
}

/* Read exactly n decimal digits at s[*i] into *v. Returns 0 on success. */
static int read_digits(const char *s, size_t len, size_t *i, int n, int *v)
{
    int x = 0;
    for (int k = 0; k < n; k++) {
        if (*i >= len || s[*i] < '0' || s[*i] > '9')
            return -1;
        x = x * 10 + (s[*i] - '0');
        (*i)++;
    }
    *v = x;
    return 0;
}

tw_status tripio_parse_iso8601(const char *s, size_t len, double *epoch_s)
{
    static const int mdays[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    int y, mo, d, h, mi, sec;
    size_t i = 0;

    if (!s || !epoch_s)
        return TW_EINVAL;
    if (read_digits(s, len, &i, 4, &y) || i >= len || s[i++] != '-' ||
        read_digits(s, len, &i, 2, &mo) || i >= len || s[i++] != '-' ||
        read_digits(s, len, &i, 2, &d) || i >= len ||
        (s[i] != 'T' && s[i] != 't' && s[i] != ' '))
        return TW_EPARSE;
    i++;
    if (read_digits(s, len, &i, 2, &h) || i >= len || s[i++] != ':' ||
        read_digits(s, len, &i, 2, &mi) || i >= len || s[i++] != ':' ||
        read_digits(s, len, &i, 2, &sec))
        return TW_EPARSE;
    if (mo < 1 || mo > 12 || d < 1 || h > 23 || mi > 59 || sec > 59)
        return TW_EPARSE;
    if (d > mdays[mo - 1] + (mo == 2 && is_leap(y)))
        return TW_EPARSE;

    /* Fraction: '.' or ',' then digits; digits past the ninth are ignored. */
    double frac = 0.0;
    if (i < len && (s[i] == '.' || s[i] == ',')) {
        i++;
        long num = 0, den = 1;
        size_t start = i;
        while (i < len && s[i] >= '0' && s[i] <= '9') {
            if (den < 1000000000L) {
                num = num * 10 + (s[i] - '0');
                den *= 10;
            }
            i++;
        }
        if (i == start)
            return TW_EPARSE;
        frac = (double)num / (double)den;
    }

    /* Offset: Z, +hh, +hhmm, +hh:mm (or -); none = UTC. */
    long offset_s = 0;
    if (i < len && (s[i] == 'Z' || s[i] == 'z')) {
        i++;
    } else if (i < len && (s[i] == '+' || s[i] == '-')) {
        int sign = s[i++] == '-' ? -1 : 1, oh, om = 0;
        if (read_digits(s, len, &i, 2, &oh))
            return TW_EPARSE;
        if (i < len && s[i] == ':') {
            i++;
            if (read_digits(s, len, &i, 2, &om))
                return TW_EPARSE;
        } else if (i < len && read_digits(s, len, &i, 2, &om)) {
            return TW_EPARSE;
        }
        if (oh > 23 || om > 59)
            return TW_EPARSE;
        offset_s = sign * (oh * 3600L + om * 60L);
    }
    if (i != len)
        return TW_EPARSE;

    long days = days_from_civil(y, mo, d);
    double whole = (double)days * 86400.0 + h * 3600.0 + mi * 60.0 + sec - (double)offset_s;
    *epoch_s = whole + frac;
    return TW_OK;
}

void tripio_format_iso8601(double epoch_s, char *buf, size_t size)
{
    /* 0000-01-01T00:00:00Z .. 9999-12-31T23:59:59Z */
    const double lo = -62167219200.0, hi = 253402300800.0;
    if (!buf || size == 0)
        return;
    if (!(epoch_s >= lo && epoch_s < hi)) {
        buf[0] = '\0';
        return;
    }
    long long t = (long long)floor(epoch_s);
    long long days = t >= 0 ? t / 86400 : -((-t + 86399) / 86400);
    long rem = (long)(t - days * 86400);
    long y;
    int m, d;
    civil_from_days((long)days, &y, &m, &d);
    snprintf(buf, size, "%04ld-%02d-%02dT%02ld:%02ld:%02ldZ", y, m, d, rem / 3600,
             rem / 60 % 60, rem % 60);
}

/* ---- shared by CSV and JSON ------------------------------------------------ */

typedef enum time_kind { TK_NONE, TK_RELATIVE, TK_EPOCH, TK_ISO } time_kind;

static const char *time_kind_text(time_kind k)
{
    switch (k) {
    case TK_RELATIVE:
        return "relative seconds";
    case TK_EPOCH:
        return "Unix epoch seconds";
    case TK_ISO:
        return "an ISO 8601 time";
    default:
        return "?";
    }
}

/* Where a value sits: CSV line and column, or JSON sample index (1-based) and
 * column. Messages start with "column X: " (CSV) or "sample N, column X: ". */
typedef struct value_loc {
    long line;
    const char *column;
    int json;
} value_loc;

static tw_status loc_error(tw_error *err, tw_status st, const value_loc *loc, const char *fmt,
                           ...) __attribute__((format(printf, 4, 5)));

static tw_status loc_error(tw_error *err, tw_status st, const value_loc *loc, const char *fmt,
                           ...)
{
    char what[TW_ERROR_MESSAGE_MAX];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    if (loc->json)
        return tw_error_set(err, st, loc->line, loc->column, "sample %ld, column %s: %s",
                            loc->line, loc->column, what);
    return tw_error_set(err, st, loc->line, loc->column, "column %s: %s", loc->column, what);
}

/* Every time value must be of the kind of the first one. */
typedef struct time_state {
    time_kind kind;
    long first; /* line / sample index that set kind */
} time_state;

static tw_status time_kind_check(time_state *ts, time_kind k, const value_loc *loc,
                                 const char *s, size_t len, tw_error *err)
{
    if (ts->kind == TK_NONE) {
        ts->kind = k;
        ts->first = loc->line;
        return TW_OK;
    }
    if (ts->kind == k)
        return TW_OK;
    return loc_error(err, TW_EPARSE, loc, "'%.*s%s' is %s, but %s %ld has %s (mixed time kinds)",
                     (int)(len > SHOW_MAX ? SHOW_MAX : len), s, len > SHOW_MAX ? "..." : "",
                     time_kind_text(k), loc->json ? "sample" : "line", ts->first,
                     time_kind_text(ts->kind));
}

static time_kind numeric_time_kind(double t)
{
    return t >= EPOCH_THRESHOLD_S ? TK_EPOCH : TK_RELATIVE;
}

/* Required columns from the set of present channels (bit c = channel c):
 * time, and lat + lon unless speed_kmh or motor_rpm is present. Returns the
 * first missing one, or -1. */
static int missing_required(unsigned present)
{
    if (!(present & (1u << TRIP_CH_TIME)))
        return TRIP_CH_TIME;
    if (present & ((1u << TRIP_CH_SPEED) | (1u << TRIP_CH_RPM)))
        return -1;
    if (!(present & (1u << TRIP_CH_LAT)))
        return TRIP_CH_LAT;
    if (!(present & (1u << TRIP_CH_LON)))
        return TRIP_CH_LON;
    return -1;
}

static tw_status missing_error(tw_error *err, long line, int ch)
{
    if (ch == TRIP_CH_TIME)
        return tw_error_set(err, TW_EPARSE, line, "time", "missing required column 'time'");
    return tw_error_set(err, TW_EPARSE, line, channel_names[ch],
                        "missing required column '%s' (lat and lon are required unless "
                        "speed_kmh or motor_rpm is given)",
                        channel_names[ch]);
}

/* ---- CSV in ----------------------------------------------------------------- */

typedef struct csv_cell {
    size_t off, len; /* into the line, trimmed, without quotes */
} csv_cell;

struct tripio_csv {
    char buf[TRIPIO_MAX_LINE + 1]; /* current line, NUL-terminated when parsed */
    size_t len;
    long line;          /* physical line number of buf */
    int pending_cr;     /* last byte was CR: a following LF ends nothing */
    tw_status status;   /* first error (replayed), or TW_OK */
    tw_error err;
    int have_header;
    long header_line;
    int ncols;
    signed char colmap[TRIPIO_MAX_COLUMNS]; /* column -> channel, -1 unknown */
    csv_cell cells[TRIPIO_MAX_COLUMNS + 1];
    time_state time;
    trip_raw raw;
};

static int is_blank(char c)
{
    return c == ' ' || c == '\t';
}

static tw_status csv_replay(const tripio_csv *p, tw_error *err)
{
    if (err)
        *err = p->err;
    return p->status;
}

/* Split s[0..len) at commas into p->cells. A cell is trimmed of spaces and
 * tabs; a cell whose first non-blank byte is '"' runs to the closing quote
 * ("" inside is an escaped quote, kept as is) and may only be followed by
 * blanks. Returns the number of cells, max + 1 when there are more than max,
 * or -1 on a malformed quoted cell (its index in *bad). */
static int csv_split(tripio_csv *p, const char *s, size_t len, int max, int *bad)
{
    size_t i = 0;
    int n = 0;
    for (;;) {
        size_t start, end;
        while (i < len && is_blank(s[i]))
            i++;
        if (i < len && s[i] == '"') {
            start = ++i;
            for (;;) {
                if (i >= len) {
                    *bad = n;
                    return -1;
                }
                if (s[i] == '"') {
                    if (i + 1 < len && s[i + 1] == '"') {
                        i += 2;
                        continue;
                    }
                    break;
                }
                i++;
            }
            end = i++;
            while (i < len && is_blank(s[i]))
                i++;
            if (i < len && s[i] != ',') {
                *bad = n;
                return -1;
            }
            while (start < end && is_blank(s[start]))
                start++;
        } else {
            start = i;
            while (i < len && s[i] != ',')
                i++;
            end = i;
        }
        while (end > start && is_blank(s[end - 1]))
            end--;
        if (n == max)
            return max + 1;
        p->cells[n].off = start;
        p->cells[n].len = end - start;
        n++;
        if (i >= len)
            return n;
        i++; /* the comma */
    }
}

/* 0: a finite number in *v; 1: not a number; 2: NaN/infinity; 3: overflow. */
static int parse_number(const char *s, size_t len, double *v)
{
    int numeric = len > 0;
    for (size_t i = 0; i < len && numeric; i++) {
        char c = s[i];
        numeric = (c >= '0' && c <= '9') || c == '.' || c == '-' || c == '+' || c == 'e' ||
                  c == 'E';
    }
    if (!numeric) {
        size_t i = (len > 0 && (s[0] == '+' || s[0] == '-')) ? 1 : 0;
        char low[9] = {0};
        size_t k = 0;
        for (; i < len && k < sizeof low - 1; i++, k++)
            low[k] = (char)(s[i] >= 'A' && s[i] <= 'Z' ? s[i] - 'A' + 'a' : s[i]);
        if (i == len && (!strcmp(low, "nan") || !strcmp(low, "inf") || !strcmp(low, "infinity")))
            return 2;
        return 1;
    }
    /* The byte after the cell is a delimiter, blank, quote or NUL: none of
     * them can extend a number, so strtod stops at the cell end or earlier. */
    char *end;
    double x = strtod(s, &end);
    if (end != s + len)
        return 1;
    if (!isfinite(x))
        return 3;
    *v = x;
    return 0;
}

static tw_status csv_number_error(tw_error *err, int why, const value_loc *loc, const char *s,
                                  size_t len)
{
    int show = (int)(len > SHOW_MAX ? SHOW_MAX : len);
    const char *more = len > SHOW_MAX ? "..." : "";
    if (why == 2)
        return loc_error(err, TW_EPARSE, loc,
                         "'%.*s%s': NaN and infinity are not allowed (leave the cell empty "
                         "for a missing value)",
                         show, s, more);
    if (why == 3)
        return loc_error(err, TW_EPARSE, loc, "'%.*s%s' is out of range", show, s, more);
    return loc_error(err, TW_EPARSE, loc, "'%.*s%s' is not a number", show, s, more);
}

static tw_status csv_header(tripio_csv *p, const char *s, size_t len)
{
    int bad = 0;
    int n = csv_split(p, s, len, TRIPIO_MAX_COLUMNS, &bad);
    if (n < 0)
        return tw_error_set(&p->err, TW_EPARSE, p->line, "",
                            "header column %d: malformed quoted cell", bad + 1);
    if (n > TRIPIO_MAX_COLUMNS)
        return tw_error_set(&p->err, TW_ETOOBIG, p->line, "",
                            "too many columns (more than %d)", TRIPIO_MAX_COLUMNS);
    unsigned present = 0;
    int where[TRIP_CH_COUNT];
    for (int k = 0; k < n; k++) {
        int c = channel_lookup(s + p->cells[k].off, p->cells[k].len);
        p->colmap[k] = (signed char)c;
        if (c < 0)
            continue;
        if (present & (1u << c))
            return tw_error_set(&p->err, TW_EPARSE, p->line, channel_names[c],
                                "duplicate column '%s' (columns %d and %d)", channel_names[c],
                                where[c] + 1, k + 1);
        present |= 1u << c;
        where[c] = k;
    }
    int miss = missing_required(present);
    if (miss >= 0)
        return missing_error(&p->err, p->line, miss);

    tw_status st = raw_add_lines(&p->raw);
    for (int c = 0; c < TRIP_CH_COUNT && st == TW_OK; c++)
        if (present & (1u << c))
            st = trip_raw_add_channel(&p->raw, (trip_channel)c);
    if (st != TW_OK)
        return tw_error_set(&p->err, st, p->line, "", "out of memory");
    p->ncols = n;
    p->have_header = 1;
    p->header_line = p->line;
    return TW_OK;
}

static tw_status csv_time_cell(tripio_csv *p, const value_loc *loc, const char *s, size_t len,
                               double *t)
{
    if (len == 0)
        return loc_error(&p->err, TW_EPARSE, loc, "empty time (time is required in every row)");
    int why = parse_number(s, len, t);
    if (why == 0)
        return time_kind_check(&p->time, numeric_time_kind(*t), loc, s, len, &p->err);
    if (why == 1 && tripio_parse_iso8601(s, len, t) == TW_OK)
        return time_kind_check(&p->time, TK_ISO, loc, s, len, &p->err);
    if (why == 1)
        return loc_error(&p->err, TW_EPARSE, loc,
                         "'%.*s%s' is not a number or an ISO 8601 time",
                         (int)(len > SHOW_MAX ? SHOW_MAX : len), s, len > SHOW_MAX ? "..." : "");
    return csv_number_error(&p->err, why, loc, s, len);
}

static tw_status csv_row(tripio_csv *p, const char *s, size_t len)
{
    trip_raw *r = &p->raw;
    int bad = 0;
    int n = csv_split(p, s, len, p->ncols, &bad);
    if (n < 0) {
        int c = bad < p->ncols ? p->colmap[bad] : -1;
        if (c >= 0)
            return tw_error_set(&p->err, TW_EPARSE, p->line, channel_names[c],
                                "column %s: malformed quoted cell (no closing quote, or "
                                "text after it)", channel_names[c]);
        return tw_error_set(&p->err, TW_EPARSE, p->line, "",
                            "cell %d: malformed quoted cell (no closing quote, or text "
                            "after it)", bad + 1);
    }
    if (n != p->ncols)
        return tw_error_set(&p->err, TW_EPARSE, p->line, "", "%s%d cell%s, the header has %d",
                            n > p->ncols ? "more than " : "", n > p->ncols ? p->ncols : n,
                            (n > p->ncols ? p->ncols : n) == 1 ? "" : "s", p->ncols);
    if (r->n >= TRIPIO_MAX_SAMPLES)
        return tw_error_set(&p->err, TW_ETOOBIG, p->line, "", "more than %d samples",
                            TRIPIO_MAX_SAMPLES);
    tw_status st = trip_raw_reserve(r, r->n + 1);
    if (st != TW_OK)
        return tw_error_set(&p->err, st, p->line, "", "out of memory");

    for (int k = 0; k < n; k++) {
        int c = p->colmap[k];
        if (c < 0)
            continue;
        const char *cell = s + p->cells[k].off;
        size_t clen = p->cells[k].len;
        value_loc loc = {p->line, channel_names[c], 0};
        double v = NAN;
        if (c == TRIP_CH_TIME) {
            st = csv_time_cell(p, &loc, cell, clen, &v);
            if (st != TW_OK)
                return st;
        } else if (clen > 0) {
            int why = parse_number(cell, clen, &v);
            if (why)
                return csv_number_error(&p->err, why, &loc, cell, clen);
        }
        r->ch[c][r->n] = v;
    }
    r->line[r->n] = p->line;
    r->n++;
    return TW_OK;
}

/* One complete physical line in p->buf[0..len). */
static tw_status csv_line(tripio_csv *p)
{
    const char *s = p->buf;
    size_t len = p->len;
    tw_status st = TW_OK;

    p->buf[len] = '\0';
    if (p->line == 1 && len >= 3 && !memcmp(s, "\xEF\xBB\xBF", 3)) {
        s += 3;
        len -= 3;
    }
    size_t i = 0;
    while (i < len && is_blank(s[i]))
        i++;
    if (i < len && s[i] != '#')
        st = p->have_header ? csv_row(p, s, len) : csv_header(p, s, len);
    if (st != TW_OK)
        p->status = st;
    p->len = 0;
    p->line++;
    return st;
}

tw_status tripio_csv_new(tripio_csv **out)
{
    if (!out)
        return TW_EINVAL;
    tripio_csv *p = malloc(sizeof *p);
    *out = p;
    if (!p)
        return TW_ENOMEM;
    p->len = 0;
    p->line = 1;
    p->pending_cr = 0;
    p->status = TW_OK;
    tw_error_clear(&p->err);
    p->have_header = 0;
    p->header_line = 0;
    p->ncols = 0;
    p->time.kind = TK_NONE;
    p->time.first = 0;
    trip_raw_init(&p->raw);
    return TW_OK;
}

void tripio_csv_free(tripio_csv *p)
{
    if (!p)
        return;
    trip_raw_free(&p->raw);
    free(p);
}

tw_status tripio_csv_feed(tripio_csv *p, const char *data, size_t len, tw_error *err)
{
    if (!p || (!data && len))
        return tw_error_set(err, TW_EINVAL, 0, "", "tripio_csv_feed: NULL argument");
    if (p->status != TW_OK)
        return csv_replay(p, err);
    size_t i = 0;
    while (i < len) {
        if (p->pending_cr) {
            p->pending_cr = 0;
            if (data[i] == '\n') { /* second half of CRLF */
                i++;
                continue;
            }
        }
        size_t j = i;
        while (j < len && data[j] != '\n' && data[j] != '\r')
            j++;
        if (j - i > TRIPIO_MAX_LINE - p->len) {
            p->status = tw_error_set(&p->err, TW_ETOOBIG, p->line, "",
                                     "line longer than %d bytes", TRIPIO_MAX_LINE);
            return csv_replay(p, err);
        }
        memcpy(p->buf + p->len, data + i, j - i);
        p->len += j - i;
        if (j == len)
            break;
        p->pending_cr = data[j] == '\r';
        i = j + 1;
        if (csv_line(p) != TW_OK)
            return csv_replay(p, err);
    }
    return TW_OK;
}

tw_status tripio_csv_finish(tripio_csv *p, trip_raw *out, tw_error *err)
{
    trip_raw_init(out);
    if (!p || !out)
        return tw_error_set(err, TW_EINVAL, 0, "", "tripio_csv_finish: NULL argument");
    if (p->status != TW_OK)
        return csv_replay(p, err);
    if (p->len > 0 && csv_line(p) != TW_OK)
        return csv_replay(p, err);
    if (!p->have_header) {
        p->status = tw_error_set(&p->err, TW_EPARSE, 1, "", "empty file: no header line");
        return csv_replay(p, err);
    }
    if (p->raw.n == 0) {
        p->status = tw_error_set(&p->err, TW_EPARSE, p->header_line, "",
                                 "no samples after the header");
        return csv_replay(p, err);
    }
    *out = p->raw;
    out->time_absolute = p->time.kind == TK_EPOCH || p->time.kind == TK_ISO;
    trip_raw_init(&p->raw);
    /* Spent: later calls fail. */
    p->status = tw_error_set(&p->err, TW_EINVAL, 0, "", "CSV parser already finished");
    tw_error_clear(err);
    return TW_OK;
}

tw_status tripio_parse_csv(const char *data, size_t len, trip_raw *out, tw_error *err)
{
    tripio_csv *p = NULL;
    tw_status st;

    trip_raw_init(out);
    st = tripio_csv_new(&p);
    if (st != TW_OK) {
        tw_error_set(err, st, 0, "", "out of memory");
        goto out_free;
    }
    st = tripio_csv_feed(p, data, len, err);
    if (st != TW_OK)
        goto out_free;
    st = tripio_csv_finish(p, out, err);
out_free:
    tripio_csv_free(p);
    return st;
}

/* ---- JSON in ------------------------------------------------------------------ */

static long text_line(const char *data, size_t len, const char *at)
{
    long line = 1;
    size_t end = (at >= data && (size_t)(at - data) <= len) ? (size_t)(at - data) : len;
    for (size_t i = 0; i < end; i++)
        line += data[i] == '\n';
    return line;
}

/* Syntax error at `at` (cJSON's error position): its line, and the text there. */
static tw_status json_syntax_error(const char *data, size_t len, const char *at, tw_error *err,
                                   const char *why)
{
    size_t pos = (at >= data && (size_t)(at - data) <= len) ? (size_t)(at - data) : len;
    long line = text_line(data, len, data + pos);
    size_t show = pos, k = 0; /* cJSON points at len - 1 when the text ran out */
    while (show < len && (data[show] == ' ' || data[show] == '\t' || data[show] == '\n' ||
                          data[show] == '\r'))
        show++;
    while (show + k < len && k < 20 && data[show + k] >= ' ' && data[show + k] != 0x7f)
        k++;
    if (show >= len)
        return tw_error_set(err, TW_EPARSE, line, "",
                            "JSON syntax error at the end of the input%s", why);
    return tw_error_set(err, TW_EPARSE, line, "", "JSON syntax error near '%.*s'%s", (int)k,
                        data + show, why);
}

/* Copy a top-level string member (absent / null: ""); too long is an error. */
static tw_status json_meta_string(const cJSON *root, const char *key, char *dst, size_t size,
                                  tw_error *err)
{
    const cJSON *it = cJSON_GetObjectItem(root, key);
    dst[0] = '\0';
    if (!it || cJSON_IsNull(it))
        return TW_OK;
    if (!cJSON_IsString(it))
        return tw_error_set(err, TW_EPARSE, 0, key, "%s must be a string", key);
    size_t n = strlen(it->valuestring);
    if (n >= size)
        return tw_error_set(err, TW_ETOOBIG, 0, key, "%s is longer than %zu bytes", key,
                            size - 1);
    memcpy(dst, it->valuestring, n + 1);
    return TW_OK;
}

static tw_status json_meta(const cJSON *root, trip_meta *meta, tw_error *err)
{
    tw_status st = json_meta_string(root, "vehicle", meta->vehicle, sizeof meta->vehicle, err);
    if (st == TW_OK)
        st = json_meta_string(root, "label", meta->label, sizeof meta->label, err);
    if (st != TW_OK)
        return st;
    const cJSON *kg = cJSON_GetObjectItem(root, "payload_kg");
    meta->payload_kg = NAN;
    if (!kg || cJSON_IsNull(kg))
        return TW_OK;
    if (!cJSON_IsNumber(kg) || !isfinite(kg->valuedouble))
        return tw_error_set(err, TW_EPARSE, 0, "payload_kg", "payload_kg must be a finite number");
    meta->payload_kg = kg->valuedouble;
    return TW_OK;
}

/* One channel's array into r->ch[c] (r->n samples). */
static tw_status json_channel(trip_raw *r, int c, const cJSON *arr, time_state *ts,
                              tw_error *err)
{
    size_t i = 0;
    for (const cJSON *e = arr->child; e; e = e->next, i++) {
        value_loc loc = {(long)i + 1, channel_names[c], 1};
        double v = NAN;
        if (cJSON_IsNumber(e)) {
            v = e->valuedouble;
            if (!isfinite(v))
                return loc_error(err, TW_EPARSE, &loc, "value is out of range");
            if (c == TRIP_CH_TIME) {
                char shown[32];
                int k = snprintf(shown, sizeof shown, "%.17g", v);
                tw_status st = time_kind_check(ts, numeric_time_kind(v), &loc, shown,
                                               (size_t)k, err);
                if (st != TW_OK)
                    return st;
            }
        } else if (cJSON_IsNull(e)) {
            if (c == TRIP_CH_TIME)
                return loc_error(err, TW_EPARSE, &loc, "null time (time is required in every sample)");
        } else if (c == TRIP_CH_TIME && cJSON_IsString(e)) {
            const char *s = e->valuestring;
            size_t n = strlen(s);
            if (tripio_parse_iso8601(s, n, &v) != TW_OK)
                return loc_error(err, TW_EPARSE, &loc, "'%.*s%s' is not an ISO 8601 time",
                                 (int)(n > SHOW_MAX ? SHOW_MAX : n), s, n > SHOW_MAX ? "..." : "");
            tw_status st = time_kind_check(ts, TK_ISO, &loc, s, n, err);
            if (st != TW_OK)
                return st;
        } else {
            return loc_error(err, TW_EPARSE, &loc, "%s", c == TRIP_CH_TIME
                                 ? "must be a number or an ISO 8601 string"
                                 : "must be a number or null");
        }
        r->ch[c][i] = v;
    }
    return TW_OK;
}

tw_status tripio_parse_json(const char *data, size_t len, trip_raw *out, trip_meta *meta,
                            tw_error *err)
{
    const cJSON *cols[TRIP_CH_COUNT] = {0};
    const char *end = NULL;
    cJSON *root = NULL;
    time_state ts = {TK_NONE, 0};
    tw_status st = TW_OK;

    trip_raw_init(out);
    if (meta) {
        meta->vehicle[0] = '\0';
        meta->label[0] = '\0';
        meta->payload_kg = NAN;
    }
    if (!out || (!data && len))
        return tw_error_set(err, TW_EINVAL, 0, "", "tripio_parse_json: NULL argument");
    if (len == 0)
        return tw_error_set(err, TW_EPARSE, 1, "", "empty file");

    /* The Opts variant reports the error position through end rather than
     * only through cJSON's process-wide cJSON_GetErrorPtr. */
    root = cJSON_ParseWithLengthOpts(data, len, &end, 0);
    if (!root)
        return json_syntax_error(data, len, end, err, "");
    size_t tail = end ? (size_t)(end - data) : len;
    while (tail < len && (data[tail] == ' ' || data[tail] == '\t' || data[tail] == '\n' ||
                          data[tail] == '\r'))
        tail++;
    if (tail < len) {
        st = json_syntax_error(data, len, data + tail, err, " (text after the top-level value)");
        goto out_delete;
    }
    if (!cJSON_IsObject(root)) {
        st = tw_error_set(err, TW_EPARSE, 0, "", "the top level must be a JSON object");
        goto out_delete;
    }
    if (meta && (st = json_meta(root, meta, err)) != TW_OK)
        goto out_delete;

    const cJSON *samples = cJSON_GetObjectItem(root, "samples");
    if (!cJSON_IsObject(samples)) {
        st = tw_error_set(err, TW_EPARSE, 0, "samples",
                          samples ? "samples must be an object of arrays"
                                  : "missing \"samples\" object");
        goto out_delete;
    }
    unsigned present = 0;
    for (const cJSON *it = samples->child; it; it = it->next) {
        int c = it->string ? channel_lookup(it->string, strlen(it->string)) : -1;
        if (c < 0)
            continue;
        if (present & (1u << c)) {
            st = tw_error_set(err, TW_EPARSE, 0, channel_names[c], "duplicate column '%s'",
                              channel_names[c]);
            goto out_delete;
        }
        if (!cJSON_IsArray(it)) {
            st = tw_error_set(err, TW_EPARSE, 0, channel_names[c], "%s must be an array",
                              channel_names[c]);
            goto out_delete;
        }
        present |= 1u << c;
        cols[c] = it;
    }
    int miss = missing_required(present);
    if (miss >= 0) {
        st = missing_error(err, 0, miss);
        goto out_delete;
    }
    int n = cJSON_GetArraySize(cols[TRIP_CH_TIME]);
    if (n == 0) {
        st = tw_error_set(err, TW_EPARSE, 0, "time", "no samples");
        goto out_delete;
    }
    if ((size_t)n > TRIPIO_MAX_SAMPLES) {
        st = tw_error_set(err, TW_ETOOBIG, 0, "time", "more than %d samples",
                          TRIPIO_MAX_SAMPLES);
        goto out_delete;
    }
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        int m = cols[c] ? cJSON_GetArraySize(cols[c]) : n;
        if (m != n) {
            st = tw_error_set(err, TW_EPARSE, 0, channel_names[c],
                              "%s has %d values, time has %d", channel_names[c], m, n);
            goto out_delete;
        }
    }

    st = trip_raw_reserve(out, (size_t)n);
    for (int c = 0; c < TRIP_CH_COUNT && st == TW_OK; c++)
        if (cols[c])
            st = trip_raw_add_channel(out, (trip_channel)c);
    if (st != TW_OK) {
        tw_error_set(err, st, 0, "", "out of memory");
        goto out_free_raw;
    }
    out->n = (size_t)n;
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        if (cols[c] && (st = json_channel(out, c, cols[c], &ts, err)) != TW_OK)
            goto out_free_raw;
    }
    out->time_absolute = ts.kind == TK_EPOCH || ts.kind == TK_ISO;
    tw_error_clear(err);
    goto out_delete;

out_free_raw:
    trip_raw_free(out);
out_delete:
    cJSON_Delete(root);
    if (st != TW_OK && meta) {
        meta->vehicle[0] = '\0';
        meta->label[0] = '\0';
        meta->payload_kg = NAN;
    }
    return st;
}

/* ---- CSV out ------------------------------------------------------------------ */

#define WRITE_BUF 16384
#define WRITE_ROW_MAX 4096 /* a row: 9 cells of at most ~330 bytes (%.3f of 1e308) */

typedef struct csv_writer {
    tw_sink_fn sink;
    void *ctx;
    size_t len;
    int failed;
    char buf[WRITE_BUF];
} csv_writer;

static void writer_flush(csv_writer *w)
{
    if (!w->failed && w->len > 0 && w->sink(w->ctx, w->buf, w->len) != 0)
        w->failed = 1;
    w->len = 0;
}

static void writer_put(csv_writer *w, const char *s, size_t n)
{
    while (n > 0 && !w->failed) {
        if (w->len == WRITE_BUF)
            writer_flush(w);
        size_t k = WRITE_BUF - w->len < n ? WRITE_BUF - w->len : n;
        memcpy(w->buf + w->len, s, k);
        w->len += k;
        s += k;
        n -= k;
    }
}

/* "# text\n"; a line break inside text starts another comment line. */
static void writer_comment(csv_writer *w, const char *text)
{
    const char *s = text ? text : "";
    for (;;) {
        size_t k = strcspn(s, "\r\n");
        writer_put(w, "# ", 2);
        writer_put(w, s, k);
        writer_put(w, "\n", 1);
        s += k;
        if (*s == '\0')
            return;
        if (*s == '\r' && s[1] == '\n')
            s++;
        if (*++s == '\0')
            return;
    }
}

/* Decimals per channel: enough to round-trip what core/synth writes. */
static const int write_decimals[TRIP_CH_COUNT] = {
    [TRIP_CH_TIME] = 3,  [TRIP_CH_LAT] = 7,  [TRIP_CH_LON] = 7,
    [TRIP_CH_ALT] = 3,   [TRIP_CH_SPEED] = 4, [TRIP_CH_RPM] = 4,
    [TRIP_CH_VOLT] = 4,  [TRIP_CH_CURR] = 4,  [TRIP_CH_POWER] = 3,
};

tw_status tripio_write_csv(const trip_raw *r, const char *const *comments, size_t n_comments,
                           tw_sink_fn sink, void *ctx)
{
    if (!r || !sink || (n_comments > 0 && !comments))
        return TW_EINVAL;
    csv_writer *w = malloc(sizeof *w);
    if (!w)
        return TW_ENOMEM;
    w->sink = sink;
    w->ctx = ctx;
    w->len = 0;
    w->failed = 0;

    int first = 1;
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        if (!r->ch[c])
            continue;
        if (!first)
            writer_put(w, ",", 1);
        writer_put(w, channel_names[c], strlen(channel_names[c]));
        first = 0;
    }
    writer_put(w, "\n", 1);
    /* comments after the header: a reader that looks at the first line sees
     * the column names */
    for (size_t k = 0; k < n_comments; k++)
        writer_comment(w, comments[k]);

    for (size_t i = 0; i < r->n && !w->failed; i++) {
        if (WRITE_BUF - w->len < WRITE_ROW_MAX)
            writer_flush(w);
        char *row = w->buf + w->len;
        size_t len = 0;
        first = 1;
        for (int c = 0; c < TRIP_CH_COUNT; c++) {
            if (!r->ch[c])
                continue;
            if (!first)
                row[len++] = ',';
            first = 0;
            double v = r->ch[c][i];
            if (isfinite(v)) { /* NaN (missing) and infinities: empty cell */
                int k = snprintf(row + len, WRITE_ROW_MAX - len, "%.*f", write_decimals[c], v);
                if (k > 0) /* never truncates: see WRITE_ROW_MAX */
                    len += (size_t)k;
            }
        }
        row[len++] = '\n';
        w->len += len;
    }
    writer_flush(w);
    tw_status st = w->failed ? TW_EIO : TW_OK;
    free(w);
    return st;
}
