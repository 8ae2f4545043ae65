-- 0001_initial: vehicles as versioned profiles, trips with their raw upload,
-- and the durable job queue. Applied in one transaction by store_migrate().

CREATE TABLE vehicles (
    id              TEXT PRIMARY KEY,              -- "roam-air"
    name            TEXT NOT NULL,
    current_version INTEGER NOT NULL,              -- the version simulations use
    created_at      REAL NOT NULL                  -- Unix epoch seconds
);

CREATE TABLE vehicle_versions (
    vehicle_id   TEXT NOT NULL REFERENCES vehicles(id) ON DELETE CASCADE,
    version      INTEGER NOT NULL,                 -- 1-based
    profile_json TEXT NOT NULL,                    -- vehicle_to_json() text
    created_at   REAL NOT NULL,
    PRIMARY KEY (vehicle_id, version)
);

CREATE TABLE trips (
    id              INTEGER PRIMARY KEY,
    vehicle_id      TEXT NOT NULL REFERENCES vehicles(id),
    vehicle_version INTEGER,                       -- version of the last simulation (NULL before)
    payload_kg      REAL,                          -- kg; NULL = the vehicle's default
    label           TEXT NOT NULL DEFAULT '',
    status          TEXT NOT NULL DEFAULT 'queued'
                    CHECK (status IN ('queued', 'processing', 'simulated', 'failed')),
    warnings_json   TEXT NOT NULL DEFAULT '[]',
    created_at      REAL NOT NULL,                 -- upload time, epoch s
    t0_epoch_s      REAL,                          -- first sample, epoch s (absolute logs only)
    started_at      REAL NOT NULL,                 -- t0_epoch_s, else created_at (filters, days)
    content_type    TEXT NOT NULL,                 -- "text/csv" | "application/json"
    samples         INTEGER NOT NULL,              -- parsed samples
    raw_bytes       INTEGER NOT NULL,
    sha256          TEXT NOT NULL,                 -- hex of the raw bytes
    fleet           TEXT NOT NULL DEFAULT ''       -- owner fleet (authentication issue)
);
CREATE UNIQUE INDEX trips_vehicle_sha256 ON trips (vehicle_id, sha256);
CREATE INDEX trips_started ON trips (started_at, id);

-- The upload exactly as the client sent it.
CREATE TABLE trip_raw (
    trip_id INTEGER PRIMARY KEY REFERENCES trips(id) ON DELETE CASCADE,
    body    BLOB NOT NULL
);

CREATE TABLE jobs (
    id          INTEGER PRIMARY KEY,
    kind        TEXT NOT NULL,                     -- "simulate", later analyses
    status      TEXT NOT NULL DEFAULT 'queued'
                CHECK (status IN ('queued', 'running', 'succeeded', 'failed')),
    progress    REAL NOT NULL DEFAULT 0,           -- 0..1
    params_json TEXT NOT NULL DEFAULT '{}',
    result_json TEXT,
    error_json  TEXT,
    trip_id     INTEGER REFERENCES trips(id) ON DELETE SET NULL,
    attempts    INTEGER NOT NULL DEFAULT 0,
    created_at  REAL NOT NULL,
    started_at  REAL,
    finished_at REAL
);
CREATE INDEX jobs_status ON jobs (status, id);
CREATE INDEX jobs_trip ON jobs (trip_id);
