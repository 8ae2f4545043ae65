/*
 * test_tripio.c - Check suite for core/tripio: CSV (whole, chunked, byte by
 * byte), JSON, ISO 8601, the CSV writer and the trip_raw helpers.
 *
 * Every expected value is written out by hand; every error case asserts its
 * status, line and column. csv_parse_both() parses each text twice, in one
 * feed and in 1-byte feeds, and requires the same outcome.
 */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tripio.h"

#define TOL 1e-9

/* ---- helpers --------------------------------------------------------------- */

static tw_status csv_feed_chunks(const char *s, size_t len, size_t chunk, trip_raw *out,
                                 tw_error *err)
{
    tripio_csv *p = NULL;
    tw_status st = tripio_csv_new(&p);
    ck_assert_int_eq(st, TW_OK);
    for (size_t i = 0; i < len && st == TW_OK; i += chunk)
        st = tripio_csv_feed(p, s + i, len - i < chunk ? len - i : chunk, err);
    if (st == TW_OK)
        st = tripio_csv_finish(p, out, err);
    else
        trip_raw_init(out);
    tripio_csv_free(p);
    return st;
}

/* Same channels, same bits (NaN included), same lines. */
static void assert_raw_identical(const trip_raw *a, const trip_raw *b)
{
    ck_assert_uint_eq(a->n, b->n);
    ck_assert_int_eq(a->time_absolute, b->time_absolute);
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        ck_assert_int_eq(a->ch[c] != NULL, b->ch[c] != NULL);
        if (a->ch[c])
            ck_assert_int_eq(memcmp(a->ch[c], b->ch[c], a->n * sizeof(double)), 0);
    }
    ck_assert_int_eq(a->line != NULL, b->line != NULL);
    if (a->line)
        ck_assert_int_eq(memcmp(a->line, b->line, a->n * sizeof(long)), 0);
}

/* Parse s in one feed and in 1-byte feeds; both must agree. OUT *out. */
static tw_status csv_parse_both(const char *s, size_t len, trip_raw *out, tw_error *err)
{
    trip_raw bytewise;
    tw_error err1;
    tw_status st = tripio_parse_csv(s, len, out, err);
    tw_status st1 = csv_feed_chunks(s, len, 1, &bytewise, &err1);
    ck_assert_int_eq(st, st1);
    if (st == TW_OK) {
        assert_raw_identical(out, &bytewise);
    } else {
        ck_assert_int_eq(err->line, err1.line);
        ck_assert_str_eq(err->column, err1.column);
        ck_assert_str_eq(err->message, err1.message);
    }
    trip_raw_free(&bytewise);
    return st;
}

static trip_raw csv_ok(const char *s)
{
    trip_raw r;
    tw_error err;
    tw_status st = csv_parse_both(s, strlen(s), &r, &err);
    ck_assert_msg(st == TW_OK, "parse failed: line %ld column '%s': %s", err.line, err.column,
                  err.message);
    return r;
}

#define ASSERT_CSV_ERROR(text, st_, line_, col_, needle_)                                   \
    do {                                                                                     \
        trip_raw r_;                                                                         \
        tw_error e_;                                                                         \
        tw_status s_ = csv_parse_both((text), strlen(text), &r_, &e_);                       \
        ck_assert_int_eq(s_, (st_));                                                         \
        ck_assert_int_eq(e_.line, (line_));                                                  \
        ck_assert_str_eq(e_.column, (col_));                                                 \
        ck_assert_msg(strstr(e_.message, (needle_)) != NULL, "message '%s' lacks '%s'",     \
                      e_.message, (needle_));                                                \
        ck_assert_uint_eq(r_.n, 0);                                                          \
        trip_raw_free(&r_);                                                                  \
    } while (0)

#define ASSERT_JSON_ERROR(text, st_, line_, col_, needle_)                                  \
    do {                                                                                     \
        trip_raw r_;                                                                         \
        trip_meta m_;                                                                        \
        tw_error e_;                                                                         \
        tw_status s_ = tripio_parse_json((text), strlen(text), &r_, &m_, &e_);               \
        ck_assert_int_eq(s_, (st_));                                                         \
        ck_assert_int_eq(e_.line, (line_));                                                  \
        ck_assert_str_eq(e_.column, (col_));                                                 \
        ck_assert_msg(strstr(e_.message, (needle_)) != NULL, "message '%s' lacks '%s'",     \
                      e_.message, (needle_));                                                \
        ck_assert_uint_eq(r_.n, 0);                                                          \
        trip_raw_free(&r_);                                                                  \
    } while (0)

/* A sink that appends to a growing string. */
typedef struct strbuf {
    char *s;
    size_t len, cap;
    int fail_after; /* > 0: fail on that call */
    int calls;
} strbuf;

static int strbuf_sink(void *ctx, const char *data, size_t len)
{
    strbuf *b = ctx;
    if (b->fail_after > 0 && ++b->calls >= b->fail_after)
        return -1;
    if (b->len + len + 1 > b->cap) {
        size_t cap = (b->len + len + 1) * 2;
        char *p = realloc(b->s, cap);
        ck_assert_ptr_nonnull(p);
        b->s = p;
        b->cap = cap;
    }
    memcpy(b->s + b->len, data, len);
    b->len += len;
    b->s[b->len] = '\0';
    return 0;
}

/* ---- CSV: accepted input --------------------------------------------------- */

START_TEST(csv_all_columns)
{
    trip_raw r = csv_ok("time,lat,lon,alt_m,speed_kmh,motor_rpm,bat_voltage_v,bat_current_a,"
                        "bat_power_w\n"
                        "0,48.1372,11.5756,519.5,12.25,830,72.1,15.5,1117.55\n"
                        "1.5,48.1373,11.5757,519.75,13,900.5,72,-2.25,-162\n");
    ck_assert_uint_eq(r.n, 2);
    ck_assert_int_eq(r.time_absolute, 0);
    for (int c = 0; c < TRIP_CH_COUNT; c++)
        ck_assert_ptr_nonnull(r.ch[c]);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][1], 1.5, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_LAT][0], 48.1372, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_LON][1], 11.5757, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_ALT][1], 519.75, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][0], 12.25, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_RPM][1], 900.5, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_VOLT][0], 72.1, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_CURR][1], -2.25, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_POWER][0], 1117.55, TOL);
    ck_assert_int_eq(r.line[0], 2);
    ck_assert_int_eq(r.line[1], 3);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_header_case_trim_unknown)
{
    /* Names trimmed and case-insensitive; "note" and "" are unknown and their
     * cells are never read (so "abc" is fine there). */
    trip_raw r = csv_ok(" Time ,\tSPEED_KMH ,note,, Bat_Current_A\n"
                        "0, 10.5 ,abc,x,3\n");
    ck_assert_uint_eq(r.n, 1);
    ck_assert_ptr_nonnull(r.ch[TRIP_CH_TIME]);
    ck_assert_ptr_nonnull(r.ch[TRIP_CH_SPEED]);
    ck_assert_ptr_nonnull(r.ch[TRIP_CH_CURR]);
    ck_assert_ptr_null(r.ch[TRIP_CH_LAT]);
    ck_assert_ptr_null(r.ch[TRIP_CH_LON]);
    ck_assert_ptr_null(r.ch[TRIP_CH_VOLT]); /* current without voltage: accepted */
    ck_assert_ptr_null(r.ch[TRIP_CH_POWER]);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][0], 10.5, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_CURR][0], 3.0, TOL);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_comments_blank_lines)
{
    trip_raw r = csv_ok("# exported by logger 1.2\n"  /* 1 */
                        "\n"                          /* 2 */
                        "   # indented comment\n"     /* 3 */
                        "time,motor_rpm\n"            /* 4 */
                        "0,100\n"                     /* 5 */
                        " \t \n"                      /* 6 */
                        "#time,motor_rpm\n"           /* 7 */
                        "1,200\n"                     /* 8 */
                        "\n");                        /* 9 */
    ck_assert_uint_eq(r.n, 2);
    ck_assert_int_eq(r.line[0], 5);
    ck_assert_int_eq(r.line[1], 8);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_RPM][1], 200.0, TOL);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_crlf_bom_cr)
{
    trip_raw r = csv_ok("\xEF\xBB\xBFtime,speed_kmh\r\n0,1\r\n\r\n2,3\r\n");
    ck_assert_uint_eq(r.n, 2);
    ck_assert_ptr_nonnull(r.ch[TRIP_CH_TIME]); /* BOM not part of the first name */
    ck_assert_int_eq(r.line[0], 2);
    ck_assert_int_eq(r.line[1], 4);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][1], 3.0, TOL);
    trip_raw_free(&r);

    /* Old Mac line ends: lone CR. */
    r = csv_ok("time,speed_kmh\r0,1\r2,3");
    ck_assert_uint_eq(r.n, 2);
    ck_assert_int_eq(r.line[1], 3);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_quoted_cells)
{
    trip_raw r = csv_ok("\"time\", \"Speed_kmh\" ,\"note\"\n"
                        "\"0\",\" 2.5 \",\"a, b\"\n"
                        "1,\"\",\"say \"\"hi\"\"\"\n");
    ck_assert_uint_eq(r.n, 2);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][0], 2.5, TOL);
    ck_assert(isnan(r.ch[TRIP_CH_SPEED][1])); /* "" is an empty cell */
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_empty_cells_are_nan)
{
    trip_raw r = csv_ok("time,lat,lon,bat_voltage_v\n"
                        "0,,11.5,\n"
                        "1,48.5, ,72\n");
    ck_assert(isnan(r.ch[TRIP_CH_LAT][0]));
    ck_assert(isnan(r.ch[TRIP_CH_VOLT][0]));
    ck_assert(isnan(r.ch[TRIP_CH_LON][1]));
    ck_assert_double_eq_tol(r.ch[TRIP_CH_LON][0], 11.5, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_VOLT][1], 72.0, TOL);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_numbers)
{
    trip_raw r = csv_ok("time,speed_kmh\n"
                        " 1e1 ,+.5\n"
                        "-2.5E-1,  7  \n"
                        "3,1e-400\n"); /* underflow to 0 is fine */
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][0], 10.0, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][0], 0.5, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][1], -0.25, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][1], 7.0, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][2], 0.0, TOL);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_last_line_without_newline_and_unsorted)
{
    trip_raw r = csv_ok("time,speed_kmh\n5,1\n2,2\n9,3");
    ck_assert_uint_eq(r.n, 3);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][0], 5.0, TOL); /* order kept */
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][1], 2.0, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][2], 3.0, TOL);
    ck_assert_int_eq(r.line[2], 4);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_chunked_equals_whole)
{
    const char *s = "\xEF\xBB\xBF# comment\r\n"
                    "Time,LAT,lon,alt_m,\"speed_kmh\",bat_voltage_v,bat_current_a,x\r\n"
                    "0,48.1,11.5,500,10,72,5,\"q,q\"\r\n"
                    "\r\n"
                    "1,48.2,11.6,,11,71.5,,z\n"
                    "# mid\r"
                    "2,48.3,11.7,502,12.5,71,-1.5,\r\n"
                    "3,48.4,11.8,503,13,70.5,2,w";
    size_t len = strlen(s);
    trip_raw whole, part;
    tw_error err;
    ck_assert_int_eq(tripio_parse_csv(s, len, &whole, &err), TW_OK);
    ck_assert_uint_eq(whole.n, 4);
    ck_assert_int_eq(whole.line[0], 3);
    ck_assert_int_eq(whole.line[1], 5);
    ck_assert_int_eq(whole.line[2], 7);
    ck_assert_int_eq(whole.line[3], 8);
    ck_assert(isnan(whole.ch[TRIP_CH_ALT][1]));
    ck_assert_double_eq_tol(whole.ch[TRIP_CH_CURR][2], -1.5, TOL);
    ck_assert_double_eq_tol(whole.ch[TRIP_CH_VOLT][3], 70.5, TOL);
    for (size_t chunk = 1; chunk <= 17; chunk++) {
        ck_assert_int_eq(csv_feed_chunks(s, len, chunk, &part, &err), TW_OK);
        assert_raw_identical(&whole, &part);
        trip_raw_free(&part);
    }
    trip_raw_free(&whole);
}
END_TEST

START_TEST(csv_max_line_and_columns_accepted)
{
    /* A row of exactly TRIPIO_MAX_LINE bytes (newline excluded). */
    size_t len = strlen("time,speed_kmh,note\n") + TRIPIO_MAX_LINE + 1;
    char *s = malloc(len + 1);
    ck_assert_ptr_nonnull(s);
    size_t h = (size_t)snprintf(s, len + 1, "time,speed_kmh,note\n0,1,");
    memset(s + h, 'a', len - 1 - h);
    s[len - 1] = '\n';
    s[len] = '\0';
    trip_raw r = csv_ok(s);
    ck_assert_uint_eq(r.n, 1);
    trip_raw_free(&r);
    free(s);

    /* TRIPIO_MAX_COLUMNS columns: time, speed_kmh and 254 unknown. */
    char hdr[4096], row[4096];
    size_t hl = (size_t)snprintf(hdr, sizeof hdr, "time,speed_kmh");
    size_t rl = (size_t)snprintf(row, sizeof row, "0,1");
    for (int k = 2; k < TRIPIO_MAX_COLUMNS; k++) {
        hl += (size_t)snprintf(hdr + hl, sizeof hdr - hl, ",c%d", k);
        rl += (size_t)snprintf(row + rl, sizeof row - rl, ",");
    }
    char text[8200];
    snprintf(text, sizeof text, "%s\n%s\n", hdr, row);
    r = csv_ok(text);
    ck_assert_uint_eq(r.n, 1);
    trip_raw_free(&r);
}
END_TEST

/* ---- CSV: time kinds ------------------------------------------------------- */

START_TEST(csv_time_epoch)
{
    trip_raw r = csv_ok("time,speed_kmh\n1772435704,1\n1772435705.5,2\n");
    ck_assert_int_eq(r.time_absolute, 1);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][0], 1772435704.0, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][1], 1772435705.5, 1e-6);
    trip_raw_free(&r);

    /* 99999999 < 1e8: relative; 1e8 exactly: epoch. */
    r = csv_ok("time,speed_kmh\n99999999,1\n");
    ck_assert_int_eq(r.time_absolute, 0);
    trip_raw_free(&r);
    r = csv_ok("time,speed_kmh\n100000000,1\n");
    ck_assert_int_eq(r.time_absolute, 1);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_time_iso)
{
    /* 2026-03-02: 56 years after 1970 with 14 leap days (1972..2024) = 20454
     * days, + 31 (Jan) + 28 (Feb) + 1 = 20514 days = 1772409600 s; 07:15:04 =
     * 26104 s: 1772435704. */
    trip_raw r = csv_ok("time,speed_kmh\n"
                        "2026-03-02T07:15:04Z,1\n"
                        "2026-03-02T09:15:05+02:00,2\n"   /* 07:15:05Z */
                        "2026-03-02T09:15:06+0200,3\n"    /* 07:15:06Z */
                        "2026-03-01T23:15:07-08:00,4\n"   /* next day 07:15:07Z */
                        "2026-03-02T07:15:08.250,5\n"     /* no offset: UTC */
                        "\"2026-03-02 07:15:09z\",6\n");
    ck_assert_int_eq(r.time_absolute, 1);
    ck_assert_uint_eq(r.n, 6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][0], 1772435704.0, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][1], 1772435705.0, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][2], 1772435706.0, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][3], 1772435707.0, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][4], 1772435708.25, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][5], 1772435709.0, 1e-6);
    trip_raw_free(&r);
}
END_TEST

START_TEST(iso8601_parse)
{
    double t = 0;
    ck_assert_int_eq(tripio_parse_iso8601("1970-01-01T00:00:00Z", 20, &t), TW_OK);
    ck_assert_double_eq_tol(t, 0.0, TOL);
    ck_assert_int_eq(tripio_parse_iso8601("1969-12-31T23:59:59Z", 20, &t), TW_OK);
    ck_assert_double_eq_tol(t, -1.0, TOL);
    /* 2024-02-29: 54 years, 13 leap days (1972..2020) = 19723 days, + 31 + 28
     * = 19782 days * 86400 = 1709164800. */
    ck_assert_int_eq(tripio_parse_iso8601("2024-02-29T00:00:00Z", 20, &t), TW_OK);
    ck_assert_double_eq_tol(t, 1709164800.0, TOL);
    /* 2000-03-01: 30 years, 7 leap days (1972..1996) = 10957, + 31 + 29 = 11017
     * days = 951868800 s (2000 is a leap year: divisible by 400). */
    ck_assert_int_eq(tripio_parse_iso8601("2000-03-01T00:00:00+00:00", 25, &t), TW_OK);
    ck_assert_double_eq_tol(t, 951868800.0, TOL);
    /* -05:30 adds 5.5 h: 1772435704 + 19800. */
    ck_assert_int_eq(tripio_parse_iso8601("2026-03-02T07:15:04-05:30", 25, &t), TW_OK);
    ck_assert_double_eq_tol(t, 1772455504.0, TOL);
    ck_assert_int_eq(tripio_parse_iso8601("2026-03-02T07:15:04+01", 22, &t), TW_OK);
    ck_assert_double_eq_tol(t, 1772432104.0, TOL);
    ck_assert_int_eq(tripio_parse_iso8601("2026-03-02T07:15:04,5Z", 22, &t), TW_OK);
    ck_assert_double_eq_tol(t, 1772435704.5, 1e-6);
    ck_assert_int_eq(tripio_parse_iso8601("2026-03-02T07:15:04.123456789123Z", 33, &t), TW_OK);
    ck_assert_double_eq_tol(t, 1772435704.123456789, 1e-6);
    /* The length bounds the text: the trailing 'X' is not looked at. */
    ck_assert_int_eq(tripio_parse_iso8601("2026-03-02T07:15:04ZX", 20, &t), TW_OK);

    static const char *const bad[] = {
        "2026-03-02",                 /* no time */
        "2026-03-02T07:15",           /* no seconds */
        "2026-02-29T00:00:00Z",       /* 2026 is not a leap year */
        "1900-02-29T00:00:00Z",       /* nor is 1900 */
        "2026-04-31T00:00:00Z",
        "2026-13-01T00:00:00Z",
        "2026-00-01T00:00:00Z",
        "2026-03-00T00:00:00Z",
        "2026-03-02T24:00:00Z",
        "2026-03-02T07:60:00Z",
        "2026-03-02T07:15:60Z",
        "2026-03-02T07:15:04.Z",
        "2026-03-02T07:15:04+2",
        "2026-03-02T07:15:04+02:0",
        "2026-03-02T07:15:04+24:00",
        "2026-03-02T07:15:04Zjunk",
        "2026-3-02T07:15:04Z",
        "26-03-02T07:15:04Z",
        "2026-03-02X07:15:04Z",
        "",
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
        ck_assert_msg(tripio_parse_iso8601(bad[i], strlen(bad[i]), &t) == TW_EPARSE,
                      "accepted '%s'", bad[i]);
}
END_TEST

START_TEST(iso8601_format)
{
    char buf[32];
    tripio_format_iso8601(1772435704.9, buf, sizeof buf); /* whole seconds: floor */
    ck_assert_str_eq(buf, "2026-03-02T07:15:04Z");
    tripio_format_iso8601(0.0, buf, sizeof buf);
    ck_assert_str_eq(buf, "1970-01-01T00:00:00Z");
    tripio_format_iso8601(-0.5, buf, sizeof buf);
    ck_assert_str_eq(buf, "1969-12-31T23:59:59Z");
    tripio_format_iso8601(1709164800.0 - 1.0, buf, sizeof buf);
    ck_assert_str_eq(buf, "2024-02-28T23:59:59Z");
    tripio_format_iso8601(1709164800.0 + 86400.0, buf, sizeof buf);
    ck_assert_str_eq(buf, "2024-03-01T00:00:00Z");
    tripio_format_iso8601(NAN, buf, sizeof buf);
    ck_assert_str_eq(buf, "");
    /* Round trip over a spread of instants, one every ~37 days from 1900. */
    for (double t = -2208988800.0; t < 4102444800.0; t += 3200000.5) {
        double back = 0;
        tripio_format_iso8601(t, buf, sizeof buf);
        ck_assert_int_eq(tripio_parse_iso8601(buf, strlen(buf), &back), TW_OK);
        ck_assert_double_eq_tol(back, floor(t), TOL);
    }
}
END_TEST

/* ---- CSV: errors ----------------------------------------------------------- */

START_TEST(csv_error_not_a_number_line17)
{
    char text[2048];
    size_t len = (size_t)snprintf(text, sizeof text,
                                  "# trip 42\n# logger v3\ntime,speed_kmh,bat_current_a\n");
    for (int i = 0; i < 13; i++) /* lines 4..16 */
        len += (size_t)snprintf(text + len, sizeof text - len, "%d,10,5\n", i);
    snprintf(text + len, sizeof text - len, "13,10,x\n14,10,5\n"); /* line 17 */
    ASSERT_CSV_ERROR(text, TW_EPARSE, 17, "bat_current_a",
                     "column bat_current_a: 'x' is not a number");
}
END_TEST

START_TEST(csv_error_bad_numbers)
{
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1.5abc\n", TW_EPARSE, 2, "speed_kmh", "not a number");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,0x10\n", TW_EPARSE, 2, "speed_kmh", "not a number");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1 2\n", TW_EPARSE, 2, "speed_kmh", "not a number");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1\n1,NaN\n", TW_EPARSE, 3, "speed_kmh",
                     "NaN and infinity are not allowed");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,-inf\n", TW_EPARSE, 2, "speed_kmh", "NaN and infinity");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,Infinity\n", TW_EPARSE, 2, "speed_kmh",
                     "NaN and infinity");
    ASSERT_CSV_ERROR("time,speed_kmh\nnan,1\n", TW_EPARSE, 2, "time", "NaN and infinity");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1e999\n", TW_EPARSE, 2, "speed_kmh", "out of range");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,\"1\"x\n", TW_EPARSE, 2, "speed_kmh",
                     "column speed_kmh: malformed quoted cell");
    ASSERT_CSV_ERROR("time,note,speed_kmh\n0,\"a\"b,1\n", TW_EPARSE, 2, "",
                     "cell 2: malformed quoted cell");
    ASSERT_CSV_ERROR("\"time\"x,speed_kmh\n", TW_EPARSE, 1, "",
                     "header column 1: malformed quoted cell");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,\"1\n", TW_EPARSE, 2, "speed_kmh",
                     "malformed quoted cell");
    /* A long cell is quoted in the message only up to 40 bytes. */
    ASSERT_CSV_ERROR("time,speed_kmh\n0,aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa\n",
                     TW_EPARSE, 2, "speed_kmh",
                     "'aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa...' is not a number");
}
END_TEST

START_TEST(csv_error_time)
{
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1\n,2\n", TW_EPARSE, 3, "time", "empty time");
    ASSERT_CSV_ERROR("time,speed_kmh\nnoon,1\n", TW_EPARSE, 2, "time",
                     "'noon' is not a number or an ISO 8601 time");
    ASSERT_CSV_ERROR("time,speed_kmh\n2026-02-30T00:00:00Z,1\n", TW_EPARSE, 2, "time",
                     "not a number or an ISO 8601 time");
    /* Mixing kinds: the message names the line that set the kind. */
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1\n# c\n2026-03-02T07:15:04Z,2\n", TW_EPARSE, 4, "time",
                     "is an ISO 8601 time, but line 2 has relative seconds");
    ASSERT_CSV_ERROR("time,speed_kmh\n2026-03-02T07:15:04Z,1\n5,2\n", TW_EPARSE, 3, "time",
                     "mixed time kinds");
    ASSERT_CSV_ERROR("time,speed_kmh\n1772435704,1\n5,2\n", TW_EPARSE, 3, "time",
                     "'5' is relative seconds, but line 2 has Unix epoch seconds");
    ASSERT_CSV_ERROR("time,speed_kmh\n1772435704,1\n2026-03-02T07:15:04Z,2\n", TW_EPARSE, 3,
                     "time", "mixed time kinds");
}
END_TEST

START_TEST(csv_error_ragged)
{
    ASSERT_CSV_ERROR("time,speed_kmh,motor_rpm\n0,1,2\n1,2\n", TW_EPARSE, 3, "",
                     "2 cells, the header has 3");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1\n5\n", TW_EPARSE, 3, "", "1 cell, the header has 2");
    ASSERT_CSV_ERROR("# c\ntime,speed_kmh\n0,1,2\n", TW_EPARSE, 3, "",
                     "more than 2 cells, the header has 2");
    ASSERT_CSV_ERROR("time,speed_kmh\n0,1,\n", TW_EPARSE, 2, "", "the header has 2");
}
END_TEST

START_TEST(csv_error_missing_required)
{
    ASSERT_CSV_ERROR("# c\n\nspeed_kmh,lat,lon\n1,2,3\n", TW_EPARSE, 3, "time",
                     "missing required column 'time'");
    ASSERT_CSV_ERROR("time,lat,alt_m\n0,1,2\n", TW_EPARSE, 1, "lon",
                     "missing required column 'lon'");
    ASSERT_CSV_ERROR("time,bat_current_a\n0,1\n", TW_EPARSE, 1, "lat",
                     "missing required column 'lat'");
    /* motor_rpm (or speed_kmh) stands in for lat/lon. */
    trip_raw r = csv_ok("time,motor_rpm\n0,1\n");
    ck_assert_uint_eq(r.n, 1);
    trip_raw_free(&r);
    r = csv_ok("time,lat,lon\n0,48,11\n");
    ck_assert_uint_eq(r.n, 1);
    trip_raw_free(&r);
    /* Reported at the header, before any row is looked at. */
    ASSERT_CSV_ERROR("lat,lon\nx,y\n", TW_EPARSE, 1, "time", "missing required column");
}
END_TEST

START_TEST(csv_error_empty_and_no_samples)
{
    ASSERT_CSV_ERROR("", TW_EPARSE, 1, "", "empty file");
    ASSERT_CSV_ERROR("\xEF\xBB\xBF", TW_EPARSE, 1, "", "empty file");
    ASSERT_CSV_ERROR("# only\n\n  \n", TW_EPARSE, 1, "", "empty file");
    ASSERT_CSV_ERROR("time,speed_kmh\n", TW_EPARSE, 1, "", "no samples");
    ASSERT_CSV_ERROR("time,speed_kmh", TW_EPARSE, 1, "", "no samples");
    ASSERT_CSV_ERROR("# a\n# b\ntime,speed_kmh\n\n# end\n", TW_EPARSE, 3, "", "no samples");
}
END_TEST

START_TEST(csv_error_duplicate_column)
{
    ASSERT_CSV_ERROR("# c\ntime,speed_kmh, TIME \n0,1,2\n", TW_EPARSE, 2, "time",
                     "duplicate column 'time' (columns 1 and 3)");
    /* Unknown columns may repeat. */
    trip_raw r = csv_ok("time,speed_kmh,x,x\n0,1,2,3\n");
    ck_assert_uint_eq(r.n, 1);
    trip_raw_free(&r);
}
END_TEST

START_TEST(csv_error_line_too_long)
{
    size_t len = strlen("time,speed_kmh\n") + TRIPIO_MAX_LINE + 2;
    char *s = malloc(len + 1);
    ck_assert_ptr_nonnull(s);
    size_t h = (size_t)snprintf(s, len + 1, "time,speed_kmh\n");
    memset(s + h, '1', len - 1 - h); /* TRIPIO_MAX_LINE + 1 bytes */
    s[len - 1] = '\n';
    s[len] = '\0';
    ASSERT_CSV_ERROR(s, TW_ETOOBIG, 2, "", "line longer than 65536 bytes");
    /* Also without a final newline, and on a comment line. */
    s[len - 1] = '1';
    ASSERT_CSV_ERROR(s, TW_ETOOBIG, 2, "", "line longer");
    s[h] = '#';
    ASSERT_CSV_ERROR(s, TW_ETOOBIG, 2, "", "line longer");
    free(s);
}
END_TEST

START_TEST(csv_error_too_many_columns)
{
    char text[8192];
    size_t len = (size_t)snprintf(text, sizeof text, "# c\ntime,speed_kmh");
    for (int k = 2; k <= TRIPIO_MAX_COLUMNS; k++) /* 257 columns */
        len += (size_t)snprintf(text + len, sizeof text - len, ",c%d", k);
    snprintf(text + len, sizeof text - len, "\n0,1\n");
    ASSERT_CSV_ERROR(text, TW_ETOOBIG, 2, "", "too many columns (more than 256)");
}
END_TEST

START_TEST(csv_error_too_many_samples)
{
    /* Stream TRIPIO_MAX_SAMPLES + 1 rows "0\n".."0\n" under "time,motor_rpm"
     * in 64 KiB chunks: the parser never holds more than a line of text. */
    enum { ROW = 4, PER_CHUNK = 16384 };
    char *chunk = malloc(ROW * PER_CHUNK);
    ck_assert_ptr_nonnull(chunk);
    for (int i = 0; i < PER_CHUNK; i++)
        memcpy(chunk + i * ROW, "0,1\n", ROW);
    tripio_csv *p = NULL;
    tw_error err;
    ck_assert_int_eq(tripio_csv_new(&p), TW_OK);
    ck_assert_int_eq(tripio_csv_feed(p, "time,motor_rpm\n", 15, &err), TW_OK);
    long rows = 0;
    tw_status st = TW_OK;
    while (st == TW_OK && rows <= TRIPIO_MAX_SAMPLES) {
        long k = TRIPIO_MAX_SAMPLES + 1 - rows < PER_CHUNK ? TRIPIO_MAX_SAMPLES + 1 - rows
                                                            : PER_CHUNK;
        st = tripio_csv_feed(p, chunk, (size_t)k * ROW, &err);
        rows += k;
    }
    ck_assert_int_eq(st, TW_ETOOBIG);
    ck_assert_int_eq(err.line, TRIPIO_MAX_SAMPLES + 2); /* header is line 1 */
    ck_assert_str_eq(err.column, "");
    ck_assert_ptr_nonnull(strstr(err.message, "more than 5000000 samples"));
    trip_raw r;
    ck_assert_int_eq(tripio_csv_finish(p, &r, &err), TW_ETOOBIG);
    tripio_csv_free(p);
    free(chunk);
}
END_TEST

START_TEST(csv_error_is_sticky_and_finish_spends)
{
    tripio_csv *p = NULL;
    tw_error err, again;
    trip_raw r;
    ck_assert_int_eq(tripio_csv_new(&p), TW_OK);
    ck_assert_int_eq(tripio_csv_feed(p, "time,speed_kmh\n0,x\n", 19, &err), TW_EPARSE);
    ck_assert_int_eq(tripio_csv_feed(p, "1,2\n", 4, &again), TW_EPARSE);
    ck_assert_int_eq(again.line, 2);
    ck_assert_str_eq(again.column, "speed_kmh");
    ck_assert_str_eq(again.message, err.message);
    ck_assert_int_eq(tripio_csv_finish(p, &r, &again), TW_EPARSE);
    ck_assert_int_eq(again.line, 2);
    ck_assert_uint_eq(r.n, 0);
    tripio_csv_free(p);

    ck_assert_int_eq(tripio_csv_new(&p), TW_OK);
    ck_assert_int_eq(tripio_csv_feed(p, "time,speed_kmh\n0,1", 18, &err), TW_OK);
    ck_assert_int_eq(tripio_csv_finish(p, &r, &err), TW_OK);
    ck_assert_uint_eq(r.n, 1);
    trip_raw_free(&r);
    ck_assert_int_eq(tripio_csv_feed(p, "1,2\n", 4, &err), TW_EINVAL);
    ck_assert_int_eq(tripio_csv_finish(p, &r, &err), TW_EINVAL);
    tripio_csv_free(p);
    tripio_csv_free(NULL);
}
END_TEST

/* ---- JSON -------------------------------------------------------------------- */

START_TEST(json_happy_path)
{
    const char *s = "{\"vehicle\": \"roam-air-7\", \"payload_kg\": 85, \"label\": \"commute\",\n"
                    " \"extra\": [1, 2],\n"
                    " \"samples\": {\n"
                    "  \"Time\": [\"2026-03-02T07:15:04Z\", \"2026-03-02T09:15:05+02:00\", "
                    "\"2026-03-02T07:15:06.5Z\"],\n"
                    "  \"lat\": [48.1, null, 48.3], \"LON\": [11.5, 11.6, 11.7],\n"
                    "  \"bat_current_a\": [5, -1.25, null], \"unknown\": \"whatever\"}}";
    trip_raw r;
    trip_meta m;
    tw_error err;
    ck_assert_int_eq(tripio_parse_json(s, strlen(s), &r, &m, &err), TW_OK);
    ck_assert_str_eq(m.vehicle, "roam-air-7");
    ck_assert_str_eq(m.label, "commute");
    ck_assert_double_eq_tol(m.payload_kg, 85.0, TOL);
    ck_assert_uint_eq(r.n, 3);
    ck_assert_int_eq(r.time_absolute, 1);
    ck_assert_ptr_null(r.line);
    ck_assert_ptr_null(r.ch[TRIP_CH_SPEED]);
    ck_assert_ptr_null(r.ch[TRIP_CH_VOLT]);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][0], 1772435704.0, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][1], 1772435705.0, 1e-6);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][2], 1772435706.5, 1e-6);
    ck_assert(isnan(r.ch[TRIP_CH_LAT][1]));
    ck_assert_double_eq_tol(r.ch[TRIP_CH_LON][2], 11.7, TOL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_CURR][1], -1.25, TOL);
    ck_assert(isnan(r.ch[TRIP_CH_CURR][2]));
    trip_raw_free(&r);

    /* No metadata, relative numeric time, meta pointer NULL allowed. */
    const char *t = "{\"samples\": {\"time\": [0, 1.5], \"speed_kmh\": [10, 12]}}";
    ck_assert_int_eq(tripio_parse_json(t, strlen(t), &r, &m, &err), TW_OK);
    ck_assert_str_eq(m.vehicle, "");
    ck_assert_str_eq(m.label, "");
    ck_assert(isnan(m.payload_kg));
    ck_assert_int_eq(r.time_absolute, 0);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][1], 1.5, TOL);
    trip_raw_free(&r);
    ck_assert_int_eq(tripio_parse_json(t, strlen(t), &r, NULL, &err), TW_OK);
    ck_assert_uint_eq(r.n, 2);
    trip_raw_free(&r);
}
END_TEST

START_TEST(json_errors)
{
    ASSERT_JSON_ERROR("", TW_EPARSE, 1, "", "empty file");
    ASSERT_JSON_ERROR("{\n \"samples\": {\n  \"time\": [1, 2,]\n }\n}", TW_EPARSE, 3, "",
                      "JSON syntax error near ']'");
    /* Ran out of text: cJSON points at the last byte (the final newline), so
     * the line is that of the last content. */
    ASSERT_JSON_ERROR("{\"samples\":\n {\"time\": [1,\n", TW_EPARSE, 2, "",
                      "JSON syntax error at the end of the input");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0], \"speed_kmh\": [1]}}\n\nx", TW_EPARSE, 3, "",
                      "JSON syntax error near 'x' (text after the top-level value)");
    ASSERT_JSON_ERROR("[1, 2]", TW_EPARSE, 0, "", "must be a JSON object");
    ASSERT_JSON_ERROR("{\"vehicle\": \"v\"}", TW_EPARSE, 0, "samples", "missing \"samples\"");
    ASSERT_JSON_ERROR("{\"samples\": [1]}", TW_EPARSE, 0, "samples", "must be an object");
    ASSERT_JSON_ERROR("{\"samples\": {\"speed_kmh\": [1]}}", TW_EPARSE, 0, "time",
                      "missing required column 'time'");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0], \"lat\": [1]}}", TW_EPARSE, 0, "lon",
                      "missing required column 'lon'");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [], \"speed_kmh\": []}}", TW_EPARSE, 0, "time",
                      "no samples");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0, 1, 2], \"speed_kmh\": [1, 2]}}", TW_EPARSE, 0,
                      "speed_kmh", "speed_kmh has 2 values, time has 3");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0, 1], \"speed_kmh\": 5}}", TW_EPARSE, 0,
                      "speed_kmh", "must be an array");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0], \"TIME\": [1], \"speed_kmh\": [1]}}",
                      TW_EPARSE, 0, "time", "duplicate column");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0, 1, 2], \"speed_kmh\": [1, 2, \"3\"]}}",
                      TW_EPARSE, 3, "speed_kmh", "sample 3, column speed_kmh: must be a number");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0, true], \"speed_kmh\": [1, 2]}}", TW_EPARSE, 2,
                      "time", "must be a number or an ISO 8601 string");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0, null], \"speed_kmh\": [1, 2]}}", TW_EPARSE, 2,
                      "time", "null time");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0, 1], \"speed_kmh\": [1, 1e999]}}", TW_EPARSE,
                      2, "speed_kmh", "out of range");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [\"2026-03-02T07:15:04Z\", \"soon\"], "
                      "\"speed_kmh\": [1, 2]}}",
                      TW_EPARSE, 2, "time", "'soon' is not an ISO 8601 time");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [0, 1, \"2026-03-02T07:15:04Z\"], "
                      "\"speed_kmh\": [1, 2, 3]}}",
                      TW_EPARSE, 3, "time", "is an ISO 8601 time, but sample 1 has relative seconds");
    ASSERT_JSON_ERROR("{\"samples\": {\"time\": [1772435704, 5], \"speed_kmh\": [1, 2]}}",
                      TW_EPARSE, 2, "time", "'5' is relative seconds");
    ASSERT_JSON_ERROR("{\"payload_kg\": \"85\", \"samples\": {\"time\": [0], \"speed_kmh\": [1]}}",
                      TW_EPARSE, 0, "payload_kg", "payload_kg must be a finite number");
    ASSERT_JSON_ERROR("{\"vehicle\": 7, \"samples\": {\"time\": [0], \"speed_kmh\": [1]}}",
                      TW_EPARSE, 0, "vehicle", "vehicle must be a string");
    ASSERT_JSON_ERROR("{\"vehicle\": \"0123456789012345678901234567890123456789012345678901234"
                      "567890123\", \"samples\": {\"time\": [0], \"speed_kmh\": [1]}}",
                      TW_ETOOBIG, 0, "vehicle", "longer than 63 bytes");
}
END_TEST

START_TEST(inputs_need_no_terminator)
{
    /* Exact-size heap copies: under ASan any read past len would fault. */
    const char *csv = "time,speed_kmh\n0,1.5";
    const char *json = "{\"samples\": {\"time\": [0, 1], \"speed_kmh\": [1.5, 2]}}";
    char *c = malloc(strlen(csv)), *j = malloc(strlen(json));
    ck_assert_ptr_nonnull(c);
    ck_assert_ptr_nonnull(j);
    memcpy(c, csv, strlen(csv));
    memcpy(j, json, strlen(json));
    trip_raw r;
    tw_error err;
    ck_assert_int_eq(tripio_parse_csv(c, strlen(csv), &r, &err), TW_OK);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][0], 1.5, TOL);
    trip_raw_free(&r);
    ck_assert_int_eq(tripio_parse_json(j, strlen(json), &r, NULL, &err), TW_OK);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_SPEED][1], 2.0, TOL);
    trip_raw_free(&r);
    /* Truncated JSON: a syntax error, not a read past the end. */
    ck_assert_int_eq(tripio_parse_json(j, strlen(json) - 2, &r, NULL, &err), TW_EPARSE);
    free(c);
    free(j);
}
END_TEST

/* ---- CSV out ------------------------------------------------------------------ */

START_TEST(write_csv_format_and_round_trip)
{
    /* Values as the generator writes them: already rounded to the decimals. */
    static const double time_s[3] = {0.0, 1.0, 2.125};
    static const double lat[3] = {48.1372841, 48.1373012, -0.0000001};
    static const double lon[3] = {11.5756123, 11.5757, 179.9999999};
    static const double alt[3] = {519.25, 519.125, -3.5};
    static const double speed[3] = {0.0, 12.3456, 99.9999};
    static const double volt[3] = {72.1234, 71.9, NAN};
    static const double power[3] = {1117.555, -250.5, 0.001};
    trip_raw r;
    trip_raw_init(&r);
    ck_assert_int_eq(trip_raw_reserve(&r, 3), TW_OK);
    const trip_channel chans[] = {TRIP_CH_POWER, TRIP_CH_TIME, TRIP_CH_LAT, TRIP_CH_LON,
                                  TRIP_CH_ALT, TRIP_CH_SPEED, TRIP_CH_VOLT};
    for (size_t k = 0; k < sizeof chans / sizeof chans[0]; k++)
        ck_assert_int_eq(trip_raw_add_channel(&r, chans[k]), TW_OK);
    r.n = 3;
    memcpy(r.ch[TRIP_CH_TIME], time_s, sizeof time_s);
    memcpy(r.ch[TRIP_CH_LAT], lat, sizeof lat);
    memcpy(r.ch[TRIP_CH_LON], lon, sizeof lon);
    memcpy(r.ch[TRIP_CH_ALT], alt, sizeof alt);
    memcpy(r.ch[TRIP_CH_SPEED], speed, sizeof speed);
    memcpy(r.ch[TRIP_CH_VOLT], volt, sizeof volt);
    memcpy(r.ch[TRIP_CH_POWER], power, sizeof power);

    const char *comments[] = {"tripwatt synth", "two\nlines"};
    strbuf b = {0};
    ck_assert_int_eq(tripio_write_csv(&r, comments, 2, strbuf_sink, &b), TW_OK);
    ck_assert_str_eq(b.s, "time,lat,lon,alt_m,speed_kmh,bat_voltage_v,bat_power_w\n"
                          "# tripwatt synth\n"
                          "# two\n"
                          "# lines\n"
                          "0.000,48.1372841,11.5756123,519.250,0.0000,72.1234,1117.555\n"
                          "1.000,48.1373012,11.5757000,519.125,12.3456,71.9000,-250.500\n"
                          "2.125,-0.0000001,179.9999999,-3.500,99.9999,,0.001\n");

    trip_raw back;
    tw_error err;
    ck_assert_int_eq(tripio_parse_csv(b.s, b.len, &back, &err), TW_OK);
    ck_assert_uint_eq(back.n, 3);
    ck_assert_int_eq(back.time_absolute, 0);
    ck_assert_int_eq(back.line[0], 5);
    for (int c = 0; c < TRIP_CH_COUNT; c++) {
        ck_assert_int_eq(back.ch[c] != NULL, r.ch[c] != NULL);
        for (size_t i = 0; r.ch[c] && i < 3; i++) {
            if (isnan(r.ch[c][i]))
                ck_assert(isnan(back.ch[c][i]));
            else
                ck_assert_double_eq_tol(back.ch[c][i], r.ch[c][i], 1e-9);
        }
    }
    trip_raw_free(&back);
    free(b.s);

    /* Absolute time: %.3f epoch seconds, read back as absolute. */
    r.ch[TRIP_CH_TIME][0] = 1772435704.0;
    r.ch[TRIP_CH_TIME][1] = 1772435705.5;
    r.ch[TRIP_CH_TIME][2] = 1772435706.25;
    r.time_absolute = 1;
    strbuf b2 = {0};
    ck_assert_int_eq(tripio_write_csv(&r, NULL, 0, strbuf_sink, &b2), TW_OK);
    ck_assert_int_eq(strncmp(strchr(b2.s, '\n') + 1, "1772435704.000,", 15), 0);
    ck_assert_int_eq(tripio_parse_csv(b2.s, b2.len, &back, &err), TW_OK);
    ck_assert_int_eq(back.time_absolute, 1);
    ck_assert_double_eq_tol(back.ch[TRIP_CH_TIME][2], 1772435706.25, 1e-6);
    trip_raw_free(&back);
    free(b2.s);
    trip_raw_free(&r);
}
END_TEST

START_TEST(write_csv_many_rows_and_sink_failure)
{
    /* More rows than one internal buffer holds: byte-exact round trip. */
    enum { N = 5000 };
    trip_raw r;
    trip_raw_init(&r);
    ck_assert_int_eq(trip_raw_add_channel(&r, TRIP_CH_TIME), TW_OK);
    ck_assert_int_eq(trip_raw_add_channel(&r, TRIP_CH_RPM), TW_OK);
    ck_assert_int_eq(trip_raw_reserve(&r, N), TW_OK);
    for (size_t i = 0; i < N; i++) {
        r.ch[TRIP_CH_TIME][i] = (double)i * 0.5;
        r.ch[TRIP_CH_RPM][i] = i % 7 == 0 ? NAN : 1000.0 + (double)i * 0.25;
    }
    r.n = N;
    strbuf b = {0};
    ck_assert_int_eq(tripio_write_csv(&r, NULL, 0, strbuf_sink, &b), TW_OK);
    trip_raw back;
    tw_error err;
    ck_assert_int_eq(tripio_parse_csv(b.s, b.len, &back, &err), TW_OK);
    ck_assert_uint_eq(back.n, N);
    ck_assert(isnan(back.ch[TRIP_CH_RPM][4998]));             /* 4998 = 7 * 714 */
    ck_assert_double_eq_tol(back.ch[TRIP_CH_RPM][4999], 2249.75, TOL);
    ck_assert_double_eq_tol(back.ch[TRIP_CH_TIME][4999], 2499.5, TOL);
    strbuf again = {0};
    ck_assert_int_eq(tripio_write_csv(&back, NULL, 0, strbuf_sink, &again), TW_OK);
    ck_assert_str_eq(again.s, b.s);
    trip_raw_free(&back);
    free(again.s);
    free(b.s);

    strbuf failing = {0};
    failing.fail_after = 2;
    ck_assert_int_eq(tripio_write_csv(&r, NULL, 0, strbuf_sink, &failing), TW_EIO);
    free(failing.s);
    trip_raw_free(&r);
}
END_TEST

/* ---- trip_raw ------------------------------------------------------------------ */

START_TEST(trip_raw_helpers)
{
    trip_raw r;
    trip_raw_init(&r);
    ck_assert_uint_eq(r.n, 0);
    ck_assert_uint_eq(r.cap, 0);
    ck_assert_int_eq(trip_raw_add_channel(&r, TRIP_CH_TIME), TW_OK);
    ck_assert_uint_ge(r.cap, 1);
    ck_assert_int_eq(trip_raw_reserve(&r, 65), TW_OK);
    ck_assert_uint_eq(r.cap, 128); /* 64, doubled */
    ck_assert_int_eq(trip_raw_reserve(&r, 100), TW_OK);
    ck_assert_uint_eq(r.cap, 128);
    for (size_t i = 0; i < 100; i++)
        r.ch[TRIP_CH_TIME][i] = (double)i;
    r.n = 100;
    /* A channel added late is NaN for the samples already there. */
    ck_assert_int_eq(trip_raw_add_channel(&r, TRIP_CH_SPEED), TW_OK);
    for (size_t i = 0; i < 100; i++)
        ck_assert(isnan(r.ch[TRIP_CH_SPEED][i]));
    ck_assert_int_eq(trip_raw_add_channel(&r, TRIP_CH_SPEED), TW_OK); /* no-op */
    ck_assert_int_eq(trip_raw_reserve(&r, (size_t)TRIPIO_MAX_SAMPLES + 1), TW_ETOOBIG);
    ck_assert_uint_eq(r.cap, 128);
    ck_assert_int_eq(trip_raw_add_channel(&r, TRIP_CH_COUNT), TW_EINVAL);
    ck_assert_double_eq_tol(r.ch[TRIP_CH_TIME][99], 99.0, TOL);
    trip_raw_free(&r);
    ck_assert_uint_eq(r.n, 0);
    ck_assert_ptr_null(r.ch[TRIP_CH_TIME]);
    trip_raw_free(&r);
    trip_raw_free(NULL);

    ck_assert_str_eq(trip_channel_name(TRIP_CH_CURR), "bat_current_a");
    ck_assert_str_eq(trip_channel_name(TRIP_CH_ALT), "alt_m");
}
END_TEST

static Suite *tripio_suite(void)
{
    Suite *s = suite_create("tripio");
    TCase *csv = tcase_create("csv");
    tcase_add_test(csv, csv_all_columns);
    tcase_add_test(csv, csv_header_case_trim_unknown);
    tcase_add_test(csv, csv_comments_blank_lines);
    tcase_add_test(csv, csv_crlf_bom_cr);
    tcase_add_test(csv, csv_quoted_cells);
    tcase_add_test(csv, csv_empty_cells_are_nan);
    tcase_add_test(csv, csv_numbers);
    tcase_add_test(csv, csv_last_line_without_newline_and_unsorted);
    tcase_add_test(csv, csv_chunked_equals_whole);
    tcase_add_test(csv, csv_max_line_and_columns_accepted);
    suite_add_tcase(s, csv);

    TCase *tm = tcase_create("time");
    tcase_add_test(tm, csv_time_epoch);
    tcase_add_test(tm, csv_time_iso);
    tcase_add_test(tm, iso8601_parse);
    tcase_add_test(tm, iso8601_format);
    suite_add_tcase(s, tm);

    TCase *bad = tcase_create("csv_errors");
    tcase_add_test(bad, csv_error_not_a_number_line17);
    tcase_add_test(bad, csv_error_bad_numbers);
    tcase_add_test(bad, csv_error_time);
    tcase_add_test(bad, csv_error_ragged);
    tcase_add_test(bad, csv_error_missing_required);
    tcase_add_test(bad, csv_error_empty_and_no_samples);
    tcase_add_test(bad, csv_error_duplicate_column);
    tcase_add_test(bad, csv_error_line_too_long);
    tcase_add_test(bad, csv_error_too_many_columns);
    tcase_add_test(bad, csv_error_is_sticky_and_finish_spends);
    suite_add_tcase(s, bad);

    TCase *big = tcase_create("limits");
    tcase_set_timeout(big, 60); /* 5 million rows */
    tcase_add_test(big, csv_error_too_many_samples);
    suite_add_tcase(s, big);

    TCase *json = tcase_create("json");
    tcase_add_test(json, json_happy_path);
    tcase_add_test(json, json_errors);
    tcase_add_test(json, inputs_need_no_terminator);
    suite_add_tcase(s, json);

    TCase *out = tcase_create("write");
    tcase_add_test(out, write_csv_format_and_round_trip);
    tcase_add_test(out, write_csv_many_rows_and_sink_failure);
    tcase_add_test(out, trip_raw_helpers);
    suite_add_tcase(s, out);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(tripio_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed != 0;
}
