-- Experiments and their results.
--
-- Portable SQL: SQLite and PostgreSQL both accept this file except for BLOB (BYTEA in PostgreSQL), so a
-- PostgreSQL migration set differs only there. Timestamps are RFC 3339 UTC text with millisecond precision.
-- Ids are UUIDv7 in hyphenated lower-case text, whose text order is creation order: the list is ordered by id.

CREATE TABLE experiments (
    id              TEXT PRIMARY KEY NOT NULL,
    name            TEXT,
    controller      TEXT NOT NULL,
    status          TEXT NOT NULL
                    CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    progress        DOUBLE PRECISION NOT NULL DEFAULT 0,
    -- The normalised spec (every default filled in), as JSON text.
    spec            TEXT NOT NULL,
    -- Metrics as JSON text once succeeded, so that lists show them without loading trajectories.
    metrics         TEXT,
    error_message   TEXT,
    error_sim_time  DOUBLE PRECISION,
    -- Optional Idempotency-Key header of the submission and the SHA-256 of the normalised spec it came with.
    idempotency_key TEXT UNIQUE,
    request_hash    TEXT,
    -- How often a worker has started this experiment; bounds re-runs after crashes.
    attempts        INTEGER NOT NULL DEFAULT 0,
    created_at      TEXT NOT NULL,
    started_at      TEXT,
    finished_at     TEXT
);

CREATE INDEX experiments_status_id ON experiments (status, id);
CREATE INDEX experiments_controller_id ON experiments (controller, id);

-- The trajectory of a succeeded experiment: its columns as compressed binary (see src/store/codec.rs).
CREATE TABLE trajectories (
    experiment_id TEXT PRIMARY KEY NOT NULL REFERENCES experiments (id) ON DELETE CASCADE,
    encoding      TEXT NOT NULL,
    row_count     INTEGER NOT NULL,
    -- JSON array of the column names, in stored order.
    column_names  TEXT NOT NULL,
    raw_bytes     INTEGER NOT NULL,
    data          BLOB NOT NULL
);
