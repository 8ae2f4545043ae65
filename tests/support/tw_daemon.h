/*
 * tw_daemon.h - helpers for tests and benchmarks that drive the built
 * binaries: temporary directories, running bin/tripwatt, starting
 * bin/tripwattd on a free loopback port with a temporary database, and HTTP
 * requests over libcurl. No Check calls here (benchmarks link this too).
 * The binaries' directory comes from TW_BIN_DIR ("bin/" by default).
 */
#ifndef TW_TEST_DAEMON_H
#define TW_TEST_DAEMON_H

#include <stddef.h>
#include <sys/types.h>

/* A malloc'd byte buffer (NUL-terminated). tw_bytes_free frees it. */
typedef struct tw_bytes {
    char *data;
    size_t len;
} tw_bytes;
void tw_bytes_free(tw_bytes *b);

/* Create a fresh temporary directory (OUT dir, size >= 64). 0 on success. */
int tw_tmpdir(char *dir, size_t size);
/* rm -rf dir (best effort). */
void tw_rmdir(const char *dir);

/* Path of binary name ("tripwatt") in TW_BIN_DIR (OUT buf). */
void tw_bin(const char *name, char *buf, size_t size);

/* Run argv (argv[0] a path) with stdin from in (may be NULL), capture stdout
 * into *out (OUT, may be NULL to discard). Returns the exit status, or -1. */
int tw_run(char *const argv[], const char *in, size_t in_len, tw_bytes *out);

/* `tripwatt synth --kind K --minutes M --seed S` into *out. 0 on success. */
int tw_synth(const char *kind, int minutes, int seed, tw_bytes *out);

/* Write len bytes to path. 0 on success. */
int tw_write_file(const char *path, const void *data, size_t len);

/* A daemon under test. */
typedef struct tw_daemon {
    pid_t pid;
    unsigned port;
    char url[64];        /* "http://127.0.0.1:PORT" */
    char db[512];        /* database path */
    char log[512];       /* its stderr */
} tw_daemon;

/* Start bin/tripwattd on a free port with database db, logging to log_path,
 * extra flags argv-style (NULL-ended, may be NULL) and extra environment
 * "NAME=VALUE" strings (NULL-ended, may be NULL); wait until GET /healthz
 * answers 200 (5 s). 0 on success. */
int tw_daemon_start(tw_daemon *d, const char *db, const char *log_path,
                    const char *const *extra_args, const char *const *extra_env);
/* SIGTERM and wait (timeout_s); returns the exit status, -1 on timeout
 * (then killed). */
int tw_daemon_stop(tw_daemon *d, int timeout_s);
/* SIGKILL and reap. */
void tw_daemon_kill(tw_daemon *d);
/* Peak resident set (VmHWM) of the daemon in KiB, -1 if unknown. */
long tw_daemon_peak_rss_kib(const tw_daemon *d);

/* One HTTP exchange. */
typedef struct tw_http_resp {
    long status;          /* 0 when the transfer failed */
    tw_bytes body;
    char content_type[128];
} tw_http_resp;
void tw_http_resp_free(tw_http_resp *r);

/* method url with body (may be NULL) of content type ctype (may be NULL),
 * Accept header accept (may be NULL). chunked: send the body with
 * Transfer-Encoding: chunked. OUT *r. Returns r->status. */
long tw_http(const char *method, const char *url, const char *ctype, const void *body,
             size_t len, const char *accept, int chunked, tw_http_resp *r);

/* Poll GET url/v1/jobs/ID until succeeded/failed (timeout_s). Returns 1
 * succeeded, 0 failed, -1 timeout or error. */
int tw_wait_job(const char *base_url, long long job_id, int timeout_s);

/* Monotonic seconds. */
double tw_now_s(void);

#endif /* TW_TEST_DAEMON_H */
