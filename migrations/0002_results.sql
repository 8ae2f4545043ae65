-- 0002_results: what a simulation produces: the 1 Hz series as per-trip
-- columnar blobs and the metrics (JSON plus headline columns).

CREATE TABLE trip_series (
    trip_id         INTEGER PRIMARY KEY REFERENCES trips(id) ON DELETE CASCADE,
    n               INTEGER NOT NULL,              -- samples per column
    dt_s            REAL NOT NULL,                 -- s between samples (1)
    -- each column: n native float64 values (NaN = no value), PIPELINE_SERIES_MAP
    time_s          BLOB NOT NULL,
    speed_kmh       BLOB NOT NULL,
    slope_deg       BLOB NOT NULL,
    p_measured_w    BLOB NOT NULL,
    p_simulated_w   BLOB NOT NULL,
    motor_rpm       BLOB NOT NULL,
    motor_torque_nm BLOB NOT NULL
);

CREATE TABLE trip_metrics (
    trip_id         INTEGER PRIMARY KEY REFERENCES trips(id) ON DELETE CASCADE,
    vehicle_version INTEGER NOT NULL,
    distance_km     REAL NOT NULL,
    duration_s      REAL NOT NULL,
    avg_speed_kmh   REAL,
    sim_wh          REAL,
    sim_wh_per_km   REAL,
    meas_wh         REAL,                          -- NULL without a measurement
    meas_wh_per_km  REAL,
    error_pct       REAL,
    rmse_w          REAL,
    metrics_json    TEXT NOT NULL,                 -- metrics_to_json() text
    computed_at     REAL NOT NULL
);
