/*
 * store.h - the SQLite database of tripwattd: one connection (store) with its
 * prepared statements, a small pool of connections for threads, transactions.
 *
 * Every connection runs in WAL mode with synchronous=FULL (an acknowledged
 * write survives a power loss), a busy timeout and foreign keys on. A store
 * is used by one thread at a time; statements are prepared once per
 * connection, on first use, and finalized together by store_close.
 * All SQL of the project lives in storage/.
 */
#ifndef TW_STORE_H
#define TW_STORE_H

#include <stddef.h>
#include <stdint.h>

#include "status.h"

#define STORE_BUSY_TIMEOUT_MS 5000 /* ms a writer waits for the lock */

typedef struct store store;           /* one connection (opaque) */
typedef struct store_pool store_pool; /* connections shared by threads */

/* Open (creating when missing) the database file at path: pragmas applied,
 * no migration run (store_migrate). OUT *out: store_close it. */
tw_status store_open(const char *path, store **out, tw_error *err);

/* Finalize every prepared statement and close the connection. NULL no-op. */
void store_close(store *s);

/* Open path, apply pending migrations (store_migrate.h) and make sure the
 * default vehicle exists (store_vehicles.h): what the daemon runs at start.
 * now_s: epoch seconds. OUT *out. */
tw_status store_open_ready(const char *path, double now_s, store **out, tw_error *err);

/* Transactions: BEGIN IMMEDIATE (takes the write lock now, so that two
 * writers wait on the busy timeout instead of failing at COMMIT), COMMIT,
 * ROLLBACK (never fails the caller: best effort). */
tw_status store_begin(store *s, tw_error *err);
tw_status store_commit(store *s, tw_error *err);
void store_rollback(store *s);

/* n connections to path (already migrated by the caller). OUT *out. */
tw_status store_pool_new(const char *path, size_t n, store_pool **out, tw_error *err);
/* Borrow a connection, waiting while all are in use. Never NULL. */
store *store_pool_acquire(store_pool *p);
/* Give it back. */
void store_pool_release(store_pool *p, store *s);
/* Close every connection (none may be borrowed). NULL no-op. */
void store_pool_free(store_pool *p);

/* Wall clock in Unix epoch seconds (storage's one clock; callers pass now_s
 * to the functions that record times so tests can fix it). */
double store_now_s(void);

#endif /* TW_STORE_H */
