/*
 * tripio.h - trip logs in and out (interfaces.md section 1).
 *
 * Parsers turn CSV (streaming: feed chunks as they arrive) and columnar JSON
 * into raw channels, with line-accurate errors. Bounds (docs/formats.md):
 * TRIPIO_MAX_LINE bytes per CSV line, TRIPIO_MAX_SAMPLES samples per trip,
 * TRIPIO_MAX_COLUMNS columns.
 *
 * Missing values: an empty cell, or a channel absent from the log, is NaN in
 * the channel array; a channel whose column is absent has a NULL array.
 * Literal NaN or infinity in the text is rejected.
 */
#ifndef TW_TRIPIO_H
#define TW_TRIPIO_H

#include <stddef.h>

#include "status.h"

#define TRIPIO_MAX_LINE 65536      /* bytes per CSV line, newline excluded */
#define TRIPIO_MAX_SAMPLES 5000000 /* samples per trip (about 58 days at 1 Hz) */
#define TRIPIO_MAX_COLUMNS 256

/* Channels a trip log can carry, in CSV header order of the writer. */
#define TRIP_CHANNEL_MAP(XX)      \
    XX(TIME, time, "time")        \
    XX(LAT, lat, "lat")           \
    XX(LON, lon, "lon")           \
    XX(ALT, alt, "alt_m")         \
    XX(SPEED, speed, "speed_kmh") \
    XX(RPM, rpm, "motor_rpm")     \
    XX(VOLT, volt, "bat_voltage_v") \
    XX(CURR, curr, "bat_current_a") \
    XX(POWER, power, "bat_power_w")

typedef enum trip_channel {
#define TRIP_CHANNEL_ENUM_(E, f, name) TRIP_CH_##E,
    TRIP_CHANNEL_MAP(TRIP_CHANNEL_ENUM_)
#undef TRIP_CHANNEL_ENUM_
    TRIP_CH_COUNT
} trip_channel;

/* Column name of a channel ("bat_current_a"). */
const char *trip_channel_name(trip_channel ch);

/* Raw channels of one trip, in the order of the log (not yet sorted).
 * ch[c] is NULL when the log has no such column, else an array of n values
 * (NaN = empty cell). time is seconds: relative to the trip start when
 * time_absolute is 0, Unix epoch seconds when 1 (epoch or ISO 8601 input).
 * Owned by the struct: trip_raw_init / trip_raw_free. */
typedef struct trip_raw {
    size_t n;                /* samples */
    size_t cap;              /* allocated per channel */
    double *ch[TRIP_CH_COUNT];
    int time_absolute;       /* 1: time is Unix epoch seconds */
    long *line;              /* source line of each sample (CSV), or NULL */
} trip_raw;

void trip_raw_init(trip_raw *r);
/* Free every array; r is reset to empty. r may be NULL (no-op). */
void trip_raw_free(trip_raw *r);
/* Make channel ch present (filled with NaN for existing samples). */
tw_status trip_raw_add_channel(trip_raw *r, trip_channel ch);
/* Ensure capacity for n samples in every present channel. */
tw_status trip_raw_reserve(trip_raw *r, size_t n);

/* Optional metadata a JSON upload carries at its top level. */
typedef struct trip_meta {
    char vehicle[64];   /* "" when absent */
    char label[256];    /* "" when absent */
    double payload_kg;  /* NaN when absent */
} trip_meta;

/* ---- CSV, streaming ---------------------------------------------------- */

typedef struct tripio_csv tripio_csv; /* opaque streaming CSV parser */

/* New parser (OUT *out; free with tripio_csv_free). */
tw_status tripio_csv_new(tripio_csv **out);
/* Free the parser; NULL is a no-op. */
void tripio_csv_free(tripio_csv *p);
/* Feed the next len bytes of the file. Stops at the first error (err says
 * line and column); later feeds then return the same status. */
tw_status tripio_csv_feed(tripio_csv *p, const char *data, size_t len, tw_error *err);
/* End of input: checks header and sample count, moves the channels into *out
 * (OUT; trip_raw_free it). The parser is spent afterwards. */
tw_status tripio_csv_finish(tripio_csv *p, trip_raw *out, tw_error *err);

/* Whole-buffer convenience: new + feed + finish. OUT *out. */
tw_status tripio_parse_csv(const char *data, size_t len, trip_raw *out, tw_error *err);

/* ---- JSON ---------------------------------------------------------------- */

/* Parse {"vehicle", "payload_kg", "label", "samples": {"time": [...], ...}}
 * (OUT *out, and *meta when meta is non-NULL). Errors on syntax give the line
 * of the text; errors on a value give line = the sample's 1-based index and
 * column = the channel name. */
tw_status tripio_parse_json(const char *data, size_t len, trip_raw *out, trip_meta *meta,
                            tw_error *err);

/* ---- time -------------------------------------------------------------- */

/* Parse an ISO 8601 date-time ("2026-03-02T07:15:04Z", fractional seconds
 * and +hh:mm / +hhmm offsets allowed; no offset = UTC) of len bytes into Unix
 * epoch seconds (OUT *epoch_s). TW_EPARSE if malformed. */
tw_status tripio_parse_iso8601(const char *s, size_t len, double *epoch_s);

/* Format epoch seconds as "YYYY-MM-DDThh:mm:ssZ" (whole seconds, UTC) into
 * buf of size >= 21. */
void tripio_format_iso8601(double epoch_s, char *buf, size_t size);

/* ---- CSV out ----------------------------------------------------------- */

/* Where formatted text goes: return 0 on success, non-zero to stop. */
typedef int (*tw_sink_fn)(void *ctx, const char *data, size_t len);

/* Write r as CSV: the header of its present channels, then the given
 * comment lines (each written as "# line\n"; may be NULL / 0), then one line
 * a sample. Returns TW_EIO when the sink fails. */
tw_status tripio_write_csv(const trip_raw *r, const char *const *comments, size_t n_comments,
                           tw_sink_fn sink, void *ctx);

#endif /* TW_TRIPIO_H */
