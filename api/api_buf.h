/*
 * api_buf.h - a growable byte buffer with a hard cap (curl's dynbuf idea):
 * response bodies, CSV and JSON text, and the raw bytes of an upload.
 */
#ifndef TW_API_BUF_H
#define TW_API_BUF_H

#include <stddef.h>

#include "status.h"

typedef struct api_buf {
    char *data;   /* NUL-terminated when len < cap of the allocation */
    size_t len;   /* bytes used */
    size_t alloc; /* bytes allocated */
    size_t max;   /* never grow past this many bytes */
} api_buf;

/* Empty buffer that refuses to hold more than max bytes. */
void api_buf_init(api_buf *b, size_t max);
/* Free the data; b is empty afterwards. NULL no-op. */
void api_buf_free(api_buf *b);
/* Make room for at least n bytes in total. TW_ETOOBIG past max. */
tw_status api_buf_reserve(api_buf *b, size_t n);
/* Append len bytes. TW_ETOOBIG past max (b unchanged), TW_ENOMEM. */
tw_status api_buf_add(api_buf *b, const void *data, size_t len);
tw_status api_buf_str(api_buf *b, const char *s);
tw_status api_buf_printf(api_buf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* A number as JSON writes it (shortest of %.15g / %.16g / %.17g that reads
 * back exactly); NaN and infinities as `null_text` ("null" in JSON, "" in CSV). */
tw_status api_buf_number(api_buf *b, double v, const char *null_text);
/* A JSON string literal with escapes. */
tw_status api_buf_json_string(api_buf *b, const char *s);
/* Hand the data over (OUT *data, malloc'd, *len bytes); b is empty after. */
void api_buf_take(api_buf *b, char **data, size_t *len);

#endif /* TW_API_BUF_H */
