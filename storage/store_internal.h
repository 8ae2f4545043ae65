/*
 * store_internal.h - shared by the storage/ sources only: the table of every SQL
 * statement (prepared once per connection, on first use) and small helpers.
 */
#ifndef TW_STORE_INTERNAL_H
#define TW_STORE_INTERNAL_H

#include <sqlite3.h>

#include "status.h"
#include "store.h"

/* XX(NAME, "SQL"): one prepared statement per connection each. */
#define STORE_SQL_MAP(XX)                                                                   \
    XX(BEGIN, "BEGIN IMMEDIATE")                                                            \
    XX(COMMIT, "COMMIT")                                                                    \
    XX(ROLLBACK, "ROLLBACK")                                                                \
    /* vehicles */                                                                          \
    XX(VEH_GET_CURRENT,                                                                     \
       "SELECT v.id, v.name, vv.version, v.current_version, vv.created_at, vv.profile_json " \
       "FROM vehicles v JOIN vehicle_versions vv ON vv.vehicle_id = v.id "                  \
       "AND vv.version = v.current_version WHERE v.id = ?1")                                \
    XX(VEH_GET_VERSION,                                                                     \
       "SELECT v.id, v.name, vv.version, v.current_version, vv.created_at, vv.profile_json " \
       "FROM vehicles v JOIN vehicle_versions vv ON vv.vehicle_id = v.id "                  \
       "WHERE v.id = ?1 AND vv.version = ?2")                                               \
    XX(VEH_LIST,                                                                            \
       "SELECT v.id, v.name, vv.version, v.current_version, vv.created_at, vv.profile_json " \
       "FROM vehicles v JOIN vehicle_versions vv ON vv.vehicle_id = v.id "                  \
       "AND vv.version = v.current_version ORDER BY v.id")                                  \
    XX(VEH_CURRENT, "SELECT current_version FROM vehicles WHERE id = ?1")                   \
    XX(VEH_INSERT,                                                                          \
       "INSERT INTO vehicles (id, name, current_version, created_at) VALUES (?1, ?2, 1, ?3)") \
    XX(VEH_SET_CURRENT, "UPDATE vehicles SET current_version = ?2, name = ?3 WHERE id = ?1") \
    XX(VEH_VERSION_INSERT,                                                                  \
       "INSERT INTO vehicle_versions (vehicle_id, version, profile_json, created_at) "      \
       "VALUES (?1, ?2, ?3, ?4)")                                                           \
    /* trips */                                                                             \
    XX(TRIP_FIND_SHA,                                                                       \
       "SELECT t.id, (SELECT MAX(j.id) FROM jobs j WHERE j.trip_id = t.id) "                \
       "FROM trips t WHERE t.vehicle_id = ?1 AND t.sha256 = ?2")                            \
    XX(TRIP_INSERT,                                                                         \
       "INSERT INTO trips (vehicle_id, payload_kg, label, status, created_at, t0_epoch_s, " \
       "started_at, content_type, samples, raw_bytes, sha256) "                             \
       "VALUES (?1, ?2, ?3, 'queued', ?4, ?5, ?6, ?7, ?8, ?9, ?10)")                        \
    XX(TRIP_RAW_INSERT, "INSERT INTO trip_raw (trip_id, body) VALUES (?1, ?2)")             \
    XX(TRIP_GET,                                                                            \
       "SELECT t.id, t.vehicle_id, t.vehicle_version, t.payload_kg, t.label, t.status, "    \
       "t.content_type, t.sha256, t.fleet, t.created_at, t.started_at, t.t0_epoch_s, "      \
       "t.samples, t.raw_bytes, t.warnings_json, "                                          \
       "m.distance_km, m.duration_s, m.sim_wh_per_km, m.meas_wh_per_km, m.error_pct, "      \
       "j.id, j.status, m.metrics_json "                                                    \
       "FROM trips t LEFT JOIN trip_metrics m ON m.trip_id = t.id "                         \
       "LEFT JOIN jobs j ON j.id = (SELECT MAX(id) FROM jobs WHERE trip_id = t.id) "        \
       "WHERE t.id = ?1")                                                                   \
    XX(TRIP_LIST,                                                                           \
       "SELECT t.id, t.vehicle_id, t.vehicle_version, t.payload_kg, t.label, t.status, "    \
       "t.content_type, t.sha256, t.fleet, t.created_at, t.started_at, t.t0_epoch_s, "      \
       "t.samples, t.raw_bytes, t.warnings_json, "                                          \
       "m.distance_km, m.duration_s, m.sim_wh_per_km, m.meas_wh_per_km, m.error_pct, "      \
       "j.id, j.status, NULL "                                                              \
       "FROM trips t LEFT JOIN trip_metrics m ON m.trip_id = t.id "                         \
       "LEFT JOIN jobs j ON j.id = (SELECT MAX(id) FROM jobs WHERE trip_id = t.id) "        \
       "WHERE (?1 IS NULL OR t.vehicle_id = ?1) AND (?2 IS NULL OR t.started_at >= ?2) "    \
       "AND (?3 IS NULL OR t.started_at < ?3) AND (?4 IS NULL OR t.id < ?4) "               \
       "ORDER BY t.id DESC LIMIT ?5")                                                       \
    XX(TRIP_RAW_GET,                                                                        \
       "SELECT r.body, t.content_type FROM trip_raw r JOIN trips t ON t.id = r.trip_id "    \
       "WHERE r.trip_id = ?1")                                                              \
    XX(TRIP_DELETE, "DELETE FROM trips WHERE id = ?1")                                      \
    XX(TRIP_EXISTS, "SELECT 1 FROM trips WHERE id = ?1")                                    \
    XX(TRIP_SET_STATUS, "UPDATE trips SET status = ?2 WHERE id = ?1")                       \
    XX(TRIP_COUNT, "SELECT COUNT(*) FROM trips")                                            \
    XX(FLEET_BY_VEHICLE,                                                                    \
       "SELECT t.vehicle_id, COUNT(*), COUNT(m.trip_id), TOTAL(m.distance_km), "            \
       "TOTAL(m.duration_s), TOTAL(m.sim_wh), "                                             \
       "TOTAL(CASE WHEN m.meas_wh IS NOT NULL THEN m.meas_wh END), "                        \
       "TOTAL(CASE WHEN m.meas_wh IS NOT NULL THEN m.distance_km END), "                    \
       "TOTAL(CASE WHEN m.meas_wh IS NOT NULL THEN m.sim_wh END), COUNT(m.meas_wh) "        \
       "FROM trips t LEFT JOIN trip_metrics m ON m.trip_id = t.id "                         \
       "WHERE (?1 IS NULL OR t.started_at >= ?1) AND (?2 IS NULL OR t.started_at < ?2) "    \
       "GROUP BY t.vehicle_id ORDER BY t.vehicle_id")                                       \
    XX(FLEET_BY_DAY,                                                                        \
       "SELECT date(t.started_at, 'unixepoch'), COUNT(*), COUNT(m.trip_id), "               \
       "TOTAL(m.distance_km), TOTAL(m.duration_s), TOTAL(m.sim_wh), "                       \
       "TOTAL(CASE WHEN m.meas_wh IS NOT NULL THEN m.meas_wh END), "                        \
       "TOTAL(CASE WHEN m.meas_wh IS NOT NULL THEN m.distance_km END), "                    \
       "TOTAL(CASE WHEN m.meas_wh IS NOT NULL THEN m.sim_wh END), COUNT(m.meas_wh) "        \
       "FROM trips t LEFT JOIN trip_metrics m ON m.trip_id = t.id "                         \
       "WHERE (?1 IS NULL OR t.started_at >= ?1) AND (?2 IS NULL OR t.started_at < ?2) "    \
       "GROUP BY 1 ORDER BY 1")                                                             \
    /* jobs */                                                                              \
    XX(JOB_INSERT,                                                                          \
       "INSERT INTO jobs (kind, status, progress, params_json, trip_id, created_at) "       \
       "VALUES (?1, 'queued', 0, ?2, ?3, ?4)")                                              \
    XX(JOB_CLAIM,                                                                           \
       "UPDATE jobs SET status = 'running', attempts = attempts + 1, started_at = ?1, "     \
       "progress = 0 WHERE id = (SELECT id FROM jobs WHERE status = 'queued' "              \
       "ORDER BY id LIMIT 1) AND status = 'queued' RETURNING id, kind, status, progress, "  \
       "trip_id, attempts, created_at, started_at, finished_at, params_json, result_json, " \
       "error_json")                                                                        \
    XX(JOB_GET,                                                                             \
       "SELECT id, kind, status, progress, trip_id, attempts, created_at, started_at, "     \
       "finished_at, params_json, result_json, error_json FROM jobs WHERE id = ?1")         \
    XX(JOB_LATEST_KIND,                                                                     \
       "SELECT id, kind, status, progress, trip_id, attempts, created_at, started_at, "     \
       "finished_at, params_json, result_json, error_json FROM jobs "                       \
       "WHERE kind = ?1 AND status = 'succeeded' AND (?2 IS NULL OR finished_at < ?2) "     \
       "ORDER BY finished_at DESC, id DESC LIMIT 1")                                        \
    XX(JOB_PROGRESS,                                                                        \
       "UPDATE jobs SET progress = ?2 WHERE id = ?1 AND status = 'running'")                \
    XX(JOB_FAIL,                                                                            \
       "UPDATE jobs SET status = 'failed', error_json = ?2, finished_at = ?3 "              \
       "WHERE id = ?1 RETURNING trip_id")                                                   \
    XX(JOB_SUCCEED,                                                                         \
       "UPDATE jobs SET status = 'succeeded', progress = 1, result_json = ?2, "             \
       "error_json = NULL, finished_at = ?3 WHERE id = ?1")                                 \
    XX(JOB_REQUEUE,                                                                         \
       "UPDATE jobs SET status = 'queued', progress = 0, started_at = NULL "                \
       "WHERE id = ?1 AND status = 'running' RETURNING trip_id")                            \
    XX(JOB_RECOVER,                                                                         \
       "UPDATE jobs SET status = 'queued', progress = 0, started_at = NULL "                \
       "WHERE status = 'running'")                                                          \
    XX(JOB_TRIPS_RECOVER,                                                                   \
       "UPDATE trips SET status = 'queued' WHERE status = 'processing'")                    \
    XX(JOB_COUNTS, "SELECT status, COUNT(*) FROM jobs GROUP BY status")                     \
    /* results */                                                                           \
    XX(SERIES_UPSERT,                                                                       \
       "INSERT OR REPLACE INTO trip_series (trip_id, n, dt_s, time_s, speed_kmh, slope_deg, " \
       "p_measured_w, p_simulated_w, motor_rpm, motor_torque_nm) "                          \
       "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)")                                  \
    XX(SERIES_GET,                                                                          \
       "SELECT n, dt_s, time_s, speed_kmh, slope_deg, p_measured_w, p_simulated_w, "        \
       "motor_rpm, motor_torque_nm FROM trip_series WHERE trip_id = ?1")                    \
    XX(METRICS_UPSERT,                                                                      \
       "INSERT OR REPLACE INTO trip_metrics (trip_id, vehicle_version, distance_km, "       \
       "duration_s, avg_speed_kmh, sim_wh, sim_wh_per_km, meas_wh, meas_wh_per_km, "        \
       "error_pct, rmse_w, metrics_json, computed_at) "                                     \
       "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)")                   \
    XX(TRIP_SIMULATED,                                                                      \
       "UPDATE trips SET status = 'simulated', vehicle_version = ?2, warnings_json = ?3 "   \
       "WHERE id = ?1")

typedef enum store_sql {
#define STORE_SQL_ENUM_(name, sql) STORE_SQL_##name,
    STORE_SQL_MAP(STORE_SQL_ENUM_)
#undef STORE_SQL_ENUM_
    STORE_SQL_COUNT_
} store_sql;

/* The connection of s (borrowed). */
sqlite3 *store_db(store *s);

/* Statement id of s, prepared on first use and kept for the connection's
 * life; reset and with bindings cleared, ready to bind. OUT *out (borrowed).
 * Call store_stmt_done after stepping. */
tw_status store_stmt(store *s, store_sql id, sqlite3_stmt **out, tw_error *err);
void store_stmt_done(sqlite3_stmt *st);

/* TW_EDB with sqlite's message for return code rc of what ("insert trip"). */
tw_status store_fail(store *s, int rc, const char *what, tw_error *err);

/* Statement sql of s with row_id bound as ?1, stepped to its first row.
 * TW_OK: OUT *out (borrowed) stands on the row; read its columns, then call
 * store_stmt_done(*out). Otherwise *out is NULL and the statement already
 * reset: TW_ENOENT "no WHAT ROW_ID" when there is no row, or TW_EDB naming
 * "bind WHAT" or reading ("read trip") for a failed bind or step. */
tw_status store_row_by_id(store *s, store_sql sql, int64_t row_id, const char *what,
                          const char *reading, sqlite3_stmt **out, tw_error *err);

/* Bind helpers: NaN doubles and NULL / "" text (when empty_is_null) bind
 * NULL. Return the sqlite code. */
int store_bind_double_or_null(sqlite3_stmt *st, int i, double v);
int store_bind_text(sqlite3_stmt *st, int i, const char *text, int empty_is_null);

/* Column helpers: NULL reads NaN; text copied (truncated) into buf. */
double store_col_double(sqlite3_stmt *st, int i);
void store_col_text(sqlite3_stmt *st, int i, char *buf, size_t size);
/* Column i as malloc'd text (NULL when SQL NULL). OUT *out. */
tw_status store_col_strdup(sqlite3_stmt *st, int i, char **out, tw_error *err);

/* Run one statement that returns no rows (step to DONE). */
tw_status store_exec_stmt(store *s, sqlite3_stmt *st, const char *what, tw_error *err);
/* store_exec_stmt once the binds are done: bind_rc is the code of the binds
 * (the first that failed, else SQLITE_OK); a failed bind is reported as
 * bind_what ("bind trip") and not stepped. st is reset either way. */
tw_status store_exec_bound(store *s, sqlite3_stmt *st, int bind_rc, const char *bind_what,
                           const char *what, tw_error *err);

/* Set trip trip_id's status ("queued", "processing", ...; static text). Runs
 * inside the caller's transaction. */
tw_status store_trip_set_status(store *s, int64_t trip_id, const char *status, tw_error *err);

#endif /* TW_STORE_INTERNAL_H */
