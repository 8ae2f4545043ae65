/*
 * store_migrate.h - schema migrations: migrations/NNNN_name.sql, embedded into
 * the binary at build time (storage/gen_migrations.sh), applied in order, each
 * in its own transaction, recorded in the schema_version table.
 */
#ifndef TW_STORE_MIGRATE_H
#define TW_STORE_MIGRATE_H

#include <stddef.h>

#include "status.h"
#include "store.h"

typedef struct store_migration {
    int version;      /* NNNN of the file name */
    const char *name; /* "0001_initial" */
    const char *sql;  /* the file's text, NUL-terminated */
} store_migration;

/* The embedded migrations, ascending by version (generated C file). */
extern const store_migration store_migrations[];
extern const size_t store_migrations_count;

/* Highest version this binary knows. */
int store_schema_latest(void);

/* Current version of the database (0 = empty). OUT *version. */
tw_status store_schema_version(store *s, int *version, tw_error *err);

/* Apply every migration above the current version up to target (-1 = the
 * latest). A database newer than this binary is refused (TW_EVERSION with a
 * clear message). now_s: recorded as applied_at. OUT *applied (may be NULL):
 * migrations applied by this call. */
tw_status store_migrate(store *s, int target, double now_s, int *applied, tw_error *err);

#endif /* TW_STORE_MIGRATE_H */
