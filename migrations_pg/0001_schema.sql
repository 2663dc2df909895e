-- The PostgreSQL schema (src/store/pg/): the tables of migrations/ (SQLite) as one file, in PostgreSQL's native
-- types (UUID ids, TIMESTAMPTZ times, BYTEA blobs, BOOLEAN flags), plus the lease of a running experiment.
-- Specs and metrics stay JSON *text*, byte for byte as submitted and computed (JSONB would reorder their keys).
-- UUIDv7 ids compare in creation order as UUIDs too, so the list is still ordered by id.

CREATE TABLE studies (
    id          UUID PRIMARY KEY,
    name        TEXT,
    status      TEXT NOT NULL
                CHECK (status IN ('active', 'finalizing', 'succeeded', 'failed', 'cancelled')),
    spec        TEXT NOT NULL,
    total       BIGINT NOT NULL,
    expanded    BIGINT NOT NULL DEFAULT 0,
    summary     TEXT,
    created_at  TIMESTAMPTZ NOT NULL,
    finished_at TIMESTAMPTZ
);

CREATE INDEX studies_status ON studies (status, id);

CREATE TABLE experiments (
    id               UUID PRIMARY KEY,
    name             TEXT,
    controller       TEXT NOT NULL,
    status           TEXT NOT NULL
                     CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    progress         DOUBLE PRECISION NOT NULL DEFAULT 0,
    spec             TEXT NOT NULL,
    metrics          TEXT,
    error_message    TEXT,
    error_sim_time   DOUBLE PRECISION,
    idempotency_key  TEXT UNIQUE,
    request_hash     TEXT,
    -- Claims so far: counted by each claim, never decremented, so it is also the fencing token of the claim that
    -- holds the row (completion commits only `WHERE status = 'running' AND attempts = <the claim's attempt>`).
    attempts         INTEGER NOT NULL DEFAULT 0,
    created_at       TIMESTAMPTZ NOT NULL,
    started_at       TIMESTAMPTZ,
    finished_at      TIMESTAMPTZ,
    -- The lease of a running experiment: which worker holds it and until when (the database's clock), extended by
    -- the worker's heartbeat; past it, the row is rescued (queued again, or failed after the last attempt).
    worker           TEXT,
    lease_expires_at TIMESTAMPTZ,
    study_id         UUID REFERENCES studies (id) ON DELETE CASCADE,
    study_cell       BIGINT,
    study_variant    INTEGER,
    study_replicate  BIGINT,
    study_roles      TEXT,
    keep_trajectory  BOOLEAN NOT NULL DEFAULT TRUE,
    buckets          BYTEA
);

CREATE INDEX experiments_status_id ON experiments (status, id);
CREATE INDEX experiments_controller_id ON experiments (controller, id);
-- The queue, in claim order: single submissions before study children, oldest first.
CREATE INDEX experiments_queue ON experiments ((study_id IS NOT NULL), id) WHERE status = 'queued';
-- Rescue finds expired leases without scanning finished rows.
CREATE INDEX experiments_leases ON experiments (lease_expires_at) WHERE status = 'running';
CREATE INDEX experiments_study ON experiments (study_id, status);
CREATE INDEX experiments_study_key ON experiments (study_id, study_cell, study_variant, study_replicate);

CREATE TABLE trajectories (
    experiment_id UUID PRIMARY KEY REFERENCES experiments (id) ON DELETE CASCADE,
    encoding      TEXT NOT NULL,
    row_count     BIGINT NOT NULL,
    -- JSON array of the column names, in stored order.
    column_names  TEXT NOT NULL,
    raw_bytes     BIGINT NOT NULL,
    data          BYTEA NOT NULL,
    chunk_rows    BIGINT
);

CREATE TABLE trajectory_chunks (
    experiment_id UUID NOT NULL REFERENCES experiments (id) ON DELETE CASCADE,
    col           INTEGER NOT NULL,
    chunk         INTEGER NOT NULL,
    data          BYTEA NOT NULL,
    PRIMARY KEY (experiment_id, col, chunk)
);
