/*
 * util.h - helpers shared by bin/tripwatt's commands (the files of cli/).
 */
#ifndef TW_CLI_UTIL_H
#define TW_CLI_UTIL_H

#include <cjson/cJSON.h>
#include <stddef.h>

#include "status.h"
#include "tripio.h"
#include "vehicle.h"

#define EXIT_BAD_INPUT 2                 /* interfaces.md section 3 */
#define MAX_JSON_FILE (256u << 20)       /* bytes, a JSON trip or profile file */

/* Print "FILE:LINE: message" (LINE omitted when 0) on stderr; returns
 * EXIT_BAD_INPUT. */
int cli_bad_input(const char *file, const tw_error *err);

/* Parse a finite number filling the whole string; OUT *out. 0 or -1. */
int cli_parse_double(const char *s, double *out);

/* Read a whole file ("-": stdin), at most max bytes, into a NUL-terminated
 * heap buffer (OUT *data, caller frees; OUT *len). 0 or -1 (errno set). */
int cli_read_all(const char *path, char **data, size_t *len, size_t max);

/* Load a vehicle profile file into *v (OUT), or the default when path is
 * NULL. Returns an exit status (0, 1, or 2 with FILE:LINE on stderr). */
int cli_load_vehicle(const char *path, vehicle *v);

/* Parse a trip file ("-": stdin): CSV streamed in chunks, or columnar JSON
 * when it starts with '{'. OUT *raw (trip_raw_free it), OUT *meta. Returns
 * an exit status as cli_load_vehicle. */
int cli_load_trip(const char *path, trip_raw *raw, trip_meta *meta);

/* Pretty-print o and a newline on stdout. o is borrowed. */
void cli_print_json(cJSON *o);

/* A tw_sink_fn writing to stdout (ctx unused). */
int cli_stdout_sink(void *ctx, const char *data, size_t len);

#endif /* TW_CLI_UTIL_H */
